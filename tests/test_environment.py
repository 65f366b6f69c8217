"""The truth environment beyond gravity: the Sun's ephemeris, its tide and radiation pressure, the shadow.

* SRP and the tide against hand computations (1 AU, C_r = 1.3, A/m = 0.01 m^2/kg: 4.54e-8 m/s^2 x 1.3;
  the tide's 2 k r along the Sun line and -k r across it, the gravity-gradient torque);
* the tide comes from its potential: its gradient against differences of V_t, and the forced
  vector field is B(z) grad(H + V_t) (eq 8) to round-off; SRP is the non-conservative input;
* the Sun's direction against an independent construction (scipy's rotations, Kepler by brentq);
* the shadow against the ray marched through the ellipsoid;
* with every new force off, the setup and a run are the paper's, bit for bit;
* truth and design apart: the controller's z_e is the design model's, the plant flies in the truth;
* the truth plant in the Python ensemble and in the scalar integrator agree.
"""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest
from scipy.optimize import brentq
from scipy.spatial.transform import Rotation

from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.dynamics import Model, poisson_tensor
from asteroid_hover.core.environment.build import truth_plant
from asteroid_hover.core.environment.ephemeris import AU, GM_SUN, Ephemeris
from asteroid_hover.core.environment.forces import shadow_factor, tide_gradient, tide_potential
from asteroid_hover.core.environment.plant import ForcedModel, TruthBatch
from asteroid_hover.core.gravity.mutual import FieldModel
from asteroid_hover.core.params import (Design, ParameterError, RadiationPressure, Shadow, Sun, Tide,
                                        config_from_dict, load_config)
from asteroid_hover.core.setup import Setup
from asteroid_hover.io import PAPER_CONFIG
from asteroid_hover.sim.ensemble import run_closed_loop
from asteroid_hover.sim.simulate import simulate, simulate_continuous
from asteroid_hover.core.scenarios import get_scenario

CFG = load_config(PAPER_CONFIG)
MASS = CFG.spacecraft.mass                       # 5000 kg: A = 50 m^2 is A/m = 0.01 m^2/kg
KEPLER_SUN = Sun(orbit="keplerian", semi_major_axis_au=1.126, eccentricity=0.2037, inclination_deg=6.035,
                 node_deg=2.06, periapsis_deg=66.22, mean_anomaly_deg=101.7, pole_longitude_deg=69.92,
                 pole_latitude_deg=-83.45, prime_meridian_deg=37.0)


def _forced(sun: Sun = Sun(), srp: bool = True, tide: bool = True, shadow=None, cp=(0.0, 0.0, 0.0)) -> ForcedModel:
    base = Model(CFG.asteroid, CFG.spacecraft)
    return ForcedModel(base, Ephemeris(sun, CFG.asteroid.omega),
                       RadiationPressure(enabled=srp, area_m2=0.01 * MASS, reflectivity=1.3, centre_of_pressure_m=cp),
                       Tide(enabled=tide), shadow)


def _state(rotation: Rotation, R) -> np.ndarray:
    """A state whose body axes are the columns of ``rotation`` in the asteroid frame, at position R (asteroid frame)."""
    A = rotation.as_matrix()                     # body -> asteroid
    z = np.zeros(18)
    z[3:6], z[6:9], z[9:12] = A.T[:, 0], A.T[:, 1], A.T[:, 2]   # alpha, beta, gamma in the body frame
    z[12:15] = A.T @ np.asarray(R, dtype=float)
    return z


# ----------------------------------------------------------------------------- SRP by hand
def test_srp_at_one_au_by_hand():
    """|a| = flux / c * C_r * A/m = 1361 / 299792458 * 1.3 * 0.01 = 4.54e-8 m/s^2 x 1.3, away from the Sun."""
    plant = _forced(tide=False)
    z = _state(Rotation.identity(), (1200.0, 0.0, 0.0))
    w = plant.wrenches(0.0, z)["srp"]
    s_B = plant.sun_direction_body(0.0, z)
    hand = 1361.0 / 299792458.0 * 0.01 * 1.3
    assert hand == pytest.approx(4.54e-8 * 1.3, rel=1e-3)
    np.testing.assert_allclose(w[3:] / MASS, -hand * s_B, rtol=1e-14, atol=1e-22)
    np.testing.assert_allclose(w[:3], 0.0, atol=1e-20)     # no offset, no torque
    # at 2 AU a quarter of it
    far = _forced(Sun(semi_major_axis_au=2.0), tide=False)
    assert np.linalg.norm(far.wrenches(0.0, z)["srp"][3:]) / MASS == pytest.approx(hand / 4.0, rel=1e-14)


