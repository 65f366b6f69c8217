"""The plant FMUs in a truth field (issue 23 phase C): the field in ``resources/``, ``gravity_model``
and the reference z_e as parameters, against the Python core and the compiled engine.

Tolerances (as tests/test_native_fmus.py): every plant integrates eq 9 by the same DOP853 with
the same step-size control at rtol = 1e-11 on expressions evaluated in another order (the field
kernels: C vs numpy), so a step agrees to round-off; over a run a round-off difference can flip an
accept/reject decision, after which the plants differ by the local error: 1e-9 of each state
block's scale (STATE_SCALE) over the run allows that and fails on a wrong term (1e-6 or more).
The ModelExchange plants run under fmpy's CVode at rtol 1e-10: within 1e-6 of the scales
(its global error over 200 s; measured below 1e-8).
"""

from __future__ import annotations

import json
import re
import zipfile
from dataclasses import replace

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from asteroid_hover.compiled.components import CompiledController, CompiledPlant
from asteroid_hover.compiled.coupled import run_coupled_compiled
from asteroid_hover.core.components import STATE_SCALE, ControllerComponent, PlantComponent
from asteroid_hover.core.dynamics import STATE_NAMES
from asteroid_hover.core.fmu_parameters import REFERENCE_STATE_NAMES, controller_values, plant_values
from asteroid_hover.core.params import InitialCondition, ParameterError, load_config
from asteroid_hover.core.setup import Setup
from asteroid_hover.cosim.components import ComponentError, FMUPlant
from asteroid_hover.coupling import run_coupled
from asteroid_hover.fmu.build import build_fmus
from asteroid_hover.fmu import native_paths
from asteroid_hover.fmu.native import build_native_fmus
from asteroid_hover.io import PAPER_CONFIG

PLANT = "AsteroidSpacecraft"
CFG = load_config(PAPER_CONFIG)
#: The fields: the paper's asteroid as its 2000 kg/m^3 ellipsoid, a 320-face polyhedron of it,
#: the ellipsoid's own harmonics to degree 6.
CONFIGS = {
    "ellipsoid": CFG.with_(gravity=CFG.gravity.with_model("ellipsoid")),
    "polyhedron": CFG.with_(gravity=replace(CFG.gravity, model="polyhedron", mesh_frequency=4)),
    "harmonics": CFG.with_(gravity=replace(CFG.gravity, model="harmonics", degree=6)),
}
#: An initial state off z_e in every block (the paper's eq 67 kind of offsets).
OFFSETS = InitialCondition(rotation_deg=(2.0, -3.0, 5.0), position_offset=(0.01, -0.02, 0.005), rate_scale=1.01)
U = np.array([2e-3, -1e-3, 5e-4, 1e-3, 2e-3, -1.5e-3])


@pytest.fixture(scope="module")
def built(tmp_path_factory):
    """{field: (setup, {kind: FMU path})}: the pythonfmu plant and the native ones (FMI 2.0 and 3.0 for
    the ellipsoid, FMI 2.0 for the others; the plant alone, linux64 alone: these tests run neither the
    controller nor the win64 binary, which tests/test_native_host.py runs from the session's build)."""
    out = {}
    for name, config in CONFIGS.items():
        folder = tmp_path_factory.mktemp(f"fmus_{name}")
        py = build_fmus(folder, config=config, models=(PLANT,))
        versions = (2, 3) if name == "ellipsoid" else (2,)
        build_native_fmus(folder, pythonfmu_fmus=py, fmi_versions=versions, platforms=("linux64",))
        paths = {"pythonfmu": py[0], **{f"fmi{v}": native_paths(folder, v)[PLANT] for v in versions}}
        out[name] = (Setup.from_config(config.with_(initial=OFFSETS)), paths)
    return out


def _scaled(a, b) -> float:
    return float(np.max(np.abs(np.asarray(a) - np.asarray(b)) / STATE_SCALE))


def _run(plant, n: int, h: float) -> np.ndarray:
    plant.set_inputs(U)
    rows = []
    for k in range(n):
        plant.do_step(k * h, h)
        rows.append(plant.read_outputs() if hasattr(plant, "read_outputs") else plant.state.copy())
    return np.array(rows)


