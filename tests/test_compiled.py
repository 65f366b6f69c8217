"""The compiled engine (asteroid_hover.compiled): the same runs as the Python engine, faster.

Tolerances.  Both engines run the same DOP853 tableau and step-size control on the same
expressions (the C is generated from the Python), evaluated in another order: one step
agrees to round-off; over a run the round-off can flip an accept/reject decision, after
which the two differ by the local error (rtol relative).  At rtol = 1e-11 (the scenarios'
PLANT_RTOL) 1e-9 of each state block's scale (STATE_SCALE) allows for that and fails on any
real difference (a wrong term shows at 1e-6 or more); measured: 3e-12 (uncontrolled, 3e4 s),
2e-15 (damping), 4e-13 (full law, 2e4 s).  The ensembles run at rtol 1e-10, where the
measured differences are below 1e-6 m and 1e-6 deg; the noise draws are equal bit for bit.
The C co-simulation master makes the Python master's calls on the same C structs: its runs
are compared bit for bit.
"""

from __future__ import annotations

import ctypes
import math
import os
import shutil
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from asteroid_hover.codegen import C_DIR
from asteroid_hover.compiled import build, library as L
from asteroid_hover.compiled.components import CompiledController, CompiledPlant
from asteroid_hover.compiled.coupled import run_coupled_compiled
from asteroid_hover.compiled.engine import resolve_engine
from asteroid_hover.compiled.loop import Grid, RunOptions, run_cases
from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.effort import EFFORT_SCALE, augmented_scale
from asteroid_hover.core.params import ParameterError, Shaping
from asteroid_hover.core.scenarios import get_scenario
from asteroid_hover.core.sensing import counter_normals
from asteroid_hover.core.setup import Setup
from asteroid_hover.core.integrator import INTEGRATION_FAILURES, STALLED
from asteroid_hover.coupling import NON_FINITE_PREDICTION, NON_FINITE_STATE, run_coupled
from asteroid_hover.sim.ensemble import PlantBatch, run_closed_loop
from asteroid_hover.sim.simulate import simulate, simulate_continuous
from asteroid_hover.studies import montecarlo as mc

from conftest import PAPER


@pytest.fixture(scope="module")
def lib():
    lib = L.library()
    if lib is None:
        pytest.skip("no C compiler: the compiled engine is not available (the Python engine runs the rest)")
    return lib


@pytest.fixture(scope="module")
def setup() -> Setup:
    return Setup.load(PAPER)


def _both(setup, scenario, **kw):
    return simulate(setup, scenario, engine="python", **kw), simulate(setup, scenario, engine="compiled", **kw)


def _scaled_difference(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b) / STATE_SCALE))


@pytest.mark.parametrize("scenario, t_end", [("uncontrolled", 3e4), ("damping", 2e4), ("full", 1e4)])
def test_final_state_agrees_with_python(lib, setup, scenario, t_end):
    py, c = _both(setup, scenario, t_end=t_end)
    assert py.status == c.status == "ok"
    assert (py.stats["engine"], c.stats["engine"]) == ("python", "compiled")
    # the compiled engine's default, the automatic choice, keeps DOP853 on these (non-stiff) loops
    assert (c.stats["method"], c.stats["methods_used"], c.stats["method_switches"]) == ("auto", "dop853", 0)
    np.testing.assert_array_equal(py.t, c.t)
    assert _scaled_difference(py.z[-1], c.z[-1]) <= 1e-9
    assert np.linalg.norm(py.z[-1] - c.z[-1]) <= 1e-9 * np.linalg.norm(py.z[-1])
    for key in ("peak_torque_Nm", "peak_force_N"):
        assert c.stats[key] == pytest.approx(py.stats[key], rel=1e-8, abs=1e-12)
    # The effort integrals are quadrature components of the run (dI/dt = |T|, no feedback): each
    # accepted step keeps its local error within the RMS norm's weight, sqrt(ny) (atol + rtol |I|),
    # so the two engines' integrals differ at most by the sum of what their steps allowed.  Their
    # step sequences part on round-off-sized error estimates (and |T| has kinks), so this is the
    # bound, not round-off.
    rtol, ny = py.stats["rtol"], len(augmented_scale(py.controller))
    steps = py.stats["steps"] + c.stats["steps"]
    for key, scale in zip(("torque_impulse_Nms", "force_impulse_Ns"), EFFORT_SCALE):
        bound = math.sqrt(ny) * steps * rtol * (scale + abs(py.stats[key]))
        assert abs(c.stats[key] - py.stats[key]) <= bound, (key, c.stats[key], py.stats[key], bound)
    # (no comparison of the evaluation counts: the same algorithm in C and in numpy accepts and
    # rejects steps on round-off-sized error estimates, which differ with the BLAS kernels)


def test_full_law_under_auto_agrees_with_each_method(lib, setup):
    """The paper's nominal full-law scenario over its whole 2e5 s (rtol 1e-11, barely stiff: the spectral
    radius stays <= 0.034 1/s but for short episodes of stability-bound DOP853 steps, docs/stiff.md):
    the automatic choice agrees with DOP853 alone and RODAS4 alone to their tolerance (1e-6 of the
    state scales over the run: the methods' local errors, rtol 1e-11, accumulate over ~1e4
    orbit-attitude oscillations), and integrates most of the run with DOP853."""
    runs = {m: simulate(setup, "full", engine="compiled", method=m) for m in ("auto", "dop853", "rosenbrock")}
    auto, dop = runs["auto"], runs["dop853"]
    assert auto.status == dop.status == "ok" and auto.t[-1] == 2e5
    # the two methods' spans are sums over their episodes: they add up to 2e5 s to the round-off of those sums
    assert auto.stats["dop853_s"] >= 0.9 * 2e5
    assert auto.stats["dop853_s"] + auto.stats["rosenbrock_s"] == pytest.approx(2e5, rel=1e-12, abs=0)
    assert _scaled_difference(dop.z[-1], auto.z[-1]) <= 1e-6
    ros = runs["rosenbrock"]
    assert ros.stats["methods_used"] == "rosenbrock" and ros.stats["first_stiff_s"] == 0.0
    assert _scaled_difference(ros.z[-1], auto.z[-1]) <= 1e-6