def test_srp_torque_from_the_centre_of_pressure_offset():
    cp = (0.3, -0.2, 0.5)
    plant = _forced(tide=False, cp=cp)
    z = _state(Rotation.from_rotvec([0.2, -0.4, 0.9]), (900.0, 300.0, -100.0))
    w = plant.wrenches(5000.0, z)["srp"]
    np.testing.assert_allclose(w[:3], np.cross(cp, w[3:]), rtol=1e-14, atol=1e-24)


# ----------------------------------------------------------------------------- the tide by hand
def test_tide_by_hand_along_and_across_the_sun_line():
    """k = GM_sun / d^3; the tidal acceleration is 2 k r along the Sun line, -k r across it."""
    plant = _forced(Sun(semi_major_axis_au=1.126), srp=False)
    k = GM_SUN / (1.126 * AU) ** 3
    s_A, _ = plant.ephemeris.direction(0.0)
    s_A = np.array(s_A, dtype=float)
    across = np.cross(s_A, [0.0, 0.0, 1.0])
    for direction, factor in ((s_A, 2.0), (across, -1.0), ((0.0, 0.0, 1.0), -1.0)):
        z = _state(Rotation.identity(), 1000.0 * np.asarray(direction))
        F = plant.wrenches(0.0, z)["tide"][3:]
        np.testing.assert_allclose(F / MASS, factor * k * 1000.0 * np.asarray(direction), rtol=1e-12, atol=1e-25)
    assert 2.0 * k * 1000.0 == pytest.approx(5.54e-11, rel=2e-3)   # 1 km from Bennu's centre at 1.126 AU


def test_gravity_gradient_torque_by_hand():
    """T = 3 k s x I s: with the Sun at angle phi from x in the body's x-y plane, T_z = 3 k (Iyy - Ixx) sin cos."""
    plant = _forced(srp=False)
    k = GM_SUN / AU ** 3
    s_A = np.array(plant.ephemeris.direction(0.0)[0], dtype=float)
    phi = math.radians(30.0)
    # turn the body about w so that the Sun is at phi from its x axis
    yaw = math.atan2(s_A[1], s_A[0]) - phi
    z = _state(Rotation.from_rotvec([0.0, 0.0, yaw]), (1.0e-3, 0.0, 0.0))   # at the centre: no tidal force torque
    Ixx, Iyy, _ = CFG.spacecraft.inertia
    T = plant.wrenches(0.0, z)["tide"][:3]
    np.testing.assert_allclose(T, [0.0, 0.0, 3.0 * k * (Iyy - Ixx) * math.sin(phi) * math.cos(phi)],
                               rtol=1e-10, atol=1e-30)


# ----------------------------------------------------------------------------- one potential
def test_tide_gradient_is_the_gradient_of_its_potential():
    rng = np.random.default_rng(3)
    k, m, inertia = 3.7e-14, 5000.0, (2.5e5, 1.25e5, 2.0e5)
    s_A = rng.normal(size=3)
    s_A /= np.linalg.norm(s_A)
    z = _state(Rotation.random(random_state=4), rng.normal(size=3) * 800.0)

    def V(x):  # V_t as a function of (alpha, beta, gamma, R), the Sun fixed in the asteroid frame
        s_B = [s_A[0] * x[j] + s_A[1] * x[3 + j] + s_A[2] * x[6 + j] for j in range(3)]
        return tide_potential(k, m, inertia, s_B, x[9:12])

    x0 = z[3:15]
    s_B = [s_A[0] * x0[j] + s_A[1] * x0[3 + j] + s_A[2] * x0[6 + j] for j in range(3)]
    grad = np.array(tide_gradient(k, m, inertia, s_A, s_B, x0[9:12]))
    h = np.r_[[1e-5] * 9, [1e-2] * 3]
    fd = np.array([(V(x0 + h[i] * e) - V(x0 - h[i] * e)) / (2 * h[i]) for i, e in enumerate(np.eye(12))])
    np.testing.assert_allclose(grad, fd, rtol=1e-6, atol=1e-9 * np.abs(grad).max())


