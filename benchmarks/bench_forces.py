"""The closed loop with the forces beyond gravity: compiled engine against the Python core, and against
the unforced compiled loop, side by side in one run (issue 24).

The case is the study's at Bennu (``models/asteroids/bennu.toml``: the robust law with the roll gains,
its Keplerian Sun from perihelion): the truth is the homogeneous ellipsoid with SRP (offset centre of
pressure) and the Sun's tide, the controller designed on eq 7 (``truth_config``). One case, DOP853,
the same rtol, output every 500 s, through :func:`asteroid_hover.sim.ensemble.run_closed_loop`:

* ``python``: the Python engine on the forced plant (``TruthBatch`` of the core's ForcedModel);
* ``compiled``: the compiled engine's fused loop with the environment (``ah_forced_kernels``);
* ``compiled, unforced``: the same loop in the same ellipsoid without SRP and the tide (``ah_loop_kernels``
  in that field), the cost the forces add;
* ``compiled, degree 2``: the paper's loop in eq 7 without forces, for scale.

Each is timed best of ``--repeat`` (the Python run once: ``--python-horizon`` caps its horizon; its
ratio is per step, so the horizons need not match). The figures are the ratios of wall time per
accepted step (steps differ between the loops: the forces and the field change the step-size
sequence); the load average is recorded, the machine being shared. Run from the repository root::

    .venv/bin/python benchmarks/bench_forces.py [--t-end 1e5] [--python-horizon 2e4] [--rtol 1e-10]
        [--repeat 3] [--out build/bench]

Writes ``<out>/bench_forces.json``.
"""

from __future__ import annotations

import argparse
import json
import os
import time
from pathlib import Path

import numpy as np

from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.environment.build import truth_config
from asteroid_hover.core.environment.plant import TruthBatch
from asteroid_hover.core.params import load_config
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import config_path, jsonable
from asteroid_hover.sim.ensemble import run_closed_loop


def _load() -> str:
    try:
        return " ".join(f"{x:.2f}" for x in os.getloadavg())
    except OSError:  # pragma: no cover
        return "n/a"


def _run(plant, setup: Setup, ctrl, t_end: float, rtol: float, engine: str, repeat: int) -> dict:
    """Best wall time of ``repeat`` runs of one case, its steps and final state."""
    best, res = np.inf, None
    for _ in range(repeat):
        t0 = time.perf_counter()
        res = run_closed_loop(TruthBatch([plant]), ctrl, setup.z0[None, :], t_end, 500.0, rtol=rtol,
                              engine=engine, method="dop853", max_steps=10**7)
        best = min(best, time.perf_counter() - t0)
    assert res is not None and res.stats["engine"] == engine, res.stats.get("engine")
    steps = int(res.stats["steps_max"])
    return {"status": str(res.status[0]), "t_end": t_end, "wall_s": best, "steps": steps,
            "us_per_step": 1e6 * best / steps, "z_final": res.z_final[0].tolist()}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--t-end", type=float, default=1e5, help="horizon of the compiled runs [s] (default 1e5)")
    ap.add_argument("--python-horizon", type=float, default=2e4, help="horizon of the Python run [s] (default 2e4)")
    ap.add_argument("--rtol", type=float, default=1e-10, help="rtol of every run (default 1e-10)")
    ap.add_argument("--repeat", type=int, default=3, help="timings of each compiled run, best kept (default 3)")
    ap.add_argument("--out", default="build/bench", help="folder of bench_forces.json")
    args = ap.parse_args(argv)

    bennu = load_config(config_path("bennu"))
    forced = Setup.from_config(truth_config(bennu, ("ellipsoid", "srp", "tide"), "degree2"))
    paper = Setup.from_config(bennu)
    law = "robust"
    ctrl = forced.controller(law)
    load_before = _load()
    runs = {
        "compiled": _run(forced.truth, forced, ctrl, args.t_end, args.rtol, "compiled", args.repeat),
        "compiled, unforced": _run(forced.truth.base, forced, ctrl, args.t_end, args.rtol, "compiled", args.repeat),
        "compiled, degree 2": _run(paper.model, paper, paper.controller(law), args.t_end, args.rtol, "compiled",
                                   args.repeat),
        "python": _run(forced.truth, forced, ctrl, args.python_horizon, args.rtol, "python", 1),
    }
    # the two engines on the same forced loop over the Python run's horizon (the figures' check)
    short = _run(forced.truth, forced, ctrl, args.python_horizon, args.rtol, "compiled", 1)
    agreement = float(np.max(np.abs(np.subtract(short["z_final"], runs["python"]["z_final"])) / STATE_SCALE))
    felt = float(np.max(np.abs(np.subtract(runs["compiled"]["z_final"], runs["compiled, unforced"]["z_final"]))
                        / STATE_SCALE))
    per_step = {name: r["us_per_step"] for name, r in runs.items()}
    out = {"case": f"Bennu, {law} law, ellipsoid + SRP + tide (design eq 7), rtol {args.rtol:g}, DOP853",
           "runs": runs,
           "ratios": {"python / compiled (per step)": per_step["python"] / per_step["compiled"],
                      "compiled / compiled unforced (per step)": per_step["compiled"] / per_step["compiled, unforced"],
                      "compiled / compiled degree 2 (per step)": per_step["compiled"] / per_step["compiled, degree 2"],
                      "compiled / compiled unforced (wall)": runs["compiled"]["wall_s"]
                      / runs["compiled, unforced"]["wall_s"]},
           "engines_agree_over_python_horizon": agreement, "forces_felt_at_t_end": felt,
           "load": [load_before, _load()]}
    for name, r in runs.items():
        print(f"{name:20s} {r['status']:4s} {r['t_end']:8.3g} s  {r['steps']:7d} steps  {r['wall_s']:8.3f} s  "
              f"{r['us_per_step']:8.2f} us/step")
    for name, v in out["ratios"].items():
        print(f"{name:42s} {v:8.2f}")
    print(f"compiled vs python final state over {args.python_horizon:g} s: {agreement:.2g} of the state scales; "
          f"the forces move the final state by {felt:.2g}; load {out['load']}")
    path = Path(args.out)
    path.mkdir(parents=True, exist_ok=True)
    (path / "bench_forces.json").write_text(json.dumps(jsonable(out), indent=2) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
