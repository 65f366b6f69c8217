"""Print the traced model (:mod:`.symbolic`) as C: ``c/ah_equations.h`` and ``c/ah_equations.c``.

Deterministic: the same Python sources give the same bytes.  The header comment of
both files carries the sha256 of those sources (:data:`SOURCES`);
``tests/test_codegen.py`` regenerates them in memory and fails when the committed
files are stale.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Callable, Iterable, Sequence

import sympy as sp
from sympy.printing.c import C99CodePrinter

from .. import core
from ..core import (components, controllers, dop853_tableau, dynamics, equilibrium, fmu_parameters, integrator,
                   params, radau_tableau, rosenbrock_tableau, scenarios, sensing)
from ..core import params as core_params
from ..core.gravity import field as gravity_field
from . import C_DIR, closed_loop, fields, fmu_structure, forces, jacobians, layout, symbolic

__all__ = ["SOURCES", "GENERATED", "source_hash", "generate", "generate_loop", "generate_fields", "generate_forces",
           "write", "HEADER", "SOURCE", "STRUCTURE", "LOOP_HEADER", "LOOP_SOURCE", "FIELD_HEADER", "FIELD_SOURCE",
           "FORCES_HEADER", "FORCES_SOURCE"]

_CORE = Path(core.__file__).resolve().parent
_HERE = Path(__file__).resolve().parent
#: The Python files the generated C is traced from or takes data from (and the generator itself).
SOURCES = tuple(_CORE / f"{m}.py" for m in (
    "components", "controllers", "dop853_tableau", "dynamics", "effort", "equilibrium", "fmu_parameters",
    "integrator", "ops", "params", "radau_tableau", "rosenbrock_tableau", "scenarios", "sensing")) + tuple(
    _CORE / "gravity" / f"{m}.py" for m in ("field", "harmonics", "ellipsoid", "mutual")) + tuple(
    _HERE / f"{m}.py" for m in ("layout", "symbolic", "jacobians", "closed_loop", "fields", "fmu_structure", "generate",
                                "forces")) + tuple(
    _CORE / "environment" / f"{m}.py" for m in ("ephemeris", "forces", "plant"))
HEADER, SOURCE = C_DIR / "ah_equations.h", C_DIR / "ah_equations.c"
#: The fused closed loops of the compiled engine (:func:`generate_loop`).
LOOP_HEADER, LOOP_SOURCE = C_DIR / "ah_loop_rhs.h", C_DIR / "ah_loop_rhs.c"
#: The truth fields' kernels and the model functions in a field (:func:`generate_fields`).
FIELD_HEADER, FIELD_SOURCE = C_DIR / "ah_field_equations.h", C_DIR / "ah_field_equations.c"
#: The forces beyond gravity and the fused loops with them (:func:`generate_forces`).
FORCES_HEADER, FORCES_SOURCE = C_DIR / "ah_forces.h", C_DIR / "ah_forces.c"
#: The dependencies of the traced functions the native FMUs compute their variables with
#: (.fmu_structure; the FMUs' ModelStructure), read by asteroid_hover.fmu.structure.
STRUCTURE = C_DIR / "ah_structure.json"


def source_hash() -> str:
    """sha256 over the names and contents of :data:`SOURCES`."""
    h = hashlib.sha256()
    for path in SOURCES:
        h.update(f"{path.parent.name}/{path.name}\n".encode())
        h.update(path.read_bytes())
    return h.hexdigest()


class _Sqrt(sp.Function):
    """sqrt(x), kept whole (sympy would merge it into the powers around it)."""


class _Recip(sp.Function):
    """1 / x, kept whole (its argument a :class:`_Sqrt`: one square root and one division per base)."""


class _Exp(sp.Function):
    """exp(x), kept whole (sympy would turn exp(e log b) back into b^e)."""


class _Log(sp.Function):
    """log(x), kept whole."""


def _half_integer(e: Any) -> bool:
    return e.is_Number and not e.is_Integer and float(2 * e).is_integer() and not float(e).is_integer()


def _lower(exprs: Sequence[Any], exp_log: bool = False) -> list[Any]:
    """Fewer transcendental calls, the same arithmetic to round-off.

    A base b with a negative half-integer power gets one ``sqrt(b)`` and one ``1/sqrt(b)``, and
    each of its negative powers b^(-n/2) becomes an integer power of the latter (b^-2.5 =
    (1/sqrt b)^5, b^-1 = (1/sqrt b)^2); a positive half-integer power is sqrt(b) b^k (exact
    where b = 0); the printer writes integer powers as products.  ``exp_log``: a power with a variable exponent, b^e, becomes
    exp(e log b) (log b is then a constant the fused loop computes once).
    """
    exprs = [sp.sympify(e) for e in exprs]
    bases = {p.base for e in exprs for p in e.atoms(sp.Pow) if _half_integer(p.exp) and p.exp < 0}
    done: dict[Any, Any] = {}

    def lower(e: Any) -> Any:
        if e.is_Atom:
            return e
        if e not in done:
            done[e] = _lowered(e)
        return done[e]

    def _lowered(e: Any) -> Any:
        args = [lower(a) for a in e.args]
        if not isinstance(e, sp.Pow):
            return e.func(*args)
        b, x = args
        if x.is_Number and (x.is_Integer or _half_integer(x)) and x < 0 and b in bases:
            return sp.Pow(_Recip(_Sqrt(b)), sp.Integer(int(-2 * float(x))))
        if x.is_Number and _half_integer(x) and x > 0:
            return _Sqrt(b) * sp.Pow(b, sp.Integer(int(float(x) - 0.5)))
        if exp_log and not x.is_Number:
            return _Exp(x * _Log(b))
        return sp.Pow(b, x)

    return [lower(e) for e in exprs]


class _Printer(C99CodePrinter):
    """C99 with the constants' full double precision (17 significant digits); integer powers as
    products (x^5 = ((x*x)*(x*x))*x: the compiler shares the x*x), the functions of :func:`_lower`."""

    def _print_Float(self, expr):  # noqa: N802 (sympy's naming)
        return repr(float(expr))

    def _product(self, base: str, n: int) -> str:
        if n == 1:
            return base
        half = self._product(base, n // 2)
        return f"({half}*{half})" if n % 2 == 0 else f"({half}*{half}*{base})" if n > 3 else f"({base}*{base}*{base})"

    def _print_Pow(self, expr):  # noqa: N802
        if expr.exp.is_Integer and 1 < abs(int(expr.exp)) <= 16:
            base = self.parenthesize(expr.base, 100)
            prod = self._product(base, abs(int(expr.exp)))
            return prod if expr.exp > 0 else f"(1.0/{prod})"
        return super()._print_Pow(expr)

    def _print__Sqrt(self, expr):  # noqa: N802
        return f"sqrt({self._print(expr.args[0])})"

    def _print__Recip(self, expr):  # noqa: N802
        return f"(1.0/{self.parenthesize(expr.args[0], 100)})"

    def _print__Exp(self, expr):  # noqa: N802
        return f"exp({self._print(expr.args[0])})"

    def _print__Log(self, expr):  # noqa: N802
        return f"log({self._print(expr.args[0])})"

    def _nested(self, name: str, args) -> str:
        out = self._print(args[0])
        for a in args[1:]:
            out = f"{name}({out}, {self._print(a)})"
        return out

    def _print_Min(self, expr):  # noqa: N802 (fmin inlined: it is a library call)
        return self._nested("ah_min", expr.args)

    def _print_Max(self, expr):  # noqa: N802
        return self._nested("ah_max", expr.args)

    def _print_CarlsonRF(self, expr):  # noqa: N802
        return f"ah_carlson_rf({', '.join(self._print(a) for a in expr.args)})"

    def _print_CarlsonRD(self, expr):  # noqa: N802
        return f"ah_carlson_rd({', '.join(self._print(a) for a in expr.args)})"


def _banner(digest: str) -> str:
    return ("/* GENERATED by asteroid_hover.codegen from the model's Python equations: do not edit.\n"
            " * Regenerate with `python -m asteroid_hover.codegen`.\n"
            f" * sha256 of the traced Python sources: {digest}\n */\n")


def _signature(f: symbolic.Function) -> str:
    args = list(f.args)
    if f.points:
        args.append(f"const double fd[{len(f.points) * fields.POINT_SIZE}]")
    if not f.returns_scalar:
        args.append(f"double out[{len(f.outputs)}]")
    return f"{'double' if f.returns_scalar else 'void'} {f.name}({', '.join(args)})"


def _body(f: symbolic.Function, printer: _Printer) -> str:
    repl, reduced = sp.cse(_lower(f.outputs), symbols=sp.numbered_symbols("x"))
    names = [a.split()[-1].split("[")[0].lstrip("*") for a in f.args]
    lines = [f"    (void){name};" for name in names]
    lines += [f"    const double {printer.doprint(s)} = {printer.doprint(e)};"
              for s, e in zip([s for s, _ in f.definitions], _lower([e for _, e in f.definitions]))]
    lines += [f"    const double {printer.doprint(s)} = {printer.doprint(e)};" for s, e in repl]
    if f.returns_scalar:
        lines.append(f"    return {printer.doprint(reduced[0])};")
    else:
        lines += [f"    out[{i}] = {printer.doprint(e)};" for i, e in enumerate(reduced)]
    return "\n".join(line.replace("\n", " ") for line in lines)


def _where(f: symbolic.Function, printer: _Printer) -> tuple[str, str]:
    """The declaration and definition of ``<name>_where``: the coordinates of f's field points."""
    n = len(f.points)
    sig = f"void {f.name}_where({', '.join(f.args)}, double r[{3 * n}])"
    repl, reduced = sp.cse(_lower([c for p in f.points for c in p.coords]), symbols=sp.numbered_symbols("x"))
    names = [a.split()[-1].split("[")[0].lstrip("*") for a in f.args]
    lines = [f"    (void){name};" for name in names]
    lines += [f"    const double {printer.doprint(s)} = {printer.doprint(e)};" for s, e in repl]
    lines += [f"    r[{i}] = {printer.doprint(e)};" for i, e in enumerate(reduced)]
    return sig + ";", sig + "\n{\n" + "\n".join(line.replace("\n", " ") for line in lines) + "\n}\n"


