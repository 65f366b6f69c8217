"""Radau IIA of order 5 (``codegen/c/ah_radau.c``) and its Python twin (``core/radau.py``).

Real properties: the tableau's closed forms and collocation conditions; the C against its twin
(the same arithmetic: the same counters and states); both against scipy's Radau and tight
references on classic stiff problems; order 5 at fixed steps; what a tolerance buys; a high-gain
saturated law (a layer narrower than the tolerance) taken in tens of steps where RODAS4 crawls;
the budgets, messages, landings and plain-data state of the engine's conventions.
"""

from __future__ import annotations

import ctypes
import math

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from asteroid_hover.core import radau_tableau as R
from asteroid_hover.core.radau import Radau

import stiff_lib as S


@pytest.fixture(scope="module")
def lib():
    return S.library()


def _robertson():
    f = lambda t, y: [-0.04 * y[0] + 1e4 * y[1] * y[2], 0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2,  # noqa: E731
                      3e7 * y[1] ** 2]
    j = lambda t, y: [[-0.04, 1e4 * y[2], 1e4 * y[1]], [0.04, -1e4 * y[2] - 6e7 * y[1], -1e4 * y[1]],  # noqa: E731
                      [0.0, 6e7 * y[1], 0.0]]
    return f, j


def _saturated(gain: float):
    """x'' = -0.01 x - sat(gain x'), |sat| <= 1: high-gain damping with an actuator limit; the law is
    unsaturated only in the layer |x'| < 1 / gain."""
    f = lambda t, y: [y[1], -0.01 * y[0] - min(1.0, max(-1.0, gain * y[1]))]  # noqa: E731
    j = lambda t, y: [[0.0, 1.0], [-0.01, -gain if abs(gain * y[1]) < 1.0 else 0.0]]  # noqa: E731
    return f, j


def _twin(f, j, n, y0, t_out, rtol, atol, **kw):
    """The Python twin landing on each of t_out: the states and its counters."""
    tw = Radau(n, rtol, atol, min_step=kw.pop("min_step", 1e-9), **kw)
    y, t, Y = list(y0), t_out[0], [list(y0)]
    for t1 in t_out[1:]:
        status, msg, t, y = tw.integrate(f, j, t, y, t1)
        assert status == 0, msg
        Y.append(y)
    return np.array(Y), tw


# ------------------------------------------------------------------ the tableau
def test_tableau_closed_forms_and_collocation():
    """A from the collocation conditions: sum_j A_ij c_j^(q-1) = c_i^q / q (q = 1..3), b^T c^(q-1) = 1/q
    up to q = 5 (order 5); the eigenvalues of A^-1 in closed form (radau5.f: 3 + 3^(2/3) - 3^(1/3) and
    3 + (3^(1/3) - 3^(2/3)) / 2 +- i (3^(5/6) + 3^(7/6)) / 2); T^-1 A^-1 T the real block form; E and P
    as scipy's independent literals (E = (-13 - 7 sqrt 6, -13 + 7 sqrt 6, -1) / 3)."""
    c = R.NODES
    for q in (1, 2, 3):
        assert np.allclose(R.A @ c ** (q - 1), c ** q / q, rtol=0, atol=1e-15)
    for q in range(1, 6):
        assert abs(R.B @ c ** (q - 1) - 1 / q) <= 1e-15
    assert R.B @ c ** 5 != pytest.approx(1 / 6, abs=1e-3)   # not order 6
    assert R.MU_REAL == pytest.approx(3 + 3 ** (2 / 3) - 3 ** (1 / 3), rel=1e-15)
    assert R.ALPHA == pytest.approx(3 + 0.5 * (3 ** (1 / 3) - 3 ** (2 / 3)), rel=1e-15)
    assert R.BETA == pytest.approx(0.5 * (3 ** (5 / 6) + 3 ** (7 / 6)), rel=1e-15)
    block = np.array([[R.MU_REAL, 0, 0], [0, R.ALPHA, R.BETA], [0, -R.BETA, R.ALPHA]])
    assert np.allclose(R.TI @ np.linalg.inv(R.A) @ R.T, block, rtol=0, atol=1e-13)
    assert np.allclose(R.T @ R.TI, np.eye(3), rtol=0, atol=1e-15)
    s6 = 6 ** 0.5
    assert np.allclose(R.E, np.array([-13 - 7 * s6, -13 + 7 * s6, -1]) / 3, rtol=1e-15, atol=0)
    from scipy.integrate._ivp import radau as sr
    for ours, theirs in ((R.T, sr.T), (R.TI, sr.TI), (R.P, sr.P), (R.NODES, sr.C)):
        assert np.allclose(ours, theirs, rtol=0, atol=1e-14)


