"""The forces beyond gravity in the plant FMUs (issue 24 phase D): the config's ``[sun]``, ``[srp]``,
``[tide]``, ``[shadow]`` as parameters of the same names.

The pythonfmu plant runs the core's :class:`~asteroid_hover.core.environment.plant.ForcedModel` (the
same code as the Python engine): with the inputs held it equals the core's plant stepped alike bit for
bit.  The independent paths are the compiled engine (its fused loop with the environment, generated from
the same core, with a controller whose output is identically 0) and the native FMI 2.0 and 3.0 plants
(ah_model.c: eq 9 of the gravity at u plus the generated wrench ah_environment_wrench, the Sun of the
generated ephemeris ah_sun_direction set up by the generated ah_environment_setup): over 1e4 s at rtol
1e-12 on both sides they agree to their global errors, 1e-10 of the state scales (a wrong or missing force
term is 1e-6 or more).  The native ModelExchange plants' derivatives and their Jacobian by the states carry
the forces too (against the core's vector field and its differences).
"""

from __future__ import annotations

import ctypes
from dataclasses import replace

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.validation import validate_fmu

from asteroid_hover.compiled import library as L
from asteroid_hover.core.components import INPUT_NAMES, STATE_SCALE, PlantComponent
from asteroid_hover.core.dynamics import STATE_NAMES
from asteroid_hover.core.environment.build import truth_config
from asteroid_hover.core.environment.plant import ForcedModel, HeldSun, TruthBatch
from asteroid_hover.core.fmu_parameters import ENVIRONMENT_NAMES, SUN_INPUT_NAMES, environment_values, plant_values
from asteroid_hover.core.params import ENVIRONMENT_FIELDS, InitialCondition, RadiationPressure, Sun, load_config
from asteroid_hover.core.setup import Setup
from asteroid_hover.cosim.components import ComponentError, FMUPlant
from asteroid_hover.fmu.build import build_fmus
from asteroid_hover.fmu import native_paths
from asteroid_hover.fmu.native import build_native_fmus
from asteroid_hover.io import PAPER_CONFIG
from asteroid_hover.sim.ensemble import run_closed_loop
from fmu_driver import Instance

PLANT = "AsteroidSpacecraft"
#: Bennu's Keplerian orbit and pole (as tests/test_forces_compiled.py): e = 0.2 exercises the Kepler solve.
KEPLER_SUN = Sun(orbit="keplerian", semi_major_axis_au=1.126, eccentricity=0.2037, inclination_deg=6.035,
                 node_deg=2.06, periapsis_deg=66.22, mean_anomaly_deg=101.7, pole_longitude_deg=69.92,
                 pole_latitude_deg=-83.45, prime_meridian_deg=37.0)
OFFSETS = InitialCondition(rotation_deg=(2.0, -3.0, 5.0), position_offset=(0.01, -0.02, 0.005), rate_scale=1.01)
U = np.array([2e-3, -1e-3, 5e-4, 1e-3, 2e-3, -1.5e-3])
RTOL, STEPS, H = 1e-12, 20, 500.0   # 1e4 s


def _config(field: str):
    cfg = load_config(PAPER_CONFIG)
    cfg = replace(cfg, sun=KEPLER_SUN, srp=RadiationPressure(centre_of_pressure_m=(0.2, -0.1, 0.05)))
    return truth_config(cfg, (field, "srp", "tide", "shadow"), field).with_(initial=OFFSETS)


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """{field: (setup, pythonfmu plant, {FMI version: native plant})} built with the forces on (the
    plants alone, linux64 alone: the win64 binary runs in tests/test_native_host.py, from the session's build)."""
    out = {}
    for field in ("degree2", "ellipsoid"):
        folder = tmp_path_factory.mktemp(f"fmus_forced_{field}")
        config = _config(field)
        py = build_fmus(folder, config=config, models=(PLANT,))
        build_native_fmus(folder, pythonfmu_fmus=py, fmi_versions=(2, 3), platforms=("linux64",))
        out[field] = (Setup.from_config(config), py[0], {v: native_paths(folder, v)[PLANT] for v in (2, 3)})
    return out


def _scaled(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / STATE_SCALE))


def _run(plant, n: int = STEPS, h: float = H, sun=None, u=U) -> np.ndarray:
    """Step n times with u held (and the Sun inputs sun(t) at each step's start); the states."""
    plant.set_inputs(u)
    rows = []
    for k in range(n):
        if sun is not None:
            sun(k * h)
        plant.do_step(k * h, h)
        rows.append(plant.read_outputs() if hasattr(plant, "read_outputs") else plant.state.copy())
    return np.array(rows)