def _points_table(name: str, points: Sequence[Any]) -> tuple[str, str]:
    """The AhFieldPoint table of a function's (or a fused loop's) field points."""
    decl = f"extern const AhFieldPoint {name}[{max(1, len(points))}]"
    rows = ", ".join(f"{{{p.model}, {p.order}}}" for p in points) or "{0, 0}"
    return decl + ";", f"const AhFieldPoint {name}[{max(1, len(points))}] = {{{rows}}};"


def _array(name: str, values: Iterable[float], ctype: str = "double") -> tuple[str, str]:
    vals = list(values)
    decl = f"extern const {ctype} {name}[{len(vals)}]"
    return decl + ";", f"const {ctype} {name}[{len(vals)}] = {{{', '.join(repr(v) for v in vals)}}};"


def generate() -> tuple[str, str, str]:
    """The header, the C file and the structure (JSON), as text."""
    digest = source_hash()
    printer = _Printer()
    fns = symbolic.functions()
    fns += jacobians.functions(fns)
    fns += fmu_structure.functions(fns)
    h = [_banner(digest), "#ifndef AH_EQUATIONS_H", "#define AH_EQUATIONS_H", ""]
    c = [_banner(digest), "#include <math.h>", '#include "ah_equations.h"', ""]

    def define(name: str, value) -> None:
        h.append(f"#define {name} {value}")

    # fmin and fmax inlined (they are library calls), with their rule for a NaN (the other argument): the
    # native FMUs' outputs stay those of the fmin/fmax they had (tests/test_fuzz.py: the two kinds alike)
    h.append("/* fmin and fmax inlined: a NaN argument gives the other one. */")
    h.append("static inline double ah_min(double a, double b) { return (a < b || b != b) ? a : b; }")
    h.append("static inline double ah_max(double a, double b) { return (a > b || b != b) ? a : b; }")
    h.append("")
    h.append("/* Layouts of the arrays the functions take. */")
    define("AH_NP", len(layout.MODEL_PARAMETERS))
    for i, name in enumerate(layout.MODEL_PARAMETERS):
        define(f"AH_P_{name}", i)
    define("AH_NK", len(layout.MODEL_CONSTANTS))
    for i, name in enumerate(layout.MODEL_CONSTANTS):
        define(f"AH_K_{name}", i)
    define("AH_NG", sum(s for _, s in layout.CONTROLLER_DATA.values()))
    for name, (at, _) in layout.CONTROLLER_DATA.items():
        define(f"AH_G_{name}", at)
    define("AH_NS", sum(s for _, s in layout.SENSOR_DATA.values()))
    for name, (at, _) in layout.SENSOR_DATA.items():
        define(f"AH_S_{name}", at)
    h.append("")
    h.append("/* Data of the Python model (core.params, core.controllers, core.equilibrium, core.components, "
             "core.integrator, core.dop853_tableau, core.rosenbrock_tableau, core.radau_tableau, core.sensing). */")
    define("AH_N_LOOP_GAINS", len(params.LOOP_GAIN_INDICES))
    define("AH_N_FORCE_SWITCHES", len(params.FORCE_SWITCHES))
    for law, code in controllers.LAW_CODES.items():
        define(f"AH_LAW_{law.upper()}", code)
    define("AH_N_ROBUST_STATES", len(controllers.ROBUST_STATE_NAMES))
    define("AH_OBSERVER_STEP", repr(components.OBSERVER_STEP))
    define("AH_N_AXES", len(params.AXES))
    define("AH_ROOT_GRID_LOW", repr(equilibrium.ROOT_GRID_SPAN[0]))
    define("AH_ROOT_GRID_HIGH", repr(equilibrium.ROOT_GRID_SPAN[1]))
    define("AH_ROOT_GRID_SAMPLES", equilibrium.ROOT_GRID_SAMPLES)
    define("AH_ROOT_XTOL", repr(equilibrium.ROOT_XTOL))
    define("AH_ROOT_MAXITER", equilibrium.ROOT_MAXITER)
    define("AH_OFF_MANIFOLD", repr(components.OFF_MANIFOLD))
    define("AH_MAX_INTERNAL_STEPS", components.MAX_INTERNAL_STEPS)
    define("AH_N_STAGES", dop853_tableau.N_STAGES)
    define("AH_N_STAGES_EXTENDED", dop853_tableau.N_STAGES_EXTENDED)
    define("AH_INTERPOLATOR_POWER", dop853_tableau.INTERPOLATOR_POWER)
    for name in ("SAFETY", "MIN_FACTOR", "MAX_FACTOR", "ERROR_EXPONENT", "BETA", "STEP_EXPONENT", "ERR_OLD_FLOOR"):
        define(f"AH_{name}", repr(getattr(integrator, name)))   # DOP853's step-size controller
    define("AH_DENSE_STIFFNESS", repr(integrator.DENSE_HLAMB))
    ros = rosenbrock_tableau
    define("AH_ROS_N_STAGES", ros.N_STAGES)
    define("AH_ROS_ORDER", ros.ORDER)
    define("AH_ROS_GAMMA", repr(ros.GAMMA))
    define("AH_ROS_SAFETY", repr(ros.SAFETY))
    define("AH_ROS_MIN_FACTOR", repr(ros.MIN_FACTOR))
    define("AH_ROS_MAX_FACTOR", repr(ros.MAX_FACTOR))
    define("AH_ROS_ERROR_EXPONENT", repr(ros.ERROR_EXPONENT))
    rad = radau_tableau
    define("AH_RAD_N_STAGES", rad.N_STAGES)
    for name in ("MU_REAL", "ALPHA", "BETA", "SAFETY", "MIN_FACTOR", "MAX_FACTOR", "ERROR_EXPONENT", "KEEP_FACTOR",
                 "JACOBIAN_RATE"):
        define(f"AH_RAD_{name}", repr(getattr(rad, name)))
    define("AH_RAD_NEWTON_MAXITER", rad.NEWTON_MAXITER)
    define("AH_RAD_ERROR_ORDER", rad.ERROR_ORDER)
    h.append("/* The counter-based noise of core.sensing (splitmix64, Box-Muller). */")
    define("AH_N_NOISE", sensing.N_NOISE)
    for i, shift in enumerate(sensing.MIX_SHIFTS):
        define(f"AH_MIX_SHIFT{i + 1}", shift)
    for i, mult in enumerate(sensing.MIX_MULTIPLIERS):
        define(f"AH_MIX_MULT{i + 1}", f"0x{mult:016X}ULL")
    define("AH_COUNTER_STEP", f"0x{sensing.COUNTER_STEP:016X}ULL")
    define("AH_COMPONENT_STEP", f"0x{sensing.COMPONENT_STEP:016X}ULL")
    define("AH_TWO_PI", repr(sensing._TWO_PI))
    h.append("")
    arrays = [
        _array("ah_axis_directions", [x for a in params.AXES for x in equilibrium.AXIS_DIRECTIONS[a].tolist()]),
        _array("ah_state_scale", components.STATE_SCALE.tolist()),
        _array("ah_dop853_a", dop853_tableau.A.ravel().tolist()),
        _array("ah_dop853_b", dop853_tableau.B.tolist()),
        _array("ah_dop853_c", dop853_tableau.C.tolist()),
        _array("ah_dop853_e3", dop853_tableau.E3.tolist()),
        _array("ah_dop853_e5", dop853_tableau.E5.tolist()),
        _array("ah_dop853_a_extra", dop853_tableau.A_EXTRA.ravel().tolist()),
        _array("ah_dop853_c_extra", dop853_tableau.C_EXTRA.tolist()),
        _array("ah_dop853_d", dop853_tableau.D.ravel().tolist()),
        _array("ah_ros_a", ros.A.ravel().tolist()),
        _array("ah_ros_c", ros.C.ravel().tolist()),
        _array("ah_ros_nodes", ros.NODES.tolist()),
        _array("ah_ros_d", ros.D.tolist()),
        _array("ah_ros_m", ros.M.tolist()),
        _array("ah_ros_e", ros.E.tolist()),
        _array("ah_ros_h", ros.H.ravel().tolist()),
        *(_array(f"ah_rad_{name.lower()}", getattr(rad, name).ravel().tolist())
          for name in ("NODES", "T", "TI", "E", "P")),
    ]
    names = [("ah_state_names", dynamics.STATE_NAMES), ("ah_input_names", components.INPUT_NAMES),
             ("ah_derived_names", components.DERIVED_NAMES),
             ("ah_initial_state_names", fmu_parameters.INITIAL_STATE_NAMES),
             ("ah_reference_state_names", fmu_parameters.REFERENCE_STATE_NAMES),
             ("ah_controller_output_names", components.CONTROLLER_OUTPUT_NAMES),
             ("ah_gain_names", tuple(fmu_parameters.GAIN_PARAMETERS)),
             ("ah_sun_input_names", fmu_parameters.SUN_INPUT_NAMES), ("ah_force_switch_names", params.FORCE_SWITCHES),
             ("ah_model_parameter_names", layout.MODEL_PARAMETERS)]
    for name, values in names:
        arrays.append((f"extern const char *const {name}[{len(values)}];",
                       f"const char *const {name}[{len(values)}] = {{"
                       + ", ".join(f'"{v}"' for v in values) + "};"))
    h += [decl for decl, _ in arrays] + [""]
    c += [defn for _, defn in arrays] + [""]
    # The parameter checks: the range rules of core.params.RULES that the FMU parameters use,
    # and the tables of core.fmu_parameters (PLANT_RULES, CONTROLLER_RULES) referring to them.
    tables = (("plant", fmu_parameters.PLANT_RULES), ("controller", fmu_parameters.CONTROLLER_RULES))
    used = sorted({rule for _, rules in tables for _, _, rule in rules})
    h.append("/* The range rules of core.params.RULES the FMU parameters use (a value passes when it is finite,\n"
             " * > or >= low and < or <= high; the error reads \"<label>: must be <message>, got <value>\"),\n"
             " * and the checks of core.fmu_parameters in order (explicit_state: only when use_offsets is 0). */")
    for i, rule in enumerate(used):
        define(f"AH_RANGE_{rule.replace('.', '_').upper()}", i)
    define("AH_N_RANGES", len(used))
    define("AH_CASIMIR_TOLERANCE", repr(scenarios.CASIMIR_TOLERANCE))
    h.append("typedef struct { const char *field; double low, high; int low_open, high_open; const char *message; } "
             "AhRange;")
    h.append("typedef struct { const char *parameter; const char *label; int range; int explicit_state; } AhRule;")
    h.append(f"extern const AhRange ah_ranges[{len(used)}];")
    c.append(f"const AhRange ah_ranges[{len(used)}] = {{\n" + ",\n".join(
        f'    {{"{r.field}", {float(r.low)!r}, {float(r.high)!r}, {int(r.low_open)}, {int(r.high_open)}, '
        f'"{r.message}"}}' for r in (params.RULES[k] for k in used)) + "\n};")
    for kind, rules in tables:
        define(f"AH_N_{kind.upper()}_RULES", len(rules))
        h.append(f"extern const AhRule ah_{kind}_rules[{len(rules)}];")
        c.append(f"const AhRule ah_{kind}_rules[{len(rules)}] = {{\n" + ",\n".join(
            f'    {{"{n}", "{label}", AH_RANGE_{rule.replace(".", "_").upper()}, {int(rule == "initial.state")}}}'
            for n, label, rule in rules) + "\n};")
    h.append("")
    c.append("")
    for f in fns:
        h.append(f"/* {f.doc} */")
        h.append(_signature(f) + ";")
        c.append(f"/* {f.doc} */")
        c.append(_signature(f) + "\n{\n" + _body(f, printer) + "\n}\n")
    h += ["", "#endif", ""]
    return "\n".join(h), "\n".join(c), fmu_structure.structure(fns + forces.structure_functions(), digest)


