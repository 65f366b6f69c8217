"""The model commands: ``equilibrium``, ``stability``, ``linear``, ``report``, ``build-fmus``, ``fmu-env``, ``doctor``.

The numbers come from :class:`~asteroid_hover.core.setup.Setup` (the equilibrium,
found once per command), :func:`asteroid_hover.analysis.energy_casimir.analyse`,
the linear analysis and the report; these commands only print them.

Examples
--------
>>> from asteroid_hover.cli.main import main
>>> main(["stability", "--config", "models/paper.toml", "--json"])  # doctest: +SKIP
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..analysis.energy_casimir import COEFFICIENT_NAMES, REQUIRED_SIGNS, StabilityResult, analyse
from ..analysis.hypotheses import energy_casimir_hypotheses
from ..analysis.verdicts import LINEARLY_UNSTABLE, ec_word
from ..core.dynamics import STATE_NAMES
from ..core.environment.build import parse_truth, truth_config
from ..core.equilibrium import Equilibrium, check_outside_body, inside_body_message
from ..core.params import GRAVITY_MODELS, Config, ParameterError, load_config
from ..core.setup import AROUND, Setup
from ..fmu import FMU_KINDS, PLATFORMS
from ..fmu.host import NATIVE_HOST_VARIABLES, check_host, check_native_fmus, fmu_env
from ..io import config_path
from .common import PROG, add_command, add_config, add_json, add_out, print_json, wanted
from .simulate import add_inside_body_option
from .truth import add_truth

# python-control, fmpy, pythonfmu and matplotlib are imported by the commands that use them:
# `asteroid-hover --help` and the light commands do not pay for them.

__all__ = ["register"]

#: Units of the six state blocks of eq 1, for the tables.
_BLOCK_UNITS = {"Pi": "kg m^2/s", "alpha": "-", "beta": "-", "gamma": "-", "R": "m", "P": "kg m/s"}


# ------------------------------------------------------------------ shared pieces
def add_gravity(parser: argparse.ArgumentParser) -> None:
    """``--gravity MODEL``: the field instead of the config's ``[gravity] model`` (``args.gravity``)."""
    parser.add_argument("--gravity", choices=GRAVITY_MODELS, default=None,
                        help="the asteroid's gravity field: degree2 (eq 7, the paper's), harmonics, ellipsoid or "
                             "polyhedron, from the config's [gravity] section (default: its model; "
                             "docs/gravity.md)")


def with_gravity(config: Config, gravity: str | None) -> Config:
    """``config`` with ``--gravity`` in force (raises ParameterError when [gravity] lacks what it needs)."""
    return config if gravity is None else config.with_(gravity=config.gravity.with_model(gravity))


def load_setup(path: Path, gravity: str | None = None) -> Setup:
    """The setup of the config file with ``--gravity`` in force."""
    return Setup.from_config(with_gravity(load_config(path), gravity))


def _setup(path: Path, gravity: str | None = None) -> Setup:
    """The worked-out setup (raises ParameterError); an equilibrium inside the body's
    circumscribing radius is a loud warning on stderr (and ``inside_body`` in the JSON)."""
    setup = load_setup(path, gravity)
    message = inside_body_message(setup.config, setup.equilibrium)
    if message:
        print(f"{PROG}: WARNING: {message}", file=sys.stderr)  # loud: an equilibrium the body would hit
    return setup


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
        **_field_json(config, eq),
    }


def _field_json(config: Config, eq: Equilibrium) -> dict[str, Any]:
    """The gravity field and, for a truth field, where its equilibrium moved from degree 2."""
    out: dict[str, Any] = {"gravity": config.gravity.model, "inertia_term": config.gravity.inertia}
    if eq.reference is not None:
        out.update(position=_floats(eq.position), R_e_degree2=eq.reference.R_e, shift=eq.shift,
                   attitude_shift_deg=eq.attitude_shift_deg, field_validity=eq.field_validity)
    return out