def test_method_choice(lib, setup):
    from asteroid_hover.compiled.engine import resolve_method

    assert resolve_method(None, "compiled") == "auto" and resolve_method(None, "python") == "dop853"
    assert resolve_method("rosenbrock", "compiled") == "rosenbrock"
    with pytest.raises(ParameterError, match="method: must be one of auto, dop853, rosenbrock"):
        resolve_method("bdf", "compiled")
    with pytest.raises(ParameterError, match="the Python engine integrates with dop853 only"):
        simulate(setup, "damping", t_end=100.0, engine="python", method="auto")
    with pytest.raises(ParameterError, match="the sampled mode steps the plant with dop853"):
        simulate(setup, "damping", t_end=100.0, sample_step=1.0, method="rosenbrock")
    py = run_closed_loop(PlantBatch([setup.model]), setup.controller("damping"), setup.z0[None], 200.0, 100.0,
                         engine="python")
    assert py.stats["method"] == "dop853" and py.method == ["ensemble"]


def test_shaping_envelopes_agree(lib, setup):
    py, c = _both(setup, "shaping", t_end=2e4)
    sp, sc = py.summary(), c.summary()
    for key in ("max_position_error_m", "max_attitude_error_deg"):
        assert sc[key] == pytest.approx(sp[key], rel=1e-6), key
    # F_C is conserved (potential shaping): its drift is the integrators' error, ~2e-11 relative,
    # which differs between the engines in its leading digit (round-off in the step sequence), so
    # each is bounded by the tolerance's scale rather than compared with the other.
    for run in (py, c):
        E = run.energy_error
        assert run.summary()["max_relative_energy_change"] <= 1e-8
        assert np.max(np.abs(E - E[0])) <= 1e-8 * abs(E[0])


def test_robust_law_agrees_with_python(lib, setup):
    sc = get_scenario(setup.config, "damping", t_end=1e4)
    ctrl = setup.controller("robust")
    py = simulate_continuous(ctrl, setup.z0, sc, engine="python")
    c = simulate_continuous(ctrl, setup.z0, sc, engine="compiled")
    assert py.status == c.status == "ok"
    assert _scaled_difference(py.z[-1], c.z[-1]) <= 1e-9
    # The internal states (observers) carry a global error of ~1.5e-8 of their scales at this rtol, and
    # a kernel's round-off can move a step decision (407 steps against 409 under Sandybridge): the C
    # states are as close to a tight reference as the Python ones, to the engines' round-off (1e-9).
    ref = simulate_continuous(ctrl, setup.z0, sc, engine="python", rtol=1e-13)
    err_py, err_c = (np.max(np.abs(r.x - ref.x) / ctrl.state_scale) for r in (py, c))
    assert err_c <= err_py + 1e-9


def test_roll_gains_in_the_compiled_loop_agree_with_python(lib, setup):
    """eta5, eta9 (params.LOOP_GAIN_INDICES: the roll gains of docs/control_laws.md 6.7, here the rule's
    value at the paper's asteroid, x 1000 so that their terms move the run well above the tolerance) in
    the generated laws: the robust law agrees with the Python engine to the tolerance of
    test_robust_law_agrees_with_python, and the gains act (the run differs from the six gains' by more)."""
    from asteroid_hover.analysis.gains import roll_separating_gains

    W = roll_separating_gains(setup).W.copy()
    W[4, 4] *= 1e3
    W[8, 8] *= 1e3
    roll = Setup.from_config(setup.config.with_(shaping=Shaping(W)))
    ctrl = roll.controller("robust")
    assert resolve_engine(None, ctrl) == "compiled"
    sc = get_scenario(roll.config, "damping", t_end=1e4)
    py = simulate_continuous(ctrl, roll.z0, sc, engine="python")
    c = simulate_continuous(ctrl, roll.z0, sc, engine="compiled")
    assert py.status == c.status == "ok"
    assert _scaled_difference(py.z[-1], c.z[-1]) <= 1e-9
    six = simulate_continuous(setup.controller("robust"), setup.z0, sc, engine="compiled")
    assert _scaled_difference(six.z[-1], c.z[-1]) > 1e-6


@pytest.mark.parametrize("coupling", ["zoh-gauss-seidel", "zoh-jacobi", "predictor-corrector"])
@pytest.mark.parametrize("law", ["damping", "robust"])
def test_sampled_components_agree_with_python(lib, setup, coupling, law):
    """The C master over the compiled components against the Python master over the Python
    components (the engines' round-off: 1e-9 of the scales, as the continuous runs)."""
    sc = get_scenario(setup.config, "damping", t_end=300.0, sample_step=1.0, coupling=coupling, output_step=10.0)
    ctrl = setup.controller(law)
    from asteroid_hover.sim.simulate import simulate_sampled

    py = simulate_sampled(ctrl, setup.z0, sc, engine="python")
    c = simulate_sampled(ctrl, setup.z0, sc, engine="compiled")
    assert py.status == c.status == "ok" and c.stats["engine"] == "compiled"
    assert c.stats["rollbacks"] == py.stats["rollbacks"] and c.stats["plant_steps"] == py.stats["plant_steps"]
    assert max(_scaled_difference(a, b) for a, b in zip(py.z, c.z)) <= 1e-9
    np.testing.assert_allclose(c.u, py.u, rtol=1e-8, atol=1e-12)


