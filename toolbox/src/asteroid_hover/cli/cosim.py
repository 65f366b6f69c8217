"""Subcommands ``asteroid-hover cosim`` and ``asteroid-hover ssp``.

``cosim`` runs a scenario through the plant and controller FMUs and writes the
same ``timeseries.csv``, ``summary.json`` and PNG figures as ``asteroid-hover
simulate`` (:meth:`~asteroid_hover.sim.results.SimulationResult.write`), so the two
output folders compare file by file.  Engines:

``fmpy``      the package's master (:func:`asteroid_hover.cosim.run.cosimulate`,
              any ``--coupling``; default predictor-corrector)
``ssp``       the closed loop written as an SSP archive and run by fmpy's SSP
              runner (zoh-jacobi only)
``libcosim``  the same archive run by the Open Simulation Platform's libcosim
              (zoh-jacobi only; needs the ``cosim`` extra)

Before running, the coupling and step are checked against the discrete-time
linearisation (:mod:`asteroid_hover.analysis.linear`): a choice that pumps energy into
the closed loop's undamped modes is warned about on stderr.

Exit status: 0 the run completed; 1 it stopped early (the message says which FMU
failed, when and why; the samples up to the last good step are written and the
summary says ``"status": "incomplete"``); 2 invalid input (checked before the FMUs
are built or run); 130 Ctrl-C (engine fmpy: the samples so far are written).

``ssp`` writes the SSP 1.0 archive only (:func:`asteroid_hover.cosim.ssp.write_ssp`).

Wiring (``cli.py``): ``add_parser`` / ``run`` and ``add_ssp_parser`` / ``run_ssp``.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..coupling import COUPLINGS, interruptible
from ..core.params import ParameterError
from ..core.scenarios import DEFAULT_RTOL, STANDARD_SCENARIOS
from .simulate import EXIT_INTERRUPTED, add_inside_body_option, checked_setup, report_interrupt

__all__ = ["add_parser", "run", "add_ssp_parser", "run_ssp", "ensure_fmus", "sampling_check",
           "ENGINES", "SCENARIOS"]

PROG = "asteroid-hover"
ENGINES = ("fmpy", "ssp", "libcosim")
SCENARIOS = tuple(STANDARD_SCENARIOS)
#: Linear-analysis case whose spectrum governs a scenario's sampled loop.
_CASE_OF_LAW = {"none": "shaping", "paper": "full", "damping": "damping"}


# ----------------------------------------------------------------------------- helpers
def _positive(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"not a number: {text!r}") from None
    if not (np.isfinite(value) and value > 0):
        raise argparse.ArgumentTypeError(f"must be a finite number > 0, got {text}")
    return value


def _error(message: str) -> int:
    print(f"{PROG}: error: {' '.join(message.split())}", file=sys.stderr)
    return 2


def _warn(message: str) -> None:
    print(f"{PROG}: warning: {message}", file=sys.stderr)


def ensure_fmus(fmu_dir: str | Path, quiet: bool = False) -> list[Path]:
    """The plant and controller FMUs in ``fmu_dir``, built there first if either is missing."""
    from ..cosim.run import CONTROLLER_FMU, PLANT_FMU

    fmu_dir = Path(fmu_dir)
    paths = [fmu_dir / PLANT_FMU, fmu_dir / CONTROLLER_FMU]
    if not all(p.is_file() for p in paths):
        from ..fmu.build import build_fmus

        if not quiet:
            print(f"{PROG}: building the FMUs into {fmu_dir} ...", file=sys.stderr)
        paths = build_fmus(fmu_dir)
    return paths


def sampling_check(config: Any, coupling: str, step: float, case: str = "shaping",
                   analysis: Any = None) -> dict[str, Any]:
    """Does ``coupling`` at ``step`` pump energy into the closed loop of ``case`` (linear analysis)?

    The dict of :func:`asteroid_hover.analysis.linear.pumps_energy` (``pumps``,
    ``max_growth_rate``, ``e_folding_s``, ...).
    """
    from ..analysis.linear import pumps_energy

    return pumps_energy(config, coupling, step, case=case, analysis=analysis)


def _pumping_warning(config: Any, scenario: Any, coupling: str, step: float) -> str | None:
    if not scenario.shaping:
        return None  # no feedback, nothing to pump
    case = _CASE_OF_LAW.get(scenario.law, "shaping")
    try:
        w = sampling_check(config, coupling, step, case=case)
    except Exception as exc:  # the analysis is advisory: never stop a run over it
        return f"could not check the coupling against the linear analysis ({type(exc).__name__}: {exc})"
    if not w["pumps"]:
        return None
    growth, horizon = w["max_growth_rate"], float(scenario.t_end)
    return (f"coupling {coupling} at a step of {step:g} s pumps energy into the closed loop ({case} case): "
            f"the discrete-time linearisation grows at {growth:.3g} 1/s (e-folding in {w['e_folding_s']:.3g} s, "
            f"a factor e^{growth * horizon:.3g} in amplitude over the {horizon:g} s horizon); "
            "use --coupling predictor-corrector (neutral to round-off) or a smaller step")


# ----------------------------------------------------------------------------- cosim
def add_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``cosim``."""
    parser = subparsers.add_parser(
        "cosim",
        help="co-simulate a scenario with the plant and controller FMUs (fmpy, SSP or libcosim)",
        description="Run a closed-loop scenario through the FMUs and write timeseries.csv, summary.json and "
                    "figures (the same set as `simulate`). Warns when the coupling/step pumps energy per the "
                    "linear analysis. Exit 0: done; 1: stopped early (partial results written, summary "
                    "status 'incomplete'); 2: invalid input.",
    )
    parser.add_argument("--config", required=True, type=Path, metavar="FILE",
                        help="TOML parameter file, e.g. models/paper.toml")
    parser.add_argument("--scenario", required=True, choices=SCENARIOS, help="which experiment")
    parser.add_argument("--step", type=_positive, metavar="S",
                        help="communication step [s] (default: the scenario's sample_step, else 1)")
    parser.add_argument("--coupling", choices=COUPLINGS,
                        help="coupling scheme (default: the scenario's, predictor-corrector; "
                             "the ssp and libcosim engines are zoh-jacobi)")
    parser.add_argument("--t-end", type=_positive, metavar="S", help="horizon [s] (default: the scenario's)")
    parser.add_argument("--output-step", type=_positive, metavar="S",
                        help="spacing of the recorded samples [s] (default: the scenario's)")
    parser.add_argument("--out", type=Path, metavar="DIR", help="output folder (default build/results/SCENARIO)")
    parser.add_argument("--engine", choices=ENGINES, default="fmpy",
                        help="fmpy: the package's master over fmpy (default); ssp: fmpy's SSP runner; "
                             "libcosim: the OSP libcosim engine")
    parser.add_argument("--fmu-dir", type=Path, default=Path("build/fmus"), metavar="DIR",
                        help="folder of the FMUs, built there if missing (default build/fmus)")
    parser.add_argument("--rtol", type=_positive, default=DEFAULT_RTOL,
                        help=f"plant integrator tolerance (default {DEFAULT_RTOL:g})")
    parser.add_argument("--no-figures", action="store_true", help="write CSV and JSON only")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    add_inside_body_option(parser)
    parser.set_defaults(func=run)
    return parser


