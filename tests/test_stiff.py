"""The stiff integrator of the compiled core and the generated Jacobians it uses.

The compiled engine's library (``codegen/c``: the generated equations and Jacobian pieces,
``ah_closed_loop_jac.c``, ``ah_rosenbrock.c``, ``ah_stiff_choice.c``, the loop of ``ah_loop.c``)
is called through ctypes (:mod:`stiff_lib`) and through the engine itself (``run_cases``,
``run_closed_loop(engine="compiled")``).

* The generated Jacobians equal the analytic Python ones (Model.jacobian, the Hessian of H,
  analysis.linear.controller_jacobian) to round-off, and the composed closed-loop Jacobian
  equals central differences of the generated right-hand side for every law, with the
  actuator limits inactive and active, with and without the sensors.
* RODAS4 has order 4 (a quadrature state, solved outside the LU, too), solves Van der Pol (mu = 1e3) and Robertson as scipy's Radau does, and
  stops with clear messages on its budgets.
* On the paper's law in the Monte Carlo setting (2 % asteroid and spacecraft errors, the
  actuator limits) it matches scipy's LSODA on the Python closed loop over a stretch where
  the loop turns stiff; the engine's automatic choice starts with DOP853 and hands the stiff
  tail to RODAS4, on the six stiff Monte Carlo cases without the LSODA fallback.
"""

from __future__ import annotations

import ctypes
from dataclasses import replace

import numpy as np
import pytest
from scipy.integrate import solve_ivp

from asteroid_hover.analysis.linear import controller_jacobian
from asteroid_hover.compiled import library as L
from asteroid_hover.compiled.loop import Grid, RunOptions, run_cases
from asteroid_hover.core.controllers import HoveringController
from asteroid_hover.core.dynamics import poisson_tensor
from asteroid_hover.core.effort import augmented_scale, closed_loop_with_effort
from asteroid_hover.core.sensing import N_NOISE, sensed_components
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import PAPER_CONFIG
from asteroid_hover.sim.ensemble import PlantBatch, output_grid, run_closed_loop
from asteroid_hover.studies import montecarlo as mc

import stiff_lib as S

#: The Monte Carlo's settings (rtol 1e-6, epsilon 1e-2, |T| <= 0.2 N m, |F| <= 2 N), exact readings.
SPEC = mc.MonteCarloSpec(noise=None, max_steps=mc.MAX_STEPS["compiled"])  # the budget the study resolves
#: Noise of the sensor cases: the Monte Carlo's default 1-sigma values (R, v, attitude, rate).
SIGMA = np.r_[[1.0] * 3, [1e-3] * 3, [np.radians(0.05)] * 3, [1e-6] * 3]


@pytest.fixture(scope="module")
def lib():
    return S.library()


@pytest.fixture(scope="module")
def setup() -> Setup:
    return Setup.load(PAPER_CONFIG)


def _case(setup: Setup, i: int, law: str = "paper"):
    """Monte Carlo sample i (draw_sample, 2 % errors): the nominal controller, the dispersed plant and z0."""
    ctrl, z_nom = mc.nominal_controller(setup, SPEC.as_dict(), law)
    plant, z0 = mc.dispersed(setup.config, setup.model, z_nom, mc.draw_sample(SPEC.dispersion, SPEC.seed, i))
    return ctrl, plant, z0


def _vec(cfunc, n: int, *args) -> np.ndarray:
    out = (S.D * n)()
    cfunc(*args, out)
    return np.array(out[:])


# ------------------------------------------------------------------ generated pieces against the Python
def test_plant_jacobians_equal_the_analytic_python(lib, setup):
    """d(eq 9)/dz, d(eq 9)/du and the Hessian of H against Model.jacobian and Model.hamiltonian_hessian
    (both analytic: round-off only, 1e-13 of the largest scaled term, 1e-12 of the Hessian's largest entry)."""
    rng = np.random.default_rng(3)
    for _, plant, z0 in [_case(setup, i) for i in range(2)]:
        k = S.arr(L.model_constants(plant))
        sc = augmented_scale(setup.controller("none"))[:18]
        for _ in range(5):
            z = z0 + rng.normal(scale=0.02, size=18) * sc
            u = rng.normal(size=6)
            A, G = plant.jacobian(z)
            Ac = _vec(lib.ah_rhs_jacobian, 324, k, S.arr(z), S.arr(u)).reshape(18, 18)
            Gc = _vec(lib.ah_rhs_input_jacobian, 108, k, S.arr(z), S.arr(u)).reshape(18, 6)
            # Model.jacobian forms B(z) Hess H: its round-off is that of the terms |B| |Hess H|
            terms = (np.abs(poisson_tensor(z)) @ np.abs(plant.hamiltonian_hessian(z))) * sc[None, :] / sc[:, None]
            assert np.max(np.abs((Ac - A) * sc[None, :] / sc[:, None])) <= 1e-13 * np.max(terms)
            assert np.array_equal(Gc, G)
            H = plant.hamiltonian_hessian(z)
            Hc = _vec(lib.ah_hamiltonian_hessian, 324, k, S.arr(z)).reshape(18, 18)
            Hs = H * sc[None, :] * sc[:, None]
            assert np.max(np.abs((Hc - H) * sc[None, :] * sc[:, None])) <= 1e-12 * np.max(np.abs(Hs))


