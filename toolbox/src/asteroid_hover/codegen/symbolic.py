"""The model's functions on sympy symbols: each generated C function as expressions.

Every expression comes from running a function of :mod:`asteroid_hover.core` on
symbols named like the C arrays they stand for (``z[0]``, ``k[3]``), so that the C
printer writes them as array accesses.  Nothing here states an equation.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Sequence

import sympy as sp

from ..core import components, controllers, dynamics, effort, equilibrium, params, scenarios, sensing
from ..core.controllers import HoveringController
from ..core.dynamics import Model
from .layout import CONTROLLER_DATA, MODEL_CONSTANTS, MODEL_PARAMETERS, SENSOR_DATA

__all__ = ["SymbolicOps", "CarlsonRF", "CarlsonRD", "Function", "functions"]


class CarlsonRF(sp.Function):
    """Carlson's R_F(x, y, z): printed as a call of the hand-written ``ah_carlson_rf`` (c/ah_carlson.c)."""

    nargs = 3


class CarlsonRD(sp.Function):
    """Carlson's R_D(x, y, z): printed as a call of ``ah_carlson_rd``."""

    nargs = 3


class SymbolicOps:
    """The :mod:`asteroid_hover.core.ops` operations on sympy expressions (C: sqrt, fmin, ...)."""

    sqrt = staticmethod(sp.sqrt)
    sin = staticmethod(sp.sin)
    cos = staticmethod(sp.cos)
    arcsin = staticmethod(sp.asin)
    arccos = staticmethod(sp.acos)
    elliprf = staticmethod(CarlsonRF)
    elliprd = staticmethod(CarlsonRD)

    @staticmethod
    def minimum(a: Any, b: Any) -> Any:
        # unevaluated: sympy's Min/Max compare their arguments by factoring their difference, which
        # on the fused loops' expressions took most of the generation time; the C is the same
        return sp.Min(a, b, evaluate=False)

    @staticmethod
    def maximum(a: Any, b: Any) -> Any:
        return sp.Max(a, b, evaluate=False)

    @staticmethod
    def where(condition: Any, a: Any, b: Any) -> Any:
        return sp.Piecewise((a, condition), (b, True))

    @staticmethod
    def max_abs(values: Sequence[Any]) -> Any:
        return sp.Max(*[sp.Abs(v) for v in values])

    @staticmethod
    def div_or_zero(num: Any, den: Any) -> Any:
        return sp.Piecewise((num / den, den > 0), (0.0, True))


SYM = SymbolicOps()


@dataclass(frozen=True)
class Function:
    """One generated C function: ``void name(args..., double *out)`` or ``double name(args...)``.

    Attributes
    ----------
    name, doc
        C name and the comment above it (the equations, by number).
    args
        C parameter declarations (``const double z[18]``), in order.
    outputs
        The expressions; a single one is returned, several are written to ``out``.
    definitions
        ``(symbol, expression)`` pairs computed first, in order (the named intermediate values of a
        numeric kernel: :class:`asteroid_hover.codegen.fields.KernelOps`); the outputs may use them.
    points
        The field points the outputs read (:class:`asteroid_hover.codegen.fields.FieldPoint`): the C
        function takes their data ``fd`` after ``args``, and a companion ``<name>_where`` computes
        their coordinates from ``args``.
    """

    name: str
    doc: str
    args: tuple[str, ...]
    outputs: tuple[Any, ...]
    returns_scalar: bool = False
    definitions: tuple[tuple[Any, Any], ...] = ()
    points: tuple[Any, ...] = ()


def _vec(name: str, n: int) -> list[sp.Symbol]:
    return [sp.Symbol(f"{name}[{i}]", real=True) for i in range(n)]


def _model(array: str = "k") -> Model:
    """A Model whose constants are the symbols k[0], k[1], ... (or ``array``[0], ...; no float conversion)."""
    model = object.__new__(Model)
    for name, sym in zip(MODEL_CONSTANTS, _vec(array, len(MODEL_CONSTANTS))):
        object.__setattr__(model, name, sym)
    return model