@dataclass(frozen=True)
class _FusedParts:
    """The printed parts of one fused loop (:func:`_fused`)."""

    n_c: int                        # constants c
    prepare: str                    # bodies
    rhs: str
    const_where: str                # the coordinates of the points fixed over a sample (from the inputs)
    where: str                      # the coordinates of the other points (from c, t, y)
    const_points: tuple[Any, ...]
    points: tuple[Any, ...]


def _voids(names: Sequence[str], used: set[str]) -> list[str]:
    return [f"    (void){name};" for name in names if name not in used]


def _bases(exprs: Iterable[Any]) -> set[str]:
    return {str(a).split("[")[0] for e in exprs for a in e.free_symbols}


def _fused(f: closed_loop.LoopFunction, printer: _Printer, forced: bool = False) -> _FusedParts:
    """The prepare, right-hand-side and field-point bodies of one fused loop (``forced``: a loop of
    :mod:`.forces`, whose prepare function takes the environment data and its rhs the Sun)."""
    constant_args = lambda args: all(closed_loop._constant_symbol(a) for c in args for a in c.free_symbols)  # noqa: E731
    const_points, outputs = fields.split_points(f.outputs, "fdc", keep=constant_args)
    points, outputs = fields.split_points(outputs, "fd")
    coords = [c for p in points for c in p.coords]
    lowered = _lower([*coords, *outputs], exp_log=True)
    defs, split = closed_loop.split_constant(lowered)
    where_exprs, outputs = split[:len(coords)], split[len(coords):]
    repl, reduced = sp.cse(outputs, symbols=sp.numbered_symbols("x"))
    w_repl, w_reduced = sp.cse(where_exprs, symbols=sp.numbered_symbols("x"))
    # the constants the right-hand side reads: the hoisted subexpressions and the inputs it uses as they are
    read = [*reduced, *(r for _, r in repl), *w_reduced, *(r for _, r in w_repl)]
    used = sorted({a for e in read for a in e.free_symbols if closed_loop._constant_symbol(a)}, key=sp.default_sort_key)
    index = {a: sp.Symbol(f"c[{i}]", real=True) for i, a in enumerate(used)}
    value = dict(defs)
    prep_repl, prep = sp.cse([value.get(a, a) for a in used], symbols=sp.numbered_symbols("x"))
    prepare = [f"    const double {printer.doprint(s)} = {printer.doprint(e)};" for s, e in prep_repl]
    prepare += [f"    c[{i}] = {printer.doprint(e)};" for i, e in enumerate(prep)]
    body = [f"    const double {printer.doprint(s)} = {printer.doprint(e.xreplace(index))};" for s, e in repl]
    body += [f"    dy[{i}] = {printer.doprint(e.xreplace(index))};" for i, e in enumerate(reduced)]
    where = [f"    const double {printer.doprint(s)} = {printer.doprint(e.xreplace(index))};" for s, e in w_repl]
    where += [f"    r[{i}] = {printer.doprint(e.xreplace(index))};" for i, e in enumerate(w_reduced)]
    cw_repl, cw_reduced = sp.cse(_lower([c for p in const_points for c in p.coords]), symbols=sp.numbered_symbols("x"))
    const_where = [f"    const double {printer.doprint(s)} = {printer.doprint(e)};" for s, e in cw_repl]
    const_where += [f"    r[{i}] = {printer.doprint(e)};" for i, e in enumerate(cw_reduced)]
    args = {str(a).split("[")[0] for a in used} | _bases(e for _, e in defs)
    rhs_names = _bases(reduced) | _bases(e for _, e in repl)
    where_names = _bases(w_reduced) | _bases(e for _, e in w_repl)
    cw_names = _bases(cw_reduced) | _bases(e for _, e in cw_repl)
    return _FusedParts(
        len(used), "\n".join(_voids(closed_loop.CONSTANT_ARRAYS + (closed_loop.FORCED_ARRAYS if forced else ()), args)
                             + prepare),
        "\n".join(_voids(("t", "y", "sun", "fd") if forced else ("t", "y", "fd"), rhs_names) + body),
        "\n".join(_voids(closed_loop.CONSTANT_ARRAYS[:-1], cw_names) + const_where),
        "\n".join(_voids(("c", "t", "y"), where_names) + where), tuple(const_points), tuple(points))


