"""The console script: `asteroid-hover equilibrium` and `asteroid-hover stability`."""

from __future__ import annotations

import json
import re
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
    assert "energy-Casimir certified (all 12 tangent eigenvalues > 0;" in out and "verdict: Lyapunov stable" in out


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
    assert err.startswith("asteroid-hover: error: ") and "no such file" in err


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
    (["build-fmus", "--platforms", "darwin64"], "--platforms"),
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


# ---------------------------------------------------------------------------- issue 28: the seams
def test_a_name_that_is_no_file_lists_the_shipped_cases(capsys) -> None:
    from asteroid_hover.io import SHIPPED_CONFIGS

    status, out, err = _run(capsys, "stability", "--config", "erosx")
    assert status == 2 and out == "" and err.count("\n") == 1
    assert "erosx" in err and "no shipped case" in err and all(name in err for name in SHIPPED_CONFIGS)


@pytest.mark.parametrize("text", ["", "# only a comment\n\n"])
def test_a_config_that_sets_nothing_is_refused(capsys, tmp_path: Path, text: str) -> None:
    path = tmp_path / "empty.toml"
    path.write_text(text)
    for command in (["equilibrium"], ["stability"], ["simulate", "--scenario", "full"], ["map-stability"]):
        status, out, err = _run(capsys, *command, "--config", str(path))
        assert status == 2 and out == "" and err.count("\n") == 1, command
        assert "sets nothing" in err and "--config paper" in err
    assert not (tmp_path / "build").exists()


def test_presets_takes_config_like_every_command(capsys) -> None:
    _, by_option, _ = _run(capsys, "presets", "--config", "eros", "--json")
    _, by_position, _ = _run(capsys, "presets", "eros", "--json")
    rows = json.loads(by_option)
    assert rows == json.loads(by_position) and {r["preset"] for r in rows} == {"eros"}


def _help(capsys, *command: str) -> str:
    with pytest.raises(SystemExit) as info:
        main([*command, "--help"])
    assert info.value.code == 0
    return capsys.readouterr().out


def test_help_texts_are_plain_and_complete(capsys) -> None:
    """Every command's --help: no argparse escapes (%%), no project-internal references (issue N)."""
    from asteroid_hover.cli.main import _parser

    commands = [a for a in _parser()._subparsers._group_actions[0].choices]
    assert {"monte-carlo", "saturation", "presets", "simulate"} <= set(commands)
    for command in commands:
        text = _help(capsys, command)
        assert "%%" not in text and not re.search(r"\bissue \d+", text), command
    simulate = " ".join(_help(capsys, "simulate").split())
    assert "--scenario NAME" in simulate and "[scenario.NAME] table" in simulate
    assert "{uncontrolled,shaping,full,damping}" not in simulate
    mc = " ".join(_help(capsys, "monte-carlo").split())
    assert "Wilson 95 % interval" in mc and "'config'" in mc


def test_monte_carlo_epsilon_says_when_it_is_not_the_configs(capsys, tmp_path: Path) -> None:
    from asteroid_hover.cli import studies
    from asteroid_hover.cli.main import _parser

    def spec(*extra: str):
        args = _parser(["monte-carlo"]).parse_args(["monte-carlo", "--config", str(PAPER), *extra])
        s = studies._mc_spec(args, 2)
        studies._note_epsilon(args, s)
        return s, capsys.readouterr().err

    default, note = spec()
    assert default.epsilon == 0.01 and note.count("\n") == 1
    assert "epsilon = 0.01" in note and "config's 1e-06" in note and "--epsilon config" in note
    own, quiet = spec("--epsilon", "config")
    assert own.epsilon is None and quiet == ""
    with pytest.raises(SystemExit) as info:
        spec("--epsilon", "-1")
    assert info.value.code == 2 and "--epsilon" in capsys.readouterr().err


