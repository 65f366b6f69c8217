"""The main job: the paper's story reproduced by the FMUs, end to end.

1. build both FMUs and validate them (``fmpy validate``);
2. write the closed loop as an SSP archive;
3. co-simulate the paper's scenarios (uncontrolled, potential shaping, full law)
   and the damping law through fmpy with the predictor-corrector coupling, two
   at a time on the machine's cores;
4. run the linear analysis and write the stability report;
5. print where everything is and a one-screen summary.

``asteroid-hover demo --horizon S`` shortens the controlled runs (the default is
the paper's 2e5 s; the uncontrolled run always covers 3e4 s, by which the
spacecraft has left the equilibrium by kilometres).
"""

from __future__ import annotations

import json
import math
import os
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path
from typing import Any

from ..core.params import Config, ParameterError, load_config
from ..core.scenarios import STANDARD_SCENARIOS
from ..io import atomic_write_text

__all__ = ["SCENARIOS", "classify", "run_demo"]

SCENARIOS = tuple(STANDARD_SCENARIOS)


def classify(summary: dict[str, Any]) -> str:
    """Behaviour of a run from its figures: diverges, bounded, converges (or incomplete).

    diverges: the position error grew beyond 10x its initial value or 1 km;
    converges: final |R - R_e| below 1 % of the maximum and F_C - F_C(z_e) below 1 % of its start;
    bounded: neither (a libration that keeps its energy).
    """
    if summary["status"] != "ok":
        return "incomplete"
    pos0 = summary["initial_position_error_m"]
    if summary["max_position_error_m"] > max(10.0 * pos0, 1000.0):
        return "diverges"
    E0, E1 = summary["initial_energy_error_J"], summary["final_energy_error_J"]
    if summary["final_position_error_m"] < 0.01 * summary["max_position_error_m"] and abs(E1) < 0.01 * abs(E0):
        return "converges"
    return "bounded"


def _cosim_one(config_path: str, scenario: str, t_end: float | None, step: float | None, fmu_dir: str,
               out_dir: str) -> dict[str, Any]:
    """One co-simulation in a worker process; writes its folder, returns its summary."""
    from ..cosim.run import cosimulate

    config = load_config(config_path)
    result = cosimulate(config, scenario, fmu_dir=fmu_dir, step=step, t_end=t_end, progress=False)
    result.write(Path(out_dir) / scenario)
    return result.summary()


def _validate(config: Config, horizon: float | None, step: float | None, jobs: int | None) -> None:
    """Every option and scenario of the demo, as the user typed them (raises ParameterError)."""
    from ..core.equilibrium import check_outside_body, find_equilibrium
    from ..core.scenarios import get_scenario

    labels = {"t_end": "--horizon", "step": "--step"}
    for name in SCENARIOS:
        get_scenario(config, name, step=step, cosim=True, labels=labels,
                     t_end=None if name == "uncontrolled" else horizon)
    if jobs is not None and jobs < 1:
        raise ParameterError(f"--jobs: must be >= 1, got {jobs}")
    check_outside_body(config, find_equilibrium(config))