@pytest.mark.parametrize("law", ["none", "damping"])
def test_control_jacobians_equal_the_analytic_python(lib, setup, law):
    """du/ds of shaping (eqs 41-42) and of the damping law against the closed forms of
    analysis.linear.controller_jacobian (exact for any state), limits off."""
    ctrl, plant, z0 = _case(setup, 0, law)
    ctrl = replace(ctrl, max_torque=np.inf, max_force=np.inf)
    k, g = S.arr(L.model_constants(ctrl.model)), L.controller_struct(ctrl).g
    sc = augmented_scale(ctrl)[:18]
    fn = getattr(lib, f"ah_control_{law}_jacobian")
    for z in (z0, ctrl.equilibrium.z_e + 0.01 * sc):
        out = _vec(fn, 114, k, g, S.D(0.0), S.arr(z))
        assert np.allclose(out[:6], ctrl.control(0.0, z), rtol=1e-12, atol=1e-12 * np.max(np.abs(out[:6])))
        K = controller_jacobian(ctrl, z)
        Kc = out[6:].reshape(6, 18)
        assert np.max(np.abs((Kc - K) * sc[None, :])) <= 1e-12 * np.max(np.abs(K * sc[None, :]))


def test_sensed_state_jacobian_is_the_sensors_linear_map(lib, setup):
    """ds/dz of the generated reading (core.sensing.sensed_components, affine in z) against its
    differences, which are exact for an affine map up to round-off."""
    ctrl, plant, z0 = _case(setup, 1)
    loop = S.Loop(lib, plant, ctrl, sensed=True, sigma=SIGMA)
    loop.set_noise(np.random.default_rng(5).standard_normal(N_NOISE))
    d, noise = loop.data, np.array(SIGMA) * loop.normals
    Jc = _vec(lib.ah_sensed_state_jacobian, 324, S.arr(z0), S.arr(d), S.arr(loop.normals), S.arr(SIGMA)).reshape(18, 18)
    read = lambda z: np.array(sensed_components(z.tolist(), d[0:3], d[3], d[4:7], d[7], noise.tolist()))  # noqa: E731
    Jfd = np.column_stack([read(z0 + e) - read(z0) for e in np.eye(18)])
    assert np.allclose(Jc, Jfd, rtol=0.0, atol=1e-9)
    assert np.allclose(np.diag(Jc)[[0, 1, 2, 15, 16, 17]], np.r_[d[0:3], [d[3]] * 3], rtol=1e-15)


def test_effort_derivative_at_zero_is_zero(lib):
    """d|T|/du and d|F|/du are 0 at u = 0 (the subgradient chosen at the kink), finite, and u/|u| elsewhere."""
    out = _vec(lib.ah_effort_jacobian, 14, S.arr(np.zeros(6)))
    assert np.array_equal(out, np.zeros(14))
    u = np.array([3.0, 4.0, 0.0, 0.0, 0.0, -2.0])
    out = _vec(lib.ah_effort_jacobian, 14, S.arr(u))
    assert np.allclose(out[2:].reshape(2, 6), [[0.6, 0.8, 0, 0, 0, 0], [0, 0, 0, 0, 0, -1.0]], rtol=1e-15)


# ------------------------------------------------------------------ the composed closed-loop Jacobian
def _differences(fun, t: float, y: np.ndarray, scale: np.ndarray, step: float = 1e-5) -> np.ndarray:
    """Central differences with Richardson extrapolation (error O(step^4)) at relative steps of the scales."""
    def central(d):
        return np.column_stack([(fun(t, y + d * e) - fun(t, y - d * e)) / (2 * d * e[j])
                                for j, e in enumerate(np.diag(scale))])
    return (4.0 * central(step / 2) - central(step)) / 3.0


def _limits(ctrl: HoveringController, z: np.ndarray, t: float, x, kind: str) -> HoveringController:
    """The controller with no limits, limits that do not bind (twice |T|, |F|) or that do (half)."""
    if kind == "off":
        return replace(ctrl, max_torque=np.inf, max_force=np.inf)
    raw = np.array(ctrl.unsaturated_control_components(t, z.tolist(), xc=x))
    f = 2.0 if kind == "inactive" else 0.5
    return replace(ctrl, max_torque=f * np.linalg.norm(raw[:3]), max_force=f * np.linalg.norm(raw[3:]))


