"""Bad input, interrupts and storage faults (issues 16 and 27): exit 2 naming the field,
Ctrl-C keeps what is done, nothing is lost silently.

* ``test_malformed_config``: malformed configs and options (and a non-UTF-8 file:
  ``test_non_utf8_config``), each through the CLI as a user runs it; every one exits 2
  with exactly one stderr line ``asteroid-hover: error:`` naming the right field (or the
  option typed), no traceback and no numpy RuntimeWarning, and the commands that build
  FMUs fail before building them.  ``test_hostile_input``: the same for the hostile inputs
  of issue 27 (nested TOML, /dev/zero, a FIFO, huge numbers, bad output paths, a file or
  junk FMUs as the FMU folder), each checked before any work.
* Interrupts: Ctrl-C (SIGINT) of ``simulate``, ``cosim`` and a study exits 130 with one
  line saying what was kept and how to resume, no traceback, no crash; a study's pool
  workers exit when its main process is killed; a restarted study removes the previous table.
* Storage: a disk that fills up (a file-size limit in a child, and a small tmpfs where one
  can be mounted) stops a study, ``simulate`` and ``cosim`` with one line naming the file
  and exit 1, the records on disk whole, the rerun resuming them; a read-only output folder
  is refused up front; bad records are quarantined once and recomputed; a second run into a
  folder in use is refused naming the holder; a run killed leaves nothing of the previous
  run to be read as its own.
"""

from __future__ import annotations

import fcntl
import json
import os
import pty
import re
import signal
import struct
import subprocess
import sys
import termios
import threading
import time
import warnings
from pathlib import Path

import pytest

from asteroid_hover.cli.main import main

ROOT = Path(__file__).resolve().parents[1]
PAPER = ROOT / "models" / "paper.toml"
PAPER_TEXT = PAPER.read_text()


def _config(tmp_path: Path, old: str | None = None, new: str = "", append: str = "", name: str = "c.toml") -> Path:
    """paper.toml with ``old`` replaced by ``new`` (each a " | "-separated list of lines to replace)."""
    text = PAPER_TEXT
    if old is not None:
        for o, n in zip(old.split(" | "), new.split(" | ")):
            assert o in text, o
            text = text.replace(o, n, 1)
    path = tmp_path / name
    path.write_text(text + append)
    return path


EXPLICIT_STATE = "\nstate = [" + ", ".join(["0.0"] * 3 + ["2.0", "0.0", "0.0", "0.0", "1.0", "0.0", "0.0", "0.0", "1.0"]
                                           + ["1156.5", "0.0", "0.0"] + ["0.0"] * 3) + "]\n"

