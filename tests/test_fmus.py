"""The plant and controller FMUs: model-description quality, equality with the
in-process components, state rollback, robustness, isolation and self-containment.

The FMUs are the session's (conftest's ``fmu_dir``: built once, into a temporary directory, with
:func:`asteroid_hover.fmu.build.build_fmus`); instances are driven through fmpy's
``FMU2Slave`` with a logger callback that records every message.
"""

from __future__ import annotations

import json
import math
import os
import shutil
import subprocess
import sys
import textwrap
import venv
import zipfile
from ctypes import byref
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from filelock import FileLock
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
from fmpy.logging import addLoggerProxy
from fmpy.util import fmu_info
from fmpy.validation import validate_fmu

from asteroid_hover.core.components import (CONTROLLER_OUTPUT_NAMES, INPUT_NAMES, PLANT_OUTPUT_NAMES, STATE_SCALE,
                                       ControllerComponent, PlantComponent)
from asteroid_hover.core.controllers import LAW_CODES, HoveringController
from asteroid_hover.core.dynamics import STATE_NAMES, Model
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.core.fmu_parameters import SUN_INPUT_NAMES
from asteroid_hover.fmu.build import fmu_env, variable_table_markdown
from asteroid_hover.core.params import Config, Dissipation, Shaping, Spacecraft, load_config
from asteroid_hover.core.scenarios import initial_state

ROOT = Path(__file__).resolve().parents[1]
PLANT, CONTROLLER = "AsteroidSpacecraft", "HoveringController"
U_TEST = [0.3, -0.2, 0.05, 0.01, 0.02, -0.015]  # T [N m], F [N]

# --------------------------------------------------------------------------- logging
LOG: list[tuple[str, int, str]] = []


def _logger(env, instance, status, category, message):
    LOG.append((instance.decode(), int(status), message.decode(errors="replace")))


CALLBACKS = fmi2CallbackFunctions()
CALLBACKS.logger = fmi2CallbackLoggerTYPE(_logger)
CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(byref(CALLBACKS))


def messages(instance: str, min_status: int = 0) -> list[str]:
    return [m for i, s, m in LOG if i == instance and s >= min_status]


_COUNTER = [0]


class Instance:
    """One FMU instance through fmpy's FMU2Slave (the calls a co-simulation master makes)."""

    def __init__(self, fmu: dict, name: str | None = None):
        _COUNTER[0] += 1
        self.name = name or f"{fmu['md'].modelName}_{_COUNTER[0]}"
        self.md = fmu["md"]
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.vr = {n: v.valueReference for n, v in self.vars.items()}
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=fmu["dir"],
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=self.name)
        self.fmu.instantiate(loggingOn=True, callbacks=CALLBACKS)
        self.t = 0.0

    def set(self, **values):
        for name, value in values.items():
            name = _unmangle(name)
            kind = self.vars[name].type
            vr = [self.vr[name]]
            if kind == "Real":
                self.fmu.setReal(vr, [float(value)])
            elif kind == "Integer":
                self.fmu.setInteger(vr, [int(value)])
            else:
                self.fmu.setBoolean(vr, [bool(value)])

    def set_reals(self, names, values):
        self.fmu.setReal([self.vr[n] for n in names], [float(v) for v in values])

    def get(self, names) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def init(self, start: float = 0.0, **params):
        self.fmu.setupExperiment(startTime=start)
        self.fmu.enterInitializationMode()
        self.set(**params)
        self.fmu.exitInitializationMode()
        self.t = start
        return self

    def step(self, h: float):
        self.fmu.doStep(self.t, h)
        self.t += h

    def close(self):
        try:
            self.fmu.terminate()
        finally:
            self.fmu.freeInstance()


def _unmangle(name: str) -> str:
    """Keyword-friendly names: Pi0_1 -> Pi0[1], damping_w_2 -> damping_w[2]."""
    head, _, tail = name.rpartition("_")
    return f"{head}[{tail}]" if head and tail.isdigit() else name


# --------------------------------------------------------------------------- fixtures
@pytest.fixture(scope="session")
def built(fmu_dir):
    """The session's pythonfmu FMUs (conftest's ``fmu_dir``, built once by build_fmus): {model: path}."""
    paths = {p.stem: p for p in fmu_dir.glob("*.fmu")}
    assert set(paths) == {PLANT, CONTROLLER}
    return paths


@pytest.fixture(scope="session")
def fmus(built):
    data = {}
    for name, path in built.items():
        data[name] = {"path": path, "md": read_model_description(str(path)), "dir": extract(str(path))}
    yield data
    for d in data.values():
        shutil.rmtree(d["dir"], ignore_errors=True)


@pytest.fixture
def instances(fmus):
    created = []

    def make(which: str, name: str | None = None) -> Instance:
        inst = Instance(fmus[which], name)
        created.append(inst)
        return inst

    yield make
    for inst in created:
        try:
            inst.close()
        except Exception:
            pass


@pytest.fixture(scope="module")
def paper():
    config = Config()
    model = Model(config.asteroid, config.spacecraft)
    eq = find_equilibrium(config, model)
    return config, model, eq


@pytest.mark.parametrize("models", [("Plant",), (), PLANT])
def test_an_unknown_model_is_refused_naming_the_field(models, tmp_path):
    """build_fmus's ``models``: one line naming the field and the rule, before anything is built."""
    from asteroid_hover.fmu.build import build_fmus

    with pytest.raises(ValueError, match=rf"^models: must be a non-empty list of {PLANT}, {CONTROLLER}, got ") as info:
        build_fmus(tmp_path / "out", models=models)
    assert "\n" not in str(info.value) and not any(tmp_path.iterdir())


# --------------------------------------------------------------------------- model description
@pytest.mark.parametrize("name", [PLANT, CONTROLLER])
def test_validate_has_no_problems(built, name):
    assert validate_fmu(str(built[name])) == []


