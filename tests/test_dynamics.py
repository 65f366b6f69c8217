"""Dynamics (eqs 1-11): eq 9 against B(z) grad H, analytic derivatives against finite differences."""

from __future__ import annotations


import numpy as np
import pytest

from asteroid_hover.core.dynamics import (
    CASIMIR_VALUES,
    Model,
    casimir_gradients,
    casimir_hessians,
    casimir_residual,
    casimirs,
    hat,
    poisson_tensor,
)
from asteroid_hover.core.equilibrium import find_equilibrium



@pytest.fixture(scope="module")
def z_e(cfg, model) -> np.ndarray:
    return find_equilibrium(cfg, model).z_e


@pytest.fixture(scope="module")
def scale(z_e) -> np.ndarray:
    """Typical size of each state component near z_e (Pi ~ Izz omega, R ~ R_e, P ~ m omega R_e)."""
    return np.repeat([np.abs(z_e[0:3]).max(), 1.0, 1.0, 1.0, np.abs(z_e[12:15]).max(),
                      np.abs(z_e[15:18]).max()], 3)


@pytest.fixture(scope="module")
def states(z_e, scale) -> np.ndarray:
    """Random states around z_e, off the invariant manifold (the identities hold on all of R^18)."""
    rng = np.random.default_rng(20240601)
    return z_e + 0.3 * scale * rng.standard_normal((12, 18))


