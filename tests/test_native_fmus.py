"""The native FMUs (C generated from the model's equations): valid, the same interface as
the pythonfmu FMUs, and the same numbers.

Tolerances: the native plant runs the same DOP853 tableau and step-size control as the
Python plant on the same expressions evaluated in another order, so one step agrees to
round-off; over a closed loop the round-off differences can change an accept/reject
decision of the step-size control, after which the two differ by the local error
(rtol = 1e-11 relative): 1e-9 relative to each state block's scale (STATE_SCALE) allows
for that and fails on any real difference (a wrong term shows at 1e-6 or more).
"""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from asteroid_hover.core.components import STATE_SCALE
from asteroid_hover.core.dynamics import STATE_NAMES
from asteroid_hover.core.fmu_parameters import plant_values
from asteroid_hover.core.setup import Setup
from asteroid_hover.cosim.components import FMUPlant
from asteroid_hover.cosim.run import cosimulate
from asteroid_hover.io import PAPER_CONFIG

PLANT, CONTROLLER = "AsteroidSpacecraft", "HoveringController"


@pytest.fixture(scope="module")
def setup() -> Setup:
    return Setup.load(PAPER_CONFIG)


def test_fmpy_validate_all_six(fmu_dir, native_fmus):
    fmus = [fmu_dir / f"{PLANT}.fmu", fmu_dir / f"{CONTROLLER}.fmu"]
    fmus += [p for paths in native_fmus.values() for p in paths.values()]
    assert len(fmus) == 6
    for fmu in fmus:
        assert validate_fmu(str(fmu)) == [], fmu


def _interface(md):
    return [(v.name, v.valueReference, v.causality, v.variability, v.type if v.type != "Float64" else "Real",
             v.start, v.description, v.declaredType.name if v.declaredType else None) for v in md.modelVariables
            if v.causality != "independent" and not v.name.startswith("der(")]


@pytest.mark.parametrize("model", [PLANT, CONTROLLER])
def test_same_interface_as_pythonfmu(fmu_dir, native_fmus, model):
    py = read_model_description(str(fmu_dir / f"{model}.fmu"))
    for version, paths in native_fmus.items():
        md = read_model_description(str(paths[model]))
        mine = _interface(md)
        theirs = _interface(py)
        if version == 3:  # FMI 3.0 names the integer type Int32
            mine = [(*v[:4], {"Int32": "Integer"}.get(v[4], v[4]), *v[5:]) for v in mine]
        assert mine == theirs
        de, de_py = md.defaultExperiment, py.defaultExperiment
        assert (de.startTime, de.stopTime, de.stepSize) == (de_py.startTime, de_py.stopTime, de_py.stepSize)
        with zipfile.ZipFile(paths[model]) as z:
            names = z.namelist()
        assert any(n.startswith("binaries/") and n.endswith(".so") for n in names)
        assert "documentation/index.html" in names and "sources/ah_equations.c" in names
        if version == 3:
            assert "sources/buildDescription.xml" in names


def _one_step(path, setup, rtol):
    with FMUPlant(path, plant_values(setup, rtol=rtol)) as plant:
        plant.set_inputs([0.3, -0.2, 0.05, 0.01, 0.02, -0.015])
        plant.do_step(0.0, 1.0)
        return plant.read_outputs()


def test_one_plant_step_equals_pythonfmu(fmu_dir, native_fmus, setup):
    for rtol in (1e-10, 1e-12):
        py = _one_step(fmu_dir / f"{PLANT}.fmu", setup, rtol)
        native = _one_step(native_fmus[2][PLANT], setup, rtol)
        err = np.abs(native - py) / STATE_SCALE
        assert err.max() <= 1e-12, dict(zip(STATE_NAMES, err))  # one step: round-off only


def test_full_law_closed_loop_equals_pythonfmu(fmu_dir, native_fmus, setup):
    """The paper's full law (eqs 71-72), 5e3 s at h = 1 s, predictor-corrector, both kinds of FMU (the
    comparison is step by step: a longer horizon adds no check, a wrong term shows in the first steps)."""
    runs = {}
    for kind, plant, ctrl in (("native", native_fmus[2][PLANT], native_fmus[2][CONTROLLER]),
                              ("pythonfmu", fmu_dir / f"{PLANT}.fmu", fmu_dir / f"{CONTROLLER}.fmu")):
        res = cosimulate(setup, "full", plant_fmu=plant, controller_fmu=ctrl, t_end=5e3,
                         coupling="predictor-corrector", step=1.0, progress=False)
        assert res.status == "ok", res.message
        runs[kind] = res
    err = np.abs(runs["native"].z - runs["pythonfmu"].z) / STATE_SCALE
    assert err.max() <= 1e-9, dict(zip(STATE_NAMES, err.max(axis=0)))


