"""Co-simulation of the two FMUs: FMU vs in-process through the same master, the
SSP engines (fmpy's SSP runner, libcosim) vs the master's zoh-jacobi, failures,
the sampling effect (ZOH pumps energy, predictor-corrector does not), the CLI.

The FMUs are built once per session (``fmu_dir`` in conftest.py).  Budget: about
a minute; the longest test is the 2e4 s predictor-corrector comparison.
"""

from __future__ import annotations

import json
import math
import os
import stat
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

import numpy as np
import pytest

from asteroid_hover.cli import cosim as cli_cosim
from asteroid_hover.cli.main import main as cli_main
from asteroid_hover.core.components import ControllerComponent, PlantComponent
from asteroid_hover.core.controllers import make_controller
from asteroid_hover.coupling import ComponentError, run_coupled
from asteroid_hover.cosim.run import CONTROLLER_FMU, FMU_KINDS, PLANT_FMU, cosimulate, fmu_folder
from asteroid_hover.core.dynamics import Model
from asteroid_hover.core.equilibrium import find_equilibrium
from asteroid_hover.core.fmu_parameters import controller_values, plant_values
from asteroid_hover.core.setup import Setup
from asteroid_hover.cosim.components import FMUController, FMUPlant
from asteroid_hover.core.params import Shaping, load_config
from asteroid_hover.sim.results import SimulationResult
from asteroid_hover.core.scenarios import initial_state
from asteroid_hover.cosim.ssp import NS as SSP_NS
from asteroid_hover.cosim.ssp import (CONNECTIONS, CONTROLLER, FMPY_SSP_JACOBI, PARAMETER_SET, PLANT, parameter_set_name,
                                      read_parameter_set, read_ssp_info, run_ssp_fmpy, run_ssp_libcosim, write_ssp)

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper.toml"

#: A config whose every changed value differs from the FMUs' defaults, so that a
#: parameter an engine fails to apply shows in the trajectory.
OTHER_TOML = """
[asteroid]
mu = 94.0
c20 = -0.2
c22 = 0.2
radius = 500.0
omega = 2.9089e-4
[spacecraft]
mass = 4500.0
ixx_per_mass = 50.0
sigma_x = 0.3
sigma_y = -0.4
[equilibrium]
axis = "u"
[shaping]
eta2 = 2e-4
eta3 = 1e-4
eta6 = 1.5e-4
eta10 = 0.012
eta11 = 1e-4
eta12 = 2e-4
[dissipation]
law = "paper"
eta13_base = -2e-2
eta13_growth = 1.6
eta13_time = 1e4
epsilon = 1e-6
[initial]
rotation_deg = [1.0, -2.0, 6.0]
position_offset = [0.01, 0.02, -0.01]
rate_scale = 1.0
"""


@pytest.fixture(scope="module")
def paper():
    return load_config(PAPER)


@pytest.fixture(scope="module")
def other(tmp_path_factory):
    path = tmp_path_factory.mktemp("cfg") / "other.toml"
    path.write_text(OTHER_TOML)
    return load_config(path)


@pytest.fixture
def private_tmp(tmp_path, monkeypatch):
    """tempfile's default folder (fmpy's extract dirs) redirected to an empty private folder."""
    d = tmp_path / "tempdir"
    d.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(d))
    return d


def _rel(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.max(np.abs(a - b)) / np.max(np.abs(b)))


def _fmu_pair(fmu_dir: Path, config, law: str = "paper", rtol: float = 1e-11):
    return (FMUPlant(fmu_dir / PLANT_FMU, plant_values(Setup.from_config(config), rtol=rtol)),
            FMUController(fmu_dir / CONTROLLER_FMU, controller_values(config, law)))


def _in_process(config, law: str = "paper", rtol: float = 1e-11):
    model = Model(config.asteroid, config.spacecraft)
    eq = find_equilibrium(config, model)
    ctrl = make_controller(config, law=law, model=model, equilibrium=eq)
    return PlantComponent(model, initial_state(config, eq), eq, rtol=rtol), ControllerComponent(ctrl), ctrl


