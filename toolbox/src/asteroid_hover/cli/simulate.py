"""The ``asteroid-hover simulate`` subcommand: one in-process closed-loop run.

::

    asteroid-hover simulate --config models/paper.toml --scenario NAME  (uncontrolled, shaping, full, damping
        or a [scenario.NAME] table of the config)
        [--t-end S] [--sample-step S] [--coupling SCHEME] [--output-step S] [--engine {compiled,python}]
        [--method {auto,dop853,rosenbrock,radau,auto-radau}] [--out DIR] [--no-figures]

Writes ``timeseries.csv``, ``summary.json`` and (unless ``--no-figures``) the PNG
figures to ``--out`` (default ``build/results/in-process/<scenario>``, beside the FMU
co-simulation results in ``build/results/<scenario>``, which it never overwrites) and prints a short
summary.  Exit status: 0 when the run reached its horizon, 1 when it failed or is
incomplete (the reason is printed; the samples up to the failure are still
written), 2 on invalid input (a one-line message, no traceback, from
:func:`asteroid_hover.cli.main.main`; everything, including the number of samples to
record, is checked before the run starts), 130 after Ctrl-C (the samples so far are
written, one line says so).

Examples
--------
>>> from asteroid_hover.cli.main import main
>>> main(["simulate", "--config", "models/paper.toml", "--scenario", "shaping", "--t-end", "1000",
...       "--no-figures", "--out", "build/results/doctest"])  # doctest: +SKIP
0
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

from ..core.equilibrium import check_outside_body
from ..core.integrator import STALLED
from ..core.params import ParameterError
from ..core.scenarios import COUPLINGS, PLANT_RTOL, STANDARD_SCENARIOS, get_scenario
from ..core.setup import Setup
from .common import PROG, add_command, add_config, add_engine, add_out, add_progress, tolerance

__all__ = ["register", "run", "checked_setup", "add_inside_body_option", "report_interrupt", "OPTION_LABELS",
           "EXIT_INTERRUPTED"]

#: In-process results; the FMU co-simulation (cosim, demo) writes ``build/results/<scenario>``.
DEFAULT_OUT = Path("build/results/in-process")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``simulate``, run by :func:`run`."""
    p = add_command(
        subparsers, "simulate", run,
        help="run a closed-loop scenario in-process (plant + controller) and write CSV, JSON and figures",
        description="Integrate the plant with the hovering controller in-process, from the initial state "
                    "of [initial] (eq 67), for one scenario: uncontrolled (no control), shaping (potential "
                    "shaping, eqs 41-42), full (shaping + the paper's dissipation, eqs 68-72, regularised by "
                    "[dissipation] epsilon) or damping (shaping + linear damping), or a [scenario.NAME] table "
                    "of the config. Continuous-time by default; with --sample-step the controller is sampled "
                    "and coupled as in co-simulation. Writes timeseries.csv, summary.json and PNG figures. "
                    "Exit status 0: completed; 1: the run failed or stopped early; 2: invalid input.",
    )
    add_config(p)
    p.add_argument("--scenario", required=True, metavar="NAME",
                   help=f"which experiment: {', '.join(STANDARD_SCENARIOS)}, or the NAME of a [scenario.NAME] "
                        "table of the config (docs/parameters.md)")
    p.add_argument("--t-end", type=float, default=None, metavar="S",
                   help="horizon in s (default: the scenario's, 3e4 s uncontrolled, 2e5 s otherwise)")
    p.add_argument("--sample-step", type=float, default=None, metavar="S",
                   help="controller sampling (communication) step in s; omit for a continuous-time controller")
    p.add_argument("--coupling", choices=COUPLINGS, default=None, metavar="SCHEME",
                   help="coupling of a sampled controller: " + ", ".join(COUPLINGS)
                        + " (default: predictor-corrector); needs --sample-step")
    p.add_argument("--output-step", type=float, default=None, metavar="S",
                   help="spacing of the recorded samples in s (default: the scenario's, 20 s)")
    p.add_argument("--rtol", type=tolerance, default=PLANT_RTOL, metavar="TOL",
                   help=f"integrator relative tolerance, dimensionless (default: {PLANT_RTOL:g}); absolute "
                        "tolerances are rtol times 1e2 N m s (Pi), 1 (direction cosines), 1e3 m (R), 1e3 kg m/s (P)")
    add_engine(p, what="the scenario (the sampled mode steps the plant with dop853)")
    add_out(p, default=None, help="output folder (default: build/results/in-process/<scenario>)")
    p.add_argument("--no-figures", action="store_true", help="write only the CSV and JSON files, no PNG figures")
    add_progress(p)
    add_inside_body_option(p)


#: How the options of ``simulate`` and ``cosim`` name the scenario fields they override.
OPTION_LABELS = {"t_end": "--t-end", "sample_step": "--sample-step", "output_step": "--output-step",
                 "coupling": "--coupling", "step": "--step"}
#: Exit status after Ctrl-C (128 + SIGINT), as a shell reports it.
EXIT_INTERRUPTED = 130


def add_inside_body_option(parser: argparse.ArgumentParser) -> None:
    """``--allow-inside-body``: run although z_e lies inside the body's circumscribing radius."""
    parser.add_argument("--allow-inside-body", action="store_true",
                        help="run even when the relative equilibrium lies inside the body's circumscribing "
                             "radius ([asteroid] body_radius), where the second-degree field is not valid "
                             "(default: an error)")


