"""CLI of the design studies: ``map-stability``, ``gain-study``, ``monte-carlo``, ``saturation``, ``presets``.

:func:`register` adds the five subcommands to the ``asteroid-hover`` parser (see
:mod:`asteroid_hover.cli.main`).  Each study writes into ``--out`` (default
``build/studies/<name>``): ``table.csv`` (and ``table.parquet``), PNG figures and
``summary.json`` (each written atomically), plus the per-case store ``results.jsonl``
and ``study.json`` that make an interrupted study resumable (run the same command again; ``--fresh``
starts over).  Invalid specifications (empty grids, negative dispersions, unknown
parameter names) raise :class:`~asteroid_hover.studies.batch.StudySpecError`, a
``ParameterError``: the CLI exits with status 2 and one line on stderr before any
case runs.

Backends: local processes on all cores (default), ``--workers N``; Dask with
``--scheduler tcp://host:port`` (an existing cluster) or ``--dask`` (a LocalCluster
on this machine); ``--backend serial`` runs in-process.
"""

from __future__ import annotations

import argparse
import functools
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING, Any, Callable

from ..analysis.verdicts import ec_word
from ..core.setup import AROUND
from ..io import PAPER_CONFIG, SHIPPED_CONFIGS, config_path, write_json, write_table
from ..studies.batch import RESULTS_FILE, StudySpecError, load_records, require_studies_extra
from .common import PROG, add_command, add_config, add_engine, add_json, add_out, add_progress, print_json, wanted, warn
from .model import add_gravity
from .simulate import EXIT_INTERRUPTED
from .truth import add_truth

if TYPE_CHECKING:
    from ..studies.montecarlo import MonteCarloSpec

# The studies (python-control, scipy's integrators, matplotlib) are imported by the commands:
# `asteroid-hover --help` does not pay for them; the Monte Carlo's options (whose defaults come
# from studies.montecarlo) are built only for the command typed (common.wanted).

__all__ = ["register"]

_JSON_HELP = "print the JSON summary instead of the short report"


def _resumable(name: str) -> Callable[[Callable[[argparse.Namespace], int]], Callable[[argparse.Namespace], int]]:
    """Ctrl-C in a study: one line saying how many cases are kept and how to resume; exit 130."""
    def wrap(cmd: Callable[[argparse.Namespace], int]) -> Callable[[argparse.Namespace], int]:
        @functools.wraps(cmd)
        def run(args: argparse.Namespace) -> int:
            try:
                return cmd(args)
            except KeyboardInterrupt:
                out = Path(args.out) if args.out is not None else Path("build/studies") / name
                kept = sum(len(load_records(p)) for p in sorted(out.rglob(RESULTS_FILE)))
                print(f"{PROG}: interrupted: {kept} finished case(s) kept in {out}/**/{RESULTS_FILE}; rerun the "
                      "same command to resume (finished cases are skipped)", file=sys.stderr)
                return EXIT_INTERRUPTED
        return run
    return wrap


def _add_common(p: argparse.ArgumentParser, name: str) -> None:
    add_config(p, default=PAPER_CONFIG, help="base TOML parameter file, SI units, or a shipped case by name: "
                                             f"{', '.join(SHIPPED_CONFIGS)} (default: paper, the paper's case)")
    add_out(p, default=None, help=f"output folder (default: build/studies/{name}); holds table.csv (also as "
                                  "table.parquet), *.png, summary.json and the per-case store results.jsonl")
    p.add_argument("--backend", choices=("local", "dask", "serial"), default="local",
                   help="local processes on all cores (default), Dask, or in this process")
    p.add_argument("--workers", type=int, default=None, metavar="N",
                   help="local processes or LocalCluster workers (default: all cores)")
    p.add_argument("--scheduler", default=None, metavar="tcp://HOST:PORT",
                   help="run on an existing Dask cluster (implies --backend dask)")
    p.add_argument("--dask", action="store_true", help="run on a Dask LocalCluster on this machine")
    p.add_argument("--fresh", action="store_true",
                   help="discard the finished cases stored in --out (default: resume, skipping them)")
    p.add_argument("--retry-failed", action="store_true", help="re-run the cases recorded with an error")
    p.add_argument("--no-figures", action="store_true", help="write the table and summary only")
    add_progress(p)
    add_json(p, help=_JSON_HELP)


