"""Hovering control laws (eqs 28-48, 66-72): structure, energy identities, edge cases.

The energy tests are pointwise identities on random states, not simulations:
with z_dot = B(z) grad H + G u, the rate of the modified energy is
dF_C/dt = grad F_C . z_dot, and

* potential shaping alone makes z_dot = B(z) grad F_C, so dF_C/dt = 0 by the
  skew symmetry of B (up to round-off);
* a dissipation term u_2 = [T_C2, F_C2] adds dF_C/dt = w . T_C2 + v . F_C2 with
  w = I^-1 Pi - omega gamma = dF_C/dPi and v = P/m - omega gamma x R = dF_C/dP,
  which every law must keep <= 0 (the first line of eq 70 has a sign typo).
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from asteroid_hover.core.controllers import HoveringController, make_controller
from asteroid_hover.core.dynamics import Model, casimir_gradients, poisson_tensor
from asteroid_hover.core.equilibrium import Equilibrium, find_equilibrium
from asteroid_hover.core.params import Config, Dissipation, ParameterError, Shaping
from asteroid_hover.core.scenarios import initial_state

N_STATES = 40


def _controller(cfg: Config, model: Model, eq: Equilibrium, **diss) -> HoveringController:
    law = diss.pop("law", "none")
    return HoveringController(model, eq, cfg.shaping, replace(cfg.dissipation, law=law, **diss))


@pytest.fixture(scope="module")
def states(eq: Equilibrium) -> np.ndarray:
    """Random states on the invariant manifold near z_e (rotation up to ~20 deg, |dR| ~ 50 m).

    The triad stays orthonormal (the Casimirs hold), so F_C - F_C(z_e) > 0 there.
    """
    rng = np.random.default_rng(20240611)
    Z = np.empty((N_STATES, 18))
    for n in range(N_STATES):
        rot = Rotation.from_rotvec(rng.normal(scale=0.2, size=3))
        z = eq.z_e.copy()
        for blk in (slice(3, 6), slice(6, 9), slice(9, 12)):
            z[blk] = rot.apply(eq.z_e[blk])
        z[12:15] += rng.normal(scale=30.0, size=3)
        z[0:3] = eq.z_e[0:3] * (1.0 + rng.normal(scale=0.05, size=3)) + rng.normal(scale=5.0, size=3)
        z[15:18] = eq.z_e[15:18] * (1.0 + rng.normal(scale=0.05, size=3)) + rng.normal(scale=2.0, size=3)
        Z[n] = z
    return Z


def _grad_delta_v(ctrl: HoveringController, z: np.ndarray) -> np.ndarray:
    """grad Delta V (eq 39) as an 18-vector: zero in the Pi and P slots."""
    g = np.zeros(18)
    g[3:15] = ctrl.shaping.W @ (z[3:15] - ctrl.equilibrium.z_e[3:15])
    return g


def _grad_F_C(ctrl: HoveringController, z: np.ndarray) -> np.ndarray:
    """grad F_C = grad H - sum mu_i grad C_i + grad Delta V (eq 36)."""
    return (ctrl.model.hamiltonian_gradient(z) - casimir_gradients(z) @ ctrl.equilibrium.multipliers
            + _grad_delta_v(ctrl, z))


def _energy_rate(ctrl: HoveringController, t: float, z: np.ndarray) -> tuple[float, float]:
    """dF_C/dt = grad F_C . z_dot of the closed loop, and the round-off scale of that dot product."""
    g = _grad_F_C(ctrl, z)
    zdot = ctrl.model.vector_field(z, ctrl.control(t, z))
    return float(g @ zdot), float(np.abs(g) @ np.abs(zdot))


# ------------------------------------------------------------------ potential shaping
def _random_symmetric_shaping(seed: int) -> Shaping:
    rng = np.random.default_rng(seed)
    A = rng.normal(size=(12, 12)) * 1e-3
    return Shaping(A + A.T)


@pytest.mark.parametrize("which", ["paper", "general"])
def test_shaping_is_B_times_grad_delta_v(cfg, model, eq, states, which):
    """[T_C1, F_C1] are the Pi and P rows of B(z) grad Delta V (eqs 41-42); the other rows vanish."""
    shaping = cfg.shaping if which == "paper" else _random_symmetric_shaping(7)
    ctrl = HoveringController(model, eq, shaping)
    for z in states:
        u = ctrl.shaping_control(z)
        BgV = poisson_tensor(z) @ _grad_delta_v(ctrl, z)
        scale = np.abs(poisson_tensor(z)) @ np.abs(_grad_delta_v(ctrl, z)) + 1e-300
        np.testing.assert_allclose(u[:3], BgV[0:3], rtol=0, atol=1e-13 * scale[0:3].max())
        np.testing.assert_allclose(u[3:], BgV[15:18], rtol=0, atol=1e-13 * scale[15:18].max())
        # The shaping acts only through the actuators: the kinematic rows of B grad Delta V are zero.
        assert np.all(BgV[3:15] == 0.0)


def test_shaping_closed_loop_is_hamiltonian_in_F_C(cfg, model, eq, states):
    """z_dot = B(z) grad(H + Delta V): the closed loop keeps the Poisson structure (eq 36)."""
    ctrl = HoveringController(model, eq, cfg.shaping)
    for z in states:
        zdot = model.vector_field(z, ctrl.shaping_control(z))
        grad = model.hamiltonian_gradient(z) + _grad_delta_v(ctrl, z)
        expected = poisson_tensor(z) @ grad
        scale = np.abs(poisson_tensor(z)) @ np.abs(grad)
        np.testing.assert_allclose(zdot, expected, rtol=0, atol=1e-12 * scale.max())


def test_shaping_vanishes_at_equilibrium(cfg, model, eq):
    ctrl = HoveringController(model, eq, cfg.shaping)
    assert np.all(ctrl.shaping_control(eq.z_e) == 0.0)
    assert ctrl.energy_error(eq.z_e) == 0.0
    assert ctrl.artificial_potential(eq.z_e) == 0.0


def test_modified_energy_gradient(cfg, model, eq, states):
    """The F_C the controller monitors has the gradient used by the identities below."""
    ctrl = HoveringController(model, eq, cfg.shaping)
    z = states[0]
    g = _grad_F_C(ctrl, z)
    num = np.empty(18)
    for k in range(18):
        d = np.zeros(18)
        d[k] = 1e-6 * (1e3 if k >= 12 else 1.0) * (1e2 if k < 3 else 1.0)
        num[k] = (ctrl.modified_energy(z + d) - ctrl.modified_energy(z - d)) / (2 * d[k])
    np.testing.assert_allclose(num, g, rtol=1e-5, atol=1e-6 * np.abs(g).max())


@pytest.mark.parametrize("which", ["paper", "general"])
def test_shaping_conserves_F_C_pointwise(cfg, model, eq, states, which):
    """dF_C/dt = grad F_C . z_dot = 0 with potential shaping: an identity, to round-off."""
    shaping = cfg.shaping if which == "paper" else _random_symmetric_shaping(11)
    ctrl = HoveringController(model, eq, shaping)
    for z in states:
        rate, scale = _energy_rate(ctrl, 0.0, z)
        assert abs(rate) <= 1e-13 * scale, (rate, scale)


def test_states_have_positive_energy_error(cfg, model, eq, states):
    """Near the shaped, stable z_e on the manifold F_C - F_C(z_e) > 0 (the paper law needs it)."""
    ctrl = HoveringController(model, eq, cfg.shaping)
    assert np.all(ctrl.energy_error(states) > 0.0)


# ------------------------------------------------------------------ dissipation
LAWS = [
    pytest.param({"law": "paper"}, id="paper-regularised"),
    pytest.param({"law": "paper", "epsilon": 1e-2}, id="paper-regularised-wide"),
    pytest.param({"law": "paper", "epsilon": 0.0}, id="paper-exact"),
    pytest.param({"law": "damping"}, id="damping"),
    pytest.param({"law": "damping", "damping_w": (1e3, 5.0, 0.0), "damping_v": (0.0, 3.0, 100.0)},
                 id="damping-semidefinite"),
]


@pytest.mark.parametrize("diss", LAWS)
@pytest.mark.parametrize("t", [0.0, 1.5e4, 2e5])
def test_dissipation_rate_is_non_positive(cfg, model, eq, states, diss, t):
    """dF_C/dt = w . T_C2 + v . F_C2 <= 0 pointwise (eq 70, second line) for every law."""
    ctrl = _controller(cfg, model, eq, **dict(diss))
    for z in states:
        rate, scale = _energy_rate(ctrl, t, z)
        u2 = ctrl.dissipation_control(t, z)
        w, v = model.relative_angular_velocity(z), model.relative_velocity(z)
        power = float(w @ u2[:3] + v @ u2[3:])
        assert abs(rate - power) <= 1e-12 * scale
        assert power <= 0.0
        assert rate <= 1e-13 * scale


@pytest.mark.parametrize("epsilon", [0.0, 1e-6, 1e-2])
def test_paper_rate_formula(cfg, model, eq, states, epsilon):
    """eta13 (F_C - F_C(z_e)) (|w|^2/sqrt(|w|^2 + e_w^2) + |v|^2/sqrt(|v|^2 + e_v^2)); eq 70 for e = 0."""
    ctrl = _controller(cfg, model, eq, law="paper", epsilon=epsilon)
    t = 3e4
    e_w, e_v = epsilon * model.omega, epsilon * model.omega * eq.R_e
    for z in states:
        u2 = ctrl.dissipation_control(t, z)
        w, v = model.relative_angular_velocity(z), model.relative_velocity(z)
        nw, nv = np.linalg.norm(w), np.linalg.norm(v)
        expected = ctrl.eta13(t) * ctrl.energy_error(z) * (nw**2 / np.hypot(nw, e_w) + nv**2 / np.hypot(nv, e_v))
        assert float(w @ u2[:3] + v @ u2[3:]) == pytest.approx(expected, rel=1e-12)
        # magnitude |eta13| (F_C - F_C(z_e)) |w| / sqrt(|w|^2 + e^2), along -w
        gain = abs(ctrl.eta13(t) * ctrl.energy_error(z))
        assert np.linalg.norm(u2[:3]) == pytest.approx(gain * nw / np.hypot(nw, e_w), rel=1e-12)
        assert np.linalg.norm(u2[3:]) == pytest.approx(gain * nv / np.hypot(nv, e_v), rel=1e-12)
        np.testing.assert_allclose(np.cross(u2[:3], w), 0.0, atol=1e-12 * gain * nw)
        assert u2[:3] @ w < 0.0 and u2[3:] @ v < 0.0


def test_damping_law_is_linear_damping(cfg, model, eq, states):
    """T = -D_w w, F = -D_v v on the rates relative to the rotating asteroid (docs/parameters.md):
    w = I^-1 Pi - omega_T gamma, v = P/m - omega_T gamma x R, typed here from that definition; and
    it dissipates F_C at the rate -(w' D_w w + v' D_v v) (LaSalle's function, eq 70's analogue)."""
    Dw, Dv = (3.0, 50.0, 700.0), (0.1, 2.0, 30.0)
    ctrl = _controller(cfg, model, eq, law="damping", damping_w=Dw, damping_v=Dv)
    w_T = cfg.asteroid.omega
    for z in states[:5]:
        Pi, gamma, R, P = z[0:3], z[9:12], z[12:15], z[15:18]
        w = Pi / np.asarray(cfg.spacecraft.inertia) - w_T * gamma
        v = P / cfg.spacecraft.mass - w_T * np.cross(gamma, R)
        u2 = ctrl.dissipation_control(123.0, z)
        np.testing.assert_allclose(u2[:3], -np.array(Dw) * w, rtol=1e-12, atol=1e-15 * np.abs(Dw @ np.abs(w)))
        np.testing.assert_allclose(u2[3:], -np.array(Dv) * v, rtol=1e-12, atol=1e-15 * np.abs(Dv @ np.abs(v)))
        rate, scale = _energy_rate(ctrl, 123.0, z)
        assert rate == pytest.approx(-(w @ (np.array(Dw) * w) + v @ (np.array(Dv) * v)), abs=1e-10 * scale)


def test_full_law_is_sum(cfg, model, eq, states):
    """Eqs 71-72: u = shaping + dissipation (without limits)."""
    ctrl = _controller(cfg, model, eq, law="paper")
    z = states[3]
    np.testing.assert_array_equal(ctrl.control(5e3, z), ctrl.shaping_control(z) + ctrl.dissipation_control(5e3, z))


def test_law_none_has_no_dissipation(cfg, model, eq, states):
    ctrl = _controller(cfg, model, eq, law="none")
    assert np.all(ctrl.dissipation_control(0.0, states[0]) == 0.0)
    assert ctrl.dissipation_control(0.0, states).shape == (N_STATES, 6)


# ------------------------------------------------------------------ schedule
def test_eta13_schedule(cfg, model, eq):
    """eta13(t) = -1.6^(t/1e4) 1e-2 (the paper), and configurable base, growth and time."""
    ctrl = _controller(cfg, model, eq, law="paper")
    assert ctrl.eta13(0.0) == pytest.approx(-1e-2, rel=1e-15)
    assert ctrl.eta13(1e4) == pytest.approx(-1.6e-2, rel=1e-14)
    assert ctrl.eta13(2e4) == pytest.approx(-2.56e-2, rel=1e-14)
    assert ctrl.eta13(2e5) == pytest.approx(-1e-2 * 1.6**20, rel=1e-13)
    t = np.array([0.0, 5e3, 1e4, 1e5])
    np.testing.assert_allclose(ctrl.eta13(t), -1e-2 * 1.6 ** (t / 1e4), rtol=1e-14)
    other = _controller(cfg, model, eq, law="paper", eta13_base=-3e-3, eta13_growth=2.0, eta13_time=500.0)
    assert other.eta13(1000.0) == pytest.approx(-1.2e-2, rel=1e-14)
    constant = _controller(cfg, model, eq, law="paper", eta13_growth=1.0)
    assert constant.eta13(1e6) == pytest.approx(-1e-2, rel=1e-15)


def test_eta13_drives_the_paper_law(cfg, model, eq, states):
    """The dissipation grows with eta13(t): at t = 1e4 s it is 1.6 times that at t = 0."""
    ctrl = _controller(cfg, model, eq, law="paper")
    z = states[0]
    np.testing.assert_allclose(ctrl.dissipation_control(1e4, z), 1.6 * ctrl.dissipation_control(0.0, z), rtol=1e-13)


# ------------------------------------------------------------------ batches
@pytest.mark.parametrize("diss", LAWS)
def test_batch_equals_loop(cfg, model, eq, states, diss):
    """control(t, (N, 18)) equals the loop over single states, for one time and one time per state."""
    ctrl = _controller(cfg, model, eq, **dict(diss))
    Z = states.copy()
    Z[0, 0:3] = model.omega * Z[0, 9:12] * model.inertia  # w = 0 exactly in one row (0/0 case)
    times = np.linspace(0.0, 2e5, Z.shape[0])
    U = ctrl.control(7e3, Z)
    assert U.shape == (Z.shape[0], 6)
    np.testing.assert_allclose(U, np.array([ctrl.control(7e3, z) for z in Z]), rtol=1e-13, atol=1e-300)
    Ut = ctrl.control(times, Z)
    np.testing.assert_allclose(Ut, np.array([ctrl.control(t, z) for t, z in zip(times, Z)]), rtol=1e-13, atol=1e-300)
    np.testing.assert_allclose(ctrl.energy_error(Z), [ctrl.energy_error(z) for z in Z], rtol=1e-12)
    np.testing.assert_allclose(ctrl.modified_energy(Z), [ctrl.modified_energy(z) for z in Z], rtol=1e-14)


# ------------------------------------------------------------------ the unit-vector problem
def test_initial_state_has_zero_relative_angular_velocity(cfg, eq, model):
    """Eq 67: I^-1 Pi - omega_T gamma = 0 exactly at t = 0 (the 0/0 of eq 68)."""
    z0 = initial_state(cfg, eq)
    assert np.all(model.relative_angular_velocity(z0) == 0.0)
    assert np.linalg.norm(model.relative_velocity(z0)) > 0.0


@pytest.mark.parametrize("epsilon", [0.0, 1e-6])
def test_unit_vector_zero_over_zero_gives_zero(cfg, model, eq, epsilon):
    """With w = 0 (and v = 0 at z_e) the dissipation term is exactly 0, never NaN."""
    ctrl = _controller(cfg, model, eq, law="paper", epsilon=epsilon)
    z0 = initial_state(cfg, eq)
    u2 = ctrl.dissipation_control(0.0, z0)
    assert np.all(np.isfinite(u2))
    assert np.all(u2[:3] == 0.0)
    assert np.linalg.norm(u2[3:]) > 0.0
    assert np.all(ctrl.control(0.0, eq.z_e) == 0.0)
    U = ctrl.control(0.0, np.vstack([z0, eq.z_e, z0]))
    assert np.all(np.isfinite(U))
    assert np.all(U[:, :3] == ctrl.shaping_control(np.vstack([z0, eq.z_e, z0]))[:, :3])
    assert np.all(U[1] == 0.0)


def test_exact_law_is_discontinuous_regularised_is_not(cfg, model, eq):
    """Across w = 0 the exact law jumps by 2 |eta13| (F_C - F_C(z_e)); the regularised one is continuous."""
    z0 = initial_state(cfg, eq)
    d = np.zeros(18)
    d[2] = 1e-12 * model.Izz  # |w| = 1e-12 rad/s about z, either sign
    exact = _controller(cfg, model, eq, law="paper", epsilon=0.0)
    smooth = _controller(cfg, model, eq, law="paper", epsilon=1e-6)
    gain = abs(exact.eta13(0.0) * exact.energy_error(z0))
    jump = exact.dissipation_control(0.0, z0 + d)[:3] - exact.dissipation_control(0.0, z0 - d)[:3]
    assert np.linalg.norm(jump) == pytest.approx(2.0 * gain, rel=1e-6)
    jump = smooth.dissipation_control(0.0, z0 + d)[:3] - smooth.dissipation_control(0.0, z0 - d)[:3]
    assert np.linalg.norm(jump) < 1e-2 * gain


# ------------------------------------------------------------------ actuator limits
def test_saturation_keeps_direction_and_limit(cfg, model, eq, states):
    free = _controller(cfg, model, eq, law="paper")
    z0 = initial_state(cfg, eq)
    u_free = free.control(0.0, z0)
    T_lim, F_lim = 0.2 * np.linalg.norm(u_free[:3]), 0.5 * np.linalg.norm(u_free[3:])
    sat = HoveringController(model, eq, cfg.shaping, free.dissipation, max_torque=T_lim, max_force=F_lim)
    u = sat.control(0.0, z0)
    assert np.linalg.norm(u[:3]) == pytest.approx(T_lim, rel=1e-14)
    assert np.linalg.norm(u[3:]) == pytest.approx(F_lim, rel=1e-14)
    np.testing.assert_allclose(u[:3] / T_lim, u_free[:3] / np.linalg.norm(u_free[:3]), rtol=1e-14, atol=1e-15)
    np.testing.assert_allclose(u[3:] / F_lim, u_free[3:] / np.linalg.norm(u_free[3:]), rtol=1e-14, atol=1e-15)
    # Below the limits nothing changes; a batch saturates row by row.
    loose = HoveringController(model, eq, cfg.shaping, free.dissipation, max_torque=1e6, max_force=1e6)
    np.testing.assert_array_equal(loose.control(0.0, z0), u_free)
    Z = np.vstack([z0, eq.z_e, states[:5]])
    U = sat.control(0.0, Z)
    np.testing.assert_allclose(U, np.array([sat.control(0.0, z) for z in Z]), rtol=1e-13, atol=1e-300)
    assert np.all(np.linalg.norm(U[:, :3], axis=1) <= T_lim * (1 + 1e-14))
    assert np.all(np.linalg.norm(U[:, 3:], axis=1) <= F_lim * (1 + 1e-14))
    assert np.all(U[1] == 0.0)  # zero stays zero (no 0/0 in the scaling)


@pytest.mark.parametrize("key", ["max_torque", "max_force"])
@pytest.mark.parametrize("value", [0.0, -1.0, float("nan"), -np.inf])
def test_bad_limits_raise(cfg, model, eq, key, value):
    with pytest.raises(ParameterError, match=f"controller.{key}"):
        HoveringController(model, eq, cfg.shaping, Dissipation(), **{key: value})


def test_unlimited_is_default(cfg, model, eq):
    ctrl = HoveringController(model, eq, cfg.shaping)
    assert ctrl.max_torque == np.inf and ctrl.max_force == np.inf


# ------------------------------------------------------------------ factory
def test_make_controller(cfg, model, eq, states):
    ctrl = make_controller(cfg, law="damping", model=model, equilibrium=eq)
    assert ctrl.dissipation.law == "damping"
    assert ctrl.dissipation.damping_w == cfg.dissipation.damping_w
    assert make_controller(cfg).dissipation.law == cfg.dissipation.law
    bare = make_controller(cfg, law="none", model=model, equilibrium=eq, shaping=False)
    assert bare.shaping.is_zero
    assert np.all(bare.control(0.0, states) == 0.0)
    with pytest.raises(ParameterError, match="dissipation.law"):
        make_controller(cfg, law="sliding", model=model, equilibrium=eq)


def test_repr_names_the_law_the_target_and_only_the_finite_limits(cfg, model, eq):
    """One line: the law, the gains (Shaping's repr), the target (Equilibrium's) and the actuator limits
    that are set; an unlimited actuator is not mentioned."""
    ctrl = _controller(cfg, model, eq, law="damping")
    assert repr(ctrl) == f"HoveringController(law='damping', {cfg.shaping!r}, {eq!r})"
    limited = replace(ctrl, max_force=0.25)
    assert repr(limited) == f"HoveringController(law='damping', {cfg.shaping!r}, {eq!r}, max_force=0.25)"
    both = replace(ctrl, max_torque=2e-3, max_force=0.25)
    assert repr(both).endswith(f"{eq!r}, max_torque=0.002, max_force=0.25)") and "\n" not in repr(both)


def test_make_controller_aims_at_the_given_models_equilibrium_with_the_configs_gains(cfg):
    """With a model and no equilibrium, the target is that model's equilibrium (not the config's own
    model's: R_e ~ (mu / omega^2)^(1/3), eq 16); without ``shaping`` the artificial potential is the
    config's W (eq 39)."""
    a = cfg.asteroid
    other = Model(replace(a, mu=1.5 * a.mu), cfg.spacecraft)
    ctrl = make_controller(cfg, model=other)
    assert ctrl.model is other and ctrl.shaping == cfg.shaping and not ctrl.shaping.is_zero
    R_e = ctrl.equilibrium.R_e
    assert R_e == find_equilibrium(cfg, other).R_e and abs(R_e / find_equilibrium(cfg).R_e - 1.5 ** (1 / 3)) < 0.05


