"""The few non-arithmetic operations of the component-wise model functions.

The model's expressions (:mod:`.dynamics`, :mod:`.controllers`, :mod:`.components`)
are plain arithmetic on floats, on the columns of a batch, or on symbols: the code
generator (:mod:`asteroid_hover.codegen`) runs the same functions on sympy symbols to
print the native FMUs' C.  The operations arithmetic cannot express (a square root
where a branch matters, a minimum, a guarded division, Carlson's elliptic integrals of the
ellipsoid's field) take an ``ops`` argument: :data:`NUMERIC` here (floats and arrays), a
symbolic twin in the code generator.
"""

from __future__ import annotations

from typing import Any, Sequence

import numpy as np

__all__ = ["NumericOps", "NUMERIC"]


class NumericOps:
    """The operations on floats and numpy arrays."""

    sqrt = staticmethod(np.sqrt)
    sin = staticmethod(np.sin)
    cos = staticmethod(np.cos)
    arcsin = staticmethod(np.arcsin)
    arccos = staticmethod(np.arccos)
    minimum = staticmethod(np.minimum)
    maximum = staticmethod(np.maximum)

    @staticmethod
    def max_abs(values: Sequence[Any]) -> Any:
        """max_i |values_i| (elementwise over a batch)."""
        if isinstance(values[0], float):  # one state: plain floats (fast)
            return max(map(abs, values))
        out = np.abs(values[0])
        for v in values[1:]:
            out = np.maximum(out, np.abs(v))
        return out

    @staticmethod
    def where(condition: Any, a: Any, b: Any) -> Any:
        """a where ``condition`` holds, else b (a switch: the body's shadow)."""
        if isinstance(condition, (bool, np.bool_)):
            return a if condition else b
        return np.where(condition, a, b)

    @staticmethod
    def div_or_zero(num: Any, den: Any) -> Any:
        """num / den where den > 0, else 0 (the 0/0 = 0 convention of a unit vector)."""
        if np.ndim(den):
            return np.divide(num, den, out=np.zeros(np.broadcast(num, den).shape), where=den > 0.0)
        return num / den if den > 0.0 else 0.0 * num


    @staticmethod
    def elliprf(x: Any, y: Any, z: Any) -> Any:
        """Carlson's R_F(x, y, z) (scipy; C: ``ah_carlson_rf``, the duplication algorithm)."""
        from scipy.special import elliprf  # a field that needs it loads scipy.special, not the package

        return elliprf(x, y, z)

    @staticmethod
    def elliprd(x: Any, y: Any, z: Any) -> Any:
        """Carlson's R_D(x, y, z) (scipy; C: ``ah_carlson_rd``)."""
        from scipy.special import elliprd

        return elliprd(x, y, z)


NUMERIC = NumericOps()
