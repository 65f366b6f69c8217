"""Native against pythonfmu FMUs: one closed-loop communication step, and the paper's full-law scenario.

Both kinds run through fmpy with the package's master (:func:`asteroid_hover.coupling.run_coupled`)
on the paper's case (eq 67 initial state, the full law of eqs 71-72, plant rtol 1e-11):

* the cost of one closed-loop communication step of h = 1 s: the bare FMI calls of a
  zero-order-hold step through fmpy, and the package's master around them with zero-order
  hold (one plant step) and predictor-corrector (two plant steps and a rollback), the
  fastest of ``--reps`` blocks of ``--block`` steps (the master's own Python costs the same
  for both kinds, so the ratio of the bare calls is the FMUs' own);
* the wall time of the full-law scenario (``--horizon``, default the paper's 2e5 s, h = 1 s,
  predictor-corrector) through :func:`asteroid_hover.cosim.run.cosimulate`, and the largest
  state difference of the two runs (per state-block scale).

Run from the repository root (the full horizon takes a few minutes through pythonfmu)::

    .venv/bin/python benchmarks/bench_native_fmu.py [--block 500] [--reps 5] [--horizon 2e5] [--fmu-dir DIR]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import numpy as np

from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.fmu_parameters import controller_values, plant_values
from asteroid_hover.core.scenarios import PLANT_RTOL
from asteroid_hover.core.setup import Setup
from asteroid_hover.cosim.components import FMUController, FMUPlant
from asteroid_hover.cosim.run import FMU_KINDS, cosimulate, ensure_fmus
from asteroid_hover.coupling import run_coupled

PAPER = Path(__file__).resolve().parents[1] / "models" / "paper.toml"


def fmi_step_cost(kind: str, fmu_dir: Path, setup: Setup, block: int, reps: int) -> float:
    """Seconds per closed-loop communication step made of the bare FMI calls through fmpy.

    Per step: getReal (18 plant states), setReal (18 controller inputs), getReal (6 controller
    outputs), setReal (6 plant inputs), doStep of both; fmpy's ctypes function pointers on
    preallocated arrays, no master around them.
    """
    plant_fmu, ctrl_fmu = ensure_fmus(fmu_dir, kind)
    best = np.inf
    with FMUPlant(plant_fmu, plant_values(setup, rtol=PLANT_RTOL)) as plant, \
            FMUController(ctrl_fmu, controller_values(setup.config, "paper")) as ctrl:
        p, c = plant.fmu, ctrl.fmu
        pc, cc = p.component, c.component
        z, u = plant._z, plant._u
        t = 0.0
        for _ in range(reps):
            t0 = time.perf_counter()
            for _ in range(block):
                p.fmi2GetReal(pc, plant._vr_z, 18, z)
                c.fmi2SetReal(cc, ctrl._vr_z, 18, z)
                c.fmi2GetReal(cc, ctrl._vr_u, 6, u)
                p.fmi2SetReal(pc, plant._vr_u, 6, u)
                p.fmi2DoStep(pc, t, 1.0, 1)
                c.fmi2DoStep(cc, t, 1.0, 1)
                t += 1.0
            best = min(best, (time.perf_counter() - t0) / block)
    return best


def step_cost(kind: str, fmu_dir: Path, setup: Setup, coupling: str, block: int, reps: int) -> float:
    """Seconds per closed-loop communication step (h = 1 s) through the master, the fastest block."""
    plant_fmu, ctrl_fmu = ensure_fmus(fmu_dir, kind)
    best = np.inf
    for _ in range(reps):
        with FMUPlant(plant_fmu, plant_values(setup, rtol=PLANT_RTOL)) as plant, \
                FMUController(ctrl_fmu, controller_values(setup.config, "paper")) as ctrl:
            t0 = time.perf_counter()
            run = run_coupled(plant, ctrl, float(block), 1.0, coupling, record_every=block, progress=False)
            best = min(best, (time.perf_counter() - t0) / block)
            assert run.status == "ok", run.message
    return best


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--block", type=int, default=500, help="communication steps per timed block (default 500)")
    parser.add_argument("--reps", type=int, default=5, help="timed blocks per variant (default 5)")
    parser.add_argument("--horizon", type=float, default=2e5, help="full-law scenario horizon [s] (default 2e5)")
    parser.add_argument("--fmu-dir", type=Path, default=None, help="FMU folder (default: built into a temp folder)")
    args = parser.parse_args()
    setup = Setup.load(PAPER)
    with tempfile.TemporaryDirectory(prefix="bench_native_") as tmp:
        fmu_dir = args.fmu_dir or Path(tmp)
        for kind in FMU_KINDS:
            ensure_fmus(fmu_dir, kind)
        print("one closed-loop communication step (h = 1 s, full law, through fmpy), fastest block:")
        costs = {kind: fmi_step_cost(kind, fmu_dir, setup, args.block, args.reps) for kind in FMU_KINDS}
        print(f"  {'FMI calls only':<26} native {1e6 * costs['native']:8.1f} us   pythonfmu "
              f"{1e6 * costs['pythonfmu']:8.1f} us   ratio {costs['pythonfmu'] / costs['native']:6.1f}x")
        for coupling in ("zoh-gauss-seidel", "predictor-corrector"):
            for kind in FMU_KINDS:
                costs[kind, coupling] = step_cost(kind, fmu_dir, setup, coupling, args.block, args.reps)
            ratio = costs["pythonfmu", coupling] / costs["native", coupling]
            print(f"  master {coupling:<19} native {1e6 * costs['native', coupling]:8.1f} us   pythonfmu "
                  f"{1e6 * costs['pythonfmu', coupling]:8.1f} us   ratio {ratio:6.1f}x")
        print(f"paper's full-law scenario, {args.horizon:g} s at h = 1 s, predictor-corrector (cosimulate):")
        runs = {}
        for kind in FMU_KINDS:
            t0 = time.perf_counter()
            runs[kind] = cosimulate(setup, "full", fmu_dir=fmu_dir, t_end=args.horizon, step=1.0,
                                    coupling="predictor-corrector", progress=False, fmus=kind)
            print(f"  {kind:<10} wall {time.perf_counter() - t0:8.1f} s   status {runs[kind].status}")
        n = min(len(runs["native"].t), len(runs["pythonfmu"].t))
        diff = np.max(np.abs(runs["native"].z[:n] - runs["pythonfmu"].z[:n]) / STATE_SCALE)
        print(f"  max |z_native - z_pythonfmu| / state scale over the run: {diff:.2e}")


if __name__ == "__main__":
    main()