def _print_field(config: Config, eq: Equilibrium) -> None:
    if eq.reference is None:
        return
    p = ", ".join(f"{v:.6f}" for v in eq.position)
    print(f"  gravity             {config.gravity.model} (inertia term: {config.gravity.inertia})")
    print(f"  position            [{p}] m (asteroid frame)")
    print(f"  R_e in degree 2     {eq.reference.R_e:.6f} m; moved {eq.shift:.6g} m, the attitude "
          f"{eq.attitude_shift_deg:.3g} deg")


# ------------------------------------------------------------------ equilibrium
def _add_equilibrium(subparsers: argparse._SubParsersAction) -> None:
    parser = add_command(
        subparsers, "equilibrium", _cmd_equilibrium,
        help="relative equilibrium z_e (eqs 14-17) on the configured axis",
        description="Solve the radial balance (eq 16) on the axis of [equilibrium] and print "
                    "R_e [m], all roots [m], z_e (eqs 14-15) and the multipliers mu_i [J] (eq 17).",
    )
    add_config(parser)
    add_gravity(parser)
    add_json(parser)


def _cmd_equilibrium(args: argparse.Namespace) -> int:
    setup = _setup(args.config, args.gravity)
    config, eq = setup.config, setup.equilibrium
    if args.json:
        print_json(_equilibrium_json(config, eq))
        return 0
    roots = ", ".join(f"{r:.6f}" for r in (eq.reference or eq).roots)
    print(f"Relative equilibrium on the {eq.axis} axis ({config.source})")
    print(f"  R_e                 {eq.R_e:.6f} m")
    print(f"  roots of eq 16      {roots} m" + (" (degree 2)" if eq.reference is not None else ""))
    _print_field(config, eq)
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
    parser = add_command(
        subparsers, "stability", _cmd_stability,
        help="energy-Casimir stability of z_e, uncontrolled and with potential shaping",
        description="Coefficients A1 ... D0 of eqs 26/49, the sign conditions of eqs 27/61 and the "
                    "12 tangent eigenvalues of the projected Hessian (eqs 25/44), without control "
                    "and with the [shaping] gains of the config (eqs 39, 45-48).",
    )
    add_config(parser)
    add_gravity(parser)
    parser.add_argument(
        "--uncontrolled", action="store_true",
        help="show only the uncontrolled analysis in the table (--json always has both)",
    )
    add_json(parser)


def _cmd_stability(args: argparse.Namespace) -> int:
    setup = _setup(args.config, args.gravity)
    config, model, eq = setup.config, setup.model, setup.equilibrium
    with np.errstate(all="ignore"):  # non-finite results are reported below, not warned about
        free = analyse(model, eq)
        shaped = analyse(model, eq, config.shaping)
    for res in (free, shaped):
        values = list((res.coefficients or {}).values()) + list(np.ravel(res.tangent_eigenvalues))
        if not np.all(np.isfinite(values)):
            raise ParameterError("asteroid, spacecraft: the energy-Casimir coefficients (eqs 26, 49) are not "
                                 "finite for these parameters (their scales are too far apart for double precision)")
    from ..analysis.linear import LinearAnalysis

    la = LinearAnalysis(setup)
    cases = {"uncontrolled": la.case("uncontrolled"), "controlled": la.case("shaping")}
    hypotheses = {"uncontrolled": energy_casimir_hypotheses(setup, free),
                  "controlled": energy_casimir_hypotheses(setup, shaped)}
    if args.json:
        print_json({
            **_equilibrium_json(config, eq),
            "gains": _gains(config),
            "shaping_W": config.shaping.W.tolist(),
            "coefficients": free.coefficients,
            "coefficients_controlled": shaped.coefficients,
            "tangent_eigenvalues": _floats(free.tangent_eigenvalues),
            "tangent_eigenvalues_controlled": _floats(shaped.tangent_eigenvalues),
            "violated": free.violated,
            "violated_controlled": shaped.violated,
            "stable": free.certificate,
            "stable_controlled": shaped.certificate,
            **free.as_dict(),
            **shaped.as_dict("_controlled"),
            "energy_casimir_hypotheses": hypotheses["uncontrolled"],
            "energy_casimir_hypotheses_controlled": hypotheses["controlled"],
            **{f"{k}{'' if label == 'uncontrolled' else '_controlled'}": v
               for label, c in cases.items()
               for k, v in (("linear_verdict", c.linear_verdict), ("verdict", c.verdict[0]),
                            ("verdict_reason", c.verdict[1]))},
        })
        return 0
    columns = [("uncontrolled", free)] if args.uncontrolled else [("uncontrolled", free), ("controlled", shaped)]
    print(f"Energy-Casimir stability on the {eq.axis} axis, R_e = {eq.R_e:.6f} m ({config.source})")
    _print_field(config, eq)
    if not args.uncontrolled:
        gains = ", ".join(f"{k} = {v:g}" for k, v in _gains(config).items())
        print(f"  potential-shaping gains: {gains}  (eta1-9 in N m, eta10-12 in N/m)" if gains else
              "  potential-shaping gains: none ([shaping] sets no gain: 'controlled' is the uncontrolled case)")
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
    inside = inside_body_message(config, eq)  # warned once already (stderr): named here, not repeated
    for label, res in columns:
        c = cases[label]
        print(f"  {label:<13}{_verdict(res)}; spectrum: {c.linear_verdict}")
        print(f"  {'':<13}verdict: {c.verdict[0]} ({c.verdict[1]})")
        h = hypotheses[label]
        failed = [f"{x['name']}: " + ("no, z_e is inside the body (the warning on stderr)"
                                      if inside and x["detail"] == inside else x["detail"])
                  for x in h["checks"] if not x["holds"]]
        print(f"  {'':<13}energy-Casimir hypotheses: {'hold' if h['applies'] else 'DO NOT HOLD'}"
              + "".join(f"\n  {'':<15}{line}" for line in failed))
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
                mark = "FAIL" if name in res.violated else ("?" if name in res.undecided else "ok")
                row += f"{res.coefficients[name]:>18.4e} {mark:<4}"
        print(row)
    if any(res.coefficients is None for _, res in columns):
        print("  n/a: the gains couple the factors of eq 49; the eigenvalues decide")
    if any(res.undecided for _, res in columns):
        print("  ?: the sign is within numerical precision")