@pytest.mark.parametrize("name", [PLANT, CONTROLLER])
def test_model_description_quality(built, name):
    md = read_model_description(str(built[name]), validate=True)
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate
    assert float(md.defaultExperiment.startTime) == 0.0
    assert float(md.defaultExperiment.stopTime) == 2e5 and float(md.defaultExperiment.stepSize) == 1.0
    units = {u.name for u in md.unitDefinitions}
    for v in md.modelVariables:
        assert v.description, v.name
        assert v.variability in ("fixed", "continuous"), v.name
        if v.type == "Real":
            assert v.declaredType is not None and v.declaredType.unit in units, v.name
        if v.causality in ("parameter", "input"):
            assert v.start is not None, v.name
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert {u.variable.name for u in md.outputs} == {v.name for v in outputs}
    assert {u.variable.name for u in md.initialUnknowns} == {v.name for v in outputs}
    with zipfile.ZipFile(built[name]) as z:
        doc = z.read("documentation/index.html").decode()
    for v in md.modelVariables:
        assert f"<code>{v.name}</code>" in doc


@pytest.mark.parametrize("name", [PLANT, CONTROLLER])
def test_model_structure_is_the_observed_one(built, name):
    """The pythonfmu FMUs' ModelStructure (from the same dependency data as the native FMUs'; the
    slaves run the same functions) against the FMUs themselves, as tests/test_fmu_structure.py
    checks the native ones: every known perturbed, observed == declared."""
    from test_fmu_structure import _declared, check_structure

    check_structure(built[name], name)
    md = read_model_description(str(built[name]))
    initial = _declared(md, "initialUnknowns")
    outputs = _declared(md, "outputs")
    if name == PLANT:  # no direct feedthrough; the initial outputs neither on T, F nor on the integrator
        assert all(deps == {} for deps in outputs.values())
        for deps in initial.values():
            assert not set(deps) & (set(INPUT_NAMES) | {"rtol", "max_step", "min_step"})
    else:  # law 3's observers start from the measurement: T and F do not depend on their gains then
        assert not set(initial["T[1]"]) & {"observer_l1", "dob_force"}
        assert set(STATE_NAMES) <= set(initial["energy_error"]) and set(STATE_NAMES) <= set(outputs["T[1]"])
        assert not set(initial["energy_error"]) & {"law", "eta13_base", "max_torque", "damping_w[1]"}


@pytest.mark.parametrize("name", [PLANT, CONTROLLER])
def test_every_angle_is_in_degrees_and_says_so(fmus, name):
    """One unit for every angle a user reads or gives (the CLI, the CSV, [initial] rotation_deg):
    degrees, with names ending in _deg; radians appear only in rates (rad/s)."""
    md = fmus[name]["md"]
    for v in md.modelVariables:
        unit = v.unit or (v.declaredType.unit if v.declaredType is not None else None)
        quantity = v.declaredType.quantity if v.declaredType is not None else None
        assert unit != "rad", v.name
        if quantity == "Angle":
            assert unit == "deg" and ("_deg[" in v.name or v.name.endswith("_deg")), v.name
    assert {u.name: u.baseUnit.factor for u in md.unitDefinitions}.get("deg", math.pi / 180) == pytest.approx(
        math.pi / 180, rel=1e-15)


def test_attitude_error_deg_is_the_rotation_angle_in_degrees(instances):
    """z0 = z_e rotated by the rotation vector rotation_deg (eq 67): its attitude error is |rotation_deg|."""
    plant = instances(PLANT).init(**{"rotation_deg[1]": 3.0, "rotation_deg[2]": 0.0, "rotation_deg[3]": 4.0})
    # 2 asin of the chord formula in float64: ~1e-15 relative; 1e-12 leaves room
    assert plant.get(["attitude_error_deg"])[0] == pytest.approx(5.0, rel=1e-12)


def test_fmpy_info_shows_units_and_descriptions(built):
    info = fmu_info(str(built[PLANT]))
    assert "N.m" in info and "kg.m/s" in info and "control torque T" in info
    info = fmu_info(str(built[CONTROLLER]))
    assert "N.m.s" in info and "energy_error" in info and "modified energy" in info


def test_interface_names_and_paper_defaults(fmus):
    plant = {v.name: v for v in fmus[PLANT]["md"].modelVariables}
    ctrl = {v.name: v for v in fmus[CONTROLLER]["md"].modelVariables}
    physical = ["mu", "c20", "c22", "radius", "omega", "mass", "Ixx", "Iyy", "Izz"]
    blocks = ("Pi", "alpha", "beta", "gamma", "R", "P")
    for n in physical + [f"{b}0[{i}]" for b in blocks for i in (1, 2, 3)] + ["rtol", "max_step"]:
        assert plant[n].causality == "parameter", n
    assert [n for n, v in plant.items() if v.causality == "input"] == [*INPUT_NAMES, *SUN_INPUT_NAMES]
    assert [n for n, v in plant.items() if v.causality == "output"] == list(PLANT_OUTPUT_NAMES)
    gains = ["eta2", "eta3", "eta6", "eta10", "eta11", "eta12", "eta5", "eta9"]   # the loop's, with the roll gains
    for n in physical + gains + ["law", "eta13_base", "eta13_growth", "eta13_time", "epsilon", "max_torque",
                                 "max_force"]:
        assert ctrl[n].causality == "parameter", n
    assert ctrl["law"].type == "Integer" and ctrl["law"].start == "1"
    assert [n for n, v in ctrl.items() if v.causality == "input"] == list(STATE_NAMES)
    assert [n for n, v in ctrl.items() if v.causality == "output"] == list(CONTROLLER_OUTPUT_NAMES)
    # Defaults are the paper's case (models/paper.toml, eqs 62-67).
    cfg = load_config(ROOT / "models" / "paper.toml")
    expect = {"mu": cfg.asteroid.mu, "c20": cfg.asteroid.c20, "c22": cfg.asteroid.c22,
              "radius": cfg.asteroid.radius, "omega": cfg.asteroid.omega, "mass": cfg.spacecraft.mass,
              "Ixx": cfg.spacecraft.inertia[0], "Iyy": cfg.spacecraft.inertia[1], "Izz": cfg.spacecraft.inertia[2]}
    for n, value in expect.items():
        assert float(plant[n].start) == pytest.approx(value, rel=1e-12), n
        assert float(ctrl[n].start) == pytest.approx(value, rel=1e-12), n
    for n in gains:
        assert float(ctrl[n].start) == cfg.shaping.eta(int(n[3:])), n
    d = cfg.dissipation
    assert LAW_CODES[d.law] == int(ctrl["law"].start)
    for n in ("eta13_base", "eta13_growth", "eta13_time", "epsilon"):
        assert float(ctrl[n].start) == getattr(d, n), n
    for i in range(3):
        assert float(plant[f"rotation_deg[{i + 1}]"].start) == cfg.initial.rotation_deg[i]
        assert float(plant[f"position_offset[{i + 1}]"].start) == cfg.initial.position_offset[i]


