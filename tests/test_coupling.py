"""The co-simulation master (coupling.py) on the in-process components: what a run reports.

tests/test_compiled.py checks that the C master is this one bit for bit; these check what both must
report on their own: which component failed and at which communication point (as each scheme's
order of calls says), the interrupted status, the final time, the defaults and the argument checks.
"""

from __future__ import annotations

import io
import re
import sys
import time

import numpy as np
import pytest

from asteroid_hover import coupling as C
from asteroid_hover.core.components import ControllerComponent, PlantComponent
from asteroid_hover.core.setup import Setup
from asteroid_hover.coupling import (NON_FINITE_STATE, checked_jacobi_initial, communication_steps, progress_bar,
                                     run_coupled)

from conftest import PAPER

H = 2.0  # communication step [s]: not 1, so that k * h and k / h differ


@pytest.fixture(scope="module")
def setup() -> Setup:
    return Setup.load(PAPER)


def _components(setup: Setup):
    ctrl = setup.controller("paper")
    return PlantComponent(ctrl.model, setup.z0, ctrl.equilibrium), ControllerComponent(ctrl)


class Terminal(io.StringIO):
    """stderr as a terminal (the bar's condition)."""

    def isatty(self) -> bool:
        return True


class Faulty:
    """``inner`` with its ``method``'s call number ``n`` (from 0) raising ``exc``, or (``nan``)
    returning NaN outputs from there on."""

    def __init__(self, inner, method: str, n: int, exc: BaseException | None = None, nan: bool = False) -> None:
        self.inner, self.method, self.n, self.nan = inner, method, n, nan
        self.exc = exc or RuntimeError("injected")
        self.name, self.calls = inner.name, 0

    def __getattr__(self, attr: str):
        fn = getattr(self.inner, attr)
        if attr != self.method:
            return fn

        def call(*args):
            k, self.calls = self.calls, self.calls + 1
            if k >= self.n and self.nan:
                return np.full(18, np.nan)
            if k == self.n:
                raise self.exc
            return fn(*args)
        return call


#: (scheme, component, method, call number, the time the master must name), h = 2 s, from each
#: scheme's order of calls per communication point t_k = k h:
#: - zoh-gauss-seidel: controller set_inputs(z_k), read_outputs(t_k); plant set_inputs, do_step(t_k),
#:   read_outputs (named t_k); controller do_step(t_k).  The plant's read_outputs 0 is z_0 (t = 0).
#: - zoh-jacobi: first the controller's set_inputs and read_outputs at t = 0 (the first input); per
#:   point: controller set_inputs(z_k); plant set_inputs, do_step, read_outputs; controller
#:   do_step(t_k), read_outputs(t_k + h).
#: - predictor-corrector: controller set_inputs(z_k), read_outputs(t_k); plant get_state, set_inputs,
#:   do_step, read_outputs (z_pred, named t_k); controller do_step(t_k), set_inputs(z_pred) and
#:   read_outputs(t_k + h), named t_k + h; plant set_state, then the main step as above.
CASES = [
    ("zoh-gauss-seidel", "controller", "set_inputs", 3, 6.0),
    ("zoh-gauss-seidel", "controller", "read_outputs", 3, 6.0),
    ("zoh-gauss-seidel", "controller", "do_step", 3, 6.0),
    ("zoh-gauss-seidel", "plant", "read_outputs", 4, 6.0),
    ("zoh-gauss-seidel", "plant", "do_step", 3, 6.0),
    ("zoh-gauss-seidel", "plant", "set_inputs", 3, 6.0),
    ("zoh-jacobi", "controller", "set_inputs", 4, 6.0),
    ("zoh-jacobi", "controller", "read_outputs", 3, 6.0),
    ("zoh-jacobi", "controller", "do_step", 3, 6.0),
    ("predictor-corrector", "controller", "set_inputs", 6, 6.0),
    ("predictor-corrector", "controller", "set_inputs", 7, 8.0),
    ("predictor-corrector", "controller", "read_outputs", 6, 6.0),
    ("predictor-corrector", "controller", "read_outputs", 7, 8.0),
    ("predictor-corrector", "controller", "do_step", 3, 6.0),
    ("predictor-corrector", "plant", "get_state", 3, 6.0),
    ("predictor-corrector", "plant", "set_inputs", 6, 6.0),
    ("predictor-corrector", "plant", "set_inputs", 7, 6.0),
    ("predictor-corrector", "plant", "do_step", 6, 6.0),
    ("predictor-corrector", "plant", "read_outputs", 7, 6.0),
    ("predictor-corrector", "plant", "read_outputs", 8, 6.0),
    ("predictor-corrector", "plant", "set_state", 3, 6.0),
]


