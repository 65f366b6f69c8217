"""The compiled engine against the Python one, side by side in one run (issue 14).

1. ``rhs``: one evaluation of eq 9 for one state: ``Model.rhs_list`` (the Python engine's
   hot path) against the generated ``ah_rhs`` timed inside C (``ah_rhs_repeat``), and
   through one ctypes call each (what calling it from Python would cost).
2. ``scenario``: the paper's full-law scenario (2e5 s, rtol 1e-11, output every 20 s):
   ``simulate(engine="python")`` against ``simulate(engine="compiled")``, and their
   final states.
3. ``solve_ivp``: Monte Carlo cases of the damping law (dispersed asteroid, 2e5 s,
   rtol 1e-6) one at a time with ``solve_ivp(method="DOP853")``
   (:func:`asteroid_hover.sim.ensemble.reference_solve_ivp`) against the compiled ensemble
   on the same cases, one thread.
4. ``ensemble``: N Monte Carlo cases of the damping law (the study's dispersions, sensors,
   noise held over 50 s samples, actuator limits; 2e5 s, rtol 1e-6; no step budget) through
   ``run_closed_loop(engine="compiled")`` on 1 and on ``--threads`` threads (wall and CPU time:
   on a loaded machine the threads may not get two cores).

5. ``sampled``: the paper's full-law scenario sampled at h = 1 s, coupled by the
   predictor-corrector (rtol 1e-11, output every 20 s; ``--horizons``, default 2e4 and 2e5 s)
   under three masters: the Python master (``coupling.run_coupled``) on the Python components,
   the Python master on the compiled components, and the C master
   (``compiled.coupled.run_coupled_compiled``) on the compiled components: us per
   communication step, their ratios, and whether the C master's run is the Python master's on
   the same components bit for bit.  ``--python-horizon`` caps the horizon of the first
   (slowest: 2e5 s takes minutes).

The machine is shared: the ratios (both sides measured in the same run) are the figures;
the load average is recorded.  Run from the repository root::

    .venv/bin/python benchmarks/bench_compiled.py [--only rhs,scenario,solve_ivp,ensemble,sampled]
        [--subset 4] [--n 1000] [--threads 2] [--horizons 2e4,2e5] [--python-horizon 2e5]
        [--out build/bench]

Writes ``<out>/bench_compiled.json``.
"""

from __future__ import annotations

import argparse
import ctypes
import json
import os
import time
import timeit
from pathlib import Path

import numpy as np

from asteroid_hover.compiled import library as L
from asteroid_hover.compiled.components import CompiledController, CompiledPlant
from asteroid_hover.compiled.coupled import run_coupled_compiled
from asteroid_hover.core.components import ControllerComponent, PlantComponent
from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.scenarios import PLANT_RTOL, get_scenario
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import jsonable
from asteroid_hover.sim.ensemble import PlantBatch, reference_solve_ivp, run_closed_loop
from asteroid_hover.coupling import run_coupled
from asteroid_hover.sim.simulate import simulate
from asteroid_hover.studies import montecarlo as mc

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper.toml"


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover
        return "n/a"


def bench_rhs(setup: Setup, lib: ctypes.CDLL, repeat: int = 200_000) -> dict:
    model = setup.model
    z = (setup.z0 + 1e-3 * np.arange(18)).tolist()
    u = [0.01, -0.02, 0.03, 0.1, -0.2, 0.3]
    py = min(timeit.repeat(lambda: model.rhs_list(z, u), number=repeat, repeat=5)) / repeat
    k, zc, uc, out = (np.ascontiguousarray(a, dtype=float) for a in (L.model_constants(model), z, u, np.empty(18)))
    ptrs = [L.pointer(a) for a in (k, zc, uc, out)]
    n = 20 * repeat
    t0 = time.perf_counter()
    lib.ah_rhs_repeat(ptrs[0], ptrs[1], ptrs[2], n, ptrs[3])
    c = (time.perf_counter() - t0) / n
    call = min(timeit.repeat(lambda: lib.ah_rhs(*ptrs), number=repeat, repeat=5)) / repeat
    assert np.allclose(out, model.rhs_list(z, u), rtol=1e-12, atol=1e-15)
    return {"python_rhs_list_us": py * 1e6, "compiled_in_c_us": c * 1e6, "compiled_one_ctypes_call_us": call * 1e6,
            "ratio_in_c": py / c, "ratio_ctypes_call": py / call}