def test_docs_tables_are_generated_from_the_model_descriptions(built):
    doc = (ROOT / "docs" / "fmus.md").read_text(encoding="utf-8")
    for name in (PLANT, CONTROLLER):
        assert variable_table_markdown(built[name]) in doc, (
            f"docs/fmus.md is out of date for {name}: run "
            "asteroid-hover build-fmus --out build/fmus --docs docs/fmus.md")


def test_bundle_is_isolated_and_minimal(built, fmus, instances):
    bundles = set()
    for name in (PLANT, CONTROLLER):
        with zipfile.ZipFile(built[name]) as z:
            names = z.namelist()
        pkgs = {n.split("/")[1] for n in names if n.startswith("resources/asteroid_hover_")}
        assert len(pkgs) == 1
        bundles |= pkgs
        pkg = pkgs.pop()
        assert f"resources/{pkg}/components.py" in names
        assert not any(n.endswith(("cli.py", "plots.py", "fmu_build.py", "cosim.py")) for n in names)
    assert len(bundles) == 1, "plant and controller must share one bundled copy"
    import asteroid_hover
    host = sys.modules["asteroid_hover"]
    plant = instances(PLANT).init()
    ctrl = instances(CONTROLLER).init()
    plant.get(["R[1]"])
    ctrl.get(["T[1]"])
    name = bundles.pop()
    bundle = sys.modules[name]
    assert sys.modules["asteroid_hover"] is host is asteroid_hover
    # The bundle runs from an extracted FMU's resources/ (this test's extraction, or an earlier
    # one of the same build in this process: same content hash, same code), never the host's copy.
    bundle_file = Path(bundle.__file__).resolve()
    assert bundle_file.parent.name == name and bundle_file.parent.parent.name == "resources"
    assert not bundle_file.is_relative_to(Path(asteroid_hover.__file__).resolve().parent)


# --------------------------------------------------------------------------- equality with the components
@pytest.mark.parametrize("h", [1.0, 10.0])
def test_plant_do_step_equals_in_process(instances, paper, h):
    config, model, eq = paper
    fmu = instances(PLANT).init()
    z0 = fmu.get(STATE_NAMES)
    np.testing.assert_array_equal(z0, initial_state(config, eq))  # eq 67 offsets
    comp = PlantComponent(model, z0, eq, rtol=1e-10)
    ref0 = comp.outputs()
    np.testing.assert_allclose(fmu.get(PLANT_OUTPUT_NAMES), [ref0[n] for n in PLANT_OUTPUT_NAMES],
                               rtol=1e-12, atol=1e-15)
    fmu.set_reals(INPUT_NAMES, U_TEST)
    comp.set_inputs(U_TEST)
    for _ in range(3):
        fmu.step(h)
        comp.do_step(comp.time, h)
    z_fmu, z_ref = fmu.get(STATE_NAMES), comp.state
    assert np.max(np.abs(z_fmu - z_ref) / STATE_SCALE) <= 1e-9
    np.testing.assert_allclose(z_fmu, z_ref, rtol=1e-9, atol=1e-9 * 1e-3)
    ref = comp.outputs()
    np.testing.assert_allclose(fmu.get(PLANT_OUTPUT_NAMES), [ref[n] for n in PLANT_OUTPUT_NAMES],
                               rtol=1e-9, atol=1e-12)


def test_plant_explicit_initial_state(instances, paper):
    config, model, eq = paper
    # Perturb Pi, R and P only: the attitude triad must stay on the Casimir manifold (eq 5).
    z0 = initial_state(config, eq) + 1e-3 * np.arange(18) * np.r_[np.ones(3), np.zeros(9), np.ones(6)]
    fmu = instances(PLANT).init(use_offsets=False, **{f"{n.replace('[', '0[')}": v for n, v in zip(STATE_NAMES, z0)})
    np.testing.assert_array_equal(fmu.get(STATE_NAMES), z0)


def test_plant_explicit_initial_state_off_the_casimir_manifold_is_rejected(instances, paper):
    """|alpha| = 2 is no attitude: the plant refuses it at initialisation, like `simulate`."""
    config, model, eq = paper
    z0 = initial_state(config, eq)
    z0[3:6] *= 2.0
    fmu = instances(PLANT).init(use_offsets=False, **{f"{n.replace('[', '0[')}": v for n, v in zip(STATE_NAMES, z0)})
    assert "initial.state: off the Casimir manifold" in messages(fmu.name, min_status=3)[0]
    with pytest.raises(FMICallException):
        fmu.step(1.0)