def checked_setup(args: argparse.Namespace, cosim: bool = False) -> tuple[Setup, Any]:
    """The setup and scenario of ``args`` (of ``cosim`` when ``cosim``), everything validated
    before any work (ParameterError naming the option typed)."""
    setup = Setup.load(args.config)
    scenario = get_scenario(setup.config, args.scenario, labels=OPTION_LABELS, step=getattr(args, "step", None),
                            cosim=cosim,
                            t_end=args.t_end, sample_step=getattr(args, "sample_step", None),
                            coupling=args.coupling, output_step=args.output_step)
    message = check_outside_body(setup.config, setup.equilibrium, allow=args.allow_inside_body)
    if message:
        print(f"{PROG}: WARNING: {message} (--allow-inside-body)", file=sys.stderr)
    return setup, scenario


def report_interrupt(result: Any, out: Path) -> int:
    """The one line after Ctrl-C: what was kept and how to run again; returns exit status 130."""
    print(f"{PROG}: interrupted at t = {result.t[-1]:g} s of {result.t_end:g} s: kept {result.t.size} samples "
          f"in {out} (summary status 'interrupted'); rerun the same command to run it in full "
          "(a run restarts from t = 0)", file=sys.stderr)
    return EXIT_INTERRUPTED


def run(args: argparse.Namespace) -> int:
    """Run the scenario of ``args``; returns the exit status (0 ok, 1 failed/incomplete, 130 interrupted).

    Raises ParameterError on invalid input, before anything is written.
    """
    setup, scenario = checked_setup(args)
    if args.coupling is not None and scenario.sample_step is None:
        raise ParameterError("--coupling: applies to a sampled controller only; give --sample-step S as well")
    from ..coupling import interruptible
    from ..sim.results import run_folder

    config = setup.config
    out = args.out if args.out is not None else DEFAULT_OUT / scenario.name
    with run_folder(out):  # checked, locked, the previous run's files removed
        with interruptible():
            result = simulate(setup, scenario, rtol=args.rtol, progress=args.progress, engine=args.engine,
                              method=args.method)
        paths = result.write(out, figures=not args.no_figures)
    summary = result.summary()
    _print_summary(summary, scenario, config.source)
    for key, path in paths.items():
        print(f"  {key:<26}{path}")
    if result.status == "interrupted":
        return report_interrupt(result, out)
    if result.status != "ok":
        print(f"{PROG}: run {result.status}: {' '.join(result.message.split())}{_hint(result, scenario, config)}",
              file=sys.stderr)
        return 1
    return 0


def _hint(result: Any, scenario: Any, config: Any) -> str:
    """What to change when the paper's law stalls the integrator (``result.cause`` a step collapse
    or the step budget spent): its v/|v| is smoothed only below epsilon omega_T (controllers module
    notes), so a large F_C error makes it switch like a relay."""
    if scenario.law == "paper" and result.cause in STALLED:
        return (f" (the paper's law switches like v/|v| above [dissipation] epsilon = {config.dissipation.epsilon:g}"
                " times omega_T: a larger epsilon smooths it)")
    return ""


def simulate(*args: Any, **kwargs: Any) -> Any:
    """:func:`asteroid_hover.sim.simulate.simulate`, imported when a run starts (not with the CLI)."""
    from ..sim.simulate import simulate as simulate_

    return simulate_(*args, **kwargs)


def _fmt(value: Any, spec: str, unit: str = "") -> str:
    """``value`` formatted with its unit; ``not reached`` (no unit) for None."""
    if value is None:
        return "not reached"
    if isinstance(value, float) and not math.isfinite(value):
        return "n/a"
    return f"{format(value, spec)} {unit}".rstrip()


def _print_summary(s: dict[str, Any], scenario: Any, source: str) -> None:
    mode = "continuous" if scenario.sample_step is None else \
        f"sampled, h = {scenario.sample_step:g} s, {scenario.coupling}"
    print(f"Scenario {scenario.name} ({source}; {mode}; law {scenario.law}, shaping {scenario.shaping}; "
          f"{s.get('engine', '?')} engine)")
    rows = [
        ("status", s["status"], "s", ""),
        ("behaviour", f"{s['behaviour']} over the run's t_end", "s", ""),
        ("t_end", s["t_end"], ".6g", "s"),
        ("final |R - R_e|", s["final_position_error_m"], ".4g", "m"),
        ("final attitude error", s["final_attitude_error_deg"], ".4g", "deg"),
        ("max |R - R_e|", s["max_position_error_m"], ".4g", "m"),
        ("max attitude error", s["max_attitude_error_deg"], ".4g", "deg"),
        ("F_C - F_C(z_e) initial", s["initial_energy_error_J"], ".6g", "J"),
        ("F_C - F_C(z_e) final", s["final_energy_error_J"], ".6g", "J"),
        ("max Casimir drift", s["max_casimir_drift"], ".2e", ""),
        ("peak |T|", s["peak_torque_Nm"], ".4g", "N m"),
        ("peak |F|", s["peak_force_N"], ".4g", "N"),
        ("integral |T| dt", s.get("torque_impulse_Nms"), ".4g", "N m s"),
        ("delta-v (int |F| dt / m)", s["delta_v_m_s"], ".4g", "m/s"),
        ("time to 1 m / 0.1 deg", s.get("time_to_1m_0.1deg_s"), ".6g", "s"),
        ("RHS evaluations", s.get("rhs_evaluations"), "d", ""),
        ("wall time", s["wall_s"], ".3g", "s"),
    ]
    for label, value, spec, unit in rows:
        text = _fmt(value, spec, unit) if not isinstance(value, str) else value
        print(f"  {label:<26}{text}")
