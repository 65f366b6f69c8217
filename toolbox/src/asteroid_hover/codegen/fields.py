"""The truth gravity fields in the generated C: the traced field kernels, and the model functions
whose field is an input.

Two kinds of generated functions come from here (printed into ``c/ah_field_equations.[ch]``):

* **the field kernels** that are plain arithmetic, traced from :mod:`asteroid_hover.core.gravity`:
  the point mass U = mu / r with its derivatives to the fourth order (``PointMass``), one
  function per degree of Cunningham's recursions (``solid_harmonics_degree``), the homogeneous
  ellipsoid (``ellipsoid_derivatives``, which calls the hand-written Carlson integrals through
  ``ops``).  The hand-written ``c/ah_field.c`` puts them together with the data: the harmonics'
  contraction with their derivative rows (a loop over data), the polyhedron's loop over faces and
  edges (``c/ah_polyhedron.c``), and the fourth derivatives by differences;
* **the model functions in a field**: eq 9, H, the plant's outputs, the laws and the pieces of the
  closed loop's Jacobian, traced from :class:`~asteroid_hover.core.gravity.mutual.FieldModel` on a
  field whose derivatives at a point are symbols (:class:`TracedField`).  The field enters only
  through ``FieldModel._terms`` (U and its derivatives at r = A^T R), so that is all the
  generated function takes of it: each distinct point the expressions evaluate a field at (the
  plant's r, the controller's reading of it, the robust law's commanded pose) is a *field point*
  (:func:`split_points`), whose coordinates a companion function computes; the C glue evaluates
  the field there (``ah_field_points``) and passes the tensors in.  Differentiating a field value
  by a coordinate gives the value one order up (:meth:`FieldValue.fdiff`), so the Jacobian pieces
  are :func:`sympy.diff` of the traced functions as for degree 2, reading the fourth derivatives.

Any potential of the same interface (``GravityField.derivatives``: U and its derivatives at a
point) enters this way; a force that is not conservative enters eq 9 as an input beside u.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import lru_cache
from typing import Any, Callable, Sequence

import sympy as sp

from ..core import components, controllers
from ..core.gravity.field import COMPONENTS, GravityField, PointMass
from ..core.gravity.harmonics import MAX_DEGREE, solid_harmonics_degree, solid_harmonics_start
from ..core.gravity.ellipsoid import ellipsoid_derivatives
from ..core.gravity.mutual import FieldModel
from .fmu_structure import GOPS
from .jacobians import _jacobian, control_jacobian, robust_rates_jacobian
from .layout import CONTROLLER_DATA, MODEL_CONSTANTS
from .symbolic import SYM, Function, SymbolicOps, _controller, _vec

__all__ = ["COMPONENT_ORDER", "FIELD_NC", "POINT_SIZE", "MODELS", "FieldValue", "TracedField", "field_model", "FieldPoint",
           "split_points", "KernelOps", "kernel_functions", "model_functions", "HARMONICS_MAX_ORDER"]

#: The components of U and its derivatives to the fourth order, in the order of COMPONENTS.
COMPONENT_ORDER = tuple(idx for k in range(5) for idx in COMPONENTS[k])
_INDEX = {idx: i for i, idx in enumerate(COMPONENT_ORDER)}
#: The field data of one point: FIELD_NC components of the field, then FIELD_NC of its inertia field
#: (the field itself, or the point mass of the paper's truncation: FieldModel.inertia_term).
FIELD_NC = len(COMPONENT_ORDER)
POINT_SIZE = 2 * FIELD_NC
#: Which field a point is evaluated in: the tags of the traced models, by their index in the C
#: point tables (AhFieldPoint.model): 0 the (true) plant's, 1 the controller's (nominal) model.
MODELS = ("p", "c")
#: The recursion reaches degree N + order: the fourth derivatives at N = MAX_DEGREE.
HARMONICS_MAX_ORDER = 4


class FieldValue(sp.Function):
    """The derivative of U of multi-index ``index`` (() for U) of the field ``tag``, at its three arguments."""

    nargs = 3
    tag: str = ""
    index: tuple[int, ...] = ()

    def fdiff(self, argindex: int = 1) -> Any:
        return field_value(self.tag, tuple(sorted(self.index + (argindex - 1,))))(*self.args)


@lru_cache(maxsize=None)
def field_value(tag: str, index: tuple[int, ...]) -> type:
    """The :class:`FieldValue` class of a field and a multi-index (one class each, so sympy tells them apart)."""
    if len(index) > HARMONICS_MAX_ORDER:
        raise ValueError(f"field values: orders above {HARMONICS_MAX_ORDER} are not generated, got {index}")
    return type(f"F{tag}_{''.join(map(str, index)) or 'U'}", (FieldValue,), {"tag": tag, "index": index})


class TracedField(GravityField):
    """A field whose derivatives at a point are :class:`FieldValue` symbols (the tracing's field)."""

    kind = "traced"

    def __init__(self, tag: str) -> None:
        self.tag = tag

    def derivatives(self, x: Any, y: Any, z: Any) -> tuple[Any, ...]:
        return tuple(field_value(self.tag, idx)(x, y, z) for k in range(4) for idx in COMPONENTS[k])

    def inside(self, x: Any, y: Any, z: Any) -> Any:
        return False


def field_model(array: str, tag: str) -> FieldModel:
    """A FieldModel on symbols: the constants ``array``[i] (as :func:`.symbolic._model`), its field
    ``tag`` and its inertia field ``tag + "I"`` traced (two sets of values at each point)."""
    model = object.__new__(FieldModel)
    for name, sym in zip(MODEL_CONSTANTS, _vec(array, len(MODEL_CONSTANTS))):
        object.__setattr__(model, name, sym)
    object.__setattr__(model, "field", TracedField(tag))
    object.__setattr__(model, "_inertia_field", TracedField(tag + "I"))
    object.__setattr__(model, "_shared", False)
    object.__setattr__(model, "inertia_term", "traced")
    return model


@dataclass(frozen=True)
class FieldPoint:
    """A point a generated function evaluates a field at.

    Attributes
    ----------
    model : int
        Which field (the index in :data:`MODELS`).
    coords : tuple
        Its three coordinates (asteroid frame), expressions of the function's inputs.
    order : int
        The highest order of the derivatives read there (of the field or of its inertia field).
    """

    model: int
    coords: tuple[Any, Any, Any]
    order: int


def split_points(outputs: Sequence[Any], name: str = "fd",
                 keep: Callable[[tuple[Any, ...]], bool] | None = None) -> tuple[list[FieldPoint], list[Any]]:
    """The field points of ``outputs`` and the outputs reading their data ``name[...]`` instead.

    The data of point p is ``name[p * POINT_SIZE + j]`` with j the component (:data:`FIELD_NC` of the
    field, then as many of its inertia field).  ``keep(coords)``: only the points it accepts (the
    others stay field values).  The points are in a fixed order (model, then the coordinates).
    """
    uses: dict[tuple[int, tuple], list[FieldValue]] = {}
    for expr in outputs:
        for app in sp.sympify(expr).atoms(FieldValue):
            if keep is not None and not keep(app.args):
                continue
            uses.setdefault((MODELS.index(app.tag.rstrip("I")), app.args), []).append(app)
    keys = sorted(uses, key=lambda k: (k[0], sp.default_sort_key(sp.Tuple(*k[1]))))
    points, mapping = [], {}
    for p, key in enumerate(keys):
        apps = uses[key]
        points.append(FieldPoint(key[0], key[1], max(len(a.index) for a in apps)))
        for a in apps:
            part = FIELD_NC if a.tag.endswith("I") else 0
            mapping[a] = sp.Symbol(f"{name}[{p * POINT_SIZE + part + _INDEX[a.index]}]", real=True)
    return points, [sp.sympify(e).xreplace(mapping) for e in outputs]


class KernelOps(SymbolicOps):
    """:class:`~.symbolic.SymbolicOps` that names each non-arithmetic result (a switch, a root, an
    elliptic integral) as a new symbol ``t<i>``, its definition kept in :attr:`definitions`.

    A numeric kernel with branches traced as one expression grows with every step that reads the
    previous one (the ellipsoid's Newton steps on lambda); named, each step is a few symbols, and
    the generated function computes the definitions in order (:attr:`.symbolic.Function.definitions`).
    """

    def __init__(self) -> None:
        self.definitions: list[tuple[sp.Symbol, Any]] = []

    def _named(self, expr: Any) -> sp.Symbol:
        sym = sp.Symbol(f"t{len(self.definitions)}", real=True)
        self.definitions.append((sym, expr))
        return sym

    def sqrt(self, x: Any) -> Any:  # type: ignore[override]
        return self._named(sp.sqrt(x))

    def cos(self, x: Any) -> Any:  # type: ignore[override]
        return self._named(sp.cos(x))

    def arccos(self, x: Any) -> Any:  # type: ignore[override]
        return self._named(sp.acos(x))

    def minimum(self, a: Any, b: Any) -> Any:  # type: ignore[override]
        return self._named(sp.Min(a, b))

    def maximum(self, a: Any, b: Any) -> Any:  # type: ignore[override]
        return self._named(sp.Max(a, b))

    def elliprf(self, x: Any, y: Any, z: Any) -> Any:  # type: ignore[override]
        return self._named(super().elliprf(x, y, z))

    def elliprd(self, x: Any, y: Any, z: Any) -> Any:  # type: ignore[override]
        return self._named(super().elliprd(x, y, z))

    def where(self, condition: Any, a: Any, b: Any) -> Any:  # type: ignore[override]
        return self._named(super().where(condition, a, b))


def kernel_functions() -> list[Function]:
    """The traced field kernels: the point mass to the fourth order, the start of the solid harmonics and
    one function per degree 1 .. MAX_DEGREE + HARMONICS_MAX_ORDER, the homogeneous ellipsoid."""
    mu, radius, x, y, z = (sp.Symbol(s, real=True) for s in ("mu", "radius", "x", "y", "z"))
    pm = PointMass(mu)
    xyz = ("double x", "double y", "double z")
    out = [Function("ah_point_mass_field", "U = mu / r and its derivatives to the fourth order "
                    "(core.gravity.field.PointMass; the components of COMPONENTS, orders 0-4).",
                    ("double mu", *xyz), (*pm.derivatives(x, y, z), *pm.fourth(x, y, z))),
           Function("ah_solid_harmonics_start", "The scaled coordinates (x, y, z, R) R / r^2 and V_00, W_00 "
                    "(core.gravity.harmonics.solid_harmonics_start).", ("double radius", *xyz),
                    solid_harmonics_start(x, y, z, radius))]
    q = tuple(_vec("q", 4))
    for n in range(1, MAX_DEGREE + HARMONICS_MAX_ORDER + 1):
        v1, w1, v2, w2 = _vec("v1", n), _vec("w1", n), _vec("v2", n - 1), _vec("w2", n - 1)
        V, W = solid_harmonics_degree(n, q, v1, w1, v2, w2)
        before = f"degrees {n - 1} (v1, w1) and {n - 2} (v2, w2)" if n > 1 else "degree 0 (v1, w1; v2, w2 unused)"
        out.append(Function(f"ah_solid_harmonics_{n}", f"V_{n}m, W_{n}m (m = 0..{n}) from {before} "
                            "(core.gravity.harmonics.solid_harmonics_degree).",
                            ("const double q[4]", "const double *v1", "const double *w1", "const double *v2",
                             "const double *w2"), (*V, *W)))
    a2 = tuple(_vec("a2", 3))
    ops = KernelOps()
    comps = ellipsoid_derivatives(mu, a2, x, y, z, ops)
    out.append(Function("ah_ellipsoid_field", "U and its derivatives to the third order of the homogeneous "
                        "ellipsoid of G M mu and squared semi-axes a2 (core.gravity.ellipsoid.ellipsoid_derivatives; "
                        "Carlson's R_F, R_D: ah_carlson.c).", ("double mu", "const double a2[3]", *xyz),
                        comps, definitions=tuple(ops.definitions)))
    return out


def _with_points(f: Function, model: int) -> Function:
    """``f`` with its field values read from the data of its points (which must be of ``model``)."""
    points, outputs = split_points(f.outputs)
    if not points or any(p.model != model for p in points):
        raise ValueError(f"{f.name}: expected field points of model {MODELS[model]!r}, got {points}")
    return replace(f, outputs=tuple(outputs), points=tuple(points))


def model_functions() -> list[Function]:
    """The model functions in a field (module docstring): the plant's eq 9, its Jacobian, H and outputs, and
    the controller's functions that see its model's potential (the paper law through F_C, the robust law
    through eq 9), each with the field points it reads."""
    K = f"const double k[{len(MODEL_CONSTANTS)}]"
    G = f"const double g[{sum(s for _, s in CONTROLLER_DATA.values())}]"
    n_x = len(controllers.ROBUST_STATE_NAMES)
    X = f"const double x[{n_x}]"
    z, u, z_e, x = _vec("z", 18), _vec("u", 6), _vec("z_e", 18), _vec("x", n_x)
    t = sp.Symbol("t", real=True)
    plant, nominal = field_model("k", MODELS[0]), field_model("k", MODELS[1])
    rhs = plant.rhs_list(z, u)
    p_args = (K, "const double z[18]", "const double u[6]")
    fns = [
        (Function("ah_field_rhs", "Equations of motion (eq 9) in a truth field with the control u = [T, F].",
                  p_args, rhs), 0),
        (Function("ah_field_rhs_jacobian", "d(eq 9)/dz in a truth field at (z, u), row-major 18 x 18.", p_args,
                  tuple(_jacobian(rhs, z))), 0),
        (Function("ah_field_hamiltonian", "The Hamiltonian H(z) (eq 6) in a truth field.", (K, "const double z[18]"),
                  (plant._hamiltonian(*z),), True), 0),
        (Function("ah_field_plant_outputs", "Derived plant outputs in a truth field ("
                  + ", ".join(components.DERIVED_NAMES) + ").", (K, "const double z_e[18]", "const double z[18]"),
                  components.derived_outputs(plant, z_e, z, SYM)), 0),
        (Function("ah_field_plant_outputs_jacobian", "d(ah_field_plant_outputs)/dz (the native plant FMU's "
                  f"directional derivatives), row-major {len(components.DERIVED_NAMES)} x 18 (0 at the kink of a "
                  "norm).", (K, "const double z_e[18]", "const double z[18]"),
                  tuple(_jacobian(components.derived_outputs(plant, z_e, z, GOPS), z))), 0),
    ]
    paper, robust = _controller(nominal, "paper"), _controller(nominal, "robust")
    u_robust = robust.control_components(t, z, SYM, x)
    fns += [
        (Function("ah_field_control_paper", "Control law 1 ('paper'; eqs 41-42, 68-72) on a model in a truth field, "
                  "saturated.", (K, G, "double t", "const double z[18]"), paper.control_components(t, z, SYM)), 1),
        (Function("ah_field_control_robust", "Control law 3 ('robust') on a model in a truth field with the "
                  "internal states x, saturated.", (K, G, "double t", "const double z[18]", X), u_robust), 1),
        (Function("ah_field_robust_state_rates", "dx/dt of the robust law's internal states on a model in a truth "
                  "field, with the applied u = ah_field_control_robust(t, z, x).", (K, G, "double t",
                  "const double z[18]", X), robust.state_derivative_components(z, x, u_robust)), 1),
        (Function("ah_field_energy_error", "F_C(z) - F_C(z_e) (eqs 12, 36, 39) on a model in a truth field.",
                  (K, G, "const double z[18]"), (_controller(nominal, "none").energy_error_components(z),), True), 1),
        (control_jacobian(nominal, "paper", "ah_field"), 1),
        (control_jacobian(nominal, "robust", "ah_field"), 1),
        (robust_rates_jacobian(nominal, "ah_field"), 1),
    ]
    return [_with_points(f, model) for f, model in fns]