# ----------------------------------------------------------------------------- FMU == in-process
@pytest.mark.parametrize("law", ["paper", "robust"])
def test_fmu_equals_in_process_predictor_corrector(fmu_dir, paper, law):
    """Same master, same scheme: the FMI layer changes nothing (R, P to < 1e-8 relative over 5e3 s).

    h = 2 s keeps the run short (2500 communication steps, 5000 plant steps each way); the
    comparison is step-by-step, so neither the step size nor the horizon weakens it.  The robust law's
    observer states are integrated inside the controller FMU's doStep, as in-process.
    """
    h, t_end = 2.0, 5e3
    plant, ctrl = _fmu_pair(fmu_dir, paper, law)
    with plant, ctrl:
        fmu = run_coupled(plant, ctrl, t_end, h, "predictor-corrector", record_every=10, progress=False)
        assert plant.calls > 4 * t_end / h
    p2, c2, _ = _in_process(paper, law)
    ref = run_coupled(p2, c2, t_end, h, "predictor-corrector", record_every=10, progress=False)
    assert fmu.status == ref.status == "ok"
    assert fmu.t[-1] == ref.t[-1] == t_end
    assert _rel(fmu.z[:, 12:15], ref.z[:, 12:15]) < 1e-8
    assert _rel(fmu.z[:, 15:18], ref.z[:, 15:18]) < 1e-8
    assert _rel(fmu.u, ref.u) < 1e-8


#: The FMUs of the roll-gain test: (kind, FMI version).
ROLL_GAIN_KINDS = (("pythonfmu", 2), ("native", 2), ("native", 3))


def _roll_gain_runs(fmu_dir, config, law: str = "robust", h: float = 2.0, t_end: float = 5e3, rtol: float = 1e-11):
    """``config``'s co-simulation (predictor-corrector, one master) with the pythonfmu and the native FMI 2.0
    and 3.0 FMUs, and with the in-process compiled components (the compiled loop's C: compiled.components)."""
    from asteroid_hover.compiled.components import CompiledController, CompiledPlant

    setup = Setup.from_config(config)
    runs = {}
    for kind in ROLL_GAIN_KINDS:
        folder = fmu_folder(fmu_dir, *kind)
        plant = FMUPlant(folder / PLANT_FMU, plant_values(setup, rtol=rtol))
        ctrl = FMUController(folder / CONTROLLER_FMU, controller_values(config, law))
        with plant, ctrl:
            runs[kind] = run_coupled(plant, ctrl, t_end, h, "predictor-corrector", record_every=10, progress=False)
    c = setup.controller(law)
    runs["compiled"] = run_coupled(CompiledPlant(c.model, setup.z0, c.equilibrium, rtol=rtol), CompiledController(c),
                                   t_end, h, "predictor-corrector", record_every=10, progress=False)
    return runs


def _worst(run, ref) -> float:
    """The largest relative difference of R, P and u (the bound of the FMU-vs-in-process test above)."""
    return max(_rel(run.z[:, 12:15], ref.z[:, 12:15]), _rel(run.z[:, 15:18], ref.z[:, 15:18]), _rel(run.u, ref.u))


def test_fmus_with_bennus_roll_gains_equal_the_compiled_loop(fmu_dir, tmp_path):
    """Bennu's preset carries the roll gains eta5 = eta9 (docs/control_laws.md 6.7; controller FMU parameters):
    its robust law co-simulated with the pythonfmu and the native FMUs (FMI 2.0, 3.0) equals the in-process compiled
    components to the bound of the FMU-vs-in-process test (1e-8 relative), and the roll gains act (their run
    differs from the six gains' by far more than the bound); with eta5 = eta9 = 0 both kinds equal the compiled loop of the
    six gains, the interface the paper's runs had. The SSP of the preset carries the roll gains."""
    from asteroid_hover.core.params import GAIN_INDICES
    from asteroid_hover.io import config_path

    bennu = load_config(config_path("bennu"))
    assert bennu.shaping.eta(5) == bennu.shaping.eta(9) > 0.0
    six = bennu.with_(shaping=Shaping.from_etas(**{f"eta{k}": bennu.shaping.eta(k) for k in GAIN_INDICES}))
    assert controller_values(six, "robust")["eta5"] == controller_values(six, "robust")["eta9"] == 0.0
    runs = {"preset": _roll_gain_runs(fmu_dir, bennu), "six": _roll_gain_runs(fmu_dir, six)}
    for case, r in runs.items():
        for kind in ROLL_GAIN_KINDS:
            assert r[kind].status == r["compiled"].status == "ok", (case, kind)
            assert r[kind].t[-1] == r["compiled"].t[-1] == 5e3
            assert _worst(r[kind], r["compiled"]) < 1e-8, (case, kind)
    # an FMU that dropped eta5, eta9 would miss the bound by 100 times (measured: 9e-6 over the 5e3 s)
    assert _worst(runs["six"]["compiled"], runs["preset"]["compiled"]) > 1e2 * 1e-8
    info = read_ssp_info(write_ssp(bennu, tmp_path / "bennu.ssp", "full", fmu_dir, 1.0))   # the SSP carries them
    assert info.parameters["controller.eta5"] == info.parameters["controller.eta9"] == ("Real", bennu.shaping.eta(5))