def _loop_variants(loop_functions: Callable[[tuple[bool, bool]], list[closed_loop.LoopFunction]]
                   = closed_loop.loop_functions, combos: Sequence[tuple[bool, bool]] = closed_loop.FIELD_COMBOS
                   ) -> list[tuple[tuple[bool, bool], list[closed_loop.LoopFunction]]]:
    """The fused loops (``loop_functions``) of each entry of ``combos`` (a prefix of FIELD_COMBOS); a law
    whose controller does not read its model's field is the same function with or without it (the
    earlier entry's)."""
    out: list[tuple[tuple[bool, bool], list[closed_loop.LoopFunction]]] = []
    done: dict[tuple[bool, bool], list[closed_loop.LoopFunction]] = {}
    for combo in combos:
        fns = loop_functions(combo)
        if combo[1]:
            same = done[(combo[0], False)]
            fns = [f if closed_loop.sees_controller_field(f) else g for f, g in zip(fns, same)]
        done[combo] = fns
        out.append((combo, fns))
    return out


def _kernel_table(variants: list[tuple[tuple[bool, bool], list[closed_loop.LoopFunction]]], printer: _Printer,
                  forced: bool = False) -> tuple[list[str], list[str]]:
    """The header lines (sizes, types, the table's declaration) and the source lines (the functions, the
    table) of the fused loops of ``variants``: ``ah_loop_kernels`` (AhLoopKernel), or with ``forced``
    ``ah_forced_kernels`` (AhForcedKernel: the prepare functions take the environment data env, the
    right-hand sides the Sun sun = (s_A, d) at t)."""
    P, T, table = ("AH_FORCED", "AhForced", "ah_forced_kernels") if forced else ("AH_LOOP", "AhLoop", "ah_loop_kernels")
    unique = {f.name: f for _, fns in variants for f in fns}
    parts = {name: _fused(f, printer, forced) for name, f in unique.items()}
    n_c = max(p.n_c for p in parts.values())
    n_points = max(1, max(max(len(p.points), len(p.const_points)) for p in parts.values()))
    n_laws = len(variants[0][1]) // 2
    inputs = ("const double kp[AH_NK], const double kc[AH_NK], const double g[AH_NG], const double s[AH_NS], "
              "const double normals[AH_N_NOISE], const double sigma[AH_N_NOISE]")
    env, sun = (", const double env[AH_NENV]", ", const double sun[4]") if forced else ("", "")
    prep_args = inputs + env + f", const double fdc[{n_points} * AH_POINT_SIZE], double c[{P}_NC]"
    rhs_args = (f"const double c[{P}_NC], double t, const double *y{sun}, const double fd[{n_points} * AH_POINT_SIZE], "
                "double *dy")
    where_args = f"const double c[{P}_NC], double t, const double *y, double r[{n_points} * 3]"
    const_where_args = inputs + f", double r[{n_points} * 3]"
    h = [f"#define {P}_NC {n_c}", f"#define {P}_MAX_POINTS {n_points}", f"#define {P}_FIELD_BLOCKS {len(variants)}",
         f"typedef void (*{T}Prepare)({prep_args});",
         f"typedef void (*{T}Rhs)({rhs_args});",
         f"typedef void (*{T}Where)({where_args});",
         f"typedef void (*{T}ConstWhere)({const_where_args});",
         f"typedef struct {{\n    {T}Prepare prepare;\n    {T}Rhs rhs;\n    int ny;\n"
         f"    {T}ConstWhere const_where;\n    int n_const;\n    const AhFieldPoint *const_points;\n"
         f"    {T}Where where;\n    int n_points;\n    const AhFieldPoint *points;\n}} {T}Kernel;",
         "/* [truth fields: 0 none, 1 the plant's, 2 the controller's model's, 3 both][law code]\n"
         " * [0: z read exactly, 1: sensed] */",
         f"extern const {T}Kernel {table}[{len(variants)}][{n_laws}][2];"]
    c = []
    for name, f in unique.items():
        p = parts[name]
        what = f"Law {f.law!r}, {'sensed' if f.sensed else 'reading z'}" + (
            f", truth fields: {', '.join(m for m, on in zip(('plant', 'controller'), f.fields) if on)}"
            if any(f.fields) else "") + (", with the environment" if forced else "")
        c.append(f"/* {what}: the {p.n_c} constants. */")
        c.append(f"static void prepare_{name}({prep_args})\n{{\n{p.prepare}\n}}\n")
        c.append(f"/* {what}: dy ({len(f.outputs)}). */")
        c.append(f"static void rhs_{name}({rhs_args})\n{{\n{p.rhs}\n}}\n")
        if p.points:
            c.append(f"/* {what}: its {len(p.points)} field points. */")
            c.append(_points_table(f"points_{name}", p.points)[1].replace("const AhFieldPoint", "static const AhFieldPoint"))
            c.append(f"static void where_{name}({where_args})\n{{\n{p.where}\n}}\n")
        if p.const_points:
            c.append(f"/* {what}: its {len(p.const_points)} field points fixed over a sample. */")
            c.append(_points_table(f"const_points_{name}", p.const_points)[1]
                     .replace("const AhFieldPoint", "static const AhFieldPoint"))
            c.append(f"static void const_where_{name}({const_where_args})\n{{\n{p.const_where}\n}}\n")

    def entry(f: closed_loop.LoopFunction) -> str:
        p = parts[f.name]
        cw = (f"const_where_{f.name}, {len(p.const_points)}, const_points_{f.name}" if p.const_points
              else "NULL, 0, NULL")
        w = f"where_{f.name}, {len(p.points)}, points_{f.name}" if p.points else "NULL, 0, NULL"
        return f"{{prepare_{f.name}, rhs_{f.name}, {len(f.outputs)}, {cw}, {w}}}"

    blocks = []
    for _, fns in variants:
        rows = [f"        {{{entry(fns[i])},\n         {entry(fns[i + 1])}}}" for i in range(0, len(fns), 2)]
        blocks.append("    {\n" + ",\n".join(rows) + "\n    }")
    c.append(f"const {T}Kernel {table}[{len(variants)}][{n_laws}][2] = {{\n" + ",\n".join(blocks) + "\n};\n")
    return h, c