def _g(name: str) -> Any:
    at, size = CONTROLLER_DATA[name]
    syms = [sp.Symbol(f"g[{at + i}]", real=True) for i in range(size)]
    return syms[0] if size == 1 else syms


def _controller(model: Model, law: str) -> HoveringController:
    """A HoveringController on symbols: the model's k, the controller data g."""
    ctrl = object.__new__(HoveringController)
    diss = SimpleNamespace(law=law, eta13_base=_g("eta13_base"), eta13_growth=_g("eta13_growth"),
                           eta13_time=_g("eta13_time"), epsilon=_g("epsilon"),
                           damping_w=tuple(_g("damping_w")), damping_v=tuple(_g("damping_v")),
                           robust_damping_w=tuple(_g("robust_damping_w")),
                           robust_damping_v=tuple(_g("robust_damping_v")),
                           **{key: _g(key) for key in ("observer_l1", "observer_l2", "dob_torque", "dob_force")})
    values = dict(model=model, dissipation=diss, max_torque=_g("max_torque"), max_force=_g("max_force"),
                  _w_terms=[(k - 1, k - 1, e) for k, e in zip(params.LOOP_GAIN_INDICES, _g("eta"))],
                  _z_e=_g("z_e"), _R_e=_g("R_e"), _mu=_g("mu"), energy_at_equilibrium=_g("F_e"),
                  _target=_g("z_e"), _rest_rates=_g("rest_rates"))
    for key, value in values.items():
        object.__setattr__(ctrl, key, value)
    return ctrl


def functions() -> list[Function]:
    """Every generated function, traced from the core's Python."""
    K = f"const double k[{len(MODEL_CONSTANTS)}]"
    G = f"const double g[{sum(s for _, s in CONTROLLER_DATA.values())}]"
    model = _model()
    z, u, n = _vec("z", 18), _vec("u", 6), _vec("n", 3)
    r, t, R_e, rate = (sp.Symbol(s, real=True) for s in ("r", "t", "R_e", "rate_scale"))
    z_e = _vec("z_e", 18)
    cas = dynamics.casimir_values(*z[3:12])
    out = [
        Function("ah_model_constants", "The model constants k (dynamics.model_constants; eqs 6-7) from the "
                 "parameters p = " + ", ".join(MODEL_PARAMETERS) + ".",
                 (f"const double p[{len(MODEL_PARAMETERS)}]",), tuple(dynamics.model_constants(*_vec("p", 9)).values())),
        Function("ah_rhs", "Equations of motion (eq 9) with the control u = [T, F].", (K, "const double z[18]",
                 "const double u[6]"), model.rhs_list(z, u)),
        Function("ah_hamiltonian", "The Hamiltonian H(z) (eq 6).", (K, "const double z[18]"),
                 (model._hamiltonian(*z),), True),
        Function("ah_hamiltonian_gradient", "grad H(z) (eq 9, middle column).", (K, "const double z[18]"),
                 model._hamiltonian_gradient(*z)),
        Function("ah_casimir_gradients", "K(z) = [grad C_1 ... grad C_6] (eq 19), row-major 18 x 6.",
                 ("const double z[18]",), tuple(sp.diff(c, zi) for zi in z for c in cas)),
        Function("ah_synchronous_radius", "(mu / omega^2)^(1/3): the scale of the root bracketing grid.",
                 (K,), (equilibrium.synchronous_radius(model),), True),
        Function("ah_radial_balance", "Radial balance (eq 16, general axis n) per unit mass at radius r.",
                 (K, "const double n[3]", "double r"), (equilibrium.radial_balance_components(model, n, r),), True),
        Function("ah_equilibrium_state", "z_e on the axis n at radius R_e (eqs 14-15).",
                 (K, "const double n[3]", "double R_e"), equilibrium.equilibrium_components(model, n, R_e)),
        Function("ah_initial_state", "z0 from the offsets of eq 67 about z_e.",
                 ("const double z_e[18]", "double R_e", "const double rotation_deg[3]",
                  "const double position_offset[3]", "double rate_scale"),
                 scenarios.initial_components(z_e, R_e, _vec("rotation_deg", 3), _vec("position_offset", 3),
                                              rate, SYM)),
        Function("ah_plant_outputs", "Derived plant outputs (" + ", ".join(components.DERIVED_NAMES) + ").",
                 (K, "const double z_e[18]", "const double z[18]"), components.derived_outputs(model, z_e, z, SYM)),
        Function("ah_casimir_residual", "max |C_i(z) - C_i(Sigma)| (eq 5).", ("const double z[18]",),
                 (dynamics.casimir_residual_components(*z[3:12], ops=SYM),), True),
    ]
    for law, code in controllers.LAW_CODES.items():
        if law == "robust":  # traced with its internal states (_robust_functions)
            continue
        ctrl = _controller(model, law)
        out.append(Function(f"ah_control_{law}", f"Control law {code} ({law!r}): u = [T, F] (eqs 41-42, 71-72"
                            + {"none": ")", "paper": ", 68-69)", "damping": ", the damping law)"}[law]
                            + ", saturated.", (K, G, "double t", "const double z[18]"),
                            ctrl.control_components(t, z, SYM)))
    out += _robust_functions(model, K, G, z, t)
    out += _loop_functions(u)
    out.append(Function("ah_energy_error", "F_C(z) - F_C(z_e) (eqs 12, 36, 39); with g[F_e] = 0 it is F_C(z).",
                        (K, G, "const double z[18]"), (_controller(model, "none").energy_error_components(z),),
                        True))
    return out