def test_robust_law_closed_loop_equals_pythonfmu(fmu_dir, native_fmus, setup):
    """Law 3 (the robust law, its eight observer states integrated in the controller's doStep),
    5e3 s at h = 2 s, predictor-corrector: the native pair against the pythonfmu pair.  Same
    tolerance as the full law (1e-9 of the block scales): the observers' RK4 is the same
    arithmetic in another order, a wrong term shows at 1e-6 or more."""
    from asteroid_hover.core.fmu_parameters import controller_values
    from asteroid_hover.coupling import run_coupled
    from asteroid_hover.cosim.components import FMUController

    runs = {}
    for kind, plant, ctrl in (("native", native_fmus[2][PLANT], native_fmus[2][CONTROLLER]),
                              ("pythonfmu", fmu_dir / f"{PLANT}.fmu", fmu_dir / f"{CONTROLLER}.fmu")):
        with FMUPlant(plant, plant_values(setup, rtol=1e-11)) as p, \
                FMUController(ctrl, controller_values(setup.config, "robust")) as c:
            runs[kind] = run_coupled(p, c, 5e3, 2.0, "predictor-corrector", record_every=10, progress=False)
        assert runs[kind].status == "ok", runs[kind].message
    err = np.abs(runs["native"].z - runs["pythonfmu"].z) / STATE_SCALE
    assert err.max() <= 1e-9, dict(zip(STATE_NAMES, err.max(axis=0)))
    # the observers act: the robust law's control differs from the damping law's
    assert np.abs(runs["native"].u).max() > 0.0


def test_robust_controller_states_roll_back(native_fmus, setup):
    """Law 3: the observers' states are part of the native controller's FMU state (get/set and
    serialised into another instance), bit for bit; ModelExchange refuses law 3 (no doStep to
    integrate them) with an error naming the parameter."""
    from native_lib import Fmi2

    from asteroid_hover.core.fmu_parameters import controller_values

    params = controller_values(setup.config, "robust")
    z = dict(zip(STATE_NAMES, setup.z0.tolist()))
    a, b = Fmi2(native_fmus[2][CONTROLLER], "a"), Fmi2(native_fmus[2][CONTROLLER], "b")
    try:
        for inst in (a, b):
            assert inst.init(params) == 0
            for name, v in z.items():
                inst.set(name, v)
        a.step(0.0, 100.0)
        saved = a.fmu.getFMUstate()
        blob = a.fmu.serializeFMUstate(saved)
        outs = []
        for i in range(3):
            a.step(100.0 * (i + 1), 100.0)
            outs.append(a.get(["T[1]", "T[3]", "F[1]", "F[2]"]))
        assert not np.array_equal(outs[0], outs[2])  # with the inputs held, only the observers move u
        for inst, state in ((a, saved), (b, b.fmu.deSerializeFMUstate(blob))):
            inst.fmu.setFMUstate(state)
            for i in range(3):
                inst.step(100.0 * (i + 1), 100.0)
                assert np.array_equal(inst.get(["T[1]", "T[3]", "F[1]", "F[2]"]), outs[i])
        a.fmu.freeFMUstate(saved)
    finally:
        a.close()
        b.close()
    from fmpy.fmi1 import FMICallException

    log = []
    with pytest.raises(FMICallException):  # the fmi2Error of exitInitializationMode
        simulate_fmu(str(native_fmus[2][CONTROLLER]), stop_time=10.0, fmi_type="ModelExchange",
                     start_values={"law": 3}, logger=lambda *args: log.append(args[-1].decode()))
    assert any("invalid parameter: law: 3 (robust)" in m and "CoSimulation" in m for m in log), log


def _simulate(path, **kw):
    res = simulate_fmu(str(path), stop_time=200.0, output_interval=10.0, output=list(STATE_NAMES),
                       start_values={"rtol": 1e-12}, **kw)
    return np.array([list(row)[1:] for row in res])


def test_fmi3_equals_fmi2(native_fmus):
    """The same C behind two APIs: the same numbers (bit for bit: one binary's arithmetic)."""
    z2 = _simulate(native_fmus[2][PLANT])
    z3 = _simulate(native_fmus[3][PLANT])
    assert np.array_equal(z2, z3)


