"""What the native FMUs need beyond :mod:`.symbolic` and :mod:`.jacobians`: the dependency
structure of their variables and the Jacobians of their outputs.

Two products, both from the traced expressions (nothing is differentiated by hand):

* :func:`functions`: the generated C of the FMUs' directional derivatives that the closed
  loop's pieces do not already give: ``ah_plant_outputs_jacobian`` (d of the derived plant
  outputs H, the Casimir residual, |R - R_e|, the attitude error, w_rel, v_rel by z),
  ``ah_energy_error_gradient`` (d(F_C(z) - F_C(z_e))/dz, eqs 36, 39) and
  ``ah_robust_initial_state_jacobian`` (d x0/dz of the robust law's internal states started
  from a measurement).  A norm's derivative is taken as 0 where the norm is 0 (the
  subgradient at the kink), as in :mod:`.jacobians`.
* :func:`structure`: ``c/ah_structure.json``, the dependencies of every traced function the
  FMUs compute their variables with, per output element: on which argument elements it
  depends and, for the arguments that vary in continuous time (states, inputs, time), how
  (the FMI ``dependenciesKind``: ``constant`` when the derivative is a number, ``fixed``
  when it depends on data worked out from the parameters only, else ``dependent``).
  :mod:`asteroid_hover.fmu.structure` composes them into the model descriptions'
  ``ModelStructure``.
"""

from __future__ import annotations

import json
import random
from typing import Any, Sequence

import mpmath
import sympy as sp

from ..core import components, controllers
from .jacobians import DifferentiableOps
from .layout import CONTROLLER_DATA, MODEL_CONSTANTS
from .symbolic import Function, _controller, _model, _vec

__all__ = ["GuardedSqrt", "GuardedOps", "functions", "structure", "TRACED"]


class GuardedSqrt(sp.Function):
    """sqrt(q) (printed so) whose derivative is 0 at q <= 0: the subgradient of a norm at 0."""

    def fdiff(self, argindex: int = 1) -> Any:
        q = self.args[0]
        return sp.Piecewise((1 / (2 * sp.sqrt(q)), q > 0), (0.0, True))

    def _ccode(self, printer: Any) -> str:  # sympy's C printers call it by this name
        return f"sqrt({printer._print(self.args[0])})"


class GuardedOps(DifferentiableOps):
    """:class:`~.jacobians.DifferentiableOps` whose square root and max-abs differentiate everywhere:
    :class:`GuardedSqrt`, and max |x_i| as the |x_m| of the argmax m."""

    sqrt = GuardedSqrt

    @staticmethod
    def max_abs(values: Sequence[Any]) -> Any:
        """max_i |values_i| as one flat piecewise expression over the argmax (the first at a tie)."""
        a = [sp.Abs(v) for v in values]
        return sp.Piecewise(*[(a[i], sp.And(*[a[i] >= a[j] for j in range(len(a)) if j != i]))
                              for i in range(len(a) - 1)], (a[-1], True))


GOPS = GuardedOps()

#: The traced functions (by their C name in :mod:`.symbolic`) the FMUs compute their variables
#: with, and which of their arguments vary in continuous time; the others are worked out from
#: the parameters once.  The ``_at_start`` ones are compositions, so that a term that vanishes
#: identically in the composition does not count: ``ah_initial_state_at_body`` is
#: ah_initial_state at z_e = ah_equilibrium_state(k, n, R_e) (eq 67's offsets about z_e);
#: ``ah_rhs_at_start`` and ``ah_plant_outputs_at_start`` are eq 9 and the derived outputs at that
#: initial state; ``ah_control_robust_at_start`` is ah_control_robust with its internal states
#: x = ah_robust_initial_state(z), as before the first step.  The forces' (:func:`.forces.structure_functions`):
#: the environment's data from the parameters, the Sun at the time, the wrench at a Sun given (``sun``: s_A, d)
#: and at the Sun inputs as they come (``ah_environment_wrench_held``).
TRACED = {
    "ah_model_constants": (), "ah_synchronous_radius": (), "ah_radial_balance": ("r",),
    "ah_equilibrium_state": (), "ah_initial_state_at_body": (), "ah_rhs": ("z", "u"), "ah_plant_outputs": ("z",),
    "ah_rhs_at_start": ("u",), "ah_plant_outputs_at_start": (),
    "ah_control_none": ("t", "z"), "ah_control_paper": ("t", "z"), "ah_control_damping": ("t", "z"),
    "ah_control_robust": ("t", "z", "x"), "ah_control_robust_at_start": ("t", "z"),
    "ah_robust_initial_state": ("z",), "ah_energy_error": ("z",), "ah_casimir_residual": ("z",),
    "ah_environment_setup": (), "ah_sun_direction": ("t",), "ah_environment_wrench": ("z", "sun"),
    "ah_environment_wrench_held": ("z", "sun"),
}