@pytest.mark.parametrize("coupling, which, method, n, t_fail", CASES)
def test_a_failure_names_the_component_and_the_communication_point(setup, coupling, which, method, n, t_fail):
    plant, ctrl = _components(setup)
    if which == "plant":
        plant = Faulty(plant, method, n)
    else:
        ctrl = Faulty(ctrl, method, n)
    run = run_coupled(plant, ctrl, 20.0, H, coupling)
    name = plant.name if which == "plant" else ctrl.name
    assert run.status == "incomplete"
    assert run.message == f"{name} failed at t = {t_fail:.9g} s: RuntimeError: injected"
    assert run.stats["failed_component"] == name and run.stats["failed_at_s"] == t_fail
    # the samples end at the last good communication point, before or at the failure
    assert run.t[-1] <= t_fail and np.all(np.isfinite(run.z))


@pytest.mark.parametrize("coupling, which, method", [("zoh-gauss-seidel", "plant", "read_outputs"),
                                                      ("zoh-jacobi", "controller", "set_inputs"),
                                                      ("zoh-jacobi", "controller", "read_outputs")])
def test_a_failure_before_the_first_point_raises(setup, coupling, which, method):
    """z_0, and zoh-jacobi's first input, come before any communication point: nothing to keep, so
    the ComponentError itself is raised (the command line reports it, exit 1), naming t = 0."""
    plant, ctrl = _components(setup)
    if which == "plant":
        plant = Faulty(plant, method, 0)
    else:
        ctrl = Faulty(ctrl, method, 0)
    name = plant.name if which == "plant" else ctrl.name
    with pytest.raises(C.ComponentError, match=rf"^{re.escape(name)} failed at t = 0 s: RuntimeError: injected$"):
        run_coupled(plant, ctrl, 20.0, H, coupling)


def test_a_non_finite_prediction_is_the_plants_failure(setup):
    """The predictor's z_pred is checked where it is formed: a NaN there ends the run as the plant's
    failure at that point (not as the controller refusing its input at t + h), the last good point
    kept. read_outputs call 7 is the prediction of the step at t = 6 s (z_0, then z_pred, z_new per step)."""
    plant, ctrl = _components(setup)
    plant = Faulty(plant, "read_outputs", 7, nan=True)
    run = run_coupled(plant, ctrl, 20.0, H, "predictor-corrector")
    assert run.message == f"{plant.name} failed at t = 6 s: {C.NON_FINITE_PREDICTION}"
    assert run.stats["failed_component"] == plant.name and run.cause is None
    assert run.stats["failed_at_s"] == 6.0 and run.t[-1] == 6.0 and np.all(np.isfinite(run.z))
    assert run.stats["steps"] == 3


@pytest.mark.parametrize("coupling", ["zoh-gauss-seidel", "zoh-jacobi", "predictor-corrector"])
def test_non_finite_plant_outputs_end_the_run_at_the_last_good_point(setup, coupling):
    plant, ctrl = _components(setup)
    # read_outputs: z_0, then per step (z_pred and) z_new: NaN from the z_new of the step at t = 6 s
    # (a NaN z_pred: test_a_non_finite_prediction_is_the_plants_failure).
    calls_per_step = 2 if coupling == "predictor-corrector" else 1
    plant = Faulty(plant, "read_outputs", 4 * calls_per_step, nan=True)
    run = run_coupled(plant, ctrl, 20.0, H, coupling)
    assert run.message == f"{plant.name} failed at t = 6 s: {NON_FINITE_STATE}"
    assert run.stats["failed_at_s"] == 6.0 and run.t[-1] == 6.0 and np.all(np.isfinite(run.z))
    assert run.stats["steps"] == 3


