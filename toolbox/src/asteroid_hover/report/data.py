"""The numbers of the stability report, computed in one step before anything is formatted.

:func:`report_data` works out everything the report shows from a setup (through
:mod:`asteroid_hover.analysis.energy_casimir`, :mod:`asteroid_hover.analysis.linear`
and :mod:`asteroid_hover.analysis.gains`) into a :class:`ReportData`;
:mod:`asteroid_hover.report.document` only formats it.  :func:`linear_summary` is
the JSON of ``asteroid-hover linear`` (and the report's ``linear.json``).

Examples
--------
>>> from asteroid_hover.core.setup import Setup
>>> from asteroid_hover.io import PAPER_CONFIG
>>> is_paper_case(Setup.load(PAPER_CONFIG).config)
(True, True)
"""

from __future__ import annotations

import datetime as _dt
import math
from dataclasses import dataclass
from typing import Any, Iterable, Sequence

import numpy as np

from ..analysis.energy_casimir import factor_supports
from ..analysis.gains import (DampingRecommendation, GainThreshold, common_scale, min_gains,
                              recommend_damping_gains, spectral_verdicts)
from ..analysis.export import input_margins
from ..analysis.forced import forced_loop_analysis
from ..core.environment.ephemeris import AU
from ..core.environment.plant import ForcedModel
from ..analysis.linear import (ALL_CASES, CASES, STATE_SCALE, CaseResult, dissipation_fd_study, LinearAnalysis,
                               linearize_closed_loop)
from ..analysis.sampled import DEFAULT_HORIZON, SampledRow, scheme_rates
from ..analysis.spectra import IMAG_AXIS_RTOL
from ..core.params import PAPER_GAINS, Asteroid, Config, Shaping, Spacecraft
from ..core.equilibrium import inside_body_message
from ..core.setup import Setup
from ..io import jsonable

__all__ = ["DEFAULT_STEPS", "ReportData", "is_paper_case", "linear_summary", "report_data"]

#: Communication steps [s] of the sampled-data table and JSON.
DEFAULT_STEPS = (0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0)


def is_paper_case(config: Config) -> tuple[bool, bool]:
    """(plant is the paper's eqs 62-65 on the u axis in eq 7's field, shaping gains are eq 66).

    The paper's plant is the parameter defaults (:class:`~.params.Asteroid`,
    :class:`~.params.Spacecraft`); its gains are :data:`~.params.PAPER_GAINS`.
    """
    a, s = config.asteroid, config.spacecraft
    a0, s0 = Asteroid(), Spacecraft()
    close = lambda x, y: math.isclose(x, y, rel_tol=1e-9, abs_tol=0.0)  # noqa: E731
    plant = (all(close(getattr(a, k), getattr(a0, k)) for k in ("mu", "c20", "c22", "radius", "omega"))
             and close(s.mass, s0.mass)
             and all(close(x, y) for x, y in zip(s.inertia, s0.inertia))
             and config.equilibrium.axis == "u" and not config.gravity.truth)   # eq 7's field, not a truth one
    expected = Shaping.from_etas(**{f"eta{k}": v for k, v in PAPER_GAINS.items()}).W
    gains = bool(np.allclose(config.shaping.W, expected, rtol=1e-9, atol=0.0))
    return bool(plant), bool(plant and gains)


def linear_summary(setup: Setup | Config, steps: Iterable[float] = DEFAULT_STEPS,
                   analysis: LinearAnalysis | None = None) -> dict[str, Any]:
    """The JSON of ``asteroid-hover linear`` (issue 6, item 6).

    Per case (``uncontrolled``, ``shaping``, ``full``, ``damping``, ``lqr``, and ``robust``,
    whose controller's eight internal states are appended: 20 and 26 eigenvalues):
    ``eigenvalues_reduced`` (12 [re, im] pairs), ``eigenvalues_full`` (18),
    ``max_real_part`` (of the reduced model: the six Casimir zeros are excluded),
    ``energy_casimir_stable``, ``linear_verdict``, ``agreement`` (the cross-check
    rules hold), ``outcome`` (in words) and ``note``; plus ``sampled_data``: rows
    with ``scheme`` (``zoh``, ``predictor-corrector``), ``step`` [s],
    ``max_growth_rate`` [1/s] (max ln|lambda|/h, the potential-shaping loop) and
    the added rates, ``pumps_energy`` and ``faithful`` (over 2e5 s).

    ``analysis``, when given, is the setup's linear analysis (it is not worked out again).
    """
    la = analysis or LinearAnalysis(setup)
    out = la.summary(steps)
    out["config"] = la.config.source
    out["max_faithful_step"] = {s: la.max_faithful_step(s) for s in ("zoh", "predictor-corrector")}
    out["faithful_horizon"] = DEFAULT_HORIZON
    out["input_margins"] = {case: input_margins(la, case) for case in CASES}
    out["inside_body"] = inside_body_message(la.config, la.equilibrium) is not None
    return jsonable(out)