def test_failure_and_its_message_as_python(lib, setup):
    """The exact paper's law (epsilon = 0) collapses the step: both engines fail there, saying so (the compiled
    engine's message names the method that stopped: under auto DOP853's collapse hands over to RODAS4, whose
    steps collapse at the relay law's switch too)."""
    from dataclasses import replace

    exact = Setup.from_config(setup.config.with_(dissipation=replace(setup.config.dissipation, epsilon=0.0)))
    c = simulate(exact, "full", t_end=2e4, engine="compiled")
    assert c.status == "failed" and "step size collapsed" in c.message and "not smooth" in c.message
    assert "RODAS4: step size collapsed" in c.message and c.stats["methods_used"] == "dop853/rosenbrock"
    assert 1e4 < c.t[-1] < 2e4 and np.all(np.isfinite(c.z))


# ------------------------------------------------------------------ the co-simulation master in C
def _compiled_components(setup: Setup, law: str, **plant_options):
    ctrl = setup.controller(law)
    return CompiledPlant(ctrl.model, setup.z0, ctrl.equilibrium, **plant_options), CompiledController(ctrl)


def _both_masters(setup: Setup, law: str, t_end: float, step: float, coupling: str, plant_options=None, **kw):
    """The Python master and the C master, each on its own fresh compiled components: the runs and the
    components' whole C state afterwards (plant struct with its work counters, controller struct and inputs)."""
    out = []
    for master in (run_coupled, run_coupled_compiled):
        plant, ctrl = _compiled_components(setup, law, **(plant_options or {}))
        run = master(plant, ctrl, t_end, step, coupling, **kw)
        out.append((run, bytes(plant._p), bytes(ctrl._c), ctrl._z.tobytes()))
    return out


def _assert_same_run(py, c):
    (a, *state_a), (b, *state_b) = py, c
    assert (a.status, a.message, a.cause) == (b.status, b.message, b.cause)
    for name in ("t", "z", "u"):  # bit for bit (NaN where NaN)
        np.testing.assert_array_equal(getattr(a, name), getattr(b, name), err_msg=name)
    drop = {"wall_s"}
    assert {k: v for k, v in a.stats.items() if k not in drop} == {k: v for k, v in b.stats.items() if k not in drop}
    assert state_a == state_b  # the components are left as the Python master leaves them


@pytest.mark.parametrize("coupling", ["zoh-gauss-seidel", "zoh-jacobi", "predictor-corrector"])
@pytest.mark.parametrize("law", ["paper", "robust"])
def test_c_master_is_the_python_master_bit_for_bit(lib, setup, coupling, law):
    """The same component calls in the same order on the same C structs: the same run bit for bit
    (t, z, u, the effort figures and counters, the final C states), the robust law's internal states
    (the controller's do_step) included; 3000 steps, the last point off the recording grid."""
    py, c = _both_masters(setup, law, 3000.0, 1.0, coupling, record_every=7)
    _assert_same_run(py, c)
    run = c[0]
    assert run.status == "ok" and run.t[-1] == 3000.0 and run.t[-2] == 2996.0 and run.stats["steps"] == 3000
    pc = coupling == "predictor-corrector"
    assert run.stats["plant_steps"] == 3000 * (2 if pc else 1) and run.stats["rollbacks"] == (3000 if pc else 0)


@pytest.mark.parametrize("given", ["z", "u", "z and u"])
def test_c_master_jacobi_initial_values(lib, setup, given):
    """zoh-jacobi's values over the first step (libcosim's propagation, or given): as the Python master."""
    kw = {}
    if "z" in given:
        kw["jacobi_initial_z"] = setup.z0 + 1e-3 * STATE_SCALE * np.sin(np.arange(18))
    if "u" in given:
        kw["jacobi_initial_u"] = np.array([1e-3, -2e-3, 3e-3, 0.05, -0.1, 0.02])
    py, c = _both_masters(setup, "robust", 1000.0, 1.0, "zoh-jacobi", record_every=3, **kw)
    _assert_same_run(py, c)
    default, _ = _both_masters(setup, "robust", 1000.0, 1.0, "zoh-jacobi", record_every=3)
    assert c[0].status == "ok" and not np.array_equal(default[0].u[0], c[0].u[0])


@pytest.mark.parametrize("coupling, case", [(c, case) for case in ("diverging h = 100 s", "rtol 1e-30")
                                             for c in ("zoh-gauss-seidel", "zoh-jacobi", "predictor-corrector")]
                         + [("zoh-jacobi", "NaN inputs")])
def test_c_master_failures_as_python(lib, setup, coupling, case):
    """A failing component ends both masters at the same call: the same status, the same message
    (component, time, reason), the same samples (the last good point kept) and effort so far.
    h = 100 s makes the paper's law's sampled loop unstable (a mode growing like omega^2 h): the plant's
    step collapses a few hundred seconds in, off the recording grid; rtol 1e-30 fails the first
    step (the predictor-corrector's in its prediction, before any point is recorded); zero initial
    Jacobi inputs (fmpy's SSP runner's) give the law NaN at R = 0: the plant refuses its inputs."""
    step, kw, options = 1.0, {"record_every": 3}, None
    if case == "diverging h = 100 s":
        step = 100.0
    elif case == "rtol 1e-30":
        options = {"rtol": 1e-30}
    else:
        kw["jacobi_initial_z"] = np.zeros(18)
    py, c = _both_masters(setup, "paper", 2e4, step, coupling, options, **kw)
    _assert_same_run(py, c)
    run = c[0]
    assert run.status == "incomplete" and run.message.startswith("plant (compiled) failed at t = ")
    assert run.stats["failed_component"] == "plant (compiled)" and np.all(np.isfinite(run.z))
    if case == "diverging h = 100 s":
        assert "step size collapsed" in run.message and run.t[-1] == run.stats["failed_at_s"] > 100.0
        assert run.t[-1] % (3 * step) != 0.0  # the kept last good point is off the recording grid
        assert run.cause in STALLED  # the integrator's code (here its step budget), not the message's words
    elif case == "NaN inputs":
        assert "ValueError: inputs: non-finite value in T[1]" in run.message and np.all(np.isnan(run.u[0]))
        assert run.cause is None  # the plant refused its inputs: no integration failed
    else:
        assert run.cause in INTEGRATION_FAILURES