def test_linear_design_gains_prints_a_dissipation_section_the_config_takes(capsys) -> None:
    import tomllib

    from asteroid_hover.core.params import Dissipation

    status, out, _ = _run(capsys, "linear", "--config", "bennu", "--design-gains")
    assert status == 0 and out.startswith("# [dissipation] gains designed for")
    keys = tomllib.loads(out)
    assert set(keys) == {"damping_w", "damping_v", "robust_damping_w", "robust_damping_v", "observer_l1",
                         "observer_l2", "dob_torque", "dob_force"}
    Dissipation(law="robust", **{k: tuple(v) if isinstance(v, list) else v for k, v in keys.items()})


def test_linear_export_writes_every_case_of_the_table(capsys, tmp_path: Path) -> None:
    from asteroid_hover.analysis.linear import ALL_CASES

    status, out, _ = _run(capsys, "linear", "--config", str(PAPER), "--export", str(tmp_path))
    assert status == 0
    table_cases = [line.split()[0] for line in out.splitlines() if line.split()[:1] and line.split()[0] in ALL_CASES]
    npz = np.load(tmp_path / "linear_model.npz")
    assert list(npz["cases"]) == list(ALL_CASES) == table_cases[:len(ALL_CASES)]
    assert f"the {len(ALL_CASES)} cases" in out
    # the robust law: u = K [dz, dx]; its closed loop's plant rows are [plant_A, 0] + plant_B K
    A, K = npz["robust_A"], npz["robust_K"]
    n_x = len(npz["robust_state_names"])
    assert A.shape == (18 + n_x, 18 + n_x) and K.shape == (6, 18 + n_x)
    plant = np.hstack([npz["plant_A"], np.zeros((18, n_x))]) + npz["plant_B"] @ K
    assert np.allclose(A[:18], plant, rtol=0, atol=1e-15 * np.abs(A).max())


def test_inside_the_body_is_warned_once(capsys, tmp_path: Path) -> None:
    from asteroid_hover.io import PRESET_DIR

    cfg = tmp_path / "eros_v.toml"
    cfg.write_text(re.sub(r'axis = "[^"]*"', 'axis = "v"', (PRESET_DIR / "eros.toml").read_text()))
    for command in ("equilibrium", "stability"):
        status, out, err = _run(capsys, command, "--config", str(cfg))
        assert status == 0
        assert (out + err).count("INSIDE the body") == 1, command


def test_controller_repr_is_one_line() -> None:
    from asteroid_hover.core.setup import Setup

    ctrl = Setup.load(PAPER).controller("paper")
    text = repr(ctrl)
    assert "\n" not in text and "array" not in text and len(text) < 300
    assert "law='paper'" in text and "eta10=0.01" in text and "axis='u'" in text


def test_progress_bars_only_on_a_terminal(monkeypatch) -> None:
    """The one progress bar of every run and study is off when stderr is not a terminal (a log)."""
    import io

    from asteroid_hover.coupling import progress_bar

    class Terminal(io.StringIO):
        def isatty(self) -> bool:
            return True

    for stream, shown in ((io.StringIO(), False), (Terminal(), True)):
        monkeypatch.setattr(sys, "stderr", stream)
        with progress_bar(10, True, desc="x") as bar:
            assert bar.disable is not shown
        with progress_bar(10, False, desc="x") as bar:
            assert bar.disable
    # and every bar of the package is that one
    package = ROOT / "toolbox" / "src" / "asteroid_hover"
    direct = [p.relative_to(package).as_posix() for p in package.rglob("*.py")
              if re.search(r"\btqdm\(", p.read_text(encoding="utf-8")) and p.name != "coupling.py"]
    assert direct == []


#: What `--help` and the light commands must not import: the heavy dependencies of the other commands.
HEAVY = ("control", "scipy.signal", "scipy.optimize", "scipy.integrate", "scipy.linalg", "scipy.special",
         "scipy.spatial", "matplotlib", "fmpy", "pythonfmu", "pandas", "pyarrow", "distributed", "sympy", "tqdm")