@dataclass(frozen=True)
class PoleRow:
    """One pole of a case's table (complex pairs once, Im s >= 0)."""

    pole: complex
    wn: float
    zeta: float
    time_constant: float  # 1/|Re s| [s], inf on the imaginary axis


@dataclass(frozen=True)
class FDCheck:
    """Relative differences of the finite-difference linearisations from the analytic one (scaled)."""

    scaled_central: float
    max_entry: float
    plain: float


@dataclass
class ReportData:
    """Everything the report shows, computed (see :func:`report_data`)."""

    analysis: LinearAnalysis
    steps: tuple[float, ...]
    generated: str
    paper_plant: bool
    paper_gains: bool
    summary: dict[str, Any]
    cases: dict[str, CaseResult]
    factor_supports: dict[str, Any]
    poles: dict[str, list[PoleRow]]
    fd_checks: dict[str, FDCheck]
    dissipation_fd: list[dict[str, float]]
    fastest_frequency: float
    sampled_shaping: list[SampledRow]
    sampled_damping: list[SampledRow]
    sampled_curves: dict[str, np.ndarray]
    thresholds: list[GainThreshold]
    threshold_verdicts: list[tuple[str, str]]
    common_scale: float
    damping: DampingRecommendation | None
    #: max distance of a full-law pole from the nearest shaping pole, over the spectral radius
    #: (the paper's dissipation has no first-order term: round-off).
    full_vs_shaping: float = math.nan
    #: Slope of log |FD Jacobian of the dissipation term| against log(step) over the two largest
    #: steps (1: O(step), a derivative 0 at z_e).
    dissipation_fd_order: float = math.nan
    #: docs/ of the sources relative to the report's folder, for links (None: not there).
    docs_dir: str | None = None
    truth: dict[str, Any] | None = None

    @property
    def setup(self) -> Setup:
        return self.analysis.setup

    @property
    def shaping_configured(self) -> bool:
        """The config sets shaping gains (else the shaping case is the uncontrolled loop)."""
        return not self.config.shaping.is_zero

    @property
    def violated_factors(self) -> tuple[str, ...]:
        """The factors of eq 26 (A, B, C, D) whose sign conditions fail without control."""
        return tuple(sorted({name[0] for name in self.analysis.ec_uncontrolled.violated}))

    @property
    def config(self) -> Config:
        return self.analysis.config


def _pole_rows(case: CaseResult) -> list[PoleRow]:
    wn, zeta, poles = case.damp()
    rows = []
    for i in np.argsort(wn):
        p = poles[i]
        if p.imag < -1e-300 and np.any(np.isclose(poles, np.conj(p), rtol=1e-9, atol=1e-300)):
            continue  # the conjugate is listed
        tau = 1.0 / abs(p.real) if abs(p.real) > IMAG_AXIS_RTOL * np.max(wn) else float("inf")
        rows.append(PoleRow(p, float(wn[i]), float(zeta[i]), tau))
    return rows


def _fd_check(la: LinearAnalysis, name: str) -> FDCheck:
    """Scaled central FD and python-control's plain call against the analytic Jacobian."""
    S = STATE_SCALE
    an = la.analytic_closed_loop(name).A
    fd = la.fd_closed_loop(name).A
    plain = linearize_closed_loop(la.model, la.controller(name).control, la.z_e, scale=None, central=False).A
    sc = lambda M: M * S[None, :] / S[:, None]  # noqa: E731
    nrm = np.linalg.norm(sc(an))
    big = np.abs(an) > 1e-12 * np.max(np.abs(an))
    entry = float(np.max(np.abs(fd - an)[big] / np.abs(an[big])))
    return FDCheck(float(np.linalg.norm(sc(fd - an)) / nrm), entry, float(np.linalg.norm(sc(plain - an)) / nrm))


def _sampled_curves(la: LinearAnalysis, hs: np.ndarray) -> dict[str, np.ndarray]:
    """Growth and added rates versus the step h, for the sampled-data figure."""
    def rates(case: str, scheme: str) -> list[dict[str, float]]:
        c = la.case(case)
        return [scheme_rates(c.A_reduced, la.Ar, la.Br, c.K_reduced, h, scheme, use_control=False) for h in hs]

    zoh, pc = rates("shaping", "zoh"), rates("shaping", "predictor-corrector")
    return {
        "h": hs,
        "shaping_zoh_growth": np.array([r["max_growth_rate"] for r in zoh]),
        "shaping_pc_growth": np.array([r["max_growth_rate"] for r in pc]),
        "shaping_pc_damping": np.array([-r["min_added_rate"] for r in pc]),
        "damping_zoh_growth": np.array([r["max_growth_rate"] for r in rates("damping", "zoh")]),
        "damping_pc_growth": np.array([r["max_growth_rate"] for r in rates("damping", "predictor-corrector")]),
    }


