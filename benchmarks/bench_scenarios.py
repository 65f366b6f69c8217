"""Full-horizon closed-loop scenarios, in-process: wall time, RHS evaluations, errors, effort.

Runs the paper's scenarios over their full horizons (the test suite uses shortened
ones) and the paper's unregularised law both in continuous time (where the step
size collapses) and sampled with a zero-order hold or the predictor-corrector
coupling at 1 s and 10 s.  Cases run in parallel (``--jobs``, default 2).

Writes ``build/bench/scenarios.md`` (a Markdown table) and ``build/bench/scenarios.json``
and prints the table.

Usage::

    .venv/bin/python benchmarks/bench_scenarios.py [--jobs 2] [--out build/bench] [--scale 1.0] [--only NAME ...]

``--scale 0.05`` shortens every horizon (a smoke test of the script).
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import sys
import time
from dataclasses import replace
from multiprocessing import Pool
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "toolbox" / "src"))

from asteroid_hover.core.dynamics import Model  # noqa: E402
from asteroid_hover.core.params import load_config  # noqa: E402
from asteroid_hover.sim.simulate import simulate  # noqa: E402

CONFIG = ROOT / "models" / "paper.toml"

#: name, scenario, horizon [s], sample step [s] or None, coupling, overrides of [dissipation]
CASES: list[tuple[str, str, float, float | None, str | None, dict[str, Any]]] = [
    ("uncontrolled", "uncontrolled", 3e4, None, None, {}),
    ("shaping", "shaping", 2e5, None, None, {}),
    ("full (eps 1e-6)", "full", 2e5, None, None, {}),
    ("damping (config)", "damping", 2e5, None, None, {}),
    ("damping (D_v 1.5)", "damping", 2e5, None, None, {"damping_v": (1.5, 1.5, 1.5)}),
    ("paper exact, continuous", "full", 2e5, None, None, {"epsilon": 0.0}),
    ("paper exact, h 1 s ZOH", "full", 2e5, 1.0, "zoh-gauss-seidel", {"epsilon": 0.0}),
    ("paper exact, h 1 s PC", "full", 2e5, 1.0, "predictor-corrector", {"epsilon": 0.0}),
    ("paper exact, h 10 s ZOH", "full", 2e5, 10.0, "zoh-gauss-seidel", {"epsilon": 0.0}),
    ("paper exact, h 10 s PC", "full", 2e5, 10.0, "predictor-corrector", {"epsilon": 0.0}),
]

_RHS_CALLS = [0]


def _count_rhs() -> None:
    """Count every evaluation of eq 9 (the integrators' counters are rolled back with the plant state)."""
    original = Model.rhs_list

    def counted(self, z, u):  # noqa: ANN001
        _RHS_CALLS[0] += 1
        return original(self, z, u)

    Model.rhs_list = counted


def _settling(t: np.ndarray, pos: np.ndarray, att: np.ndarray, p: float, a: float) -> float | None:
    bad = np.flatnonzero((pos >= p) | (att >= a))
    if bad.size == 0:
        return float(t[0])
    return None if bad[-1] == t.size - 1 else float(t[bad[-1] + 1])


def run_case(case: tuple, scale: float = 1.0) -> dict[str, Any]:
    name, scenario, t_end, step, coupling, diss = case
    cfg = load_config(CONFIG)
    if diss:
        cfg = cfg.with_(dissipation=replace(cfg.dissipation, **diss))
    _RHS_CALLS[0] = 0
    wall0 = time.perf_counter()
    res = simulate(cfg, scenario, t_end=t_end * scale, sample_step=step, coupling=coupling, progress=False)
    wall = time.perf_counter() - wall0
    s = res.summary()
    pos, att, E = res.position_error, res.attitude_error_deg, res.energy_error
    return {
        "case": name, "scenario": scenario, "sample_step": step, "coupling": coupling, "dissipation": diss,
        "status": s["status"], "message": s["message"], "t_end_requested": t_end * scale, "t_end": s["t_end"],
        "wall_s": wall, "rhs_evaluations": _RHS_CALLS[0],
        "final_position_error_m": s["final_position_error_m"], "final_attitude_error_deg": s["final_attitude_error_deg"],
        "max_position_error_m": s["max_position_error_m"], "max_attitude_error_deg": s["max_attitude_error_deg"],
        "initial_energy_error_J": s["initial_energy_error_J"], "final_energy_error_J": s["final_energy_error_J"],
        "max_energy_error_J": float(E.max()),
        "max_relative_energy_change": s["max_relative_energy_change"],
        "energy_non_increasing": s["energy_non_increasing"],
        "max_casimir_drift": s["max_casimir_drift"],
        "peak_torque_Nm": s["peak_torque_Nm"], "peak_force_N": s["peak_force_N"],
        "torque_impulse_Nms": s["torque_impulse_Nms"], "delta_v_m_s": s["delta_v_m_s"],
        "time_to_1m_0.1deg_s": _settling(res.t, pos, att, 1.0, 0.1),
        "time_to_1cm_0.01deg_s": _settling(res.t, pos, att, 1e-2, 1e-2),
    }


def _worker(args: tuple) -> dict[str, Any]:
    case, scale = args
    try:
        return run_case(case, scale)
    except Exception as exc:  # report, do not lose the other cases
        return {"case": case[0], "status": "error", "message": f"{type(exc).__name__}: {exc}"}


def _init() -> None:
    _count_rhs()


def _g(x: Any, spec: str = ".3g") -> str:
    if x is None:
        return "not reached"
    if isinstance(x, float) and not math.isfinite(x):
        return "n/a"
    return format(x, spec)


def markdown(rows: list[dict[str, Any]], meta: dict[str, Any]) -> str:
    head = ["case", "status", "t reached [s]", "wall [s]", "RHS evals", "final dR [m]", "final att [deg]",
            "max dR [m]", "max att [deg]", "F_C-F_C(z_e) 0 -> end [J]", "max rel. dF_C", "F_C non-incr.",
            "Casimir drift", "peak T [N m]", "peak F [N]", "int T dt [N m s]", "delta-v [m/s]",
            "t to 1 m/0.1 deg [s]", "t to 1 cm/0.01 deg [s]"]
    lines = [f"# In-process scenarios ({meta['config']})", "",
             f"{meta['date']}, {meta['machine']}, {meta['jobs']} parallel jobs, horizons x {meta['scale']:g}, "
             f"total wall {meta['total_wall_s']:.0f} s. `benchmarks/bench_scenarios.py`; RHS evals count every "
             "evaluation of eq 9, including the predictor steps that the predictor-corrector rolls back.", "",
             "| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        if r["status"] == "error":
            lines.append(f"| {r['case']} | error: {r['message']} |" + " |" * (len(head) - 2))
            continue
        cells = [
            r["case"], r["status"], _g(r["t_end"], ".6g"), _g(r["wall_s"], ".1f"), _g(r["rhs_evaluations"], "d"),
            _g(r["final_position_error_m"]), _g(r["final_attitude_error_deg"]),
            _g(r["max_position_error_m"]), _g(r["max_attitude_error_deg"]),
            f"{_g(r['initial_energy_error_J'])} -> {_g(r['final_energy_error_J'])}",
            _g(r["max_relative_energy_change"], ".2e"), "yes" if r["energy_non_increasing"] else "no",
            _g(r["max_casimir_drift"], ".1e"), _g(r["peak_torque_Nm"]), _g(r["peak_force_N"]),
            _g(r["torque_impulse_Nms"]), _g(r["delta_v_m_s"]),
            _g(r["time_to_1m_0.1deg_s"], ".6g"), _g(r["time_to_1cm_0.01deg_s"], ".6g"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    failed = [r for r in rows if r.get("message")]
    if failed:
        lines += ["", "Messages:", ""]
        lines += [f"- **{r['case']}**: {' '.join(r['message'].split())}" for r in failed]
    return "\n".join(lines) + "\n"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--jobs", type=int, default=2, help="parallel processes (default 2)")
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "bench", help="output folder")
    ap.add_argument("--scale", type=float, default=1.0, help="multiply every horizon (smoke test: 0.05)")
    ap.add_argument("--only", nargs="*", default=None, help="run only cases whose name contains one of these")
    args = ap.parse_args(argv)
    cases = [c for c in CASES if not args.only or any(o in c[0] for o in args.only)]
    # Longest first, so that the two workers finish together.
    order = sorted(range(len(cases)), key=lambda i: -(cases[i][2] / (cases[i][3] or 20.0)))
    t0 = time.perf_counter()
    with Pool(max(1, args.jobs), initializer=_init) as pool:
        done = pool.map(_worker, [(cases[i], args.scale) for i in order], chunksize=1)
    by_name = {r["case"]: r for r in done}
    rows = [by_name[c[0]] for c in cases]
    meta = {"config": str(CONFIG.relative_to(ROOT)), "date": time.strftime("%Y-%m-%d %H:%M"),
            "machine": f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
                       f"Python {platform.python_version()}",
            "jobs": args.jobs, "scale": args.scale, "total_wall_s": time.perf_counter() - t0}
    args.out.mkdir(parents=True, exist_ok=True)
    text = markdown(rows, meta)
    (args.out / "scenarios.md").write_text(text, encoding="utf-8")
    (args.out / "scenarios.json").write_text(json.dumps({"meta": meta, "cases": rows}, indent=2, default=str) + "\n",
                                             encoding="utf-8")
    print(text)
    return 0 if all(r["status"] != "error" for r in rows) else 1


if __name__ == "__main__":
    raise SystemExit(main())
