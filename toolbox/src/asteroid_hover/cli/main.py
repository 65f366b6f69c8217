"""Command-line interface: the console script ``asteroid-hover``.

Each subcommand is two small functions: ``_add_<name>(subparsers)`` registers its
parser (and sets ``func=_cmd_<name>``), ``_cmd_<name>(args) -> int`` runs it and
returns the exit status.  Adding a subcommand means writing that pair and appending
``_add_<name>`` to :data:`_REGISTRATIONS` at the bottom of this module.

The CLI is thin: the numbers come from :func:`asteroid_hover.core.equilibrium.find_equilibrium`
and :func:`asteroid_hover.analysis.energy_casimir.analyse`.  Invalid input
(:class:`~asteroid_hover.core.params.ParameterError`, which includes unreadable files)
exits with status 2 and the one-line message ``asteroid-hover: error: <message>``.

Examples
--------
>>> from asteroid_hover.cli.main import main
>>> main(["stability", "--config", "models/paper.toml", "--json"])  # doctest: +SKIP
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path
from typing import Any, Callable, Sequence

import numpy as np

from ..core import __version__
from . import cosim as cli_cosim
from . import simulate as cli_simulate
from . import studies as cli_studies
from ..core.dynamics import STATE_NAMES, Model
from ..analysis.energy_casimir import COEFFICIENT_NAMES, REQUIRED_SIGNS, StabilityResult, analyse
from ..core.equilibrium import Equilibrium, find_equilibrium, inside_body_message
from ..core.params import Config, ParameterError, load_config

__all__ = ["main"]

PROG = "asteroid-hover"

#: Units of the six state blocks of eq 1, for the tables.
_BLOCK_UNITS = {"Pi": "kg m^2/s", "alpha": "-", "beta": "-", "gamma": "-", "R": "m", "P": "kg m/s"}


# ------------------------------------------------------------------ shared pieces
def _add_config_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--config", required=True, type=Path, metavar="FILE",
        help="TOML parameter file in SI units (m, kg, s, rad), e.g. models/paper.toml; "
             "format in docs/parameters.md",
    )


def _add_json_option(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--json", action="store_true",
        help="print one JSON object (SI units, as in the tables) instead of the tables",
    )


def _load(path: Path) -> tuple[Config, Model, Equilibrium]:
    """Parameters, model and the configured relative equilibrium (raises ParameterError).

    An equilibrium inside the body's circumscribing radius is a loud warning on stderr
    (and ``inside_body`` in the JSON of the commands that print it).
    """
    config = load_config(path)
    model = Model(config.asteroid, config.spacecraft)
    eq = find_equilibrium(config, model)
    message = inside_body_message(config, eq)
    if message:
        print(f"{PROG}: WARNING: {message}", file=sys.stderr)
    return config, model, eq


def _print_json(obj: dict[str, Any]) -> None:
    print(json.dumps(obj, indent=2, allow_nan=False))


def _floats(values: np.ndarray | Sequence[float]) -> list[float]:
    return [float(v) for v in np.ravel(values)]


def _gains(config: Config) -> dict[str, float]:
    """Non-zero diagonal gains eta_k of eqs 46-47 (the off-diagonal W is reported separately)."""
    return {f"eta{k}": config.shaping.eta(k) for k in range(1, 13) if config.shaping.eta(k) != 0.0}


def _equilibrium_json(config: Config, eq: Equilibrium) -> dict[str, Any]:
    return {
        "config": config.source,
        "axis": eq.axis,
        "R_e": eq.R_e,
        "roots": list(eq.roots),
        "z_e": _floats(eq.z_e),
        "state_names": list(STATE_NAMES),
        "multipliers": _floats(eq.multipliers),
        "gradient_residual": eq.gradient_residual,
        "body_radius": config.asteroid.body_radius,
        "inside_body": inside_body_message(config, eq) is not None,
    }


# ------------------------------------------------------------------ equilibrium
def _add_equilibrium(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "equilibrium",
        help="relative equilibrium z_e (eqs 14-17) on the configured axis",
        description="Solve the radial balance (eq 16) on the axis of [equilibrium] and print "
                    "R_e [m], all roots [m], z_e (eqs 14-15) and the multipliers mu_i [J] (eq 17).",
    )
    _add_config_option(parser)
    _add_json_option(parser)
    parser.set_defaults(func=_cmd_equilibrium)


def _cmd_equilibrium(args: argparse.Namespace) -> int:
    config, _, eq = _load(args.config)
    if args.json:
        _print_json(_equilibrium_json(config, eq))
        return 0
    roots = ", ".join(f"{r:.6f}" for r in eq.roots)
    print(f"Relative equilibrium on the {eq.axis} axis ({config.source})")
    _print_inside_body(config, eq)
    print(f"  R_e                 {eq.R_e:.6f} m")
    print(f"  roots of eq 16      {roots} m")
    print(f"  |grad F(z_e)|       {eq.gradient_residual:.1e} (relative to |grad H(z_e)|)")
    print()
    print(f"  {'state z_e':<9} {'unit':<10} {'x':>14} {'y':>14} {'z':>14}")
    for k, (block, unit) in enumerate(_BLOCK_UNITS.items()):
        values = "".join(f"{v:>15.6e}" for v in eq.z_e[3 * k:3 * k + 3])
        print(f"  {block:<9} {unit:<10}{values}")
    print()
    print("  multipliers (eq 17) [J]")
    for i, value in enumerate(eq.multipliers, start=1):
        print(f"  mu_{i}  {value:>15.6e}")
    return 0


# ------------------------------------------------------------------ stability
def _add_stability(subparsers: argparse._SubParsersAction) -> None:
    parser = subparsers.add_parser(
        "stability",
        help="energy-Casimir stability of z_e, uncontrolled and with potential shaping",
        description="Coefficients A1 ... D0 of eqs 26/49, the sign conditions of eqs 27/61 and the "
                    "12 tangent eigenvalues of the projected Hessian (eqs 25/44), without control "
                    "and with the [shaping] gains of the config (eqs 39, 45-48).",
    )
    _add_config_option(parser)
    parser.add_argument(
        "--uncontrolled", action="store_true",
        help="show only the uncontrolled analysis in the table (--json always has both)",
    )
    _add_json_option(parser)
    parser.set_defaults(func=_cmd_stability)


def _print_inside_body(config: Config, eq: Equilibrium) -> None:
    message = inside_body_message(config, eq)
    if message:
        print(f"  WARNING: {message}")


def _cmd_stability(args: argparse.Namespace) -> int:
    config, model, eq = _load(args.config)
    with np.errstate(all="ignore"):  # non-finite results are reported below, not warned about
        free = analyse(model, eq)
        shaped = analyse(model, eq, config.shaping)
    for res in (free, shaped):
        values = list((res.coefficients or {}).values()) + list(np.ravel(res.tangent_eigenvalues))
        if not np.all(np.isfinite(values)):
            raise ParameterError("asteroid, spacecraft: the energy-Casimir coefficients (eqs 26, 49) are not "
                                 "finite for these parameters (their scales are too far apart for double precision)")
    if args.json:
        _print_json({
            **_equilibrium_json(config, eq),
            "gains": _gains(config),
            "shaping_W": config.shaping.W.tolist(),
            "coefficients": free.coefficients,
            "coefficients_controlled": shaped.coefficients,
            "tangent_eigenvalues": _floats(free.tangent_eigenvalues),
            "tangent_eigenvalues_controlled": _floats(shaped.tangent_eigenvalues),
            "violated": free.violated,
            "violated_controlled": shaped.violated,
            "stable": free.stable,
            "stable_controlled": shaped.stable,
        })
        return 0
    columns = [("uncontrolled", free)] if args.uncontrolled else [("uncontrolled", free), ("controlled", shaped)]
    print(f"Energy-Casimir stability on the {eq.axis} axis, R_e = {eq.R_e:.6f} m ({config.source})")
    _print_inside_body(config, eq)
    if not args.uncontrolled:
        gains = ", ".join(f"{k} = {v:g}" for k, v in _gains(config).items()) or "none"
        print(f"  potential-shaping gains: {gains}  (eta1-9 in N m, eta10-12 in N/m)")
        if np.any(config.shaping.W - np.diag(np.diag(config.shaping.W))):
            print("  plus off-diagonal blocks of W (eq 39)")
    print()
    _print_coefficient_table(columns)
    print()
    print("  tangent eigenvalues of P Hess P (eq 25 / 44), ascending:")
    for label, res in columns:
        values = [f"{v:>12.4e}" for v in res.tangent_eigenvalues]
        print(f"  {label:<13}" + "".join(values[:6]))
        print(f"  {'':<13}" + "".join(values[6:]))
    print()
    for label, res in columns:
        print(f"  {label:<13}{_verdict(res)}")
    return 0


def _print_coefficient_table(columns: list[tuple[str, StabilityResult]]) -> None:
    """Coefficients of eq 26 / 49 with the required sign of eq 27 / 61, one column per analysis."""
    header = f"  {'coef':<5} {'required':<9}" + "".join(f"{label:>18}     " for label, _ in columns)
    print(header)
    for name in COEFFICIENT_NAMES:
        row = f"  {name:<5} {'< 0' if REQUIRED_SIGNS[name] < 0 else '> 0':<9}"
        for _, res in columns:
            if res.coefficients is None:
                row += f"{'n/a':>18}     "
            else:
                mark = "FAIL" if name in res.violated else "ok"
                row += f"{res.coefficients[name]:>18.4e} {mark:<4}"
        print(row)
    if any(res.coefficients is None for _, res in columns):
        print("  n/a: the gains couple the factors of eq 49; the eigenvalues decide")


def _verdict(res: StabilityResult) -> str:
    if res.stable:
        return "STABLE (all 12 tangent eigenvalues > 0)"
    negative = int(np.sum(res.tangent_eigenvalues <= 0.0))
    failed = f"; violated: {', '.join(res.violated)}" if res.violated else ""
    return f"UNSTABLE ({negative} of 12 tangent eigenvalues <= 0{failed})"


# ------------------------------------------------------------------ FMUs
def _add_build_fmus(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "build-fmus", help="build AsteroidSpacecraft.fmu and HoveringController.fmu (FMI 2.0 CS)",
        description="Build the plant and controller FMUs with pythonfmu, bundling the package code, "
                    "and post-process their model descriptions (units, structure, documentation).")
    p.add_argument("--out", type=Path, default=Path("build/fmus"), help="output folder (default: build/fmus)")
    p.add_argument("--docs", type=Path, default=None,
                   help="also regenerate the variable tables in this Markdown file (e.g. docs/fmus.md)")
    p.set_defaults(func=_cmd_build_fmus)


def _cmd_build_fmus(args: argparse.Namespace) -> int:
    from ..fmu.build import build_fmus, write_variable_docs

    fmus = build_fmus(args.out)
    for path in fmus:
        print(path)
    if args.docs:
        print(write_variable_docs(args.docs, fmus))
    return 0


def _add_fmu_env(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "fmu-env", help="print the LD_PRELOAD/PYTHONPATH settings native FMI importers need",
        description="The FMUs' native library does not link libpython: a native (non-Python) importer "
                    "must preload it and find numpy and scipy. Prints shell lines for this machine.")
    p.set_defaults(func=_cmd_fmu_env)


def _cmd_fmu_env(args: argparse.Namespace) -> int:
    from ..fmu.build import fmu_env

    print(fmu_env())
    return 0


# ------------------------------------------------------------------ linear analysis
def _add_linear(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "linear", help="python-control linearisation of the closed loop at z_e, cross-checked with energy-Casimir",
        description="Linearise the closed loop at z_e for each case (uncontrolled, shaping, full law, damping "
                    "law, an LQR baseline), compare the poles with the energy-Casimir verdict, and give the "
                    "growth rate of sampled-data coupling (ZOH, predictor-corrector) versus the step h [s]. "
                    "Eigenvalues in 1/s (rad/s for the imaginary parts).")
    _add_config_option(p)
    _add_json_option(p)
    p.set_defaults(func=_cmd_linear)


def _cmd_linear(args: argparse.Namespace) -> int:
    from ..report.document import linear_summary

    config = load_config(args.config)
    summary = linear_summary(config)
    if args.json:
        print(json.dumps(summary, indent=2))
        return 0
    print(f"Closed-loop linearisation at z_e ({config.source})")
    print(f"  {'case':<14}{'max Re [1/s]':>14}  {'EC stable':<10}{'linear verdict':<34}{'agreement'}")
    for case in ("uncontrolled", "shaping", "full", "damping", "lqr"):
        c = summary[case]
        print(f"  {case:<14}{c['max_real_part']:>14.4e}  {str(c['energy_casimir_stable']):<10}"
              f"{c['linear_verdict']:<34}{c['agreement']}")
    print("\n  sampled data (potential-shaping loop): max growth rate ln|lambda|/h [1/s]")
    print(f"  {'step [s]':>10}{'zoh':>14}{'predictor-corrector':>22}")
    rows: dict[float, dict[str, float]] = {}
    for r in summary["sampled_data"]:
        rows.setdefault(r["step"], {})[r["scheme"]] = r["max_growth_rate"]
    for h, r in sorted(rows.items()):
        print(f"  {h:>10g}{r.get('zoh', float('nan')):>14.3e}{r.get('predictor-corrector', float('nan')):>22.3e}")
    return 0


def _add_report(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "report", help="write the linear stability report (self-contained HTML and Markdown)",
        description="Write the stability report: parameters, equilibrium, energy-Casimir coefficients and "
                    "verdicts, closed-loop poles and pole map, cross-check, sampled-data growth rates "
                    "versus the communication step, minimum gains. How to read it: docs/report.md.")
    _add_config_option(p)
    p.add_argument("--out", type=Path, default=Path("build/report"),
                   help="output folder (default: build/report); index.html is the report")
    p.set_defaults(func=_cmd_report)


def _cmd_report(args: argparse.Namespace) -> int:
    from ..report.document import write_report

    for key, path in write_report(load_config(args.config), args.out).items():
        print(f"{key:<14}{path}")
    return 0


# ------------------------------------------------------------------ main job
def _add_demo(subparsers: argparse._SubParsersAction) -> None:
    p = subparsers.add_parser(
        "demo", help="the main job: build and validate the FMUs, co-simulate the paper's scenarios, report",
        description="Build and validate both FMUs, write the SSP archive, co-simulate the uncontrolled, "
                    "potential-shaping, full-law and damping-law scenarios through fmpy "
                    "(predictor-corrector coupling), run the linear analysis, write the stability report "
                    "and print a summary.")
    _add_config_option(p)
    p.add_argument("--out", type=Path, default=Path("build"), help="output folder (default: build)")
    p.add_argument("--horizon", type=float, default=None, metavar="S",
                   help="horizon of the controlled scenarios in s (default: the paper's 2e5 s)")
    p.add_argument("--step", type=float, default=None, metavar="S",
                   help="communication step in s (default: each scenario's: 1 s, 0.5 s for shaping)")
    p.add_argument("--jobs", type=int, default=None, help="parallel co-simulations (default: the cores)")
    p.set_defaults(func=_cmd_demo)


def _cmd_demo(args: argparse.Namespace) -> int:
    from .demo import run_demo

    summary = run_demo(args.config, args.out, horizon=args.horizon, step=args.step, jobs=args.jobs)
    return 0 if all(r["status"] == "ok" for r in summary["scenarios"]) else 1


# ------------------------------------------------------------------ entry point
def _parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog=PROG,
        description="Orbit-attitude hovering at the relative equilibria of a uniformly rotating "
                    "asteroid (Wang & Xu). All quantities in SI units.",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    subparsers = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for register in _REGISTRATIONS:
        register(subparsers)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI.

    Parameters
    ----------
    argv : sequence of str, optional
        Arguments without the program name; ``sys.argv[1:]`` when None.

    Returns
    -------
    int
        Exit status: 0 on success, 2 on invalid input (usage errors exit 2 through argparse),
        130 after Ctrl-C.
    """
    args = _parser().parse_args(argv)
    try:
        return args.func(args)
    except ParameterError as exc:
        message = " ".join(str(exc).split())
        print(f"{PROG}: error: {message}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:  # commands that keep partial work say so themselves
        print(f"{PROG}: interrupted (Ctrl-C); files are written whole or not at all, rerun the command",
              file=sys.stderr)
        return 130
    except BrokenPipeError:
        # Output piped into e.g. `head`: stop quietly, and keep Python's exit-time flush silent.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 1


#: One line per subcommand; add yours here.
_REGISTRATIONS: list[Callable[[argparse._SubParsersAction], None]] = [
    _add_equilibrium,
    _add_stability,
    _add_build_fmus,
    _add_fmu_env,
    cli_simulate.add_parser,
    cli_cosim.add_parser,
    cli_cosim.add_ssp_parser,
    _add_linear,
    _add_report,
    cli_studies.register,
    _add_demo,
]