#: A forged plant and controller for the C master (``ah_coupled.c`` linked against these instead of
#: ah_model.c): the plant steps z += h (u + 1) (u repeated over the 18 states) and, from its step
#: number ``nan_from`` on (predictions included, not rolled back), returns NaN with an OK status,
#: which no plant of this project does; the controller's output is u = z[:6] / 2, its step a no-op.
FORGED_C = r"""
#include "ah_coupled.h"
long ah_forged_nan_from, ah_forged_calls;
int ah_plant_step(AhPlant *pl, double t0, double h, char *msg, size_t n)
{
    (void)msg; (void)n;
    for (int i = 0; i < 18; i++)
        pl->z[i] = ah_forged_calls >= ah_forged_nan_from ? NAN : pl->z[i] + h * (pl->u[i % 6] + 1.0);
    ah_forged_calls++;
    pl->t = t0 + h;
    return 0;
}
void ah_controller_output(AhController *c, double t, const double z[18], double u[6])
{
    (void)c; (void)t;
    for (int i = 0; i < 6; i++) u[i] = 0.5 * z[i];
}
int ah_controller_step(AhController *c, double t, double h, const double z[18], char *msg, size_t n)
{
    (void)c; (void)t; (void)h; (void)z; (void)msg; (void)n;
    return 0;
}
"""


class _ForgedPlant:
    """The Python twin of FORGED_C's plant, for the Python master."""

    name = "plant (forged)"

    def __init__(self, nan_from: int) -> None:
        self.z, self.u, self.calls, self.nan_from = np.zeros(18), np.zeros(6), 0, nan_from

    def set_inputs(self, u):
        self.u = np.array(u, dtype=float)

    def do_step(self, t, h):
        self.z = np.full(18, np.nan) if self.calls >= self.nan_from else self.z + h * (np.tile(self.u, 3) + 1.0)
        self.calls += 1

    def read_outputs(self):
        return self.z.copy()

    def get_state(self):
        return self.z.copy(), self.u.copy()

    def set_state(self, state):
        self.z, self.u = (a.copy() for a in state)


class _ForgedController:
    name = "controller (forged)"

    def set_inputs(self, z):
        self.z = np.array(z, dtype=float)

    def read_outputs(self, t):
        return 0.5 * self.z[:6]

    def do_step(self, t, h):
        pass


@pytest.fixture(scope="module")
def forged_master(lib, tmp_path_factory):
    """ah_coupled.c (the C master as shipped) linked with FORGED_C, built with the engine's compiler."""
    where = tmp_path_factory.mktemp("forged")
    (where / "forged.c").write_text(FORGED_C, encoding="utf-8")
    so = where / "forged.so"
    subprocess.run([*build.compiler(), "-shared", "-fPIC", "-O2", "-std=c99", f"-I{C_DIR}", str(C_DIR / "ah_coupled.c"),
                    str(where / "forged.c"), "-o", str(so), "-lm"], check=True, capture_output=True)
    forged = ctypes.CDLL(str(so))
    forged.ah_coupled_run.restype, forged.ah_coupled_run.argtypes = lib.ah_coupled_run.restype, \
        lib.ah_coupled_run.argtypes
    return forged


@pytest.mark.parametrize("coupling, nan_from, t_fail, reason", [
    # the plant's step number 6 (from 0) is the prediction of the fourth point, t = 3 h
    ("predictor-corrector", 6, 6.0, NON_FINITE_PREDICTION),
    ("predictor-corrector", 7, 6.0, NON_FINITE_STATE),   # the corrected step of the same point
    ("zoh-gauss-seidel", 3, 6.0, NON_FINITE_STATE),
])
def test_forged_non_finite_prediction_in_both_masters(forged_master, coupling, nan_from, t_fail, reason):
    """A plant that returns NaN with an OK status: both masters end the run at the same call, the
    prediction's NaN named as the plant's (not as the controller's refused input), the samples up to
    the last good point kept the same bit for bit (h = 2 s, 10 steps)."""
    from asteroid_hover.compiled.coupled import SCHEMES, _error

    h, n_steps = 2.0, 10
    plant, ctrl = _ForgedPlant(nan_from), _ForgedController()
    py = run_coupled(plant, ctrl, n_steps * h, h, coupling)
    assert py.message == f"{plant.name} failed at t = {t_fail:g} s: {reason}" and py.cause is None
    assert py.stats["steps"] == int(t_fail / h) and np.all(np.isfinite(py.z))

    ctypes.c_long.in_dll(forged_master, "ah_forged_nan_from").value = nan_from
    ctypes.c_long.in_dll(forged_master, "ah_forged_calls").value = 0
    spec, res = L.CoupledSpec(), L.CoupledResult()
    spec.scheme, spec.h, spec.n_steps, spec.record_every = SCHEMES[coupling], h, n_steps, 1
    rows = n_steps + 1
    T, Z, U, A = np.empty(rows), np.empty((rows, 18)), np.empty((rows, 6)), np.empty((n_steps, 6))
    pl, c, zc = L.Plant(), L.Controller(), np.zeros(18)
    status = forged_master.ah_coupled_run(ctypes.byref(pl), ctypes.byref(c), L.pointer(zc), ctypes.byref(spec),
                                          *(L.pointer(a) for a in (T, Z, U, A)), ctypes.byref(res), None)
    assert status == res.status == L.COUPLED["AH_COUPLED_FAILED"]
    error = _error(plant, ctrl, res)
    assert str(error) == py.message and error.cause is None
    n = res.n_recorded
    assert res.steps == py.stats["steps"]
    for name, a, b in (("t", T[:n], py.t), ("z", Z[:n], py.z), ("u", U[:n], py.u)):
        np.testing.assert_array_equal(a, b, err_msg=name)