# (id, config change (old, new) or None, extra TOML appended, command and options, the words of the message)
CASES = [
    ("mass-bool", ("mass = 5000.0", "mass = true"), "", ["equilibrium"], ["spacecraft.mass", "number"]),
    ("mu-string", ("mu = 94.0", 'mu = "94"'), "", ["equilibrium"], ["asteroid.mu", "number"]),
    ("omega-tiny", ("omega = 2.9089e-4", "omega = 1e-300"), "", ["equilibrium"], ["asteroid.omega"]),
    ("mass-tiny-stability-json", ("mass = 5000.0", "mass = 1e-300"), "", ["stability", "--json"],
     ["spacecraft.mass"]),
    ("mass-tiny-stability", ("mass = 5000.0", "mass = 1e-300"), "", ["stability"], ["spacecraft.mass"]),
    ("mu-huge", ("mu = 94.0", "mu = 1e300"), "", ["equilibrium"], ["asteroid.mu"]),
    ("mass-huge", ("mass = 5000.0", "mass = 1e308"), "", ["equilibrium"], ["spacecraft.mass"]),
    ("ixx-per-mass-huge", ("ixx_per_mass = 50.0", "ixx_per_mass = 1e9"), "", ["equilibrium"],
     ["spacecraft.ixx_per_mass"]),
    ("position-offset-huge", ("position_offset = [0.0, 0.03, 0.03]", "position_offset = [-1e300, 0.03, 0.03]"), "",
     ["simulate", "--scenario", "shaping"], ["initial.position_offset[1]"]),
    ("inside-body-simulate", ("omega = 2.9089e-4", "omega = 10.0"), "", ["simulate", "--scenario", "shaping"],
     ["equilibrium", "INSIDE the body", "--allow-inside-body"]),
    ("inside-body-omega-0.29", ("omega = 2.9089e-4", "omega = 2.9e-1"), "", ["simulate", "--scenario", "full"],
     ["equilibrium", "INSIDE the body"]),
    ("t-end-huge", None, "", ["simulate", "--scenario", "shaping", "--t-end", "1e30"], ["--t-end", "1e+12"]),
    ("samples-too-many", None, "", ["simulate", "--scenario", "shaping", "--t-end", "1e6", "--output-step", "1e-3"],
     ["--t-end", "--output-step", "limit"]),
    ("eta13-overflow", None, "", ["simulate", "--scenario", "full", "--t-end", "1.5e7", "--output-step", "100"],
     ["--t-end", "eta13"]),
    ("rtol", None, "", ["simulate", "--scenario", "shaping", "--rtol", "2"], ["--rtol"]),
    ("c20-nan", ("c20 = -0.2", "c20 = nan"), "", ["equilibrium"], ["asteroid.c20", "finite"]),
    ("c22-huge", ("c22 = 0.2", "c22 = 1e200"), "", ["equilibrium"], ["asteroid.c22"]),
    ("radius-negative", ("radius = 500.0", "radius = -5.0"), "", ["equilibrium"], ["asteroid.radius"]),
    ("body-radius-negative", ("radius = 500.0", "radius = 500.0\nbody_radius = -1.0"), "", ["equilibrium"],
     ["asteroid.body_radius"]),
    ("sigma-y-one", ("sigma_y = -0.4", "sigma_y = 1.0"), "", ["equilibrium"], ["spacecraft.sigma_y"]),
    ("axis", ('axis = "u"', 'axis = "w"'), "", ["equilibrium"], ["equilibrium.axis"]),
    ("root", ('axis = "u"', 'axis = "u"\nroot = 5'), "", ["equilibrium"], ["equilibrium.root"]),
    ("eta10-inf", ("eta10 = 0.01", "eta10 = inf"), "", ["stability"], ["shaping.eta10", "finite"]),
    ("eta2-string", ("eta2 = 1e-4", 'eta2 = "x"'), "", ["stability"], ["shaping.eta2", "number"]),
    ("eta2-huge", ("eta2 = 1e-4", "eta2 = 1e300"), "", ["stability"], ["shaping.W"]),
    ("law", ('law = "paper"', 'law = "magic"'), "", ["equilibrium"], ["dissipation.law"]),
    ("eta13-base", ("eta13_base = -1e-2", "eta13_base = 0.5"), "", ["equilibrium"], ["dissipation.eta13_base"]),
    ("eta13-growth", ("eta13_growth = 1.6", "eta13_growth = 0.0"), "", ["equilibrium"],
     ["dissipation.eta13_growth"]),
    ("damping-negative", ("damping_w = [80.0, 8000.0, 10500.0]", "damping_w = [-1.0, 8000.0, 10500.0]"), "",
     ["equilibrium"], ["dissipation.damping_w[1]"]),
    ("rotation-huge", ("rotation_deg = [0.0, 0.0, 10.0]", "rotation_deg = [0.0, 0.0, 1e9]"), "", ["equilibrium"],
     ["initial.rotation_deg[3]"]),
    ("rate-scale-bool", ("rate_scale = 1.0", "rate_scale = true"), "", ["equilibrium"],
     ["initial.rate_scale", "number"]),
    ("state-17", ("rate_scale = 1.0", "rate_scale = 1.0\nstate = [" + ", ".join(["0.0"] * 17) + "]"), "",
     ["equilibrium"], ["initial.state", "18"]),
    ("unknown-section", None, "\n[foo]\nx = 1\n", ["equilibrium"], ["foo", "unknown section"]),
    ("unknown-key", ("radius = 500.0", "radius = 500.0\ndensity = 2000.0"), "", ["equilibrium"],
     ["asteroid.density", "unknown key"]),
    ("toml-syntax", None, "\n[asteroid\n", ["equilibrium"], ["invalid TOML"]),
    ("scenario-t-end", None, "\n[scenario.full]\nt_end = -1.0\n", ["simulate", "--scenario", "full"],
     ["scenario.full.t_end"]),
    ("inertia-short", ("ixx_per_mass = 50.0 | sigma_x = 0.3 | sigma_y = -0.4", "inertia = [1.0, 1.0] | # | #"), "",
     ["equilibrium"], ["spacecraft.inertia", "3 numbers"]),
]
CASES.append(("state-off-manifold", ("rate_scale = 1.0", "rate_scale = 1.0" + EXPLICIT_STATE), "",
              ["simulate", "--scenario", "shaping"], ["initial.state", "Casimir manifold"]))
CASES.append(("state-off-manifold-cosim", ("rate_scale = 1.0", "rate_scale = 1.0" + EXPLICIT_STATE), "",
              ["cosim", "--scenario", "shaping"], ["initial.state", "Casimir manifold"]))
CASES.append(("cosim-t-end-huge", None, "", ["cosim", "--scenario", "full", "--t-end", "1e30"], ["--t-end"]))
CASES.append(("demo-horizon-negative", None, "", ["demo", "--horizon", "-1"], ["--horizon"]))
# issue 27: a scenario table's own value is checked also where an option overrides it
CASES.append(("scenario-t-end-overridden", None, "\n[scenario.full]\nt_end = -5.0\n",
              ["simulate", "--scenario", "full", "--t-end", "10"], ["scenario.full.t_end"]))
CASES.append(("output-step-huge", None, "", ["simulate", "--scenario", "shaping", "--output-step", "1e308"],
              ["--output-step", "1e+12"]))
CASES.append(("cosim-rtol", None, "", ["cosim", "--scenario", "shaping", "--rtol", "2"], ["--rtol", "< 1"]))
CASES.append(("simulate-rtol-zero", None, "", ["simulate", "--scenario", "shaping", "--rtol", "0"], ["--rtol"]))
CASES.append(("linear-inside-body", ("omega = 2.9089e-4", "omega = 10.0"), "", ["linear"],
              ["equilibrium", "INSIDE the body", "--allow-inside-body"]))
CASES.append(("long-array", ("position_offset = [0.0, 0.03, 0.03]",
                             "position_offset = [" + ", ".join(["1.0"] * 20000) + "]"), "", ["equilibrium"],
              ["initial.position_offset", "a list of 20000 items"]))
