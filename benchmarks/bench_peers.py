"""The compiled engine against the peers an expert would use, side by side in one run.

Peers (the ``bench`` extra: ``pip install -e ".[bench]"``; numbalsoda builds from source and
needs a Fortran compiler, e.g. ``apt install gfortran``):

* **numba + numbalsoda**: the closed loop as a numba ``cfunc`` integrated by numbalsoda's
  DOP853 (Hairer's, with dense output) and LSODA;
* **CasADi + CVODES**: the closed loop as CasADi SX, its C generated and compiled (``jit``),
  integrated by SUNDIALS CVODES (Adams and BDF).

Both are built from the model's own traced expressions: :func:`asteroid_hover.codegen.closed_loop.loop_outputs`
(the sympy expressions the engine's fused C is printed from), with the nominal controller's
constants as numbers and the true plant's constants as parameters; the numba function is
printed by sympy (``cse`` + its Python printer), the CasADi one converted node by node.  The
peers integrate the scaled state w = y / s (s: ``core.effort.augmented_scale``) with the scalar
absolute tolerance rtol, which is the engine's error control (atol_i = rtol s_i).

Rows (each figure the minimum over ``--repeat`` runs; CPU time of this process):

1. the closed-loop right-hand side (full law, nominal) in a C loop: the engine's fused function
   through its function pointer (``ah_loop_rhs_repeat``); the numba cfunc through its address
   from a numba loop; CasADi's generated C from a C loop;
2. the paper's full law, 2e5 s (output every 20 s), at matched accuracy: the target is the
   engine's largest error over the run at the project's rtol (1e-11), against the engine's DOP853
   at rtol 1e-13 (or ``--target``); then every method, the engine included, runs at the loosest
   rtol of one grid (10^(-k/8), 1e-10 .. 1e-14) whose error is at most the target.  The grid is
   fine because the error is not monotonic in rtol and a coarse one makes the ratio a lottery
   (a half-decade grid moved numbalsoda between rtol 1e-11 and 3.2e-12 on a 0.3 % change of the
   target: 0.72 against 0.80);
   ``--sweep N``: the engine against numbalsoda DOP853 over N targets from 1e-9 to 1e-8 instead
   (each at the loosest grid rtol meeting it, the runs interleaved, minimum over ``--repeat``
   rounds): the ratio at one target is partly the luck of where each method's grid point falls;
3. 100 damping-law Monte Carlo cases (dispersed asteroid, ``--asteroid-errors-only``), 2e5 s,
   output every 500 s, rtol 1e-6, one after the other on one core.

``--today`` also times the engine of the ``main`` branch (its C sources and compiler flags from git,
the same ctypes driver: the structs are unchanged) for rows 1-3.  Run from the repository root::

    .venv/bin/python benchmarks/bench_peers.py [--repeat 3] [--today] [--target 8.3e-10] [--cases 100]
                                               [--only rhs,full,damping] [--sweep 11]
"""

from __future__ import annotations

import argparse
import ast
import ctypes
import math
import os
import re
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import sympy as sp

from asteroid_hover.codegen import closed_loop
from asteroid_hover.compiled import build, library as L, loop
from asteroid_hover.compiled.loop import Grid, RunOptions, run_cases
from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.effort import augmented_scale
from asteroid_hover.core.scenarios import get_scenario
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import PAPER_CONFIG
from asteroid_hover.sim.ensemble import output_grid
from asteroid_hover.studies import montecarlo as mc

ROOT = Path(__file__).resolve().parents[1]
#: The engine's tolerance of the scenarios (core.scenarios.PLANT_RTOL) and of the Monte Carlo.
PROJECT_RTOL, MC_RTOL = 1e-11, 1e-6
RTOLS = [10.0 ** (-k / 8) for k in range(80, 113)]   # 1e-10 .. 1e-14, eight a decade


def _cpu(f, repeat: int):
    best, out = math.inf, None
    for _ in range(repeat):
        t0 = time.process_time()
        out = f()
        best = min(best, time.process_time() - t0)
    return best, out