def _verdict(res: StabilityResult) -> str:
    """The energy-Casimir test in the project's words: certified, or not certified and why."""
    margin = f"margin {res.margin:.3e} +- {res.margin_bound:.1e}"
    note = f"; {res.note}" if res.note else ""
    if res.stable:
        return f"{ec_word(True)} (all 12 tangent eigenvalues > 0; {margin}{note})"
    if res.is_undecided:
        within = f"; within precision: {', '.join(res.undecided)}" if res.undecided else ""
        return f"{res.status} ({margin}{within}{note})"
    negative = int(np.sum(res.scaled_eigenvalues < -res.margin_bound))
    failed = f"; violated: {', '.join(res.violated)}" if res.violated else ""
    return f"{ec_word(False)} ({negative} of 12 tangent eigenvalues < 0; {margin}{failed}{note})"


# ------------------------------------------------------------------ FMUs
def _add_build_fmus(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "build-fmus", _cmd_build_fmus,
        help="build the plant and controller FMUs: pythonfmu and native (FMI 2.0, 3.0)",
        description="Build the plant and controller FMUs of both kinds: with pythonfmu (bundling the package "
                    "code; post-processed model descriptions: units, structure, documentation) into OUT, and "
                    "native (compiled C generated from the model's equations, no Python at run time; the same "
                    "variables) into OUT/native/fmi2 and OUT/native/fmi3. See docs/fmus.md.")
    add_out(p, default=Path("build/fmus"), help="output folder (default: build/fmus)")
    p.add_argument("--docs", type=Path, default=None,
                   help="also regenerate the variable and capability tables in this Markdown file (e.g. docs/fmus.md)")
    p.add_argument("--config", type=config_path, default=None, metavar="FILE",
                   help="a config whose truth [gravity] field the plants carry in resources/, with its continued "
                        "z_e and body as the parameters' defaults (default: none, the degree-2 plants)")
    add_gravity(p)
    p.add_argument("--platforms", nargs="+", choices=PLATFORMS, default=None,
                   help="the native FMUs' binaries (default: linux64, and win64 when x86_64-w64-mingw32-gcc "
                        "is on the PATH)")