@pytest.mark.parametrize("sensed", [False, True], ids=["exact", "sensors"])
@pytest.mark.parametrize("limits", ["off", "inactive", "active"])
@pytest.mark.parametrize("law", ["none", "paper", "damping", "robust"])
def test_closed_loop_jacobian_equals_differences(lib, setup, law, limits, sensed):
    """ah_closed_loop_jacobian against differences of the generated closed loop, on the scaled
    state (y / augmented_scale).  Richardson-extrapolated central differences at steps 1e-5 of the
    scales have a truncation error ~1e-20 f^(5) and a round-off ~eps |f| / 1e-5 ~ 1e-11 of the
    scaled Jacobian's size: 1e-7 of its largest entry leaves room for both, and is far below the
    size of any term the chain rule could drop or misplace."""
    ctrl, plant, z0 = _case(setup, 2, law)
    t = 5e4
    z = z0 + 0.01 * augmented_scale(ctrl)[:18] * np.sin(np.arange(18.0))
    base = S.Loop(lib, plant, ctrl, sensed=sensed, sigma=SIGMA if sensed else None)
    if sensed:
        base.set_noise(np.random.default_rng(2).standard_normal(N_NOISE))
    x = ctrl.initial_state(base.measure(t, z)) * 1.01 if ctrl.n_states else None
    seen = base.measure(t, z)
    ctrl = _limits(ctrl, seen, t, x, limits)
    loop = S.Loop(lib, plant, ctrl, sensed=sensed, sigma=SIGMA if sensed else None)
    loop.set_noise(base.normals)
    y = np.r_[z, 10.0, 20.0, [] if x is None else x]
    u = ctrl.control(t, seen, x)
    raw = np.array(ctrl.unsaturated_control_components(t, seen.tolist(), xc=x))
    binding = np.linalg.norm(raw[:3]) > ctrl.max_torque and np.linalg.norm(raw[3:]) > ctrl.max_force
    assert binding == (limits == "active")
    # the engine's loop is the Python closed loop (to round-off)
    py = np.array(closed_loop_with_effort(plant, ctrl, loop.measure)(t, y))
    sc = augmented_scale(ctrl)
    assert np.max(np.abs(loop.fun(t, y) - py) / sc) <= 1e-12 * np.max(np.abs(py / sc))
    J = loop.jac(t, y)
    Jfd = _differences(loop.fun, t, y, sc)
    Js, Jfds = J * sc[None, :] / sc[:, None], Jfd * sc[None, :] / sc[:, None]
    assert np.max(np.abs(Js - Jfds)) <= 1e-7 * np.max(np.abs(Js)), np.unravel_index(np.argmax(np.abs(Js - Jfds)),
                                                                                   Js.shape)
    assert np.all(J[:, 18:20] == 0.0) and np.any(J[18:20, :18] != 0.0) == bool(np.any(u))


# ------------------------------------------------------------------ RODAS4 on test problems
def test_rosenbrock_has_order_four(lib):
    """y' = cos(t) y (non-autonomous: the df/dt terms count) with fixed steps (max_step = h, a
    tolerance that never rejects): the error at t = 2 falls by 2^4 per halving of h (from
    h = 2^-5 to 2^-7, 5.5e-9 to 2.2e-11; at about 4e-13 the difference quotient of df/dt,
    ~1e-8 relative, is the floor)."""
    ode = S.Ode(1, lambda t, y: [np.cos(t) * y[0]], lambda t, y: [[np.cos(t)]])
    errors = []
    for h in (2.0 ** -5, 2.0 ** -6, 2.0 ** -7):   # binary fractions: the steps add up to 2 exactly
        s = S.rosenbrock(lib, 1, 0.5, np.array([1e10]), max_step=h)
        s.h = h
        r = S.integrate_grid(lib, ode.ode, np.array([1.0]), np.array([0.0, 2.0]), s)
        assert r["status"] == "ok" and r["nreject"] == 0 and r["naccept"] == round(2.0 / h)
        errors.append(abs(r["Y"][-1, 0] - np.exp(np.sin(2.0))))
    orders = np.log2(np.array(errors[:-1]) / np.array(errors[1:]))
    assert np.all((orders > 3.8) & (orders < 4.2)), orders