def _jacobian(outputs: Sequence[Any], variables: Sequence[sp.Symbol]) -> list[Any]:
    return [sp.diff(f, v) for f in outputs for v in variables]


def functions(traced: Sequence[Function]) -> list[Function]:
    """The generated functions of the FMUs' directional derivatives (see the module docstring)."""
    K = f"const double k[{len(MODEL_CONSTANTS)}]"
    G = f"const double g[{sum(s for _, s in CONTROLLER_DATA.values())}]"
    model = _model()
    z, z_e = _vec("z", 18), _vec("z_e", 18)
    derived = components.derived_outputs(model, z_e, z, GOPS)
    ctrl = _controller(model, "robust")
    n_out = len(components.DERIVED_NAMES)
    return [
        Function("ah_plant_outputs_jacobian", f"d(ah_plant_outputs)/dz, row-major {n_out} x 18 (0 at the kink "
                 "of a norm).", (K, "const double z_e[18]", "const double z[18]"), tuple(_jacobian(derived, z))),
        Function("ah_energy_error_gradient", "d(F_C(z) - F_C(z_e))/dz (eqs 36, 39): the gradient of "
                 "ah_energy_error.", (K, G, "const double z[18]"),
                 tuple(_jacobian([_controller(model, "none").energy_error_components(z)], z))),
        Function("ah_robust_initial_state_jacobian", f"d(ah_robust_initial_state)/dz, row-major "
                 f"{len(controllers.ROBUST_STATE_NAMES)} x 18.", (K, G, "const double z[18]"),
                 tuple(_jacobian(ctrl.initial_state_components(z), z))),
    ]


#: Non-smooth functions: a known inside one of them enters without a constant factor (and
#: differentiating through them is slow: the control laws' limits).
_NON_SMOOTH = (sp.Min, sp.Max, sp.Piecewise, sp.Abs, sp.Heaviside)
#: The identically-zero test: a known moves the expression by less than _ZERO (relative) when
#: it moves by _STEP, at random points, computed with this many digits.  Relative to the whole
#: expression: a term 1e30 smaller than the others still shows (the forces' wrench: the tide's
#: terms beside SRP's, whose AU^2 is ~1e22 at the random points), and a cancellation's round-off,
#: 1e-60 of its terms, does not.
_DIGITS, _POINTS, _STEP, _ZERO = 60, 2, 1e-8, 1e-40


class _Probe:
    """One smooth expression evaluated at random points with 60 digits (mpmath), to tell a
    dependency from terms that cancel identically: a derivative that is not identically 0
    moves the value by ~1e-8 f' for a step of 1e-8, one that is moves it by round-off
    (~1e-60).  Random points make an accidental zero improbable (Schwartz-Zippel)."""

    def __init__(self, expr: Any) -> None:
        self.symbols = sorted(expr.free_symbols, key=str)
        self.f = sp.lambdify(self.symbols, expr, modules="mpmath")
        rng = random.Random(20260)
        with mpmath.workdps(_DIGITS):
            self.points = [[mpmath.mpf(rng.uniform(0.5, 2.0)) for _ in self.symbols] for _ in range(_POINTS)]
            self.values = [self.f(*p) for p in self.points]

    def moves(self, v: sp.Symbol) -> bool:
        if v not in self.symbols:
            return False
        i = self.symbols.index(v)
        with mpmath.workdps(_DIGITS):
            for p, base in zip(self.points, self.values):
                q = list(p)
                q[i] += _STEP
                if abs(self.f(*q) - base) > _ZERO * (1 + abs(base)):
                    return True
        return False


def _smooth_parts(a: Any) -> list[Any]:
    """The arguments of a non-smooth function as expressions: a branch's value and its
    condition's sides (lhs - rhs of each relation)."""
    if isinstance(a, sp.core.relational.Relational):
        return [a.lhs - a.rhs]
    if isinstance(a, sp.logic.boolalg.BooleanAtom):
        return []
    if isinstance(a, (sp.logic.boolalg.BooleanFunction, sp.functions.elementary.piecewise.ExprCondPair)) \
            or isinstance(a, _NON_SMOOTH):
        return [p for arg in a.args for p in _smooth_parts(arg)]
    return [a]


