"""In-process closed-loop simulator: the reference the FMU co-simulation is checked against.

Two modes, each with two engines (``engine``): the compiled core (:mod:`asteroid_hover.compiled`:
the generated C, built on first use; the default when a C compiler is found) and the Python
reference (the fallback, with one warning, on a machine without one).  Both run the same
DOP853 with the same step control and tolerances; the compiled engine's continuous mode
adds the stiff RODAS4 (``method``: "auto", its default, switches to it on stiff stretches
only, docs/stiff.md).  Results say which in ``stats["engine"]`` and ``stats["method"]``.

continuous
    plant + controller integrated as one ODE by :class:`~.integrator.DOP853`
    (the integrals of |T| and |F| ride along as two extra states, so the effort
    figures are exact); compiled: one C call (``ah_loop.c``) for the whole run.
    A discontinuous law (the paper's eqs 68-69 with epsilon = 0) makes the step
    size collapse; the run then stops with status "failed" and says so instead
    of hanging.
sampled
    the controller is sampled at ``sample_step`` and coupled by one of the
    co-simulation schemes, using the very master of :mod:`asteroid_hover.coupling`
    with in-process components (compiled: the plant and controller in C,
    :mod:`asteroid_hover.compiled.components`).

Examples
--------
>>> from asteroid_hover.core.params import load_config
>>> from asteroid_hover.io import PAPER_CONFIG
>>> from asteroid_hover.sim.simulate import simulate
>>> res = simulate(load_config(PAPER_CONFIG), "shaping", t_end=2000.0, progress=False)
>>> res.status, res.stats["engine"] in ("compiled", "python")
('ok', True)
"""

from __future__ import annotations

import time as _time
from typing import Any

import numpy as np

from ..compiled.components import CompiledController, CompiledPlant
from ..compiled.coupled import run_coupled_compiled
from ..compiled.engine import resolve_engine, resolve_method, resolve_truth_engine, truth_unsupported
from ..compiled.loop import METHOD_NAMES, Grid, LoopRuns, RunOptions, run_cases
from ..core.components import ControllerComponent, PlantComponent
from ..core.controllers import HoveringController
from ..core.effort import augmented_scale, closed_loop_with_effort, effort_figures, effort_magnitudes
from ..core.integrator import DOP853, INTEGRATION_FAILURES, IntegrationError
from ..core.params import Config, ParameterError
from ..core.scenarios import PLANT_RTOL, Scenario, get_scenario
from ..core.setup import Setup
from ..coupling import progress_bar, run_coupled, stop_requested
from .results import SimulationResult

__all__ = ["simulate", "simulate_continuous", "simulate_sampled"]


def simulate(setup: Setup | Config, scenario: Scenario | str, *, t_end: float | None = None,
             sample_step: float | None = None, coupling: str | None = None,
             output_step: float | None = None, rtol: float = PLANT_RTOL,
             progress: bool = False, engine: str | None = None, method: str | None = None) -> SimulationResult:
    """Run a scenario in-process; keyword arguments override the scenario's settings.

    Parameters
    ----------
    setup : Setup or Config
        The worked-out setup (a config is worked out here).
    scenario : Scenario or str
        A :class:`~.scenarios.Scenario` or the name of one (``uncontrolled``,
        ``shaping``, ``full``, ``damping`` or a ``[scenario.NAME]`` of the config).
    t_end, sample_step, output_step : float, optional
        Horizon, controller sampling step and recording step [s].
    coupling : str, optional
        Coupling of a sampled controller.
    rtol : float
        Integrator relative tolerance (absolute tolerances scaled per component).
    progress : bool
        Show a progress bar (off by default: library calls are quiet; the CLI asks for it).
    engine : {"compiled", "python"}, optional
        The compiled core or the Python reference; None: compiled when a C compiler is
        found (else Python, after one warning per process) and the controller is one the
        generated C runs.
    method : {"auto", "dop853", "rosenbrock", "radau", "auto-radau"}, optional
        The compiled engine's integrator in the continuous mode (None: "auto", DOP853 with a
        switch to the stiff RODAS4 where the loop turns stiff, docs/stiff.md); the Python
        engine and the sampled mode run DOP853 ("dop853").  ``stats`` records the time
        integrated by each method and the switches.
    """
    setup = Setup.of(setup)
    if isinstance(scenario, str):
        scenario = get_scenario(setup.config, scenario, t_end=t_end, sample_step=sample_step,
                                coupling=coupling, output_step=output_step)
    controller = setup.scenario_controller(scenario)
    if scenario.sample_step is None:
        return simulate_continuous(controller, setup.z0, scenario, rtol=rtol, progress=progress, engine=engine,
                                   method=method, plant=setup.truth)
    if method not in (None, "dop853"):
        raise ParameterError(f"method {method}: the sampled mode steps the plant with dop853 (a stiff method is "
                             "for the continuous mode)")
    return simulate_sampled(controller, setup.z0, scenario, rtol=rtol, progress=progress, engine=engine,
                            plant=setup.truth)


