"""The compiled closed loop's right-hand side, fused: one traced expression list per law.

``ah_loop.c`` integrates y = [z (18), int |T| dt, int |F| dt, x] with

    y' = [f(k_plant, z, u), |T|, |F|, X(k_ctrl, g, s, x, u)],   u = sat(law(k_ctrl, g, t, s, x)),
    s = sensed(z) (or z itself),

the chain of ``ah_sensed_state``, ``ah_control_<law>``, ``ah_rhs``, ``ah_effort`` and
``ah_robust_state_rates``.  Here the same core functions run on sympy symbols as one
list of expressions (plant, sensors, law, saturation, effort, observers), so that one
common-subexpression pass sees all of it (the plant and a controller reading z exactly
share the position's powers, the saturation and the effort share |T|^2).  Nothing here
states an equation: every expression comes from :mod:`asteroid_hover.core`, as in
:mod:`.symbolic`.

What does not change over a controller sample (the constants of the plant and of the
controller, the controller's data, the sensor data, the noise of the sample) is an input
of the *prepare* function, and each subexpression of those alone is computed there once,
into ``c``; the right-hand side reads ``c``, t and y (:func:`split_constant`).

The plant's gravity enters eq 9 only through ``Model._potential_gradient`` (dV/d(alpha,
beta, gamma, R), eqs 7, 10-11), and the controller's through its model's H and eq 9.  With
``fields`` the loop is traced on :func:`.fields.field_model` models instead of eq 7's: the
plant's, the controller's or both read U and its derivatives at their field points
(:mod:`.fields`), which ``ah_loop.c`` evaluates in the case's fields (a truth field's kernel)
before it calls the right-hand side; a point that depends on the per-sample inputs only (the
robust law's commanded pose) is evaluated once per sample, before the prepare function.
``plant_rhs`` traces another plant altogether (:mod:`.forces`: eq 9 with the Sun's tide and
SRP at time t, whose data ``env`` is a per-sample input as well, :data:`FORCED_ARRAYS`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import sympy as sp

from ..core import controllers, effort, sensing
from .fields import MODELS, field_model, split_points
from .layout import SENSOR_DATA
from .symbolic import SYM, _controller, _model, _vec

__all__ = ["LoopFunction", "loop_outputs", "loop_functions", "sees_controller_field", "split_constant",
           "CONSTANT_ARRAYS", "FORCED_ARRAYS", "FIELD_COMBOS"]

#: The per-sample inputs of a fused loop (the arrays of its prepare function): the true plant's
#: constants, the controller's (nominal) constants, the controller data g, the sensor data s, the
#: noise normals of the sample and their 1-sigma, and the field data of the points fixed over a
#: sample (``fdc``).
CONSTANT_ARRAYS = ("kp", "kc", "g", "s", "normals", "sigma", "fdc")
#: Which models have a truth field, by the index of ah_loop.h's kernel table: (plant, controller).
FIELD_COMBOS = ((False, False), (True, False), (False, True), (True, True))
#: The per-sample inputs the loops with the environment add (:mod:`.forces`): its data.
FORCED_ARRAYS = ("env",)


@dataclass(frozen=True)
class LoopFunction:
    """The fused right-hand side of one law, reading z exactly or through the sensors.

    Attributes
    ----------
    law : str
        A key of :data:`asteroid_hover.core.controllers.LAW_CODES`.
    sensed : bool
        The controller reads ``sensing.sensed_components`` of z (with the sample's noise), else z.
    outputs : tuple
        dy, one expression per component of y (20, or 28 for the robust law).
    """

    law: str
    sensed: bool
    outputs: tuple[Any, ...]
    fields: tuple[bool, bool] = (False, False)

    @property
    def name(self) -> str:
        suffix = {(False, False): "", (True, False): "_pf", (False, True): "_cf", (True, True): "_pcf"}[self.fields]
        return (f"{self.law}_sensed" if self.sensed else self.law) + suffix


def loop_outputs(law: str, sensed: bool, fields: tuple[bool, bool] = (False, False),
                 plant_rhs: Callable[[Any, Sequence[Any], Sequence[Any]], Sequence[Any]] | None = None
                 ) -> tuple[Any, ...]:
    """dy of the closed loop of ``law`` on the symbols y[i], t and the arrays of :data:`CONSTANT_ARRAYS`.

    ``fields``: whether the plant's and the controller's models are in a truth field (their field
    values at their points, :func:`.fields.field_model`), else eq 7's (degree 2).
    ``plant_rhs``: the plant's right-hand side ``plant_rhs(t, z, u)`` instead of eq 9 of the plant's model.
    """
    plant = field_model("kp", MODELS[0]) if fields[0] else _model("kp")
    nominal = field_model("kc", MODELS[1]) if fields[1] else _model("kc")
    ctrl = _controller(nominal, law)
    n_x = len(controllers.ROBUST_STATE_NAMES) if law == "robust" else 0
    y = _vec("y", 20 + n_x)
    t = sp.Symbol("t", real=True)
    z, x = y[:18], (y[20:] if n_x else None)
    seen = z
    if sensed:
        s = _vec("s", sum(n for _, n in sensing.SENSOR_DATA))
        at = {name: offset for name, (offset, _) in SENSOR_DATA.items()}
        noise = sensing.scaled_noise(_vec("normals", sensing.N_NOISE), _vec("sigma", sensing.N_NOISE))
        seen = list(sensing.sensed_components(z, s[at["inertia_ratio"]:at["inertia_ratio"] + 3], s[at["mass_ratio"]],
                                              s[at["inertia"]:at["inertia"] + 3], s[at["mass"]], noise))
    u = ctrl.control_components(t, seen, SYM, x)
    out = list(plant.rhs_list(z, u) if plant_rhs is None else plant_rhs(t, z, u)) + list(effort.effort_magnitudes(u, SYM))
    if n_x:
        out += list(ctrl.state_derivative_components(seen, x, u))
    return tuple(out)


def loop_functions(fields: tuple[bool, bool] = (False, False)) -> list[LoopFunction]:
    """The fused loops with the models of ``fields``: every law of ``LAW_CODES``, with and without sensors,
    in the order of the codes."""
    return [LoopFunction(law, sensed, loop_outputs(law, sensed, fields), fields)
            for law in sorted(controllers.LAW_CODES, key=controllers.LAW_CODES.get) for sensed in (False, True)]


def sees_controller_field(f: LoopFunction) -> bool:
    """Whether the controller of ``f`` reads its model's field (the laws whose u involve its potential)."""
    points, _ = split_points(f.outputs)
    return any(p.model == 1 for p in points)


def _is_constant(expr: Any) -> bool:
    """Whether ``expr`` depends on the per-sample inputs (or hoisted constants ``_c<i>``) alone."""
    return all(_constant_symbol(sym) for sym in expr.free_symbols)


def _constant_symbol(sym: Any) -> bool:
    name = str(sym)
    return name.split("[")[0] in CONSTANT_ARRAYS + FORCED_ARRAYS or name.startswith("_c")


def split_constant(outputs: Sequence[Any]) -> tuple[list[tuple[sp.Symbol, Any]], list[Any]]:
    """Hoist what only depends on the per-sample inputs out of ``outputs``.

    Every maximal subexpression free of t and y (a whole argument of a function, or the
    constant factors of a product, the constant terms of a sum, grouped as one) becomes a
    symbol ``_c<i>``.  Returns ``(definitions, outputs)``: the ``(_c<i>, expression)`` pairs
    and the outputs in terms of them.
    """
    defs: dict[Any, sp.Symbol] = {}
    constant: dict[Any, bool] = {}
    done: dict[Any, Any] = {}

    def is_constant(expr: Any) -> bool:
        if expr not in constant:
            constant[expr] = (_constant_symbol(expr) if expr.is_Symbol else True) if expr.is_Atom else \
                all(is_constant(a) for a in expr.args)
        return constant[expr]

    def name(expr: Any) -> Any:
        if expr.is_Atom:
            return expr
        if expr not in defs:
            defs[expr] = sp.Symbol(f"_c{len(defs)}", real=True)
        return defs[expr]

    def walk(expr: Any) -> Any:
        if expr.is_Atom:
            return expr
        if expr in done:
            return done[expr]
        if isinstance(expr, sp.Expr) and is_constant(expr):
            out = name(expr)
        elif isinstance(expr, (sp.Add, sp.Mul)):  # the terms of a sum or product are Expr
            const = [a for a in expr.args if is_constant(a)]
            rest = [walk(a) for a in expr.args if not is_constant(a)]
            if len(const) > 1 or (const and not const[0].is_Atom):
                const = [name(expr.func(*const))]
            out = expr.func(*const, *rest, evaluate=False)
        else:
            out = expr.func(*[walk(a) for a in expr.args])
        done[expr] = out
        return out

    out = [walk(e) for e in outputs]
    return [(sym, expr) for expr, sym in defs.items()], out