@pytest.mark.parametrize("argv, allowed", [
    (["--help"], ()),
    (["simulate", "--help"], ()),
    (["cosim", "--help"], ()),
    (["fmu-env"], ()),
    (["equilibrium", "--config", "paper"], ("scipy.",)),   # the radial balance's root finder: scipy.optimize
])
def test_light_commands_import_little(argv, allowed) -> None:
    """The imports a command pulls in, counted in a fresh interpreter (what its start time pays for)."""
    probe = ("import sys, contextlib, io\n"
             "from asteroid_hover.cli.main import main\n"
             "with contextlib.redirect_stdout(io.StringIO()):\n"
             "    try:\n"
             f"        main({argv!r})\n"
             "    except SystemExit:\n"
             "        pass\n"
             "print('\\n'.join(sorted(sys.modules)))\n")
    done = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, timeout=120, check=True)
    modules = set(done.stdout.split())
    assert "asteroid_hover.cli.main" in modules
    loaded = sorted(m for m in HEAVY if not m.startswith(allowed) and m in modules)
    assert loaded == [], f"{' '.join(argv)} imports {loaded}"


@pytest.mark.parametrize("command", [
    ["map-stability", "--grid", "sigma_x=0:0.5:2", "--grid", "sigma_y=0:0.5:2"],
    ["gain-study", "--no-simulate", "--points", "3"],
    ["monte-carlo", "-n", "2"],
    ["saturation", "-n", "1"],
    ["presets"],
])
def test_studies_without_their_extra_say_so_before_any_work(command, capsys, tmp_path, monkeypatch) -> None:
    """As after a plain `pip install`: pandas missing; one line naming the extra, exit 2, nothing written."""
    import importlib.util

    find_spec = importlib.util.find_spec
    monkeypatch.setattr(importlib.util, "find_spec", lambda name, *a: None if name == "pandas" else find_spec(name, *a))
    out = tmp_path / "out"
    status, stdout, err = _run(capsys, *command, "--out", str(out))
    assert status == 2 and stdout == "" and err.count("\n") == 1, err
    assert "pandas" in err and "pip install 'asteroid-hover[studies]'" in err
    assert not out.exists()


# ---------------------------------------------------------------------------- issue 28: texts from the run
def _summary(**kw):
    s = dict(status="ok", initial_position_error_m=50.0, final_position_error_m=1e-4, max_position_error_m=60.0,
             initial_attitude_error_deg=10.0, final_attitude_error_deg=1e-3, max_attitude_error_deg=11.0,
             initial_energy_error_J=100.0, final_energy_error_J=1e-3, energy_non_increasing=True)
    s.update(kw)
    return s


def test_behaviour_is_judged_on_position_and_attitude() -> None:
    from asteroid_hover.sim.results import FAR_ATTITUDE_DEG, SETTLED_FRACTION, behaviour

    assert behaviour(_summary()) == "converges"
    # the position has settled, the attitude has not: not "converges"
    assert behaviour(_summary(final_attitude_error_deg=0.96)) == "converging"
    assert behaviour(_summary(final_attitude_error_deg=0.96, energy_non_increasing=False)) == "bounded"
    # the attitude runs away while the position stays: "diverges"
    far = max(10 * 10.0, FAR_ATTITUDE_DEG) + 1  # beyond 10x its start and beyond 90 deg
    assert behaviour(_summary(max_attitude_error_deg=far, final_attitude_error_deg=far)) == "diverges"
    # the attitude grows at the end of a short run: "diverging"
    assert behaviour(_summary(final_attitude_error_deg=14.0, max_attitude_error_deg=14.0,
                              final_energy_error_J=100.0)) == "diverging"
    assert SETTLED_FRACTION == 0.01