# ----------------------------------------------------------------------------- SSP
@pytest.fixture(scope="module", params=FMU_KINDS)
def kind_dir(request, fmu_dir):
    """The folder of the native or the pythonfmu FMUs (the SSP tests run with both)."""
    return fmu_folder(fmu_dir, request.param)


@pytest.fixture(scope="module")
def ssp_other(kind_dir, other, tmp_path_factory):
    return write_ssp(other, tmp_path_factory.mktemp("ssp") / "HoveringClosedLoop.ssp", "full", kind_dir, 1.0)


def test_ssp_archive_content(ssp_other, other):
    from fmpy.ssp.ssd import read_ssd

    with zipfile.ZipFile(ssp_other) as zf:
        names = set(zf.namelist())
    assert {"SystemStructure.ssd", PARAMETER_SET, f"resources/{PLANT_FMU}", f"resources/{CONTROLLER_FMU}"} <= names
    ssd = read_ssd(str(ssp_other))  # validates against the SSP 1.0 schema
    assert [c.name for c in ssd.system.elements] == ["plant", "controller"]
    assert len(ssd.system.connections) == len(CONNECTIONS) == 24
    inline = {c.name: c.parameterBindings[0].parameterValues[0].parameters for c in ssd.system.elements}
    assert {p.name: p.value for p in inline["plant"]}["mass"] == "4500.0"
    assert {p.name: p.value for p in inline["controller"]}["eta10"] == "0.012"
    info = read_ssp_info(ssp_other)
    assert info.step == 1.0 and info.stop_time == 2e5
    assert info.parameters["plant.use_offsets"] == ("Boolean", False)
    assert info.parameters["controller.law"] == ("Integer", 1)
    assert not any(p.name.startswith("plant.plant") for p in read_parameter_set(ssp_other).parameters)


def test_fmpy_string_booleans_are_converted(ssp_other):
    """fmpy's read_ssv keeps "false" as a string, which its set_value turns into True."""
    from fmpy.ssp.ssd import read_ssv

    raw = {p.name: p.value for p in read_ssv(str(ssp_other), resource=PARAMETER_SET).parameters}
    assert raw["plant.use_offsets"] == "false" and (raw["plant.use_offsets"] != 0.0) is True
    typed = {p.name: p.value for p in read_parameter_set(ssp_other).parameters}
    assert typed["plant.use_offsets"] is False and typed["controller.law"] == 1


def test_master_jacobi_equals_fmpy_ssp_and_libcosim(kind_dir, other, ssp_other, private_tmp):
    """fmpy master (zoh-jacobi), fmpy's SSP runner and libcosim: the same trajectories to 1e-9.

    The engines differ only in the values the components see over the first step
    (fmpy: every connector 0; libcosim: propagated initial values); the master's
    jacobi_initial_z/u reproduce each.  The config differs from the FMU defaults, so
    the parameters each engine applies are checked too.
    """
    h, t_end = 1.0, 120.0
    runs = {}
    for label, kwargs in (("fmpy-init", FMPY_SSP_JACOBI), ("libcosim-init", {})):
        plant, ctrl = _fmu_pair(kind_dir, other)
        with plant, ctrl:
            runs[label] = run_coupled(plant, ctrl, t_end, h, "zoh-jacobi", progress=False, **kwargs)
    a = run_ssp_fmpy(ssp_other, t_end=t_end, step=h)
    b = run_ssp_libcosim(ssp_other, t_end=t_end, step=h)
    for ref, run in ((runs["fmpy-init"], a), (runs["libcosim-init"], b)):
        assert run.status == "ok", run.message
        assert run.t.shape == ref.t.shape and np.array_equal(run.t, ref.t)
        assert _rel(run.z, ref.z) < 1e-9
        assert _rel(run.z[:, 12:15], ref.z[:, 12:15]) < 1e-9
        assert _rel(run.u[:-1], ref.u[:-1]) < 1e-9
    assert np.all(a.u[:2] == 0.0)  # fmpy: zero connectors, then T = F = 0 for the all-zero state
    assert not np.allclose(b.u[0], 0.0)
    # the two engines agree once their start-up values are aligned: both follow the master's Jacobi
    assert _rel(runs["fmpy-init"].z[2:], runs["libcosim-init"].z[2:]) < 1e-2
    assert list(private_tmp.iterdir()) == []


