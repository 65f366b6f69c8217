"""Cost of a 1 s plant step through the FMU, against the in-process step and one RHS evaluation.

Measured on the paper's full-control case (eq 67 initial state; the controller's
torque and force held over each 1 s step, as in a zero-order-hold co-simulation):

* one evaluation of eq 9 (``Model.rhs_list``, the integrator's hot path);
* ``PlantComponent.do_step(t, 1.0)`` in-process (DOP853, rtol 1e-10);
* the same step through ``AsteroidSpacecraft.fmu`` with fmpy's ``FMU2Slave``:
  ``fmi2DoStep`` alone, and ``setReal`` (6 inputs) + ``doStep`` + ``getReal``
  (18 states), the calls a master makes per plant step;
* the controller: ``ControllerComponent`` in-process against ``setReal`` (18) +
  ``getReal`` (7) through ``HoveringController.fmu``;
* one closed-loop step, through both FMUs and in-process.

Every variant replays the same block of steps from the same saved state
(``set_state`` / ``fmi2SetFMUstate``, outside the timing), alternating between
variants; the figure is the fastest block (``--reps`` blocks of ``--block``
steps), which is robust on a loaded machine.  The FMU and in-process runs follow
the same trajectory bit for bit (checked), so the integrator does the same work.

Run from the repository root::

    .venv/bin/python benchmarks/bench_fmu_step.py [--block 200] [--reps 7] [--fmu-dir build/fmus]
"""

from __future__ import annotations

import argparse
import shutil
import tempfile
import time
import timeit
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

from asteroid_hover.core.components import CONTROLLER_OUTPUT_NAMES, INPUT_NAMES, ControllerComponent, PlantComponent
from asteroid_hover.core.controllers import make_controller
from asteroid_hover.core.dynamics import STATE_NAMES, Model
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.fmu.build import build_fmus
from asteroid_hover.core.params import load_config
from asteroid_hover.core.scenarios import initial_state

PAPER = Path(__file__).resolve().parents[1] / "models" / "paper.toml"