def _random_states(eq, n, seed=7):
    rng = np.random.default_rng(seed)
    scale = np.r_[[10.0] * 3, [0.05] * 9, [50.0] * 3, [5.0] * 3]
    return eq.z_e + scale * rng.standard_normal((n, 18))


@pytest.mark.parametrize("law", ["none", "paper", "damping"])
def test_controller_outputs_equal_the_controller_functions(instances, paper, law):
    config, model, eq = paper
    cfg = load_config(ROOT / "models" / "paper.toml")
    ctrl = HoveringController(model, eq, cfg.shaping, Dissipation(law=law))
    comp = ControllerComponent(ctrl)
    fmu = instances(CONTROLLER).init(law=LAW_CODES[law])
    for t_next in (0.0, 2.5e4, 1.3e5):
        if t_next > fmu.t:
            fmu.step(t_next - fmu.t)
        for z in _random_states(eq, 10, seed=int(t_next)):
            fmu.set_reals(STATE_NAMES, z)
            out = fmu.get(CONTROLLER_OUTPUT_NAMES)
            u = ctrl.control(t_next, z)
            np.testing.assert_allclose(out[:6], u, rtol=1e-12, atol=1e-12 * max(1.0, np.abs(u).max()))
            assert out[6] == pytest.approx(float(ctrl.energy_error(z)), rel=1e-12, abs=1e-9)
            comp.set_inputs(z)
            ref = comp.outputs(t_next)
            np.testing.assert_allclose(out, [ref[n] for n in CONTROLLER_OUTPUT_NAMES], rtol=1e-12, atol=1e-15)


def test_controller_actuator_limits_and_gains(instances, paper):
    config, model, eq = paper
    fmu = instances(CONTROLLER).init(max_torque=0.5, max_force=0.01, law=2, eta10=0.02)
    ctrl = HoveringController(model, eq, Shaping.from_etas(eta2=1e-4, eta3=1e-4, eta6=1e-4, eta10=0.02,
                                                           eta11=1e-4, eta12=1e-4),
                              Dissipation(law="damping"), max_torque=0.5, max_force=0.01)
    for z in _random_states(eq, 5):
        fmu.set_reals(STATE_NAMES, z)
        out = fmu.get(CONTROLLER_OUTPUT_NAMES)
        assert np.linalg.norm(out[:3]) <= 0.5 * (1 + 1e-12) and np.linalg.norm(out[3:6]) <= 0.01 * (1 + 1e-12)
        np.testing.assert_allclose(out[:6], ctrl.control(0.0, z), rtol=1e-12, atol=1e-15)


# --------------------------------------------------------------------------- FMU state
def test_plant_rollback_replays_identically(instances, fmus):
    fmu = instances(PLANT).init()
    fmu.set_reals(INPUT_NAMES, U_TEST)
    fmu.step(1.0)
    saved = fmu.fmu.getFMUstate()
    t = fmu.t
    fmu.step(1.0)
    first = fmu.get(PLANT_OUTPUT_NAMES)
    # predictor-corrector use: roll back, step with other inputs, roll back again, replay
    fmu.fmu.setFMUstate(saved)
    fmu.t = t
    fmu.set_reals(INPUT_NAMES, [0.0] * 6)
    fmu.step(1.0)
    assert not np.array_equal(fmu.get(PLANT_OUTPUT_NAMES), first)
    fmu.fmu.setFMUstate(saved)
    fmu.t = t
    assert np.array_equal(fmu.get(INPUT_NAMES), U_TEST)  # inputs are part of the state
    fmu.step(1.0)
    assert np.array_equal(fmu.get(PLANT_OUTPUT_NAMES), first)

    # serialise, deserialise into a fresh instance with the same parameters, replay
    blob = fmu.fmu.serializeFMUstate(saved)
    json.loads(bytes(blob).decode())  # the serialised form is plain JSON
    other = instances(PLANT).init()
    restored = other.fmu.deSerializeFMUstate(blob)
    other.fmu.setFMUstate(restored)
    other.t = t
    other.step(1.0)
    assert np.array_equal(other.get(PLANT_OUTPUT_NAMES), first)
    for inst, state in ((fmu, saved), (other, restored)):
        inst.fmu.freeFMUstate(state)


def test_controller_rollback(instances, paper):
    config, model, eq = paper
    fmu = instances(CONTROLLER).init()
    z = _random_states(eq, 1)[0]
    fmu.set_reals(STATE_NAMES, z)
    at0 = fmu.get(CONTROLLER_OUTPUT_NAMES)
    saved = fmu.fmu.getFMUstate()
    fmu.step(5e4)
    later = fmu.get(CONTROLLER_OUTPUT_NAMES)
    assert not np.array_equal(later, at0)  # eta13(t) grew
    fmu.fmu.setFMUstate(saved)
    assert np.array_equal(fmu.get(CONTROLLER_OUTPUT_NAMES), at0)
    blob = fmu.fmu.serializeFMUstate(saved)
    fmu.fmu.setFMUstate(fmu.fmu.deSerializeFMUstate(blob))
    fmu.t = 0.0
    fmu.step(5e4)
    assert np.array_equal(fmu.get(CONTROLLER_OUTPUT_NAMES), later)