def _cmd_build_fmus(args: argparse.Namespace) -> int:
    from ..fmu.build import build_fmus, write_capability_docs, write_variable_docs
    from ..fmu.native import build_native_fmus, cross_compiler

    config = None
    if args.config is not None or args.gravity is not None:
        config = with_gravity(load_config(args.config) if args.config is not None else Config(), args.gravity)
    fmus = build_fmus(args.out, config=config)
    print("pythonfmu FMUs (FMI 2.0 CS; need Python with numpy and scipy, see fmu-env and doctor):")
    for path in fmus:
        print(f"  {path}")
    native = build_native_fmus(args.out, pythonfmu_fmus=fmus, platforms=args.platforms)
    if args.platforms is not None:
        platforms = " and ".join(p for p in PLATFORMS if p in args.platforms)
    else:
        platforms = "linux64" + (" and win64" if cross_compiler() else " (no win64: x86_64-w64-mingw32-gcc missing)")
    print(f"native FMUs (compiled C, {platforms}, sources/ inside; need nothing at run time):")
    for path in native:
        print(f"  {path}")
    if args.docs:
        write_variable_docs(args.docs, fmus)
        print(write_capability_docs(args.docs, [*fmus, *native]))
    return 0


def _add_fmu_env(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "fmu-env", _cmd_fmu_env,
        help="print the " + "/".join(NATIVE_HOST_VARIABLES) + " settings native FMI importers need (pythonfmu FMUs)",
        description="The native FMUs (build-fmus: OUT/native/) need nothing. The pythonfmu FMUs' library does "
                    "not link libpython: a native (non-Python) importer must preload it (LD_PRELOAD), find "
                    "numpy and scipy (PYTHONPATH) and, where the host hides it, the standard library "
                    "(PYTHONHOME). Prints shell lines for this machine; see docs/fmus.md for which tool "
                    "needs which.")
    p.add_argument("--python", type=Path, default=None, metavar="EXE",
                   help="the Python the host embeds (default: the one running this command)")


def _cmd_fmu_env(args: argparse.Namespace) -> int:
    print("# The native FMUs (build/fmus/native/fmi2, fmi3) need nothing: no Python, no settings.")
    print("# For the pythonfmu FMUs (build/fmus/*.fmu) in a native importer:")
    print(fmu_env(args.python))
    return 0


def _add_doctor(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "doctor", _cmd_doctor, help="check that the FMUs will run in a host and print what is missing",
        description="--fmus native (default): the native FMUs need nothing but a binary for this platform: "
                    "checks the built FMUs in --fmu-dir have one (or that a C compiler can build them). "
                    "--fmus pythonfmu: numpy and scipy importable by the Python the host uses or embeds and, "
                    "for a native (non-Python) host, a shared libpython, LD_PRELOAD naming it, numpy/scipy "
                    "importable from PYTHONPATH alone and PYTHONHOME naming its standard library (this shell's "
                    "environment). Exit 0: what was asked about will work; 1: something is missing (the fix "
                    "is printed).")
    p.add_argument("--fmus", choices=FMU_KINDS, default=FMU_KINDS[0],
                   help="which FMUs: native (default) or pythonfmu")
    p.add_argument("--fmu-dir", type=Path, default=Path("build/fmus"), metavar="DIR",
                   help="the FMU folder of build-fmus (native FMUs; default build/fmus)")
    p.add_argument("--python", type=Path, default=None, metavar="EXE",
                   help="pythonfmu: the Python the host uses or embeds (default: the one running this command)")
    p.add_argument("--host", choices=("native", "python"), default="native",
                   help="pythonfmu: native, a C/C++ importer (default); python: fmpy, libcosimpy or another "
                        "Python importer")


def _cmd_doctor(args: argparse.Namespace) -> int:
    if args.fmus == "native":
        checks, who = check_native_fmus(args.fmu_dir), "native FMUs (any host)"
    else:
        checks, who = check_host(args.python, native=args.host == "native"), f"pythonfmu FMUs in a {args.host} host"
    for c in checks:
        print(f"  {'ok' if c.ok else 'MISSING':<8} {c.what}: {c.detail}")
        if not c.ok and c.fix:
            print(f"  {'':<8} fix: {c.fix}")
    missing = sum(not c.ok for c in checks)
    print(f"{who}: " + ("everything they need is there" if not missing else f"{missing} missing"))
    return 0 if not missing else 1