def bench_scenario(setup: Setup) -> dict:
    out = {}
    for engine in ("python", "compiled"):
        t0 = time.perf_counter()
        res = simulate(setup, "full", rtol=1e-11, engine=engine)
        out[engine] = {"wall_s": time.perf_counter() - t0, "status": res.status, "z_final": res.z[-1],
                       "rhs_evaluations": res.stats["rhs_evaluations"], "steps": res.stats["steps"],
                       "summary": {k: res.summary()[k] for k in ("final_position_error_m", "final_attitude_error_deg",
                                                                  "delta_v_m_s", "time_to_1m_0.1deg_s")}}
    dz = np.abs(out["python"]["z_final"] - out["compiled"]["z_final"])
    return {**out, "ratio": out["python"]["wall_s"] / out["compiled"]["wall_s"],
            "final_state_difference_over_scale": float(np.max(dz / STATE_SCALE)),
            "final_state_relative_difference": float(np.linalg.norm(dz) / np.linalg.norm(out["python"]["z_final"]))}


def _cases(setup: Setup, n: int, law: str = "damping", sensors: bool = True) -> tuple:
    """The first n Monte Carlo cases of ``law`` (the study's defaults; ``sensors=False``: the asteroid
    and insertion dispersed only, so that the controller reads the plant's state, as solve_ivp's)."""
    disp = mc.Dispersion() if sensors else mc.Dispersion(mass=0.0, inertia=0.0)
    spec = mc.MonteCarloSpec(n=n, laws=(law,), dispersion=disp, noise=mc.Noise() if sensors else None)
    ctx = spec.context({})["spec"]
    ctrl, z_nom = mc.nominal_controller(setup, ctx, law)
    plants, z0 = [], []
    for i in range(n):
        plant, z = mc.dispersed(setup.config, setup.model, z_nom, mc.draw_sample(disp, spec.seed, i))
        plants.append(plant)
        z0.append(z)
    return ctx, ctrl, plants, np.array(z0), mc._sensing(ctx, setup.model, plants, list(range(n)))


def bench_solve_ivp(setup: Setup, subset: int) -> dict:
    ctx, ctrl, plants, z0, sensing = _cases(setup, subset, sensors=False)
    t_end, step, rtol = ctx["horizon_s"], ctx["output_step_s"], ctx["rtol"]
    refs = [reference_solve_ivp(p, ctrl, z, t_end, step, rtol=rtol) for p, z in zip(plants, z0)]
    ivp_wall = sum(r["wall_s"] for r in refs)
    res = run_closed_loop(PlantBatch(plants), ctrl, z0, t_end, step, rtol=rtol, min_step=1e-3, engine="compiled",
                          threads=1, **sensing)
    diff = max(float(np.max(np.abs(r["z"][-1] - res.z_final[j]) / STATE_SCALE)) for j, r in enumerate(refs))
    return {"cases": subset, "solve_ivp_wall_s": ivp_wall, "solve_ivp_per_case_s": ivp_wall / subset,
            "solve_ivp_status": [r["status"] for r in refs], "compiled_wall_s": res.stats["wall_s"],
            "compiled_per_case_s": res.stats["wall_s"] / subset, "compiled_status": res.status.tolist(),
            "ratio": ivp_wall / res.stats["wall_s"], "final_state_difference_over_scale": diff}


def bench_ensemble(setup: Setup, n: int, threads: int) -> dict:
    """No step budget (the Monte Carlo's, 6000 + the 4001 sample times, is below the ~11,000 steps
    these cases take, and would send them to its LSODA fallback): the integration itself is timed."""
    ctx, ctrl, plants, z0, sensing = _cases(setup, n)
    sensing.pop("max_steps")
    out = {"cases": n, "law": "damping", "horizon_s": ctx["horizon_s"], "rtol": ctx["rtol"]}
    for th in sorted({1, threads}):
        t0, cpu0 = time.perf_counter(), os.times()
        res = run_closed_loop(PlantBatch(plants), ctrl, z0, ctx["horizon_s"], ctx["output_step_s"], rtol=ctx["rtol"],
                              min_step=1e-3, engine="compiled", threads=th, **sensing)
        wall, cpu = time.perf_counter() - t0, os.times()
        out[f"threads_{th}"] = {"wall_s": wall, "per_case_ms": 1e3 * wall / n, "ok": int(np.sum(res.status == "ok")),
                                "cpu_s": (cpu.user + cpu.system) - (cpu0.user + cpu0.system),
                                "steps_mean": res.stats["steps_mean"], "load_after": _load()}
    if threads > 1:
        out["thread_speedup"] = out["threads_1"]["wall_s"] / out[f"threads_{threads}"]["wall_s"]
    return out


