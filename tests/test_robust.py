"""The robust law (issue 18): its observers' identities, its nominal behaviour, its states.

Pointwise identities on random states (no simulation) check the three claims the
design rests on (docs/control_laws.md section 6):

* the measured yaw phi = theta . gamma_e about the spin axis has the rate s . w_rel
  exactly, so the omega_T observer's error obeys e' = -(s . gamma) e_omega - l1 e;
* the disturbance estimate obeys d_hat' = L (d - d_hat), d being what the nominal
  model misses of the true plant's Pi' and P' (a wrong asteroid, a wrong spacecraft);
* with exact estimates (omega_hat = omega_T, d_hat = 0) the law is the damping law
  with the robust gains: the nominal closed loop is the damping law's.

Then short closed-loop runs: the nominal convergence against the damping law (the
issue's acceptance test), the sampled component's exact rollback.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from asteroid_hover.core.components import ControllerComponent
from asteroid_hover.core.controllers import ROBUST_STATE_NAMES, HoveringController
from asteroid_hover.core.dynamics import Model
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.core.gravity.harmonics import Harmonics
from asteroid_hover.core.gravity.mutual import FieldModel
from asteroid_hover.core.params import Spacecraft
from asteroid_hover.core.setup import Setup
from asteroid_hover.sim.simulate import simulate_continuous
from asteroid_hover.core.scenarios import get_scenario


@pytest.fixture(scope="module")
def robust(cfg, model, eq) -> HoveringController:
    return HoveringController(model, eq, cfg.shaping, replace(cfg.dissipation, law="robust"))


def _states(eq, n: int, seed: int = 7) -> np.ndarray:
    """States on the Casimir manifold near z_e (rotations ~10 deg, |dR| ~ 30 m)."""
    rng = np.random.default_rng(seed)
    Z = np.empty((n, 18))
    for k in range(n):
        rot = Rotation.from_rotvec(rng.normal(scale=0.15, size=3))
        z = eq.z_e.copy()
        for blk in (slice(3, 6), slice(6, 9), slice(9, 12)):
            z[blk] = rot.apply(eq.z_e[blk])
        z[12:15] += rng.normal(scale=30.0, size=3)
        z[0:3] = eq.z_e[0:3] * (1 + rng.normal(scale=0.05, size=3)) + rng.normal(scale=5.0, size=3)
        z[15:18] = eq.z_e[15:18] * (1 + rng.normal(scale=0.05, size=3)) + rng.normal(scale=2.0, size=3)
        Z[k] = z
    return Z


def _random_internal(robust: HoveringController, Z: np.ndarray, seed: int = 3) -> np.ndarray:
    rng = np.random.default_rng(seed)
    X = robust.initial_state(Z)
    X[:, 0] += rng.normal(scale=0.05, size=len(Z))
    X[:, 1] *= 1 + rng.normal(scale=0.02, size=len(Z))
    X[:, 2:] += rng.normal(scale=1e-2, size=(len(Z), 6))
    return X


def test_law_code_and_states(robust):
    assert robust.n_states == len(ROBUST_STATE_NAMES) == 8
    assert robust.state_scale.shape == (8,)
    with pytest.raises(ValueError, match="internal states"):
        robust.control(0.0, robust.equilibrium.z_e)


def test_zero_at_the_equilibrium(robust, eq):
    x = robust.initial_state(eq.z_e)
    assert np.all(robust.control(0.0, eq.z_e, x) == 0.0)
    # the state derivative vanishes up to the equilibrium's round-off (eq 9 at z_e ~ 1e-17)
    assert np.max(np.abs(robust.state_derivative(0.0, eq.z_e, x))) < 1e-18


def test_exact_estimates_give_the_damping_law(cfg, model, eq, robust):
    d = robust.dissipation
    damping = HoveringController(model, eq, cfg.shaping, replace(d, law="damping", damping_w=d.robust_damping_w,
                                                                 damping_v=d.robust_damping_v))
    Z = _states(eq, 30)
    X = robust.initial_state(Z)  # omega_hat = omega_T, d_hat = 0
    # same arithmetic up to the order of the sums: round-off of |u| ~ 10 N m
    np.testing.assert_allclose(robust.control(0.0, Z, X), damping.control(0.0, Z), rtol=0, atol=1e-12)


@pytest.mark.parametrize("rate_error", [0.02, -0.05])
def test_estimates_hold_the_pose_they_believe_in(robust, model, eq, rate_error):
    """At z_e spinning at omega_hat (w_hat = v_hat = 0), with disturbance estimates d_hat, the law's
    torque and force make eq 9's Pi and P rates plus d_hat those of z_e itself (round-off): the
    feedforward holds the believed pose and -d_hat cancels the believed disturbance (docs/control_laws.md 6)."""
    omega_hat = model.omega * (1 + rate_error)
    z = _spinning_at(model, eq, omega_hat)
    assert np.all(model.relative_angular_velocity(z) - (omega_hat - model.omega) * eq.z_e[9:12] == 0.0)  # w_hat = 0
    _check_holds_the_pose(robust, model, eq, z, omega_hat)


def _spinning_at(model: Model, eq, omega_hat: float) -> np.ndarray:
    """z_e turning at omega_hat: Pi = I omega_hat gamma_e, P = m omega_hat gamma_e x R_e."""
    g_e, R_e = eq.z_e[9:12], eq.z_e[12:15]
    z = eq.z_e.copy()
    z[0:3] = omega_hat * model.inertia * g_e
    z[15:18] = omega_hat * model.m * np.cross(g_e, R_e)
    return z


def _check_holds_the_pose(robust: HoveringController, model: Model, eq, z: np.ndarray, omega_hat: float) -> None:
    """At z (z_e spinning at omega_hat) with d_hat, eq 9's Pi and P rates under the law plus d_hat are z_e's."""
    d, m = robust.dissipation, model
    d_T, d_F = np.array([3e-3, -2e-3, 1e-3]), np.array([-4e-4, 5e-4, 2e-4])
    x = robust.initial_state(z)
    x[1] = omega_hat
    x[2:5] = d_T - d.dob_torque * z[0:3]  # d_hat = p + L * (Pi or P)
    x[5:8] = d_F - d.dob_force * z[15:18]
    u = robust.control(0.0, z, x)
    rates = m.vector_field(z, u)
    rest = m.vector_field(eq.z_e)
    scale = np.max(np.abs(m.vector_field(z))) + np.max(np.abs(u))
    np.testing.assert_allclose(rates[0:3] + d_T, rest[0:3], rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(rates[15:18] + d_F, rest[15:18], rtol=0, atol=1e-13 * scale)
    assert np.max(np.abs(m.vector_field(z)[[0, 1, 2, 15, 16, 17]])) > 1e3 * 1e-13 * scale  # the feedforward acts


def test_yaw_rate_is_s_dot_w_rel(robust, model, eq):
    """phi(z(t)) differentiated along eq 9 equals s . w_rel (central difference, dt = 1e-3 s)."""
    _check_yaw_rate(robust, model, eq)


def _check_yaw_rate(robust: HoveringController, model: Model, eq) -> None:
    """phi' = s . w_rel on states around z_e, phi' by a central difference along eq 9."""
    Z = _states(eq, 20)
    dt = 1e-3
    for z in Z:
        zdot = model.vector_field(z)
        phi = lambda z: robust._attitude_terms(z.tolist())[1]  # noqa: E731
        rate = (phi(z + dt * zdot) - phi(z - dt * zdot)) / (2 * dt)
        s = np.array(robust._attitude_terms(z.tolist())[2])
        w_rel = model.relative_angular_velocity(z)
        # central difference error ~ dt^2 |phi'''| ~ 1e-6 * 1e-9: far below |s . w| ~ 1e-4
        assert rate == pytest.approx(float(s @ w_rel), rel=1e-7, abs=1e-13)


# ------------------------------------------------------------------ a target off the principal axes
@pytest.fixture(scope="module")
def tilted(cfg):
    """The robust law about the equilibrium of a field without symmetry (continued from degree 2, as in a
    truth environment): gamma_e is 16.5 deg off the spin axis, and the hover force has three components."""
    rng = np.random.default_rng(3)
    C, S = np.tril(rng.normal(size=(5, 5))) * 0.03, np.tril(rng.normal(size=(5, 5))) * 0.03
    C[0, 0], C[1], S[1], S[:, 0] = 1.0, 0.0, 0.0, 0.0  # no degree 1: the centre of mass at the origin
    C[2, 0], C[2, 2] = -0.2, 0.2
    model = FieldModel(cfg.asteroid, cfg.spacecraft, field=Harmonics(94.0, 500.0, C, S))
    eq = find_equilibrium(cfg, model)
    P_e = np.abs(eq.z_e[15:18])
    assert np.min(np.abs(eq.z_e[9:12])) > 1e-3 and np.min(P_e) > 1e-3 * np.max(P_e)
    return HoveringController(model, eq, cfg.shaping, replace(cfg.dissipation, law="robust")), model, eq


def test_attitude_error_is_the_rotation_from_the_target(robust, eq, tilted):
    """The triad turned by the angle a about the unit axis n from the target's: theta = -sin(a) n
    (sum_b R b_e x b_e = -2 sin(a) n, Rodrigues), phi = theta . gamma_e; both 0 at the target itself."""
    rng = np.random.default_rng(5)
    for ctrl, target in ((robust, eq.z_e), (tilted[0], tilted[2].z_e)):
        theta, phi, _ = ctrl._attitude_terms(target.tolist())
        assert theta == [0.0, 0.0, 0.0] and phi == 0.0
        for a in (0.3, -1.2, 2.5):
            n = rng.normal(size=3)
            n /= np.linalg.norm(n)
            z = target.copy()
            for blk in (slice(3, 6), slice(6, 9), slice(9, 12)):
                z[blk] = Rotation.from_rotvec(a * n).apply(target[blk])
            theta, phi, _ = ctrl._attitude_terms(z.tolist())
            # three cross products of unit vectors, each component to a few eps: 1e-14 is ~45 eps
            np.testing.assert_allclose(theta, -np.sin(a) * n, rtol=0, atol=1e-14)
            assert phi == pytest.approx(-np.sin(a) * float(n @ target[9:12]), rel=0, abs=1e-14)


def test_yaw_rate_is_s_dot_w_rel_about_a_tilted_target(tilted):
    _check_yaw_rate(*tilted)


@pytest.mark.parametrize("rate_error", [0.02, -0.05])
def test_estimates_hold_a_tilted_pose(tilted, rate_error):
    """As at the classical equilibrium; here the torque feedforward is not zero (Pi x I^-1 Pi with gamma_e
    off the principal axes) and the hover force has three components."""
    robust, model, eq = tilted
    omega_hat = model.omega * (1 + rate_error)
    _check_holds_the_pose(robust, model, eq, _spinning_at(model, eq, omega_hat), omega_hat)


def test_observer_error_dynamics(robust, model, eq):
    """e_phi' = -(s . gamma) e_omega - l1 e_phi for the plant's true omega_T."""
    d = robust.dissipation
    Z = _states(eq, 20)
    X = _random_internal(robust, Z)
    for z, x in zip(Z, X):
        _, phi, s = robust._attitude_terms(z.tolist())
        phi_dot = float(np.array(s) @ model.relative_angular_velocity(z))
        e, e_om = phi - x[0], model.omega - x[1]
        e_dot = phi_dot - robust.state_derivative(0.0, z, x)[0]
        expected = -float(np.array(s) @ z[9:12]) * e_om - d.observer_l1 * e
        assert e_dot == pytest.approx(expected, rel=1e-9, abs=1e-15)
        assert robust.state_derivative(0.0, z, x)[1] == pytest.approx(-d.observer_l2 * e, rel=1e-12)


@pytest.mark.parametrize("limits", [(np.inf, np.inf), (0.2, 0.02)], ids=["unlimited", "saturated"])
def test_disturbance_observer_tracks_the_model_error(cfg, robust, eq, limits):
    """d_hat' = L (d - d_hat), d = true (Pi', P') - nominal prediction, for a wrong asteroid and spacecraft;
    with the actuator limits binding too (no windup: the observers are driven by the applied control)."""
    free = robust
    robust = replace(robust, max_torque=limits[0], max_force=limits[1])
    d = robust.dissipation
    a, sc = cfg.asteroid, cfg.spacecraft
    true = Model(replace(a, mu=a.mu * 1.03, c20=a.c20 * 0.97, c22=a.c22 * 1.02, omega=a.omega * 1.02),
                 Spacecraft(mass=sc.mass * 1.02, inertia=tuple(np.array(sc.inertia) * [0.98, 1.01, 1.02])))
    Z = _states(eq, 20)
    X = _random_internal(robust, Z)
    if np.isfinite(limits[0]):  # the commanded torque and force exceed both limits in every state
        u_cmd = free.control(0.0, Z, X)
        assert np.all(np.linalg.norm(u_cmd[:, :3], axis=1) > limits[0])
        assert np.all(np.linalg.norm(u_cmd[:, 3:], axis=1) > limits[1])
    for z, x in zip(Z, X):
        u = robust.control(0.0, z, x)
        xdot = robust.state_derivative(0.0, z, x)  # with the law's own (saturated) control
        ydot = true.vector_field(z, u)  # the true plant's response to the same u
        nominal = robust.model.vector_field(z, u)
        for blk, L, rows in ((slice(2, 5), d.dob_torque, slice(0, 3)), (slice(5, 8), d.dob_force, slice(15, 18))):
            d_hat = x[blk] + L * z[rows]
            d_hat_dot = xdot[blk] + L * ydot[rows]
            dist = ydot[rows] - nominal[rows]
            np.testing.assert_allclose(d_hat_dot, L * (dist - d_hat), rtol=1e-8,
                                       atol=1e-12 * L * np.max(np.abs(z[rows])))


def test_batch_equals_loop(robust, eq):
    Z = _states(eq, 10)
    X = _random_internal(robust, Z)
    t = np.linspace(0, 1e4, 10)
    np.testing.assert_allclose(robust.control(t, Z, X), [robust.control(ti, z, x) for ti, z, x in zip(t, Z, X)],
                               rtol=1e-13, atol=1e-300)
    np.testing.assert_allclose(robust.state_derivative(t, Z, X),
                               [robust.state_derivative(ti, z, x) for ti, z, x in zip(t, Z, X)],
                               rtol=1e-13, atol=1e-300)
    np.testing.assert_array_equal(robust.initial_state(Z), [robust.initial_state(z) for z in Z])


def test_component_rollback_is_exact(robust, eq):
    """get_state/set_state restore inputs and observer states bit for bit (predictor-corrector's rollback)."""
    comp = ControllerComponent(robust)
    Z = _states(eq, 3)
    comp.set_inputs(Z[0])
    u0 = comp.read_outputs(0.0)
    comp.do_step(0.0, 10.0)
    saved = comp.get_state()
    comp.set_inputs(Z[1])
    comp.do_step(10.0, 10.0)
    after = (comp.read_outputs(20.0), comp.states.copy())
    comp.set_state(saved)
    comp.set_inputs(Z[1])
    comp.do_step(10.0, 10.0)
    assert np.array_equal(comp.read_outputs(20.0), after[0]) and np.array_equal(comp.states, after[1])
    assert not np.array_equal(u0, after[0])
    # a fresh component takes its states from its first measurement
    fresh = ControllerComponent(robust)
    fresh.set_inputs(Z[2])
    assert np.array_equal(fresh.states, robust.initial_state(Z[2]))


@pytest.fixture(scope="module")
def nominal_runs(cfg):
    """The paper's case (eq 67), no model error, no noise: robust against damping, 2e5 s continuous."""
    setup = Setup.from_config(cfg)
    out = {}
    for law in ("damping", "robust"):
        sc = get_scenario(cfg, "damping", t_end=2e5, output_step=20.0)
        out[law] = simulate_continuous(setup.controller(law), setup.z0, sc, rtol=1e-9)
    return out


def _settling(res, pos_m: float, att_deg: float) -> float:
    ok = (res.position_error <= pos_m) & (res.attitude_error_deg <= att_deg)
    bad = np.flatnonzero(~ok)
    return 0.0 if bad.size == 0 else float(res.t[bad[-1] + 1])


def test_nominal_convergence_at_least_as_fast_as_damping(nominal_runs):
    """Issue 18's acceptance test: as fast as the damping law, delta-v within 20 %."""
    damping, robust = nominal_runs["damping"], nominal_runs["robust"]
    assert damping.status == robust.status == "ok"
    for bounds in ((5.0, 1.0), (1.0, 0.1)):  # the Monte Carlo's bounds, and the docs' 1 m / 0.1 deg
        assert _settling(robust, *bounds) <= _settling(damping, *bounds)
    dv_r, dv_d = (r.summary()["delta_v_m_s"] for r in (robust, damping))
    assert abs(dv_r - dv_d) <= 0.2 * dv_d
    # the estimates stay exact: nothing to learn in the nominal case
    assert np.max(np.abs(robust.x[:, 1] / robust.controller.model.omega - 1)) < 1e-9
    assert robust.position_error[-1] < 1e-6 and robust.attitude_error_deg[-1] < 1e-6