def generate_loop() -> tuple[str, str]:
    """The fused closed loops (:mod:`.closed_loop`): ``c/ah_loop_rhs.h`` and ``c/ah_loop_rhs.c``, as text."""
    digest = source_hash()
    types, code = _kernel_table(_loop_variants(), _Printer())
    h = [_banner(digest), "#ifndef AH_LOOP_RHS_H", "#define AH_LOOP_RHS_H", "", '#include "ah_equations.h"',
         '#include "ah_field_equations.h"', "",
         "/* The fused closed loops (codegen/closed_loop.py): for each law, reading z exactly or through the\n"
         " * sensors, a prepare function (the per-sample inputs: the plant's constants kp, the controller's kc,\n"
         " * its data g, the sensor data s, the noise normals and sigma, the field data fdc of the points fixed\n"
         " * over a sample; into the constants c) and the right-hand side dy = f(c, t, y, fd) of ah_loop.h's y.\n"
         " * With truth fields (the plant's, the controller's model's) the kernel lists its field points: those\n"
         " * fixed over a sample (const_where: their coordinates from the inputs; evaluated into fdc before\n"
         " * prepare) and the others (where: from c, t, y; evaluated into fd before each rhs). */",
         *types, "", "#endif", ""]
    c = [_banner(digest), "#include <math.h>", "#include <stddef.h>", '#include "ah_loop_rhs.h"', "", *code]
    return "\n".join(h), "\n".join(c)