def test_model_exchange_agrees_with_cosimulation(native_fmus):
    """fmpy's CVode on the ME plant against the CS plant's DOP853 (rtol 1e-12): within CVode's
    tolerance.  CVode's global error over 200 s at rtol 1e-10 stays below 1e-7 of the block
    scales (measured ~1e-9): 1e-6 still fails on any wrong derivative (which shows at 1e-3)."""
    cs = _simulate(native_fmus[2][PLANT])
    for version in (2, 3):
        me = _simulate(native_fmus[version][PLANT], fmi_type="ModelExchange", solver="CVode",
                       relative_tolerance=1e-10)
        err = np.abs(me - cs) / STATE_SCALE
        assert err.max() <= 1e-6, err.max(axis=0)


U_TEST = [0.3, -0.2, 0.05, 0.01, 0.02, -0.015]


def test_rollback_and_serialisation_replay_bit_for_bit(native_fmus, setup):
    from native_lib import Fmi2

    for version_paths in (native_fmus[2],):
        a, b = Fmi2(version_paths[PLANT], "a"), Fmi2(version_paths[PLANT], "b")
        try:
            for inst in (a, b):
                assert inst.init(plant_values(setup)) == 0
            for k, name in enumerate(("T[1]", "T[2]", "T[3]", "F[1]", "F[2]", "F[3]")):
                a.set(name, U_TEST[k])
            a.step(0.0, 1.0)
            saved = a.fmu.getFMUstate()
            blob = a.fmu.serializeFMUstate(saved)
            for i in range(3):
                a.step(1.0 + i, 1.0)
            first = a.get(STATE_NAMES + ("H",))
            a.fmu.setFMUstate(saved)
            for i in range(3):
                a.step(1.0 + i, 1.0)
            assert np.array_equal(a.get(STATE_NAMES + ("H",)), first)
            # The serialised state restores into another instance of the same FMU.
            b.fmu.setFMUstate(b.fmu.deSerializeFMUstate(blob))
            for i in range(3):
                b.step(1.0 + i, 1.0)
            assert np.array_equal(b.get(STATE_NAMES + ("H",)), first)
            a.fmu.freeFMUstate(saved)
        finally:
            a.close()
            b.close()


def test_many_instances_are_independent(native_fmus, setup):
    from native_lib import Fmi2

    insts = [Fmi2(native_fmus[2][PLANT], f"p{i}") for i in range(4)]
    try:
        for i, inst in enumerate(insts):
            assert inst.init(plant_values(setup)) == 0
            inst.set("T[1]", 0.1 * i)
        for inst in insts:
            inst.step(0.0, 5.0)
        finals = [inst.get(["Pi[1]"])[0] for inst in insts]
        # Each follows its own input: a shared state would make them equal or mixed up.
        solo = Fmi2(native_fmus[2][PLANT], "solo")
        solo.init(plant_values(setup))
        solo.set("T[1]", 0.1 * 3)
        solo.step(0.0, 5.0)
        assert solo.get(["Pi[1]"])[0] == finals[3] and len(set(finals)) == 4
        solo.close()
    finally:
        for inst in insts:
            inst.close()


# ------------------------------------------------------------------ parameter checks: one list, one message
def _bad_values(rule: str, integer: bool) -> list:
    """Values that break the range rule ``rule`` of core.params.RULES: just outside each bound
    (the bound itself where it is open), and the non-finite ones for a Real."""
    from asteroid_hover.core.params import RULES

    r = RULES[rule]
    below = r.low if r.low_open else r.low - max(1.0, abs(r.low))
    above = r.high if r.high_open else r.high + max(1.0, abs(r.high))
    if integer:
        return [int(below), int(above)]
    return [float("nan"), float("-inf"), below, above]


def _defaults(md) -> dict:
    cast = {"Real": float, "Integer": int, "Boolean": lambda s: s in (True, "true", "1", 1)}
    return {v.name: cast[v.type](v.start) for v in md.modelVariables if v.causality == "parameter"}


