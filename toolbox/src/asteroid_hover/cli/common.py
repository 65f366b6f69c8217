"""What every command of ``asteroid-hover`` shares: registration and the common options.

The convention (see :mod:`asteroid_hover.cli.main`): each command module has one
``register(subparsers)`` that adds its commands with :func:`add_command`; each
command is a function ``args -> exit status``.  The options several commands take
are defined here once: :func:`add_config` (``--config``), :func:`add_out`
(``--out``), :func:`add_json` (``--json``), :func:`add_progress`
(``--no-progress``, alias ``--quiet``, giving ``args.progress``) and :func:`add_engine`
(``--engine``, ``--method``: who integrates in-process, and how).  A command raises
:class:`~asteroid_hover.core.params.ParameterError` on bad input; only
:func:`asteroid_hover.cli.main.main` turns it into exit status 2.

The option types check a value when the command line is read, before any work: an output
path (:func:`output_dir`, :func:`output_file`: a name too long, a file where a folder is
wanted, a folder that cannot be written), and the numbers (:func:`positive`,
:func:`tolerance`, :func:`number_in`, :func:`count_in`).

Examples
--------
>>> import argparse
>>> parser = argparse.ArgumentParser(prog=PROG)
>>> add_progress(parser)
>>> parser.parse_args(["--quiet"]).progress, parser.parse_args([]).progress
(False, True)
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import Any, Callable, NoReturn

from ..compiled.engine import ENGINES, METHODS
from ..core.params import RULES, ParameterError
from ..io import SHIPPED_CONFIGS, config_path, jsonable, output_problem

__all__ = ["PROG", "CONFIG_HELP", "Parser", "add_command", "wanted", "check_config", "check_configs", "add_config",
           "add_out", "add_json", "add_progress", "add_engine", "positive", "tolerance", "number_in", "count_in",
           "output_dir", "output_file", "print_json", "warn"]

PROG = "asteroid-hover"
CONFIG_HELP = ("TOML parameter file in SI units (m, kg, s, rad), or a shipped case by name: "
               f"{', '.join(SHIPPED_CONFIGS)}; format in docs/parameters.md")

Command = Callable[[argparse.Namespace], int]


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one line, like every other error of the CLI.

    ``asteroid-hover cosim: error: argument --step: must be a finite number > 0, got 0
    (asteroid-hover cosim --help)`` on stderr, exit status 2; the usage block appears only
    with ``--help``.  Sub-command parsers inherit the class.
    """

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {' '.join(message.split())} (see {self.prog} --help)\n")


def add_command(subparsers: argparse._SubParsersAction, name: str, func: Command, *, help: str,
                description: str) -> argparse.ArgumentParser:
    """Add the command ``name`` run by ``func(args) -> exit status``; returns its parser for its options."""
    parser = subparsers.add_parser(name, help=help, description=description)
    parser.set_defaults(func=func)
    return parser


def wanted(subparsers: argparse._SubParsersAction, name: str) -> bool:
    """Whether to add the options of the command ``name``: :func:`~asteroid_hover.cli.main.main`
    builds the options of the command typed only (``subparsers.wanted``), so a command whose options
    need a heavy module (their defaults) costs nothing to the others and to ``--help``."""
    return getattr(subparsers, "wanted", None) in (None, name)


#: The options that hold parameter files (``--config``; ``presets`` takes several), checked by
#: :func:`check_configs` before a command runs.
CONFIG_DESTS = ("config", "configs", "files")
#: Files up to this size [bytes] are checked for being empty by :func:`check_config`.
_SMALL_FILE = 1 << 16


def check_config(path: Path, option: str = "--config") -> None:
    """Raise ParameterError (one line, exit 2) for a parameter file that is not there, or that sets nothing.

    A name that is neither a file nor a shipped case says which cases are shipped; a file that
    sets nothing (empty, or comments only) is refused rather than run silently on the defaults.
    Everything else is left to reading the file, which names the field and the rule.
    """
    if not path.exists():
        raise ParameterError(f"{option} {path}: no such file, and no shipped case of that name (shipped: "
                             f"{', '.join(SHIPPED_CONFIGS)})")
    if path.is_file() and path.stat().st_size <= _SMALL_FILE:
        import tomllib

        try:
            empty = not tomllib.loads(path.read_text(encoding="utf-8"))
        except (OSError, UnicodeDecodeError, tomllib.TOMLDecodeError, RecursionError):
            empty = False  # reading it again (core.params.read_toml) reports what is wrong
        if empty:
            raise ParameterError(f"{option} {path}: the file sets nothing (no table such as [asteroid]); write "
                                 "the values to use (docs/parameters.md), or give --config paper for the paper's "
                                 "case")


def check_configs(args: argparse.Namespace) -> None:
    """:func:`check_config` on every parameter file of the parsed command line (:data:`CONFIG_DESTS`)."""
    for dest in CONFIG_DESTS:
        value = getattr(args, dest, None)
        for path in (value if isinstance(value, list) else [value]):
            if isinstance(path, Path):
                check_config(path, "--config" if dest != "files" else "FILE")