def _run_kwargs(args: argparse.Namespace) -> dict[str, Any]:
    """The backend options of a study, after checking that the studies extra is installed (before any work)."""
    backend = "dask" if (args.dask or args.scheduler) else args.backend
    require_studies_extra(args.command, backend)
    return dict(backend=backend, workers=args.workers, scheduler=args.scheduler, resume=not args.fresh,
                retry_failed=args.retry_failed, progress=args.progress, on_notice=warn)


# ------------------------------------------------------------------ map-stability
def _add_map(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "map-stability", _cmd_map,
        help="stability map of the natural equilibrium over (sigma_x, sigma_y) or asteroid parameters",
        description="Energy-Casimir verdict (eqs 25-27) and linear verdict (eigenvalues of the reduced 12-state "
                    "linearisation) of the natural relative equilibrium at every point of a grid. Regions: "
                    "energy-Casimir certified, spectrally stable (marginal) but not certified, linearly unstable (plus "
                    "non-physical, no equilibrium). "
                    "Writes table.csv (one row per point: the varied parameters, energy_casimir_stable, "
                    "max_real_part [1/s], region, ...), map.png and summary.json.")
    _add_common(p, "map-stability")
    p.add_argument("--grid", action="append", default=None, metavar="NAME=START:STOP:N",
                   help="a grid axis (repeatable): NAME=START:STOP:N[:log] or NAME=v1,v2,...; NAME one of "
                        "sigma_x, sigma_y [-], c20, c22 [-], omega [rad/s], mu [m^3/s^2], radius [m], mass [kg], "
                        "ixx_per_mass [m^2] (default: sigma_x=-1:1:101 and sigma_y=-1:1:101)")
    p.add_argument("--axis", choices=("u", "-u", "v", "-v"), default=None,
                   help="asteroid axis of the equilibrium (default: the config's [equilibrium] axis)")


@_resumable("map-stability")
def _cmd_map(args: argparse.Namespace) -> int:
    from ..studies.design import parse_grid, run_stability_map

    kwargs = _run_kwargs(args)
    specs = args.grid or ["sigma_x=-1:1:101", "sigma_y=-1:1:101"]
    grid: dict[str, list[float]] = {}
    for s in specs:
        name, values = parse_grid(s)
        if name in grid:
            raise StudySpecError(f"grid {name}: given twice")
        grid[name] = values
    summary = run_stability_map(args.config, grid, args.out, axis=args.axis, figures=not args.no_figures,
                                **kwargs)
    if args.json:
        print_json(summary)
        return 0
    run = summary["run"]
    print(f"map-stability: {summary['cases']} points over {' x '.join(summary['varied'])} "
          f"({run['executed']} computed, {run['done_before']} resumed) in {run['wall_s']:.1f} s "
          f"[{run['backend']}, {run['workers']} workers]")
    for region, count in summary["regions"].items():
        print(f"  {region:<24} {count:>7}")
    bp = summary.get("base_point", {})
    if "region" in bp:
        vals = ", ".join(f"{k} = {v:g}" for k, v in bp["values"].items())
        print(f"  base config ({vals}): {bp['region']}, max Re(s) = {bp['max_real_part']:.4e} 1/s")
    print(f"  errors: {summary['errors']}; files in {Path(summary['files']['table']).parent}")
    return 0 if summary["errors"] == 0 else 1


# ------------------------------------------------------------------ gain-study
def _add_gain(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "gain-study", _cmd_gain,
        help="stability boundaries of the shaping gains (sign conditions of eq 61), checked by simulation",
        description="For each of the paper's gains eta2, eta3, eta6 [N m], eta10, eta11, eta12 [N/m]: the "
                    "threshold alone and with the others at the config's values (bisection on the sign "
                    "conditions of eq 61); energy-Casimir maps over pairs of gains (log grids); simulations of the "
                    "potential-shaping loop at 10x and 0.1x each threshold, from a 1.6 cm / 0.005 deg and a "
                    "1.6 m / 0.5 deg perturbation. Writes thresholds.csv, table.csv "
                    "(pair maps), checks.csv, pairs.png, summary.json.")
    _add_common(p, "gain-study")
    p.add_argument("--pairs", default="eta2:eta11,eta3:eta12,eta10:eta11", metavar="A:B,...",
                   help="gain pairs to map (default: eta2:eta11,eta3:eta12,eta10:eta11)")
    p.add_argument("--points", type=int, default=41, metavar="N",
                   help="log-spaced values per gain axis, plus 0 (default: 41)")
    p.add_argument("--decades", default="-6:3", metavar="LO:HI",
                   help="range of each axis in decades of the config's gain (default: -6:3; "
                        "write a negative start with '=': --decades=-7:3)")
    p.add_argument("--horizon", type=float, default=4e4, metavar="S",
                   help="horizon of the simulation checks in s (default: 4e4)")
    p.add_argument("--no-simulate", action="store_true", help="skip the simulation checks")
    add_engine(p, what="the simulation checks")