# ------------------------------------------------------------------ the C and its twin
@pytest.mark.parametrize("problem", ["van der Pol", "Robertson", "saturated"])
def test_c_equals_its_python_twin(lib, problem):
    """The same steps, Newton iterations, Jacobians and LUs (the counters equal) and the same states
    (measured bit for bit: the twin does the C's arithmetic in its order; the bound is a few ulps of
    the state's scale over the run, for a libm whose pow differs)."""
    if problem == "van der Pol":
        (f, j), n, y0, t_out, rtol, atol = S.van_der_pol(), 2, [2.0, -0.66], [0.0, 1.0, 2.0], 1e-6, [1e-6] * 2
    elif problem == "Robertson":
        (f, j), n, y0, t_out, rtol, atol = _robertson(), 3, [1.0, 0.0, 0.0], [0.0, 1.0, 1e2, 1e5], 1e-6, \
            [1e-8, 1e-12, 1e-8]
    else:
        (f, j), n, y0, t_out, rtol, atol = _saturated(1e9), 2, [1.0, 0.5], [0.0, 20.0, 50.0], 1e-6, [1e-6] * 2
    ode = S.Ode(n, f, j)
    r = S.integrate_grid(lib, ode.ode, np.array(y0), np.array(t_out), S.radau(lib, n, rtol, np.array(atol)))
    Y, tw = _twin(f, j, n, y0, t_out, rtol, atol)
    assert r["status"] == "ok"
    assert [r[k] for k in ("naccept", "nreject", "nfev", "njev", "ndecomp")] == \
        [tw.count.naccept, tw.count.nreject, tw.count.nfev, tw.count.njev, tw.count.ndecomp]
    assert np.all(np.abs(r["Y"] - Y) <= 8 * np.finfo(float).eps * (np.abs(Y) + np.array(atol) / rtol))


# ------------------------------------------------------------------ against scipy and references
def test_van_der_pol_as_scipy_radau(lib):
    """Van der Pol, mu = 1e3, rtol = atol = 1e-6 (two relaxation jumps): within 3 times scipy Radau's
    own error of the rtol-1e-12 reference (plus 1e-8), and the steps and evaluations of the same
    algorithm (measured 879 steps, 7,207 f, 196 J against scipy's 859, 7,242, 204)."""
    f, j = S.van_der_pol()
    ref = solve_ivp(f, (0.0, 2.0), [2.0, -0.66], method="Radau", rtol=1e-12, atol=1e-12, jac=j).y[:, -1]
    sp = solve_ivp(f, (0.0, 2.0), [2.0, -0.66], method="Radau", rtol=1e-6, atol=1e-6, jac=j)
    ode = S.Ode(2, f, j)
    r = S.integrate_grid(lib, ode.ode, np.array([2.0, -0.66]), np.array([0.0, 2.0]),
                         S.radau(lib, 2, 1e-6, np.full(2, 1e-6)))
    assert r["status"] == "ok"
    assert np.max(np.abs(r["Y"][-1] - ref)) <= 3 * np.max(np.abs(sp.y[:, -1] - ref)) + 1e-8
    assert abs(r["naccept"] - (sp.t.size - 1)) <= 0.1 * sp.t.size
    assert abs(r["nfev"] - sp.nfev) <= 0.1 * sp.nfev and abs(r["njev"] - sp.njev) <= 0.2 * sp.njev