def test_robust_controller_states_roll_back(instances, paper):
    """Law 3: the observers' states are in getFMUstate/setFMUstate and its serialisation, bit for bit,
    and doStep integrates them as the in-process component does."""
    config, model, eq = paper
    cfg = load_config(ROOT / "models" / "paper.toml")
    comp = ControllerComponent(HoveringController(model, eq, cfg.shaping, replace(cfg.dissipation, law="robust")))
    fmu = instances(CONTROLLER).init(law=LAW_CODES["robust"])
    zs = _random_states(eq, 3, seed=11)
    outs = []
    for k, z in enumerate(zs):
        fmu.set_reals(STATE_NAMES, z)
        comp.set_inputs(z)
        out = fmu.get(CONTROLLER_OUTPUT_NAMES)
        # same arithmetic in the FMU's bundled copy of the core: equal to round-off
        np.testing.assert_allclose(out[:6], comp.read_outputs(fmu.t), rtol=1e-12, atol=1e-15)
        if k == 0:
            saved = fmu.fmu.getFMUstate()
            blob = fmu.fmu.serializeFMUstate(saved)
        fmu.step(100.0)
        comp.do_step(100.0 * k, 100.0)
        outs.append(fmu.get(CONTROLLER_OUTPUT_NAMES))
    for blob_or_state in (saved, fmu.fmu.deSerializeFMUstate(blob)):
        fmu.fmu.setFMUstate(blob_or_state)
        fmu.t = 0.0
        for k, z in enumerate(zs):
            fmu.set_reals(STATE_NAMES, z)
            fmu.step(100.0)
            assert np.array_equal(fmu.get(CONTROLLER_OUTPUT_NAMES), outs[k])
    assert not np.array_equal(outs[0], outs[1])


# --------------------------------------------------------------------------- robustness
BAD_PARAMETERS = [
    (PLANT, {"mass": -1.0}, "spacecraft.mass"),
    (PLANT, {"Ixx": 1e6}, "triangle inequality"),
    (PLANT, {"c20": 10.0}, "no relative equilibrium"),
    (PLANT, {"rtol": 0.0}, "rtol"),
    (PLANT, {"axis": 7}, "axis"),
    (CONTROLLER, {"mass": -1.0}, "spacecraft.mass"),
    (CONTROLLER, {"Izz": 1e6}, "triangle inequality"),
    (CONTROLLER, {"axis": 2}, "no relative equilibrium"),  # none on +v for the paper's asteroid
    (CONTROLLER, {"law": 5}, "law"),
    (CONTROLLER, {"eta13_base": 0.5}, "eta13_base"),
]


@pytest.mark.parametrize("which,params,reason", BAD_PARAMETERS,
                         ids=[f"{w[:5]}-{next(iter(p))}" for w, p, _ in BAD_PARAMETERS])
def test_bad_parameter_gives_error_log_and_discard(instances, which, params, reason):
    fmu = instances(which).init(**params)
    errors = messages(fmu.name, min_status=3)
    assert errors and reason in errors[0], LOG[-3:]
    outputs = PLANT_OUTPUT_NAMES if which == PLANT else CONTROLLER_OUTPUT_NAMES
    # No value: the outputs read as 0 (never NaN with fmi2OK), with an Error line naming them.
    assert np.all(fmu.get(outputs) == 0.0)
    assert "no finite value" in messages(fmu.name, min_status=3)[-1]
    with pytest.raises(FMICallException) as exc:
        fmu.step(1.0)
    assert exc.value.status == 2  # fmi2Discard
    assert reason in messages(fmu.name, min_status=3)[-1]
    # the host is alive and a good instance still runs
    good = instances(which).init()
    good.step(1.0)
    assert np.all(np.isfinite(good.get(outputs)))


def test_plant_nan_input_discards_the_step(instances):
    fmu = instances(PLANT).init()
    fmu.step(1.0)
    before = fmu.get(STATE_NAMES)
    fmu.set(**{"T[2]": math.nan})
    with pytest.raises(FMICallException) as exc:
        fmu.fmu.doStep(fmu.t, 1.0)
    assert exc.value.status == 2
    last = messages(fmu.name, min_status=3)[-1]
    assert "non-finite" in last and "T[2]" in last
    assert np.array_equal(fmu.get(STATE_NAMES), before)  # state kept at the last good time
    fmu.set(**{"T[2]": 0.0})
    fmu.step(1.0)
    assert np.all(np.isfinite(fmu.get(STATE_NAMES)))


def test_controller_non_finite_input(instances):
    fmu = instances(CONTROLLER).init()
    fmu.set(**{"R[1]": math.inf})
    assert np.all(fmu.get(CONTROLLER_OUTPUT_NAMES) == 0.0)  # read as 0 with an Error line, never NaN
    assert any("non-finite input R[1]" in m for m in messages(fmu.name, min_status=3)[-2:])
    with pytest.raises(FMICallException) as exc:
        fmu.fmu.doStep(0.0, 1.0)
    assert exc.value.status == 2


def test_plant_integration_failure_is_a_discard(instances):
    fmu = instances(PLANT).init(min_step=0.5, rtol=1e-14)
    fmu.set_reals(INPUT_NAMES, [1e3, 0, 0, 0, 0, 0])
    with pytest.raises(FMICallException) as exc:
        fmu.fmu.doStep(0.0, 100.0)
    assert exc.value.status == 2
    assert "integration failed" in messages(fmu.name, min_status=3)[-1]