@_resumable("gain-study")
def _cmd_gain(args: argparse.Namespace) -> int:
    from ..studies.design import gain_study

    kwargs = _run_kwargs(args)
    try:
        pairs = [tuple(s.split(":")) for s in args.pairs.split(",") if s.strip()]
        lo, hi = (float(x) for x in args.decades.split(":"))
    except ValueError:
        raise StudySpecError("gain-study: --pairs must be A:B,... and --decades LO:HI") from None
    if any(len(p) != 2 for p in pairs):
        raise StudySpecError(f"gain-study: --pairs must be A:B,..., got {args.pairs!r}")
    summary = gain_study(args.config, args.out, pairs=pairs, n=args.points, decades=(lo, hi), horizon=args.horizon,
                         simulate=not args.no_simulate, figures=not args.no_figures, engine=args.engine,
                         method=args.method, **kwargs)
    if args.json:
        print_json(summary)
        return 0
    print(f"gain-study ({summary['config']}): thresholds from the sign conditions of eq 61")
    print(f"  {'gain':<6} {'factors':<8} {'alone':>12} {'boundary':>12} {'reference':>10}")
    for r in summary["thresholds"]:
        alone = "none" if r["alone"] is None else f"{r['alone']:.4g}"
        bnd = "none" if r["boundary"] is None else f"{r['boundary']:.4g}"
        print(f"  {r['gain']:<6} {r['factors']:<8} {alone:>12} {bnd:>12} {r['reference']:>10.3g}")
    print(f"  common scale of the reference gains (the config's; the paper's eq 66 value where it sets "
          f"none): {summary['common_scale']:.4g}")
    print(f"  pair maps: {summary['pair_cases']} points ({summary['pair_errors']} errors)")
    c = summary.get("checks") or {}
    if c:
        print(f"  simulation checks: {c['points']} runs of {c['horizon_s']:g} s ({c['engine']} engine, "
              f"{c['method']}); small perturbation: "
              f"{c['consistent']} of {c['decisive']} decisive points consistent with the verdicts; large "
              f"perturbation: {c['large_bounded_inside']} of {c['large_inside']} certified points stay bounded")
    return 0 if summary["pair_errors"] == 0 and c.get("consistent", 0) == c.get("decisive", 0) else 1


# ------------------------------------------------------------------ monte-carlo
def _add_laws(p: argparse.ArgumentParser) -> None:
    p.add_argument("--laws", default="paper,damping,robust",
                   help="dissipation laws, comma-separated: paper, damping, robust, none "
                        "(default: paper,damping,robust)")


def _epsilon(text: str) -> float | None:
    """argparse type of ``--epsilon``: a number in (0, 1), or ``config`` (None: the config's value)."""
    if text.strip().lower() == "config":
        return None
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"must be a number or 'config', got {text!r}") from None
    if not (math.isfinite(value) and 0.0 < value < 1.0):
        raise argparse.ArgumentTypeError(f"must be a number in (0, 1) or 'config', got {text}")
    return value


