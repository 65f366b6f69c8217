"""The stiff Monte Carlo cases on the compiled engine: the automatic DOP853/RODAS4 choice (the
engine's default), RODAS4 alone and DOP853 alone against scipy's LSODA on the Python closed
loop, side by side in one run.

The cases are Monte Carlo samples of the paper's law (``studies.montecarlo.draw_sample``: 2 %
errors of the asteroid's mu, C20, C22, omega and of the spacecraft's mass and inertia; the
Monte Carlo's epsilon 1e-2, |T| <= 0.2 N m, |F| <= 2 N, rtol 1e-6, 2e5 s, output every 500 s),
the controller reading the dispersed spacecraft's sensors (no noise).  Per case, one core:

* ``auto``: ``run_closed_loop(engine="compiled")`` as the Monte Carlo calls it (its 6000-step
  budget per case and method, ``stiff_fallback="LSODA"`` requested: not used), DOP853 first and
  RODAS4 from where the rule of ``ah_stiff_choice.h`` switches;
* ``rodas4``: the same with ``method="rosenbrock"`` and no budget;
* ``dop853``: ``method="dop853"`` with the Monte Carlo's budget and no fallback (it may give up);
* ``lsoda``: ``solve_ivp(method="LSODA")`` of the Python closed loop
  (``core.effort.closed_loop_with_effort``, the Python engine's stiff fallback), from t = 0;

and the largest position difference of each from RODAS4 at rtol 1e-10.  For contrast, the
paper's nominal full-law scenario (``simulate(setup, "full")``: rtol 1e-11, not stiff) with the
three methods: there DOP853 is the faster method, and the rule keeps it.  Run from the
repository root::

    .venv/bin/python benchmarks/bench_stiff.py [--cases 6] [--horizon 2e5]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
from scipy.integrate import solve_ivp

from asteroid_hover.core.effort import augmented_scale, closed_loop_with_effort
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import PAPER_CONFIG
from asteroid_hover.sim.ensemble import PlantBatch, output_grid, run_closed_loop
from asteroid_hover.sim.simulate import simulate
from asteroid_hover.studies import montecarlo as mc


def _ensemble(ctrl, plant, z0, sensing: dict, spec: mc.MonteCarloSpec, horizon: float, method: str,
              rtol: float, budget: bool) -> dict:
    kw = dict(sensing) if budget else {k: v for k, v in sensing.items() if k != "max_steps"}
    w0 = time.perf_counter()
    r = run_closed_loop(PlantBatch([plant]), ctrl, z0[None], horizon, spec.output_step_s, rtol=rtol,
                        min_step=1e-3 if budget else 1e-12, engine="compiled", method=method, threads=1,
                        keep_states=True, stiff_fallback="LSODA" if method == "auto" else None,
                        **({} if budget else {"max_steps": 10**9}), **kw)
    return {"wall_s": time.perf_counter() - w0, "Y": r.z[:, 0] if r.status[0] == "ok" else None,
            "status": r.status[0], "steps": int(r.solution.steps[0]), "method": r.method[0],
            "t_stiff": float(r.stats["first_stiff_s"][0]), "fallbacks": r.stats["fallback_cases"]}


def run_case(setup: Setup, spec: mc.MonteCarloSpec, i: int, horizon: float) -> dict:
    """One sample: wall times, steps and the largest position difference from the tight reference."""
    ctrl, z_nom = mc.nominal_controller(setup, spec.as_dict(), "paper")
    plant, z0 = mc.dispersed(setup.config, setup.model, z_nom, mc.draw_sample(spec.dispersion, spec.seed, i))
    sensing = mc._sensing(spec.as_dict(), setup.model, [plant], [i])
    ref = _ensemble(ctrl, plant, z0, sensing, spec, horizon, "rosenbrock", 1e-10, budget=False)
    out: dict = {"case": i,
                 "auto": _ensemble(ctrl, plant, z0, sensing, spec, horizon, "auto", spec.rtol, budget=True),
                 "rodas4": _ensemble(ctrl, plant, z0, sensing, spec, horizon, "rosenbrock", spec.rtol, budget=False),
                 "dop853": _ensemble(ctrl, plant, z0, sensing, spec, horizon, "dop853", spec.rtol, budget=True)}
    sensor = sensing["sensor"]
    measure = lambda t, z: sensor(np.atleast_1d(t), np.zeros(1, dtype=int), z[None])[0]  # noqa: E731
    sc = augmented_scale(ctrl)
    w0 = time.perf_counter()
    sol = solve_ivp(closed_loop_with_effort(plant, ctrl, measure), (0.0, horizon), np.r_[z0, 0.0, 0.0],
                    method="LSODA", t_eval=output_grid(horizon, spec.output_step_s), rtol=spec.rtol, atol=spec.rtol * sc)
    out["lsoda"] = {"wall_s": time.perf_counter() - w0, "Y": sol.y.T[:, :18] if sol.success else None,
                    "status": "ok" if sol.success else "failed", "steps": sol.nfev}
    for name in ("auto", "rodas4", "dop853", "lsoda"):
        Y = out[name]["Y"]
        ok = Y is not None and ref["Y"] is not None and Y.shape == ref["Y"].shape
        out[name]["dpos_m"] = float(np.max(np.abs(Y[:, 12:15] - ref["Y"][:, 12:15]))) if ok else np.nan
    return out


def nominal(setup: Setup, horizon: float) -> dict[str, tuple[float, int, str]]:
    """The paper's full-law scenario (rtol 1e-11): wall time, steps and methods used per method."""
    out = {}
    for method in ("auto", "dop853", "rosenbrock"):
        r = simulate(setup, "full", t_end=horizon, engine="compiled", method=method)
        assert r.status == "ok", r.message
        out[method] = (r.stats["wall_s"], r.stats["steps"], r.stats["methods_used"])
    return out


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--cases", type=int, default=6, help="Monte Carlo samples 0 .. cases-1 (default 6)")
    parser.add_argument("--horizon", type=float, default=2e5, help="run length [s] (default 2e5)")
    args = parser.parse_args(argv)
    setup = Setup.load(PAPER_CONFIG)
    spec = mc.MonteCarloSpec(noise=None, max_steps=mc.MAX_STEPS["compiled"])
    simulate(setup, "damping", t_end=10.0, engine="compiled")  # the library built before any timing
    rows = [run_case(setup, spec, i, args.horizon) for i in range(args.cases)]
    nom = nominal(setup, args.horizon)
    print(f"paper's law, Monte Carlo samples 0..{args.cases - 1}, {args.horizon:g} s, rtol {spec.rtol:g}; "
          "wall [s] (steps; lsoda: evaluations), max |dR| from RODAS4 at 1e-10 [m]")
    print(f"{'case':>4} {'auto (switch at)':>34} {'rodas4':>24} {'dop853 alone':>26} {'lsoda (Python)':>26} "
          f"{'lsoda/auto':>10}")
    for r in rows:
        a, ro, d, ls = r["auto"], r["rodas4"], r["dop853"], r["lsoda"]
        print(f"{r['case']:>4} {a['wall_s']:8.3f} ({a['steps']:6.0f}, {a['t_stiff']:8.0f}) {a['dpos_m']:7.1e} "
              f"{a['fallbacks']:1d} {ro['wall_s']:8.3f} ({ro['steps']:6.0f}) {ro['dpos_m']:7.1e} "
              f"{d['wall_s']:8.3f} ({d['steps']:6.0f}) {d['status']:>6} "
              f"{ls['wall_s']:8.3f} ({ls['steps']:6.0f}) {ls['dpos_m']:7.1e} {ls['wall_s'] / a['wall_s']:10.1f}")
    tot = {k: sum(r[k]["wall_s"] for r in rows) for k in ("auto", "rodas4", "dop853", "lsoda")}
    print(f"total: auto {tot['auto']:.3f} s, rodas4 {tot['rodas4']:.3f} s, dop853 {tot['dop853']:.3f} s, "
          f"lsoda {tot['lsoda']:.2f} s; lsoda/auto {tot['lsoda'] / tot['auto']:.0f}x, "
          f"lsoda/rodas4 {tot['lsoda'] / tot['rodas4']:.0f}x; cases auto finished with the LSODA fallback: "
          f"{sum(r['auto']['fallbacks'] for r in rows)}")
    print("paper's nominal full law, rtol 1e-11 (not stiff): " + ", ".join(
        f"{k} {w:.3f} s ({n} steps, {used})" for k, (w, n, used) in nom.items()))


if __name__ == "__main__":
    main()