# --------------------------------------------------------------------------- several instances
def test_several_instances_are_independent(instances, paper, fmus):
    config, model, eq = paper
    masses = (5000.0, 6500.0)
    plants = [instances(PLANT).init(mass=m, **{"rotation_deg[3]": 5.0 * (i + 1)}) for i, m in enumerate(masses)]
    ctrls = [instances(CONTROLLER).init(mass=m, law=code) for m, code in zip(masses, (1, 2))]
    # a third plant from a second extraction of the same FMU
    second = {"md": fmus[PLANT]["md"], "dir": extract(str(fmus[PLANT]["path"]))}
    try:
        plants.append(Instance(second).init(mass=masses[0], **{"rotation_deg[3]": 5.0}))
        refs = []
        for i, m in enumerate(masses + masses[:1]):
            cfg = Config(spacecraft=Spacecraft(mass=m, inertia=config.spacecraft.inertia))
            mdl = Model(cfg.asteroid, cfg.spacecraft)
            e = find_equilibrium(cfg, mdl)
            z0 = plants[i].get(STATE_NAMES)
            plant = PlantComponent(mdl, z0, e, rtol=1e-10)
            law = ("paper", "damping", "paper")[i]
            ctrl = HoveringController(mdl, e, load_config(ROOT / "models" / "paper.toml").shaping, Dissipation(law=law))
            refs.append((plant, ctrl))
        pairs = [(plants[0], ctrls[0]), (plants[1], ctrls[1]), (plants[2], ctrls[0])]
        for k in range(5):  # interleaved closed loops (the third reuses controller 0 as a pure function)
            for i, (p, c) in enumerate(pairs):
                z = p.get(STATE_NAMES)
                c.set_reals(STATE_NAMES, z)
                u = c.get(INPUT_NAMES)
                plant, ctrl = refs[i]
                np.testing.assert_allclose(u, ctrl.control(p.t, z), rtol=1e-12, atol=1e-15)
                p.set_reals(INPUT_NAMES, u)
                plant.set_inputs(u)
                p.step(1.0)
                plant.do_step(plant.time, 1.0)
                np.testing.assert_array_equal(p.get(STATE_NAMES), plant.state)
            for c in ctrls:
                c.step(1.0)
        assert not np.array_equal(plants[0].get(STATE_NAMES), plants[1].get(STATE_NAMES))
        np.testing.assert_array_equal(plants[0].get(STATE_NAMES), plants[2].get(STATE_NAMES))
    finally:
        plants[2].close()
        shutil.rmtree(second["dir"], ignore_errors=True)


def test_fmpy_simulate_fmu_reaches_the_stop_time(built):
    from fmpy import simulate_fmu

    result = simulate_fmu(str(built[PLANT]), stop_time=20.0, output_interval=5.0, step_size=1.0,
                          output=["R[1]", "position_error"])
    assert result["time"][-1] == pytest.approx(20.0)
    assert np.all(np.isfinite(result["R[1]"]))
    bad = simulate_fmu(str(built[PLANT]), stop_time=20.0, step_size=1.0, start_values={"mass": -1.0},
                       output=["R[1]"])
    assert bad["time"][-1] < 20.0  # discarded: fmpy stops early without raising


# --------------------------------------------------------------------------- self-contained at run time
CLOSED_LOOP_SCRIPT = textwrap.dedent(r'''
    import json, shutil, sys
    for name in ("asteroid_hover", "pythonfmu"):
        try:
            __import__(name)
        except ImportError:
            pass
        else:
            raise SystemExit(f"{name} must not be importable in this environment")
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    plant_path, ctrl_path, n = sys.argv[1], sys.argv[2], int(sys.argv[3])
    def load(path, name):
        md = read_model_description(path)
        d = extract(path)
        f = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                      instanceName=name)
        f.instantiate(loggingOn=True)
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
        f.exitInitializationMode()
        return f, {v.name: v.valueReference for v in md.modelVariables}, d
    plant, pv, d1 = load(plant_path, "plant")
    ctrl, cv, d2 = load(ctrl_path, "controller")
    states = [n for n in pv if n.split("[")[0] in ("Pi", "alpha", "beta", "gamma", "R", "P")]
    inputs = ["T[1]", "T[2]", "T[3]", "F[1]", "F[2]", "F[3]"]
    t = 0.0
    for k in range(n):
        z = plant.getReal([pv[s] for s in states])
        ctrl.setReal([cv[s] for s in states], z)
        u = ctrl.getReal([cv[i] for i in inputs])
        plant.setReal([pv[i] for i in inputs], u)
        plant.doStep(t, 1.0)
        ctrl.doStep(t, 1.0)
        t += 1.0
    z = plant.getReal([pv[s] for s in states])
    bundle = sorted(m for m in sys.modules if m.startswith("asteroid_hover_"))[0]
    print(json.dumps({"t": t, "z": z, "states": states, "bundle_file": sys.modules[bundle].__file__}))
    for f in (plant, ctrl):
        f.terminate()
        f.freeInstance()
    shutil.rmtree(d1, ignore_errors=True)
    shutil.rmtree(d2, ignore_errors=True)
    # a normal exit: pythonfmu's teardown at exit is made safe by the slaves (docs/fmus.md)
''')


def _closed_loop_in_process(fmus, n):
    plant = Instance(fmus[PLANT]).init()
    ctrl = Instance(fmus[CONTROLLER]).init()
    try:
        for _ in range(n):
            ctrl.set_reals(STATE_NAMES, plant.get(STATE_NAMES))
            plant.set_reals(INPUT_NAMES, ctrl.get(INPUT_NAMES))
            plant.step(1.0)
            ctrl.step(1.0)
        return plant.get(STATE_NAMES)
    finally:
        plant.close()
        ctrl.close()


def _fresh_venv() -> Path:
    """A venv with only numpy, scipy and fmpy (pip from PyPI), cached under build/; made under a file
    lock beside it, so that suites run at once in one checkout make it once and never use it half made."""
    path = ROOT / "build" / f"fresh-venv-py{sys.version_info.major}{sys.version_info.minor}"
    python = path / "bin" / "python"
    ok = path / ".complete"
    path.parent.mkdir(parents=True, exist_ok=True)
    with FileLock(path.with_name(path.name + ".lock")):
        if ok.is_file() and python.exists():
            return python
        shutil.rmtree(path, ignore_errors=True)
        try:
            venv.EnvBuilder(with_pip=True, clear=True).create(path)
            proc = subprocess.run([str(python), "-m", "pip", "install", "--quiet", "--disable-pip-version-check",
                                   "numpy", "scipy", "fmpy"], capture_output=True, text=True, timeout=900)
        except (OSError, subprocess.SubprocessError) as exc:
            pytest.fail(f"cannot create a fresh venv with numpy, scipy and fmpy: {exc}")
        if proc.returncode != 0:  # PyPI is reachable wherever the suite runs: a failure is a failure
            pytest.fail("cannot create a fresh venv with numpy, scipy and fmpy (pip failed):\n" + proc.stderr[-2000:])
        ok.write_text("numpy scipy fmpy\n")
    return python