def test_robertson_as_scipy_radau(lib):
    """Robertson's kinetics to 1e5 at rtol 1e-6 (atol 1e-12 on y2 ~ 1e-5): every component within 1e-5
    relative (y2 within 1e-10) of scipy's Radau at 1e-11, the sum conserved to 1e-12 (a Runge-Kutta
    method keeps linear invariants), in about scipy's number of steps."""
    f, j = _robertson()
    t_out = np.array([0.0, 1e-2, 1.0, 1e2, 1e4, 1e5])
    ref = solve_ivp(f, (0.0, 1e5), [1.0, 0.0, 0.0], method="Radau", rtol=1e-11, atol=[1e-14, 1e-18, 1e-14], jac=j,
                    t_eval=t_out)
    atol = np.array([1e-8, 1e-12, 1e-8])
    sp = solve_ivp(f, (0.0, 1e5), [1.0, 0.0, 0.0], method="Radau", rtol=1e-6, atol=atol, jac=j)
    ode = S.Ode(3, f, j)
    r = S.integrate_grid(lib, ode.ode, np.array([1.0, 0.0, 0.0]), t_out, S.radau(lib, 3, 1e-6, atol))
    assert r["status"] == "ok"
    Y, Rf = r["Y"][1:], ref.y.T[1:]
    assert np.all(np.abs(Y - Rf) <= 1e-5 * np.abs(Rf) + np.array([1e-12, 1e-10, 1e-12]))
    assert np.max(np.abs(r["Y"].sum(axis=1) - 1.0)) <= 1e-12
    assert r["naccept"] <= 1.5 * (sp.t.size - 1) + 20


# ------------------------------------------------------------------ order
@pytest.mark.parametrize("linear", [True, False], ids=["linear", "nonlinear"])
def test_order_five_at_fixed_steps(lib, linear):
    """Fixed steps (max_step = h, a tolerance that never rejects): the error at t = 2 falls by 2^5 per
    halving of h (measured 4.86-4.91 on y' = -(y - cos t) - sin t, whose Jacobian is exact, so that
    Newton converges to the collocation solution; 5.06-5.24 on y' = cos(t) y, where the simplified
    Newton iteration with J from the step's start does not limit the order)."""
    if linear:
        f, j, y0, exact, hs = (lambda t, y: [-(y[0] - np.cos(t)) - np.sin(t)]), (lambda t, y: [[-1.0]]), 2.0, \
            np.cos(2.0) + np.exp(-2.0), (2.0 ** -1, 2.0 ** -2, 2.0 ** -3)
    else:
        f, j, y0, exact, hs = (lambda t, y: [np.cos(t) * y[0]]), (lambda t, y: [[np.cos(t)]]), 1.0, \
            np.exp(np.sin(2.0)), (2.0 ** -3, 2.0 ** -4, 2.0 ** -5)
    ode, errors = S.Ode(1, f, j), []
    for h in hs:
        s = S.radau(lib, 1, 0.5, np.array([1e10]), max_step=h)
        s.h = h
        r = S.integrate_grid(lib, ode.ode, np.array([y0]), np.array([0.0, 2.0]), s)
        assert r["status"] == "ok" and r["nreject"] == 0 and r["naccept"] == round(2.0 / h)
        errors.append(abs(r["Y"][-1, 0] - exact))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 4.6) & (orders < 5.5)), orders


def test_what_a_tolerance_buys(lib):
    """The step control keeps the embedded estimate (error O(h^4)) at the tolerance, so h ~ tol^(1/4)
    and the global error ~ h^5 ~ tol^(5/4) (no proportionality is promised: radau5.f rescales the
    tolerance for it, scipy and this engine do not).  The pendulum over 20 s against DOP853 at 1e-13:
    per factor 100 in rtol (1e-4 to 1e-10) the error falls by 250-320 (measured; tol^(5/4) is 316)
    and the steps grow by 3.0-3.2 (100^(1/4) = 3.16)."""
    f, j = (lambda t, y: [y[1], -np.sin(y[0])]), (lambda t, y: [[0.0, 1.0], [-np.cos(y[0]), 0.0]])
    ref = solve_ivp(f, (0.0, 20.0), [1.0, 0.0], method="DOP853", rtol=1e-13, atol=1e-13).y[:, -1]
    ode, errors, steps = S.Ode(2, f, j), [], []
    for rtol in (1e-4, 1e-6, 1e-8, 1e-10):
        r = S.integrate_grid(lib, ode.ode, np.array([1.0, 0.0]), np.array([0.0, 20.0]),
                             S.radau(lib, 2, rtol, np.full(2, rtol)))
        errors.append(np.max(np.abs(r["Y"][-1] - ref)))
        steps.append(r["naccept"])
    fall, growth = np.array(errors[:-1]) / errors[1:], np.array(steps[1:]) / steps[:-1]
    assert np.all((fall > 100.0) & (fall < 1000.0)), fall
    assert np.all((growth > 2.5) & (growth < 4.0)), growth


