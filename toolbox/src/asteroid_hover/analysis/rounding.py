"""Numbers that carry what their rounding error is bounded by, for the round-off bounds of
:mod:`.energy_casimir`.

The model's component-wise functions (``radial_balance_components``, ``Model._potential_gradient``)
are plain arithmetic, so they run unchanged on these numbers:

* :class:`Rounded`: a double with the running error bound of the operations that made it;
* :class:`Terms`: a value and its first derivatives (forward mode), each with the sum of the absolute
  values of the terms it is summed from: run through the potential's gradient (eq 7 differentiated) it
  gives the Hessian of V and, per entry, the magnitudes of its terms.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .definiteness import UNIT_ROUNDOFF

__all__ = ["Rounded", "Terms"]


class Rounded:
    """A double with the running error bound of the arithmetic that made it (Higham, *Accuracy and
    Stability of Numerical Algorithms*, 2nd ed., sec. 3.3).

    ``value`` is what the operations give in double precision; ``error`` bounds (to first order in u)
    its distance from the exact result of the same operations on the same inputs (taken as exact).
    Each operation adds its own rounding, u |result| (2 u for a power: libm's pow is within one ulp),
    to the propagated errors of its operands: e_a + e_b for a sum, |a| e_b + |b| e_a for a product,
    (e_a + |a/b| e_b) / |b| for a quotient, |p b^(p-1)| e_b for a power.
    """

    __slots__ = ("value", "error")

    def __init__(self, value: float, error: float = 0.0) -> None:
        self.value, self.error = float(value), error

    @staticmethod
    def _of(x: Any) -> "Rounded":
        return x if isinstance(x, Rounded) else Rounded(x)

    def __add__(self, other: Any) -> "Rounded":
        o = self._of(other)
        v = self.value + o.value
        return Rounded(v, self.error + o.error + UNIT_ROUNDOFF * abs(v))

    __radd__ = __add__

    def __neg__(self) -> "Rounded":
        return Rounded(-self.value, self.error)

    def __sub__(self, other: Any) -> "Rounded":
        return self + (-self._of(other))

    def __rsub__(self, other: Any) -> "Rounded":
        return self._of(other) + (-self)

    def __mul__(self, other: Any) -> "Rounded":
        o = self._of(other)
        v = self.value * o.value
        return Rounded(v, abs(self.value) * o.error + abs(o.value) * self.error + UNIT_ROUNDOFF * abs(v))

    __rmul__ = __mul__

    def __truediv__(self, other: Any) -> "Rounded":
        o = self._of(other)
        v = self.value / o.value
        return Rounded(v, (self.error + abs(v) * o.error) / abs(o.value) + UNIT_ROUNDOFF * abs(v))

    def __rtruediv__(self, other: Any) -> "Rounded":
        return self._of(other) / self

    def __pow__(self, p: float) -> "Rounded":
        v = self.value**p
        return Rounded(v, abs(p * v / self.value) * self.error + 2.0 * UNIT_ROUNDOFF * abs(v))


class Terms:
    """A value and its derivatives (forward mode), each with the magnitudes of its terms.

    ``value`` and ``grad`` (n,) are the number and its derivatives with respect to n inputs;
    ``size`` and ``grad_size`` are the sums of the absolute values of the terms each is summed from
    (a difference adds its operands' sizes).  A quotient or power carries its operand's relative size
    (size over |value|), so that the size of 1/b keeps a cancellation inside b.

    Parameters
    ----------
    value : float
    grad : ndarray (n,)
    size, grad_size : float and ndarray (n,), optional
        Default |value| and |grad| (an input, or a constant with a zero ``grad``).
    """

    __slots__ = ("value", "grad", "size", "grad_size")

    def __init__(self, value: float, grad: np.ndarray, size: float | None = None,
                 grad_size: np.ndarray | None = None) -> None:
        self.value, self.grad = float(value), grad
        self.size = abs(self.value) if size is None else size
        self.grad_size = np.abs(grad) if grad_size is None else grad_size

    @classmethod
    def inputs(cls, values: Any) -> list["Terms"]:
        """The n inputs, each with the unit derivative with respect to itself."""
        eye = np.eye(len(values))
        return [cls(v, eye[i]) for i, v in enumerate(values)]

    def _of(self, x: Any) -> "Terms":
        return x if isinstance(x, Terms) else Terms(x, np.zeros_like(self.grad))

    def __add__(self, other: Any) -> "Terms":
        o = self._of(other)
        return Terms(self.value + o.value, self.grad + o.grad, self.size + o.size, self.grad_size + o.grad_size)

    __radd__ = __add__

    def __neg__(self) -> "Terms":
        return Terms(-self.value, -self.grad, self.size, self.grad_size)

    def __sub__(self, other: Any) -> "Terms":
        return self + (-self._of(other))

    def __rsub__(self, other: Any) -> "Terms":
        return self._of(other) + (-self)

    def __mul__(self, other: Any) -> "Terms":
        o = self._of(other)
        return Terms(self.value * o.value, self.value * o.grad + o.value * self.grad, self.size * o.size,
                     self.size * o.grad_size + o.size * self.grad_size)

    __rmul__ = __mul__

    def __pow__(self, p: float) -> "Terms":
        # d(b^p) = p b^(p-1) db; both sizes keep b's relative size.
        rel = self.size / abs(self.value)
        v = self.value**p
        slope = p * v / self.value
        return Terms(v, slope * self.grad, abs(v) * rel, abs(slope) * self.grad_size * rel)

    def __truediv__(self, other: Any) -> "Terms":
        return self * self._of(other) ** -1.0

    def __rtruediv__(self, other: Any) -> "Terms":
        return self._of(other) * self ** -1.0