@pytest.mark.parametrize("law", ["none", "paper", "damping", "robust"])
def test_array_shapes_of_every_law(cfg, eq, model, law):
    """One state in, one control (6,) and one internal state (n,) out; a batch (N, 18) in, (N, 6) and
    (N, n) out; n = 0 for the laws without internal states (the robust law has 8)."""
    ctrl = make_controller(cfg, law=law, model=model, equilibrium=eq)
    Z = np.stack([eq.z_e, initial_state(cfg, eq), 0.5 * (eq.z_e + initial_state(cfg, eq))])
    n = ctrl.n_states
    assert n == (8 if law == "robust" else 0)
    X = ctrl.initial_state(Z)
    assert X.shape == (3, n) and ctrl.initial_state(Z[1]).shape == (n,)
    x = X if n else None
    for t, z, xs, lead in ((0.0, Z, x, (3,)), (0.0, Z[1], None if x is None else x[1], ())):
        assert ctrl.control(t, z, xs).shape == ctrl.dissipation_control(t, z, xs).shape == lead + (6,)
        u = ctrl.control(t, z, xs)
        assert ctrl.state_derivative(t, z, X if z.ndim == 2 else X[1], u).shape == lead + (n,)
    if law == "robust":  # the observers are driven by the control applied, when it is given
        u = ctrl.control(0.0, Z, X)
        assert np.any(ctrl.state_derivative(0.0, Z, X, 0.5 * u) != ctrl.state_derivative(0.0, Z, X))