def add_config(parser: argparse.ArgumentParser, *, default: Path | None = None, help: str = CONFIG_HELP) -> None:
    """``--config FILE`` (a path, or a shipped case by name: :func:`~asteroid_hover.io.config_path`;
    checked by :func:`check_configs`): required unless a default is given."""
    parser.add_argument("--config", required=default is None, default=default, type=config_path, metavar="FILE",
                        help=help)


def add_out(parser: argparse.ArgumentParser, *, default: Path | None, help: str, metavar: str = "DIR") -> None:
    """``--out DIR`` (or FILE), the output location of the command, checked when read."""
    parser.add_argument("--out", type=output_file if metavar == "FILE" else output_dir, default=default,
                        metavar=metavar, help=help)


def output_dir(text: str) -> Path:
    """argparse type: a folder this process can write into (it need not exist yet)."""
    problem = output_problem(text, "dir")
    if problem is not None:
        raise argparse.ArgumentTypeError(f"{_shown(text)}: {problem}")
    return Path(text)


def output_file(text: str) -> Path:
    """argparse type: a file this process can write (it need not exist yet)."""
    problem = output_problem(text, "file")
    if problem is not None:
        raise argparse.ArgumentTypeError(f"{_shown(text)}: {problem}")
    return Path(text)


def _shown(text: str, limit: int = 80) -> str:
    """``text`` as a message shows it: at most ``limit`` characters."""
    return text if len(text) <= limit else f"{text[:limit - 20]}...({len(text)} characters)"


def add_json(parser: argparse.ArgumentParser, *,
             help: str = "print one JSON object (SI units, as in the tables) instead of the tables") -> None:
    """``--json``: machine-readable output on stdout."""
    parser.add_argument("--json", action="store_true", help=help)


def print_json(obj: Any) -> None:
    """The ``--json`` output: one JSON object (non-finite numbers as null, :func:`~asteroid_hover.io.jsonable`)."""
    print(json.dumps(jsonable(obj), indent=2, allow_nan=False))


def add_progress(parser: argparse.ArgumentParser) -> None:
    """``--no-progress`` (alias ``--quiet``): no progress bar; ``args.progress`` is the flag."""
    parser.add_argument("--no-progress", "--quiet", dest="progress", action="store_false", help="no progress bar")


def add_engine(parser: argparse.ArgumentParser, *, what: str) -> None:
    """``--engine {compiled,python}`` and ``--method {auto,dop853,rosenbrock,radau,auto-radau}``
    (``args.engine``, ``args.method``; None: the defaults of :func:`~asteroid_hover.compiled.engine.resolve_engine` and
    :func:`~asteroid_hover.compiled.engine.resolve_method`) for the in-process ``what``."""
    parser.add_argument("--engine", choices=ENGINES, default=None,
                        help=f"who integrates {what}: compiled, the generated C built on first use with the system "
                             "C compiler, or python, the reference implementation, about 50 times slower (default: "
                             "compiled when a C compiler is found, else python with a warning); results record it")
    parser.add_argument("--method", choices=METHODS, default=None,
                        help="the compiled engine's integrator: auto (default) DOP853 with a switch to the stiff "
                             "RODAS4 where the loop turns stiff, dop853, rosenbrock (RODAS4), radau (Radau IIA), or "
                             "auto-radau (auto with Radau; the default of a truth Monte Carlo) (docs/stiff.md); the "
                             "python engine runs dop853")


def _float(text: str) -> float:
    try:
        return float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {_shown(repr(text))}") from None


def positive(text: str) -> float:
    """argparse type: a finite number > 0."""
    value = _float(text)
    if not (math.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {_shown(text)}")
    return value


def tolerance(text: str) -> float:
    """argparse type: a relative tolerance, the FMU parameter's rule (``fmu.rtol``: in (0, 1))."""
    value = _float(text)
    rule = RULES["fmu.rtol"]
    if not rule.passes(value):
        raise argparse.ArgumentTypeError(f"must be {rule.message}, got {_shown(text)}")
    return value


def number_in(low: float, high: float, what: str = "") -> Callable[[str], float]:
    """argparse type: a number in [low, high] (finite); ``what`` names its unit in the message."""
    def check(text: str) -> float:
        value = _float(text)
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be a number >= {low:g} and <= {high:g}{what}, got {_shown(text)}")
        return value
    return check


def count_in(low: int, high: int, what: str = "") -> Callable[[str], int]:
    """argparse type: an integer in [low, high]."""
    def check(text: str) -> int:
        try:
            value = int(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"not an integer: {_shown(repr(text))}") from None
        if not low <= value <= high:
            raise argparse.ArgumentTypeError(f"must be an integer >= {low} and <= {high}{what}, got {_shown(text)}")
        return value
    return check


def warn(message: str) -> None:
    """One warning line on stderr."""
    print(f"{PROG}: warning: {message}", file=sys.stderr)