def _add_mc_options(p: argparse.ArgumentParser) -> None:
    """The Monte Carlo's dispersions, sensors, actuators and success test (monte-carlo, saturation)."""
    from ..studies.montecarlo import DEFAULT_MAX_FORCE, DEFAULT_MAX_TORQUE, MC_EPSILON, Noise

    p.add_argument("--seed", type=int, default=1, help="random seed (default: 1)")
    p.add_argument("--position", type=float, default=10.0, metavar="M",
                   help="1-sigma initial position error per axis [m] (default: 10)")
    p.add_argument("--attitude", type=float, default=2.0, metavar="DEG",
                   help="1-sigma initial attitude error per axis [deg] (default: 2)")
    p.add_argument("--rate", type=float, default=1e-5, metavar="RAD_S",
                   help="1-sigma initial angular-rate error per axis [rad/s] (default: 1e-5)")
    p.add_argument("--velocity", type=float, default=1e-3, metavar="M_S",
                   help="1-sigma initial velocity error per axis [m/s] (default: 1e-3)")
    for key in ("mu", "c20", "c22", "omega"):
        p.add_argument(f"--{key}-error", type=float, default=0.02, metavar="FRAC",
                       help=f"1-sigma relative error of the plant's {key} [-] (default: 0.02)")
    for key in ("mass", "inertia"):
        p.add_argument(f"--{key}-error", type=float, default=0.02, metavar="FRAC",
                       help=f"1-sigma relative error of the spacecraft's {key}"
                            f"{' (each principal moment)' if key == 'inertia' else ''} [-] (default: 0.02)")
    p.add_argument("--distribution", choices=("normal", "uniform"), default="normal",
                   help="normal (values are 1-sigma) or uniform (values are half-widths)")
    p.add_argument("--max-force", type=float, default=DEFAULT_MAX_FORCE, metavar="N",
                   help=f"actuator limit on |F| [N] (default: {DEFAULT_MAX_FORCE:g}, a pair of 1 N thrusters; "
                        "inf: unlimited)")
    p.add_argument("--max-torque", type=float, default=DEFAULT_MAX_TORQUE, metavar="NM",
                   help=f"actuator limit on |T| [N m] (default: {DEFAULT_MAX_TORQUE:g}, reaction wheels; "
                        "inf: unlimited)")
    noise = Noise()
    p.add_argument("--noise-position", type=float, default=noise.position_m, metavar="M",
                   help=f"1-sigma measurement noise on R [m] (default: {noise.position_m:g})")
    p.add_argument("--noise-velocity", type=float, default=noise.velocity_m_s, metavar="M_S",
                   help=f"1-sigma measurement noise on the velocity [m/s] (default: {noise.velocity_m_s:g})")
    p.add_argument("--noise-attitude", type=float, default=noise.attitude_deg, metavar="DEG",
                   help=f"1-sigma measurement noise on the attitude [deg] (default: {noise.attitude_deg:g})")
    p.add_argument("--noise-rate", type=float, default=noise.rate_rad_s, metavar="RAD_S",
                   help=f"1-sigma gyro noise [rad/s] (default: {noise.rate_rad_s:g})")
    p.add_argument("--sample-step", type=float, default=noise.sample_step_s, metavar="S",
                   help=f"controller sample period: the noise is white at this rate [s] (default: "
                        f"{noise.sample_step_s:g})")
    p.add_argument("--no-noise", action="store_true", help="the controller reads the plant's state exactly")
    p.add_argument("--asteroid-errors-only", action="store_true",
                   help="insertion and asteroid errors only: switch the spacecraft's mass and inertia "
                        "dispersions, the measurement noise and the actuator limits off")
    p.add_argument("--position-bound", type=float, default=5.0, metavar="M",
                   help="success bound on |R - R_e| [m] (default: 5)")
    p.add_argument("--attitude-bound", type=float, default=1.0, metavar="DEG",
                   help="success bound on the attitude error [deg] (default: 1)")
    p.add_argument("--deadline", type=float, default=2e5, metavar="S",
                   help="time from which the bounds must hold [s] (default: 2e5)")
    p.add_argument("--horizon", type=float, default=None, metavar="S",
                   help="end of the runs [s] (default: the deadline)")
    p.add_argument("--output-step", type=float, default=500.0, metavar="S",
                   help="recording step, the resolution of the convergence time [s] (default: 500)")
    p.add_argument("--rtol", type=float, default=1e-6, help="relative tolerance of the integration (default: 1e-6)")
    p.add_argument("--epsilon", type=_epsilon, default=MC_EPSILON, metavar="EPS",
                   help=f"regularisation of the paper's law, fraction of omega_T and omega_T R_e: a number, or "
                        f"'config' for the config's [dissipation] epsilon (default: {MC_EPSILON:g}, which keeps "
                        "the runs affordable where a small value, the paper's 1e-6, makes the loop stiff; docs/studies.md; "
                        "the command says when it differs from the config's)")
    p.add_argument("--around", choices=AROUND, default="initial",
                   help="nominal initial state: the config's [initial] (eq 67, default) or z_e")
    add_engine(p, what="the cases (the Python engine: the vectorised ensemble; dop853 hands stiff cases to "
                        "the LSODA fallback)")