def test_ssp_one_parameter_set_name_per_scenario(fmu_dir, other, ssp_other, tmp_path):
    """Every parameter set of an archive (both components' and the .ssv) has the scenario's
    name: an engine that applies one named set (OSP/ecos) applies it to both components."""
    for scenario, ssp in (("full", ssp_other), ("damping", write_ssp(other, tmp_path / "d.ssp", "damping", fmu_dir))):
        with zipfile.ZipFile(ssp) as zf:
            ssvs = [n for n in zf.namelist() if n.endswith(".ssv")]
            names = {ET.fromstring(zf.read(n)).get("name") for n in ssvs}
            ssd = ET.fromstring(zf.read("SystemStructure.ssd"))
        assert ssvs == [PARAMETER_SET]  # one .ssv per scenario
        inline = ssd.findall("ssd:System/ssd:Elements/ssd:Component/ssd:ParameterBindings/ssd:ParameterBinding/"
                             "ssd:ParameterValues/ssv:ParameterSet", SSP_NS)
        assert len(inline) == 2
        names |= {p.get("name") for p in inline}
        assert names == {parameter_set_name(scenario)} == {scenario}
        assert read_ssp_info(ssp).parameter_set == scenario


def test_ssp_has_the_openmodelica_fixed_step_master(fmu_dir, paper, tmp_path):
    """OMSimulator reads the system type from this annotation (pugixml: literal ``oms:`` names)."""
    ssp = write_ssp(paper, tmp_path / "s.ssp", "full", fmu_dir, 0.5)
    with zipfile.ZipFile(ssp) as zf:
        raw = zf.read("SystemStructure.ssd")
    master = ET.fromstring(raw).find(
        "ssd:System/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']/oms:Annotations/"
        "oms:SimulationInformation/oms:FixedStepMaster", SSP_NS)
    assert master is not None and master.get("description") == "oms-ma" and float(master.get("stepSize")) == 0.5
    for literal in (b"<ssd:Annotations>", b'<ssc:Annotation type="org.openmodelica">', b"<oms:Annotations>",
                    b"<oms:SimulationInformation>", b"<oms:FixedStepMaster ", f'xmlns:oms="{SSP_NS["oms"]}"'.encode()):
        assert literal in raw
    from fmpy.ssp.ssd import read_ssd

    read_ssd(str(ssp))  # still valid SSP 1.0 (the system's Annotations come last, as the schema orders them)


def test_ssp_archive_has_the_usual_file_mode(ssp_other, tmp_path):
    plain = tmp_path / "plain"
    plain.write_bytes(b"")  # what open() gives every other output under this umask (0644 under 022)
    assert stat.S_IMODE(ssp_other.stat().st_mode) == stat.S_IMODE(plain.stat().st_mode)
    umask = os.umask(0)
    os.umask(umask)
    assert stat.S_IMODE(ssp_other.stat().st_mode) == 0o666 & ~umask