def test_rosenbrock_quadrature_states_keep_their_invariant(lib):
    """A trailing state that feeds no other (a quadrature, as the effort integrals: J's last
    column is zero) is solved from the other stages, not through the LU: y' = cos(t) y with
    q' = cos(t) y has the linear invariant q - y = -1, which a Rosenbrock method keeps exactly;
    with fixed steps (as above) it holds to round-off (128 steps of a few ulps: 1e-13) and q
    has order four like y."""
    ode = S.Ode(2, lambda t, y: [np.cos(t) * y[0], np.cos(t) * y[0]],
                lambda t, y: [[np.cos(t), 0.0], [np.cos(t), 0.0]])
    errors = []
    for h in (2.0 ** -5, 2.0 ** -6):
        s = S.rosenbrock(lib, 2, 0.5, np.array([1e10, 1e10]), max_step=h)
        s.h = h
        r = S.integrate_grid(lib, ode.ode, np.array([1.0, 0.0]), np.array([0.0, 2.0]), s)
        assert r["status"] == "ok" and r["nreject"] == 0
        y, q = r["Y"][-1]
        assert abs(q - (y - 1.0)) <= 1e-13
        errors.append(abs(q - (np.exp(np.sin(2.0)) - 1.0)))
    assert 3.8 < np.log2(errors[0] / errors[1]) < 4.2, errors


def test_rosenbrock_solves_van_der_pol_as_radau(lib):
    """Van der Pol, mu = 1e3 (stiffness ~3e6 on the slow branch: an explicit method would need
    ~1e6 steps), rtol = atol = 1e-6: within 3e-6 of Radau at 1e-10 (the global error of a
    tolerance-controlled run through two relaxation jumps: measured 2e-7) in < 2000 steps."""
    f, j = S.van_der_pol()
    ref = solve_ivp(f, (0.0, 2.0), [2.0, -0.66], method="Radau", rtol=1e-10, atol=1e-10, jac=j)
    s, ode = S.rosenbrock(lib, 2, 1e-6, np.full(2, 1e-6)), S.Ode(2, f, j)
    r = S.integrate_grid(lib, ode.ode, np.array([2.0, -0.66]), np.array([0.0, 1.0, 2.0]), s)
    assert r["status"] == "ok"
    assert np.max(np.abs(r["Y"][-1] - ref.y[:, -1])) <= 3e-6
    assert r["naccept"] < 2000


def test_rosenbrock_solves_robertson_as_radau(lib):
    """Robertson's kinetics to t = 1e5 (rates 0.04, 3e7, 1e4): y2 ~ 1e-5 with atol 1e-10 on it,
    rtol 1e-6: every component within 1e-5 relative (and y2 within 1e-10 absolute) of Radau at 1e-11,
    the sum conserved to 1e-9 (the method is exact on linear invariants)."""
    f = lambda t, y: [-0.04 * y[0] + 1e4 * y[1] * y[2], 0.04 * y[0] - 1e4 * y[1] * y[2] - 3e7 * y[1] ** 2,  # noqa: E731
                      3e7 * y[1] ** 2]
    j = lambda t, y: [[-0.04, 1e4 * y[2], 1e4 * y[1]], [0.04, -1e4 * y[2] - 6e7 * y[1], -1e4 * y[1]],  # noqa: E731
                      [0.0, 6e7 * y[1], 0.0]]
    t_out = np.array([0.0, 1e-2, 1.0, 1e2, 1e4, 1e5])
    ref = solve_ivp(f, (0.0, 1e5), [1.0, 0.0, 0.0], method="Radau", rtol=1e-11, atol=[1e-14, 1e-18, 1e-14], jac=j,
                    t_eval=t_out)
    s, ode = S.rosenbrock(lib, 3, 1e-6, np.array([1e-8, 1e-12, 1e-8])), S.Ode(3, f, j)
    r = S.integrate_grid(lib, ode.ode, np.array([1.0, 0.0, 0.0]), t_out, s)
    assert r["status"] == "ok"
    Y, R = r["Y"][1:], ref.y.T[1:]
    assert np.all(np.abs(Y - R) <= 1e-5 * np.abs(R) + np.array([1e-12, 1e-10, 1e-12]))
    assert np.max(np.abs(r["Y"].sum(axis=1) - 1.0)) <= 1e-9


def test_rosenbrock_budgets_and_messages(lib):
    """The step budget, a step-size collapse, a non-finite derivative and bad settings: each a
    status, a message naming it, and the last accepted point kept."""
    msg = S.check_budgets_and_messages(lib, "rosenbrock")
    s = S.Rosenbrock()
    assert lib.ah_rosenbrock_init(ctypes.byref(s), 2, S.D(0.0), S.arr([1e-6, 1e-6], S.ODE_MAX), S.D(np.inf), S.D(0.0),
                                  msg, 512) == -1
    assert msg.value.decode() == "rtol: must be > 0 and < 1, got 0"
    assert lib.ah_rosenbrock_init(ctypes.byref(s), 2, S.D(1e-6), S.arr([1e-6, -1.0], S.ODE_MAX), S.D(np.inf),
                                  S.D(0.0), msg, 512) == -1
    assert msg.value.decode() == "atol[1]: must be finite and > 0, got -1"