def _mc_spec(args: argparse.Namespace, n: int, ensemble_size: int | None = None) -> MonteCarloSpec:
    """The MonteCarloSpec of the options of :func:`_add_mc_options`."""
    from ..studies.montecarlo import Dispersion, MonteCarloSpec, Noise

    disp = Dispersion(position_m=args.position, attitude_deg=args.attitude, rate_rad_s=args.rate,
                      velocity_m_s=args.velocity, mu=args.mu_error, c20=args.c20_error, c22=args.c22_error,
                      omega=args.omega_error, mass=args.mass_error, inertia=args.inertia_error,
                      distribution=args.distribution)
    noise = None if args.no_noise else Noise(
        position_m=args.noise_position, velocity_m_s=args.noise_velocity, attitude_deg=args.noise_attitude,
        rate_rad_s=args.noise_rate, sample_step_s=args.sample_step)
    spec = MonteCarloSpec(
        n=n, laws=tuple(s.strip() for s in args.laws.split(",") if s.strip()), seed=args.seed,
        dispersion=disp, max_force=args.max_force, max_torque=args.max_torque, noise=noise,
        position_bound_m=args.position_bound, attitude_bound_deg=args.attitude_bound, deadline_s=args.deadline,
        horizon_s=args.horizon if args.horizon is not None else args.deadline, output_step_s=args.output_step,
        rtol=args.rtol, epsilon=args.epsilon, around=args.around,
        ensemble_size=ensemble_size, engine=args.engine, method=args.method,
        **({"truth": args.truth, "design": args.design} if getattr(args, "truth", None) else {}))
    return spec.asteroid_errors_only() if args.asteroid_errors_only else spec


def _add_mc(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "monte-carlo", _cmd_mc,
        help="closed-loop Monte Carlo: dispersed insertion, asteroid model errors, actuator limits",
        description="N closed-loop runs per law (vectorised ensembles) with dispersed initial position [m], "
                    "attitude [deg], angular rate [rad/s], velocity [m/s] and relative errors of the plant's mu, "
                    "C20, C22, omega (the controller uses the config's nominal model); optional saturation. "
                    "Success: within --position-bound and --attitude-bound from --deadline to --horizon. Writes "
                    "table.csv (one row per run), distributions.png, envelopes.png, summary.json (success rate "
                    "with its Wilson 95 % interval, convergence time and delta-v distributions per law).")
    if not wanted(subparsers, "monte-carlo"):
        return
    _add_common(p, "monte-carlo")
    p.add_argument("-n", "--n", type=int, default=1000, metavar="N", help="runs per law (default: 1000)")
    _add_laws(p)
    _add_mc_options(p)
    p.add_argument("--ensemble-size", type=int, default=None, metavar="N",
                   help="cases integrated together per task (default: N / workers, at most 500)")
    add_truth(p)