# ------------------------------------------------------------------ linear analysis
def _add_linear(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "linear", _cmd_linear, help="python-control linearisation of the closed loop at z_e, cross-checked with energy-Casimir",
        description="Linearise the closed loop at z_e for each case (uncontrolled, shaping, full law, damping "
                    "law, an LQR baseline), compare the poles with the energy-Casimir verdict, and give the "
                    "growth rate of sampled-data coupling (ZOH, predictor-corrector) versus the step h [s]. "
                    "Eigenvalues in 1/s (rad/s for the imaginary parts).")
    add_config(p)
    add_gravity(p)
    add_json(p)
    p.add_argument("--export", type=Path, default=None, metavar="DIR",
                   help="also write the linear models (plant A, B, C, D at z_e; per case the gain K and the "
                        "closed loop; the reduced 12-state model and its basis V; names and units) to "
                        "DIR/linear_model.npz and DIR/linear_model.mat")
    p.add_argument("--design-gains", action="store_true",
                   help="instead, design the damping and robust laws' gains for this body on its linearisation "
                        "(analysis.gains.recommend_robust_gains; a search of seconds) and print them as the "
                        "config's [dissipation] keys")
    add_inside_body_option(p)
    if wanted(subparsers, "linear"):  # the design's defaults are the Monte Carlo's (a heavy import)
        _add_within_limits(p)


def _add_within_limits(p: argparse.ArgumentParser) -> None:
    """``linear --design-gains --within-limits`` and its options (analysis.limited_gains)."""
    from ..studies.montecarlo import DEFAULT_MAX_FORCE, DEFAULT_MAX_TORQUE, Dispersion

    p.add_argument("--within-limits", action="store_true",
                   help="with --design-gains: cap the config's shaping and design the dissipation so that the "
                        "command at the dispersed insertion stays within --max-torque, --max-force "
                        "(analysis.limited_gains; gains the energy-Casimir test needs above their caps are "
                        "raised and named); prints the command's bound against the limits, [shaping] and "
                        "[dissipation] (--json: within_limits says whether the bound is within them)")
    p.add_argument("--max-torque", type=float, default=DEFAULT_MAX_TORQUE, metavar="NM",
                   help=f"with --within-limits: the limit on |T| [N m] (default: {DEFAULT_MAX_TORQUE:g}, the Monte Carlo's)")
    p.add_argument("--max-force", type=float, default=DEFAULT_MAX_FORCE, metavar="N",
                   help=f"with --within-limits: the limit on |F| [N] (default: {DEFAULT_MAX_FORCE:g}, the Monte Carlo's)")
    d = Dispersion()
    p.add_argument("--insertion-sigma", type=_four_floats, metavar="M,DEG,RAD_S,M_S",
                   default=(d.position_m, d.attitude_deg, d.rate_rad_s, d.velocity_m_s),
                   help="with --within-limits: the 1-sigma insertion errors per axis, position, attitude, "
                        f"angular velocity, velocity (default: the Monte Carlo's, {d.position_m:g},{d.attitude_deg:g},"
                        f"{d.rate_rad_s:g},{d.velocity_m_s:g})")
    p.add_argument("--n-sigma", type=float, default=3.0, metavar="K",
                   help="with --within-limits: the radius of the dispersion ball [sigma] (default: 3)")
    p.add_argument("--around", choices=AROUND, default="initial",
                   help="with --within-limits: the nominal insertion, the config's [initial] (eq 67, default; "
                        "the Monte Carlo's --around) or z_e")


def _four_floats(text: str) -> tuple[float, ...]:
    """``--insertion-sigma``: four comma-separated numbers (their ranges are the design's to check)."""
    try:
        values = tuple(float(x) for x in text.split(","))
    except ValueError:
        values = ()
    if len(values) != 4:
        raise argparse.ArgumentTypeError(f"must be four comma-separated numbers (position m, attitude deg, "
                                         f"rate rad/s, velocity m/s), got {text!r}")
    return values


