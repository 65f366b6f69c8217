"""Every command in the README and in docs/ runs as written.

Commands are taken from the fenced ``sh`` blocks (synopses with [optional] parts go in
plain blocks and are not run).  Quick ones are run exactly as
written (from the repository root, with the project's venv first on PATH); long ones
(full horizons, the main job, the studies at full size) are checked against the CLI's
own parser so that a renamed option or subcommand fails here.  ``make demo`` and
``make test`` themselves are run as written in a fresh clone by ``.ci/fresh_clone.sh``
(CI), which is not repeated inside the test suite.
"""

from __future__ import annotations

import os
import re
import shlex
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


@pytest.mark.parametrize("doc,line", COMMANDS, ids=[f"{d}:{c[:60]}" for d, c in COMMANDS])
def test_command_runs_as_written(doc, line):
    words = shlex.split(line)
    argv = _argv(words)
    env = dict(os.environ, PATH=f"{BIN}{os.pathsep}{os.environ.get('PATH', '')}", MPLBACKEND="Agg")
    if words[0] == "make":
        # The target exists and expands (dry run); CI runs it for real in a fresh clone.
        subprocess.run(["make", "-n", *words[1:]], cwd=ROOT, check=True, capture_output=True, env=env)
        return
    if argv is not None:
        if not _is_quick(argv):
            cli._parser().parse_args(argv)  # long run: the options must parse
            return
        words = [str(BIN / "asteroid-hover"), *argv]
    elif words[0] in ("python", "python3", ".venv/bin/python"):
        script = words[1] if len(words) > 1 else ""
        if script == "examples/paper_figures.py":  # about a minute: check its options only
            words = [*words, "--help"]
        words = [sys.executable, *words[1:]]
    elif words[0] in ("export", "eval", "fmpy", "cd", "pip"):
        pytest.skip(f"environment or third-party command, shown for reference: {line}")
    proc = subprocess.run(words, cwd=ROOT, capture_output=True, text=True, env=env, timeout=300)
    assert proc.returncode == 0, f"{doc}: `{line}` exited {proc.returncode}\n{proc.stderr[-2000:]}"