@_resumable("monte-carlo")
def _cmd_mc(args: argparse.Namespace) -> int:
    from ..studies.montecarlo import run_monte_carlo

    kwargs = _run_kwargs(args)
    spec = _mc_spec(args, args.n, args.ensemble_size)
    _note_epsilon(args, spec)
    summary = run_monte_carlo(args.config, spec, args.out, figures=not args.no_figures, **kwargs)
    if args.json:
        print_json(summary)
        return 0
    run = summary["run"]
    print(f"monte-carlo: {run['cases']} runs ({run['executed']} computed, {run['done_before']} resumed) in "
          f"{run['wall_s']:.1f} s [{summary['engine']} engine, {run['backend']}, {run['workers']} workers, "
          f"tasks of {summary['ensemble_size']}]")
    for law, s in summary["laws"].items():
        lo, hi = s["wilson95"]
        ct = s["convergence_time_s"]
        dv = s["delta_v_m_s"]
        converged = (f"convergence median {ct['median']:.4g} s, p95 {ct['p95']:.4g} s" if ct.get("n")
                     else "no run converged")
        print(f"  {law:<8} success {s['successes']}/{s['cases']} = {s['success_rate']:.3f} "
              f"(Wilson 95 % interval {lo:.3f}-{hi:.3f}); {converged}; "
              f"delta-v median {dv.get('median', float('nan')):.4g} m/s; "
              f"integration failures {s['integration_failures']} (and {s['diverged']} after the run diverged), "
              f"errors {s['errors']}")
        if "station_keeping" in s:
            sk = {k: v.get("median", math.nan) for k, v in s["station_keeping"].items()}
            print(f"           station keeping (medians): |R - R_e| mean {sk['position_error_mean_m']:.3g} m, worst "
                  f"{sk['position_error_max_m']:.3g} m; attitude worst {sk['attitude_error_max_deg']:.3g} deg; "
                  f"delta-v {sk['delta_v_per_day_m_s']:.4g} m/s/day; saturated |F| "
                  f"{100 * sk['saturated_force_fraction']:.1f} %, |T| {100 * sk['saturated_torque_fraction']:.1f} %")
    return 0 if all(s["errors"] == 0 for s in summary["laws"].values()) else 1


def _note_epsilon(args: argparse.Namespace, spec: MonteCarloSpec) -> None:
    """One line on stderr when the paper's law runs with another epsilon than the config's."""
    from ..core.params import load_config

    if "paper" not in spec.laws or spec.epsilon is None:
        return
    own = load_config(args.config).dissipation.epsilon
    if spec.epsilon != own:
        print(f"{PROG}: note: the paper's law runs with epsilon = {spec.epsilon:g} (--epsilon), not the config's "
              f"{own:g}; --epsilon config takes the config's", file=sys.stderr)


# ------------------------------------------------------------------ saturation
def _add_saturation(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "saturation", _cmd_saturation,
        help="actuator saturation in the Monte Carlo: how often and how long |T| and |F| bind, per law",
        description="Traces the Monte Carlo's samples 0..N-1 (the options of monte-carlo: the same dispersions, "
                    "sensors and noise) one case at a time, at every controller sample, with and without the "
                    "actuator limits. Per law: the cases whose commanded |T| or |F| exceeds the limit (Wilson "
                    "95 % interval), the time saturated [s], success and convergence time with and without the "
                    "limits, and for the robust law the estimate errors when the last saturation ends (windup). "
                    "Writes table.csv, summary.json and saturation.png.")
    if not wanted(subparsers, "saturation"):
        return
    _add_common(p, "saturation")
    p.add_argument("-n", "--n", type=int, default=20, metavar="N",
                   help="samples per law: the Monte Carlo's samples 0..N-1 (default: 20)")
    _add_laws(p)
    _add_mc_options(p)


@_resumable("saturation")
def _cmd_saturation(args: argparse.Namespace) -> int:
    from ..studies.saturation import run_saturation

    kwargs = _run_kwargs(args)
    spec = _mc_spec(args, args.n)
    _note_epsilon(args, spec)
    summary = run_saturation(args.config, spec, range(args.n), args.out, figures=not args.no_figures, **kwargs)
    if args.json:
        print_json(summary)
        return 0
    run = summary["run"]
    print(f"saturation: {run['cases']} traces ({run['executed']} computed, {run['done_before']} resumed) in "
          f"{run['wall_s']:.1f} s [{summary['engine']} engine]; limits |T| <= {spec.max_torque:g} N m, |F| <= {spec.max_force:g} N")
    for law, s in summary["laws"].items():
        parts = []
        for name, unit in (("torque", "T"), ("force", "F")):
            t, first = s[f"{name}_saturated_time_s"], s[f"{name}_saturated_first_duration_s"]
            late = s[f"{name}_saturated_late_fraction"]
            parts.append(f"|{unit}| saturates in {s[f'{name}_saturating_cases']}/{s['cases']} cases"
                         + (f" (medians: first episode {first['median']:.4g} s, in all {t['median']:.4g} s, "
                            f"{late['median']:.1%} of the second half)" if t.get("n") else ""))
        print(f"  {law:<8} {'; '.join(parts)}; success {s['successes']}/{s['cases']} "
              f"(unlimited {s['unlimited_successes']}/{s['cases']}), errors {s['errors']}")
    return 0 if all(s["errors"] == 0 for s in summary["laws"].values()) else 1


