"""The pieces of the closed loop's Jacobian: sympy derivatives of the traced model functions.

The closed loop of the compiled core is y' = [f(z, u), |T|, |F|, X(s, x, u)] with the
applied control u = sat(law(t, s, x)) and s = sensed(z), what the controller reads.
Each piece here is the derivative, by :func:`sympy.diff`, of an expression traced from
the core's own component-wise functions (as in :mod:`.symbolic`): nothing is
differentiated by hand.  The hand-written ``c/ah_closed_loop_jac.c`` multiplies them
by the chain rule.

The derivatives of functions :mod:`.symbolic` traces (taken from its list, so they are
differentiated exactly as they were traced), row-major:

* ``ah_rhs_jacobian``: d(eq 9)/dz; ``ah_rhs_input_jacobian``: d(eq 9)/du;
* ``ah_sensed_state_jacobian``: ds/dz of the sensors' reading (core.sensing; affine in z);
* ``ah_hamiltonian_hessian``: the Hessian of H (eq 6), as analysis.energy_casimir uses it.

The pieces of the controller, each writing its value first and then its derivatives, so
that one call (one common-subexpression pass) gives both:

* ``ah_control_<law>_jacobian``: [u, du/ds (, du/dx)] of shaping plus dissipation
  (eqs 41-42, 68-72, the damping and robust laws) *before* the actuator limits;
* ``ah_saturation_jacobian``: [sat(u), d sat(u)/du] of the limits (|T| <= max_torque,
  |F| <= max_force, direction kept);
* ``ah_effort_jacobian``: [|T|, |F|, d(|T|, |F|)/du]; at |T| = 0 (|F| = 0) the derivative
  is taken as 0 (the subgradient at the kink of the norm);
* ``ah_robust_state_rates_jacobian``: [X, dX/ds, dX/dx, dX/du] of the robust law's
  internal states with the applied u an independent input.

The minimum and maximum of the saturation are traced as :class:`sympy.Piecewise`
(:class:`DifferentiableOps`), whose derivative is the derivative of the active branch
(the one-sided derivative at a tie), printed as C conditionals.
"""

from __future__ import annotations

from typing import Any, Sequence

import sympy as sp

from ..core import controllers, effort
from .layout import CONTROLLER_DATA, MODEL_CONSTANTS
from .symbolic import Function, SymbolicOps, _controller, _model, _vec

__all__ = ["DifferentiableOps", "functions", "control_jacobian", "robust_rates_jacobian", "CONTROL_JACOBIAN_SIZES"]


class DifferentiableOps(SymbolicOps):
    """:class:`~.symbolic.SymbolicOps` with min and max as piecewise expressions (differentiable by branch)."""

    @staticmethod
    def minimum(a: Any, b: Any) -> Any:
        return sp.Piecewise((a, a <= b), (b, True))

    @staticmethod
    def maximum(a: Any, b: Any) -> Any:
        return sp.Piecewise((a, a >= b), (b, True))


DOPS = DifferentiableOps()
_N_X = len(controllers.ROBUST_STATE_NAMES)
#: Outputs of ah_control_<law>_jacobian: u (6), du/ds (6 x 18) and, for the robust law, du/dx (6 x 8).
CONTROL_JACOBIAN_SIZES = {law: 6 + 6 * 18 + (6 * _N_X if law == "robust" else 0) for law in controllers.LAW_CODES}


def _jacobian(outputs: Sequence[Any], variables: Sequence[sp.Symbol]) -> list[Any]:
    """d outputs / d variables, row-major (one row per output)."""
    return [sp.diff(f, v) for f in outputs for v in variables]


def _norm_guarded(derivatives: list[Any], squared_norm: Any) -> list[Any]:
    """The derivatives of a Euclidean norm, 0 where the norm is 0 (its subgradient there)."""
    return [sp.Piecewise((d, squared_norm > 0), (0.0, True)) for d in derivatives]