def _interval_steps(output_step: float) -> int:
    """The step budget per output interval of a continuous run (a mean step of ~20 ms): it ends a
    chattering run quickly; a smooth law needs at most ~110 steps per 20 s interval here."""
    return 2_000 + int(50 * output_step)


def simulate_continuous(controller: HoveringController, z0: np.ndarray, scenario: Scenario,
                        rtol: float = PLANT_RTOL, progress: bool = False,
                        engine: str | None = None, method: str | None = None, plant: Any = None) -> SimulationResult:
    """Integrate plant and controller as one ODE, sampling every ``output_step`` (``engine``,
    ``method``: see :func:`simulate`; ``plant``: the truth environment's, None: the controller's model)."""
    engine = resolve_engine(engine, controller) if plant is None else \
        resolve_truth_engine(engine, truth_unsupported([plant], single=True), controller)
    method = resolve_method(method, engine)
    if engine == "compiled":
        return _continuous_compiled(controller, z0, scenario, rtol, progress, method,
                                    controller.model if plant is None else plant)
    # y = [z, int |T| dt, int |F| dt, the controller's internal states (robust law)]
    ode = DOP853(closed_loop_with_effort(controller.model if plant is None else plant, controller), rtol=rtol,
                 atol=rtol * augmented_scale(controller), min_step=1e-6,
                 max_steps=_interval_steps(scenario.output_step))
    grid = _grid(scenario.t_end, scenario.output_step)
    ys = [np.r_[z0, 0.0, 0.0, controller.initial_state(z0)]]
    status, message, cause = "ok", "", None
    wall0 = _time.perf_counter()
    with progress_bar(grid.size - 1, progress, unit="sample", desc=f"simulate {scenario.name}") as bar:
        points = ode.dense(grid[0], ys[0], grid[1:])  # dense output: the output times do not cut the steps
        for t0 in grid[:-1]:
            try:
                if stop_requested():
                    raise KeyboardInterrupt
                ys.append(next(points))
            except IntegrationError as exc:
                status, message, cause = "failed", f"integration stopped: {exc}", exc.kind
                break
            except KeyboardInterrupt:  # Ctrl-C: keep the samples done
                status, message = "interrupted", f"interrupted (Ctrl-C) at t = {t0:g} s"
                break
            bar.update(1)
    wall = _time.perf_counter() - wall0
    Y = np.array(ys)
    t = grid[:Y.shape[0]]
    z, x = Y[:, :18], Y[:, 20:]
    u = controller.control(t, z, x)
    stats = {
        "mode": "continuous", "engine": "python", "method": "dop853", "rtol": rtol,
        **effort_figures(Y[-1, 18], Y[-1, 19], *effort_magnitudes(u.T)),
        "wall_s": wall, "rhs_evaluations": ode.nfev, "steps": ode.naccept, "rejected_steps": ode.nreject,
    }
    return SimulationResult(t, z, u, controller, scenario.name, scenario.t_end, status, message, stats,
                            x=x if controller.n_states else None, cause=cause)


def _method_stats(runs: LoopRuns, i: int) -> dict:
    """What case i of a compiled run says of its methods: the methods used, the time [s] and the steps
    of each (``dop853_s``, ``rosenbrock_s``, ``dop853_steps``, ...), the switches, where RODAS4 first
    took over (NaN: never) and the closed-loop Jacobians evaluated."""
    out: dict = {"methods_used": runs.methods_used(i)}
    for k, name in enumerate(METHOD_NAMES):
        out[f"{name}_s"] = float(runs.method_time[i, k])
        out[f"{name}_steps"] = int(runs.method_steps[i, k])
    out.update(method_switches=int(runs.switches[i]), first_stiff_s=float(runs.t_first_stiff[i]),
               jacobians=int(runs.jacobians[i]))
    return out