def generate_fields() -> tuple[str, str]:
    """The truth fields' kernels and the model functions in a field (:mod:`.fields`):
    ``c/ah_field_equations.h`` and ``c/ah_field_equations.c``, as text."""
    digest = source_hash()
    printer = _Printer()
    kernels, models = fields.kernel_functions(), fields.model_functions()
    n_degrees = sum(f.name.startswith("ah_solid_harmonics_") for f in kernels) - 1   # all but the start
    h = [_banner(digest), "#ifndef AH_FIELD_EQUATIONS_H", "#define AH_FIELD_EQUATIONS_H", "",
         "/* The field data of a point (codegen/fields.py): U and its derivatives to the fourth order (the\n"
         " * components of core.gravity.field.COMPONENTS, orders 0-4), of the field and then of its inertia\n"
         " * field (the field itself, or the point mass of the paper's truncation). */"]
    h += [f"#define AH_FIELD_NC {fields.FIELD_NC}", f"#define AH_POINT_SIZE {fields.POINT_SIZE}",
          "/* The gravity models (core.params.GRAVITY_MODELS; the plant FMU's parameter gravity_model). */"]
    h += [f"#define AH_GRAVITY_{name.upper()} {i}" for i, name in enumerate(core_params.GRAVITY_MODELS)]
    h += ["/* The harmonics' largest degree (core.gravity.harmonics.MAX_DEGREE) and the recursion's reach beyond\n"
          " * it; the relative step of the fourth derivatives by differences (core.gravity.field.FOURTH_STEP). */",
          f"#define AH_HARMONICS_MAX_DEGREE {n_degrees - fields.HARMONICS_MAX_ORDER}",
          f"#define AH_HARMONICS_MAX_ORDER {fields.HARMONICS_MAX_ORDER}",
          f"#define AH_FOURTH_STEP {gravity_field.FOURTH_STEP!r}", "",
          "/* A field point of a generated function: which model's field (0 the plant's, 1 the controller's)\n"
          " * and the highest order of the derivatives read there. */",
          "typedef struct { int model; int order; } AhFieldPoint;",
          "/* The axes (0 x, 1 y, 2 z) of each component, -1 after the order; where each order starts. */",
          f"extern const int ah_field_axes[{fields.FIELD_NC}][4];",
          "extern const int ah_field_order_start[6];", "",
          "/* Carlson's symmetric elliptic integrals (hand-written: ah_carlson.c). */",
          "double ah_carlson_rf(double x, double y, double z);", "double ah_carlson_rd(double x, double y, double z);",
          ""]
    c = [_banner(digest), "#include <math.h>", "#include <stddef.h>", '#include "ah_equations.h"',
         '#include "ah_field_equations.h"', ""]
    axes = [list(idx) + [-1] * (4 - len(idx)) for idx in fields.COMPONENT_ORDER]
    c.append(f"const int ah_field_axes[{fields.FIELD_NC}][4] = {{"
             + ", ".join("{" + ", ".join(map(str, a)) + "}" for a in axes) + "};")
    starts = [sum(len(gravity_field.COMPONENTS[j]) for j in range(k)) for k in range(6)]
    c.append(f"const int ah_field_order_start[6] = {{{', '.join(map(str, starts))}}};\n")
    for f in kernels:
        h += [f"/* {f.doc} */", _signature(f) + ";"]
        c += [f"/* {f.doc} */", _signature(f) + "\n{\n" + _body(f, printer) + "\n}\n"]
    degrees = [f"ah_solid_harmonics_{n}" for n in range(1, n_degrees + 1)]
    h += ["typedef void (*AhSolidHarmonicsDegree)(const double q[4], const double *v1, const double *w1, "
          "const double *v2, const double *w2, double *out);",
          "/* ah_solid_harmonics_<n> by degree n (entry 0 unused). */",
          f"extern const AhSolidHarmonicsDegree ah_solid_harmonics_degree[{n_degrees + 1}];", ""]
    c.append(f"const AhSolidHarmonicsDegree ah_solid_harmonics_degree[{n_degrees + 1}] = {{NULL, "
             + ", ".join(degrees) + "};\n")
    for f in models:
        decl, defn = _where(f, printer)
        pdecl, pdefn = _points_table(f"{f.name}_points", f.points)
        h += [f"/* {f.doc} Its field points: {f.name}_points, their coordinates {f.name}_where. */",
              f"#define {f.name.upper()}_NP {len(f.points)}", pdecl, decl, _signature(f) + ";"]
        c += [pdefn, defn,
              f"/* {f.doc} */", _signature(f) + "\n{\n" + _body(f, printer) + "\n}\n"]
    h += ["", "#endif", ""]
    return "\n".join(h), "\n".join(c)