def _compiled_run(setup: Setup) -> np.ndarray:
    """The same run (u = 0) on the compiled engine: its fused loop with the environment (c/ah_forces.c), the
    controller without shaping and dissipation (u identically 0), DOP853 at the same rtol."""
    if L.library() is None:
        pytest.skip("no C compiler")
    ctrl = setup.controller("none", shaping=False)
    run = run_closed_loop(TruthBatch([setup.truth]), ctrl, setup.z0[None, :], STEPS * H, H, rtol=RTOL,
                          keep_states=True, engine="compiled", method="dop853")
    assert run.stats["engine"] == "compiled" and list(run.status) == ["ok"]
    return run.z[1:, 0, :]


@pytest.mark.parametrize("field", ["degree2", "ellipsoid"])
def test_forced_plants_agree_the_core_the_compiled_engine_and_the_pythonfmu_plant(built, field):
    """SRP (offset centre of pressure), the tide and the shadow with a Keplerian Sun over 1e4 s (u = 0, 500 s
    communication steps): the pythonfmu plant equals the core's ForcedModel bit for bit, the compiled engine
    and the native FMI 2.0 and 3.0 plants agree to 1e-10 of the state scales, and the forces are felt (the
    run without them is 1e3 x farther)."""
    setup, path, native = built[field]
    assert isinstance(setup.truth, ForcedModel)
    core = _run(PlantComponent(setup.truth, setup.z0, setup.equilibrium, rtol=RTOL), u=0 * U)
    values = plant_values(setup, rtol=RTOL)
    assert values["srp.enabled"] and values["tide.enabled"] and values["shadow.enabled"]
    with FMUPlant(path, values) as plant:
        got = _run(plant, u=0 * U)
    assert np.array_equal(got, core)
    errors = {"compiled": _scaled(_compiled_run(setup), core)}
    for version, p in native.items():
        with FMUPlant(p, values) as plant:
            errors[f"native FMI {version}.0"] = _scaled(_run(plant, u=0 * U), core)
    assert max(errors.values()) <= 1e-10, errors
    unforced = _run(PlantComponent(setup.truth.base, setup.z0, setup.equilibrium, rtol=RTOL), u=0 * U)
    assert _scaled(unforced, core) > 1e3 * max(*errors.values(), 1e-13)


def test_the_sun_input_drives_the_plant(built):
    """sun.source = 1: the plant takes the Sun from sun_direction, sun_distance (asteroid frame) held over
    each step: driven by the core's own Sun the pythonfmu plant equals the core's plant with that Sun held,
    bit for bit, the native FMI 2.0 and 3.0 plants to 1e-10 of the state scales."""
    setup, path, native = built["degree2"]
    truth = setup.truth
    held = HeldSun()
    core_plant = PlantComponent(ForcedModel(truth.base, held, truth.srp, truth.tide, truth.shadow_axes), setup.z0,
                                setup.equilibrium, rtol=RTOL)
    core = _run(core_plant, sun=lambda t: held.set(*truth.ephemeris.direction(t)))
    values = {**plant_values(setup, rtol=RTOL), "sun.source": 1}

    def driven(p):
        with FMUPlant(p, values) as plant:
            vr = [plant.variables[n].valueReference for n in SUN_INPUT_NAMES]
            setter = plant.fmu.setReal if plant.fmi_version == 2 else plant.fmu.setFloat64

            def drive(t):
                s, d = truth.ephemeris.direction(t)
                setter(vr, [*map(float, s), float(d)])

            return _run(plant, sun=drive)

    got = driven(path)
    assert np.array_equal(got, core)
    for p in native.values():
        assert _scaled(driven(p), core) <= 1e-10
    # held over 500 s steps the input Sun lags the internal one: a measurable, small difference
    internal = _run(PlantComponent(truth, setup.z0, setup.equilibrium, rtol=RTOL))
    assert 0.0 < _scaled(got, internal) < 1e-3


def test_a_zero_or_non_finite_sun_input_discards_the_step(built):
    """Every kind of plant discards the step with HeldSun.set's message naming the input."""
    setup, path, native = built["degree2"]
    values = {**plant_values(setup), "sun.source": 1}
    for p in (path, *native.values()):
        for bad, name in (([0.0, 0.0, 0.0, 1.5e11], "sun_direction"), ([float("nan"), 0.0, 1.0, 1.5e11],
                                                                       "sun_direction"),
                          ([1.0, 0.0, 0.0, 0.0], "sun_distance")):
            with FMUPlant(p, values) as plant:
                setter = plant.fmu.setReal if plant.fmi_version == 2 else plant.fmu.setFloat64
                setter([plant.variables[n].valueReference for n in SUN_INPUT_NAMES], bad)
                with pytest.raises(ComponentError, match=f"{name}: must be"):
                    plant.do_step(0.0, 1.0)


