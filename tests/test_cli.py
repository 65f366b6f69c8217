"""The console script: `asteroid-hover equilibrium` and `asteroid-hover stability`."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from asteroid_hover.cli.main import main
from asteroid_hover.analysis.energy_casimir import COEFFICIENT_NAMES

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper.toml"


def _run(capsys: pytest.CaptureFixture[str], *argv: str) -> tuple[int, str, str]:
    status = main(list(argv))
    out, err = capsys.readouterr()
    return status, out, err


def test_equilibrium_json(capsys) -> None:
    status, out, err = _run(capsys, "equilibrium", "--config", str(PAPER), "--json")
    assert status == 0 and err == ""
    data = json.loads(out)
    assert data["axis"] == "u"
    assert round(data["R_e"], 3) == 1156.518
    assert data["roots"] == [data["R_e"]]
    assert len(data["z_e"]) == 18 and len(data["multipliers"]) == 6
    assert data["z_e"][12] == data["R_e"]
    assert data["gradient_residual"] < 1e-15


def test_stability_json(capsys) -> None:
    status, out, _ = _run(capsys, "stability", "--config", str(PAPER), "--json")
    assert status == 0
    data = json.loads(out)
    for key in ("R_e", "z_e", "multipliers", "coefficients", "coefficients_controlled",
                "tangent_eigenvalues", "tangent_eigenvalues_controlled", "violated",
                "violated_controlled", "stable", "stable_controlled"):
        assert key in data, key
    assert len(data["z_e"]) == 18 and len(data["multipliers"]) == 6
    assert list(data["coefficients"]) == list(COEFFICIENT_NAMES)
    assert list(data["coefficients_controlled"]) == list(COEFFICIENT_NAMES)
    assert len(data["tangent_eigenvalues"]) == len(data["tangent_eigenvalues_controlled"]) == 12
    assert data["violated"] == ["A1", "A0", "B0", "C0"] and data["stable"] is False
    assert data["violated_controlled"] == [] and data["stable_controlled"] is True
    assert data["coefficients"]["A1"] == pytest.approx(9.1519e15, rel=1e-4)
    assert data["coefficients_controlled"]["A1"] == pytest.approx(-9.4299e16, rel=1e-4)
    assert data["gains"] == {"eta2": 1e-4, "eta3": 1e-4, "eta6": 1e-4, "eta10": 0.01,
                             "eta11": 1e-4, "eta12": 1e-4}
    assert np.shape(data["shaping_W"]) == (12, 12)


def test_uncontrolled_json_still_has_both(capsys) -> None:
    _, out, _ = _run(capsys, "stability", "--config", str(PAPER), "--json", "--uncontrolled")
    assert json.loads(out)["stable_controlled"] is True


def test_stability_table(capsys) -> None:
    status, out, _ = _run(capsys, "stability", "--config", str(PAPER))
    assert status == 0
    assert "controlled" in out and "eta10 = 0.01" in out
    a1 = next(line for line in out.splitlines() if line.split()[:1] == ["A1"])
    assert a1.split() == ["A1", "<", "0", "9.1519e+15", "FAIL", "-9.4299e+16", "ok"]
    assert "not certified" in out and "violated: A1, A0, B0, C0" in out and "verdict: unstable" in out
    assert "energy-Casimir certified (all 12 tangent eigenvalues > 0)" in out and "verdict: Lyapunov stable" in out


def test_uncontrolled_table(capsys) -> None:
    _, out, _ = _run(capsys, "stability", "--config", str(PAPER), "--uncontrolled")
    a1 = next(line for line in out.splitlines() if line.split()[:1] == ["A1"])
    assert a1.split() == ["A1", "<", "0", "9.1519e+15", "FAIL"]
    assert "  controlled" not in out and "gains" not in out


def test_equilibrium_table(capsys) -> None:
    _, out, _ = _run(capsys, "equilibrium", "--config", str(PAPER))
    assert "R_e                 1156.518171 m" in out
    assert "mu_3" in out and "kg m^2/s" in out


@pytest.mark.parametrize("command", ["equilibrium", "stability"])
def test_missing_file_exits_2_with_one_line(capsys, tmp_path: Path, command: str) -> None:
    status, out, err = _run(capsys, command, "--config", str(tmp_path / "missing.toml"))
    assert status == 2 and out == ""
    assert err.endswith("\n") and err.count("\n") == 1
    assert err.startswith("asteroid-hover: error: ") and "cannot read" in err


@pytest.mark.parametrize(("replace", "by", "words"), [
    ("mu = 94.0", "mu = -94.0", "asteroid.mu: must be > 0"),
    ('axis = "u"', 'axis = "v"', "no relative equilibrium on the v axis"),
    ("[asteroid]", "[asteroid\n", "invalid TOML"),
    ("c22 = 0.2", "c22 = 0.2\nc44 = 0.1", "asteroid.c44: unknown key"),
])
def test_bad_parameters_exit_2_with_one_line(capsys, tmp_path: Path, replace: str, by: str, words: str) -> None:
    path = tmp_path / "bad.toml"
    path.write_text(PAPER.read_text().replace(replace, by, 1))
    status, out, err = _run(capsys, "stability", "--config", str(path), "--json")
    assert status == 2 and out == ""
    assert err.count("\n") == 1 and err.startswith("asteroid-hover: error: ")
    assert words in err


def test_help_states_units(capsys) -> None:
    with pytest.raises(SystemExit) as info:
        main(["stability", "--help"])
    assert info.value.code == 0
    out = capsys.readouterr().out
    assert "SI units (m, kg, s, rad)" in out and "--uncontrolled" in out


def test_console_script(tmp_path: Path) -> None:
    script = Path(sys.executable).with_name("asteroid-hover")
    done = subprocess.run([str(script), "stability", "--config", str(PAPER), "--json"],
                          capture_output=True, text=True, timeout=60, check=False)
    assert done.returncode == 0, done.stderr
    assert json.loads(done.stdout)["stable_controlled"] is True
    bad = subprocess.run([str(script), "equilibrium", "--config", str(tmp_path / "none.toml")],
                         capture_output=True, text=True, timeout=60, check=False)
    assert bad.returncode == 2 and bad.stdout == ""
    assert bad.stderr.startswith("asteroid-hover: error: ") and "Traceback" not in bad.stderr


def test_usage_errors_exit_2(capsys) -> None:
    for argv in ([], ["stability"], ["orbit", "--config", str(PAPER)]):
        with pytest.raises(SystemExit) as info:
            main(argv)
        assert info.value.code == 2
    assert "asteroid-hover: error:" in capsys.readouterr().err


@pytest.mark.parametrize("argv, option", [
    (["cosim", "--config", "paper", "--scenario", "shaping", "--t-end", "-5"], "--t-end"),
    (["cosim", "--config", "paper", "--scenario", "shaping", "--step", "0"], "--step"),
    (["simulate", "--config", "paper"], "--scenario"),
    (["linear", "--config", "paper", "--bogus"], "--bogus"),
])
def test_usage_errors_are_one_line(argv, option, capsys):
    """A usage error reads like every other error: one line naming the option, exit 2, no usage block."""
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and option in err[0] and err[0].startswith("asteroid-hover"), err
    assert "usage:" not in err[0]


def test_cosim_runs_a_scenario_of_the_config(tmp_path, fmu_dir, capsys):
    """Every scenario a config defines runs through the FMUs too, as it does in-process."""
    cfg = tmp_path / "mine.toml"
    cfg.write_text(PAPER.read_text() + '\n[scenario.mine]\nlaw = "damping"\nt_end = 40.0\noutput_step = 10.0\n')
    assert main(["cosim", "--config", str(cfg), "--scenario", "mine", "--fmu-dir", str(fmu_dir),
                 "--out", str(tmp_path / "out"), "--no-progress"]) == 0
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["scenario"] == "mine" and summary["t_end"] == pytest.approx(40.0)
    assert main(["cosim", "--config", str(cfg), "--scenario", "theirs", "--fmu-dir", str(fmu_dir)]) == 2
    assert "unknown scenario 'theirs'" in capsys.readouterr().err