def _python_message(model: str, p: dict) -> str | None:
    """What the native FMUs refuse the parameter values p with: the pythonfmu slaves' _build (their code
    path: the range checks, the forces' sections, the body and its equilibrium, z0)."""
    from asteroid_hover.core import fmu_parameters as fp
    from asteroid_hover.core.components import PlantComponent
    from asteroid_hover.core.params import InitialCondition

    try:
        if model == PLANT:
            fp.check_parameters(fp.PLANT_RULES, p)
            fp.environment_sections(p)
            initial = InitialCondition(
                rotation_deg=[p[f"rotation_deg[{i}]"] for i in (1, 2, 3)],
                position_offset=[p[f"position_offset[{i}]"] for i in (1, 2, 3)], rate_scale=p["rate_scale"],
                state=None if p["use_offsets"] else [p[n] for n in fp.INITIAL_STATE_NAMES])
            setup = Setup.from_config(fp.body_config(p).with_(initial=initial))
            PlantComponent(setup.model, setup.z0, setup.equilibrium, rtol=p["rtol"])  # checks z0
        else:
            fp.check_parameters(fp.CONTROLLER_RULES, p)
            Setup.from_config(fp.controller_config(p))
    except ValueError as exc:  # ParameterError, or PlantComponent's z0 check
        return str(exc)
    return None


def _cases(model):
    from asteroid_hover.core import fmu_parameters as fp

    rules = fp.PLANT_RULES if model == PLANT else fp.CONTROLLER_RULES
    for name, _, rule in rules:
        for value in _bad_values(rule, integer=name in ("axis", "law", "gravity_model", "sun.source")):
            yield {name: value, **({"use_offsets": False} if rule == "initial.state" else {})}
    yield {"Ixx": -2.0}
    yield {"Iyy": 1e7}  # triangle inequality
    yield {"axis": 2}   # the paper's body has no equilibrium on +v
    yield {"mu": 1e300}
    if model == PLANT:  # an explicit state off the Casimir manifold (core.scenarios.initial_state)
        yield {"use_offsets": False, "alpha0[1]": 0.5}
        yield {"tide.enabled": True, "srp.enabled": True, "shadow.enabled": True}   # the forces: accepted
    if model == CONTROLLER:
        yield {"damping_v[3]": -1e-300}


@pytest.mark.parametrize("model", [PLANT, CONTROLLER])
def test_parameter_checks_equal_python(native_fmus, model):
    """Every rule of core.fmu_parameters, and the checks that relate several values: the native
    FMU refuses to initialise (fmi2Error) and logs the Python validation's message word for word."""
    from native_lib import Fmi2

    path = native_fmus[2][model]
    defaults = _defaults(read_model_description(str(path)))
    n_bad = 0
    for case in _cases(model):
        p = {**defaults, **case}
        expected = _python_message(model, p)
        inst = Fmi2(path, "chk")
        try:
            status = inst.init(case)
            if expected is None:
                assert status == 0, (case, inst.log)
                continue
            n_bad += 1
            assert status == 3, case
            assert f"chk: exitInitializationMode: invalid parameter: {expected}" in [m for _, m in inst.log], \
                (case, expected, inst.log)
        finally:
            inst.close()
    assert n_bad >= 100


def test_controller_in_every_interface_gives_the_same_outputs(native_fmus, setup):
    """The controller (no continuous states) through FMI 2.0 and 3.0, CS and ME, on a state off
    the equilibrium: the same law at the same times, so the same bits (paper's law, t = 0 ... 50 s)."""
    inputs = dict(zip(STATE_NAMES, setup.z0.tolist()))
    runs = []
    for version in (2, 3):
        for kind in ("CoSimulation", "ModelExchange"):
            res = simulate_fmu(str(native_fmus[version][CONTROLLER]), stop_time=50.0, output_interval=10.0,
                               fmi_type=kind, start_values=inputs, output=["T[1]", "T[3]", "F[2]", "energy_error"])
            runs.append(np.array([list(r) for r in res]))
    assert np.any(runs[0][:, 1:] != 0.0)  # a real control action, not the zeros at z_e
    for other in runs[1:]:
        assert np.array_equal(other, runs[0])


@pytest.mark.parametrize("platforms", [("darwin64",), (), "linux64", ("linux64", "x86_64-linux")])
def test_an_unknown_platform_is_refused_naming_the_field(platforms, tmp_path):
    """build_native_fmus's ``platforms``: one line naming the field and the rule, before anything is built."""
    from asteroid_hover.fmu.native import build_native_fmus

    with pytest.raises(ValueError, match=r"^platforms: must be a non-empty list of linux64, win64, got ") as info:
        build_native_fmus(tmp_path, pythonfmu_fmus=[], platforms=platforms)
    assert "\n" not in str(info.value) and not any(tmp_path.iterdir())