def test_rosenbrock_lands_exactly_and_keeps_its_step(lib):
    """Output times are hit exactly and the step clipped to land there does not shrink the next one:
    one call over [0, 2] and many over a fine grid reach the same state to the tolerance.  Every
    call evaluates f within its own interval only (an input held over it stays held)."""
    f0, j = S.van_der_pol()
    seen: list[float] = []
    f = lambda t, y: (seen.append(t), f0(t, y))[1]  # noqa: E731
    ode = S.Ode(2, f, j)
    one = S.integrate_grid(lib, ode.ode, np.array([2.0, -0.66]), np.array([0.0, 2.0]),
                           S.rosenbrock(lib, 2, 1e-6, np.full(2, 1e-6)))
    fine = S.integrate_grid(lib, ode.ode, np.array([2.0, -0.66]), np.linspace(0.0, 2.0, 201),
                            S.rosenbrock(lib, 2, 1e-6, np.full(2, 1e-6)))
    assert fine["t"] == 2.0
    grid = np.array([0.0, 1e-7, 2e-7, 0.5, 2.0])   # two intervals shorter than the df/dt quotient's step
    for a, b in zip(grid[:-1], grid[1:]):
        seen.clear()
        S.integrate_grid(lib, ode.ode, np.array([2.0, -0.66]), np.array([a, b]),
                         S.rosenbrock(lib, 2, 1e-6, np.full(2, 1e-6)))
        assert a <= min(seen) and max(seen) <= b
    assert np.max(np.abs(fine["Y"][-1] - one["Y"][-1])) <= 3e-6
    assert fine["naccept"] < 1.5 * one["naccept"] + 200   # the 200 landings cost a step each, no more


# ------------------------------------------------------------------ the paper's law: a stiff stretch
def _run(loop: S.Loop, z0: np.ndarray, t_land: np.ndarray, method: str, rtol: float, **kw):
    """The engine's run of the loop's case from z0 at t_land[0] (the effort integrals from 0)."""
    sc = augmented_scale(loop.ctrl)
    kw.setdefault("min_step", 1e-12)
    return run_cases(loop.ctrl, [loop.plant], z0[None, :], Grid.of(t_land),
                     RunOptions(rtol=rtol, atol=rtol * sc, method=method, **kw), sensors=loop.sensors)


def _state_at(loop: S.Loop, z0: np.ndarray, t: float) -> np.ndarray:
    r = _run(loop, z0, np.array([0.0, t]), "rosenbrock", 1e-10)
    assert r.status(0) == "ok", r.message[0]
    return r.y_final[0]


@pytest.mark.parametrize("dispersed", [False, True], ids=["nominal", "dispersed"])
def test_paper_law_stiff_stretch_matches_lsoda(lib, setup, dispersed):
    """The paper's law in the Monte Carlo setting over [1.1e5, 1.2e5] s, where the dispersed case
    (sample 1: 2 % asteroid and spacecraft errors, the sensors' readings) turns stiff (the closed
    loop's spectral radius grows from 0.01 to 0.16 1/s, rho h ~ 500 for RODAS4's steps); the
    nominal case is not (its energy error vanishes: rho ~ 0.03 1/s).  RODAS4 at rtol 1e-10 on the
    compiled loop against scipy's LSODA at rtol 1e-10 on the Python closed loop (Model, the
    HoveringController, core.sensing): within 1e-5 of the state scales (measured 5e-7 dispersed;
    Radau and LSODA differ from each other by as much at this tolerance)."""
    ctrl, plant, z0 = _case(setup, 1)
    if not dispersed:
        plant, z0 = setup.model, mc.nominal_controller(setup, SPEC.as_dict(), "paper")[1]
    loop = S.Loop(lib, plant, ctrl, sensed=dispersed)
    ya = _state_at(loop, z0, 1.1e5)
    t_out = np.linspace(1.1e5, 1.2e5, 11)
    sc = augmented_scale(ctrl)
    r = _run(loop, ya[:18], t_out, "rosenbrock", 1e-10)
    assert r.status(0) == "ok" and r.method_time[0].tolist() == [0.0, 1e4]
    Y = r.Y[0] + np.r_[np.zeros(18), ya[18:20]]   # the effort integrals from ya's
    ref = solve_ivp(closed_loop_with_effort(plant, ctrl, loop.measure), (t_out[0], t_out[-1]), ya, method="LSODA",
                    t_eval=t_out, rtol=1e-10, atol=1e-10 * sc)
    assert ref.success
    assert np.max(np.abs(Y - ref.y.T) / sc) <= 1e-5
    rho = lib.ah_spectral_radius(S.arr(loop.jac(t_out[-1], Y[-1])), loop.n, S.arr(sc), None, S.POWER_ITERATIONS)
    assert (rho > 0.1) == dispersed