def test_forced_vector_field_is_poisson_of_h_plus_tide_plus_srp_input():
    """z_dot = B(z) grad(H + V_t) + G u_srp: the tide inside the Hamiltonian part, SRP beside it."""
    plant = _forced(KEPLER_SUN, cp=(0.1, 0.2, -0.3))
    rng = np.random.default_rng(5)
    z = _state(Rotation.random(random_state=6), (1100.0, 200.0, -50.0))
    z[0:3] = rng.normal(size=3) * 50.0
    z[15:18] = rng.normal(size=3) * 2.0
    t = 12345.0
    s_A, d = plant.ephemeris.direction(t)
    s_B = plant.sun_direction_body(t, z)
    grad = plant.base.hamiltonian_gradient(z)
    grad[3:15] += tide_gradient(GM_SUN / d ** 3, plant.m, (plant.Ixx, plant.Iyy, plant.Izz), s_A, s_B, z[12:15])
    srp = plant.wrenches(t, z)["srp"]
    expected = poisson_tensor(z) @ grad
    expected[0:3] += srp[:3]
    expected[15:18] += srp[3:]
    got = plant.vector_field_at(t, z)
    np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-14 * np.abs(expected).max())
    # Casimirs: the forced flow stays on their manifold (their rates vanish)
    for k in range(3):
        assert abs(np.dot(z[3 + 3 * k:6 + 3 * k], got[3 + 3 * k:6 + 3 * k])) < 1e-15


# ----------------------------------------------------------------------------- the Sun's direction
def _independent_sun(sun: Sun, omega: float, t: float) -> np.ndarray:
    n = math.sqrt(GM_SUN / (sun.semi_major_axis_au * AU) ** 3)
    M = math.radians(sun.mean_anomaly_deg) + n * t
    e = sun.eccentricity
    Mw = (M + math.pi) % (2 * math.pi) - math.pi
    E = brentq(lambda E: E - e * math.sin(E) - Mw, -math.pi - 1, math.pi + 1, xtol=1e-15) + (M - Mw)
    r_pf = [math.cos(E) - e, math.sqrt(1 - e * e) * math.sin(E), 0.0]
    orbit = Rotation.from_euler("ZXZ", [sun.node_deg, sun.inclination_deg, sun.periapsis_deg], degrees=True)
    s = -orbit.apply(r_pf)
    s /= np.linalg.norm(s)
    frame = Rotation.from_euler("ZXZ", [sun.pole_longitude_deg + 90.0, 90.0 - sun.pole_latitude_deg,
                                        sun.prime_meridian_deg + math.degrees(omega * t)], degrees=True)
    return frame.inv().apply(s)


@pytest.mark.parametrize("sun", [Sun(), KEPLER_SUN, replace(KEPLER_SUN, eccentricity=0.9, pole_latitude_deg=90.0)],
                         ids=["circular", "bennu-like", "e=0.9"])
def test_sun_direction_against_an_independent_rotation(sun):
    omega = CFG.asteroid.omega
    eph = Ephemeris(sun, omega)
    for t in (0.0, 3.3e3, 4.1e4, 2.0e5, 3.0e7):
        s_A, d = eph.direction(t)
        np.testing.assert_allclose(np.array(s_A, dtype=float), _independent_sun(sun, omega, t), atol=1e-12)
        assert abs(float(np.linalg.norm(np.array(s_A, dtype=float))) - 1.0) < 1e-14
    # in the body frame: the asteroid-frame vector seen from a rotated spacecraft
    plant = _forced(sun)
    rot = Rotation.from_rotvec([0.3, -1.1, 0.4])
    z = _state(rot, (800.0, 10.0, 5.0))
    np.testing.assert_allclose(plant.sun_direction_body(777.0, z), rot.inv().apply(_independent_sun(sun, omega, 777.0)),
                               atol=1e-12)
    # the distance: a (1 - e cos E) >= perihelion
    assert float(eph.direction(0.0)[1]) >= sun.semi_major_axis_au * AU * (1 - sun.eccentricity) * (1 - 1e-15)


def test_the_sun_turns_once_per_rotation_with_the_orbit_frozen():
    eph = Ephemeris(KEPLER_SUN, CFG.asteroid.omega).frozen(1e5)
    s0 = np.array(eph.direction(1e5)[0], dtype=float)
    s1 = np.array(eph.direction(1e5 + eph.period)[0], dtype=float)
    np.testing.assert_allclose(s1, s0, atol=1e-12)