def test_libcosim_applies_every_parameter_from_the_archive_alone(ssp_other, other):
    """libcosim (libcosimpy, nothing passed by hand) loads the archive; each FMU then holds
    exactly the archive's value of every one of its parameters, and the archive has a value
    for every parameter of both FMUs (none is left at an FMU default)."""
    from libcosimpy.CosimEnums import CosimVariableCausality, CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimObserver import CosimObserver

    info = read_ssp_info(ssp_other)
    execution = CosimExecution.from_ssp_file(str(ssp_other), step_size=10**9)
    observer = CosimObserver.create_last_value()
    execution.add_observer(observer)
    assert execution.step()
    read = {CosimVariableType.REAL.value: observer.last_real_values,
            CosimVariableType.INTEGER.value: observer.last_integer_values,
            CosimVariableType.BOOLEAN.value: observer.last_boolean_values}
    for comp in (PLANT, CONTROLLER):
        idx = execution.slave_index_from_instance_name(comp)
        params = {v.name.decode(): v for v in execution.slave_variables(idx)
                  if v.causality == CosimVariableCausality.PARAMETER.value}
        archive = {k.split(".", 1)[1]: v for k, (_, v) in info.parameters.items() if k.startswith(comp + ".")}
        assert set(params) == set(archive), comp
        held = {name: read[v.type](idx, [v.reference])[0] for name, v in params.items()}
        assert held == archive, comp  # exact: the values round-trip through repr()
    assert info.parameters["plant.mass"] == ("Real", other.spacecraft.mass)  # a value unlike the FMU default


def test_ssp_engine_failure_is_reported(fmu_dir, paper, tmp_path, private_tmp):
    ssp = write_ssp(paper, tmp_path / "bad.ssp", "full", fmu_dir, 1.0, rtol=1e-30)
    a = run_ssp_fmpy(ssp, t_end=5.0, step=1.0)
    assert a.status == "incomplete" and "plant failed at t = 0" in a.message and "step size" in a.message
    b = run_ssp_libcosim(ssp, t_end=5.0, step=1.0)
    assert b.status == "incomplete" and "plant" in b.message
    assert list(private_tmp.iterdir()) == []


# ----------------------------------------------------------------------------- failures
class NaNController:
    """An in-process controller that returns NaN from a given time on."""

    name = "nan-controller"

    def __init__(self, inner, t_bad: float) -> None:
        self.inner, self.t_bad = inner, t_bad

    def set_inputs(self, z):
        self.inner.set_inputs(z)

    def read_outputs(self, t):
        u = self.inner.read_outputs(t)
        return u * np.nan if t >= self.t_bad else u

    def do_step(self, t, h):
        self.inner.do_step(t, h)


def test_nan_from_controller_stops_cleanly(fmu_dir, paper, tmp_path, private_tmp):
    _, c, ctrl = _in_process(paper)
    with FMUPlant(fmu_dir / PLANT_FMU, plant_values(Setup.from_config(paper), rtol=1e-11)) as plant:
        run = run_coupled(plant, NaNController(c, t_bad=7.0), 20.0, 1.0, "zoh-gauss-seidel", progress=False)
        assert plant.fmu is not None
    assert plant.fmu is None  # freed
    assert run.status == "incomplete"
    assert run.message.startswith("plant failed at t = 7 s") and "T[1]" in run.message
    assert run.stats["failed_component"] == "plant" and run.stats["failed_at_s"] == 7.0
    assert run.t[-1] == 7.0 and np.all(np.isfinite(run.z))  # kept up to the last good step
    res = SimulationResult(run.t, run.z, run.u, ctrl, "full", 20.0, run.status, run.message, run.stats)
    paths = res.write(tmp_path / "out", figures=False)
    summary = json.loads(paths["json"].read_text())
    assert summary["status"] == "incomplete" and summary["t_end"] == 7.0 and summary["t_end_requested"] == 20.0
    assert "plant failed at t = 7 s" in summary["message"]
    assert paths["csv"].read_text().count("\n") == 1 + run.t.size
    assert list(private_tmp.iterdir()) == []
    assert not list((tmp_path / "out").glob(".*.tmp"))


def test_absurd_tolerance_fails_with_message(fmu_dir, paper, private_tmp):
    res = cosimulate(paper, "full", fmu_dir=fmu_dir, step=1.0, t_end=10.0, rtol=1e-30, progress=False)
    assert res.status == "incomplete"
    assert res.message.startswith("plant failed at t = 0 s") and "doStep returned Discard" in res.message
    assert "step size collapsed" in res.message  # the FMU's own log
    assert res.summary()["status"] == "incomplete" and res.t.size == 1
    assert list(private_tmp.iterdir()) == []