def test_spectral_radius_estimate(lib, setup):
    """ah_spectral_radius against numpy's eigenvalues of closed-loop Jacobians: a dominant complex
    pair (early, the orbit-attitude oscillation) and a dominant real one (late, the friction-like
    sticking), within 30 % (the rule compares it with thresholds a factor 3 apart)."""
    ctrl, plant, z0 = _case(setup, 1)
    loop = S.Loop(lib, plant, ctrl, sensed=True)
    sc = augmented_scale(ctrl)
    for t in (5e4, 1.8e5):
        y = _state_at(loop, z0, t)
        J = loop.jac(t, y)
        ev = np.linalg.eigvals(J)
        rho = lib.ah_spectral_radius(S.arr(J), loop.n, S.arr(sc), None, S.POWER_ITERATIONS)
        assert 0.7 <= rho / np.max(np.abs(ev)) <= 1.3, (t, rho, np.max(np.abs(ev)))
        dominant = ev[np.argmax(np.abs(ev))]
        assert (abs(dominant.imag) > 0.5 * abs(dominant)) == (t < 1e5)


# ------------------------------------------------------------------ the automatic choice
def _linear(lam: float) -> S.Ode:
    """y' = -lam y (n = 2): rho(J) = lam."""
    return S.Ode(2, lambda t, y: [-lam * y[0], -lam * y[1]], lambda t, y: [[-lam, 0.0], [0.0, -lam]])


def test_choice_rule(lib):
    """The rule of ah_stiff_choice.h on a linear ODE with rho = 1, step by step: 30 DOP853 steps with
    Hairer's h rho estimate above 6.1 switch the first time when the Jacobian confirms (h rho(J) >= 3
    at the proposed step), a non-stiff step resets the count only after 6 in a row, a count the
    Jacobian does not confirm doubles the count needed; RODAS4 checks every 5 steps, two checks in a
    row with h rho(J) < 0.5 * 6.1 / 0.35 = 8.7 hand back (a stretch whose steps were no
    longer than DOP853's doubles the count needed, one that paid sets it to 100); after that RODAS4
    must also pay at its last step (h rho >= 2 x that); after an input jump RODAS4 takes over again if
    it ran since the last one, and keeps the interval; a failure of DOP853 switches at once."""
    ode = _linear(1.0)
    y, J = S.arr([1.0, 1.0]), S.arr([[-1.0, 0.0], [0.0, -1.0]])
    c = S.StiffChoice()

    def explicit(hlamb, h_next):
        return lib.ah_stiff_choice_explicit_step(ctypes.byref(c), ctypes.byref(ode.ode), S.D(0.0), y, S.D(hlamb),
                                                 S.D(1.0), S.D(1.0), S.D(h_next), None)

    def stiff(h_next):
        return lib.ah_stiff_choice_stiff_step(ctypes.byref(c), J, S.D(1.0), S.D(1.0), S.D(h_next))

    lib.ah_stiff_choice_init(ctypes.byref(c), 2, S.arr([1.0, 1.0]), 0)
    assert c.method == 0 and c.needed == 30
    assert [explicit(7.0, 5.0) for _ in range(20)] == [0] * 20 and c.stiff == 20
    assert [explicit(1.0, 5.0) for _ in range(5)] == [0] * 5 and c.stiff == 20       # 5 non-stiff: kept
    assert [explicit(7.0, 5.0) for _ in range(10)] == [0] * 9 + [1]                  # 30: confirmed
    assert c.method == 1 and c.switches == 1 and abs(c.sigma - 5.0) < 1e-9
    assert [stiff(1.0) for _ in range(9)] == [0] * 9 and c.hits == 1                 # a check every 5
    assert stiff(1.0) == 1 and c.method == 0 and c.switches == 2 and c.stiff_h == 1.0
    assert c.needed == 60    # RODAS4's steps were no longer than DOP853's: the stretch did not pay
    # RODAS4's last step (1 s) times rho = 1 is below 2 x 8.7: it would not pay, the count doubles
    assert [explicit(7.0, 5.0) for _ in range(60)] == [0] * 60 and c.needed == 120 and c.stiff == 0
    assert [explicit(1.0, 5.0) for _ in range(6)] == [0] * 6 and c.stiff == 0         # 6 non-stiff: reset
    # an input jump: RODAS4 ran since the last one, so it takes over and keeps the interval
    assert lib.ah_stiff_choice_restart(ctypes.byref(c)) == 1 and c.method == 1 and c.switches == 3
    assert [stiff(1.0) for _ in range(20)] == [0] * 20
    assert lib.ah_stiff_choice_restart(ctypes.byref(c)) == 0 and c.method == 1 and c.held == 1
    lib.ah_stiff_choice_init(ctypes.byref(c), 2, S.arr([1.0, 1.0]), 0)
    assert [explicit(7.0, 1.0) for _ in range(90)] == [0] * 90 and c.needed == 120    # h rho(J) = 1 < 3: 30, 60
    assert lib.ah_stiff_choice_restart(ctypes.byref(c)) == 0 and c.method == 0        # RODAS4 never ran
    lib.ah_stiff_choice_force_stiff(ctypes.byref(c), S.D(1e-9))
    assert c.method == 1 and c.switches == 1                                          # a failure: at once
    lib.ah_stiff_choice_init(ctypes.byref(c), 2, S.arr([1.0, 1.0]), 0)
    assert [explicit(7.0, 5.0) for _ in range(30)] == [0] * 29 + [1]
    # RODAS4's steps of 10 s against DOP853's 1 s: the stretch paid, the next count is 100
    assert [lib.ah_stiff_choice_stiff_step(ctypes.byref(c), J, S.D(10.0), S.D(1.0), S.D(1.0))
            for _ in range(10)] == [0] * 9 + [1] and c.needed == 100