def test_every_force_off_is_the_plant_without_them_bit_for_bit(built, fmu_dir):
    """The FMU built with the forces, its flags set off, equals the default (unforced) FMU and the core's
    eq 9 plant bit for bit; the default FMU's forces default to off."""
    setup, path, _ = built["degree2"]
    values = {**plant_values(setup, rtol=1e-10), "srp.enabled": False, "tide.enabled": False,
              "shadow.enabled": False}
    core = _run(PlantComponent(setup.truth.base, setup.z0, setup.equilibrium, rtol=1e-10), n=5, h=100.0)
    runs = []
    for p in (path, fmu_dir / f"{PLANT}.fmu"):
        with FMUPlant(p, values) as plant:
            runs.append(_run(plant, n=5, h=100.0))
    assert np.array_equal(runs[0], core) and np.array_equal(runs[1], core)
    start = {v.name: v.start for v in read_model_description(str(fmu_dir / f"{PLANT}.fmu")).modelVariables}
    assert [start[n] for n in ("srp.enabled", "tide.enabled", "shadow.enabled")] == ["false"] * 3


def test_the_parameters_are_the_configs(built):
    """Names from params.ENVIRONMENT_FIELDS, defaults the build config's, and fmpy validate clean."""
    setup, path, native = built["degree2"]
    want = environment_values(setup.config)
    for p in (path, *native.values()):
        assert validate_fmu(str(p)) == [], p
        md = read_model_description(str(p))
        variables = {v.name: v for v in md.modelVariables}
        for name in ENVIRONMENT_NAMES:
            v = variables[name]
            assert v.causality == "parameter"
            field = name.split("[")[0]
            meaning = next(m for f, _, _, m in ENVIRONMENT_FIELDS if f == field)
            assert meaning in v.description
            start = v.start
            if v.type == "Boolean":
                assert start == ("true" if want[name] else "false")
            else:
                assert float(start) == want[name], name
        assert variables["sun.semi_major_axis_au"].declaredType.unit == "au"
        for name in SUN_INPUT_NAMES:
            assert variables[name].causality == "input"


def _me(path, values: dict, t: float, z: np.ndarray) -> Instance:
    """A native ModelExchange instance at (t, z) with ``values`` and the inputs U."""
    inst = Instance(path, "ModelExchange")
    inst.enter_init(t)
    inst.set({**values, **dict(zip(INPUT_NAMES, U))})
    inst.exit_init()
    inst.set_time(t)
    inst.set_states(z)
    return inst


@pytest.mark.parametrize("field", ["degree2", "ellipsoid"])
@pytest.mark.parametrize("version", [2, 3])
def test_the_native_model_exchange_plant_has_the_forces_and_their_jacobian(built, field, version):
    """At t = 3000 s off z_e: der(z) is the core's eq 9 with the environment (ForcedModel.vector_field_at)
    to round-off, and the environment's part of d der(z)/dz (the directional derivatives with the forces on,
    less those with them off) is the central difference of the core's forced minus unforced vector field
    (error ~h^2) to 1e-6 of each row's largest entry."""
    setup, _, native = built[field]
    truth, t = setup.truth, 3000.0
    z = setup.z0 * (1.0 + 1e-3 * np.linspace(-1.0, 1.0, 18))
    values = plant_values(setup, rtol=RTOL)
    off = {**values, "srp.enabled": False, "tide.enabled": False, "shadow.enabled": False}
    ders = [v.name for v in sorted((v for v in read_model_description(str(native[version])).modelVariables
                                    if v.derivative is not None), key=lambda v: STATE_NAMES.index(v.derivative.name))]
    jac = {}
    for key, p in (("on", values), ("off", off)):
        inst = _me(native[version], p, t, z)
        try:
            if key == "on":
                want = truth.vector_field_at(t, z, U)
                assert np.max(np.abs(inst.get(ders) - want) / np.maximum(np.abs(want), 1e-300)) <= 1e-10
            jac[key] = inst.jacobian(ders, list(STATE_NAMES))
        finally:
            inst.close()

    def forcing(x):
        return truth.vector_field_at(t, x, U) - truth.base.vector_field(x, U)

    diff = np.zeros((18, 18))
    for j in range(18):
        h = 1e-4 * STATE_SCALE[j]
        xp, xm = z.copy(), z.copy()
        xp[j] += h
        xm[j] -= h
        diff[:, j] = (forcing(xp) - forcing(xm)) / (2 * h)
    got = jac["on"] - jac["off"]
    scale = np.maximum(np.abs(diff).max(axis=1, keepdims=True), 1e-300)
    assert np.abs(diff).max() > 0.0
    assert np.max(np.abs(got - diff) / scale) <= 1e-6, np.max(np.abs(got - diff) / scale)