def run(args: argparse.Namespace) -> int:
    """Run ``cosim``; returns the exit status."""
    try:
        if args.engine in ("ssp", "libcosim"):
            if args.coupling not in (None, "zoh-jacobi"):
                return _error(f"--coupling: the {args.engine} engine couples zoh-jacobi only, got {args.coupling}")
            args.coupling = "zoh-jacobi"
        setup, scenario = checked_setup(args, cosim=True)
        config = setup.config
        step = float(args.step or scenario.communication_step)
        if args.engine == "libcosim":
            try:
                import libcosimpy  # noqa: F401
            except ImportError:
                return _error("--engine libcosim needs libcosimpy (pip install 'asteroid-hover[cosim]')")
        ensure_fmus(args.fmu_dir)
        message = _pumping_warning(config, scenario, scenario.coupling, step)
        if message:
            _warn(message)
        progress = not args.no_progress
        if args.engine == "fmpy":
            from ..cosim.run import cosimulate

            with interruptible():  # Ctrl-C ends the loop between FMI calls, never inside one
                result = cosimulate(setup, scenario, fmu_dir=args.fmu_dir, step=step, rtol=args.rtol,
                                    progress=progress)
        else:
            from ..cosim.ssp import cosimulate_ssp

            result = cosimulate_ssp(config, scenario, engine="fmpy" if args.engine == "ssp" else "libcosim",
                                    fmu_dir=args.fmu_dir, step=step, rtol=args.rtol, progress=progress)
    except ParameterError as exc:
        return _error(str(exc))
    except Exception as exc:  # an FMU that cannot even be instantiated: nothing to save
        from ..coupling import ComponentError

        if isinstance(exc, ComponentError):
            print(f"{PROG}: {exc}", file=sys.stderr)
            return 1
        raise
    except KeyboardInterrupt:  # the ssp and libcosim engines run their own loop: nothing to keep
        print(f"{PROG}: interrupted; nothing was written (the {args.engine} engine keeps no partial run); "
              "rerun the same command", file=sys.stderr)
        return EXIT_INTERRUPTED
    out = args.out or Path("build/results") / scenario.name
    paths = result.write(out, figures=not args.no_figures)
    s = result.summary()
    print(f"{scenario.name} via {args.engine} ({s.get('coupling', scenario.coupling)}, h = {step:g} s): "
          f"{s['status']}, t = {s['t_end']:g} of {s['t_end_requested']:g} s, wall {s['wall_s']:.3g} s")
    print(f"  final |R - R_e| = {s['final_position_error_m']:.4g} m, attitude error = "
          f"{s['final_attitude_error_deg']:.4g} deg, max |dF_C|/|F_C(0)| = {s['max_relative_energy_change']:.3g}")
    for key in sorted(paths):
        print(f"  {key:<12} {paths[key]}")
    if result.status == "interrupted":
        return report_interrupt(result, out)
    if result.status != "ok":
        failed = s.get("failed_component")
        fmu = s.get(f"{failed}_fmu") if failed else None
        where = f" [FMU {Path(fmu).name}]" if fmu else ""
        print(f"{PROG}: run incomplete: {result.message}{where} (results up to t = {s['t_end']:g} s "
              f"written to {out}, summary status '{s['status']}')", file=sys.stderr)
        return 1
    return 0