@pytest.mark.parametrize("name", list(CONFIGS))
def test_field_plants_agree_with_the_core_and_the_compiled_engine(built, name):
    """Each CoSimulation plant FMU over a run with the inputs held equals the Python core's
    FieldModel and the compiled engine's plant (1e-9 of the state scales, module docstring)."""
    setup, paths = built[name]
    rtol, n, h = 1e-11, 20 if name == "ellipsoid" else 8, 10.0
    core = _run(PlantComponent(setup.model, setup.z0, setup.equilibrium, rtol=rtol), n, h)
    compiled = _run(CompiledPlant(setup.model, setup.z0, setup.equilibrium, rtol=rtol), n, h)
    assert _scaled(core, compiled) <= 1e-9
    values = plant_values(setup, rtol=rtol)
    assert values["gravity_model"] == ("degree2", "harmonics", "ellipsoid", "polyhedron").index(name)
    assert [values[k] for k in REFERENCE_STATE_NAMES] == setup.z_e.tolist()
    for kind, path in paths.items():
        with FMUPlant(path, values) as plant:
            got = _run(plant, n, h)
            derived = plant.fmu.getReal if plant.fmi_version == 2 else plant.fmu.getFloat64
            names = ["H", "position_error"]
            H, err = derived([plant.variables[v].valueReference for v in names])
        assert _scaled(got, core) <= 1e-9, (name, kind, _scaled(got, core))
        assert H == pytest.approx(setup.model.hamiltonian(core[-1]), rel=1e-9)
        assert err == pytest.approx(np.linalg.norm(core[-1][12:15] - setup.z_e[12:15]), rel=1e-6, abs=1e-9)
    assert _scaled(core[-1], setup.z0) > 1e-6  # the run went somewhere


def test_the_plants_alone_for_the_platforms_asked_for(built):
    """``models=(PLANT,)``: the plant alone; ``platforms=("linux64",)``: the linux64 binary alone (FMI 3.0:
    x86_64-linux), and the documentation names it alone (the session's default build carries win64 too where
    mingw-w64 is: tests/test_native_host.py)."""
    _, paths = built["ellipsoid"]
    assert sorted(p.name for p in paths["pythonfmu"].parent.rglob("*.fmu")) == [f"{PLANT}.fmu"] * 3
    for kind, platform in (("fmi2", "linux64"), ("fmi3", "x86_64-linux")):
        with zipfile.ZipFile(paths[kind]) as z:
            binaries = {name.split("/")[1] for name in z.namelist() if name.startswith("binaries/")}
            doc = z.read("documentation/index.html").decode()
        assert binaries == {platform}, (kind, binaries)
        assert f"Binaries: {platform} (" in doc


def test_model_exchange_in_the_ellipsoid(built):
    """The FMI 2.0 and 3.0 ModelExchange plants under CVode (rtol 1e-10) against the core (u = 0)."""
    setup, paths = built["ellipsoid"]
    core = PlantComponent(setup.model, setup.z0, setup.equilibrium, rtol=1e-12)
    want = []
    for k in range(20):
        core.do_step(10.0 * k, 10.0)
        want.append(core.state.copy())
    values = plant_values(setup)
    values.pop("rtol")
    for kind in ("fmi2", "fmi3"):
        res = simulate_fmu(str(paths[kind]), stop_time=200.0, output_interval=10.0, output=list(STATE_NAMES),
                           start_values=values, fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-10)
        got = np.array([list(row)[1:] for row in res])[1:]
        assert _scaled(got, want) <= 1e-6, (kind, _scaled(got, want))


def test_the_field_fmus_pass_fmpy_validate(built):
    _, paths = built["polyhedron"]
    setup, ellipsoid = built["ellipsoid"]
    for path in (*paths.values(), *ellipsoid.values()):
        assert validate_fmu(str(path)) == [], path
        md = read_model_description(str(path))
        start = {v.name: v.start for v in md.modelVariables}
        assert str(start["gravity_model"]) in ("2", "3")
    with zipfile.ZipFile(ellipsoid["fmi2"]) as z:
        assert "resources/field.bin" in z.namelist()
    with zipfile.ZipFile(ellipsoid["pythonfmu"]) as z:
        data = json.loads(z.read("resources/field.json"))
    assert data["z_e"] == setup.z_e.tolist() and data["field"]["model"] == "ellipsoid"


