"""The DOP853 tableau is Hairer's (checked by the order conditions of an 8th-order method)."""

import math

import numpy as np
import pytest

from asteroid_hover.core import dop853_tableau as ours


def test_tableau_has_order_eight():
    """Order conditions of an explicit Runge-Kutta method of order 8 (Hairer, Norsett & Wanner I,
    sec. II.2): the quadrature conditions b . c^(k-1) = 1/k and the linear-problem conditions
    b . A^(k-1) 1 = 1/k! for k = 1..8 (exact rationals, so round-off only); the ninth fails
    (order 8, not 9)."""
    from math import factorial

    n = ours.N_STAGES
    A, b, c = ours.A[:n, :n], ours.B, ours.C[:n]
    assert np.allclose(np.triu(A), 0.0)  # explicit
    for k in range(1, 9):
        assert b @ c ** (k - 1) == pytest.approx(1.0 / k, rel=1e-13, abs=1e-15), k
        assert b @ np.linalg.matrix_power(A, k - 1) @ np.ones(n) == pytest.approx(1.0 / factorial(k), rel=1e-12), k
    assert abs(b @ np.linalg.matrix_power(A, 8) @ np.ones(n) - 1.0 / factorial(9)) > 1e-9 / factorial(9)


def test_tableau_is_consistent():
    """Row sums of A are the nodes; the weights sum to one; the error estimators to zero."""
    assert np.allclose(ours.A.sum(axis=1), ours.C, atol=1e-14)
    assert ours.B.sum() == pytest.approx(1.0, abs=1e-14)
    assert ours.E5.sum() == pytest.approx(0.0, abs=1e-14)
    assert ours.E3.sum() == pytest.approx(0.0, abs=1e-14)


# --------------------------------------------------------------------------- non-finite steps
def test_a_step_whose_state_becomes_nan_is_rejected():
    """A NaN error estimate is no perfect step: the integrator raises instead of accepting it.

    The right-hand side is finite at the start (so the first derivative check passes) and
    NaN beyond t = 0.5: every step reaching past 0.5 has a NaN stage.
    """
    import warnings

    from asteroid_hover.core.integrator import DOP853, IntegrationError

    ode = DOP853(lambda t, y: -y if t < 0.5 else np.full_like(y, np.nan), rtol=1e-8, atol=1e-10)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no RuntimeWarning leaks either
        with pytest.raises(IntegrationError, match="non-finite"):
            ode.integrate(0.0, np.array([1.0, 2.0]), 1.0)


@pytest.mark.parametrize("u", [[0.0, 1e30, 0.0, 0.0, 0.0, 0.0], [0.0, 0.0, 0.0, 0.0, 0.0, -1e308]],
                         ids=["T2=1e30", "F3=-1e308"])
def test_plant_step_overflowing_is_an_error_and_keeps_the_state(u):
    """The issue's case: two good 1 s steps, then an input that overflows the state."""
    import warnings

    from asteroid_hover.core.components import PlantComponent
    from asteroid_hover.core.integrator import IntegrationError
    from asteroid_hover.core.setup import Setup
    from asteroid_hover.io import PAPER_CONFIG

    s = Setup.load(PAPER_CONFIG)
    plant = PlantComponent(s.model, s.z0, s.equilibrium, rtol=1e-10)
    plant.do_step(0.0, 1.0)
    plant.do_step(1.0, 1.0)
    before = plant.state.copy()
    plant.set_inputs(u)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        with pytest.raises(IntegrationError):
            plant.do_step(2.0, 1.0)
    assert np.array_equal(plant.state, before) and plant.time == 2.0


# ------------------------------------------------------------------ the stabilised step-size controller
def _one_sided_spring(t, y):
    """x'' = -x - 5 max(0, x - 0.5): a spring that stiffens beyond x = 0.5 (a kink in f at each crossing;
    no stretch of polynomial solution, so no error estimate at the round-off level)."""
    return [y[1], -y[0] - 5.0 * max(0.0, y[0] - 0.5)]


@pytest.mark.parametrize("rtol", [1e-6, 1e-8, 1e-10])
def test_stabilised_controller_rejects_fewer_steps_at_kinks(rtol):
    """On the one-sided spring (40 s: about 20 kinks) the stabilised controller (core.integrator.BETA)
    rejects fewer attempts than scipy's (beta = 0: the step after a small error grows less, so fewer
    steps overshoot into a kink), with no more evaluations, to an error within a factor 10 of scipy's
    (against the rtol-1e-13 solution; at rtol 1e-6 it is 4.6 times scipy's, at 1e-10 a tenth).  Not a
    law: on other kinked problems (a saturated PD loop) it rejects as many or more."""
    from asteroid_hover.core.integrator import BETA, DOP853

    assert BETA > 0.0
    y0 = np.array([1.0, 0.0])
    exact = DOP853(_one_sided_spring, rtol=1e-13, atol=1e-13).integrate(0.0, y0, 40.0)
    runs = {}
    for beta in (0.0, BETA):
        ode = DOP853(_one_sided_spring, rtol=rtol, atol=rtol, beta=beta)
        y = ode.integrate(0.0, y0, 40.0)
        runs[beta] = (ode.nreject, ode.nfev, np.max(np.abs(y - exact)))
    (rejected, nfev, error), (rejected_0, nfev_0, error_0) = runs[BETA], runs[0.0]
    assert rejected < rejected_0 and nfev <= nfev_0, runs
    assert 0.1 * error_0 < error < 10.0 * error_0, runs