# ----------------------------------------------------------------------------- sampling effect
def test_zoh_pumps_energy_predictor_corrector_does_not(fmu_dir, paper):
    """Shaping only (F_C conserved in continuous time), h = 5 s, 2000 s through the FMUs."""
    drift = {}
    for coupling in ("zoh-gauss-seidel", "predictor-corrector"):
        res = cosimulate(paper, "shaping", fmu_dir=fmu_dir, step=5.0, coupling=coupling, t_end=2000.0,
                         output_step=5.0, progress=False)
        E = res.energy_error
        drift[coupling] = (E[-1] - E[0]) / E[0]
        if coupling == "zoh-gauss-seidel":
            assert np.all(np.diff(E[::40]) > 0)  # monotone growth
    assert drift["zoh-gauss-seidel"] > 0.05
    assert abs(drift["predictor-corrector"]) < 2e-3
    assert abs(drift["predictor-corrector"]) < drift["zoh-gauss-seidel"] / 100


# ----------------------------------------------------------------------------- CLI
def _cli(argv: list[str]) -> int:
    return cli_main(argv)


def test_cli_warns_for_pumping_choice(fmu_dir, tmp_path, capsys):
    base = ["cosim", "--config", str(PAPER), "--scenario", "shaping", "--t-end", "20", "--fmu-dir", str(fmu_dir),
            "--no-figures", "--no-progress"]
    assert _cli(base + ["--coupling", "zoh-gauss-seidel", "--out", str(tmp_path / "zoh")]) == 0
    err = capsys.readouterr().err
    assert "warning" in err and "pumps energy" in err and "predictor-corrector" in err
    assert _cli(base + ["--out", str(tmp_path / "pc")]) == 0
    assert "pumps energy" not in capsys.readouterr().err
    for name in ("timeseries.csv", "summary.json"):
        assert (tmp_path / "zoh" / name).is_file() and (tmp_path / "pc" / name).is_file()
    s = json.loads((tmp_path / "pc" / "summary.json").read_text())
    assert s["status"] == "ok" and s["coupling"] == "predictor-corrector" and s["engine"] == "fmpy"


def test_cli_jacobi_rate_is_three_times_gauss_seidel(paper):
    from asteroid_hover.analysis.linear import LinearAnalysis

    la = LinearAnalysis(paper)
    gs = cli_cosim.sampling_check(paper, "zoh-gauss-seidel", 1.0, analysis=la)
    ja = cli_cosim.sampling_check(paper, "zoh-jacobi", 1.0, analysis=la)
    pc = cli_cosim.sampling_check(paper, "predictor-corrector", 1.0, analysis=la)
    assert gs["pumps"] and ja["pumps"] and not pc["pumps"]
    assert 2.7 < ja["max_growth_rate"] / gs["max_growth_rate"] < 3.3
    assert math.isclose(1.0 / gs["max_growth_rate"], 3700.0, rel_tol=0.05)


def test_cli_incomplete_run_exit_1(fmu_dir, tmp_path, capsys):
    out = tmp_path / "bad"
    rc = _cli(["cosim", "--config", str(PAPER), "--scenario", "uncontrolled", "--t-end", "10", "--rtol", "1e-30",
               "--fmu-dir", str(fmu_dir), "--out", str(out), "--no-figures", "--no-progress"])
    assert rc == 1
    err = capsys.readouterr().err
    assert "run incomplete" in err and "plant failed at t = 0 s" in err and "AsteroidSpacecraft.fmu" in err
    assert json.loads((out / "summary.json").read_text())["status"] == "incomplete"


def test_cli_bad_input_exit_2(fmu_dir, tmp_path, capsys):
    assert _cli(["cosim", "--config", str(tmp_path / "missing.toml"), "--scenario", "full",
                 "--fmu-dir", str(fmu_dir)]) == 2
    assert _cli(["cosim", "--config", str(PAPER), "--scenario", "full", "--engine", "ssp",
                 "--coupling", "predictor-corrector", "--fmu-dir", str(fmu_dir)]) == 2
    assert "zoh-jacobi only" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        _cli(["cosim", "--config", str(PAPER), "--scenario", "full", "--step", "-1"])


