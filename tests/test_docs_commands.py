"""Every command in the README and in docs/ runs as written.

Commands are taken from the fenced ``sh`` blocks (synopses with [optional] parts go in
plain blocks and are not run).  Quick ones are run exactly as
written (from the repository root, with the project's venv first on PATH); long ones
(full horizons, the main job, the studies at full size) are checked against the CLI's
own parser so that a renamed option or subcommand fails here.  ``make demo`` and
``make test`` themselves are run as written in a fresh clone by ``.ci/fresh_clone.sh``
(CI), which is not repeated inside the test suite.

Each distinct command runs once, in a temporary workspace laid out like the checkout
(``models/`` and ``examples/`` linked, ``docs/`` copied, ``build/fmus`` holding the session's
FMUs, so nothing is built twice and nothing is written into the checkout), and its output must
say what the command is for (:data:`EXPECTED`).  The build command of docs/fmus.md is the one
the session's FMUs come from (``fmu_build`` in conftest.py): its recorded run is checked.
"""

from __future__ import annotations

import os
import re
import shlex
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from asteroid_hover.cli import main as cli

ROOT = Path(__file__).resolve().parents[1]
BIN = Path(sys.executable).parent
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
#: Subcommands quick enough to run as written (seconds).
QUICK = {"equilibrium", "stability", "linear", "build-fmus", "fmu-env", "doctor", "ssp", "presets", "report"}
#: Horizons up to this are run as written [s].
QUICK_HORIZON = 20000.0


def _commands() -> list[tuple[str, str]]:
    found = []
    for doc in DOCS:
        text = doc.read_text(encoding="utf-8")
        for block in re.findall(r"^```(?:sh|bash|shell|console)\n(.*?)^```", text, flags=re.S | re.M):
            pending = ""
            for raw in block.splitlines():
                line = raw.strip()
                if line.startswith("$ ") and not pending:
                    line = line[2:]
                line = line.split(" #", 1)[0].strip()
                if line.endswith("\\"):  # continued on the next line, as in a shell
                    pending += line[:-1]
                    continue
                line, pending = (pending + line).strip(), ""
                if line and not line.startswith("#"):
                    found.append((doc.name, line))
    return found


COMMANDS = _commands()
def _key(line: str) -> str:
    """A command line without the path of the asteroid-hover executable (the docs write it both ways)."""
    words = shlex.split(line)
    if words and Path(words[0]).name == "asteroid-hover":
        words = ["asteroid-hover", *words[1:]]
    return shlex.join(words)


#: Each command once (the docs repeat some), with the documents that show it.
UNIQUE: dict[str, list[str]] = {}
for _doc, _line in COMMANDS:
    UNIQUE.setdefault(_key(_line), []).append(_doc)
#: ``build-fmus --out build/fmus`` is the ``--docs`` one less the docs page: that one runs (one build).
BUILD_ALSO_RUN = "asteroid-hover build-fmus --out build/fmus --docs docs/fmus.md"

#: What the output (stdout + stderr) of each subcommand or script must contain.
EXPECTED = {
    "equilibrium": ["R_e"], "stability": ["energy-Casimir"], "linear": ["shaping", "damping"],
    "simulate": ["final |R - R_e|"], "cosim": ["final |R - R_e|", "via fmpy"], "build-fmus": [".fmu"],
    "ssp": ["wrote ", ".ssp"], "report": ["report"], "fmu-env": ["PYTHONPATH"], "presets": ["eros"],
    "doctor": ["everything they need is there"], "examples/paper_figures.py": ["usage:"],
}


@pytest.fixture(scope="module")
def workspace(tmp_path_factory, fmu_dir) -> Path:
    """A folder laid out like the checkout for the commands' relative paths; build/fmus holds the
    session's FMUs (built once by the fmu_dir fixture)."""
    ws = tmp_path_factory.mktemp("docs_commands")
    for name in ("models", "examples"):
        (ws / name).symlink_to(ROOT / name, target_is_directory=True)
    shutil.copytree(ROOT / "docs", ws / "docs")
    shutil.copytree(fmu_dir, ws / "build" / "fmus")
    return ws


def _argv(words: list[str]) -> list[str] | None:
    """The asteroid-hover arguments of a command line, or None if it is not one."""
    if words and Path(words[0]).name == "asteroid-hover":
        return words[1:]
    return None


def _is_quick(argv: list[str]) -> bool:
    if not argv or argv[0] in QUICK:
        return True
    if "--help" in argv or "-h" in argv:
        return True
    if argv[0] in ("simulate", "cosim") and "--t-end" in argv:
        return float(argv[argv.index("--t-end") + 1]) <= QUICK_HORIZON
    return False


def test_the_docs_have_commands():
    assert len(COMMANDS) >= 10
    assert ("README.md", "make demo") in COMMANDS and ("README.md", "make test") in COMMANDS


@pytest.mark.parametrize("line", list(UNIQUE), ids=[f"{UNIQUE[c][0]}:{c[:60]}" for c in UNIQUE])
def test_command_runs_as_written(line, workspace, fmu_build):
    docs = ", ".join(UNIQUE[line])
    words = shlex.split(line)
    argv = _argv(words)
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", MPLBACKEND="Agg")
    if words[0] == "make":
        # The target exists and expands (dry run); CI runs it for real in a fresh clone.
        subprocess.run(["make", "-n", *words[1:]], cwd=ROOT, check=True, capture_output=True, env=env)
        return
    if argv is not None:
        if not _is_quick(argv) or (argv[0] == "build-fmus" and line != BUILD_ALSO_RUN and BUILD_ALSO_RUN in UNIQUE):
            cli._parser().parse_args(argv)  # long run, or run by another line: the options must parse
            return
        words = [str(BIN / "asteroid-hover"), *argv]
        what = argv[0]
    elif words[0] in ("python", "python3", ".venv/bin/python"):
        what = words[1] if len(words) > 1 else ""
        if what == "examples/paper_figures.py":  # about a minute: check its options only
            words = [*words, "--help"]
        words = [sys.executable, *words[1:]]
    else:
        assert words[0] in ("export", "eval", "fmpy", "cd", "pip"), f"{docs}: `{line}`: not a known kind of command"
        pytest.skip(f"environment or third-party command, shown for reference: {line}")
    if argv == fmu_build.args:  # the session's FMUs are this command's output (conftest.py): run once
        proc, workspace = fmu_build.proc, fmu_build.workspace
    else:
        proc = subprocess.run(words, cwd=workspace, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, f"{docs}: `{line}` exited {proc.returncode}\n{proc.stderr[-2000:]}"
    output = proc.stdout + proc.stderr
    for text in EXPECTED[what]:
        assert text in output, f"{docs}: `{line}`: {text!r} not in its output:\n{output[-2000:]}"
    if "--out" in words:  # what it was told to write is there, under the workspace
        out = workspace / words[words.index("--out") + 1]
        assert out.exists() and (out.is_file() or any(out.iterdir())), out