def _instantiate_log(path) -> tuple[bool, list[str]]:
    """Instantiate an FMI 2.0 CoSimulation FMU with fmpy: (whether it returned an instance, its log)."""
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE

    md = read_model_description(str(path))
    log: list[str] = []
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
                    instanceName="bad")
    cb = fmi2CallbackFunctions()
    cb.logger = fmi2CallbackLoggerTYPE(lambda env, inst, status, cat, msg: log.append(msg.decode()))
    try:
        fmu.instantiate(loggingOn=True, callbacks=cb)
    except Exception:
        return False, log
    fmu.freeInstance()
    return True, log


def _with_resource(src, dst, name: str, data: bytes | None):
    """A copy of the FMU ``src`` with resources/<name> replaced by ``data`` (removed: None)."""
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename != f"resources/{name}":
                zout.writestr(info, zin.read(info.filename))
        if data is not None:
            zout.writestr(f"resources/{name}", data)
    return dst


def test_a_bad_or_missing_field_file_is_an_fmi_error(built, tmp_path):
    setup, paths = built["polyhedron"]
    with zipfile.ZipFile(paths["fmi2"]) as z:
        good = z.read("resources/field.bin")
    bad = bytearray(good)
    bad[8 + 4 * 4 + 8:8 + 4 * 4 + 12] = (1 << 30).to_bytes(4, "little")  # nf: a count out of range
    cases = {"missing": None, "truncated": good[:-4], "header": b"AHFIELD0" + good[8:], "count": bytes(bad)}
    for what, data in cases.items():
        ok, log = _instantiate_log(_with_resource(paths["fmi2"], tmp_path / f"{what}.fmu", "field.bin", data))
        assert not ok, what
        assert len(log) == 1 and "instantiate: this FMU's truth field: " in log[0] and "field.bin" in log[0], (what, log)
    # the pythonfmu plant says it when the field is used (pythonfmu cannot refuse to instantiate)
    for what, data in {"missing": None, "not JSON": b"{", "no mesh": json.dumps({"field": {"model": "polyhedron"}})
                       .encode()}.items():
        path = _with_resource(paths["pythonfmu"], tmp_path / f"py_{what}.fmu", "field.json", data)
        _refused(path, plant_values(setup), "invalid parameter: gravity_model: resources/field.json")
        with FMUPlant(path, {**plant_values(setup), "gravity_model": 0}) as plant:  # degree 2 needs no field
            plant.do_step(0.0, 1.0)


def test_gravity_model_selects_degree2_or_the_carried_field(built, fmu_dir, native_fmus):
    """gravity_model = 0 in a field FMU is the degree-2 plant bit for bit; another field than the carried
    one, or any field in a degree-2 FMU, is an error naming the parameter."""
    setup, paths = built["ellipsoid"]
    degree2 = Setup.from_config(CFG.with_(initial=OFFSETS))
    values = plant_values(degree2, rtol=1e-11)
    with FMUPlant(native_fmus[2][PLANT], values) as plant:
        want = _run(plant, 3, 10.0)
    with FMUPlant(paths["fmi2"], {**values, **{k: setup.z_e[i] for i, k in enumerate(REFERENCE_STATE_NAMES)}}) as p:
        assert np.array_equal(_run(p, 3, 10.0), want)
    for path, code, text in ((paths["fmi2"], 3, "carries the ellipsoid field: 0 (degree2) or 2, got 3"),
                             (paths["pythonfmu"], 1, "carries the ellipsoid field: 0 (degree2) or 2, got 1"),
                             (native_fmus[2][PLANT], 2, "carries no truth field"),
                             (fmu_dir / f"{PLANT}.fmu", 2, "carries no truth field")):
        _refused(path, {**plant_values(setup), "gravity_model": code}, f"invalid parameter: gravity_model: this FMU {text}")


def _refused(path, values: dict, text: str) -> None:
    """The plant FMU refuses ``values`` with ``text``: the native one at exitInitializationMode (Error), the
    pythonfmu one (which can return only OK there) with an Error line, then by discarding the step."""
    try:
        plant = FMUPlant(path, values)
    except ComponentError as exc:
        assert text in str(exc)
        return
    with plant:
        assert any(m.startswith("[Error]") and text in m for m in plant.log), plant.log
        with pytest.raises(ComponentError, match=re.escape(text)):
            plant.do_step(0.0, 1.0)