@pytest.mark.parametrize("field", ["degree2", "ellipsoid"])
@pytest.mark.parametrize("version", [2, 3])
def test_the_derivative_by_the_sun_inputs_is_the_difference_of_der(built, field, version):
    """sun.source = 1 with the forces on, at t = 3000 s off z_e, the Sun on the spacecraft's side of the body
    (r'Ds > 0: the shadow's boundary far away) and the inputs not normalised: d der(z)/d(sun_direction,
    sun_distance) (the generated ah_environment_sun_jacobian through the held Sun's normalisation) equals the
    central differences of the FMU's own der(z) and of the core's ForcedModel with that HeldSun.  Steps of
    1e-3 of each input: truncation ~step^2 = 1e-6 of a row's largest entry (bound 1e-5), round-off
    ~eps |der| / step (the FMU's der in a field carries round-off of terms larger than itself: 1e-4 steps
    leave ~2e-6 of it); the FMI 3.0 adjoint is its transpose.  With the Sun from the orbit the inputs
    are unread: 0."""
    setup, _, native = built[field]
    truth, t = setup.truth, 3000.0
    z = setup.z0 * (1.0 + 1e-3 * np.linspace(-1.0, 1.0, 18))
    R = z[12:15]
    r = np.array([z[3:6] @ R, z[6:9] @ R, z[9:12] @ R])   # the asteroid frame
    x = np.array([*(2.5 * (r / np.linalg.norm(r) + np.array([0.3, -0.4, 0.2]))), 1.1 * 1.495978707e11])
    assert x[:3] @ r > 0.5 * np.linalg.norm(x[:3]) * np.linalg.norm(r)   # lit, far from the shadow's edge
    values = {**plant_values(setup, rtol=RTOL), "sun.source": 1}
    inst = _me(native[version], {**values, **dict(zip(SUN_INPUT_NAMES, x))}, t, z)
    try:
        ders = [v.name for v in sorted((v for v in inst.md.modelVariables if v.derivative is not None),
                                       key=lambda v: STATE_NAMES.index(v.derivative.name))]
        jac = inst.jacobian(ders, list(SUN_INPUT_NAMES))
        if version == 3:
            for i in range(len(ders)):
                seed = np.eye(len(ders))[i]
                assert np.array_equal(inst.adjoint(ders, list(SUN_INPUT_NAMES), seed), jac[i])
        steps = 1e-3 * np.abs(x)
        fmu, core = np.zeros((18, 4)), np.zeros((18, 4))
        for k, h in enumerate(steps):
            got = []
            for sign in (1.0, -1.0):
                xk = x.copy()
                xk[k] += sign * h
                inst.set({SUN_INPUT_NAMES[k]: float(xk[k])})
                got.append((inst.get(ders), replace(truth, ephemeris=HeldSun(xk[:3], xk[3])).vector_field_at(t, z, U)))
            inst.set({SUN_INPUT_NAMES[k]: float(x[k])})
            fmu[:, k] = (got[0][0] - got[1][0]) / (2 * h)
            core[:, k] = (got[0][1] - got[1][1]) / (2 * h)
        magnitude = np.abs(inst.get(ders))
    finally:
        inst.close()
    assert np.abs(core).max() > 0.0
    bound = 1e-5 * np.abs(core).max(axis=1, keepdims=True) + 10 * np.finfo(float).eps * magnitude[:, None] / steps
    assert np.all(np.abs(jac - core) <= bound), np.max(np.abs(jac - core) / bound)
    assert np.all(np.abs(jac - fmu) <= bound), np.max(np.abs(jac - fmu) / bound)
    inst = _me(native[version], {**values, "sun.source": 0}, 0.0, z)
    try:
        ders = [v.name for v in inst.md.modelVariables if v.derivative is not None]
        assert np.all(inst.jacobian(ders, list(SUN_INPUT_NAMES)) == 0.0)
    finally:
        inst.close()