# ------------------------------------------------------------------ a saturated high-gain law
def test_saturated_high_gain_law_in_tens_of_steps(lib):
    """The kink after a noise jump in miniature: damping of gain 1e9 limited to 1 (the unsaturated layer
    |x'| < 1e-9, a thousandth of atol 1e-6) from x' = 0.5 over 50 s.  Radau iterates Newton into the
    layer: 43 steps (measured; scipy's Radau 39), within 1e-8 of scipy's Radau at rtol 1e-10.  RODAS4
    (one linear solve a stage, J from the step's start) crosses the kink each step and crawls: it
    spends a budget of 20,000 steps (measured: 1e6 steps without reaching 50 s)."""
    f, j = _saturated(1e9)
    ode, y0, t_out = S.Ode(2, f, j), np.array([1.0, 0.5]), np.array([0.0, 50.0])
    ref = solve_ivp(f, (0.0, 50.0), y0, method="Radau", rtol=1e-10, atol=1e-10, jac=j).y[:, -1]
    r = S.integrate_grid(lib, ode.ode, y0, t_out, S.radau(lib, 2, 1e-6, np.full(2, 1e-6), min_step=1e-12))
    assert r["status"] == "ok" and r["naccept"] + r["nreject"] < 100
    assert np.max(np.abs(r["Y"][-1] - ref)) <= 1e-8
    ros = S.integrate_grid(lib, ode.ode, y0, t_out, S.rosenbrock(lib, 2, 1e-6, np.full(2, 1e-6), min_step=1e-12),
                           max_steps=2e4)
    assert ros["status"] == "budget"


# ------------------------------------------------------------------ the engine's conventions
def test_quadrature_states_keep_their_invariant(lib):
    """A trailing state that feeds no other (J's last column zero: solved outside the LUs, as the effort
    integrals): y' = cos(t) y, q' = cos(t) y keep q - y = -1 to round-off, with the tolerance met."""
    f = lambda t, y: [np.cos(t) * y[0], np.cos(t) * y[0]]  # noqa: E731
    ode = S.Ode(2, f, lambda t, y: [[np.cos(t), 0.0], [np.cos(t), 0.0]])
    s = S.radau(lib, 2, 1e-9, np.full(2, 1e-9))
    r = S.integrate_grid(lib, ode.ode, np.array([1.0, 0.0]), np.array([0.0, 2.0]), s)
    assert r["status"] == "ok" and s.m == 1
    y, q = r["Y"][-1]
    assert abs(q - (y - 1.0)) <= 1e-13
    assert abs(y - np.exp(np.sin(2.0))) <= 1e-7


def test_budgets_and_messages(lib):
    """The step budget, a step-size collapse, a non-finite derivative and bad settings: each a status,
    a message naming it, and the last accepted point kept."""
    msg = S.check_budgets_and_messages(lib, "radau")
    s = S.Radau()
    assert lib.ah_radau_init(ctypes.byref(s), 2, S.D(1e-6), S.arr([1e-6, -1.0], S.ODE_MAX), S.D(np.inf), S.D(0.0),
                             msg, 512) == -1
    assert msg.value.decode() == "atol[1]: must be finite and > 0, got -1"
    with pytest.raises(ValueError, match="atol\\[1\\]: must be finite and > 0, got -1"):
        Radau(2, 1e-6, [1e-6, -1.0])