def test_ctrl_c_keeps_the_points_done(setup):
    """A KeyboardInterrupt (a second Ctrl-C, or the stop request) inside a component: status
    "interrupted", the points before it kept."""
    plant, ctrl = _components(setup)
    run = run_coupled(plant, Faulty(ctrl, "do_step", 3, exc=KeyboardInterrupt()), 20.0, H, "zoh-gauss-seidel")
    assert run.status == "interrupted" and run.message == "interrupted (Ctrl-C) at t = 6 s"
    np.testing.assert_array_equal(run.t, [0.0, 2.0, 4.0, 6.0])
    assert run.stats["steps"] == 3


def test_a_finished_run_and_the_defaults(setup, monkeypatch):
    """The documented defaults (predictor-corrector, every point recorded, no bar), the final time
    n h, an empty message, the wall time within the call's and the one bar counting every step."""
    bars = []

    def recording_bar(total, progress, **kw):
        bars.append((progress, bar := progress_bar(total, progress, **kw)))
        return bar

    monkeypatch.setattr(C, "progress_bar", recording_bar)
    plant, ctrl = _components(setup)
    t0 = time.perf_counter()
    run = run_coupled(plant, ctrl, 21.0, H)
    wall = time.perf_counter() - t0
    assert run.status == "ok" and run.message == ""
    assert run.stats["coupling"] == "predictor-corrector" and run.stats["steps"] == 10  # round(21 / 2)
    np.testing.assert_array_equal(run.t, np.arange(11) * H)  # every point, the last at n h = 20 s
    assert 0.0 <= run.stats["wall_s"] <= wall
    [(progress, bar)] = bars
    assert progress is False and bar.disable
    # shown (on a terminal), the bar counts every step of the scheme's run
    monkeypatch.setattr(sys, "stderr", Terminal())
    run = run_coupled(*_components(setup), 21.0, H, "zoh-jacobi", progress=True)
    (progress, bar) = bars[-1]
    assert progress is True and bar.n == bar.total == run.stats["steps"] == 10 and bar.desc == "cosim zoh-jacobi"


def test_communication_steps_and_their_checks():
    assert communication_steps("zoh-jacobi", 0.4, 1.0) == 1  # at least one step
    assert communication_steps("zoh-jacobi", 10.0, 4.0) == 2  # rounded: 2.5 -> 2
    for step in (0.0, -1.0, np.inf, np.nan):
        with pytest.raises(ValueError, match=r"^step: must be a finite number > 0, got "):
            communication_steps("zoh-jacobi", 10.0, step)
    with pytest.raises(ValueError, match=r"^coupling: must be one of "):
        communication_steps("zoh", 10.0, 1.0)


def test_jacobi_initial_values_are_checked_by_name():
    z, u = checked_jacobi_initial(np.arange(18.0), np.arange(6.0))
    assert z.dtype == u.dtype == np.float64 and z.shape == (18,) and u.shape == (6,)
    assert checked_jacobi_initial(None, None) == (None, None)
    with pytest.raises(ValueError, match=r"^jacobi_initial_z: "):
        checked_jacobi_initial(np.full(18, np.nan), None)
    with pytest.raises(ValueError, match=r"^jacobi_initial_u: "):
        checked_jacobi_initial(None, [0.0] * 5)


def test_the_progress_bar_on_a_terminal(monkeypatch):
    """Shown (after the docstring's 1 s) only when asked for and stderr is a terminal; it counts
    ``total`` steps under ``desc``; extra options reach tqdm."""

    monkeypatch.setattr(sys, "stderr", Terminal())
    with progress_bar(7, True, desc="cosim x", leave=False) as bar:
        assert not bar.disable and bar.total == 7 and bar.desc == "cosim x" and bar.unit == "step"
        assert bar.delay == 1.0 and bar.leave is False
    with progress_bar(7, False, desc="cosim x") as bar:
        assert bar.disable