# ------------------------------------------------------------------ presets
def _add_presets(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "presets", _cmd_presets,
        help="equilibria and stability of the paper's spacecraft at the asteroid presets",
        description="For each models/asteroids/*.toml (or the given files) and each axis u, -u, v, -v: the "
                    "roots R_e [m] of eq 16, R_e over the body's circumscribing radius, the natural "
                    "energy-Casimir and linear verdicts (max Re(s) [1/s]) and the energy-Casimir verdict with the "
                    "file's shaping gains.")
    p.add_argument("files", nargs="*", type=config_path, metavar="FILE",
                   help="parameter files or shipped names (default: the four shipped presets, models/asteroids/*.toml)")
    p.add_argument("--config", action="append", dest="configs", type=config_path, default=[], metavar="FILE",
                   help="a parameter file or shipped name, like FILE (repeatable; as in the other commands)")
    add_gravity(p)
    add_out(p, default=None, help="also write presets.csv and presets.json into DIR")
    add_json(p, help="print JSON instead of the table")


def _cmd_presets(args: argparse.Namespace) -> int:
    from ..studies.design import preset_report

    if args.out is not None:
        require_studies_extra("presets --out")
    rows = preset_report([*args.files, *args.configs] or None, gravity=args.gravity)
    if args.out is not None:
        import pandas as pd  # the studies extra (checked above)

        write_table(Path(args.out) / "presets.csv", pd.DataFrame(rows))
        write_json(Path(args.out) / "presets.json", rows)
    if args.json:
        print_json(rows)
        return 0
    truth = args.gravity not in (None, "degree2")
    if truth:
        print(f"  {args.gravity} field: each root of eq 16 continued from degree 2 (its R_e in the last column)")
    print(f"  {'preset':<10} {'axis':<4} {'R_e [m]':>12} {'R_e/body':>9} {'natural':<29} {'max Re(s)':>11}  "
          f"{'energy-Casimir with shaping':<27}" + (f" {'degree 2':>12}" if truth else ""))
    for r in rows:
        if r.get("root") is None:
            print(f"  {r['preset']:<10} {r['axis']:<4} {'-':>12} {'-':>9} {'no equilibrium':<29}")
            continue
        if r["region"] == "not continued":
            print(f"  {r['preset']:<10} {r['axis']:<4} {'-':>12} {'-':>9} {'not continued':<29} {'':>11}  {'':<27} "
                  f"{r['R_e_degree2']:>12.1f}")
            continue
        ws = r.get("energy_casimir_with_shaping")
        inside = ("  FIELD NOT VALID THERE" if truth else "  INSIDE THE BODY") if r.get("inside_body") else ""
        print(f"  {r['preset']:<10} {r['axis']:<4} {r['R_e']:>12.1f} {r['R_e_over_body_radius']:>9.2f} "
              f"{r['region']:<29} {r['max_real_part']:>11.3e}  {'-' if ws is None else ec_word(ws):<27}"
              + (f" {r['R_e_degree2']:>12.1f}" if truth else "") + inside)
    inside = sum(1 for r in rows if r.get("inside_body"))
    if inside and truth:
        print(f"{PROG}: WARNING: {inside} of these equilibria lie where the {args.gravity} field is not valid (inside "
              "the body, or the harmonics' Brillouin sphere)", file=sys.stderr)
    elif inside:
        print(f"{PROG}: WARNING: {inside} of these equilibria lie INSIDE the body's circumscribing radius "
              "([asteroid] body_radius, R_e/body < 1): the second-degree field is not valid there", file=sys.stderr)
    not_continued = sum(1 for r in rows if r.get("region") == "not continued")
    if not_continued:
        print(f"{PROG}: note: {not_continued} degree-2 roots do not continue into the {args.gravity} field "
              "(--json gives why)", file=sys.stderr)
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``map-stability``, ``gain-study``, ``monte-carlo``, ``saturation`` and ``presets`` to the CLI."""
    _add_map(subparsers)
    _add_gain(subparsers)
    _add_mc(subparsers)
    _add_saturation(subparsers)
    _add_presets(subparsers)