def test_c_master_interrupted_by_ctrl_c(lib, setup):
    """Ctrl-C within coupling.interruptible stops the C master before its next step (the calling thread
    relays it): status interrupted, the points done kept, each as in an uninterrupted run."""
    import signal
    import threading

    from asteroid_hover.coupling import interruptible

    plant, ctrl = _compiled_components(setup, "damping")
    timer = threading.Timer(0.05, lambda: os.kill(os.getpid(), signal.SIGINT))
    with interruptible():
        timer.start()
        run = run_coupled_compiled(plant, ctrl, 2e5, 1.0, "zoh-gauss-seidel", record_every=10, progress=True)
    timer.join()
    n, steps = run.t.size, run.stats["steps"]
    assert run.status == "interrupted" and run.message == f"interrupted (Ctrl-C) at t = {run.t[-1]:g} s"
    assert 0 < steps < 2e5 and n == (steps + 9) // 10
    plant, ctrl = _compiled_components(setup, "damping")
    whole = run_coupled_compiled(plant, ctrl, steps * 1.0, 1.0, "zoh-gauss-seidel", record_every=10)
    assert np.array_equal(whole.t[:n], run.t) and np.array_equal(whole.z[:n], run.z)
    assert whole.stats["torque_impulse_Nms"] == run.stats["torque_impulse_Nms"]


def test_c_master_bad_arguments(lib, setup):
    plant, ctrl = _compiled_components(setup, "damping")
    with pytest.raises(ValueError, match="record_every: must be an integer >= 1"):
        run_coupled_compiled(plant, ctrl, 10.0, 1.0, record_every=0)
    with pytest.raises(ValueError, match="coupling: must be one of"):
        run_coupled_compiled(plant, ctrl, 10.0, 1.0, "jacobi")
    bad = np.zeros(6)
    bad[4] = np.nan
    for master in (run_coupled, run_coupled_compiled):
        with pytest.raises(ValueError, match=r"jacobi_initial_u: inputs: non-finite value in F\[2\]"):
            master(plant, ctrl, 10.0, 1.0, "zoh-jacobi", jacobi_initial_u=bad)
    from asteroid_hover.core.components import PlantComponent

    with pytest.raises(TypeError, match="the C master couples a CompiledPlant and a CompiledController"):
        run_coupled_compiled(PlantComponent(setup.model, setup.z0, setup.equilibrium), ctrl, 10.0, 1.0)


def test_noise_is_drawn_bit_for_bit(lib):
    keys = np.array([0, 1, 2**63 + 12345, 2**64 - 1, 987654321], dtype=np.uint64)
    out = (ctypes.c_double * 12)()
    for k in (0, 1, 7, 4000, 2**31 - 1):
        ref = counter_normals(keys, np.full(keys.size, k), 12)
        for key, row in zip(keys, ref):
            lib.ah_counter_normals(int(key), k, out)
            assert np.array_equal(np.array(out), row)


def _monte_carlo_cases(setup, law: str, n: int):
    """Dispersed plants, initial states and sensors (dispersed spacecraft, noise) as the Monte Carlo's."""
    spec = mc.MonteCarloSpec(n=n, laws=(law,), horizon_s=2000.0, deadline_s=2000.0).context({})["spec"]
    ctrl, z_nom = mc.nominal_controller(setup, spec, law)
    plants, z0 = [], []
    for i in range(n):
        plant, z = mc.dispersed(setup.config, setup.model, z_nom, {"sample": i, **mc.draw_sample(
            mc.Dispersion(), spec["seed"], i)})
        plants.append(plant)
        z0.append(z)
    return spec, ctrl, plants, np.array(z0), mc._sensing(spec, setup.model, plants, list(range(n)))


@pytest.mark.parametrize("law", ["damping", "robust"])
def test_ensemble_with_saturation_and_noise_agrees_case_by_case(lib, setup, law):
    spec, ctrl, plants, z0, sensing = _monte_carlo_cases(setup, law, 2)
    assert np.isfinite(ctrl.max_force) and "sensor" in sensing and sensing["sensor"].sigma is not None
    kw = dict(rtol=1e-10, min_step=1e-3, **sensing)
    py = run_closed_loop(PlantBatch(plants), ctrl, z0, spec["horizon_s"], spec["output_step_s"], engine="python", **kw)
    c = run_closed_loop(PlantBatch(plants), ctrl, z0, spec["horizon_s"], spec["output_step_s"], engine="compiled",
                        threads=2, **kw)
    assert py.status.tolist() == c.status.tolist() == ["ok", "ok"] and c.stats["engine"] == "compiled"
    np.testing.assert_allclose(c.position_error, py.position_error, rtol=0, atol=1e-5)
    np.testing.assert_allclose(c.attitude_error_deg, py.attitude_error_deg, rtol=0, atol=1e-6)
    np.testing.assert_allclose(c.peak_torque_Nm, py.peak_torque_Nm, rtol=1e-8)
    np.testing.assert_allclose(c.peak_force_N, py.peak_force_N, rtol=1e-8)
    assert np.all(c.peak_torque_Nm <= ctrl.max_torque * (1 + 1e-12))  # saturated: the limit holds
    np.testing.assert_allclose(c.force_impulse_Ns, py.force_impulse_Ns, rtol=1e-8)
    assert np.max(np.abs(c.z_final - py.z_final) / STATE_SCALE) <= 1e-8
    # step counts are not compared: they depend on round-off (284 vs 277 under another BLAS kernel)


