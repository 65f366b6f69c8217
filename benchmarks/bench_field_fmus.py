"""The plant FMUs in the truth fields: agreement with the in-process plants and the cost of a step.

For the paper's asteroid as its 2000 kg/m^3 ellipsoid, the 2000-face polyhedron of it and the
ellipsoid's own harmonics to degree 16 (the paper config's ``[gravity]``), one run each:

* each plant (pythonfmu, native FMI 2.0 CoSimulation; the Python core's ``PlantComponent`` and
  the compiled engine's ``CompiledPlant``) over ``--steps`` communication steps of 10 s with the
  inputs held, from eq 67-like offsets, rtol 1e-11: the largest difference from the Python core
  over the run, relative to the state scales, and the wall time per step (ratios to the native FMU);
* the paper's law (designed in the field) through the native plant FMU with the polyhedron
  against the same loop with the in-process plant (the Python master, 1 s steps, ``--loop`` s).

Run from the repository root (builds the FMUs in a temporary folder, ~3 min)::

    .venv/bin/python benchmarks/bench_field_fmus.py [--steps N] [--loop T]
"""

from __future__ import annotations

import argparse
import tempfile
import time

import numpy as np

from asteroid_hover.compiled.components import CompiledPlant
from asteroid_hover.core.components import STATE_SCALE, ControllerComponent, PlantComponent
from asteroid_hover.core.fmu_parameters import plant_values
from asteroid_hover.core.params import InitialCondition, load_config
from asteroid_hover.core.setup import Setup
from asteroid_hover.cosim.components import FMUPlant
from asteroid_hover.coupling import run_coupled
from asteroid_hover.fmu.build import build_fmus
from asteroid_hover.fmu import native_paths
from asteroid_hover.fmu.native import build_native_fmus
from asteroid_hover.io import PAPER_CONFIG

OFFSETS = InitialCondition(rotation_deg=(2.0, -3.0, 5.0), position_offset=(0.01, -0.02, 0.005), rate_scale=1.01)
U = np.array([2e-3, -1e-3, 5e-4, 1e-3, 2e-3, -1.5e-3])


def _run(plant, n: int) -> tuple[np.ndarray, float]:
    plant.set_inputs(U)
    rows, t0 = [], time.perf_counter()
    for k in range(n):
        plant.do_step(10.0 * k, 10.0)
        rows.append(plant.read_outputs() if hasattr(plant, "read_outputs") else plant.state.copy())
    return np.array(rows), (time.perf_counter() - t0) / n


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=30)
    ap.add_argument("--loop", type=float, default=300.0)
    args = ap.parse_args()
    cfg = load_config(PAPER_CONFIG)
    print("| field | plant | max |z - z_core| / scale | wall per 10 s step [ms] | vs native |")
    print("|---|---|---|---|---|")
    with tempfile.TemporaryDirectory() as tmp:
        for name in ("ellipsoid", "polyhedron", "harmonics"):
            config = cfg.with_(gravity=cfg.gravity.with_model(name))
            py = build_fmus(f"{tmp}/{name}", config=config)
            build_native_fmus(f"{tmp}/{name}", pythonfmu_fmus=py, fmi_versions=(2,))
            setup = Setup.from_config(config.with_(initial=OFFSETS))
            values = plant_values(setup, rtol=1e-11)
            plants = {"core (Python)": PlantComponent(setup.model, setup.z0, setup.equilibrium, rtol=1e-11),
                      "compiled": CompiledPlant(setup.model, setup.z0, setup.equilibrium, rtol=1e-11)}
            runs = {k: _run(p, args.steps) for k, p in plants.items()}
            for kind, path in (("native FMI 2.0 CS", native_paths(f"{tmp}/{name}", 2)["AsteroidSpacecraft"]),
                               ("pythonfmu", py[0])):
                with FMUPlant(path, values) as plant:
                    runs[kind] = _run(plant, args.steps)
            core, native = runs["core (Python)"][0], runs["native FMI 2.0 CS"][1]
            for kind, (z, wall) in runs.items():
                err = np.max(np.abs(z - core) / STATE_SCALE)
                print(f"| {name} | {kind} | {err:.2e} | {1e3 * wall:.2f} | {wall / native:.2f} |")
            if name == "polyhedron":
                ctrl = setup.controller("paper")
                kw = dict(t_end=args.loop, step=1.0, record_every=10)
                t0 = time.perf_counter()
                ref = run_coupled(PlantComponent(setup.model, setup.z0, setup.equilibrium, rtol=1e-11),
                                  ControllerComponent(ctrl), **kw)
                t1 = time.perf_counter()
                with FMUPlant(native_paths(f"{tmp}/{name}", 2)["AsteroidSpacecraft"], values) as plant:
                    got = run_coupled(plant, ControllerComponent(ctrl), **kw)
                t2 = time.perf_counter()
                err = max(np.max(np.abs(a - b) / STATE_SCALE) for a, b in zip(got.z, ref.z))
                loop = (f"closed loop (paper's law, {args.loop:g} s, 1 s steps), native polyhedron FMU vs "
                        f"in-process: {err:.2e} of the state scales; wall {t2 - t1:.1f} s vs {t1 - t0:.1f} s")
    print()
    print(loop)


if __name__ == "__main__":
    main()