CASES.append(("deep-nesting", None, "\nx = " + "[" * 5000 + "]" * 5000 + "\n", ["equilibrium"], ["nested more than"]))
CASES.append(("too-big", None, "\n# " + "x" * 1_000_000 + "\n", ["equilibrium"], ["bytes", "limit"]))


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_malformed_config(tmp_path, capsys, case):
    name, change, append, command, words = case
    path = _config(tmp_path, *(change or (None, "")), append=append)
    argv = [command[0], "--config", str(path), *command[1:]]
    if command[0] in ("simulate", "cosim"):
        argv += ["--out", str(tmp_path / "out"), "--no-figures"]
    if command[0] == "cosim":
        argv += ["--fmu-dir", str(tmp_path / "fmus"), "--no-progress"]
    if command[0] == "demo":
        argv += ["--out", str(tmp_path / "demo")]
    code = _main(argv)
    lines = [_one_error_line(capsys, code)]
    for word in words:
        assert word in lines[0], (word, lines[0])
    # nothing was built or run before the validation
    assert not (tmp_path / "fmus").exists() and not (tmp_path / "demo" / "fmus").exists()
    assert not (tmp_path / "out").exists()


def test_malformed_config_count():
    assert len(CASES) >= 30


def _main(argv: list[str]) -> int:
    """The CLI in this process: its exit status (argparse's usage errors exit 2 too)."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no numpy RuntimeWarning may leak
        try:
            return main(argv)  # any exception here would be a traceback for the user
        except SystemExit as exc:
            return exc.code


def _one_error_line(capsys, code: int) -> str:
    """The one stderr line of an invalid input (``asteroid-hover[ COMMAND]: error: ...``)."""
    err = capsys.readouterr().err
    lines = [line for line in err.splitlines() if line.strip()]
    assert code == 2, err
    assert len(lines) == 1 and lines[0].startswith("asteroid-hover") and ": error: " in lines[0], err
    assert "Traceback" not in err
    assert len(lines[0]) < 500, lines[0][:600]  # no value is echoed whole
    return lines[0]


def _hostile_argv(tmp_path: Path, name: str) -> tuple[list[str], list[str]]:
    """(the CLI arguments, the words of the message) of one hostile input of issue 27."""
    out = ["--out", str(tmp_path / "out")]
    sim = ["simulate", "--config", str(PAPER), "--scenario", "shaping", "--t-end", "10", "--no-figures"]
    cosim = ["cosim", "--config", str(PAPER), "--scenario", "shaping", "--t-end", "10", "--no-figures",
             "--no-progress"]
    study = ["--no-figures", "--no-progress", *out]
    (tmp_path / "a_file").write_text("x")
    if name == "config-dev-zero":
        return ["equilibrium", "--config", "/dev/zero"], ["/dev/zero", "not a regular file"]
    if name == "config-fifo":
        os.mkfifo(tmp_path / "fifo.toml")
        return ["equilibrium", "--config", str(tmp_path / "fifo.toml")], ["fifo.toml", "not a regular file"]
    if name == "config-folder":
        return ["equilibrium", "--config", str(tmp_path)], ["not a regular file"]
    if name == "mc-seed-negative":
        return ["monte-carlo", "--seed", "-1", "--n", "2", *study], ["seed", ">= 0"]
    if name == "mc-position-huge":
        return ["monte-carlo", "--position", "1e308", "--n", "2", *study], ["position_m", "<= 1e+06"]
    if name == "mc-horizon-huge":
        return ["monte-carlo", "--horizon", "1e308", "--n", "2", *study], ["horizon", "samples"]
    if name == "mc-n-huge":
        return ["monte-carlo", "--n", "100000000", *study], ["N = 100,000,000", "limit"]
    if name == "map-grid-huge":
        return ["map-stability", "--grid", "sigma_x=0:1:100000000", *study], ["sigma_x", "limit of 1,000,000"]
    if name == "map-grid-product":
        return ["map-stability", "--grid", "sigma_x=0:1:10000", "--grid", "sigma_y=0:1:10000", *study], \
            ["10000 x 10000", "limit"]
    if name == "out-long-name":
        return [*sim, "--out", str(tmp_path / ("x" * 300))], ["--out", "longer than 255"]
    if name == "out-dev-null":
        return [*sim, "--out", "/dev/null"], ["--out", "/dev/null", "not a folder"]
    if name == "out-proc":
        return [*sim, "--out", "/proc/x/y"], ["--out", "cannot write in /proc"]
    if name == "out-existing-file":
        return [*sim, "--out", str(tmp_path / "a_file")], ["--out", "not a folder"]
    if name == "study-out-existing-file":
        return ["map-stability", "--grid", "sigma_x=0:1:3", "--no-progress", "--out", str(tmp_path / "a_file")], \
            ["--out", "not a folder"]
    if name == "ssp-out-dev-null":
        return ["ssp", "--config", str(PAPER), "--out", "/dev/null"], ["--out", "not a regular file"]
    if name == "fmu-dir-file":
        return [*cosim, "--fmu-dir", str(tmp_path / "a_file"), *out], ["FMU folder", "not a folder"]
    if name == "fmu-dir-junk":
        junk = tmp_path / "junk" / "native" / "fmi2"
        junk.mkdir(parents=True)
        for model in ("AsteroidSpacecraft", "HoveringController"):
            (junk / f"{model}.fmu").write_text("not a zip")
        return [*cosim, "--fmu-dir", str(tmp_path / "junk"), *out], ["AsteroidSpacecraft.fmu", "not an FMU"]
    raise KeyError(name)


HOSTILE = ["config-dev-zero", "config-fifo", "config-folder", "mc-seed-negative", "mc-position-huge",
           "mc-horizon-huge", "mc-n-huge", "map-grid-huge", "map-grid-product", "out-long-name", "out-dev-null",
           "out-proc", "out-existing-file", "study-out-existing-file", "ssp-out-dev-null", "fmu-dir-file",
           "fmu-dir-junk"]


@pytest.mark.parametrize("name", HOSTILE)
def test_hostile_input(tmp_path, capsys, name):
    """Each hostile input of issue 27: one line naming the option and the rule, exit 2, before any
    work (no output folder, no FMU built, no case run)."""
    argv, words = _hostile_argv(tmp_path, name)
    line = _one_error_line(capsys, _main(argv))
    for word in words:
        assert word in line, (word, line)
    assert not (tmp_path / "out").exists()
    assert not list(tmp_path.rglob("*.fmu")) or name == "fmu-dir-junk"


def test_a_utf8_bom_is_read(tmp_path, capsys):
    path = tmp_path / "bom.toml"
    path.write_bytes(b"\xef\xbb\xbf" + PAPER.read_bytes())
    assert main(["equilibrium", "--config", str(path), "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["R_e"] > 0


def test_non_utf8_config(tmp_path, capsys):
    path = tmp_path / "latin1.toml"
    path.write_bytes(PAPER_TEXT.replace("# The paper's case", "# Caf\xe9").encode("latin-1"))
    assert main(["equilibrium", "--config", str(path)]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("asteroid-hover: error:") and "not UTF-8" in err and "\n" not in err


def test_inside_body_is_a_warning_where_shown_and_allowed_on_request(tmp_path, capsys):
    path = _config(tmp_path, "omega = 2.9089e-4", "omega = 10.0")
    assert main(["equilibrium", "--config", str(path), "--json"]) == 0
    out, err = capsys.readouterr()
    assert json.loads(out)["inside_body"] is True and "WARNING" in err and "INSIDE the body" in err
    assert main(["stability", "--config", str(path)]) == 0
    out, err = capsys.readouterr()
    assert (out + err).count("INSIDE the body") == 1 and "INSIDE the body" in err  # once, loud, on stderr
    code = main(["simulate", "--config", str(path), "--scenario", "shaping", "--t-end", "20", "--no-figures",
                 "--quiet", "--allow-inside-body", "--out", str(tmp_path / "o")])
    assert code in (0, 1) and "INSIDE the body" in capsys.readouterr().err


def test_presets_flag_equilibria_inside_the_body(capsys):
    assert main(["presets"]) == 0
    out, err = capsys.readouterr()
    bennu_v = [line for line in out.splitlines() if line.split()[:2] == ["bennu", "v"]]
    assert bennu_v and "INSIDE THE BODY" in bennu_v[0]  # R_e = 17 m of a 290 m body
    assert "WARNING" in err


# --------------------------------------------------------------------------- interrupts
def _cli(*args: str) -> list[str]:
    return [sys.executable, "-c", "import sys; from asteroid_hover.cli.main import main; sys.exit(main())", *args]


#: A progress bar that has counted at least one step or sample: "...|   12/10000 [...".
_STEPS = re.compile(r"\|\s*([1-9][0-9]*)/")


#: How long an interrupted run is let go on between two checks of its event [s] (_interrupt).
SLICE_S = 0.05


def _as_typed_at_a_terminal() -> None:
    """The interrupted child's start (after fork): a lower priority (nice 10), so the test's polling is
    not starved, and Ctrl-C at its default, as in a user's foreground shell.  A suite started in the
    background by a non-interactive shell (``make test &``, nohup) inherits SIGINT ignored, which
    exec keeps and under which Python installs no KeyboardInterrupt: the study then ran to its end."""
    os.nice(10)
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _interrupt(argv: list[str], cwd: Path, ready) -> subprocess.CompletedProcess:
    """Start ``argv``, wait until ``ready(stderr so far)`` says the run is under way (an observable
    event: a line printed, a file grown), then Ctrl-C it.

    The child's stderr is a pseudo-terminal, as a user's is: the progress bar shows only on a
    terminal (``coupling.progress_bar``), and its counted steps are the event the runs wait for.
    The wait has no deadline of its own (pytest-timeout ends a hung test); a run that ends
    before the event fails the test. The child runs at a lower priority (nice 10), in a process
    group of its own, and only in slices: the whole group (the run and its pool workers) is
    stopped (SIGSTOP) while the event is checked and continued for ``SLICE_S`` between checks.
    However slowly this process is scheduled on a loaded machine, the run gets at most one slice
    past the event (a stopped group cannot run on while the test is starved); at the event the
    Ctrl-C is sent to the stopped run and the group continued.
    """
    master, slave = pty.openpty()
    # a terminal's size, as a user's has (tqdm draws nothing on a zero-width terminal)
    fcntl.ioctl(slave, termios.TIOCSWINSZ, struct.pack("HHHH", 24, 120, 0, 0))
    proc = subprocess.Popen(argv, cwd=cwd, stdout=subprocess.PIPE, stderr=slave, start_new_session=True,
                            preexec_fn=_as_typed_at_a_terminal)
    os.close(slave)  # the child holds the only copy: reading the master ends when the child is gone
    chunks: dict[str, list[bytes]] = {"out": [], "err": []}

    def read_tty() -> None:
        while True:
            try:
                data = os.read(master, 4096)
            except OSError:  # EIO: the child closed its side
                return
            if not data:
                return
            chunks["err"].append(data)

    readers = [threading.Thread(target=lambda: chunks["out"].extend(iter(lambda: proc.stdout.read1(4096), b"")),
                                daemon=True), threading.Thread(target=read_tty, daemon=True)]
    for r in readers:
        r.start()

    def text(key: str) -> str:
        return b"".join(chunks[key]).decode(errors="replace").replace("\r\n", "\n")

    while True:
        try:
            os.killpg(proc.pid, signal.SIGSTOP)  # a stopped child is not reaped: it cannot end meanwhile
        except ProcessLookupError:  # the group is gone: the run ended
            break
        if proc.poll() is not None or ready(text("err")):
            break
        os.killpg(proc.pid, signal.SIGCONT)
        time.sleep(SLICE_S)
    assert proc.poll() is None, ("ended before the event", proc.returncode, text("err")[-3000:])
    proc.send_signal(signal.SIGINT)
    os.killpg(proc.pid, signal.SIGCONT)
    proc.wait(timeout=300)
    for r in readers:
        r.join(timeout=60)
    os.close(master)
    return subprocess.CompletedProcess(argv, proc.returncode, text("out"), text("err"))


def _assert_one_interrupt_line(res: subprocess.CompletedProcess, *words: str) -> str:
    assert res.returncode == 130, (res.returncode, res.stderr[-3000:])
    assert "Traceback" not in res.stderr, res.stderr[-3000:]
    lines = [x for x in res.stderr.splitlines() if x.startswith("asteroid-hover: interrupted")]
    assert len(lines) == 1, res.stderr
    for word in words:
        assert word in lines[0], lines[0]
    return lines[0]


@pytest.mark.parametrize("engine, t_end, output_step", [
    ("python", "3e6", "20"),     # shaping only: it oscillates without end, so steps never grow (minutes in Python)
    ("compiled", "1e9", "1e5"),  # minutes in C with DOP853 (the C loop stops after its current output interval)
])
def test_ctrl_c_in_simulate_keeps_the_samples(tmp_path, engine, t_end, output_step):
    if engine == "compiled":
        from asteroid_hover.compiled.library import library

        if library() is None:  # built here, in the cache the child uses: its run starts at once
            pytest.skip("no C compiler")
    out = tmp_path / "run"
    # interrupted once the progress bar has counted samples (the run is under way, not importing)
    res = _interrupt(_cli("simulate", "--config", str(PAPER), "--scenario", "shaping", "--t-end", t_end,
                          "--output-step", output_step, "--engine", engine, "--method", "dop853", "--no-figures",
                          "--out", str(out)), tmp_path, ready=lambda err: _STEPS.search(err) is not None)
    _assert_one_interrupt_line(res, "kept", "rerun the same command")
    summary = json.loads((out / "summary.json").read_text())
    assert summary["status"] == "interrupted" and 0 < summary["t_end"] < float(t_end)
    assert summary["engine"] == engine
    assert (out / "timeseries.csv").is_file()


def test_ctrl_c_in_cosim_is_clean(tmp_path, fmu_dir):
    """Ctrl-C between FMI calls, never inside the slave's Python code: no fmi2Fatal, no crash at teardown.

    The horizon (9e6 s, ~4 min of native co-simulation on a quiet core) is not reached; the Ctrl-C comes once the
    progress bar has counted communication steps (the loop is under way)."""
    out = tmp_path / "run"
    res = _interrupt(_cli("cosim", "--config", str(PAPER), "--scenario", "damping", "--t-end", "9e6", "--output-step",
                          "1e4", "--no-figures", "--fmu-dir", str(fmu_dir), "--out", str(out)), tmp_path,
                     ready=lambda err: _STEPS.search(err) is not None)
    assert res.returncode != -signal.SIGSEGV
    _assert_one_interrupt_line(res, "kept")
    assert json.loads((out / "summary.json").read_text())["status"] == "interrupted"


def test_ctrl_c_in_a_study_then_resume(tmp_path):
    out = tmp_path / "map"
    n = 30  # 900 cases in 16 chunks of 57 (batch.run_study): the 15 after the first take ~5 s on two
    # quiet cores, against the test's 50 ms poll (400 cases once finished first under load 11)
    argv = _cli("map-stability", "--config", str(PAPER), "--grid", f"sigma_x=-0.9:0.9:{n}", "--grid",
                f"sigma_y=-0.9:0.9:{n}", "--workers", "2", "--no-figures", "--no-progress", "--out", str(out))
    store = out / "results.jsonl"
    # Ctrl-C as soon as some cases are stored: the first chunk
    res = _interrupt(argv, tmp_path, ready=lambda err: store.exists() and store.stat().st_size > 0)
    line = _assert_one_interrupt_line(res, "resume")
    from asteroid_hover.studies.batch import load_records

    kept = len(load_records(out / "results.jsonl"))
    assert f"{kept} finished case(s)" in line and 0 < kept < n * n
    assert not (out / "table.csv").exists()  # no table beside partial results
    done = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["done_before"] == kept and summary["run"]["executed"] == n * n - kept


_KILL_SCRIPT = """
import sys
from asteroid_hover.studies.batch import Study, echo_chunk, run_study
study = Study("sleepy", echo_chunk, [{"x": float(i), "sleep_s": 30.0} for i in range(8)], chunk_size=1)
run_study(study, sys.argv[1], backend="local", workers=2, progress=False)
"""


def _children(pid: int) -> list[int]:
    kids = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            kids.append(int(stat.parent.name))
    return kids


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="needs /proc")
@pytest.mark.parametrize("sig", [signal.SIGKILL, signal.SIGTERM], ids=["SIGKILL", "SIGTERM"])
def test_pool_workers_exit_when_the_study_process_dies(tmp_path, sig):
    proc = subprocess.Popen([sys.executable, "-c", _KILL_SCRIPT, str(tmp_path / "s")])
    deadline = time.time() + 30
    workers: list[int] = []
    while time.time() < deadline and len(workers) < 2:
        time.sleep(0.3)
        workers = _children(proc.pid)
    assert len(workers) >= 2, "the pool did not start"
    os.kill(proc.pid, sig)
    proc.wait(timeout=10)
    deadline = time.time() + 10  # the watchdog polls every 0.5 s
    alive = workers
    while time.time() < deadline and alive:
        time.sleep(0.2)
        alive = [w for w in workers if Path(f"/proc/{w}").exists() and
                 "Z" not in Path(f"/proc/{w}/stat").read_text().rsplit(")", 1)[1].split()[0]]
    assert not alive, f"workers {alive} outlived their parent"


def test_a_corrupt_line_is_skipped_and_reported_the_rest_kept(tmp_path):
    from asteroid_hover.studies.batch import Study, StudyWarning, echo_chunk, load_records, run_study

    study = Study("squares", echo_chunk, [{"x": float(i)} for i in range(20)])
    run_study(study, tmp_path, backend="serial", progress=False)
    path = tmp_path / "results.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    lines[7] = '{"case_id": "broken", "sta\n'  # a corrupt line in the middle
    path.write_text("".join(lines))
    corrupt: list[int] = []
    assert len(load_records(path, corrupt)) == 19 and corrupt == [8]
    with pytest.warns(StudyWarning, match="1 bad record"):
        run = run_study(study, tmp_path, backend="serial", progress=False)
    assert run.stats["done_before"] == 19 and run.stats["executed"] == 1  # only the lost case again
    assert (run.table["status"] == "ok").all()
    with warnings.catch_warnings():
        warnings.simplefilter("error", StudyWarning)  # reported once: the line was moved aside
        assert run_study(study, tmp_path, backend="serial", progress=False).stats["executed"] == 0


def test_a_restarted_study_removes_the_previous_table_and_summary(tmp_path):
    from asteroid_hover.studies.batch import Study, echo_chunk, run_study

    (tmp_path / "table.csv").write_text("x,y\n1,1\n")
    (tmp_path / "summary.json").write_text("{}")

    def stop(rec):
        raise KeyboardInterrupt  # killed after the first new case

    with pytest.raises(KeyboardInterrupt):
        run_study(Study("squares", echo_chunk, [{"x": float(i)} for i in range(5)]), tmp_path, backend="serial",
                  progress=False, on_record=stop)
    assert not (tmp_path / "table.csv").exists() and not (tmp_path / "summary.json").exists()
    assert len((tmp_path / "results.jsonl").read_text().splitlines()) == 1


# --------------------------------------------------------------------------- storage faults
def _limited(limit_bytes: int):
    """preexec_fn of a child whose files cannot grow past ``limit_bytes`` (RLIMIT_FSIZE): a write
    beyond fails with EFBIG, as a full disk fails with ENOSPC (SIGXFSZ ignored)."""
    import resource

    def limit() -> None:
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit_bytes, limit_bytes))
    return limit


def _whole_records(path: Path) -> int:
    """The number of lines of a results.jsonl, each a whole JSON record (asserted)."""
    data = path.read_bytes()
    assert data.endswith(b"\n") or not data, data[-200:]
    lines = data.splitlines()
    assert all(isinstance(json.loads(x), dict) for x in lines)
    return len(lines)


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_FSIZE, SIGXFSZ: Linux")
def test_disk_full_stops_a_study_keeping_whole_records_then_resumes(tmp_path):
    """The store hits its limit mid-study: one line naming results.jsonl and the reason, exit 1,
    every record on disk whole (none counted as a failed case), no table; the rerun resumes
    them and computes only the rest."""
    out = tmp_path / "map"
    argv = _cli("map-stability", "--grid", "sigma_x=-0.9:0.9:20", "--grid", "sigma_y=-0.9:0.9:20", "--workers", "2",
                "--no-figures", "--no-progress", "--out", str(out))
    full = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=600,
                          preexec_fn=_limited(60_000))
    lines = [x for x in full.stderr.splitlines() if x.strip()]
    assert full.returncode == 1, full.stderr[-3000:]
    assert len(lines) == 1 and lines[0].startswith("asteroid-hover: error: cannot write "), full.stderr[-3000:]
    assert "results.jsonl: File too large" in lines[0] and "rerun the same command to resume" in lines[0]
    kept = _whole_records(out / "results.jsonl")
    assert 0 < kept < 400 and f"its {kept} finished case(s) are kept whole" in lines[0]
    assert not (out / "table.csv").exists()
    done = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-2000:]
    summary = json.loads((out / "summary.json").read_text())
    assert summary["run"]["done_before"] == kept and summary["run"]["executed"] == 400 - kept
    assert _whole_records(out / "results.jsonl") == 400


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_FSIZE, SIGXFSZ: Linux")
def test_disk_full_in_the_table_writer_is_one_line(tmp_path):
    """The Parquet writer fails (the table larger than the limit): StorageError naming the file;
    the previous file stays, no temporary one is left."""
    script = ("import pandas as pd, sys\nfrom asteroid_hover.io import StorageError, write_table\n"
              "try:\n    write_table(sys.argv[1], pd.DataFrame({'x': range(200000)}))\n"
              "except StorageError as exc:\n    print(exc)\n")
    (tmp_path / "t.csv").write_text("old\n")
    proc = subprocess.run([sys.executable, "-c", script, str(tmp_path / "t.csv")], capture_output=True, text=True,
                          timeout=120, preexec_fn=_limited(100_000))
    assert proc.returncode == 0, proc.stderr[-2000:]
    assert "cannot write" in proc.stdout and "File too large" in proc.stdout, proc.stdout
    assert (tmp_path / "t.csv").read_text() == "old\n" and not list(tmp_path.glob(".t.*"))


@pytest.mark.skipif(sys.platform != "linux", reason="RLIMIT_FSIZE, SIGXFSZ: Linux")
@pytest.mark.parametrize("command, limit, what", [
    ("simulate", 600_000, "timeseries.csv: File too large"),
    ("cosim", 1_500_000, "timeseries.csv: File too large"),  # the FMUs (field kernels too) fit
    ("cosim", 100_000, "extracting AsteroidSpacecraft.fmu"),  # the temporary folder full: the FMU's binary
], ids=["simulate", "cosim", "cosim-extract"])
def test_disk_full_in_simulate_and_cosim_is_one_line(tmp_path, fmu_dir, command, limit, what):
    """timeseries.csv (2.4 MB) does not fit, or the FMU cannot be extracted: one line naming the
    file and the reason, exit 1, no traceback; nothing half-written is left."""
    out = tmp_path / "run"
    argv = [command, "--config", str(PAPER), "--scenario", "shaping", "--t-end", "4000", "--output-step", "1",
            "--no-figures", "--out", str(out)]
    argv += ["--fmu-dir", str(fmu_dir), "--no-progress"] if command == "cosim" else ["--quiet"]
    proc = subprocess.run(_cli(*argv), cwd=tmp_path, capture_output=True, text=True, timeout=600,
                          preexec_fn=_limited(limit))
    errors = [x for x in proc.stderr.splitlines() if x.startswith("asteroid-hover: error:")]
    assert proc.returncode == 1 and "Traceback" not in proc.stderr, proc.stderr[-3000:]
    assert len(errors) == 1 and what in errors[0], proc.stderr[-3000:]
    assert not (out / "timeseries.csv").exists() and not list(out.glob(".timeseries*"))


def _small_tmpfs(path: Path, size: str, *options: str) -> Path:
    """A tmpfs of ``size`` mounted at ``path`` (skip where mounting is not allowed)."""
    path.mkdir()
    proc = subprocess.run(["mount", "-t", "tmpfs", "-o", ",".join([f"size={size}", *options]), "tmpfs", str(path)],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here ({proc.stderr.strip() or proc.returncode})")
    return path


@pytest.fixture
def full_disk(tmp_path):
    mnt = _small_tmpfs(tmp_path / "small", "48k")
    yield mnt
    subprocess.run(["umount", str(mnt)])


@pytest.mark.skipif(sys.platform != "linux" or os.geteuid() != 0, reason="mounting a tmpfs needs root on Linux")
def test_a_full_disk_stops_a_study_with_enospc(full_disk, tmp_path):
    """The same as the file-size limit on a real full disk (a 48 kB tmpfs): ENOSPC."""
    out = full_disk / "map"
    argv = _cli("map-stability", "--grid", "sigma_x=-0.9:0.9:20", "--grid", "sigma_y=-0.9:0.9:20", "--workers", "2",
                "--no-figures", "--no-progress", "--out", str(out))
    proc = subprocess.run(argv, cwd=tmp_path, capture_output=True, text=True, timeout=600)
    lines = [x for x in proc.stderr.splitlines() if x.strip()]
    assert proc.returncode == 1 and len(lines) == 1, proc.stderr[-3000:]
    assert "No space left on device" in lines[0] and "kept whole" in lines[0]
    _whole_records(out / "results.jsonl")


@pytest.fixture
def read_only_dir(tmp_path):
    """A folder this process cannot write: a read-only mount as root, else mode 0555."""
    if os.geteuid() == 0:
        mnt = _small_tmpfs(tmp_path / "ro", "64k", "ro")
        yield mnt
        subprocess.run(["umount", str(mnt)])
    else:
        ro = tmp_path / "ro"
        ro.mkdir(mode=0o555)
        yield ro
        ro.chmod(0o755)


@pytest.mark.parametrize("command", ["simulate", "map-stability"])
def test_a_read_only_out_is_refused_up_front(read_only_dir, capsys, command):
    out = str(read_only_dir / "results")
    argv = (["simulate", "--config", str(PAPER), "--scenario", "shaping", "--t-end", "10", "--no-figures",
             "--out", out] if command == "simulate" else
            ["map-stability", "--grid", "sigma_x=0:1:3", "--no-progress", "--out", out])
    line = _one_error_line(capsys, _main(argv))
    assert "--out" in line and "cannot write in" in line and str(read_only_dir) in line


def test_bad_records_are_quarantined_once_and_recomputed(tmp_path):
    """A well-formed record with bad content ('ok' with a garbage result, a field of the wrong
    type, a case id that is not its parameters'), a corrupt line and a foreign object: moved
    once to results.quarantine.jsonl, reported once, their cases computed again; the table
    complete; the next run reports nothing."""
    from asteroid_hover.studies.batch import QUARANTINE_FILE, Study, echo_chunk, run_study

    study = Study("squares", echo_chunk, [{"x": float(i)} for i in range(20)])
    run_study(study, tmp_path, backend="serial", progress=False)
    path = tmp_path / "results.jsonl"
    lines = path.read_text().splitlines(keepends=True)
    recs = [json.loads(x) for x in lines]
    recs[3]["result"] = "garbage"
    recs[5]["result"]["y"] = "not a number"
    recs[9]["case_id"] = recs[10]["case_id"]
    lines[3], lines[5], lines[9] = (json.dumps(recs[k]) + "\n" for k in (3, 5, 9))
    lines[7] = '{"case_id": "broken", "sta\n'
    lines.insert(12, '["a", "list"]\n')
    path.write_text("".join(lines))
    notices: list[str] = []
    run = run_study(study, tmp_path, backend="serial", progress=False, on_notice=notices.append)
    assert len(notices) == 1 and "5 bad record(s) moved to results.quarantine.jsonl" in notices[0], notices
    assert run.stats["quarantined"] == 5 and run.stats["executed"] == 4  # cases 3, 5, 7, 9 again
    assert (run.table["status"] == "ok").all() and run.table["y"].tolist() == [float(i * i) for i in range(20)]
    side = [json.loads(x) for x in (tmp_path / QUARANTINE_FILE).read_text().splitlines()]
    assert len(side) == 5 and {"not valid JSON", "not a JSON object"} <= {s["reason"] for s in side}
    again = run_study(study, tmp_path, backend="serial", progress=False, on_notice=notices.append)
    assert len(notices) == 1 and again.stats["executed"] == 0 and again.stats["quarantined"] == 0


def test_a_bad_record_is_one_warning_line_in_the_cli(tmp_path):
    out = tmp_path / "map"
    argv = _cli("map-stability", "--grid", "sigma_x=-0.5:0.5:4", "--backend", "serial", "--no-figures",
                "--no-progress", "--out", str(out))
    assert subprocess.run(argv, capture_output=True, timeout=300).returncode == 0
    store = out / "results.jsonl"
    lines = store.read_text().splitlines(keepends=True)
    rec = json.loads(lines[1])
    rec["result"] = "garbage"
    lines[1] = json.dumps(rec) + "\n"
    store.write_text("".join(lines))
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    warnings_ = [x for x in proc.stderr.splitlines() if x.strip()]
    assert len(warnings_) == 1 and warnings_[0].startswith("asteroid-hover: warning: ") and \
        "1 bad record(s) moved" in warnings_[0], proc.stderr
    assert json.loads((out / "summary.json").read_text())["run"]["executed"] == 1


_HOLD_SCRIPT = """
import sys
from asteroid_hover.studies.batch import Study, echo_chunk, run_study
study = Study("sleepy", echo_chunk, [{"x": float(i), "sleep_s": 30.0} for i in range(4)], chunk_size=1)
run_study(study, sys.argv[1], backend="serial", progress=False)
"""


def test_a_second_run_into_a_folder_in_use_is_refused(tmp_path, capsys):
    """While a study runs into a folder, a second run into it exits 2 naming the holder (its
    pid); once the holder is gone (killed), the folder is free again."""
    from asteroid_hover.io import LOCK_FILE

    out = tmp_path / "s"
    holder = subprocess.Popen([sys.executable, "-c", _HOLD_SCRIPT, str(out)])
    try:
        lock = out / LOCK_FILE
        deadline = time.time() + 60
        while time.time() < deadline and not (lock.exists() and f"pid {holder.pid} " in lock.read_text()):
            time.sleep(0.05)
        line = _one_error_line(capsys, _main(["map-stability", "--grid", "sigma_x=0:1:3", "--backend", "serial",
                                              "--no-figures", "--no-progress", "--out", str(out)]))
        assert "in use by another run" in line and f"pid {holder.pid} " in line and "_HOLD_SCRIPT" not in line
    finally:
        holder.kill()
        holder.wait(timeout=30)
    from asteroid_hover.studies.batch import Study, echo_chunk, run_study

    run = run_study(Study("squares", echo_chunk, [{"x": 1.0}]), out, backend="serial", progress=False, resume=False)
    assert run.stats["executed"] == 1 and not (out / LOCK_FILE).exists()  # free again, and nothing left


@pytest.mark.parametrize("command", ["simulate", "cosim"])
def test_a_killed_run_leaves_no_earlier_results(tmp_path, fmu_dir, command):
    """SIGKILL of simulate or cosim into a folder holding an earlier run: that run's summary and
    series are gone from the moment the new run starts, so nothing reads as the new run's."""
    out = tmp_path / "run"
    out.mkdir()
    old = {"summary.json": '{"status": "ok"}', "timeseries.csv": "t\n0\n", "states.png": "png"}
    for name, text in old.items():
        (out / name).write_text(text)
    argv = [command, "--config", str(PAPER), "--scenario", "damping", "--t-end", "3e6" if command == "simulate"
            else "2e5", "--no-figures", "--out", str(out)]
    argv += ["--fmu-dir", str(fmu_dir), "--no-progress"] if command == "cosim" else ["--engine", "python", "--quiet"]
    proc = subprocess.Popen(_cli(*argv), cwd=tmp_path, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        # The event: the new run has removed the earlier run's outputs (the summary first, then the
        # series: killed between two removals, a series would linger). No deadline of its own
        # (pytest-timeout ends a hung test).
        while any((out / name).exists() for name in old) and proc.poll() is None:
            time.sleep(0.02)
        assert proc.poll() is None, proc.stderr.read()[-2000:]
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait(timeout=30)
    assert not any((out / name).exists() for name in old), sorted(p.name for p in out.iterdir())