def _fd(f, z: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Fourth-order central difference of f along each coordinate; column j is df/dz_j."""
    cols = []
    for j in range(z.size):
        e = np.zeros_like(z)
        e[j] = h[j]
        cols.append((-f(z + 2 * e) + 8 * f(z + e) - 8 * f(z - e) + f(z - 2 * e)) / (12 * h[j]))
    return np.array(cols).T


# ------------------------------------------------------------------ structure (eqs 2-5)
def test_hat_map_is_the_cross_product() -> None:
    rng = np.random.default_rng(1)
    w, v = rng.standard_normal((2, 3))
    np.testing.assert_allclose(hat(w) @ v, np.cross(w, v), rtol=1e-15, atol=1e-15)


def test_poisson_tensor_is_antisymmetric_and_annihilates_the_casimirs(states) -> None:
    for z in states:
        B = poisson_tensor(z)
        np.testing.assert_array_equal(B, -B.T)
        # grad C_i in the kernel of B: the C_i of eq 5 are Casimirs.
        np.testing.assert_allclose(B @ casimir_gradients(z), 0.0, atol=1e-12 * np.abs(z).max())


def test_casimirs_on_the_equilibrium(z_e) -> None:
    np.testing.assert_allclose(casimirs(z_e), CASIMIR_VALUES, atol=0.0)
    assert casimir_residual(z_e) == 0.0


def test_casimir_derivatives_match_finite_differences(states) -> None:
    z = states[0]
    h = np.full(18, 1e-3)
    # The Casimirs are quadratic: the fourth-order stencil is exact up to round-off.
    np.testing.assert_allclose(_fd(casimirs, z, h), casimir_gradients(z).T, atol=1e-11)
    # one Hessian per Casimir of eq 5, no more (assert_allclose compares the shapes too)
    hess = np.stack([_fd(lambda y: casimir_gradients(y)[:, i], z, h) for i in range(len(casimirs(z)))])
    np.testing.assert_allclose(hess, casimir_hessians(), atol=1e-11)


def test_batched_casimirs(states) -> None:
    np.testing.assert_allclose(casimirs(states), np.array([casimirs(z) for z in states]), rtol=1e-15)


# ------------------------------------------------------------------ potential and H (eqs 6-7)
def _potential_eq7(model: Model, z: np.ndarray) -> float:
    """Eq 7 typed as printed, with the unit vector R-bar."""
    a, b, g, R = z[3:6], z[6:9], z[9:12], z[12:15]
    r = np.linalg.norm(R)
    Rb = R / r
    I = np.diag(model.inertia)
    m, mu, t0, t2 = model.m, model.mu, model.tau0, model.tau2
    bracket = (np.trace(I) - 3 * Rb @ I @ Rb - m * t0 + 3 * m * t0 * (g @ Rb) ** 2
               + 6 * m * t2 * ((a @ Rb) ** 2 - (b @ Rb) ** 2))
    return -mu * m / r - mu / (2 * r**3) * bracket


def _hamiltonian_eq6(model: Model, z: np.ndarray) -> float:
    Pi, g, R, P = z[0:3], z[9:12], z[12:15], z[15:18]
    w = model.omega
    return (0.5 * Pi @ (Pi / model.inertia) + P @ P / (2 * model.m) - w * Pi @ g
            - w * P @ (hat(g) @ R) + _potential_eq7(model, z))


def test_potential_and_hamiltonian_follow_eqs_6_and_7(model, states) -> None:
    for z in states:
        assert model.potential(z) == pytest.approx(_potential_eq7(model, z), rel=1e-13)
        assert model.hamiltonian(z) == pytest.approx(_hamiltonian_eq6(model, z), rel=1e-13)
    np.testing.assert_allclose(model.hamiltonian(states), [_hamiltonian_eq6(model, z) for z in states],
                               rtol=1e-13)


def test_far_field_force_is_a_point_mass(model, z_e) -> None:
    # At r = 1e4 R_e the second-order terms are ~ tau/r^2 ~ 1e-7 of Kepler's force, and eq 11
    # keeps the sign convention of an attractive gravity force.
    z = z_e.copy()
    z[12:15] = np.array([2.0, -3.0, 6.0]) / 7.0 * 1e4 * np.linalg.norm(z_e[12:15])
    _, force = model.gravity(z)
    R = z[12:15]
    np.testing.assert_allclose(force, -model.mu * model.m * R / np.linalg.norm(R) ** 3, rtol=1e-6)


def test_torque_is_the_classical_gravity_gradient(model, states) -> None:
    # V depends on alpha, beta, gamma, R only through their dot products, except for the
    # spacecraft term 3 mu R.I.R / (2 r^5); rotation invariance makes the sum of eq 10 collapse
    # to 3 mu R x (I R) / r^5 exactly.  Tolerance: round-off of the sum of the four cross products.
    for z in states:
        torque, _ = model.gravity(z)
        R = z[12:15]
        classical = 3.0 * model.mu * np.cross(R, model.inertia * R) / np.linalg.norm(R) ** 5
        dV = model.potential_gradient(z)
        terms = sum(np.linalg.norm(z[3 + 3 * k:6 + 3 * k]) * np.linalg.norm(dV[3 * k:3 * k + 3])
                    for k in range(4))
        np.testing.assert_allclose(torque, classical, rtol=0.0, atol=1e-13 * terms)


def test_gravity_is_eqs_10_and_11(model, states) -> None:
    for z in states:
        dV = model.potential_gradient(z)
        torque, force = model.gravity(z)
        expected = sum(np.cross(z[3 + 3 * k:6 + 3 * k], dV[3 * k:3 * k + 3]) for k in range(4))
        np.testing.assert_allclose(torque, expected, rtol=1e-14, atol=1e-14 * np.abs(expected).max())
        np.testing.assert_array_equal(force, -dV[9:12])


# ------------------------------------------------------------------ eq 9 = B grad H (eq 8)
def test_eq9_equals_poisson_tensor_times_grad_H(model, states) -> None:
    for z in states:
        explicit = model.vector_field(z)
        B, g = poisson_tensor(z), model.hamiltonian_gradient(z)
        generic = model.vector_field_hamiltonian(z)  # eq 8, B(z) grad H
        # Relative 1e-10 against the round-off scale of the product B grad H, |B| |grad H|: the
        # Pi row of B grad H contains omega terms (omega Pi x gamma, the Jacobi triple of
        # gamma, R, P) that cancel exactly in eq 9 but not in floating point.
        scale = np.abs(B) @ np.abs(g)
        assert np.all(np.abs(explicit - generic) <= 1e-10 * scale)


def test_relative_velocities_are_the_momentum_gradients_of_H(model, states) -> None:
    """w = dH/dPi and v = dH/dP (eq 6): the damping law's rates, one state and a batch, to the
    round-off of the difference of their two terms (I^-1 Pi and omega gamma, P/m and omega gamma x R)."""
    batch = np.asarray(states)
    g = model.hamiltonian_gradient(batch)
    gamma_R = np.linalg.norm(batch[:, 9:12], axis=1) * np.linalg.norm(batch[:, 12:15], axis=1)
    terms = {"w": (np.abs(batch[:, 0:3]) / model.inertia + model.omega * np.abs(batch[:, 9:12]), g[:, 0:3]),
             "v": (np.abs(batch[:, 15:18]) / model.m + model.omega * gamma_R[:, None], g[:, 15:18])}
    for name, rates in (("w", model.relative_angular_velocity(batch)), ("v", model.relative_velocity(batch))):
        scale, expected = terms[name]
        assert rates.shape == expected.shape
        assert np.all(np.abs(rates - expected) <= 4 * np.finfo(float).eps * scale), name
    for k, z in enumerate(states):
        np.testing.assert_array_equal(model.relative_angular_velocity(z), model.relative_angular_velocity(batch)[k])
        np.testing.assert_array_equal(model.relative_velocity(z), model.relative_velocity(batch)[k])


def test_rhs_list_batch_and_control_agree(model, states) -> None:
    rng = np.random.default_rng(7)
    u = rng.standard_normal((len(states), 6))
    batch = model.vector_field(states, u)
    for z, uk, row in zip(states, u, batch):
        single = model.vector_field(z, uk)
        np.testing.assert_allclose(row, single, rtol=1e-14, atol=1e-14 * np.abs(single).max())
        np.testing.assert_array_equal(model.rhs_list(z.tolist(), uk.tolist()), single)
        # T enters Pi_dot and F enters P_dot, nothing else (eq 9 with control); the difference
        # of two evaluations carries the round-off of |zdot| (~1e-14), hence the tolerances.
        diff = single - model.vector_field(z)
        np.testing.assert_allclose(diff[0:3], uk[0:3], rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(diff[15:18], uk[3:6], rtol=1e-9, atol=1e-12)
        np.testing.assert_array_equal(diff[3:15], 0.0)


def test_rhs_at_is_eq8_with_control_at_any_time(model, states) -> None:
    """The integrators' plant interface rhs_at(t, z, u) is B(z) grad H(z) + G u (eq 8 with the control
    entering Pi_dot and P_dot), the same at every t: eq 9 is autonomous."""
    rng = np.random.default_rng(11)
    u = rng.standard_normal((len(states), 6))
    for z, uk in zip(states, u):
        B, g = poisson_tensor(z), model.hamiltonian_gradient(z)
        expected = B @ g + model.jacobian(z)[1] @ uk
        scale = np.abs(B) @ np.abs(g) + np.abs(np.concatenate([uk[0:3], np.zeros(12), uk[3:6]]))
        at_0 = np.array(model.rhs_at(0.0, z.tolist(), uk.tolist()))
        assert np.all(np.abs(at_0 - expected) <= 1e-10 * scale)
        np.testing.assert_array_equal(model.rhs_at(3.7e5, z.tolist(), uk.tolist()), at_0)


def test_equilibrium_is_a_fixed_point(model, z_e) -> None:
    zdot = model.vector_field(z_e)
    Pi, R, P = z_e[0:3], z_e[12:15], z_e[15:18]
    w = np.linalg.norm(Pi / model.inertia)
    dV = model.potential_gradient(z_e)
    # Each row of eq 9 is a sum of terms of these sizes that cancel at z_e.
    terms = np.repeat([
        np.linalg.norm(Pi) * w + sum(np.linalg.norm(z_e[3 + 3 * k:6 + 3 * k]) * np.linalg.norm(dV[3 * k:3 * k + 3])
                                     for k in range(4)),
        w, w, w,
        np.linalg.norm(R) * w + np.linalg.norm(P) / model.m,
        np.linalg.norm(P) * w + np.linalg.norm(dV[9:12]),
    ], 3)
    assert np.all(np.abs(zdot) <= 1e-14 * terms)


# ------------------------------------------------------------------ derivatives
def test_gradient_matches_finite_differences(model, z_e, states, scale) -> None:
    for z in (z_e, *states[:4]):
        g = model.hamiltonian_gradient(z)
        fd = _fd(model.hamiltonian, z, 1e-3 * scale)
        # Compare energy changes per typical displacement, |dH/dz_j| scale_j, to the energy scale
        # E = max_j |dH/dz_j| scale_j (~ 600 J).  With h = 1e-3 scale the stencil's truncation
        # is ~ h^4 ~ 1e-12 and its round-off ~ eps |H| / h ~ 1e-13 relative to E.
        E = np.abs(g * scale).max()
        assert np.abs((fd - g) * scale).max() < 1e-10 * E


def test_hessian_matches_finite_differences(model, z_e, states, scale) -> None:
    for z in (z_e, *states[:4]):
        Hh = model.hamiltonian_hessian(z)
        fd = _fd(model.hamiltonian_gradient, z, 1e-3 * scale)
        # Entry-wise: relative 1e-7, plus an absolute floor of 1e-9 of the largest scaled entry
        # max |H_ij scale_i scale_j| divided by scale_i scale_j (entries range over ten decades).
        s2 = np.outer(scale, scale)
        floor = 1e-9 * np.abs(Hh * s2).max() / s2
        assert np.all(np.abs(fd - Hh) <= 1e-7 * np.abs(Hh) + floor)
        np.testing.assert_array_equal(Hh, Hh.T)


def test_jacobian_matches_finite_differences(model, states, scale) -> None:
    z = states[0]
    A, G = model.jacobian(z)
    fd = _fd(model.vector_field, z, 1e-3 * scale)
    zdot_scale = np.abs(poisson_tensor(z)) @ np.abs(model.hamiltonian_gradient(z))
    # Row i in units of zdot_i, column j per typical displacement scale_j.
    assert np.all(np.abs((fd - A) * scale) <= 1e-8 * zdot_scale[:, None] + 1e-300)
    u = np.zeros(6)
    fd_u = _fd(lambda v: model.vector_field(z, v), u, np.ones(6))
    np.testing.assert_allclose(G, fd_u, atol=1e-9)