def _cmd_linear(args: argparse.Namespace) -> int:
    from ..analysis.export import write_mat, write_npz
    from ..analysis.linear import ALL_CASES, LinearAnalysis
    from ..report.data import linear_summary

    setup = load_setup(args.config, args.gravity)
    config = setup.config
    message = check_outside_body(config, setup.equilibrium, allow=args.allow_inside_body)
    if message:
        print(f"{PROG}: WARNING: {message} (--allow-inside-body)", file=sys.stderr)
    if args.within_limits and not args.design_gains:
        raise ParameterError("--within-limits: a design option, use it with --design-gains")
    if args.within_limits:
        return _design_within_limits(setup, args)
    la = LinearAnalysis(setup)
    if args.design_gains:
        return _design_gains(la, args.json)
    summary = linear_summary(setup, analysis=la)
    if args.export is not None:
        written = [write_npz(la, args.export / "linear_model.npz"), write_mat(la, args.export / "linear_model.mat")]
        print(f"linear models of the plant and the {len(ALL_CASES)} cases ({', '.join(ALL_CASES)}) written: "
              f"{', '.join(map(str, written))}", file=sys.stderr if args.json else sys.stdout)
    if args.json:
        print_json(summary)
        return 0
    print(f"Closed-loop linearisation at z_e ({config.source})")
    print(f"  {'case':<14}{'max Re [1/s]':>14}  {'energy-Casimir':<26}{'spectrum':<30}{'verdict'}")
    for case in ALL_CASES:
        c = summary[case]
        print(f"  {case:<14}{c['max_real_part']:>14.4e}  {c['energy_casimir']:<26}{c['linear_verdict']:<30}"
              f"{c['verdict']}")
    print("  (energy-Casimir: the sufficient test of eqs 25-27/61; spectrum: the linearisation; the verdict joins "
          "them. --json gives the reasons.)")
    print("\n  balanced disk margins at the plant input (loop at a time: the weakest channel; all six at once: "
          "a lower bound)")
    for case, m in summary["input_margins"].items():
        if not m["applies"]:
            c = summary[case]
            why = "unstable" if c["linear_verdict"] == LINEARLY_UNSTABLE else \
                f"poles on the imaginary axis (sensitivity unbounded); verdict: {c['verdict']}"
            print(f"  {case:<14}no disk margin: {why}")
            continue
        weakest = min(m["loop_at_a_time"].items(), key=lambda kv: kv[1]["disk_margin"])
        b = m["multiloop_bound"]
        print(f"  {case:<14}{weakest[0]}: gain x[{weakest[1]['gain_margin'][0]:.3g}, "
              f"{weakest[1]['gain_margin'][1]:.3g}], phase +-{weakest[1]['phase_margin_deg']:.1f} deg; "
              f"all six: gain x[{b['gain_margin'][0]:.3g}, {b['gain_margin'][1]:.3g}], "
              f"phase +-{b['phase_margin_deg']:.1f} deg")
    loop = ("potential-shaping loop" if not config.shaping.is_zero else
            "shaping case; [shaping] sets no gain, so this is the uncontrolled loop")
    print(f"\n  sampled data ({loop}): max growth rate ln|lambda|/h [1/s]")
    print(f"  {'step [s]':>10}{'zoh':>14}{'predictor-corrector':>22}")
    rows: dict[float, dict[str, float]] = {}
    for r in summary["sampled_data"]:
        rate = r["max_growth_rate"]  # None: the map overflows at this step (JSON has no inf)
        rows.setdefault(r["step"], {})[r["scheme"]] = float("inf") if rate is None else rate
    for h, r in sorted(rows.items()):
        print(f"  {h:>10g}{r.get('zoh', float('nan')):>14.3e}{r.get('predictor-corrector', float('nan')):>22.3e}")
    return 0