# ----------------------------------------------------------------------------- shadow
def test_cylindrical_shadow_against_the_marched_ray():
    axes = (1039.0, 282.0, 574.0)
    rng = np.random.default_rng(7)
    s = rng.normal(size=3)
    s /= np.linalg.norm(s)
    D = 1.0 / np.square(axes)
    lam = np.linspace(0.0, 5000.0, 200001)
    checked = 0
    for _ in range(400):
        r = rng.uniform(-1500, 1500, 3)
        if r @ (D * r) <= 1.0:
            continue
        ray = r[None, :] + lam[:, None] * s[None, :]
        q = np.einsum("ij,j,ij->i", ray, D, ray)
        if abs(q.min() - 1.0) < 1e-3:  # grazing: the marching step cannot decide
            continue
        assert shadow_factor(r.tolist(), s.tolist(), axes) == (0.0 if q.min() < 1.0 else 1.0)
        checked += 1
    assert checked > 300
    # a sphere: straight behind the body, inside and outside its radius
    sphere = (290.0,) * 3
    assert shadow_factor([-1000.0, 289.0, 0.0], [1.0, 0.0, 0.0], sphere) == 0.0
    assert shadow_factor([-1000.0, 291.0, 0.0], [1.0, 0.0, 0.0], sphere) == 1.0
    assert shadow_factor([1000.0, 0.0, 0.0], [1.0, 0.0, 0.0], sphere) == 1.0
    # on columns
    nu = shadow_factor([np.array([-1000.0, 1000.0]), np.zeros(2), np.zeros(2)], [1.0, 0.0, 0.0], sphere)
    np.testing.assert_array_equal(nu, [0.0, 1.0])


def test_srp_is_off_in_the_shadow():
    sun = Sun()
    plant = _forced(sun, tide=False, shadow=(290.0, 290.0, 290.0))
    s_A = np.array(plant.ephemeris.direction(0.0)[0], dtype=float)
    behind = _state(Rotation.identity(), -1000.0 * s_A)
    front = _state(Rotation.identity(), 1000.0 * s_A)
    assert np.all(plant.wrenches(0.0, behind)["srp"] == 0.0)
    assert np.linalg.norm(plant.wrenches(0.0, front)["srp"]) > 0.0


# ----------------------------------------------------------------------------- off: the paper's, bit for bit
def test_every_force_off_is_the_paper_bit_for_bit():
    base = Setup.from_config(CFG)
    assert base.truth is None and base.plant is base.model and type(base.model) is Model
    # sections present but off (and the Sun placed somewhere else) change nothing
    cfg = config_from_dict({**_toml(PAPER_CONFIG), "sun": {"orbit": "keplerian", "eccentricity": 0.3,
                                                           "semi_major_axis_au": 2.0},
                            "srp": {"enabled": False, "area_m2": 10.0}, "tide": {"enabled": False}})
    other = Setup.from_config(cfg)
    assert other.truth is None
    np.testing.assert_array_equal(other.z_e, base.z_e)
    a = simulate(base, "full", t_end=3000.0, engine="python")
    b = simulate(other, "full", t_end=3000.0, engine="python")
    np.testing.assert_array_equal(a.z, b.z)
    np.testing.assert_array_equal(a.u, b.u)
    # rhs_at is rhs_list
    z = base.z0.tolist()
    assert base.model.rhs_at(123.0, z, [0.1] * 6) == base.model.rhs_list(z, [0.1] * 6)


def _toml(path):
    import tomllib
    return tomllib.loads(path.read_text())


# ----------------------------------------------------------------------------- sections and truth/design
@pytest.mark.parametrize("section, values, field", [
    ("srp", {"reflectivity": 2.5}, "srp.reflectivity"),
    ("srp", {"area_m2": -1.0}, "srp.area_m2"),
    ("srp", {"enabled": "yes"}, "srp.enabled"),
    ("srp", {"centre_of_pressure_m": [0.0, 1.0]}, "srp.centre_of_pressure_m"),
    ("sun", {"eccentricity": 0.1}, "sun.eccentricity"),
    ("sun", {"orbit": "keplerian", "eccentricity": 1.0}, "sun.eccentricity"),
    ("sun", {"pole_latitude_deg": 91.0}, "sun.pole_latitude_deg"),
    ("sun", {"source": "file"}, "sun.source"),
    ("sun", {"distance": 1.0}, "sun.distance"),
    ("tide", {"enabled": 1}, "tide.enabled"),
    ("shadow", {"model": "cone"}, "shadow.model"),
    ("design", {"gravity": "fitted2"}, "design.gravity"),
])
def test_bad_sections_name_the_field(section, values, field):
    with pytest.raises(ParameterError, match=field.replace(".", r"\.")):
        config_from_dict({section: values})


def test_shadow_without_srp_is_refused():
    with pytest.raises(ParameterError, match=r"shadow\.enabled"):
        truth_plant(replace(CFG, shadow=Shadow(enabled=True)))