def test_cli_ssp_and_engines(fmu_dir, tmp_path, capsys):
    ssp = tmp_path / "HoveringClosedLoop.ssp"
    assert _cli(["ssp", "--config", str(PAPER), "--out", str(ssp), "--fmu-dir", str(fmu_dir), "--step", "2"]) == 0
    assert read_ssp_info(ssp).step == 2.0
    for engine in ("ssp", "libcosim"):
        out = tmp_path / engine
        assert _cli(["cosim", "--config", str(PAPER), "--scenario", "full", "--engine", engine, "--t-end", "40",
                     "--output-step", "10", "--fmu-dir", str(fmu_dir), "--out", str(out), "--no-figures",
                     "--no-progress"]) == 0
        s = json.loads((out / "summary.json").read_text())
        assert s["status"] == "ok" and s["t_end"] == 40.0 and s["engine"] in ("fmpy-ssp", "libcosim")
        assert (out / "timeseries.csv").read_text().count("\n") == 1 + 5
    assert "pumps energy" in capsys.readouterr().err  # zoh-jacobi at 1 s


# ----------------------------------------------------------------------------- example
def test_example_script_runs(fmu_dir, tmp_path):
    """The example runs (its wall time against its 60 s budget: benchmarks/bench_wall.py)."""
    proc = subprocess.run([sys.executable, str(ROOT / "examples" / "cosim_paper.py"), "--fmu-dir", str(fmu_dir),
                           "--out", str(tmp_path / "example")], capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert "full law, predictor-corrector" in proc.stdout and "zoh-gauss-seidel" in proc.stdout
    assert (tmp_path / "example" / "summary.json").is_file()


# ----------------------------------------------------------------------------- one setup, worked out once
def test_one_equilibrium_per_cosim(fmu_dir, tmp_path, monkeypatch, capsys):
    """The host finds z_e once per config: cosimulate of a Setup not at all, the cosim command once.

    Counted at the only place a Setup finds it (core.setup binds find_equilibrium at import);
    the FMU slaves work out their own from their bundled copy of the core, which is not
    the host's module and not counted.
    """
    import asteroid_hover.core.setup as setup_module

    calls = []
    original = setup_module.find_equilibrium
    monkeypatch.setattr(setup_module, "find_equilibrium", lambda *a, **k: calls.append(1) or original(*a, **k))
    setup = Setup.load(PAPER)
    assert len(calls) == 1
    res = cosimulate(setup, "full", fmu_dir=fmu_dir, t_end=4.0)
    assert res.status == "ok" and len(calls) == 1  # the setup's z_e, not found again
    calls.clear()
    assert cli_main(["cosim", "--config", str(PAPER), "--scenario", "full", "--t-end", "4", "--fmu-dir",
                     str(fmu_dir), "--out", str(tmp_path / "full"), "--no-figures", "--no-progress"]) == 0
    assert len(calls) == 1  # the pumping check and the run share the command's one Setup


class _ForeignStatePlant:
    """A plant whose saved state is another instance's: every roll-back of the predictor-corrector
    hands the FMU a state it did not give out, which it must refuse."""

    def __init__(self, inner: FMUPlant, other: FMUPlant) -> None:
        self.inner, self.other = inner, other

    def __getattr__(self, name):
        return getattr(self.inner, name)

    def get_state(self):
        return self.other.get_state()


@pytest.mark.parametrize("kind", ["pythonfmu", "native"])
def test_a_refused_set_state_fails_the_call(fmu_dir, native_fmus, paper, kind):
    """Another instance's state is refused by either kind of plant FMU, and the refusal reaches the
    master as the call's failure: the native FMU returns fmi2Error, pythonfmu 0.7.0 can only log it
    (it returns OK from setFMUstate), and the master fails a call that logged an error."""
    path = fmu_dir / PLANT_FMU if kind == "pythonfmu" else native_fmus[2]["AsteroidSpacecraft"]
    values = plant_values(Setup.from_config(paper), rtol=1e-11)
    with FMUPlant(path, values, name="a") as a, FMUPlant(path, values, name="b") as b:
        with pytest.raises(ComponentError, match="setFMUstate .*from another instance"):
            b.set_state(a.get_state())
    _, c, _ = _in_process(paper)
    with FMUPlant(path, values, name="a") as a, FMUPlant(path, values, name="b") as b:
        run = run_coupled(_ForeignStatePlant(a, b), c, 5.0, 1.0, "predictor-corrector", progress=False)
    assert run.status == "incomplete" and run.message.startswith("a failed at t = 0 s")
    assert "setFMUstate" in run.message