def test_batch_equals_per_case_runs(lib, setup):
    """N cases on two threads in blocks of two: each bit for bit its own run alone."""
    spec, ctrl, plants, z0, sensing = _monte_carlo_cases(setup, "damping", 5)
    sensors = sensing["sensor"]
    from asteroid_hover.sim.ensemble import _landing_grid, output_grid

    t_out = output_grid(spec["horizon_s"], spec["output_step_s"])
    grid = Grid.of(*_landing_grid(t_out, spec["horizon_s"], spec["output_step_s"], sensing["sample_step"]))
    options = RunOptions(rtol=1e-8, atol=1e-8 * augmented_scale(ctrl), min_step=1e-3)
    batch = run_cases(ctrl, plants, z0, grid, options, sensors=sensors, threads=2, chunk_size=2)
    for i in range(5):
        one = mc.Sensors(setup.model, [plants[i]], sensors.keys[i:i + 1], sensors.sigma, sensors.sample_times)
        alone = run_cases(ctrl, plants[i:i + 1], z0[i:i + 1], grid, options, sensors=one)
        assert np.array_equal(alone.Y[0], batch.Y[i]) and np.array_equal(alone.U[0], batch.U[i])
        assert alone.nfev[0] == batch.nfev[i] and alone.steps[0] == batch.steps[i]