@pytest.mark.parametrize("version", [2, 3])
def test_the_native_plant_holds_the_cores_sun_on_awkward_inputs(built, version):
    """sun.source = 1, the forces on, at t = 3000 s off z_e, the Sun on the lit side: for the inputs c s
    (c tiny, squares in the denormal range, huge; a power of two, exact; one component denormal) der(z)
    is the core's ForcedModel with HeldSun(c s) to round-off (1e-10 of each entry, as the plant's der
    above; not normalising or dropping a component moves SRP's part, 1e-6 of der or more), bit for bit
    der at s when c is a power of two; where HeldSun.set refuses (|s|^2 underflows to 0 or overflows)
    getDerivatives fails with its message."""
    setup, _, native = built["degree2"]
    truth, t = setup.truth, 3000.0
    z = setup.z0 * (1.0 + 1e-3 * np.linspace(-1.0, 1.0, 18))
    R = z[12:15]
    r = np.array([z[3:6] @ R, z[6:9] @ R, z[9:12] @ R])
    s = r / np.linalg.norm(r) + np.array([0.3, -0.4, 0.2])
    d = 1.1 * 1.495978707e11
    values = {**plant_values(setup, rtol=RTOL), "sun.source": 1}
    inst = _me(native[version], values, t, z)
    try:
        ders = [v.name for v in sorted((v for v in inst.md.modelVariables if v.derivative is not None),
                                       key=lambda v: STATE_NAMES.index(v.derivative.name))]

        def der(x):
            inst.set(dict(zip(SUN_INPUT_NAMES, map(float, [*x, d]))))
            return inst.get(ders)

        at_s = der(s)
        for x in (s, 1e-150 * s, 1e-160 * s, 1e150 * s, 2.0 ** -500 * s, s * [1.0, 1.0, 0.0] + [0.0, 0.0, 5e-324]):
            got = der(x)
            want = replace(truth, ephemeris=HeldSun(x, d)).vector_field_at(t, z, U)
            assert np.all(np.abs(got - want) <= 1e-10 * np.abs(want)), (x, np.max(np.abs(got - want) / np.abs(want)))
        assert np.array_equal(der(2.0 ** -500 * s), at_s)
        turned = replace(truth, ephemeris=HeldSun(s + [0.0, 0.0, 1e-6], d)).vector_field_at(t, z, U)
        assert np.any(np.abs(turned - at_s) > 1e2 * 1e-10 * np.abs(at_s))   # the bound sees the Sun
        for x in (1e-170 * s, 1e160 * s):
            with pytest.raises(ValueError) as refused:
                HeldSun(x, d)
            inst.set(dict(zip(SUN_INPUT_NAMES, map(float, [*x, d]))))
            with pytest.raises(FMICallException):
                dx = (ctypes.c_double * 18)()
                (inst.fmu.getDerivatives if version == 2 else inst.fmu.getContinuousStateDerivatives)(dx, 18)
            assert any(str(refused.value) in line for line in inst.log), inst.log
    finally:
        inst.close()


def test_a_bad_force_parameter_is_refused_naming_it(built):
    """The config's rule, with the config's message (params.RULES), by every kind of plant (the native's
    rule table generated from fmu_parameters.PLANT_RULES)."""
    setup, path, native = built["degree2"]
    for p in (path, *native.values()):
        with pytest.raises(ComponentError, match=r"srp\.reflectivity: must be >= 0 and <= 2 \(C_r\), got 3"):
            with FMUPlant(p, {**plant_values(setup), "srp.reflectivity": 3.0}) as plant:
                plant.do_step(0.0, 1.0)


def test_the_sun_inputs_start_from_the_orbit_or_fall_back_on_a_parameter_error_only():
    """fmu_parameters.sun_input_start: the Sun of [sun] at t = 0; invalid [sun] parameters (ParameterError)
    fall back to u at 1 AU (the instance refuses them when built); any other error is not swallowed."""
    from asteroid_hover.core.environment.ephemeris import AU, Ephemeris
    from asteroid_hover.core.fmu_parameters import sun_input_start
    from asteroid_hover.core.params import Config

    p = {**environment_values(Config().with_(sun=KEPLER_SUN)), "omega": 4e-4}
    s, d = Ephemeris(KEPLER_SUN, 4e-4).direction(0.0)
    assert sun_input_start(p) == [*map(float, s), float(d)]
    assert sun_input_start({**p, "sun.eccentricity": 2.0}) == [1.0, 0.0, 0.0, AU]
    with pytest.raises(KeyError):
        sun_input_start({k: v for k, v in p.items() if k != "omega"})
