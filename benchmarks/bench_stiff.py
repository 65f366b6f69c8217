"""The stiff Monte Carlo cases: the compiled RODAS4 (and the automatic DOP853/RODAS4 choice) against
scipy's LSODA on the Python closed loop, side by side in one run.

The cases are Monte Carlo samples of the paper's law (``studies.montecarlo.draw_sample``: 2 %
errors of the asteroid's mu, C20, C22, omega and of the spacecraft's mass and inertia; the
Monte Carlo's epsilon 1e-2, |T| <= 0.2 N m, |F| <= 2 N, rtol 1e-6, 2e5 s, output every 500 s),
the controller reading the dispersed spacecraft's sensors (no noise).  Per case, one core:

* ``rodas4``: the compiled closed loop (the generated equations and Jacobian through the test
  harness ``tests/c_stiff``) integrated by RODAS4 alone;
* ``auto``: DOP853 first, RODAS4 when the rule of ``ah_stiff_choice.h`` says so (step budget
  6000 per output interval, the Monte Carlo's);
* ``dop853``: the compiled DOP853 alone with the same budget (it may give up);
* ``lsoda``: ``solve_ivp(method="LSODA")`` of the Python closed loop
  (``core.effort.closed_loop_with_effort``, the ensemble's stiff fallback), from t = 0;

and the largest position difference of each from RODAS4 at rtol 1e-10.  For contrast, the
paper's nominal full-law scenario (the parameter file's law, rtol 1e-11, not stiff) with the
three compiled variants: there DOP853 is the faster method, and the rule keeps it.  Run from
the repository root::

    .venv/bin/python benchmarks/bench_stiff.py [--cases 6] [--horizon 2e5]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from scipy.integrate import solve_ivp

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

import stiff_lib as S  # noqa: E402  (the harness of tests/c_stiff, until the compiled engine runs RODAS4)

from asteroid_hover.core.effort import augmented_scale, closed_loop_with_effort  # noqa: E402
from asteroid_hover.core.setup import Setup  # noqa: E402
from asteroid_hover.io import PAPER_CONFIG  # noqa: E402
from asteroid_hover.sim.ensemble import output_grid  # noqa: E402
from asteroid_hover.studies import montecarlo as mc  # noqa: E402


def _dop853_alone(lib, loop: S.Loop, y0: np.ndarray, t_out: np.ndarray, rtol: float, sc: np.ndarray,
                  budget: float) -> dict:
    r = S.integrate_auto(lib, loop.ode, y0, t_out, rtol, rtol * sc, min_step=1e-3, interval_steps=budget,
                         explicit_only=True)
    return {"Y": r["Y"], "status": r["status"], "steps": r["dop853"]["naccept"], "message": r["message"]}


def run_case(lib, setup: Setup, spec: mc.MonteCarloSpec, i: int, horizon: float) -> dict:
    """One sample: wall times, steps and the largest position difference from the tight reference."""
    ctrl, z_nom = mc._nominal_controller(setup, spec.as_dict(), "paper")
    plant, z0 = mc._dispersed(setup.config, setup.model, z_nom, mc.draw_sample(spec.dispersion, spec.seed, i))
    loop = S.Loop(lib, plant, ctrl, sensed=True)
    sc, rtol, y0 = augmented_scale(ctrl), spec.rtol, loop.y0(z0)
    t_out = output_grid(horizon, spec.output_step_s)
    out: dict = {"case": i}
    ref = S.integrate_grid(lib, loop.ode, y0, t_out, S.rosenbrock(lib, loop.n, 1e-10, 1e-10 * sc, min_step=1e-12))

    def timed(name, fn):
        w0 = time.perf_counter()
        r = fn()
        out[name] = {"wall_s": time.perf_counter() - w0, **r}
        Y = r.get("Y")
        ok = Y is not None and np.all(np.isfinite(Y))
        out[name]["dpos_m"] = float(np.max(np.abs(Y[:, 12:15] - ref["Y"][:, 12:15]))) if ok else np.nan

    timed("rodas4", lambda: (lambda r: {"Y": r["Y"], "status": r["status"], "steps": r["naccept"]})(
        S.integrate_grid(lib, loop.ode, y0, t_out, S.rosenbrock(lib, loop.n, rtol, rtol * sc, min_step=1e-6))))
    timed("auto", lambda: (lambda r: {"Y": r["Y"], "status": r["status"], "switches": r["switches"],
                                      "steps": r["dop853"]["naccept"] + r["rodas4"]["naccept"],
                                      "t_stiff": float(t_out[np.flatnonzero(r["methods"] >= 1)[0]])
                                      if np.any(r["methods"] >= 1) else np.nan})(
        S.integrate_auto(lib, loop.ode, y0, t_out, rtol, rtol * sc, min_step=1e-3, interval_steps=spec.max_steps)))
    timed("dop853", lambda: _dop853_alone(lib, loop, y0, t_out, rtol, sc, spec.max_steps))
    rhs = closed_loop_with_effort(plant, ctrl, loop.measure)
    timed("lsoda", lambda: (lambda sol: {"Y": sol.y.T if sol.success else None, "status": "ok" if sol.success
                                         else "failed", "steps": sol.nfev})(
        solve_ivp(rhs, (0.0, horizon), y0, method="LSODA", t_eval=t_out, rtol=rtol, atol=rtol * sc)))
    return out


def nominal(lib, setup: Setup, horizon: float) -> dict[str, tuple[float, float]]:
    """The paper's full-law scenario (rtol 1e-11, output every 100 s): wall time and steps per variant."""
    ctrl = setup.controller("paper")
    loop = S.Loop(lib, setup.model, ctrl)
    sc, rtol, y0 = augmented_scale(ctrl), 1e-11, loop.y0(setup.z0)
    t_out = output_grid(horizon, 100.0)
    runs = {"rodas4": lambda: S.integrate_grid(lib, loop.ode, y0, t_out, S.rosenbrock(lib, loop.n, rtol, rtol * sc,
                                                                                       min_step=1e-12)),
            "auto": lambda: S.integrate_auto(lib, loop.ode, y0, t_out, rtol, rtol * sc, min_step=1e-9,
                                             interval_steps=1e5),
            "dop853": lambda: S.integrate_auto(lib, loop.ode, y0, t_out, rtol, rtol * sc, min_step=1e-9,
                                               interval_steps=1e5, explicit_only=True)}
    out = {}
    for name, run in runs.items():
        w0 = time.perf_counter()
        r = run()
        steps = r["naccept"] if "naccept" in r else r["dop853"]["naccept"] + r["rodas4"]["naccept"]
        assert r["status"] == "ok", r["message"]
        out[name] = (time.perf_counter() - w0, steps)
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=6, help="Monte Carlo samples 0 .. cases-1 (default 6)")
    parser.add_argument("--horizon", type=float, default=2e5, help="run length [s] (default 2e5)")
    args = parser.parse_args(argv)
    with tempfile.TemporaryDirectory() as tmp:
        lib = S.compile_library(Path(tmp))
        setup = Setup.load(PAPER_CONFIG)
        spec = mc.MonteCarloSpec(noise=None)
        rows = [run_case(lib, setup, spec, i, args.horizon) for i in range(args.cases)]
        nom = nominal(lib, setup, args.horizon)
    print(f"paper's law, Monte Carlo samples 0..{args.cases - 1}, {args.horizon:g} s, rtol {spec.rtol:g}; "
          "wall [s] (steps; lsoda: evaluations), max |dR| from RODAS4 at 1e-10 [m]")
    print(f"{'case':>4} {'rodas4':>22} {'auto (switch at)':>30} {'dop853 alone':>26} {'lsoda (Python)':>26} "
          f"{'lsoda/rodas4':>12} {'lsoda/auto':>10}")
    for r in rows:
        a, ro, d, ls = r["auto"], r["rodas4"], r["dop853"], r["lsoda"]
        print(f"{r['case']:>4} {ro['wall_s']:8.3f} ({ro['steps']:6.0f}) {ro['dpos_m']:6.1e} "
              f"{a['wall_s']:8.3f} ({a['steps']:6.0f}, {a['t_stiff']:8.0f}) {a['dpos_m']:6.1e} "
              f"{d['wall_s']:8.3f} ({d['steps']:6.0f}) {d['status']:>5} "
              f"{ls['wall_s']:8.3f} ({ls['steps']:6.0f}) {ls['dpos_m']:6.1e} "
              f"{ls['wall_s'] / ro['wall_s']:12.1f} {ls['wall_s'] / a['wall_s']:10.1f}")
    tot = {k: sum(r[k]["wall_s"] for r in rows) for k in ("rodas4", "auto", "dop853", "lsoda")}
    print(f"total: rodas4 {tot['rodas4']:.3f} s, auto {tot['auto']:.3f} s, dop853 {tot['dop853']:.3f} s, "
          f"lsoda {tot['lsoda']:.2f} s; lsoda/rodas4 {tot['lsoda'] / tot['rodas4']:.0f}x, "
          f"lsoda/auto {tot['lsoda'] / tot['auto']:.0f}x")
    print(f"paper's nominal full law, rtol 1e-11 (not stiff): " + ", ".join(
        f"{k} {w:.3f} s ({n:.0f} steps)" for k, (w, n) in nom.items()))


if __name__ == "__main__":
    main()
