"""Timings of the design studies (issue 7) on this machine.

1. ``map``: the 101 x 101 (sigma_x, sigma_y) stability map of the paper's asteroid
   (10 201 energy-Casimir + linear analyses) on the local process backend.
2. ``mc``: the 1000-case Monte Carlo of the full law (the paper's eqs 68-72) through the
   vectorised ensemble path (:func:`asteroid_hover.studies.montecarlo.run_monte_carlo`), with the
   default dispersions and settings (deadline = horizon = 2e5 s, rtol 1e-6,
   epsilon 1e-2 for the paper's law, LSODA fallback for stiff cases), and the same for
   the damping law: one timed run per law.
3. ``speedup``: the same closed-loop runs one case at a time with ``solve_ivp``
   (DOP853; for the paper's law also LSODA; same tolerances, a wall-time cap per case)
   on a subset of the Monte Carlo cases, against the ensemble on the same subset, on a
   500-case ensemble in the same process (the one-core speed-up) and against the
   per-case cost inside the 1000-case run.
4. ``cost``: the Monte Carlo commands of docs/simulation.md's timing table, each as the command
   line runs it (a fresh process: imports, pool, the C runs, the per-case store, the table),
   timed in wall and in CPU (user + sys of the process and its pool workers, the figure to
   compare on a shared machine): the paper's law and the damping law with insertion and
   asteroid errors only (1000 and 10,000 cases) and the paper's law with the defaults (noise,
   dispersed spacecraft, actuator limits; 100 cases).  ``PYTHONPATH`` pointing at another
   checkout's ``toolbox/src`` times that one in the same session (before / after).
5. ``profile``: where the default Monte Carlo's time goes: ``--profile-n`` cases per law of the
   defaults (three laws, noise, limits), each alone in this process through the study's own chunk
   runner, with its CPU time and what the compiled loop reports (steps and rejected attempts, right-hand
   sides and Jacobians, the time and steps of each method, the switches), summed per law.

Run from the repository root::

    .venv/bin/python benchmarks/bench_studies.py [--only map,mc,speedup,cost] [--workers 2]
        [--mc-laws paper,damping] [--subset 6] [--ensemble-n 500] [--profile-n 100] [--out build/studies/bench]

Writes ``<out>/bench_studies.json`` (parts run separately accumulate there); the study
outputs go to ``<out>/map`` and ``<out>/mc_<law>`` (always fresh runs).
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from asteroid_hover.io import jsonable
from asteroid_hover.studies.montecarlo import MAX_STEPS, MonteCarloSpec, dispersed, draw_sample, nominal_controller, run_monte_carlo

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper.toml"


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover
        return "n/a"


def bench_map(out: Path, workers: int, n: int = 101) -> dict:
    from asteroid_hover.studies.design import run_stability_map

    grid = {"sigma_x": np.linspace(-1, 1, n).tolist(), "sigma_y": np.linspace(-1, 1, n).tolist()}
    t0 = time.perf_counter()
    s = run_stability_map(PAPER, grid, out, backend="local", workers=workers, resume=False, progress=True)
    wall = time.perf_counter() - t0
    return {"grid": f"{n}x{n}", "cases": s["cases"], "wall_s": wall, "cases_per_s": s["cases"] / wall,
            "regions": s["regions"], "paper_point": s["base_point"], "errors": s["errors"], "workers": workers}


def bench_mc(out: Path, workers: int, laws: tuple[str, ...], n: int = 1000) -> dict:
    spec = MonteCarloSpec(n=n, laws=laws)
    t0 = time.perf_counter()
    s = run_monte_carlo(PAPER, spec, out, backend="local", workers=workers, resume=False, progress=True)
    wall = time.perf_counter() - t0
    laws_out = {law: {k: s["laws"][law][k] for k in ("successes", "cases", "success_rate", "wilson95",
                                                        "integration_failures", "stiff_fallbacks", "errors",
                                                        "convergence_time_s", "delta_v_m_s")} for law in laws}
    return {"cases": n * len(laws), "wall_s": wall, "per_case_core_s": wall * workers / (n * len(laws)),
            "load_after": _load(),
            "ensemble_size": s["ensemble_size"], "workers": workers, "laws": laws_out,
            "settings": {k: s["spec"][k] for k in ("deadline_s", "horizon_s", "rtol", "epsilon", "output_step_s",
                                                    "position_bound_m", "attitude_bound_deg", "max_steps")}}


#: The runs of ``cost``: name, monte-carlo arguments.
COST_RUNS = (("paper_asteroid_errors_1000", ["--asteroid-errors-only", "--laws", "paper", "-n", "1000"]),
             ("damping_asteroid_errors_10000", ["--asteroid-errors-only", "--laws", "damping", "-n", "10000"]),
             ("paper_defaults_100", ["--laws", "paper", "-n", "100"]))


def bench_cost(out: Path, workers: int, names: set[str] | None = None) -> dict:
    """Each run of :data:`COST_RUNS` as ``asteroid-hover monte-carlo`` in a fresh process: wall and CPU."""
    import resource
    import subprocess
    import sys

    cli = "import sys; from asteroid_hover.cli.main import main; sys.exit(main())"
    report = {}
    for name, args in COST_RUNS:
        if names and name not in names:
            continue
        folder = out / f"cost_{name}"
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        t0 = time.perf_counter()
        proc = subprocess.run([sys.executable, "-c", cli, "monte-carlo", *args, "--workers", str(workers),
                               "--out", str(folder), "--fresh", "--no-figures", "--no-progress", "--json"],
                              capture_output=True, text=True, check=True)
        wall = time.perf_counter() - t0
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        summary = json.loads(proc.stdout)
        n = sum(law["cases"] for law in summary["laws"].values())
        report[name] = {"command": "asteroid-hover monte-carlo " + " ".join(args), "cases": n, "wall_s": wall,
                        "cpu_s": cpu, "cpu_per_case_ms": 1e3 * cpu / n, "study_wall_s": summary["run"]["wall_s"],
                        "successes": {k: v["successes"] for k, v in summary["laws"].items()},
                        "load_after": _load(), "workers": workers}
        print(json.dumps(jsonable({name: report[name]}), indent=1))
    return report


def bench_profile(n: int) -> dict:
    """The default Monte Carlo's first n samples of each law, one case at a time (CPU and the loop's counters)."""
    from asteroid_hover.io import PAPER_CONFIG
    from asteroid_hover.sim import ensemble
    from asteroid_hover.studies.design import load_base
    from asteroid_hover.studies.montecarlo import monte_carlo_chunk, resolved

    runs = []
    run_cases = ensemble.run_cases

    def kept(*args, **kwargs):   # the study's own path, its LoopRuns kept for the counters
        runs.append(run_cases(*args, **kwargs))
        return runs[-1]

    spec = resolved(MonteCarloSpec(n=n))
    context = spec.context(load_base(PAPER_CONFIG))
    ensemble.run_cases = kept
    report = {}
    try:
        for law in spec.laws:
            tot = {"cases": n, "successes": 0, "cpu_s": 0.0, "max_case_cpu_s": 0.0}
            for i in range(n):
                case = {"law": law, "sample": i, **draw_sample(spec.dispersion, spec.seed, i)}
                c0 = time.process_time()
                rec = monte_carlo_chunk([case], context)[0]
                cpu = time.process_time() - c0
                r = runs.pop()
                tot["successes"] += int(rec["result"]["success"])
                tot["cpu_s"] += cpu
                tot["max_case_cpu_s"] = max(tot["max_case_cpu_s"], cpu)
                for key, value in (("steps", r.steps[0]), ("rejected", r.rejected[0]), ("evaluations", r.nfev[0]),
                                   ("jacobians", r.jacobians[0]), ("switches", r.switches[0]),
                                   ("dop853_time_s", r.method_time[0, 0]), ("stiff_time_s", r.method_time[0, 1]),
                                   ("dop853_steps", r.method_steps[0, 0]), ("stiff_steps", r.method_steps[0, 1])):
                    tot[key] = tot.get(key, 0.0) + float(value)
            report[law] = tot
    finally:
        ensemble.run_cases = run_cases
    report["load_after"] = _load()
    return report


def bench_speedup(subset: int, law: str = "paper", mc_per_case_core_s: float | None = None,
                  timeout: float = 120.0, ensemble_n: int = 500) -> dict:
    """Per-case solve_ivp vs the ensemble, same cases (the first ``subset`` Monte Carlo samples).

    Both run in this one process (one core): the ensemble on the ``subset`` cases and on
    the first ``ensemble_n`` samples (the Monte Carlo's ensemble size), so
    ``speedup_one_core`` = solve_ivp per case / ensemble per case is a ratio from one run.

    The ensemble path is the Monte Carlo's (per-case steps, LSODA fallback for stiff
    cases, same settings); the references are ``solve_ivp`` per case with the same
    rtol/atol: DOP853 (the explicit pair the ensemble uses) and, for the paper's law,
    LSODA (stiffness-switching), each stopped after ``timeout`` seconds of wall time
    (such a case counts with ``timeout`` seconds: the speed-up is then a lower bound).
    """
    from asteroid_hover.sim.ensemble import PlantBatch, reference_solve_ivp, run_closed_loop
    from asteroid_hover.core.setup import Setup

    spec = MonteCarloSpec(n=subset, laws=(law,)).asteroid_errors_only()  # no sensor model: the plain closed loop
    setup = Setup.load(PAPER)
    cfg, model, eq = setup.config, setup.model, setup.equilibrium
    ctrl, z_nom = nominal_controller(setup, spec.as_dict(), law)
    plants, z0s = [], []
    for i in range(max(subset, ensemble_n)):
        p, z = dispersed(cfg, model, z_nom, draw_sample(spec.dispersion, spec.seed, i))
        plants.append(p)
        z0s.append(z)

    def ensemble(n: int):
        t0 = time.perf_counter()
        r = run_closed_loop(PlantBatch(plants[:n]), ctrl, np.array(z0s[:n]), spec.horizon_s, spec.output_step_s,
                            rtol=spec.rtol, max_steps=MAX_STEPS["python"], min_step=1e-3,
                            stiff_fallback=spec.stiff_fallback, fallback_timeout=spec.fallback_timeout_s)
        return r, time.perf_counter() - t0

    ens, t_ens = ensemble(subset)
    big, t_big = ensemble(ensemble_n)  # one process, the Monte Carlo's ensemble size
    out = {"law": law, "subset": subset, "horizon_s": spec.horizon_s, "rtol": spec.rtol, "epsilon": spec.epsilon,
           "ensemble_subset_wall_s": t_ens, "ensemble_subset_per_case_s": t_ens / subset,
           "ensemble_status": list(ens.status), "ensemble_fallback_cases": ens.stats["fallback_cases"],
           "ensemble_steps_max": int(ens.solution.steps.max()), "ensemble_iterations": ens.solution.iterations,
           "ensemble_n": ensemble_n, "ensemble_n_wall_s": t_big, "ensemble_n_per_case_s": t_big / ensemble_n,
           "ensemble_n_fallback_cases": big.stats["fallback_cases"],
           "ensemble_n_failed": int(sum(s != "ok" for s in big.status)),
           "references": {}}
    for method in (("DOP853", "LSODA") if law == "paper" else ("DOP853",)):
        t_ivp, nfev, dev, timeouts = [], [], [], []
        for k in range(subset):
            ref = reference_solve_ivp(plants[k], ctrl, z0s[k], spec.horizon_s, spec.output_step_s, rtol=spec.rtol,
                                      method=method, timeout=timeout)
            t_ivp.append(ref["wall_s"])
            nfev.append(ref["nfev"])
            if ref["status"] != "ok":
                timeouts.append({"case": k, "status": ref["status"], "t_reached_s": ref["t_reached"]})
                continue
            pos_ref = np.linalg.norm(ref["z"][:, 12:15] - eq.z_e[12:15], axis=1)
            dev.append(float(np.nanmax(np.abs(pos_ref - ens.position_error[k]))))
        per = float(np.mean(t_ivp))
        r = {"per_case_s": per, "case_s": t_ivp, "nfev": nfev, "not_finished": timeouts, "timeout_s": timeout,
             "speedup_same_subset": per / (t_ens / subset),
             "speedup_one_core": per / (t_big / ensemble_n),
             "max_position_difference_m": float(np.max(dev)) if dev else None,
             "lower_bound": bool(timeouts)}
        if mc_per_case_core_s:
            r["speedup_in_1000_case_run"] = per / mc_per_case_core_s
        out["references"][method] = r
    if mc_per_case_core_s:
        out["mc_per_case_core_s"] = mc_per_case_core_s
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--only", default="map,mc,speedup")
    ap.add_argument("--workers", type=int, default=os.cpu_count() or 2)
    ap.add_argument("--mc-laws", default="paper,damping", help="laws of the 1000-case runs (paper: the full law)")
    ap.add_argument("--mc-n", type=int, default=1000)
    ap.add_argument("--subset", type=int, default=6, help="cases of the solve_ivp comparison")
    ap.add_argument("--speedup-laws", default="paper,damping", help="laws of the solve_ivp comparison")
    ap.add_argument("--ensemble-n", type=int, default=500, help="cases of the one-core ensemble timing")
    ap.add_argument("--cost-runs", default="", help="runs of the cost part (default: all of COST_RUNS)")
    ap.add_argument("--profile-n", type=int, default=100, help="cases per law of the profile part")
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "studies" / "bench")
    args = ap.parse_args()
    parts = set(args.only.split(","))
    args.out.mkdir(parents=True, exist_ok=True)
    path = args.out / "bench_studies.json"
    report: dict = json.loads(path.read_text()) if path.exists() else {}  # parts run separately accumulate
    report.update({"cpus": os.cpu_count(), "load_before": _load()})
    if "map" in parts:
        report["map"] = bench_map(args.out / "map", args.workers)
        print(json.dumps(jsonable(report["map"]), indent=1))
    if "mc" in parts:  # one timed 1000-case run per law
        report["mc"] = {"laws": {}, "per_case_core_s_by_law": {}}
        for law in args.mc_laws.split(","):
            r = bench_mc(args.out / f"mc_{law}", args.workers, (law,), args.mc_n)
            report["mc"]["laws"][law] = r
            report["mc"]["per_case_core_s_by_law"][law] = r["per_case_core_s"]
            print(json.dumps(jsonable(r), indent=1))
    if "speedup" in parts:
        report.setdefault("speedup", {})
        for law in args.speedup_laws.split(","):
            mc = report.get("mc", {})
            per_case = mc.get("per_case_core_s_by_law", {}).get(law)
            report["speedup"][law] = bench_speedup(args.subset, law=law, mc_per_case_core_s=per_case,
                                                   ensemble_n=args.ensemble_n)
            print(json.dumps(jsonable(report["speedup"][law]), indent=1))
    if "cost" in parts:
        report["cost"] = bench_cost(args.out, args.workers, set(filter(None, args.cost_runs.split(","))))
    if "profile" in parts:
        report["profile"] = bench_profile(args.profile_n)
        print(json.dumps(jsonable(report["profile"]), indent=1))
    report["load_after"] = _load()
    path.write_text(json.dumps(jsonable(report), indent=2) + "\n")
    print(f"written {path}")


if __name__ == "__main__":
    main()