def _robust_functions(model: Model, K: str, G: str, z: list, t: Any) -> list[Function]:
    """The robust law (code 3): its control, the initial internal states and their rates."""
    ctrl = _controller(model, "robust")
    n = len(controllers.ROBUST_STATE_NAMES)
    x = _vec("x", n)
    X = f"const double x[{n}]"
    u = ctrl.control_components(t, z, SYM, x)
    return [
        Function("ah_control_robust", f"Control law {controllers.LAW_CODES['robust']} ('robust'): u = [T, F] "
                 "(eqs 41-42 and docs/control_laws.md section 6) with the internal states x = "
                 + ", ".join(controllers.ROBUST_STATE_NAMES) + ", saturated.",
                 (K, G, "double t", "const double z[18]", X), u),
        Function("ah_robust_initial_state", "The robust law's internal states at the first measurement z.",
                 (K, G, "const double z[18]"), ctrl.initial_state_components(z)),
        Function("ah_robust_state_rates", "dx/dt of the robust law's internal states with the applied "
                 "u = ah_control_robust(t, z, x).", (K, G, "double t", "const double z[18]", X),
                 ctrl.state_derivative_components(z, x, u)),
    ]


def _loop_functions(u: list) -> list[Function]:
    """What the compiled closed loop adds: the sensors' readings (with the noise) and |T|, |F|."""
    z = _vec("z", 18)
    s = [sp.Symbol(f"s[{i}]", real=True) for i in range(sum(n for _, n in sensing.SENSOR_DATA))]
    at = {name: offset for name, (offset, _) in SENSOR_DATA.items()}
    noise = sensing.scaled_noise(_vec("normals", sensing.N_NOISE), _vec("sigma", sensing.N_NOISE))
    seen = sensing.sensed_components(z, s[at["inertia_ratio"]:at["inertia_ratio"] + 3], s[at["mass_ratio"]],
                                     s[at["inertia"]:at["inertia"] + 3], s[at["mass"]], noise)
    args = ("const double z[18]", f"const double s[{len(s)}]", f"const double normals[{sensing.N_NOISE}]",
            f"const double sigma[{sensing.N_NOISE}]")
    return [
        Function("ah_sensed_state", "What the controller reads of the state z (core.sensing): the gyros and the "
                 "velocity of a dispersed spacecraft through the nominal I and m, with the noise normals * sigma "
                 "(zero normals: exact readings).", args, seen),
        Function("ah_effort", "|T| and |F| of u = [T, F] (core.effort.effort_magnitudes).", ("const double u[6]",),
                 effort.effort_magnitudes(u, SYM)),
    ]