def run_demo(config_path: str | Path = "models/paper.toml", out: str | Path = "build",
             horizon: float | None = None, step: float | None = None, jobs: int | None = None) -> dict[str, Any]:
    """Run the main job; returns the summary it also writes to ``<out>/demo_summary.json``."""
    from fmpy.validation import validate_fmu

    from ..fmu.build import build_fmus
    from ..report.document import linear_summary, write_report
    from ..cosim.ssp import write_ssp

    out = Path(out)
    config: Config = load_config(config_path)
    _validate(config, horizon, step, jobs)  # before any work: the FMU build alone takes ~30 s
    wall0 = time.perf_counter()
    fmu_dir = out / "fmus"
    print(f"[1/5] building the FMUs into {fmu_dir}", flush=True)
    fmus = build_fmus(fmu_dir)
    problems = {Path(f).name: validate_fmu(str(f)) for f in fmus}
    for name, found in problems.items():
        print(f"      {name}: {'valid' if not found else 'PROBLEMS: ' + '; '.join(found)}")
    print("[2/5] writing the SSP archive", flush=True)
    ssp_path = write_ssp(config, out / "HoveringClosedLoop.ssp", fmu_dir=fmu_dir, step=step or 1.0)
    steps = "each scenario's step" if step is None else f"h = {step:g} s"
    print(f"[3/5] co-simulating {', '.join(SCENARIOS)} through the FMUs (fmpy, predictor-corrector, "
          f"{steps}{'' if horizon is None else f', horizon {horizon:g} s'})", flush=True)
    results_dir = out / "results"
    jobs = jobs or min(len(SCENARIOS), os.cpu_count() or 1)
    with ProcessPoolExecutor(max_workers=jobs) as pool:
        futures = {
            name: pool.submit(_cosim_one, str(config_path), name,
                              None if name == "uncontrolled" else horizon, step, str(fmu_dir), str(results_dir))
            for name in SCENARIOS
        }
        runs = {name: f.result() for name, f in futures.items()}
    print("[4/5] linear analysis and stability report", flush=True)
    linear = linear_summary(config)
    report = write_report(config, out / "report")
    print("[5/5] done", flush=True)

    lin_case = {"uncontrolled": "uncontrolled", "shaping": "shaping", "full": "full", "damping": "damping"}
    rows = []
    for name, s in runs.items():
        case = linear[lin_case[name]]
        rows.append({
            "scenario": name, "behaviour": classify(s), "t_end_s": s["t_end"],
            "final_position_error_m": s["final_position_error_m"],
            "final_attitude_error_deg": s["final_attitude_error_deg"],
            "final_energy_error_J": s["final_energy_error_J"],
            "max_relative_energy_change": s["max_relative_energy_change"],
            "delta_v_m_s": s["delta_v_m_s"],
            "energy_casimir_stable": case["energy_casimir_stable"],
            "linear_verdict": case["linear_verdict"], "agreement": case["agreement"],
            "status": s["status"], "message": s["message"],
        })
    summary = {
        "config": str(config_path), "fmus": [str(f) for f in fmus], "fmu_validation": problems,
        "ssp": str(ssp_path), "results": str(results_dir), "report": {k: str(v) for k, v in report.items()},
        "scenarios": rows, "wall_s": time.perf_counter() - wall0,
    }
    atomic_write_text(out / "demo_summary.json", json.dumps(summary, indent=2, default=str) + "\n")
    _print_summary(summary)
    return summary


def _print_summary(summary: dict[str, Any]) -> None:
    print()
    print("Outputs")
    for f in summary["fmus"]:
        print(f"  FMU        {f}")
    print(f"  SSP        {summary['ssp']}")
    print(f"  results    {summary['results']}/<scenario>/ (timeseries.csv, summary.json, *.png)")
    print(f"  report     {summary['report'].get('html', '')}")
    print()
    head = (f"  {'scenario':<13}{'behaviour':<11}{'t_end [s]':>10}{'|R-R_e| [m]':>13}{'att [deg]':>11}"
            f"{'F_C-F_Ce [J]':>14}{'dv [m/s]':>10}  {'EC stable':<10}{'linear':<22}{'agree':<6}")
    print(head)
    for r in summary["scenarios"]:
        print(f"  {r['scenario']:<13}{r['behaviour']:<11}{r['t_end_s']:>10.4g}{r['final_position_error_m']:>13.3e}"
              f"{r['final_attitude_error_deg']:>11.3e}{r['final_energy_error_J']:>14.3e}"
              f"{_num(r['delta_v_m_s']):>10}  {str(r['energy_casimir_stable']):<10}{r['linear_verdict']:<22}"
              f"{str(r['agreement']):<6}")
        if r["status"] != "ok":
            print(f"    {r['status']}: {r['message']}")
    print(f"\n  wall time {summary['wall_s']:.0f} s; full summary: demo_summary.json")


def _num(x: float) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.3g}"
