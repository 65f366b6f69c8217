"""The forces beyond gravity in the compiled engine: the generated C against the Python core.

The C is traced from core.environment (codegen/forces.py), so the two agree to round-off where
they evaluate the same expressions at the same points (the Sun's direction, the wrench, eq 9
with it, the fused loop's derivative), and to their integrators' global errors over a run
(their step sequences differ).  The Jacobian the stiff method uses is checked against central
differences of the generated right-hand side.
"""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from asteroid_hover.compiled import library as L
from asteroid_hover.compiled.loop import _cases, environment_data, plant_constants
from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.effort import augmented_scale
from asteroid_hover.core.environment.build import truth_config
from asteroid_hover.core.environment.ephemeris import GM_SUN
from asteroid_hover.core.environment.plant import ForcedModel, HeldSun, TruthBatch, unit_direction
from asteroid_hover.core.params import RadiationPressure, Sun, load_config
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import PAPER_CONFIG
from asteroid_hover.sim.ensemble import run_closed_loop

#: Bennu's orbit and pole (models/asteroids/bennu.toml, rounded): e = 0.2 exercises the Kepler solve.
KEPLER_SUN = Sun(orbit="keplerian", semi_major_axis_au=1.126, eccentricity=0.2037, inclination_deg=6.035,
                 node_deg=2.06, periapsis_deg=66.22, mean_anomaly_deg=101.7, pole_longitude_deg=69.92,
                 pole_latitude_deg=-83.45, prime_meridian_deg=37.0)


def _setup(items=("srp", "tide", "shadow"), sun=KEPLER_SUN, field: str = "degree2", design: str = "degree2") -> Setup:
    """The paper's case with the forces ``items``, the truth in ``field`` and the controller designed in ``design``."""
    cfg = load_config(PAPER_CONFIG)
    cfg = replace(cfg, sun=sun, srp=RadiationPressure(centre_of_pressure_m=(0.2, -0.1, 0.05)))
    return Setup.from_config(truth_config(cfg, (field, *items), design))


@pytest.fixture(scope="module")
def lib():
    lib = L.library()
    if lib is None:
        pytest.skip("no C compiler")
    return lib


def _p(a: np.ndarray):
    return L.pointer(np.ascontiguousarray(a, dtype=float))


def _states(setup: Setup, n: int, rng: np.random.Generator) -> np.ndarray:
    """States about z0 (attitude kept on the Casimir manifold; positions, momenta perturbed)."""
    z = np.tile(setup.z0, (n, 1))
    z[:, 12:15] += rng.normal(scale=50.0, size=(n, 3))
    z[:, 0:3] *= 1.0 + rng.normal(scale=0.1, size=(n, 3))
    z[:, 15:18] += rng.normal(scale=1.0, size=(n, 3))
    return z


@pytest.mark.parametrize("items", [("srp", "tide", "shadow"), ("srp",), ("tide",), ("srp", "shadow")])
def test_generated_forces_match_the_core(lib, items):
    """ah_sun_direction, ah_environment_wrench and ah_rhs_forced against Ephemeris.direction,
    ForcedModel.environment_components and rhs_given_sun, to round-off (1e-13 relative)."""
    setup = _setup(items)
    plant = setup.truth
    assert isinstance(plant, ForcedModel)
    env = np.array(plant.environment_data())
    k = L.model_constants(plant.base)
    rng = np.random.default_rng(24)
    # points in the shadow too: behind the body from the Sun, on the Sun's line
    for t, z in zip(np.linspace(0.0, 3e7, 7), _states(setup, 7, rng)):
        s_A, d = plant.ephemeris.direction(t)
        sun = np.empty(4)
        lib.ah_sun_direction(_p(env), t, L.pointer(sun))
        np.testing.assert_allclose(sun[:3], s_A, rtol=0, atol=1e-13)
        np.testing.assert_allclose(sun[3], d, rtol=1e-14)
        for zz in (z, _shadowed(plant, s_A, z)):
            w = np.empty(6)
            lib.ah_environment_wrench(_p(k), _p(env), _p(np.r_[s_A, d]), _p(zz), L.pointer(w))
            ref = np.array(plant.environment_components(s_A, d, zz.tolist()))
            # the tide's torque sums terms of size m k |R|^2 down to 3 k s x I s: round-off of those terms
            bound = 1e-14 * (GM_SUN / d ** 3) * (plant.m * zz[12:15] @ zz[12:15] + sum(plant.inertia))
            np.testing.assert_allclose(w[:3], ref[:3], rtol=1e-12, atol=bound)
            np.testing.assert_allclose(w[3:], ref[3:], rtol=1e-12, atol=1e-13 * np.abs(ref[3:]).max())
            u = rng.normal(size=6) * 1e-3
            out = np.empty(18)
            lib.ah_rhs_forced(_p(k), _p(env), _p(np.r_[s_A, d]), _p(zz), _p(u), L.pointer(out))
            ref = np.array(plant.rhs_given_sun(s_A, d, zz.tolist(), u.tolist()))
            np.testing.assert_allclose(out / STATE_SCALE, ref / STATE_SCALE, rtol=0, atol=1e-14)