def test_lands_exactly_keeps_its_step_and_saves_as_plain_data(lib):
    """Output times are hit exactly and f is only called within each call's interval; 200 landings cost
    about a step each; a copy of the state (plain data) taken mid-run goes on exactly as the original."""
    f0, j = S.van_der_pol()
    seen: list[float] = []
    f = lambda t, y: (seen.append(t), f0(t, y))[1]  # noqa: E731
    ode = S.Ode(2, f, j)
    one = S.integrate_grid(lib, ode.ode, np.array([2.0, -0.66]), np.array([0.0, 2.0]),
                           S.radau(lib, 2, 1e-6, np.full(2, 1e-6)))
    fine = S.integrate_grid(lib, ode.ode, np.array([2.0, -0.66]), np.linspace(0.0, 2.0, 201),
                            S.radau(lib, 2, 1e-6, np.full(2, 1e-6)))
    assert fine["t"] == 2.0 and np.max(np.abs(fine["Y"][-1] - one["Y"][-1])) <= 3e-6
    assert fine["naccept"] < one["naccept"] + 1.5 * 200
    for a, b in ((0.0, 1e-7), (1e-7, 0.5), (0.5, 2.0)):
        seen.clear()
        S.integrate_grid(lib, ode.ode, np.array([2.0, -0.66]), np.array([a, b]),
                         S.radau(lib, 2, 1e-6, np.full(2, 1e-6)))
        assert a <= min(seen) and max(seen) <= b
    s = S.radau(lib, 2, 1e-6, np.full(2, 1e-6))
    half = S.integrate_grid(lib, ode.ode, np.array([2.0, -0.66]), np.array([0.0, 1.0]), s)
    saved = S.Radau.from_buffer_copy(s)
    ends = [S.integrate_grid(lib, ode.ode, half["Y"][-1], np.array([1.0, 2.0]), x)["Y"][-1] for x in (s, saved)]
    assert np.array_equal(ends[0], ends[1])
    assert math.isfinite(saved.h) and saved.have_q == 1


# ------------------------------------------------------------------ in the engine
def test_engine_radau_agrees_with_rodas4_on_a_stiff_stretch(lib):
    """The paper's law, Monte Carlo sample 1 (2 % errors, the sensors' readings), over [1.1e5, 1.2e5] s where
    its loop turns stiff (test_stiff.py): method "radau" (Radau throughout, dense output) and "auto-radau"
    (DOP853, Radau on the stiff stretches) against "rosenbrock", all at rtol 1e-10 from the same state,
    within 1e-7 of the state scales (each method's error at this tolerance; measured 3e-10; RODAS4 takes 822
    steps, Radau 31), and the
    stiff method's slot records Radau."""
    from asteroid_hover.compiled.loop import Grid, RunOptions, run_cases
    from asteroid_hover.core.effort import augmented_scale
    from asteroid_hover.core.setup import Setup
    from asteroid_hover.io import PAPER_CONFIG
    from asteroid_hover.studies import montecarlo as mc

    setup = Setup.load(PAPER_CONFIG)
    spec = mc.MonteCarloSpec(noise=None, max_steps=mc.MAX_STEPS["compiled"])
    ctrl, z_nom = mc.nominal_controller(setup, spec.as_dict(), "paper")
    plant, z0 = mc.dispersed(setup.config, setup.model, z_nom, mc.draw_sample(spec.dispersion, spec.seed, 1))
    sc = augmented_scale(ctrl)

    def run(z, t_land, method, rtol=1e-10):
        return run_cases(ctrl, [plant], z[None, :], Grid.of(t_land),
                         RunOptions(rtol=rtol, atol=rtol * sc, method=method, min_step=1e-12))

    start = run(z0, np.array([0.0, 1.1e5]), "rosenbrock")
    assert start.status(0) == "ok"
    t_out = np.linspace(1.1e5, 1.2e5, 11)
    runs = {m: run(start.y_final[0][:18], t_out, m) for m in ("rosenbrock", "radau", "auto-radau")}
    assert all(r.status(0) == "ok" for r in runs.values())
    assert runs["radau"].methods_used(0) == "radau" and runs["radau"].method_time[0].tolist() == [0.0, 1e4]
    assert runs["auto-radau"].methods_used(0) in ("dop853/radau", "radau", "dop853")
    for m in ("radau", "auto-radau"):
        assert np.max(np.abs(runs[m].Y - runs["rosenbrock"].Y) / sc) <= 1e-7, m


def test_truth_studies_default_to_radau(lib):
    """A Monte Carlo in a truth environment resolves to the automatic choice with Radau (TRUTH_METHOD),
    one without to RODAS4's; a method named is kept."""
    from asteroid_hover.studies import montecarlo as mc

    assert mc.resolved(mc.MonteCarloSpec(engine="compiled", truth=("ellipsoid", "srp"))).method == "auto-radau"
    assert mc.resolved(mc.MonteCarloSpec(engine="compiled")).method == "auto"
    assert mc.resolved(mc.MonteCarloSpec(engine="compiled", truth=("srp",), method="auto")).method == "auto"
    assert mc.resolved(mc.MonteCarloSpec(engine="compiled", truth=("srp",))).min_step_s == mc.MIN_STEP["auto-radau"]