# ------------------------------------------------------------------ the traced closed loop
class TracedLoop:
    """The closed loop of ``law`` (controller reads z) as expressions in w (scaled y), t and the plant's
    constants p[0..NK-1], the nominal controller's constants and data as numbers."""

    def __init__(self, ctrl, law: str) -> None:
        self.ctrl, self.scale = ctrl, augmented_scale(ctrl)
        ny = 20 + ctrl.n_states
        kc = L.model_constants(ctrl.model)
        g = list(L.controller_struct(ctrl).g)
        w = [sp.Symbol(f"u[{i}]", real=True) for i in range(ny)]
        subs = {sp.Symbol(f"kc[{i}]", real=True): sp.Float(v, 17) for i, v in enumerate(kc)}
        subs.update({sp.Symbol(f"g[{i}]", real=True): sp.Float(v, 17) for i, v in enumerate(g)})
        subs.update({sp.Symbol(f"kp[{i}]", real=True): sp.Symbol(f"p[{i}]", real=True) for i in range(L.NK)})
        subs.update({sp.Symbol(f"y[{i}]", real=True): sp.Float(self.scale[i], 17) * w[i] for i in range(ny)})
        self.w, self.t, self.ny = w, sp.Symbol("t", real=True), ny
        self.p = [sp.Symbol(f"p[{i}]", real=True) for i in range(L.NK)]
        self.outputs = [e.xreplace(subs) / sp.Float(self.scale[i], 17)
                        for i, e in enumerate(closed_loop.loop_outputs(law, False))]


def numba_rhs(traced: TracedLoop):
    """The numba cfunc (numbalsoda's signature: t, u, du, p) printed by sympy from the traced loop."""
    import numba
    from numbalsoda import lsoda_sig
    from sympy.printing.pycode import PythonCodePrinter

    printer = PythonCodePrinter({"standard": "python3"})
    repl, red = sp.cse(traced.outputs, symbols=sp.numbered_symbols("x"))
    lines = ["def rhs(t, u, du, p):"] + [f"    {s} = {printer.doprint(e)}" for s, e in repl] + \
        [f"    du[{i}] = {printer.doprint(e)}" for i, e in enumerate(red)]
    namespace: dict = {"math": math}
    exec("import math\n" + "\n".join(lines), namespace)
    return numba.cfunc(lsoda_sig, nopython=True, cache=False)(namespace["rhs"])


def casadi_rhs(traced: TracedLoop):
    """The traced loop as CasADi SX: (w, t, p) -> dw."""
    import casadi as ca

    w, t, p = ca.SX.sym("w", traced.ny), ca.SX.sym("t"), ca.SX.sym("p", L.NK)
    names = {str(s): w[i] for i, s in enumerate(traced.w)} | {"t": t} | {str(s): p[i] for i, s in enumerate(traced.p)}
    memo: dict = {}

    def conv(e):
        if e in memo:
            return memo[e]
        if e.is_Symbol:
            out = names[str(e)]
        elif e.is_Number:
            out = float(e)
        elif isinstance(e, sp.Add):
            out = sum((conv(a) for a in e.args[1:]), conv(e.args[0]))
        elif isinstance(e, sp.Mul):
            out = conv(e.args[0])
            for a in e.args[1:]:
                out = out * conv(a)
        elif isinstance(e, sp.Pow):
            b, x = conv(e.base), e.exp
            out = ca.sqrt(b) if x == sp.S.Half else (b ** int(x) if x.is_Integer else b ** conv(x))
        elif isinstance(e, sp.Piecewise):
            out = conv(e.args[-1].expr)
            for ec in reversed(e.args[:-1]):
                out = ca.if_else(conv(ec.cond), conv(ec.expr), out)
        elif isinstance(e, (sp.Min, sp.Max)):
            f = ca.fmin if isinstance(e, sp.Min) else ca.fmax
            out = conv(e.args[0])
            for a in e.args[1:]:
                out = f(out, conv(a))
        elif isinstance(e, sp.StrictGreaterThan):
            out = conv(e.lhs) > conv(e.rhs)
        elif isinstance(e, sp.GreaterThan):
            out = conv(e.lhs) >= conv(e.rhs)
        elif isinstance(e, sp.StrictLessThan):
            out = conv(e.lhs) < conv(e.rhs)
        elif isinstance(e, sp.LessThan):
            out = conv(e.lhs) <= conv(e.rhs)
        elif isinstance(e, sp.Abs):
            out = ca.fabs(conv(e.args[0]))
        elif isinstance(e, (sp.exp, sp.log, sp.sin, sp.cos, sp.asin)):
            out = getattr(ca, {"asin": "asin"}.get(type(e).__name__, type(e).__name__))(conv(e.args[0]))
        else:
            raise TypeError(f"no CasADi form for {type(e).__name__}")
        memo[e] = out
        return out

    return w, t, p, ca.vertcat(*[conv(e) for e in traced.outputs])