def _pole_distance(a: np.ndarray, b: np.ndarray) -> float:
    """max over a of the distance to the nearest eigenvalue of b, over b's spectral radius."""
    radius = float(np.max(np.abs(b))) or 1.0
    return float(max(np.min(np.abs(b - x)) for x in a) / radius)


def _fd_order(rows: list[dict[str, float]]) -> float:
    """Slope of the dissipation term's FD norm against the step over the two largest steps."""
    big = sorted(rows, key=lambda r: -r["step"])[:2]
    if len(big) < 2 or min(r["dissipation_norm"] for r in big) <= 0.0:
        return math.nan
    return float(math.log(big[0]["dissipation_norm"] / big[1]["dissipation_norm"])
                 / math.log(big[0]["step"] / big[1]["step"]))


def report_data(setup: Setup | Config, steps: Sequence[float] = DEFAULT_STEPS, recommend_damping: bool = True,
                analysis: LinearAnalysis | None = None) -> ReportData:
    """Compute every number of the report (the render step only formats them).

    Parameters
    ----------
    setup : Setup or Config
        The worked-out setup (a config is worked out here).
    steps : sequence of float
        Communication steps [s] of the sampled-data tables.
    recommend_damping : bool
        Also search recommended damping-law gains (a differential evolution, seconds).
    analysis : LinearAnalysis, optional
        The setup's linear analysis, if already built (its cached cases are reused).
    """
    la = analysis or LinearAnalysis(setup)
    steps = tuple(float(h) for h in steps)
    paper_plant, paper_gains = is_paper_case(la.config)
    cases = {n: la.case(n) for n in ALL_CASES}
    thresholds = min_gains(la.setup)
    dissipation_fd = dissipation_fd_study(la)
    return ReportData(
        analysis=la, steps=steps,
        generated=_dt.datetime.now(_dt.timezone.utc).strftime("%Y-%m-%d %H:%M UTC"),
        paper_plant=paper_plant, paper_gains=paper_gains,
        summary=linear_summary(la.setup, steps, la), cases=cases,
        factor_supports=factor_supports(la.equilibrium.axis),
        poles={n: _pole_rows(cases[n]) for n in ALL_CASES},
        fd_checks={n: _fd_check(la, n) for n in CASES},
        dissipation_fd=dissipation_fd,
        fastest_frequency=la.fastest_frequency("shaping"),
        sampled_shaping=la.sampled_rows(steps), sampled_damping=la.sampled_rows(steps, case="damping"),
        sampled_curves=_sampled_curves(la, np.geomspace(min(0.01, min(steps)), max(100.0, max(steps)), 41)),
        thresholds=thresholds,
        threshold_verdicts=[spectral_verdicts(la, t.gain, t.boundary) if np.isfinite(t.boundary) else ("-", "-")
                            for t in thresholds],
        common_scale=common_scale(la.setup),
        damping=recommend_damping_gains(la) if recommend_damping else None,
        full_vs_shaping=_pole_distance(cases["full"].eigenvalues_reduced, cases["shaping"].eigenvalues_reduced),
        dissipation_fd_order=_fd_order(dissipation_fd),
        truth=truth_environment(la.setup) if la.setup.truth is not None else None,
    )


#: The laws whose forced loop the report's truth-environment section analyses (the paper's is not periodic).
TRUTH_LAWS = ("damping", "robust")


def truth_environment(setup: Setup, laws: Sequence[str] = TRUTH_LAWS) -> dict[str, Any]:
    """The truth environment's numbers: what it holds, its forces at the commanded point at t = 0
    against the design model's gravity there, and the Floquet analysis of each law's forced loop."""
    cfg, plant, z_e = setup.config, setup.truth, setup.z_e
    gravity = float(np.linalg.norm(setup.model.gravity(z_e)[1]))
    out: dict[str, Any] = {"field": cfg.gravity.model, "design": cfg.design_config().gravity.model,
                           "srp": cfg.srp.enabled, "tide": cfg.tide.enabled, "shadow": cfg.shadow.enabled,
                           "design_gravity_N": gravity}
    if isinstance(plant, ForcedModel):
        s_A, d = plant.ephemeris.direction(0.0)
        w = plant.wrenches(0.0, z_e)
        out.update(sun_distance_au=float(d) / AU, sun_direction_asteroid=[float(x) for x in s_A],
                   srp_force_N=float(np.linalg.norm(w["srp"][3:])), srp_torque_Nm=float(np.linalg.norm(w["srp"][:3])),
                   tide_force_N=float(np.linalg.norm(w["tide"][3:])), tide_torque_Nm=float(np.linalg.norm(w["tide"][:3])))
    truth_gravity = plant.base.gravity(z_e)[1] if isinstance(plant, ForcedModel) else plant.gravity(z_e)[1]
    out["field_minus_design_N"] = float(np.linalg.norm(truth_gravity - setup.model.gravity(z_e)[1]))
    out["floquet"] = {law: forced_loop_analysis(setup, law).as_dict() for law in laws}
    return out