def functions(traced: Sequence[Function]) -> list[Function]:
    """The generated Jacobian pieces (see the module docstring); ``traced``: :func:`.symbolic.functions`,
    whose eq 9, grad H and sensor readings are differentiated as they were traced."""
    G = f"const double g[{sum(s for _, s in CONTROLLER_DATA.values())}]"
    model = _model()
    z, u = _vec("z", 18), _vec("u", 6)
    fn = {f.name: f for f in traced}
    rhs, sensed = fn["ah_rhs"], fn["ah_sensed_state"]
    out = [
        Function("ah_rhs_jacobian", "d(eq 9)/dz at (z, u), row-major 18 x 18.", rhs.args,
                 tuple(_jacobian(rhs.outputs, z))),
        Function("ah_rhs_input_jacobian", "d(eq 9)/du at (z, u), row-major 18 x 6.", rhs.args,
                 tuple(_jacobian(rhs.outputs, u))),
        Function("ah_hamiltonian_hessian", "The Hessian of H(z) (eq 6): d(grad H)/dz, row-major 18 x 18.",
                 fn["ah_hamiltonian_gradient"].args, tuple(_jacobian(fn["ah_hamiltonian_gradient"].outputs, z))),
        Function("ah_sensed_state_jacobian", "d(ah_sensed_state)/dz, row-major 18 x 18: the sensor's ds/dz "
                 "(constant over a controller sample: the reading is affine in z).", sensed.args,
                 tuple(_jacobian(sensed.outputs, z))),
    ]
    out += [control_jacobian(model, law) for law in controllers.LAW_CODES]
    ctrl = _controller(model, "robust")
    sat = ctrl.saturation_components(u, DOPS)
    out.append(Function("ah_saturation_jacobian", "The actuator limits (|T| <= g[max_torque], |F| <= g[max_force], "
                        "direction kept): out = [sat(u) (6), d sat(u)/du (6 x 6)].", (G, "const double u[6]"),
                        tuple(list(sat) + _jacobian(sat, u))))
    mags = effort.effort_magnitudes(u, DOPS)
    d_mags = (_norm_guarded(_jacobian(mags[:1], u), sum(ui * ui for ui in u[:3]))
              + _norm_guarded(_jacobian(mags[1:], u), sum(ui * ui for ui in u[3:])))
    out.append(Function("ah_effort_jacobian", "The effort rates |T|, |F| of u: out = [|T|, |F|, d(|T|, |F|)/du "
                        "(2 x 6)], the derivative 0 where the norm is 0.", ("const double u[6]",),
                        tuple(list(mags) + d_mags)))
    out.append(robust_rates_jacobian(model))
    return out


def control_jacobian(model: Any, law: str, prefix: str = "ah") -> Function:
    """``<prefix>_control_<law>_jacobian``: [u, du/ds (, du/dx)] of the law on ``model`` before the limits."""
    K = f"const double k[{len(MODEL_CONSTANTS)}]"
    G = f"const double g[{sum(s for _, s in CONTROLLER_DATA.values())}]"
    s, x, t = _vec("s", 18), _vec("x", _N_X), sp.Symbol("t", real=True)
    ctrl = _controller(model, law)
    xs = x if law == "robust" else None
    raw = ctrl.unsaturated_control_components(t, s, DOPS, xs)
    parts = list(raw) + _jacobian(raw, s) + (_jacobian(raw, x) if xs is not None else [])
    args = (K, G, "double t", "const double s[18]") + ((f"const double x[{_N_X}]",) if xs is not None else ())
    return Function(f"{prefix}_control_{law}_jacobian", f"Control law {controllers.LAW_CODES[law]} ({law!r}) before "
                    "the actuator limits at the reading s: out = [u (6), du/ds (6 x 18)"
                    + (", du/dx (6 x 8)]." if xs is not None else "]."), args, tuple(parts))


def robust_rates_jacobian(model: Any, prefix: str = "ah") -> Function:
    """``<prefix>_robust_state_rates_jacobian``: [X, dX/ds, dX/dx, dX/du] of the robust law on ``model``."""
    K = f"const double k[{len(MODEL_CONSTANTS)}]"
    G = f"const double g[{sum(s for _, s in CONTROLLER_DATA.values())}]"
    s, u, x = _vec("s", 18), _vec("u", 6), _vec("x", _N_X)
    rates = _controller(model, "robust").state_derivative_components(s, x, u)
    return Function(f"{prefix}_robust_state_rates_jacobian", "The robust law's internal-state rates X(s, x, u) with "
                    "the applied u as an input: out = [X (8), dX/ds (8 x 18), dX/dx (8 x 8), dX/du (8 x 6)].",
                    (K, G, "const double s[18]", f"const double x[{_N_X}]", "const double u[6]"),
                    tuple(list(rates) + _jacobian(rates, s) + _jacobian(rates, x) + _jacobian(rates, u)))