def test_behaviour_thresholds_are_in_the_user_docs() -> None:
    from asteroid_hover.sim import results

    doc = (ROOT / "docs" / "simulation.md").read_text()
    section = doc.split("## How a run's behaviour is judged")[1].split("\n## ")[0]
    for word in results.BEHAVIOURS:
        assert f"`{word}`" in section, word
    for text in (f"{results.FAR_POSITION_M / 1000:g} km", f"{results.FAR_ATTITUDE_DEG:g} deg",
                 f"{results.SETTLED_FRACTION:.0%}".replace("%", " %"), f"{results.ARRIVED_POSITION_M:g} m",
                 f"{results.ARRIVED_ATTITUDE_DEG:g} deg"):
        assert text in section, text


def test_short_run_of_another_asteroid_texts_match_its_numbers(capsys, tmp_path) -> None:
    """simulate and the demo's notes on a non-paper asteroid over a short horizon: said from the run."""
    from asteroid_hover.cli.demo import agreement_text, behaviour_notes
    from asteroid_hover.sim.results import behaviour

    rows = []
    for scenario in ("shaping", "full", "damping"):
        out = tmp_path / scenario
        status, text, _ = _run(capsys, "simulate", "--config", "itokawa", "--scenario", scenario, "--t-end", "20000",
                               "--out", str(out), "--no-figures", "--quiet")
        assert status == 0
        s = json.loads((out / "summary.json").read_text())
        assert s["behaviour"] == behaviour(s)
        line = next(x for x in text.splitlines() if x.split()[:1] == ["behaviour"])
        assert line.split()[1] == s["behaviour"]
        if s["behaviour"] == "converges":  # both errors settled: converged in position and in attitude
            assert s["final_attitude_error_deg"] <= 0.01 * s["max_attitude_error_deg"]
            assert s["final_position_error_m"] <= 0.01 * s["max_position_error_m"]
        if s["time_to_1m_0.1deg_s"] is None:
            assert "time to 1 m / 0.1 deg     not reached" in text
        rows.append({"scenario": scenario, "behaviour": s["behaviour"], "t_end_s": s["t_end"]})
    notes = " ".join(behaviour_notes(rows))
    assert "2e5" not in notes and "paper" not in notes and "attitude" in notes
    for r in rows:
        assert (f"{r['scenario']} ({r['behaviour']} at 20000 s)" in notes) is (r["behaviour"] in ("converging",
                                                                                                   "diverging"))
    a = {"scenario": "full", "t_end_s": 2e4, "max_state_difference_per_scale": 1e-12,
         "wall_s": {"native": 23.0, "pythonfmu": 17.5}, "run_t_end_s": {"native": 2e5, "pythonfmu": 2e4}}
    assert "native 23 s for its 200000 s run" in agreement_text(a) and "pythonfmu 17.5 s for its 20000 s run" in \
        agreement_text(a)


def test_the_readmes_commands_never_write_into_the_demos_folder() -> None:
    """`make demo` writes build/demo; no command of the README (by its --out or its default) writes there,
    so the demo's overview and summary keep describing the files beside them."""
    import shlex

    from asteroid_hover.cli import demo
    from asteroid_hover.cli.main import _parser
    from asteroid_hover.cli.simulate import DEFAULT_OUT as SIMULATE_OUT

    assert f"--out {demo.DEFAULT_OUT}" in (ROOT / "Makefile").read_text()
    #: the folders of the commands whose --out default is worked out when they run
    resolved = {"simulate": SIMULATE_OUT, "cosim": Path("build/results"), "map-stability": Path("build/studies"),
                "gain-study": Path("build/studies"), "monte-carlo": Path("build/studies"),
                "saturation": Path("build/studies")}
    readme = (ROOT / "README.md").read_text()
    lines = [line.split("#")[0] for line in readme.splitlines() if line.startswith(".venv/bin/asteroid-hover ")]
    assert len(lines) > 10
    for line in lines:
        argv = shlex.split(line)[1:]
        args = _parser(argv).parse_args(argv)
        out = getattr(args, "out", None) or resolved.get(args.command)
        fmu_dir = getattr(args, "fmu_dir", None)
        for path in (out, fmu_dir):
            if path is not None:
                assert not Path(path).resolve().is_relative_to(demo.DEFAULT_OUT.resolve()), line