def test_stabilised_controller_keeps_the_order():
    """On a smooth problem (the Kepler orbit of eccentricity 0.5, one period) the work-precision slope
    is the method's order: log(error) / log(evaluations) about -8 from rtol 1e-6 to 1e-12, with the
    stabilised controller as with scipy's, and the two reach the same errors within a factor 10."""
    from asteroid_hover.core.integrator import BETA, DOP853

    e = 0.5
    y0 = np.array([1.0 - e, 0.0, 0.0, math.sqrt((1.0 + e) / (1.0 - e))])   # periapsis, mu = 1, a = 1

    def kepler(t, y):
        r3 = (y[0] * y[0] + y[1] * y[1]) ** 1.5
        return [y[2], y[3], -y[0] / r3, -y[1] / r3]

    rtols = 10.0 ** -np.arange(6.0, 13.0)
    runs = {}
    for beta in (0.0, BETA):
        errors, work = [], []
        for rtol in rtols:
            ode = DOP853(kepler, rtol=rtol, atol=rtol, beta=beta)
            y = ode.integrate(0.0, y0, 2.0 * math.pi)   # one period: back at y0
            errors.append(np.max(np.abs(y - y0)))
            work.append(ode.nfev)
        slope = np.polyfit(np.log(work), np.log(errors), 1)[0]
        assert -9.5 < slope < -6.5, (beta, slope)
        runs[beta] = np.array(errors)
    ratio = runs[BETA] / runs[0.0]
    assert np.all((ratio > 0.1) & (ratio < 10.0)), ratio


def _c_dop853(lib, rtol: float, n: int):
    from asteroid_hover.compiled import library as L

    o = L.Dop853()
    o.rtol, o.max_step, o.min_step, o.h = rtol, math.inf, 1e-12, math.nan
    o.atol[:n] = [rtol] * n
    return o


@pytest.mark.parametrize("problem", ["kinks", "kepler"])
def test_c_dop853_takes_the_python_twins_steps(problem):
    """ah_dop853_integrate (the C of the FMUs and the compiled loop) and core.integrator.DOP853 on the same
    right-hand side (a Python callback) over 10 output intervals take the same steps to round-off: the two
    sum the stages in different orders, and the error estimate, a difference of stages that cancels
    about 8 digits, carries that round-off into the step sizes (1e-8 relative from the second step on;
    measured), so a decision on an estimate that close to 1 may differ (one rejection in 131 on the
    one-sided spring here).  The counts agree within two steps, the states within their global errors
    (a few hundred times rtol on the spring)."""
    import ctypes

    import stiff_lib as S
    from asteroid_hover.compiled import library as L
    from asteroid_hover.core.integrator import DOP853

    lib = S.library()
    lib.ah_dop853_integrate.restype = ctypes.c_int
    if problem == "kinks":
        fun, y0, t_end, rtol = _one_sided_spring, np.array([1.0, 0.0]), 40.0, 1e-8
    else:
        def fun(t, y):
            r3 = (y[0] * y[0] + y[1] * y[1]) ** 1.5
            return [y[2], y[3], -y[0] / r3, -y[1] / r3]
        y0, t_end, rtol = np.array([0.5, 0.0, 0.0, math.sqrt(3.0)]), 2.0 * math.pi, 1e-10
    n = y0.size
    ode = S.Ode(n, lambda t, y: np.asarray(fun(t, y), dtype=float))
    o, count = _c_dop853(lib, rtol, n), L.Counters()
    msg = ctypes.create_string_buffer(512)
    py = DOP853(fun, rtol=rtol, atol=rtol, min_step=1e-12)
    y_c, y_py, t = S.arr(y0, n), y0.copy(), ctypes.c_double(0.0)
    grid = np.linspace(0.0, t_end, 11)
    for t0, t1 in zip(grid[:-1], grid[1:]):
        status = lib.ah_dop853_integrate(ctypes.byref(o), ctypes.byref(ode.ode), ctypes.byref(t), y_c,
                                         ctypes.c_double(t1), ctypes.c_double(1e6), ctypes.byref(count), msg, 512)
        assert status == 0 and t.value == t1, msg.value
        y_py = py.integrate(t0, y_py, t1)
    # the same step sequence but for a decision or two on an error estimate within round-off of 1
    assert abs(count.naccept - py.naccept) <= 2 and abs(count.nreject - py.nreject) <= 2, (count.naccept, py.naccept)
    assert o.h == pytest.approx(py.h, rel=0.1) and 1e-4 <= o.err_old < 1.0
    np.testing.assert_allclose(np.array(y_c[:n]), y_py, rtol=0, atol=1e3 * rtol)   # their global errors


def test_beta_outside_dop853s_range_is_refused():
    """beta in [0, 0.2] (dop853.f refuses larger): a bad value names the field and the rule."""
    from asteroid_hover.core.integrator import DOP853

    for beta in (-0.01, 0.3, float("nan")):
        with pytest.raises(ValueError, match=r"beta: must be in \[0, 0.2\]"):
            DOP853(lambda t, y: -y, rtol=1e-8, atol=1e-8, beta=beta)