#: Sun inputs HeldSun.set accepts, awkward in scale: ordinary, tiny (1e-299 squares), squares in the
#: denormal range (|s|^2 ~ 1e-319: the norm is 1e-4 off but the same on both sides), huge (1e301 squares),
#: a power of two below 1 (exact: the same bits as the ordinary), one component denormal.
AWKWARD_SUN = [np.array(v) for v in ((0.75, -1.0, 0.5), (3e-150, -4e-150, 1.2e-150), (3e-160, -4e-160, 1e-160),
                                     (3e150, -4e150, 1.2e150), (0.75 * 2.0 ** -500, -2.0 ** -500, 2.0 ** -501),
                                     (1.0, 1e-300, -5e-324))]


def test_the_generated_unit_direction_is_the_cores_on_awkward_inputs(lib):
    """ah_unit_direction (the native plant's held Sun, ah_hold_sun) against the core's unit_direction:
    within 2 eps of each component (C multiplies by 1/|s|, the core divides: an ulp or so apart) plus
    two denormal quanta (a denormal result is on that grid)."""
    quantum = np.nextafter(0.0, 1.0)
    for s in AWKWARD_SUN:
        HeldSun(s, 1.0)                                      # accepted by the core's check
        got = np.empty(3)
        lib.ah_unit_direction(_p(s), L.pointer(got))
        want = np.array(unit_direction(s.tolist()))
        assert np.all(np.abs(got - want) <= 2 * np.finfo(float).eps * np.abs(want) + 2 * quantum), (s, got - want)
    ordinary = np.empty(3)
    lib.ah_unit_direction(_p(AWKWARD_SUN[0]), L.pointer(ordinary))
    scaled = np.empty(3)
    lib.ah_unit_direction(_p(AWKWARD_SUN[4]), L.pointer(scaled))
    assert np.array_equal(scaled, ordinary)                  # a power of two: exact


def _triad(z: np.ndarray) -> np.ndarray:
    """M with rows alpha, beta, gamma: an asteroid-frame vector r is M R of the body-frame R (eq 1)."""
    return np.array([z[3:6], z[6:9], z[9:12]])


def _shadowed(plant: ForcedModel, s_A, z: np.ndarray) -> np.ndarray:
    """z moved to the far side of the body on the Sun's line (in the cylinder's shadow)."""
    out = z.copy()
    out[12:15] = _triad(z).T @ (-1.5 * np.linalg.norm(z[12:15]) * np.asarray(s_A))
    return out


def test_shadow_switches_srp_off_in_the_generated_c(lib):
    """Behind the body the generated SRP is exactly zero; on the sunlit side it is not."""
    setup = _setup(("srp", "shadow"))
    plant = setup.truth
    env, k = np.array(plant.environment_data()), L.model_constants(plant.base)
    z = setup.z0.copy()
    s_A, d = plant.ephemeris.direction(0.0)
    w = {}
    for side, zz in (("dark", _shadowed(plant, s_A, z)), ("lit", _shadowed(plant, -np.asarray(s_A), z))):
        w[side] = np.empty(6)
        lib.ah_environment_wrench(_p(k), _p(env), _p(np.r_[s_A, d]), _p(zz), L.pointer(w[side]))
    assert np.all(w["dark"] == 0.0)
    assert np.linalg.norm(w["lit"][3:]) > 0.0


#: (truth field, design model): eq 7, each truth field (the plant's field block of ah_forced_kernels),
#: and the controller designed in the truth field too (both fields).
FIELDS = [("degree2", "degree2"), ("ellipsoid", "degree2"), ("harmonics", "degree2"), ("polyhedron", "degree2"),
          ("ellipsoid", "ellipsoid")]