def _pieces(expr: Any) -> list[Any]:
    """The smooth pieces of ``expr``: itself with its outermost non-smooth functions (a minimum,
    a branch) replaced by symbols of their own, then the same of each such function's
    arguments and branch conditions' sides.  ``expr`` depends on a symbol if one of its pieces
    does: sound for every branch, not only those the random points take."""
    atoms = sorted(expr.atoms(*_NON_SMOOTH), key=sp.default_sort_key)
    outer = [a for a in atoms if not any(b != a and b.has(a) for b in atoms)]
    stand_in = {a: sp.Symbol(f"_piece{i}", real=True) for i, a in enumerate(outer)}
    out = [expr.xreplace(stand_in)]
    for a in outer:
        out += [p for part in _smooth_parts(a) for p in _pieces(part)]
    return out


def _kind(expr: Any, v: sp.Symbol, varying: set[sp.Symbol], probes: list[_Probe]) -> str | None:
    """How ``expr`` depends on ``v``: None (not at all), constant, fixed or dependent.
    ``probes``: the expression's smooth pieces (itself when it is smooth).

    ``v`` can appear in the expression without a dependency (terms that cancel identically:
    the triad in eq 9's torque, the rotation of eq 67's offsets in the Casimirs)."""
    if not any(p.moves(v) for p in probes):
        return None
    if v not in varying:
        return "dependent"  # a data argument: its kind does not matter
    if len(probes) > 1 and any(v in a.free_symbols for a in expr.atoms(*_NON_SMOOTH)):
        return "dependent"
    d = sp.diff(expr, v)
    if d.is_number:
        return "constant"
    return "dependent" if d.free_symbols & varying else "fixed"


def _entry(expr: Any, varying_args: tuple[str, ...], present: set[sp.Symbol]) -> dict[str, Any]:
    """One output's dependencies; ``present``: the symbols the C computes it with (more than
    the expression's own when it is a composition whose terms sympy cancelled)."""
    expr = sp.sympify(expr)
    symbols = expr.free_symbols
    varying = {s for s in symbols if str(s).split("[")[0] in varying_args}
    probes = [_Probe(p) for p in _pieces(expr)] if symbols else []
    kinds = {str(v): _kind(expr, v, varying, probes) for v in symbols}
    deps = {v for v, k in kinds.items() if k is not None}
    return {"vars": {str(v): kinds[str(v)] for v in sorted(varying, key=str) if kinds[str(v)] is not None},
            "data": sorted(str(v) for v in symbols - varying if kinds[str(v)] is not None),
            "cancelled": sorted({str(v) for v in present} - deps)}


def structure(traced: Sequence[Function], digest: str) -> str:
    """``c/ah_structure.json``: for each function of :data:`TRACED`, per output element, the
    continuous-time arguments it depends on with their dependency kind (``vars``), the data
    arguments it depends on (``data``), and the arguments the C computes it with that cancel
    identically (``cancelled``: their change moves the C's result by round-off only)."""
    fn = {f.name: f for f in traced}
    present = {f.name: [sp.sympify(e).free_symbols for e in f.outputs] for f in traced}

    def composed(name: str, *inner: tuple[str, str, int]) -> Function:
        at, touched = {}, {}
        for function, symbol, n in inner:
            at.update(zip(_vec(symbol, n), fn[function].outputs))
            touched.update(zip(_vec(symbol, n), present[function]))
        outer = [sp.sympify(e) for e in fn[name].outputs]
        present[f"{name}:{inner}"] = [set().union(e.free_symbols - set(at), *(touched[s] for s in e.free_symbols
                                                                            if s in at)) for e in outer]
        return Function(f"{name}:{inner}", "", (), tuple(e.xreplace(at) for e in outer))

    body = ("ah_equilibrium_state", "z_e", 18)
    composites = {
        "ah_initial_state_at_body": ("ah_initial_state", body),
        "ah_rhs_at_start": ("ah_rhs", ("ah_initial_state_at_body", "z", 18)),
        "ah_plant_outputs_at_start": ("ah_plant_outputs", ("ah_initial_state_at_body", "z", 18), body),
        "ah_control_robust_at_start": ("ah_control_robust", ("ah_robust_initial_state", "x",
                                                             len(controllers.ROBUST_STATE_NAMES))),
    }
    for name, (outer, *inner) in composites.items():
        f = composed(outer, *inner)
        fn[name], present[name] = f, present[f.name]
    out = {name: [_entry(e, varying, p) for e, p in zip(fn[name].outputs, present[name])]
           for name, varying in TRACED.items()}
    return json.dumps({"generated_from_sha256": digest, "functions": out}, indent=1, sort_keys=True) + "\n"