def _load(path: Path, name: str, params: dict[str, float]):
    md = read_model_description(str(path))
    d = extract(str(path))
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName=name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    fmu.instantiate()
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    fmu.setReal([vr[k] for k in params], list(params.values()))
    fmu.exitInitializationMode()
    return fmu, vr, d


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--block", type=int, default=200, help="1 s steps per timed block (default 200)")
    parser.add_argument("--reps", type=int, default=7, help="timed blocks per variant (default 7)")
    parser.add_argument("--fmu-dir", type=Path, default=None,
                        help="directory with the FMUs (default: build them into a temporary directory)")
    args = parser.parse_args()
    n, reps = args.block, args.reps

    config = load_config(PAPER)
    model = Model(config.asteroid, config.spacecraft)
    eq = find_equilibrium(config, model)
    z0 = initial_state(config, eq)
    controller = make_controller(config)  # the paper's full law (eqs 71-72)
    a, sc = config.asteroid, config.spacecraft
    params = {"mu": a.mu, "c20": a.c20, "c22": a.c22, "radius": a.radius, "omega": a.omega,
              "mass": sc.mass, "Ixx": sc.inertia[0], "Iyy": sc.inertia[1], "Izz": sc.inertia[2]}

    tmp = None
    if args.fmu_dir is None:
        tmp = tempfile.mkdtemp(prefix="bench_fmu_")
        fmu_dir = Path(tmp)
        build_fmus(fmu_dir)
    else:
        fmu_dir = args.fmu_dir
    extracted: list[str] = []
    times: dict[str, list[float]] = {}

    def timed(label: str, fn) -> None:
        t0 = time.perf_counter()
        fn()
        times.setdefault(label, []).append((time.perf_counter() - t0) / n)

    try:
        # ---- one RHS evaluation
        zl, ul = z0.tolist(), controller.control(0.0, z0).tolist()
        k = 20000
        rhs = min(timeit.repeat(lambda: model.rhs_list(zl, ul), number=k, repeat=7)) / k

        # ---- the control sequence of a ZOH closed loop (computed once, then replayed)
        comp = PlantComponent(model, z0, eq, rtol=1e-10)
        s0 = comp.get_state()
        controls = []
        for _ in range(n):
            u = controller.control(comp.time, comp.state)
            controls.append(u.tolist())
            comp.set_inputs(u)
            comp.do_step(comp.time, 1.0)
        nfev = comp.integrator.nfev / n
        z_ref = comp.state.copy()
        zs = z_ref.tolist()
        ctrl_comp = ControllerComponent(controller)

        plant, pv, d = _load(fmu_dir / "AsteroidSpacecraft.fmu", "plant", params)
        ctrl, cv, d2 = _load(fmu_dir / "HoveringController.fmu", "controller", params)
        extracted += [d, d2]
        pu, pz = [pv[x] for x in INPUT_NAMES], [pv[x] for x in STATE_NAMES]
        cz, co = [cv[x] for x in STATE_NAMES], [cv[x] for x in CONTROLLER_OUTPUT_NAMES]
        cu = [cv[x] for x in INPUT_NAMES]
        p0, c0 = plant.getFMUstate(), ctrl.getFMUstate()

        def inproc_plant():
            t = 0.0
            for u in controls:
                comp.set_inputs(u)
                comp.do_step(t, 1.0)
                t += 1.0

        def fmu_do_step_only():
            t = 0.0
            for u in controls:
                plant.setReal(pu, u)
                plant.doStep(t, 1.0)
                t += 1.0

        def fmu_plant():
            t = 0.0
            for u in controls:
                plant.setReal(pu, u)
                plant.doStep(t, 1.0)
                plant.getReal(pz)
                t += 1.0

        def inproc_ctrl():
            for _ in range(n):
                ctrl_comp.set_inputs(zs)
                ctrl_comp.outputs(0.0)

        def fmu_ctrl():
            for _ in range(n):
                ctrl.setReal(cz, zs)
                ctrl.getReal(co)

        def inproc_loop():
            t = 0.0
            for _ in range(n):
                ctrl_comp.set_inputs(comp.state)
                out = ctrl_comp.outputs(t)
                comp.set_inputs([out[x] for x in INPUT_NAMES])
                comp.do_step(t, 1.0)
                t += 1.0

        def fmu_loop():
            t = 0.0
            for _ in range(n):
                ctrl.setReal(cz, plant.getReal(pz))
                plant.setReal(pu, ctrl.getReal(cu))
                plant.doStep(t, 1.0)
                ctrl.doStep(t, 1.0)
                t += 1.0

        same = []
        for _ in range(reps):
            comp.set_state(s0)
            timed("inproc_plant", inproc_plant)
            same.append(np.array_equal(comp.state, z_ref))
            plant.setFMUstate(p0)
            timed("fmu_do_step", fmu_do_step_only)
            plant.setFMUstate(p0)
            timed("fmu_plant", fmu_plant)
            same.append(np.array_equal(plant.getReal(pz), z_ref))
            timed("inproc_ctrl", inproc_ctrl)
            timed("fmu_ctrl", fmu_ctrl)
            comp.set_state(s0)
            timed("inproc_loop", inproc_loop)
            z_loop = comp.state.copy()
            plant.setFMUstate(p0)
            ctrl.setFMUstate(c0)
            timed("fmu_loop", fmu_loop)
            same.append(np.array_equal(plant.getReal(pz), z_loop))
        for f, s in ((plant, p0), (ctrl, c0)):
            f.freeFMUstate(s)
            f.terminate()
            f.freeInstance()
    finally:
        for d in extracted:
            shutil.rmtree(d, ignore_errors=True)
        if tmp:
            shutil.rmtree(tmp, ignore_errors=True)

    best = {k: min(v) for k, v in times.items()}
    us = 1e6
    print(f"paper's full-control case: blocks of {n} steps of h = 1 s from eq 67, best of {reps}; "
          f"rtol 1e-10, {nfev:.1f} RHS evaluations per step")
    print(f"{'quantity':56s} {'us':>9s} {'RHS evals':>10s}")
    rows = [
        ("one RHS evaluation (Model.rhs_list)", rhs),
        ("in-process PlantComponent set_inputs + do_step(t, 1 s)", best["inproc_plant"]),
        ("FMU setReal(6) + fmi2DoStep(t, 1 s)", best["fmu_do_step"]),
        ("FMU setReal(6) + fmi2DoStep + getReal(18)", best["fmu_plant"]),
        ("  FMI overhead per plant step", best["fmu_plant"] - best["inproc_plant"]),
        ("in-process ControllerComponent set_inputs + outputs", best["inproc_ctrl"]),
        ("controller FMU setReal(18) + getReal(7)", best["fmu_ctrl"]),
        ("closed-loop step (ZOH), in-process components", best["inproc_loop"]),
        ("closed-loop step (ZOH), through both FMUs", best["fmu_loop"]),
    ]
    for label, cost in rows:
        print(f"{label:56s} {cost * us:9.1f} {cost / rhs:10.1f}")
    print(f"ratio FMU / in-process: plant step {best['fmu_plant'] / best['inproc_plant']:.2f}, "
          f"controller {best['fmu_ctrl'] / best['inproc_ctrl']:.2f}, "
          f"closed loop {best['fmu_loop'] / best['inproc_loop']:.2f}")
    print(f"FMU and in-process trajectories identical bit for bit: {all(same)}")


if __name__ == "__main__":
    main()