def test_win64_without_the_cross_compiler_is_a_build_error(monkeypatch, tmp_path):
    """Asked for, win64 needs mingw-w64: without it a BuildError names the platform and the compiler."""
    from asteroid_hover.fmu import native
    from asteroid_hover.fmu.build import BuildError

    which = native.shutil.which
    monkeypatch.setattr(native.shutil, "which", lambda name: None if name == native.MINGW else which(name))
    with pytest.raises(BuildError, match=r"win64 binaries need `x86_64-w64-mingw32-gcc`: it is not on the PATH"):
        native.build_native_fmus(tmp_path, pythonfmu_fmus=[], platforms=("win64",))


def test_sources_compile_as_documented(native_fmus, tmp_path):
    """docs/fmus.md: `cc -shared -fPIC -O2 -std=c99 -Isources -o LIB sources/*.c -lm` builds each FMU.

    Run as its two steps (each source compiled with those flags, then linked into LIB), and a
    source whose preprocessed text another FMU's already had (ah_equations.c and the numerics
    are the same C in all four) is not compiled again: the compiler sees the same input."""
    import ctypes
    import hashlib
    import subprocess

    flags = ["-fPIC", "-O2", "-std=c99"]
    objects: dict[str, str] = {}  # sha256 of a preprocessed source -> its object
    for version, paths in native_fmus.items():
        for model, path in paths.items():
            root = tmp_path / f"{model}{version}"
            with zipfile.ZipFile(path) as z:
                z.extractall(root)
            include = f"-I{root / 'sources'}"
            linked = []
            for src in sorted((root / "sources").glob("*.c")):
                text = subprocess.run(["cc", *flags, include, "-E", "-P", str(src)], check=True,
                                      capture_output=True).stdout
                key = hashlib.sha256(text).hexdigest()
                if key not in objects:
                    objects[key] = str(tmp_path / f"{key}.o")
                    subprocess.run(["cc", *flags, include, "-c", str(src), "-o", objects[key]], check=True)
                linked.append(objects[key])
            lib = root / f"{model}.so"
            subprocess.run(["cc", "-shared", *flags, "-o", str(lib), *linked, "-lm"], check=True)
            dll = ctypes.CDLL(str(lib))
            assert hasattr(dll, f"fmi{version}Instantiate" if version == 2 else "fmi3InstantiateCoSimulation")


def test_cosim_through_fmi3_equals_fmi2(fmu_dir, setup):
    """The package's master runs the FMI 3.0 pair as the FMI 2.0 pair: the same C behind two APIs,
    the same bits (the paper's full law, 2000 s, predictor-corrector with rollback)."""
    runs = {v: cosimulate(setup, "full", fmu_dir=fmu_dir, t_end=2000.0, step=1.0, fmi_version=v) for v in (2, 3)}
    for v, res in runs.items():
        assert res.status == "ok", res.message
        assert res.stats["fmi_version"] == v
    assert np.array_equal(runs[2].z, runs[3].z) and np.array_equal(runs[2].u, runs[3].u)


def test_ssp_with_fmi3_fmus(fmu_dir, setup, tmp_path):
    """`ssp --fmi 3` writes the same system with the FMI 3.0 FMUs (parameter types in SSP 1.0's
    names); fmpy's SSP runner and libcosim, which import FMI 2.0 only, refuse it with a message."""
    from asteroid_hover.core.params import ParameterError
    from asteroid_hover.cosim.ssp import fmi_versions, read_ssp_info, run_ssp_fmpy, run_ssp_libcosim, write_ssp
    from asteroid_hover.fmu import native_paths

    paths = {v: write_ssp(setup, tmp_path / f"fmi{v}.ssp", "full", native_paths(fmu_dir, v)[PLANT].parent)
             for v in (2, 3)}
    assert fmi_versions(paths[2]) == {"2.0"} and fmi_versions(paths[3]) == {"3.0"}
    a, b = read_ssp_info(paths[2]), read_ssp_info(paths[3])
    assert (a.parameters, a.components, a.step, a.stop_time) == (b.parameters, b.components, b.step, b.stop_time)
    with zipfile.ZipFile(paths[2]) as z2, zipfile.ZipFile(paths[3]) as z3:
        assert [n for n in z2.namelist() if not n.endswith(".fmu")] == [n for n in z3.namelist() if not n.endswith(".fmu")]
    for run in (run_ssp_fmpy, run_ssp_libcosim):
        with pytest.raises(ParameterError, match="FMI 1.0 and 2.0 FMUs only"):
            run(paths[3], t_end=2.0, step=1.0)