@pytest.mark.parametrize("field,design", FIELDS)
@pytest.mark.parametrize("law", ["damping", "robust"])
def test_fused_loop_with_forces_matches_the_core_and_its_jacobian(lib, law, field, design):
    """The fused loop's dy with the environment = eq 9 of the ForcedModel at the controller's u, in eq 7's
    field or a truth field; the environment's part of its Jacobian (the stiff method's: the forced
    case's minus the unforced case's) = central differences of the core's wrench in the rows of T and F
    (relative 1e-5)."""
    setup = _setup(field=field, design=design)
    ctrl = setup.controller(law)
    batch = TruthBatch([setup.truth])
    k, env = plant_constants(batch), environment_data(batch)
    forced, plain = _cases(ctrl, batch, k, setup.z0[None, :], None, env), _cases(ctrl, batch, k, setup.z0[None, :], None)
    ny = 20 + ctrl.n_states
    normals = np.zeros(L.N_NOISE)
    scale = augmented_scale(ctrl)

    def derivatives(case, t, y, jac=False):
        dy, J = np.empty(ny), np.empty(ny * ny)
        assert lib.ah_loop_derivatives(case, L.pointer(normals), t, _p(y), L.pointer(dy),
                                       L.pointer(J) if jac else None) == ny
        return dy, J.reshape(ny, ny)

    rng = np.random.default_rng(7)
    for t, z in zip((0.0, 4321.0, 2.5e6), _states(setup, 3, rng)):
        y = np.r_[z, 0.0, 0.0, ctrl.initial_state(z[None, :])[0]] if ctrl.n_states else np.r_[z, 0.0, 0.0]
        dy, J = derivatives(forced, t, y, jac=True)
        u = ctrl.control(t, z[None, :], y[None, 20:] if ctrl.n_states else None)[0]
        ref = np.array(setup.truth.rhs_at(t, z.tolist(), u.tolist()))
        np.testing.assert_allclose(dy[:18] / STATE_SCALE, ref / STATE_SCALE, rtol=0, atol=1e-13)
        J_env = J - derivatives(plain, t, y, jac=True)[1]
        # eq 9 adds T to Pi_dot and F to P_dot: the environment's rows are its wrench's z-derivatives,
        # here central differences of the core's wrench (no gravity in them: no cancellation)
        s_A, d = setup.truth.ephemeris.direction(t)
        fd = np.zeros((ny, ny))
        for j in range(18):
            h = 1e-3 * scale[j]
            zp, zm = z.copy(), z.copy()
            zp[j] += h
            zm[j] -= h
            dw = (np.array(setup.truth.environment_components(s_A, d, zp.tolist()))
                  - np.array(setup.truth.environment_components(s_A, d, zm.tolist()))) / (2 * h)
            fd[0:3, j], fd[15:18, j] = dw[:3], dw[3:]
        scaled = lambda m: m * scale[None, :] / scale[:, None]  # noqa: E731
        assert np.abs(scaled(fd)).max() > 0.0
        # the differences' truncation is ~h^2 (1e-6) of the entries; a missing or wrong term is of their order
        assert np.abs(scaled(J_env - fd)).max() < 1e-5 * np.abs(scaled(fd)).max()


@pytest.mark.parametrize("field", ["degree2", "ellipsoid"])
@pytest.mark.parametrize("law", ["damping", "robust"])
def test_compiled_and_python_engines_agree_with_forces_over_1e4_s(lib, law, field):
    """The closed loop with SRP (offset centre of pressure), the tide, the shadow and a Keplerian Sun, in
    eq 7's field or the ellipsoid's: the compiled engine (fused loop with the environment) and the Python
    ensemble (TruthBatch) over 1e4 s, both at rtol 1e-12, within 1e-10 of the state scales; and the forces
    are felt (the run without them differs by far more)."""
    setup = _setup(field=field)
    ctrl = setup.controller(law)
    t_end, step, rtol = 1e4, 2500.0, 1e-12
    runs = {engine: run_closed_loop(TruthBatch([setup.truth]), ctrl, setup.z0[None, :], t_end, step, rtol=rtol,
                                    keep_states=True, engine=engine, method="dop853")
            for engine in ("compiled", "python")}
    assert runs["compiled"].stats["engine"] == "compiled" and runs["python"].stats["engine"] == "python"
    for r in runs.values():
        assert list(r.status) == ["ok"]
    diff = np.abs(runs["compiled"].z - runs["python"].z) / STATE_SCALE
    assert diff.max() < 1e-10
    plain = run_closed_loop(TruthBatch([setup.truth.base]), ctrl, setup.z0[None, :], t_end, step, rtol=rtol,
                            keep_states=True, engine="compiled", method="dop853")
    assert (np.abs(plain.z - runs["compiled"].z) / STATE_SCALE).max() > 1e3 * diff.max()