def _stiff_cases(setup: Setup, n: int = 6):
    """Monte Carlo samples 0..n-1 of the paper's law: plants, initial states, the sensors' settings."""
    ctrl, z_nom = mc.nominal_controller(setup, SPEC.as_dict(), "paper")
    cases = [mc.dispersed(setup.config, setup.model, z_nom, mc.draw_sample(SPEC.dispersion, SPEC.seed, i))
             for i in range(n)]
    plants, z0 = [p for p, _ in cases], np.array([z for _, z in cases])
    return ctrl, plants, z0, mc._sensing(SPEC.as_dict(), setup.model, plants, list(range(n)))


def test_auto_choice_on_a_stiff_monte_carlo_case(lib, setup):
    """Monte Carlo sample 1 of the paper's law over 2e5 s with the engine's automatic choice (rtol
    1e-9, the Monte Carlo's 6000-step budget per 500 s stretch): DOP853 integrates the first
    ~1.5e5 s, RODAS4 the stiff tail (one switch, recorded), with fewer than a fifth of the steps
    DOP853 alone needs (the same interval budget: it gives up, or takes > 5 times as many)."""
    ctrl, plant, z0 = _case(setup, 1)
    loop = S.Loop(lib, plant, ctrl, sensed=True)
    t_out = output_grid(SPEC.horizon_s, SPEC.output_step_s)
    auto = _run(loop, z0, t_out, "auto", 1e-9, min_step=1e-3, interval_steps=SPEC.max_steps)
    assert auto.status(0) == "ok" and auto.switches[0] == 1 and auto.methods_used(0) == "dop853/rosenbrock"
    first = auto.t_first_stiff[0]
    assert 1e5 < first < 1.9e5 and auto.method_time[0].tolist() == [first, SPEC.horizon_s - first]
    alone = _run(loop, z0, t_out, "dop853", 1e-9, min_step=1e-3, interval_steps=SPEC.max_steps)
    assert alone.methods_used(0) == "dop853" and alone.switches[0] == 0
    assert alone.status(0) == "budget" or auto.steps[0] < 0.2 * alone.steps[0]