def _design_gains(la: Any, as_json: bool) -> int:
    """``linear --design-gains``: the damping and robust laws' gains for the body of ``la``."""
    from ..analysis.gains import OBSERVER_SPEEDUP, recommend_robust_gains

    rec = recommend_robust_gains(la)
    d = rec.damping
    if as_json:
        print_json(dict(dissipation=rec.dissipation(), slowest_decay_rate=d.slowest_decay_rate,
                        min_damping_ratio=d.min_damping_ratio, fastest_pole=d.fastest_pole))
        return 0
    print(f"# [dissipation] gains designed for {la.config.source} on its linearisation "
          f"(analysis.gains.recommend_robust_gains): damping loop slowest decay {d.slowest_decay_rate:.3g} 1/s, "
          f"damping ratio >= {d.min_damping_ratio:.2f}, fastest pole {d.fastest_pole:.3g} rad/s; observers "
          f"omega_n = {OBSERVER_SPEEDUP:g} x that rate, disturbance observers at it")
    for key, value in rec.dissipation().items():
        print(f"{key} = {value}")
    return 0


def _design_within_limits(setup: Setup, args: argparse.Namespace) -> int:
    """``linear --design-gains --within-limits``: the shaping and dissipation for the actuator limits."""
    from ..analysis.limited_gains import limited_gains, unstable_mode_demand

    d = limited_gains(setup, args.max_torque, args.max_force, args.insertion_sigma, n_sigma=args.n_sigma,
                      around=args.around)
    modes = unstable_mode_demand(setup, setup.nominal(args.around), args.max_torque,
                                 args.max_force)
    if args.json:
        print_json(dict(d.as_dict(), unstable_modes=modes))
        return 0
    rec, v = d.robust.damping, d.verdicts
    where = "[initial] (eq 67)" if args.around == "initial" else "z_e"
    print(f"# gains for {setup.config.source} within |T| <= {args.max_torque:g} N m, |F| <= {args.max_force:g} N "
          f"at the insertion around {where}, {args.n_sigma:g} sigma of ({', '.join(f'{x:g}' for x in args.insertion_sigma)}) "
          "(analysis.limited_gains)")
    print(f"# command bound there: |T| <= {d.bound[0]:.3g} N m, |F| <= {d.bound[1]:.3g} N: "
          + ("within the limits" if d.within_limits else
             f"NOT within the limits ({d.bound[0] / args.max_torque:.3g} x the torque limit, "
             f"{d.bound[1] / args.max_force:.3g} x the force limit)"))
    if d.raised:
        print(f"# raised above their caps to the energy-Casimir thresholds (x2): {', '.join(d.raised)}")
    if modes:
        print("# the unstable modes at the nominal insertion need of the limits (any law, linear): "
              + ", ".join(f"{m['ratio']:.3g} (rate {m['rate']:.3g} 1/s)" for m in modes))
    print(f"# {v['energy_casimir']}; damping {v['damping']['verdict']} (max Re {v['damping']['max_real_part']:.3g} "
          f"1/s), robust {v['robust']['verdict']} (max Re {v['robust']['max_real_part']:.3g} 1/s); damping ratio "
          f">= {rec.min_damping_ratio:.2f}")
    for section, keys in d.sections().items():
        print(f"[{section}]")
        for key, value in keys.items():
            print(f"{key} = {value}")
    return 0


def _add_report(subparsers: argparse._SubParsersAction) -> None:
    p = add_command(
        subparsers, "report", _cmd_report, help="write the linear stability report (self-contained HTML and Markdown)",
        description="Write the stability report: parameters, equilibrium, energy-Casimir coefficients and "
                    "verdicts, closed-loop poles and pole map, cross-check, sampled-data growth rates "
                    "versus the communication step, minimum gains. How to read it: docs/report.md.")
    add_config(p)
    add_gravity(p)
    add_truth(p)
    add_out(p, default=Path("build/report"), help="output folder (default: build/report); index.html is the report")


def _cmd_report(args: argparse.Namespace) -> int:
    from ..report.document import write_report  # matplotlib: only the report command pays for it

    cfg = with_gravity(load_config(args.config), args.gravity)
    if args.truth is not None:
        cfg = truth_config(cfg, parse_truth(args.truth), args.design)
    for key, path in write_report(Setup.from_config(cfg), args.out).items():
        print(f"{key:<14}{path}")
    return 0


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add ``equilibrium``, ``stability``, ``build-fmus``, ``fmu-env``, ``doctor``, ``linear`` and ``report``."""
    for add in (_add_equilibrium, _add_stability, _add_build_fmus, _add_fmu_env, _add_doctor, _add_linear,
                _add_report):
        add(subparsers)