#: The sampled masters: (components, master) by name.
MASTERS = {"python_master_python_components": ((PlantComponent, ControllerComponent), run_coupled),
           "python_master_compiled_components": ((CompiledPlant, CompiledController), run_coupled),
           "c_master": ((CompiledPlant, CompiledController), run_coupled_compiled)}


def bench_sampled(setup: Setup, horizons: list[float], python_horizon: float) -> dict:
    out = {}
    for t_end in horizons:
        sc = get_scenario(setup.config, "full", t_end=t_end, sample_step=1.0, coupling="predictor-corrector")
        ctrl = setup.scenario_controller(sc)
        h = float(sc.sample_step)
        record_every = max(1, int(round(sc.output_step / h)))
        row: dict = {"scenario": "full", "coupling": sc.coupling, "step_s": h, "horizon_s": t_end}
        runs = {}
        for name, ((plant_cls, ctrl_cls), master) in MASTERS.items():
            if name == "python_master_python_components" and t_end > python_horizon:
                continue
            plant, comp = plant_cls(ctrl.model, setup.z0, ctrl.equilibrium, rtol=PLANT_RTOL), ctrl_cls(ctrl)
            t0 = time.perf_counter()
            run = master(plant, comp, t_end, h, sc.coupling, record_every=record_every)
            wall = time.perf_counter() - t0
            runs[name] = run
            row[name] = {"wall_s": wall, "us_per_step": 1e6 * wall / run.stats["steps"], "status": run.status,
                         "steps": run.stats["steps"], "load_after": _load()}
        c, pm = runs["c_master"], runs["python_master_compiled_components"]
        row["c_master_bit_identical"] = bool(np.array_equal(c.z, pm.z) and np.array_equal(c.u, pm.u)
                                             and c.stats["torque_impulse_Nms"] == pm.stats["torque_impulse_Nms"])
        for name in runs.keys() - {"c_master"}:
            row[f"ratio_{name}_over_c_master"] = row[name]["wall_s"] / row["c_master"]["wall_s"]
        if "python_master_python_components" in runs:
            py = runs["python_master_python_components"]
            row["python_components_max_difference_over_scale"] = float(np.max(np.abs(py.z - c.z) / STATE_SCALE))
        out[f"{t_end:g}"] = row
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--only", default="rhs,scenario,solve_ivp,ensemble,sampled")
    ap.add_argument("--subset", type=int, default=4, help="cases of the solve_ivp comparison")
    ap.add_argument("--n", type=int, default=1000, help="cases of the ensemble timing")
    ap.add_argument("--threads", type=int, default=2)
    ap.add_argument("--horizons", default="2e4,2e5", help="horizons [s] of the sampled comparison")
    ap.add_argument("--python-horizon", type=float, default=2e5,
                    help="longest horizon [s] of the Python master on the Python components")
    ap.add_argument("--out", type=Path, default=Path("build/bench"))
    args = ap.parse_args()
    lib = L.library()
    if lib is None:
        raise SystemExit("bench_compiled: no C compiler, no compiled engine to time")
    setup = Setup.load(PAPER)
    parts = {"rhs": lambda: bench_rhs(setup, lib), "scenario": lambda: bench_scenario(setup),
             "solve_ivp": lambda: bench_solve_ivp(setup, args.subset),
             "ensemble": lambda: bench_ensemble(setup, args.n, args.threads),
             "sampled": lambda: bench_sampled(setup, [float(x) for x in args.horizons.split(",")],
                                              args.python_horizon)}
    results = {"load_before": _load(), "cpus": os.cpu_count()}
    for name in args.only.split(","):
        t0 = time.perf_counter()
        results[name] = parts[name]()
        print(f"{name} ({time.perf_counter() - t0:.1f} s): {json.dumps(jsonable(results[name]), indent=1)}",
              flush=True)
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench_compiled.json"
    path.write_text(json.dumps(jsonable(results), indent=1) + "\n")
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