def _continuous_compiled(controller: HoveringController, z0: np.ndarray, scenario: Scenario, rtol: float,
                         progress: bool, method: str, plant: Any) -> SimulationResult:
    """:func:`simulate_continuous` in one C call: the same step control, budget and messages (DOP853;
    ``method`` "auto" or "rosenbrock" adds RODAS4); ``plant``: the true plant (eq 9 in its field)."""
    grid = _grid(scenario.t_end, scenario.output_step)
    options = RunOptions(rtol=rtol, atol=rtol * augmented_scale(controller), min_step=1e-6,
                         interval_steps=_interval_steps(scenario.output_step), method=method)
    with progress_bar(grid.size - 1, progress, unit="sample", desc=f"simulate {scenario.name}") as bar:
        runs = run_cases(controller, [plant], np.asarray(z0, dtype=float)[None, :], Grid.of(grid),
                         options, on_progress=lambda cases, intervals: bar.update(intervals - bar.n))
    n, code = int(runs.n_recorded[0]), runs.status(0)
    Y, u = runs.Y[0, :n], runs.U[0, :n]
    status, message = {"ok": ("ok", ""), "interrupted": ("interrupted", runs.message[0])}.get(
        code, ("failed", f"integration stopped: {runs.message[0]}"))
    cause = code if code in INTEGRATION_FAILURES else None
    stats = {
        "mode": "continuous", "engine": "compiled", "method": method, "rtol": rtol,
        **effort_figures(Y[-1, 18], Y[-1, 19], *effort_magnitudes(u.T)),
        "wall_s": runs.wall_s, "rhs_evaluations": int(runs.nfev[0]), "steps": int(runs.steps[0]),
        "rejected_steps": int(runs.rejected[0]), **_method_stats(runs, 0),
    }
    return SimulationResult(grid[:n], Y[:, :18], u, controller, scenario.name, scenario.t_end, status, message,
                            stats, x=Y[:, 20:] if controller.n_states else None, cause=cause)


def simulate_sampled(controller: HoveringController, z0: np.ndarray, scenario: Scenario,
                     rtol: float = PLANT_RTOL, progress: bool = False,
                     engine: str | None = None, plant: Any = None) -> SimulationResult:
    """The controller sampled at ``scenario.sample_step``, coupled by ``scenario.coupling`` (``engine``:
    see :func:`simulate`; compiled: the components and the master in C, one call, the run of the
    Python master on those components bit for bit; ``plant``: as :func:`simulate_continuous`)."""
    engine = resolve_engine(engine, controller) if plant is None else \
        resolve_truth_engine(engine, truth_unsupported([plant], single=True), controller)
    if engine == "compiled":
        plant, ctrl = CompiledPlant(controller.model if plant is None else plant, z0, controller.equilibrium,
                                    rtol=rtol), \
            CompiledController(controller)
        master = run_coupled_compiled
    else:
        plant, ctrl = PlantComponent(controller.model if plant is None else plant, z0, controller.equilibrium,
                                     rtol=rtol), \
            ControllerComponent(controller)
        master = run_coupled
    h = float(scenario.sample_step)
    record_every = max(1, int(round(scenario.output_step / h)))
    run = master(plant, ctrl, scenario.t_end, h, scenario.coupling, record_every=record_every, progress=progress)
    nfev = plant.nfev if engine == "compiled" else plant.integrator.nfev
    stats = dict(run.stats, mode="sampled", engine=engine, method="dop853", rtol=rtol, rhs_evaluations=nfev)
    status = run.status if run.status in ("ok", "interrupted") else "failed"
    return SimulationResult(run.t, run.z, run.u, controller, scenario.name, scenario.t_end,
                            status, run.message, stats, cause=run.cause)


def _grid(t_end: float, step: float) -> np.ndarray:
    n = max(1, int(np.ceil(t_end / step - 1e-9)))
    return np.linspace(0.0, n * step, n + 1) if abs(n * step - t_end) < 1e-9 * t_end else \
        np.r_[np.arange(n) * step, t_end]