# ----------------------------------------------------------------------------- ssp
def add_ssp_parser(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Register ``ssp``."""
    parser = subparsers.add_parser(
        "ssp",
        help="write the closed loop as an SSP 1.0 archive (both FMUs, connections, parameters)",
        description="Write SystemStructure.ssd, both FMUs and the config's parameter values (inline "
                    "ParameterBindings, which libcosim applies, and resources/parameters.ssv with names like "
                    "plant.mass, for fmpy's simulate_ssp(parameter_set=...)). See docs/cosimulation.md.",
    )
    parser.add_argument("--config", required=True, type=Path, metavar="FILE",
                        help="TOML parameter file, e.g. models/paper.toml")
    parser.add_argument("--out", type=Path, default=Path("build/HoveringClosedLoop.ssp"), metavar="FILE",
                        help="the archive to write (default build/HoveringClosedLoop.ssp)")
    parser.add_argument("--scenario", choices=SCENARIOS, default="full",
                        help="selects the controller law and the default stop time (default full)")
    parser.add_argument("--step", type=_positive, default=1.0, metavar="S",
                        help="communication step written to the DefaultExperiment [s] (default 1)")
    parser.add_argument("--fmu-dir", type=Path, default=Path("build/fmus"), metavar="DIR",
                        help="folder of the FMUs, built there if missing (default build/fmus)")
    parser.add_argument("--rtol", type=_positive, default=DEFAULT_RTOL,
                        help=f"plant integrator tolerance (default {DEFAULT_RTOL:g})")
    parser.set_defaults(func=run_ssp)
    return parser


def run_ssp(args: argparse.Namespace) -> int:
    """Run ``ssp``; returns the exit status."""
    from ..core.params import load_config
    from ..cosim.ssp import write_ssp

    try:
        config = load_config(args.config)
        ensure_fmus(args.fmu_dir)
        path = write_ssp(config, args.out, args.scenario, args.fmu_dir, args.step, rtol=args.rtol)
    except ParameterError as exc:
        return _error(str(exc))
    print(f"wrote {path} (scenario {args.scenario}, step {args.step:g} s)")
    print("  libcosim: CosimExecution.from_ssp_file(path) applies the inline parameter sets")
    print("  fmpy:     simulate_ssp(path, parameter_set=asteroid_hover.cosim.ssp.read_parameter_set(path))")
    return 0