def test_an_fmu_state_moves_between_instances(built):
    """getFMUstate and serialise in one instance, deserialise and setFMUstate in another: the same run
    (the state's field pointer is the instance's own, never the bytes')."""
    from native_lib import Fmi2

    setup, paths = built["ellipsoid"]
    a, b = Fmi2(paths["fmi2"], "a"), Fmi2(paths["fmi2"], "b")
    names = STATE_NAMES + ("H",)
    try:
        for inst in (a, b):
            assert inst.init(plant_values(setup)) == 0
            inst.set("T[1]", 1e-3)
        assert a.step(0.0, 10.0) == 0
        blob = a.fmu.serializeFMUstate(a.fmu.getFMUstate())
        assert a.step(10.0, 10.0) == 0
        b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
        assert b.step(10.0, 10.0) == 0
        assert np.array_equal(a.get(names), b.get(names))
    finally:
        a.close()
        b.close()


def test_closed_loop_through_the_native_polyhedron_plant(built):
    """The paper's law (designed in the polyhedron) with the native plant FMU carrying the polyhedron,
    against the same loop with the in-process plant: 1e-9 of the state scales over 300 s."""
    setup, paths = built["polyhedron"]
    ctrl = setup.controller("paper")
    kw = dict(t_end=300.0, step=1.0, record_every=50)
    ref = run_coupled(PlantComponent(setup.model, setup.z0, setup.equilibrium, rtol=1e-11),
                      ControllerComponent(ctrl), **kw)
    with FMUPlant(paths["fmi2"], plant_values(setup, rtol=1e-11)) as plant:
        got = run_coupled(plant, ControllerComponent(ctrl), **kw)
    assert ref.status == got.status == "ok"
    assert max(_scaled(a, b) for a, b in zip(got.z, ref.z)) <= 1e-9


def test_compiled_master_with_a_controller_designed_in_a_field():
    """ah_coupled.c (run_coupled_compiled) with the plant and the controller's model in the ellipsoid
    equals the Python master with the in-process components (1e-9 of the scales over 600 s)."""
    setup = Setup.from_config(CONFIGS["ellipsoid"].with_(initial=OFFSETS))
    for law in ("paper", "robust"):
        ctrl = setup.controller(law)
        kw = dict(t_end=600.0, step=1.0, record_every=100)
        ref = run_coupled(PlantComponent(setup.model, setup.z0, setup.equilibrium, rtol=1e-11),
                          ControllerComponent(ctrl), **kw)
        got = run_coupled_compiled(CompiledPlant(setup.model, setup.z0, setup.equilibrium, rtol=1e-11),
                                   CompiledController(ctrl), **kw)
        assert ref.status == got.status == "ok"
        assert max(_scaled(a, b) for a, b in zip(got.z, ref.z)) <= 1e-9, law


def test_fmu_parameters_of_a_truth_config():
    setup = Setup.from_config(CONFIGS["harmonics"])
    values = plant_values(setup)
    assert values["gravity_model"] == 1 and values["mu"] == CFG.asteroid.mu
    with pytest.raises(ParameterError, match="gravity.model: the controller FMU's model has the degree-2 field"):
        controller_values(setup.config, "paper")


def test_field_fmu_directional_derivatives_and_structure(built):
    """Issue 26's checks on the ellipsoid plant (FMI 2.0 and 3.0, both interfaces): the directional
    derivatives equal differences, the declared ModelStructure the observed one."""
    from test_fmu_derivatives import INTERFACES, _finite_differences, _off_manifold_state, _started
    from test_fmu_structure import _z_off, check_structure
    from asteroid_hover.core.components import INPUT_NAMES

    setup, paths = built["ellipsoid"]
    z = _z_off(CFG)
    values = {f"{n[:n.index('[')]}0{n[n.index('['):]}": v for n, v in z.items()}
    values.update(use_offsets=False, **dict(zip(INPUT_NAMES, U * 100)))
    for version, interface in INTERFACES:
        path = paths[f"fmi{version}"]
        inst = _started(path, interface, values, False, list(_off_manifold_state(CFG).values()))  # off the kink
        try:
            unknowns = [v.name for v in inst.md.modelVariables if v.causality == "output" or v.derivative is not None]
            knowns = list(INPUT_NAMES) + list(STATE_NAMES[:inst.nx])
            J, F = inst.jacobian(unknowns, knowns), _finite_differences(inst, unknowns, knowns)
            err = np.abs(J - F) / np.maximum(np.abs(F).max(axis=1, keepdims=True), 1e-300)
            assert err.max() <= 1e-6, (version, interface, err.max())
        finally:
            inst.close()
        check_structure(path, PLANT, version, interface)