def test_truth_and_design_apart():
    """Truth: the ellipsoid with SRP, the tide and the shadow; design: eq 7.  The controller's z_e is eq 7's."""
    cfg = replace(CFG, gravity=CFG.gravity.with_model("ellipsoid"), design=Design(gravity="degree2"),
                  srp=RadiationPressure(enabled=True), tide=Tide(enabled=True), shadow=Shadow(enabled=True))
    setup = Setup.from_config(cfg)
    paper = Setup.from_config(CFG)
    assert type(setup.model) is Model
    np.testing.assert_array_equal(setup.z_e, paper.z_e)                # the commanded point: the design's
    assert isinstance(setup.truth, ForcedModel) and isinstance(setup.truth.base, FieldModel)
    assert setup.truth.shadow_axes == pytest.approx((1039.0, 281.9, 574.0), abs=0.5)
    ctrl = setup.controller("damping")
    np.testing.assert_array_equal(ctrl.equilibrium.z_e, paper.z_e)
    # the design defaults to the config's own field: then only the forces are set apart
    own = Setup.from_config(replace(CFG, srp=RadiationPressure(enabled=True)))
    assert type(own.model) is Model and isinstance(own.truth, ForcedModel) and type(own.truth.base) is Model
    # the compiled engine refuses the truth plant in one line; None runs the Python engine
    with pytest.raises(ParameterError, match="engine compiled: the truth environment"):
        simulate(own, "damping", t_end=100.0, engine="compiled")
    assert simulate(own, "damping", t_end=100.0).stats["engine"] == "python"


def test_truth_plant_in_the_ensemble_and_the_scalar_integrator_agree():
    """The same closed loop through the Python ensemble (TruthBatch, landing on output times) and
    simulate_continuous (dense output): each within its global error of a reference at rtol 1e-13.

    Their step sequences differ, so they agree to their global errors, not to round-off. DOP853's
    global error over these four output intervals is a small multiple of rtol (16 and 4 rtol
    measured); 100 rtol bounds it and still fails for a wrong force (the last assert: 1e-6)."""
    cfg = replace(CFG, srp=RadiationPressure(enabled=True, centre_of_pressure_m=(0.2, 0.0, 0.1)),
                  tide=Tide(enabled=True), sun=KEPLER_SUN)
    setup = Setup.from_config(cfg)
    ctrl = setup.controller("damping")
    t_end, step, rtol = 2000.0, 500.0, 1e-10
    scen = replace(get_scenario(cfg, "damping"), t_end=t_end, output_step=step)
    ref = simulate_continuous(ctrl, setup.z0, scen, rtol=1e-13, plant=setup.truth)
    one = simulate_continuous(ctrl, setup.z0, scen, rtol=rtol, plant=setup.truth)
    ens = run_closed_loop(TruthBatch([setup.truth, setup.truth]), ctrl, np.tile(setup.z0, (2, 1)), t_end, step,
                          rtol=rtol, keep_states=True)
    assert list(ens.status) == ["ok", "ok"]
    assert (np.abs(one.z - ref.z) / STATE_SCALE).max() < 100 * rtol
    for j in range(2):
        assert (np.abs(ens.z[:, j] - ref.z) / STATE_SCALE).max() < 100 * rtol
    # and the truth is felt: the forced run is not the unforced one
    plain = simulate_continuous(ctrl, setup.z0, scen, rtol=rtol)
    assert np.abs(plain.z[-1] - one.z[-1]).max() > 1e-6


def test_the_force_switches_and_the_fmu_types_come_from_the_fields_table():
    """params.FORCE_SWITCHES (Config.forces; generated for the native plant) are switches of
    ENVIRONMENT_FIELDS, each one on alone makes the plant forced, the shadow alone does not; every unit of
    the table has a declared type, and each is one of the FMUs' TYPES (core.fmu_types)."""
    from asteroid_hover.core.fmu_types import ENVIRONMENT_TYPES, TYPES
    from asteroid_hover.core.params import ENVIRONMENT_FIELDS, FORCE_SWITCHES

    fields = {f for f, _, _, _ in ENVIRONMENT_FIELDS}
    assert set(FORCE_SWITCHES) <= fields and all(s.endswith(".enabled") for s in FORCE_SWITCHES)
    cfg = load_config(PAPER_CONFIG)
    assert not cfg.forces and not cfg.with_(shadow=Shadow(enabled=True)).forces
    for switch in FORCE_SWITCHES:
        section = switch.split(".")[0]
        assert cfg.with_(**{section: replace(getattr(cfg, section), enabled=True)}).forces, switch
    assert {unit for _, _, unit, _ in ENVIRONMENT_FIELDS} <= set(ENVIRONMENT_TYPES)
    assert set(ENVIRONMENT_TYPES.values()) <= set(TYPES)