def test_python_dense_output_is_scipys():
    """core.integrator.DOP853.dense with beta = 0 (scipy's step-size controller) takes scipy's DOP853 steps
    and gives its seventh-order interpolant between them (one method, the same steps: equal to round-off),
    and is as accurate as the steps."""
    from scipy.integrate import solve_ivp

    from asteroid_hover.core.integrator import DOP853

    def fun(t, y):
        return np.array([y[1], -y[0] - 0.1 * y[1] + 0.3 * np.cos(1.3 * t)])

    times = np.linspace(0.0, 20.0, 61)[1:]
    ode = DOP853(fun, rtol=1e-6, atol=1e-9, beta=0.0)
    ys = np.array(list(ode.dense(0.0, np.array([1.0, 0.0]), times)))
    sol = solve_ivp(fun, (0.0, 20.0), [1.0, 0.0], method="DOP853", rtol=1e-6, atol=1e-9, dense_output=True)
    assert ode.naccept == sol.t.size - 1
    assert np.max(np.abs(ys - sol.sol(times).T)) <= 1e-3 * 1e-6   # round-off, amplified over the run
    exact = solve_ivp(fun, (0.0, 20.0), [1.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-15, t_eval=times).y.T
    assert np.max(np.abs(ys - exact)) <= 1e-5


@pytest.mark.parametrize("method, law, rtol, t_end", [("dop853", "full", 1e-11, 1e4), ("rosenbrock", "damping", 1e-9, 2e4)])
def test_output_grid_does_not_cut_the_steps(lib, setup, method, law, rtol, t_end):
    """Dense output: a continuous run takes the same steps whatever its output grid (no landing on
    the output times), so that a finer grid only interpolates: the values at the common times are
    equal bit for bit, and the step counts too (DOP853 on the full law's first 1e4 s: no step near
    its stability bound, after which its steps land instead)."""
    ctrl = setup.scenario_controller(get_scenario(setup.config, law))
    sc = augmented_scale(ctrl)
    options = RunOptions(rtol=rtol, atol=rtol * sc, method=method)
    coarse, fine = (run_cases(ctrl, [setup.model], setup.z0[None, :], Grid.of(np.linspace(0.0, t_end, n)), options)
                    for n in (11, 2001))
    assert coarse.code[0] == fine.code[0] == 0
    assert coarse.steps[0] == fine.steps[0] and coarse.rejected[0] == fine.rejected[0]
    np.testing.assert_array_equal(coarse.Y[0], fine.Y[0, ::200])
    assert fine.steps[0] < 2000   # fewer steps than output times: the grid did not cut them


def test_engine_choice(lib, setup):
    ctrl = setup.controller("damping")
    assert resolve_engine(None, ctrl) == resolve_engine("compiled", ctrl) == "compiled"
    assert resolve_engine("python", ctrl) == "python"
    with pytest.raises(ParameterError, match="engine: must be one of compiled, python"):
        resolve_engine("fortran", ctrl)
    # a shaping gain the generated laws do not take: the Python engine runs it
    W = setup.config.shaping.W.copy()
    W[0, 1] = W[1, 0] = 1e-5
    odd = Setup.from_config(setup.config.with_(shaping=Shaping(W))).controller("damping")
    assert resolve_engine(None, odd) == "python"
    with pytest.raises(ParameterError, match="off the diagonal gains"):
        resolve_engine("compiled", odd)
    W = setup.config.shaping.W.copy()
    W[0, 0] = 1e-5                       # eta1: not one of params.LOOP_GAIN_INDICES
    assert resolve_engine(None, Setup.from_config(setup.config.with_(shaping=Shaping(W))).controller("damping")) \
        == "python"
    with pytest.raises(ValueError, match="method: must be one of"):
        RunOptions(rtol=1e-8, atol=1e-8, method="euler").spec(Grid.of(np.array([0.0, 1.0])), 20)


# ------------------------------------------------------------------ the build and its cache
_STUB = {name: "int ah_stub(void) { return 42; }\n" if name == "ah_loop.c" else "/* stub */\n"
         for name in build.SOURCES + build.HEADERS}


def _stub_sources(folder: Path) -> Path:
    folder.mkdir(parents=True)
    for name, text in _STUB.items():
        (folder / name).write_text(text)
    return folder


def test_cache_rebuilds_when_the_sources_change(tmp_path, monkeypatch):
    if build.compiler() is None:
        pytest.skip("no C compiler")
    src, cache = _stub_sources(tmp_path / "src"), tmp_path / "cache"
    first = build.build_library(src, cache)
    assert build.build_library(src, cache) == first  # cached: not rebuilt
    mtime = first.stat().st_mtime_ns
    (src / "ah_model.h").write_text("/* changed */\n")
    second = build.build_library(src, cache)
    assert second != first and second.exists() and first.stat().st_mtime_ns == mtime
    assert ctypes.CDLL(str(second)).ah_stub() == 42
    assert sorted(p.name for p in cache.iterdir()) == sorted([first.name, second.name])  # no temporary left
    monkeypatch.setenv(build.CACHE_ENV, str(tmp_path / "elsewhere"))
    assert build.cache_dir() == tmp_path / "elsewhere"


def test_cache_prunes_libraries_unused_for_a_month(tmp_path):
    """A build removes the other libraries unused for PRUNE_DAYS; a use counts as use (not rebuilt)."""
    if build.compiler() is None:
        pytest.skip("no C compiler")
    src, cache = _stub_sources(tmp_path / "src"), tmp_path / "cache"
    old = build.build_library(src, cache)
    (src / "ah_model.h").write_text("/* changed */\n")
    recent = build.build_library(src, cache)
    month = time.time() - (build.PRUNE_DAYS + 1) * 86400.0
    for lib in (old, recent):
        os.utime(lib, (month, month))
    (src / "ah_model.h").write_text("/* stub */\n")
    assert build.build_library(src, cache) == old  # used again: touched, not rebuilt
    (src / "ah_model.h").write_text("/* third */\n")
    third = build.build_library(src, cache)
    assert sorted(p.name for p in cache.iterdir()) == sorted([old.name, third.name])  # the unused one is gone


def test_concurrent_first_builds_both_succeed(tmp_path):
    """Two processes building the same library at once into an empty cache: both load it."""
    cc = build.compiler()
    if cc is None:
        pytest.skip("no C compiler")
    slow = tmp_path / "slowcc"  # a compiler that takes a second, so that the two builds overlap
    slow.write_text(f'#!/bin/sh\n[ "$1" = "--version" ] || sleep 1\nexec {cc[0]} "$@"\n')
    slow.chmod(0o755)
    src, cache = _stub_sources(tmp_path / "src"), tmp_path / "cache"
    code = textwrap.dedent(f"""
        import ctypes
        from pathlib import Path
        from asteroid_hover.compiled import build
        path = build.build_library(Path({str(src)!r}), Path({str(cache)!r}))
        print(path, ctypes.CDLL(str(path)).ah_stub())
    """)
    env = {**os.environ, "CC": str(slow)}
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    outs = [p.communicate(timeout=120) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    lines = {out.strip() for out, _ in outs}
    assert len(lines) == 1 and lines.pop().endswith(" 42")
    assert len(list(cache.iterdir())) == 1  # one library, no temporary file left


# The native FMUs' shared objects (fmu/native.py), in the same cache: stub sources of their names.
def _native_stub_sources(folder: Path) -> Path:
    from asteroid_hover.fmu import native

    folder.mkdir(parents=True)
    for i, name in enumerate(native.SHARED_SOURCES):
        (folder / name).write_text(f"int ah_stub_{i}(void) {{ return {i}; }}\n")
    for name in native.C_HEADERS:
        (folder / name).write_text("/* stub */\n")
    return folder


def test_native_shared_objects_compiled_once_per_sources(tmp_path, monkeypatch):
    """The shared objects come from the cache in a new process (not compiled again), a changed header
    compiles a new set beside it, and no temporary folder is left."""
    from asteroid_hover.fmu import native

    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    src, cache = _native_stub_sources(tmp_path / "src"), tmp_path / "cache"
    monkeypatch.setenv(build.CACHE_ENV, str(cache))
    monkeypatch.setattr(native, "_SHARED", {})
    first = native._shared_objects("cc", src, False)
    assert [o.name for o in first] == [f"{Path(n).stem}.o" for n in native.SHARED_SOURCES]
    assert all(o.is_file() and cache in o.parents for o in first)
    mtimes = [o.stat().st_mtime_ns for o in first]
    monkeypatch.setattr(native, "_SHARED", {})  # as a new process sees it
    assert native._shared_objects("cc", src, False) == first
    assert [o.stat().st_mtime_ns for o in first] == mtimes  # from the cache, not compiled again
    (src / "ah_model.h").write_text("/* changed */\n")
    second = native._shared_objects("cc", src, False)
    assert second[0].parent.parent != first[0].parent.parent and all(o.is_file() for o in second)
    assert sorted(p.name for p in cache.iterdir()) == sorted(
        [native.SHARED_LOCK, first[0].parent.parent.name, second[0].parent.parent.name])


def test_native_shared_objects_concurrent_builds_compile_once(tmp_path):
    """Two processes needing the shared objects at once in an empty cache: one set, each source compiled
    once (the cache's lock), both given the same complete objects."""
    from asteroid_hover.fmu import native

    if shutil.which("cc") is None:
        pytest.skip("no C compiler")
    src, cache, log = _native_stub_sources(tmp_path / "src"), tmp_path / "cache", tmp_path / "compiles.log"
    counting = tmp_path / "countingcc"  # cc that logs each compilation
    counting.write_text(f'#!/bin/sh\n[ "$1" = "--version" ] || echo "$@" >> {log}\nexec {shutil.which("cc")} "$@"\n')
    counting.chmod(0o755)
    code = textwrap.dedent(f"""
        from pathlib import Path
        from asteroid_hover.fmu import native
        objects = native._shared_objects({str(counting)!r}, Path({str(src)!r}), False)
        assert all(o.stat().st_size > 0 for o in objects)
        print(objects[0].parent.parent)
    """)
    env = {**os.environ, build.CACHE_ENV: str(cache)}
    procs = [subprocess.Popen([sys.executable, "-c", code], env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                              text=True) for _ in range(2)]
    outs = [p.communicate(timeout=300) for p in procs]
    assert all(p.returncode == 0 for p in procs), outs
    assert len({out.strip() for out, _ in outs}) == 1
    assert len(log.read_text().splitlines()) == len(native.SHARED_SOURCES)
    assert sorted(p.name for p in cache.iterdir()) == sorted([native.SHARED_LOCK, Path(outs[0][0].strip()).name])

def test_a_compiler_refusing_the_native_flags_builds_without_them(tmp_path, monkeypatch):
    """A compiler that refuses NATIVE_FLAGS builds the library without them; the instruction sets they
    select are part of the cache key (a cache shared by machines of other processors: one library each)."""
    cc = build.compiler()
    if cc is None:
        pytest.skip("no C compiler")
    refuses = tmp_path / "oldcc"
    refuses.write_text(f'#!/bin/sh\nfor a in "$@"; do [ "$a" = "{build.NATIVE_FLAGS[0]}" ] && exit 1; done\n'
                       f'exec {cc[0]} "$@"\n')
    refuses.chmod(0o755)
    assert build.native_flags([str(refuses)]) == ((), b"")
    src, cache = _stub_sources(tmp_path / "src"), tmp_path / "cache"
    monkeypatch.setenv("CC", str(refuses))
    assert ctypes.CDLL(str(build.build_library(src, cache))).ah_stub() == 42
    here = build.library_path(cc, src, cache)
    monkeypatch.setitem(build._NATIVE, tuple(cc), (build.NATIVE_FLAGS, b"#define __ANOTHER_ISA__ 1\n"))
    assert build.library_path(cc, src, cache) != here


def test_the_flags_that_change_no_result_change_none(setup, tmp_path, monkeypatch):
    """NATIVE_FLAGS and -fno-trapping-math change no result (build.FLAGS, NATIVE_FLAGS): the library built
    without them runs the paper's full law (2e4 s, rtol 1e-11, its stiff episodes and saturations) through the
    same steps to the same bits."""
    if build.compiler() is None:
        pytest.skip("no C compiler")
    scenario = get_scenario(setup.config, "full")
    ctrl = setup.scenario_controller(scenario)
    grid = Grid.of(np.linspace(0.0, 2e4, 1001))
    options = RunOptions(rtol=1e-11, atol=1e-11 * augmented_scale(ctrl))

    def run():
        r = run_cases(ctrl, [setup.model], setup.z0[None, :], grid, options)
        return r.Y, r.U, np.array([r.steps, r.rejected, r.nfev, r.jacobians])

    ours = run()
    monkeypatch.setattr(build, "FLAGS", tuple(f for f in build.FLAGS if f != "-fno-trapping-math"))
    monkeypatch.setattr(build, "native_flags", lambda cc: ((), b""))
    monkeypatch.setattr(build, "_STATE", {})
    monkeypatch.setenv(build.CACHE_ENV, str(tmp_path))
    plain = run()
    assert any(tmp_path.iterdir())   # built anew, without them
    for a, b in zip(ours, plain):
        np.testing.assert_array_equal(a, b)


def test_without_a_compiler_python_engine_and_one_warning(tmp_path):
    """PATH without cc, CC unset, an empty cache: simulate still works, through Python, warning once."""
    code = textwrap.dedent(f"""
        import warnings
        import numpy as np
        from asteroid_hover import simulate, Setup
        from asteroid_hover.compiled.build import CompiledEngineWarning
        from asteroid_hover.core.params import ParameterError
        from asteroid_hover.sim.ensemble import PlantBatch, run_closed_loop
        setup = Setup.load({str(PAPER)!r})
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            a = simulate(setup, "damping", t_end=200.0)
            b = simulate(setup, "shaping", t_end=200.0, sample_step=5.0)
            e = run_closed_loop(PlantBatch([setup.model]), setup.controller("damping"), setup.z0[None], 200.0, 100.0,
                                engine=None)
        ours = [w for w in caught if issubclass(w.category, CompiledEngineWarning)]
        assert len(ours) == 1, [str(w.message) for w in caught]
        text = str(ours[0].message)
        assert "Python engine" in text and "50 times" in text and "CC" in text, text
        assert a.status == b.status == "ok" and a.stats["engine"] == b.stats["engine"] == "python"
        assert e.stats["engine"] == "python" and e.status.tolist() == ["ok"]
        try:
            simulate(setup, "damping", t_end=200.0, engine="compiled")
        except ParameterError as exc:
            assert "no C compiler" in str(exc)
        else:
            raise AssertionError("engine compiled ran without a compiler")
        print("ok")
    """)
    empty = tmp_path / "bin"
    empty.mkdir()
    env = {k: v for k, v in os.environ.items() if k != "CC"}
    env.update(PATH=str(empty), ASTEROID_HOVER_CACHE=str(tmp_path / "cache"))
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=300,
                          cwd=tmp_path)
    assert proc.returncode == 0 and proc.stdout.strip() == "ok", proc.stderr[-3000:]
    assert not (tmp_path / "cache").exists() or not any((tmp_path / "cache").iterdir())


def test_sources_ship_with_the_package():
    """What the build compiles is package data of asteroid_hover.codegen (pyproject: c/*.c, c/*.h)."""
    assert all((C_DIR / name).is_file() for name in build.SOURCES + build.HEADERS)
    text = (Path(__file__).resolve().parents[1] / "pyproject.toml").read_text()
    assert '"asteroid_hover.codegen" = ["c/*.c", "c/*.h", "c/*.json"]' in text
    assert '"asteroid_hover.compiled"' in text
    assert shutil.which("cc") is None or build.compiler() is not None