def test_auto_on_the_stiff_monte_carlo_cases_matches_rodas4(lib, setup):
    """The six Monte Carlo samples of the paper's law (all stiff late in the run: DOP853 alone gives
    up on 5 of 6 with the Monte Carlo's budget), through run_closed_loop(engine="compiled") as the
    Monte Carlo runs them (rtol 1e-6, the 6000-step budget, stiff_fallback="LSODA" requested): every
    case finishes in C, DOP853 then RODAS4 (one switch each), and the LSODA fallback is not used.
    At rtol 1e-9 (where the choice may hand back and take over again: one case switches 5 times, the
    others once) the automatic choice is within 1e-2 of the state scales and 0.2 m in position of
    RODAS4 at rtol 1e-10 (measured with dense output: 1.0e-3, in the torque impulse, with OpenBLAS's
    Haswell kernels; before dense output 3.5e-4 with Haswell's and 1.4e-3 with Sandybridge's against
    RODAS4 at 1e-11).  The law's sticking amplifies step-sized differences (no tolerance
    proportionality there: auto at 1e-10 is no closer than at 1e-9), so the bound covers the kernels'
    spread; auto at 1e-7 differs by 2e-2 and 1.2-1.3 m, which the bounds catch; docs/stiff.md."""
    ctrl, plants, z0, sensing = _stiff_cases(setup)
    res = run_closed_loop(PlantBatch(plants), ctrl, z0, SPEC.horizon_s, SPEC.output_step_s, rtol=SPEC.rtol,
                          min_step=1e-3, stiff_fallback="LSODA", engine="compiled", threads=2, **sensing)
    assert res.status.tolist() == ["ok"] * 6 and res.method == ["dop853/rosenbrock"] * 6
    assert res.stats["fallback_cases"] == 0 and res.stats["stiff_cases"] == 6 and res.stats["method"] == "auto"
    assert np.all(res.stats["method_switches"] == 1)
    assert np.allclose(res.stats["dop853_s"] + res.stats["rosenbrock_s"], SPEC.horizon_s)
    assert np.array_equal(res.stats["first_stiff_s"], res.stats["dop853_s"])
    sc = augmented_scale(ctrl)
    grid = Grid.of(output_grid(SPEC.horizon_s, SPEC.output_step_s))
    runs = {m: run_cases(ctrl, plants, z0, grid, RunOptions(rtol=rtol, atol=rtol * sc, min_step=ms,
                                                            interval_steps=SPEC.max_steps, method=m),
                         sensors=sensing["sensor"], threads=2)
            for m, rtol, ms in (("auto", 1e-9, 1e-3), ("rosenbrock", 1e-10, 1e-12))}
    auto, ref = runs["auto"], runs["rosenbrock"]
    assert np.all(auto.code == 0) and np.all(ref.code == 0) and np.all(auto.switches >= 1)
    assert np.max(np.abs(auto.Y - ref.Y) / sc) <= 1e-2
    assert np.max(np.abs(auto.Y - ref.Y)[:, :, 12:15]) <= 0.2


def test_auto_hands_a_dop853_collapse_to_the_stiff_method(lib, setup):
    """A collapse of DOP853 under the automatic choice hands the stretch to the stiff method, which goes on
    from the point DOP853 reached; it does not end the run.  The problem: the paper's nominal full law
    (epsilon 1e-6) from its state at 1.9e4 s, just before its first sticking episode (rho(J) jumps to
    about 150 1/s: DOP853's stable step 6.1 / 150 = 0.04 s), with a smallest step of 0.05 s: DOP853 alone
    collapses at the episode after about 20 steps (before Hairer's test, 100 steps, could switch), RODAS4
    alone copes.  Under ``auto`` the run ends at the horizon, RODAS4 from DOP853's point on, and agrees
    with RODAS4 at rtol 1e-10 (no smallest step) within 1e-4 of the state scales over the 2000 s: the
    tolerance 1e-8, amplified by the law's sticking (measured: 1e-5).  Before the fix RODAS4 started from
    DOP853's collapsed step, below the smallest step, and the run stopped at DOP853's point with a
    collapse of the stiff method that had not taken a step.  (Radau needs 0.012 s at the episode's onset,
    from DOP853's point as from a cold start: the sticking transient, time scale 1 / rho, must be resolved
    by any method, so ``auto-radau`` stops there with Radau's own collapse at this smallest step.)"""
    ctrl = setup.controller("paper")
    sc = augmented_scale(ctrl)
    t0, t1 = 1.9e4, 2.1e4
    pre = run_cases(ctrl, [setup.model], setup.z0[None], Grid.of(np.array([0.0, t0])),
                    RunOptions(rtol=1e-10, atol=1e-10 * sc, method="dop853"))
    z0 = pre.Y[:, -1, :18]
    grid = Grid.of(np.linspace(t0, t1, 21))

    def run(m: str, rtol: float = 1e-8, min_step: float = 0.05):
        return run_cases(ctrl, [setup.model], z0, grid, RunOptions(rtol=rtol, atol=rtol * sc, min_step=min_step,
                                                                    method=m))

    alone = run("dop853")
    assert alone.status(0) == "collapse" and t0 < alone.t_reached[0] < t1
    assert alone.message[0].startswith("DOP853: step size collapsed")   # the message names the method
    auto = run("auto")
    assert auto.status(0) == "ok", auto.message[0]
    assert auto.methods_used(0) == "dop853/rosenbrock" and auto.switches[0] >= 1
    assert auto.t_first_stiff[0] == alone.t_reached[0]   # RODAS4 went on from DOP853's point
    assert run("rosenbrock").status(0) == "ok"
    ref = run("rosenbrock", rtol=1e-10, min_step=0.0)
    assert np.max(np.abs(auto.Y - ref.Y) / sc) <= 1e-4