# ------------------------------------------------------------------ the engine
def engine_run(ctrl, plants, z0, t_out: np.ndarray, rtol: float, method: str = "auto"):
    sc = augmented_scale(ctrl)
    return run_cases(ctrl, plants, z0, Grid.of(t_out), RunOptions(rtol=rtol, atol=rtol * sc, method=method))


def use_today() -> None:
    """Load the main branch's engine (its C sources from git) in place of this checkout's."""
    src = Path(tempfile.mkdtemp(prefix="ah_today_"))
    files = subprocess.run(["git", "ls-tree", "--name-only", "main", "toolbox/src/asteroid_hover/codegen/c/"],
                           cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    for f in files:
        (src / Path(f).name).write_bytes(subprocess.run(["git", "show", f"main:{f}"], cwd=ROOT, capture_output=True,
                                                        check=True).stdout)
    names = [n for n in build.SOURCES if (src / n).exists()]
    lib_path = src / "libah_today.so"
    # main's flags (its compiled/build.py: FLAGS, the first tuple of strings; no native ones)
    main_build = subprocess.run(["git", "show", "main:toolbox/src/asteroid_hover/compiled/build.py"], cwd=ROOT,
                                capture_output=True, text=True, check=True).stdout
    flags = ast.literal_eval(re.search(r"^FLAGS = (\([^)]*\))", main_build, re.M).group(1)) + ("-fPIC",)
    subprocess.run(["cc", *flags, f"-I{src}", "-o", str(lib_path), *[str(src / n) for n in names], "-lm"],
                   check=True)
    lib = ctypes.CDLL(str(lib_path))
    for name, (res, args) in L._SIGNATURES.items():
        if hasattr(lib, name):
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = res, args
    for function, structs in L._SIZES.items():   # the structs this driver fills must be main's too
        sizes = (ctypes.c_size_t * len(structs))()
        getattr(lib, function)(sizes)
        # (run_cases fills no Plant: the FMU plant's struct may differ)
        if any(size != ctypes.sizeof(st) for size, st in zip(sizes, structs) if st is not L.Plant):
            raise SystemExit("--today: the main branch's C structs differ from this checkout's")
    lib._ah_checked = True
    build._STATE["lib"] = lib


# ------------------------------------------------------------------ rows
def row_rhs(setup: Setup, repeat: int, n: int = 2_000_000) -> dict:
    import numba

    ctrl = setup.scenario_controller(get_scenario(setup.config, "full"))
    out: dict = {}
    lib = L.library()
    cases = loop._cases(ctrl, [setup.model], loop.plant_constants([setup.model]), setup.z0[None, :], None)
    y = np.ascontiguousarray(np.r_[setup.z0, 0.0, 0.0])
    dy = np.empty(32)
    if hasattr(lib, "ah_loop_rhs_repeat"):
        out["engine_us"] = _cpu(lambda: lib.ah_loop_rhs_repeat(cases, 100.0, L.pointer(y), n, L.pointer(dy)),
                                repeat)[0] / n * 1e6
    traced = TracedLoop(ctrl, "paper")
    cf = numba_rhs(traced)
    fn = cf.ctypes
    w = y / traced.scale
    p = L.model_constants(setup.model).copy()

    @numba.njit
    def repeat_numba(m, w, dw, p):
        for _ in range(m):
            fn(100.0, w.ctypes, dw.ctypes, p.ctypes)

    dw = np.empty(20)
    repeat_numba(10, w, dw, p)
    out["numba_us"] = _cpu(lambda: repeat_numba(n, w, dw, p), repeat)[0] / n * 1e6
    out["casadi_us"] = casadi_rhs_time(traced, w, p, n, repeat)
    return out


def casadi_rhs_time(traced: TracedLoop, w: np.ndarray, p: np.ndarray, n: int, repeat: int) -> float:
    """CasADi's generated C of the loop, called n times from a C loop (cc -O3)."""
    import casadi as ca

    wv, t, pv, ode = casadi_rhs(traced)
    f = ca.Function("loop_rhs", [t, wv, pv], [ode])
    tmp = Path(tempfile.mkdtemp(prefix="ah_casadi_"))
    f.generate("loop_rhs.c", {"with_header": True})
    os.replace("loop_rhs.c", tmp / "loop_rhs.c")
    os.replace("loop_rhs.h", tmp / "loop_rhs.h")
    (tmp / "driver.c").write_text(
        '#include "loop_rhs.h"\n'
        "void repeat(long n, double t, const double *w, const double *p, double *dw) {\n"
        "    const double *arg[3] = {&t, w, p}; double *res[1] = {dw}; casadi_int iw[64]; double work[4096];\n"
        "    for (long i = 0; i < n; i++) loop_rhs(arg, res, iw, work, 0);\n}\n")
    so = tmp / "libcasadi_rhs.so"
    subprocess.run(["cc", "-O3", "-shared", "-fPIC", "-o", str(so), str(tmp / "loop_rhs.c"), str(tmp / "driver.c"),
                    "-lm"], check=True)
    lib = ctypes.CDLL(str(so))
    lib.repeat.argtypes = [ctypes.c_long, ctypes.c_double] + [ctypes.POINTER(ctypes.c_double)] * 3
    w, p = np.ascontiguousarray(w), np.ascontiguousarray(p)
    dw = np.empty(traced.ny)
    return _cpu(lambda: lib.repeat(n, 100.0, L.pointer(w), L.pointer(p), L.pointer(dw)), repeat)[0] / n * 1e6


def _error(Y: np.ndarray, ref: np.ndarray) -> float:
    """The largest error over the run, of the state scale (STATE_SCALE) of each component of z."""
    return float(np.nanmax(np.abs(Y[..., :18] - ref[..., :18]) / STATE_SCALE))


def row_full(setup: Setup, repeat: int, target: float | None = None) -> dict:
    """The paper's full law, 2e5 s, at matched accuracy: the target error is the engine's at the
    project's rtol, or ``target``; then each method, the engine included, runs at the loosest rtol of
    RTOLS that meets it (the same rule for all: a controller that reaches the error at a looser
    tolerance runs there)."""
    import casadi as ca
    from numbalsoda import dop853, lsoda

    scenario = get_scenario(setup.config, "full")
    ctrl = setup.scenario_controller(scenario)
    t_out = output_grid(scenario.t_end, scenario.output_step)
    z0 = setup.z0[None, :]
    ref = engine_run(ctrl, [setup.model], z0, t_out, 1e-13, "dop853").Y[0]
    if target is None:
        target = _error(engine_run(ctrl, [setup.model], z0, t_out, PROJECT_RTOL).Y[0], ref)
    out = {"target_error": target,
           "engine": _matched(lambda rtol: engine_run(ctrl, [setup.model], z0, t_out, rtol).Y[0], ref, target,
                              repeat)}
    traced = TracedLoop(ctrl, "paper")
    sc = traced.scale
    w0 = np.r_[setup.z0, 0.0, 0.0] / sc
    p = L.model_constants(setup.model).copy()
    cf = numba_rhs(traced)
    for name, solver in (("numbalsoda DOP853", dop853), ("numbalsoda LSODA", lsoda)):
        out[name] = _matched(lambda rtol: solver(cf.address, w0, t_out, data=p, rtol=rtol, atol=rtol,
                                                 mxstep=10**9)[0] * sc, ref, target, repeat)
    wv, t, pv, ode = casadi_rhs(traced)
    for name, lmm in (("CVODES Adams", "adams"), ("CVODES BDF", "bdf")):
        def cvodes(rtol, lmm=lmm):
            opts = {"abstol": rtol, "reltol": rtol, "linear_multistep_method": lmm, "max_num_steps": 10**8,
                    "jit": True, "compiler": "shell", "jit_options": {"flags": ["-O3"], "verbose": False}}
            if lmm == "adams":
                opts["nonlinear_solver_iteration"] = "functional"
            F = ca.integrator("F", "cvodes", {"x": wv, "p": pv, "t": t, "ode": ode}, t_out[0], t_out[1:], opts)
            sol = np.array(F(x0=w0, p=p)["xf"]).T
            return np.vstack([w0, sol]) * sc
        out[name] = _matched(cvodes, ref, target, repeat)
    return out


def row_full_sweep(setup: Setup, repeat: int, n: int) -> list[tuple[float, float, float, float, float]]:
    """The engine against numbalsoda DOP853 on the paper's full law, 2e5 s, at n targets (log-spaced,
    1e-9 .. 1e-8): (target, the engine's rtol and CPU time, numbalsoda's), each method at the loosest rtol
    of RTOLS meeting the target, the runs of all targets interleaved, the minimum over ``repeat`` rounds."""
    from numbalsoda import dop853

    scenario = get_scenario(setup.config, "full")
    ctrl = setup.scenario_controller(scenario)
    t_out = output_grid(scenario.t_end, scenario.output_step)
    z0 = setup.z0[None, :]
    ref = engine_run(ctrl, [setup.model], z0, t_out, 1e-13, "dop853").Y[0]
    traced = TracedLoop(ctrl, "paper")
    sc, cf = traced.scale, numba_rhs(traced)
    w0 = np.r_[setup.z0, 0.0, 0.0] / sc
    p = L.model_constants(setup.model).copy()
    runs = {"engine": lambda rtol: engine_run(ctrl, [setup.model], z0, t_out, rtol).Y[0],
            "numbalsoda": lambda rtol: dop853(cf.address, w0, t_out, data=p, rtol=rtol, atol=rtol,
                                              mxstep=10**9)[0] * sc}
    errors = {k: [_error(run(rtol), ref) for rtol in RTOLS] for k, run in runs.items()}
    targets = np.geomspace(1e-9, 1e-8, n)
    chosen = {(k, tg): next((r for r, e in zip(RTOLS, errors[k]) if e <= tg), math.nan) for k in runs for tg in targets}
    best = {kr: math.inf for kr in sorted({(k, r) for (k, _tg), r in chosen.items() if not math.isnan(r)},
                                          key=lambda kr: kr[1])}
    for _ in range(repeat):
        for key, rtol in best:
            t0 = time.process_time()
            runs[key](rtol)
            best[key, rtol] = min(best[key, rtol], time.process_time() - t0)
    return [(tg, chosen["engine", tg], best.get(("engine", chosen["engine", tg]), math.nan), chosen["numbalsoda", tg],
             best.get(("numbalsoda", chosen["numbalsoda", tg]), math.nan)) for tg in targets]


def _matched(run, ref: np.ndarray, target: float, repeat: int) -> tuple[float, float, float, int]:
    """(CPU time, rtol, error) at the loosest rtol of RTOLS whose error is at most the target."""
    for rtol in RTOLS:
        Y = run(rtol)
        err = _error(Y, ref)
        if err <= target:
            return _cpu(lambda: run(rtol), repeat)[0], rtol, err, 0
    return math.nan, math.nan, err, 0


def row_damping(setup: Setup, repeat: int, n: int) -> dict:
    """n damping-law Monte Carlo cases (dispersed asteroid), 2e5 s, rtol 1e-6, one core."""
    import casadi as ca
    from numbalsoda import dop853, lsoda

    spec = mc.resolved(mc.MonteCarloSpec(n=n, laws=("damping",)).asteroid_errors_only())
    d = spec.as_dict()
    ctrl, z_nom = mc.nominal_controller(setup, d, "damping")
    plants, z0 = [], []
    for i in range(n):
        plant, z = mc.dispersed(setup.config, setup.model, z_nom, mc.draw_sample(spec.dispersion, spec.seed, i))
        plants.append(plant)
        z0.append(z)
    z0 = np.array(z0)
    t_out = output_grid(spec.horizon_s, spec.output_step_s)
    out: dict = {}
    cpu, runs = _cpu(lambda: engine_run(ctrl, plants, z0, t_out, MC_RTOL), repeat)
    ref = engine_run(ctrl, plants, z0, t_out, 1e-10, "rosenbrock").Y
    out["engine"] = (cpu, float(np.mean(runs.nfev)), _error(runs.Y, ref))
    traced = TracedLoop(ctrl, "damping")
    sc = traced.scale
    P = [L.model_constants(p).copy() for p in plants]
    W0 = [np.r_[z, 0.0, 0.0] / sc for z in z0]
    cf = numba_rhs(traced)
    for name, solver in (("numbalsoda LSODA", lsoda), ("numbalsoda DOP853", dop853)):
        def all_cases(solver=solver):
            return np.array([solver(cf.address, w, t_out, data=p, rtol=MC_RTOL, atol=MC_RTOL, mxstep=10**9)[0] * sc
                             for w, p in zip(W0, P)])
        cpu, Y = _cpu(all_cases, repeat)
        out[name] = (cpu, math.nan, _error(Y, ref))
    wv, t, pv, ode = casadi_rhs(traced)
    for name, lmm in (("CVODES BDF", "bdf"), ("CVODES Adams", "adams")):
        opts = {"abstol": MC_RTOL, "reltol": MC_RTOL, "linear_multistep_method": lmm, "max_num_steps": 10**8,
                "jit": True, "compiler": "shell", "jit_options": {"flags": ["-O3"], "verbose": False}}
        if lmm == "adams":
            opts["nonlinear_solver_iteration"] = "functional"
        F = ca.integrator("F", "cvodes", {"x": wv, "p": pv, "t": t, "ode": ode}, t_out[0], t_out[1:], opts)

        def all_cases(F=F):
            return np.array([np.vstack([w, np.array(F(x0=w, p=p)["xf"]).T]) * sc for w, p in zip(W0, P)])
        cpu, Y = _cpu(all_cases, repeat)
        out[name] = (cpu, math.nan, _error(Y, ref))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cases", type=int, default=100)
    ap.add_argument("--only", default="rhs,full,damping")
    ap.add_argument("--today", action="store_true", help="time the main branch's engine instead of this one")
    ap.add_argument("--target", type=float, help="the full law's target error (default: the engine's at rtol 1e-11)")
    ap.add_argument("--sweep", type=int, default=0,
                    help="the full law: the engine against numbalsoda DOP853 at this many targets (1e-9 .. 1e-8)")
    args = ap.parse_args()
    if args.today:
        use_today()
    setup = Setup.load(PAPER_CONFIG)
    only = set(args.only.split(","))
    print(f"load average {os.getloadavg()[0]:.1f}; engine: {'main' if args.today else 'this checkout'}")
    if "rhs" in only:
        r = row_rhs(setup, args.repeat)
        print("closed-loop right-hand side (full law), C loop: " + ", ".join(f"{k} {v:.4f} us" for k, v in r.items()))
    if "full" in only and args.sweep:
        rows = row_full_sweep(setup, args.repeat, args.sweep)
        print("paper's full law, 2e5 s, the engine against numbalsoda DOP853 at matched accuracy (interleaved):")
        for tg, e_rtol, e_cpu, n_rtol, n_cpu in rows:
            print(f"  target {tg:.2e}: engine {e_cpu * 1e3:6.2f} ms (rtol {e_rtol:.2e}), numbalsoda DOP853 "
                  f"{n_cpu * 1e3:6.2f} ms (rtol {n_rtol:.2e}): x{e_cpu / n_cpu:.3f}")
        q = [e / n for _, _, e, _, n in rows]
        print(f"  engine / numbalsoda DOP853: median x{np.median(q):.3f}, range x{min(q):.3f} .. x{max(q):.3f}")
    elif "full" in only:
        r = row_full(setup, args.repeat, args.target)
        e_cpu = r["engine"][0]
        print(f"paper's full law, 2e5 s, matched accuracy (largest error of the state scale {r['target_error']:.2g}):")
        for k, v in r.items():
            if k != "target_error":
                print(f"  {k:20s} {v[0]:8.3f} s  (x{v[0] / e_cpu:5.2f} of the engine)  rtol {v[1]:.1e}  error {v[2]:.2g}")
    if "damping" in only:
        r = row_damping(setup, args.repeat, args.cases)
        e_cpu = r["engine"][0]
        print(f"{args.cases} damping-law runs, 2e5 s, rtol 1e-6, one core:")
        for k, v in r.items():
            print(f"  {k:20s} {v[0]:8.3f} s  (x{v[0] / e_cpu:5.2f} of the engine)  error vs RODAS4 1e-10 {v[2]:.2g}")


if __name__ == "__main__":
    sys.exit(main())