@pytest.mark.slow
@pytest.mark.timeout(1200)
def test_fmus_run_in_a_fresh_venv_with_only_numpy_scipy_fmpy(built, fmus, tmp_path):
    python = _fresh_venv()
    script = tmp_path / "closed_loop.py"
    script.write_text(CLOSED_LOOP_SCRIPT)
    n = 20
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "VIRTUAL_ENV")}
    proc = subprocess.run([str(python), str(script), str(built[PLANT]), str(built[CONTROLLER]), str(n)],
                          capture_output=True, text=True, timeout=600, cwd=tmp_path, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    result = json.loads(proc.stdout.strip().splitlines()[-1])
    assert result["t"] == n and result["states"] == list(STATE_NAMES)
    assert "resources" in result["bundle_file"]
    np.testing.assert_allclose(result["z"], _closed_loop_in_process(fmus, n), rtol=1e-12, atol=1e-12)


NATIVE_HOST = r'''
#include <dlfcn.h>
#include <stdarg.h>
#include <stdio.h>
#include <stdlib.h>
typedef void *fmi2Component;
typedef struct {
    void (*logger)(void *, const char *, int, const char *, const char *, ...);
    void *(*allocateMemory)(size_t, size_t);
    void (*freeMemory)(void *);
    void (*stepFinished)(void *, int);
    void *componentEnvironment;
} fmi2CallbackFunctions;
static void logger(void *env, const char *name, int status, const char *cat, const char *msg, ...) {
    printf("log %d %s\n", status, msg);
}
#define LOAD(T, name) T name = (T)dlsym(lib, #name); if (!name) { printf("missing %s\n", #name); return 2; }
typedef fmi2Component (*inst_t)(const char *, int, const char *, const char *, const fmi2CallbackFunctions *, int, int);
typedef int (*setup_t)(fmi2Component, int, double, double, int, double);
typedef int (*mode_t_)(fmi2Component);
typedef int (*step_t)(fmi2Component, double, double, int);
typedef int (*get_t)(fmi2Component, const unsigned int *, size_t, double *);
typedef void (*free_t)(fmi2Component);
int main(int argc, char **argv) {
    /* argv: library, guid, resource URI, value reference of R[1] */
    void *lib = dlopen(argv[1], RTLD_NOW | RTLD_LOCAL);
    if (!lib) { printf("dlopen failed: %s\n", dlerror()); return 3; }
    LOAD(inst_t, fmi2Instantiate) LOAD(setup_t, fmi2SetupExperiment) LOAD(mode_t_, fmi2EnterInitializationMode)
    LOAD(mode_t_, fmi2ExitInitializationMode) LOAD(step_t, fmi2DoStep) LOAD(get_t, fmi2GetReal)
    LOAD(mode_t_, fmi2Terminate) LOAD(free_t, fmi2FreeInstance)
    fmi2CallbackFunctions cb = {logger, calloc, free, NULL, NULL};
    fmi2Component c = fmi2Instantiate("native", 1, argv[2], argv[3], &cb, 0, 1);
    if (!c) { printf("instantiate failed\n"); return 4; }
    if (fmi2SetupExperiment(c, 0, 0.0, 0.0, 0, 0.0) || fmi2EnterInitializationMode(c) || fmi2ExitInitializationMode(c))
        return 5;
    unsigned int vr = (unsigned int)atoi(argv[4]);
    double t = 0.0, x = 0.0;
    for (int k = 0; k < 10; k++, t += 1.0)
        if (fmi2DoStep(c, t, 1.0, 1)) { printf("doStep failed\n"); return 6; }
    fmi2GetReal(c, &vr, 1, &x);
    printf("R1 %.17g\n", x);
    fmi2Terminate(c);
    fmi2FreeInstance(c);
    return 0;
}
'''


def _env_from_fmu_env() -> dict[str, str]:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME", "LD_PRELOAD")}
    for line in fmu_env().splitlines():
        if line.startswith("export "):
            key, _, value = line[len("export "):].partition("=")
            env[key] = value
    return env


@pytest.mark.skipif(shutil.which("gcc") is None, reason="no C compiler for the native-host test")
def test_native_host_with_fmu_env_settings(fmus, tmp_path):
    """A minimal native FMI importer (C, dlopen) runs the plant with the settings fmu_env() prints."""
    src = tmp_path / "host.c"
    src.write_text(NATIVE_HOST)
    exe = tmp_path / "host"
    subprocess.run(["gcc", "-O0", "-o", str(exe), str(src), "-ldl"], check=True, capture_output=True)
    md = fmus[PLANT]["md"]
    lib = Path(fmus[PLANT]["dir"]) / "binaries" / "linux64" / f"{md.coSimulation.modelIdentifier}.so"
    uri = (Path(fmus[PLANT]["dir"]) / "resources").as_uri()
    vr = str(next(v.valueReference for v in md.modelVariables if v.name == "R[1]"))
    env = _env_from_fmu_env()
    assert "LD_PRELOAD" in env and Path(env["LD_PRELOAD"]).is_file()
    proc = subprocess.run([str(exe), str(lib), md.guid, uri, vr], capture_output=True, text=True,
                          timeout=120, env=env)
    assert proc.returncode == 0, proc.stdout + proc.stderr
    r1 = float(proc.stdout.split("R1 ")[1].split()[0])
    plant = Instance(fmus[PLANT]).init()
    try:
        for _ in range(10):
            plant.step(1.0)
        assert r1 == plant.get(["R[1]"])[0]
    finally:
        plant.close()
    # without LD_PRELOAD the native library cannot resolve the Python C API
    bare = {k: v for k, v in env.items() if k != "LD_PRELOAD"}
    proc = subprocess.run([str(exe), str(lib), md.guid, uri, vr], capture_output=True, text=True,
                          timeout=120, env=bare)
    assert proc.returncode != 0


def test_fmu_env_names_libpython_and_site_packages():
    text = fmu_env()
    import numpy
    assert "LD_PRELOAD=" in text and "libpython" in text
    assert str(Path(numpy.__file__).resolve().parents[1]) in text


# --------------------------------------------------------------------------- host requirements
def test_requirements_are_where_a_user_looks(built):
    """Nothing in the FMU can print before its binary loads: the model description's
    description and documentation/index.html say what a host needs."""
    from asteroid_hover.fmu.host import runtime_requirements

    for name in (PLANT, CONTROLLER):
        md = read_model_description(str(built[name]))
        assert md.description.endswith(runtime_requirements("pythonfmu"))
        with zipfile.ZipFile(built[name]) as z:
            doc = z.read("documentation/index.html").decode()
        for needed in ("numpy", "scipy", "LD_PRELOAD", "PYTHONPATH", "PYTHONHOME", "_Py_NoneStruct",
                       "asteroid-hover doctor",
                       "asteroid-hover fmu-env", "Unable to create execution from path", "fmi2FreeFMUstate"):
            assert needed in doc, needed
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    assert "LD_PRELOAD" in readme and "asteroid-hover doctor" in readme and "scipy" in readme


def test_doctor_finds_what_a_native_host_misses(monkeypatch, capsys, tmp_path):
    """The pythonfmu FMUs in a native host: every variable fmu-env prints is needed and checked;
    the native FMUs need nothing (doctor's default exits 0 where a C compiler can build them)."""
    from asteroid_hover.cli.main import main
    from asteroid_hover.fmu.host import NATIVE_HOST_VARIABLES, check_host

    complete = _env_from_fmu_env()
    assert set(NATIVE_HOST_VARIABLES) <= set(complete)
    assert all(c.ok for c in check_host(env=complete)), check_host(env=complete)
    bare = {k: v for k, v in complete.items() if k not in NATIVE_HOST_VARIABLES}
    missing = [c.what for c in check_host(env=bare) if not c.ok]
    assert missing == ["LD_PRELOAD names libpython%d.%d" % sys.version_info[:2],
                       "numpy importable from PYTHONPATH alone (the embedded interpreter)",
                       "scipy importable from PYTHONPATH alone (the embedded interpreter)",
                       "PYTHONHOME names the standard library of the embedded Python"]
    assert all(c.ok for c in check_host(env=bare, native=False))  # a Python host needs none of them
    for key in NATIVE_HOST_VARIABLES:
        monkeypatch.delenv(key, raising=False)
    assert main(["doctor", "--fmus", "pythonfmu"]) == 1
    out = capsys.readouterr().out
    assert "MISSING  LD_PRELOAD" in out and "fix: export LD_PRELOAD=" in out and "4 missing" in out
    assert "fix: export PYTHONHOME=" in out
    assert main(["doctor", "--fmu-dir", str(tmp_path)]) == (0 if shutil.which("cc") else 1)
    assert "native FMUs" in capsys.readouterr().out


def test_doctor_names_numpy_and_scipy_missing_from_a_python(tmp_path):
    from asteroid_hover.fmu.host import check_host

    bare = tmp_path / "bare"
    venv.EnvBuilder(with_pip=False).create(bare)  # a Python with the standard library only
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    checks = check_host(bare / "bin" / "python", native=False, env=env)
    assert [(c.what.split()[0], c.ok) for c in checks] == [("numpy", False), ("scipy", False)]
    assert all("ModuleNotFoundError" in c.detail and "pip install numpy scipy" in c.fix for c in checks)


MISSING_SCIPY_HOST = r'''
import sys
class _NoScipy:  # as if scipy were not installed for this Python
    def find_spec(self, name, path=None, target=None):
        if name == "scipy" or name.startswith("scipy."):
            raise ModuleNotFoundError(f"No module named {name!r}", name=name)
sys.meta_path.insert(0, _NoScipy())
path, host = sys.argv[1:3]
if host == "fmpy":
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="x")
    try:
        fmu.instantiate(loggingOn=True)
    except Exception:
        sys.exit(3)
else:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimSlave import CosimLocalSlave
    execution = CosimExecution.from_step_size(10**9)
    sys.exit(3 if execution.add_local_slave(CosimLocalSlave(fmu_path=path, instance_name="x")) < 0 else 0)
'''


@pytest.mark.parametrize("host", ["fmpy", "libcosim"])
def test_slave_names_the_missing_module(built, host, tmp_path):
    """Without scipy the FMU cannot load; it says which module is missing (stderr, where
    libcosim's only report is that it could not create the execution)."""
    script = tmp_path / "host.py"
    script.write_text(MISSING_SCIPY_HOST)
    proc = subprocess.run([sys.executable, str(script), str(built[CONTROLLER]), host], capture_output=True,
                          text=True, timeout=300, cwd=tmp_path)
    # fmpy raises (exit 3); libcosim's process then dies of pythonfmu 0.7.0's double free after
    # fmi2Fatal (a segmentation fault, docs/fmus.md), after the message
    assert proc.returncode == 3 if host == "fmpy" else proc.returncode != 0, proc.stdout + proc.stderr
    assert "cannot import 'scipy'" in proc.stderr and "asteroid-hover doctor" in proc.stderr