def generate_forces() -> tuple[str, str]:
    """The forces (:mod:`.forces`): ``c/ah_forces.h`` and ``c/ah_forces.c``, as text."""
    digest = source_hash()
    printer = _Printer()
    types, code = _kernel_table(_loop_variants(forces.loop_functions, forces.FIELD_COMBOS), printer, forced=True)
    h = [_banner(digest), "#ifndef AH_FORCES_H", "#define AH_FORCES_H", "", '#include "ah_equations.h"',
         '#include "ah_field_equations.h"', "",
         "/* The forces beyond gravity (codegen/forces.py): the layout of the environment data env\n"
         " * (core.environment.plant.ENVIRONMENT_DATA). */"]
    h.append(f"#define AH_NENV {forces.N_ENV}")
    h += [f"#define AH_ENV_{name} {at}" for name, (at, _) in forces.ENV_LAYOUT.items()]
    n_ep = len(forces.ENV_PARAMETERS)
    h += ["/* The plant FMU parameters ah_environment_setup reads (ep), in order. */", f"#define AH_NEP {n_ep}",
          f"extern const char *const ah_environment_parameter_names[{n_ep}];", ""]
    c = [_banner(digest), "#include <math.h>", "#include <stddef.h>", '#include "ah_forces.h"', "",
         f"const char *const ah_environment_parameter_names[{n_ep}] = {{"
         + ", ".join(f'"{v}"' for v in forces.ENV_PARAMETERS) + "};", ""]
    for f in forces.functions():
        h += [f"/* {f.doc} */", _signature(f) + ";"]
        c += [f"/* {f.doc} */", _signature(f) + "\n{\n" + _body(f, printer) + "\n}\n"]
    h += ["", "/* The fused closed loops with the environment (ah_loop_rhs.h's, the plant eq 9 with the tide and SRP,\n"
          " * the Sun sun = (s_A, d) at t an input: ah_sun_direction(env, t)): the prepare functions take env too;\n"
          " * the table's first AH_FORCED_FIELD_BLOCKS blocks of truth fields. */",
          *types, "", "#endif", ""]
    return "\n".join(h), "\n".join(c + code)


#: Every committed generated file; each records :func:`source_hash` of the sources it came from.
GENERATED = (HEADER, SOURCE, STRUCTURE, LOOP_HEADER, LOOP_SOURCE, FIELD_HEADER, FIELD_SOURCE, FORCES_HEADER,
             FORCES_SOURCE)


def write() -> list[Path]:
    """(Re)write the committed generated files (:data:`GENERATED`)."""
    header, source, structure = generate()
    HEADER.write_text(header, encoding="utf-8")
    SOURCE.write_text(source, encoding="utf-8")
    STRUCTURE.write_text(structure, encoding="utf-8")
    loop_header, loop_source = generate_loop()
    LOOP_HEADER.write_text(loop_header, encoding="utf-8")
    LOOP_SOURCE.write_text(loop_source, encoding="utf-8")
    field_header, field_source = generate_fields()
    FIELD_HEADER.write_text(field_header, encoding="utf-8")
    FIELD_SOURCE.write_text(field_source, encoding="utf-8")
    forces_header, forces_source = generate_forces()
    FORCES_HEADER.write_text(forces_header, encoding="utf-8")
    FORCES_SOURCE.write_text(forces_source, encoding="utf-8")
    return list(GENERATED)
