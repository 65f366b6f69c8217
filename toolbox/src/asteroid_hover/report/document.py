"""The linear stability report: energy-Casimir certificate next to the closed-loop spectrum.

:func:`write_report` writes ``index.html`` (self-contained: styles inline, figures
embedded as base64 PNG, nothing else needed to view it), ``report.md`` (with its
PNG figures next to it) and ``linear.json`` (:func:`~.data.linear_summary`, the
JSON of ``asteroid-hover linear``).  How to read the report: ``docs/report.md``.

Two steps: :func:`~.data.report_data` computes every number of the report from a
setup (:mod:`asteroid_hover.report.data`), :func:`render_report` formats them into
the document model of :mod:`.markup` (one function per section; the figures are
:mod:`.figures`).  Every sentence is built from those numbers and the verdicts of
:mod:`asteroid_hover.analysis.verdicts`: a claim about the paper's case (its published
values, its gains) appears only when the config is that case.
Every number comes from the analysis, except the column "paper (published)": the values the
paper prints (eqs 26 and 49 coefficients, R_e), typed into :data:`PUBLISHED` for
display next to ours when the config is the paper's case.  They are a reference
for the reader and are never used in any computation.
"""

from __future__ import annotations

import math
import os
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from ..analysis.energy_casimir import COEFFICIENT_NAMES, REQUIRED_SIGNS
from ..analysis.linear import ALL_CASES, CASES, LinearAnalysis
from ..analysis.sampled import DEFAULT_HORIZON, FAITHFUL_TOLERANCE
from ..analysis.spectra import IMAG_AXIS_RTOL
from ..analysis.verdicts import ASYMPTOTICALLY_STABLE, EC_CERTIFIED, EC_NOT_CERTIFIED, LINEARLY_UNSTABLE
from ..core import __version__
from ..core.equilibrium import inside_body_message
from ..core.params import Config
from ..core.setup import Setup
from ..io import atomic_write_bytes, write_json
from .data import DEFAULT_STEPS, ReportData, is_paper_case, linear_summary, report_data
from .figures import pole_map, sampled_figure
from .markup import Doc, Grid, Image, Table

__all__ = ["PUBLISHED", "DEFAULT_STEPS", "is_paper_case", "linear_summary", "build_report", "write_report"]

#: REFERENCE ONLY, for display next to our values: the numbers the paper prints
#: (Wang & Xu; coefficients after eq 66 and R_e after eq 65).  Never used in a computation.
PUBLISHED: dict[str, Any] = {
    "R_e": 1156.5,
    "uncontrolled": {
        "A1": 9.1519e15, "A0": -3.1195e12, "B2": -2.9173e30, "B1": 1.8177e27, "B0": 9.9405e18,
        "C2": -1.1244e33, "C1": 4.504e27, "C0": 4.4876e19, "D2": -3.5369e11, "D1": 2.8316e6,
        "D0": -0.0063,
    },
    "shaping": {  # eq 66 gains
        "A1": -9.4299e16, "A0": 1.7571e13, "B2": -2.9173e30, "B1": 2.1094e27, "B0": -5.8336e22,
        "C2": -1.1244e33, "C1": 1.1694e29, "C0": -4.4970e23, "D2": -3.5369e11, "D1": 2.8316e6,
        "D0": -0.0064,
    },
    "violated_uncontrolled": ("A1", "A0", "B0", "C0"),
}


#: The sources' docs/ (a checkout or an editable install; an installed wheel has none).
_DOCS = Path(__file__).resolve().parents[4] / "docs"

_CASE_TITLES = {
    "uncontrolled": "uncontrolled",
    "shaping": "potential shaping (eqs 41-42)",
    "full": "full law: shaping + paper's dissipation (eqs 68-72)",
    "damping": "shaping + damping law",
    "lqr": "LQR baseline (reduced model)",
    "robust": "robust law: damping on estimated rates, omega_T and disturbance observers (20 states)",
}


# ------------------------------------------------------------------------------ formatting
def _e(x: float, d: int = 4) -> str:
    """Scientific notation, parseable (1.2345e-04); 'inf', 'nan' as such."""
    if x is None:
        return "-"
    x = float(x)
    if not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    return f"{x:.{d}e}"


def _g(x: float, d: int = 5) -> str:
    x = float(x)
    if not math.isfinite(x):
        return "inf" if x > 0 else ("-inf" if x < 0 else "nan")
    return f"{x:.{d}g}"


# ------------------------------------------------------------------------------- report
# One function per section: each formats numbers of the ReportData, none computes.

def _verdict_class(verdict: str) -> str:
    """The cell class of a combined verdict (any "undecided ..." is a warning)."""
    if verdict == "unstable":
        return "bad"
    return "warn" if verdict.startswith("undecided") else "ok"


def _shaping_words(d: ReportData) -> str:
    """What the shaping case is for this config, in words."""
    if not d.shaping_configured:
        return "no gains: [shaping] sets none, so the shaping case is the uncontrolled loop"
    return "the paper's eq 66 gains" if d.paper_gains else "the configured gains"


def _section_verdicts(doc: Doc, d: ReportData) -> None:
    s = doc.section("Cross-check verdicts", "verdicts")
    rows, cls = [], []
    for n in ALL_CASES:
        c = d.cases[n]
        ec_txt = c.certificate
        ec_cls = {EC_CERTIFIED: "ok", EC_NOT_CERTIFIED: "bad"}.get(ec_txt, "warn")
        verdict, reason = c.verdict
        rows.append([n, _CASE_TITLES[n], _e(c.max_real_part), c.linear_verdict, ec_txt, verdict, reason,
                     "yes" if c.agreement else "NO"])
        agree_cls = "ok" if c.agreement and not c.outcome.startswith("consistent") else (
            "warn" if c.agreement else "bad")
        lin_cls = {LINEARLY_UNSTABLE: "bad", ASYMPTOTICALLY_STABLE: "ok"}.get(c.linear_verdict, "warn")
        cls.append(["", "", "num", lin_cls, ec_cls, _verdict_class(verdict), "", agree_cls])
    s.blocks.append(Table(["case", "closed loop", "max Re s [1/s]", "spectrum", "energy-Casimir",
                           "verdict", "why", "tests agree"], rows, "Verdict per case (reduced 12-state model; the "
                          "six Casimir zeros of the 18-state model are excluded).", "verdicts", cls))
    if not d.shaping_configured:
        s.blocks.append("> [shaping] sets no gain: the shaping and full cases have no potential shaping, and "
                        "the damping and robust laws damp the uncontrolled equilibrium.")
    s.blocks.append("- energy-Casimir certified (a sufficient condition: the projected Hessian is definite) "
                    "=> all eigenvalues on the imaginary axis (Hamiltonian loop: uncontrolled or potential "
                    "shaping) or in the closed left half plane (with dissipation). Not certified means the "
                    "sufficient test failed, not that the loop is unstable.\n"
                    "- an eigenvalue with Re s > 0 => linearly unstable, and the projected Hessian cannot be "
                    "definite.\n"
                    "- spectrally stable (marginal) without a certificate is a real outcome (gyroscopic "
                    "stabilisation) and is undecided nonlinearly; an asymptotically stable spectrum decides "
                    "on its own (LQR, a law not of potential-shaping form, has no energy-Casimir test).\n"
                    f"- |Re s| <= {IMAG_AXIS_RTOL:g} x spectral radius counts as on the imaginary axis.")
    full, shaping = d.cases["full"], d.cases["shaping"]
    same = (f"their poles agree to {_e(d.full_vs_shaping, 1)} of the spectral radius, and both are "
            f"{shaping.linear_verdict}" if full.linear_verdict == shaping.linear_verdict else
            f"yet here the full law is {full.linear_verdict} and shaping {shaping.linear_verdict}")
    text = ("> The paper's dissipation law (eqs 68-69) is eta13 (F_C - F_C(z_e)) times a unit vector: "
            "quadratic in the deviation, it has no first-order term, so the full law linearises exactly like "
            f"potential shaping alone ({same}).")
    if shaping.linear_verdict != LINEARLY_UNSTABLE:
        text += (" Whether the full law converges is a nonlinear effect the linearisation cannot show; "
                 "§{checks} shows the finite difference of the dissipation term tending to 0.")
    s.blocks.append(text)


def _section_parameters(doc: Doc, d: ReportData) -> None:
    s = doc.section("Parameters", "parameters")
    config = d.config
    a, sc, diss = config.asteroid, config.spacecraft, config.dissipation
    prow = [["asteroid", "mu", _g(a.mu), "m^3/s^2"], ["asteroid", "C20, C22", f"{_g(a.c20)}, {_g(a.c22)}", "-"],
            ["asteroid", "a_e", _g(a.radius), "m"], ["asteroid", "tau0, tau2", f"{_g(a.tau0)}, {_g(a.tau2)}", "m^2"],
            ["asteroid", "omega_T", _g(a.omega), "rad/s"], ["spacecraft", "m", _g(sc.mass), "kg"],
            ["spacecraft", "Ixx, Iyy, Izz", ", ".join(_g(i) for i in sc.inertia), "kg m^2"],
            ["equilibrium", "axis, root", f"{config.equilibrium.axis}, {config.equilibrium.root}", "-"]]
    eq = d.analysis.equilibrium
    if eq.reference is not None:  # a truth field (docs/gravity.md): z_e continued from degree 2
        g = config.gravity
        prow += [["gravity", "field", f"{g.model}, inertia term {g.inertia}", "-"],
                 ["gravity", "R_e in degree 2, shift of z_e", f"{_g(eq.reference.R_e)}, {_g(eq.shift)}", "m"]]
    W = config.shaping.W
    diag = [(k + 1, W[k, k]) for k in range(12) if W[k, k] != 0.0]
    prow.append(["shaping", "diagonal gains", ", ".join(f"eta{k}={_g(v)}" for k, v in diag) or "none",
                 "N m (eta1-9), N/m (eta10-12)"])
    if np.any(W - np.diag(np.diag(W))):
        prow.append(["shaping", "off-diagonal W", "present (general eq 39)", "-"])
    prow += [["dissipation", "law (config)", diss.law, "-"],
             ["dissipation", "eta13(t)", f"{_g(diss.eta13_base)} x {_g(diss.eta13_growth)}^(t/{_g(diss.eta13_time)})",
              "N m/J (torque), 1/m (force)"],
             ["dissipation", "epsilon", _g(diss.epsilon), "x omega_T, x omega_T R_e"],
             ["dissipation", "D_w (damping law)", ", ".join(_g(x) for x in diss.damping_w), "N m s"],
             ["dissipation", "D_v (damping law)", ", ".join(_g(x) for x in diss.damping_v), "N s/m"]]
    damping = d.analysis.damping
    if damping is not None:
        prow.append(["dissipation", "D_w, D_v used here", f"{damping[0]}, {damping[1]}", "override"])
    s.blocks.append(Table(["section", "parameter", "value", "unit"], prow, table_id="parameters"))


def _section_equilibrium(doc: Doc, d: ReportData) -> None:
    s = doc.section("Relative equilibrium", "equilibrium")
    eq = d.analysis.equilibrium
    inside = inside_body_message(d.analysis.config, eq)
    if inside:
        s.blocks.append(f"> **WARNING**: {inside}.")
    z = eq.z_e
    erow = [["R_e [m]", _g(eq.R_e, 8)],
            ["roots of the radial balance [m]", ", ".join(_g(r, 7) for r in eq.roots)],
            ["Pi_e [N m s]", ", ".join(_g(x) for x in z[0:3])],
            ["alpha_e, beta_e, gamma_e", "; ".join(", ".join(_g(x) for x in z[3 * k + 3:3 * k + 6]) for k in range(3))],
            ["R_e vector [m]", ", ".join(_g(x, 8) for x in z[12:15])],
            ["P_e [kg m/s]", ", ".join(_g(x) for x in z[15:18])],
            ["multipliers mu_1..mu_6 (eq 17)", ", ".join(_g(x) for x in eq.multipliers)],
            ["relative residual of grad F(z_e)", _e(eq.gradient_residual, 2)]]
    headers = ["quantity", "ours"]
    if d.paper_plant:  # the paper prints R_e only
        headers.append("paper (published)")
        erow = [row + [_g(PUBLISHED["R_e"]) if i == 0 else "-"] for i, row in enumerate(erow)]
    s.blocks.append(Table(headers, erow, table_id="equilibrium"))


def _coefficient_rows(d: ReportData) -> tuple[list[list[str]], list[list[str]]]:
    """Rows of the coefficient table: ours, the published value (paper's case only), met or violated."""
    unc, shp = d.analysis.ec_uncontrolled, d.analysis.ec_shaping
    crow, ccls = [], []
    for n in COEFFICIENT_NAMES:
        r = [n, "< 0" if REQUIRED_SIGNS[n] < 0 else "> 0"]
        cl = ["", ""]
        for res, key, show in ((unc, "uncontrolled", d.paper_plant), (shp, "shaping", d.paper_gains)):
            if res.coefficients is None:
                r += ["n/a", "-", "-"]
                cl += ["", "", ""]
                continue
            v = res.coefficients[n]
            met = v * REQUIRED_SIGNS[n] > 0
            r += [_g(v), _g(PUBLISHED[key][n]) if show else "-", "met" if met else "violated"]
            cl += ["num", "num" if show else "", "ok" if met else "bad"]
        crow.append(r)
        ccls.append(cl)
    return crow, ccls


def _section_coefficients(doc: Doc, d: ReportData) -> None:
    s = doc.section("Energy-Casimir coefficients and sign conditions", "coefficients")
    unc, shp = d.analysis.ec_uncontrolled, d.analysis.ec_shaping
    s.blocks.append("Coefficients of the characteristic polynomial of the projected Hessian, eq 26 "
                    "(uncontrolled) and eq 49 (with potential shaping), computed from the model in the "
                    "paper's normalisation; eq 27 / 61 requires the signs listed. "
                    + ("The paper's printed values are shown for comparison only (reference table, not "
                       "used in any computation)." if d.paper_plant else "The config is not the paper's "
                       "case, so no published values are shown."))
    crow, ccls = _coefficient_rows(d)
    headers = ["coefficient", "required", "uncontrolled (ours)", "uncontrolled (paper, published)", "eq 27",
               "shaping (ours)", "shaping (paper, published)", "eq 61"]
    if not d.paper_plant:  # no published column of "-" for another asteroid
        keep = [0, 1, 2, 4, 5, 7]
        headers = [headers[i] for i in keep]
        crow = [[row[i] for i in keep] for row in crow]
        ccls = [[row[i] for i in keep] for row in ccls]
    s.blocks.append(Table(headers, crow, "Coefficients A1 ... D0 (eqs 26, 49) and the sign conditions (eqs 27, 61).",
                          "coefficients", ccls))
    s.blocks.append(f"Violated without control: {', '.join(unc.violated) or 'none'}"
                    + (f" (paper: {', '.join(PUBLISHED['violated_uncontrolled'])})" if d.paper_plant else "")
                    + (f". Violated with shaping: {', '.join(shp.violated) or 'none'}. Uncontrolled: "
                       f"{unc.status}; with shaping: {shp.status}." if d.shaping_configured else
                       f". Uncontrolled: {unc.status}. [shaping] sets no gain, so the shaping "
                       "columns repeat the uncontrolled ones."))
    if d.paper_plant:
        s.blocks.append("> Small differences from the published values come from the paper's rounding "
                        "(R_e = 1156.5 m printed; we solve eq 16 to round-off) and from tiny coefficients "
                        "such as D0 that the paper gives to one or two digits.")
    hrow = []
    for k in ("I", "A", "B", "C", "D"):
        u = unc.block_eigenvalues.get(k)
        v = shp.block_eigenvalues.get(k)
        hrow.append([k, ", ".join(d.factor_supports[k]), ", ".join(_e(x, 4) for x in u) if u is not None else "-",
                     ", ".join(_e(x, 4) for x in v) if v is not None else "-"])
    s.blocks.append(Table(["factor", "tangent coordinates", "uncontrolled eigenvalues", "shaping eigenvalues"],
                          hrow, "Projected-Hessian eigenvalues on the tangent space, by factor of eq 26/49 "
                          "(z_e is a constrained minimum, hence Lyapunov stable, when all 12 are > 0). The other "
                          "six eigenvalues of P Hess P are the Casimir zeros.", "hessian"))


def _section_poles(doc: Doc, d: ReportData) -> None:
    s = doc.section("Closed-loop poles, damping ratios and natural frequencies", "poles")
    s.blocks.append("The reduced model uses tangent coordinates xi = [dPi, theta, dR, dP] with d b = b_e x "
                    "theta (theta: small rotation of the body relative to the asteroid frame, body axes). "
                    "Natural frequency wn = |s| and damping ratio zeta = -Re s / |s| from `control.damp` "
                    "(negative for a pole with Re s > 0); complex pairs are listed once (Im s >= 0). The robust "
                    "case appends its controller's eight internal states (omega_T observer, disturbance "
                    "observers) to xi: 20 states, whose spectrum separates into the damping law's (robust "
                    f"gains) and the observers' ({_doc_link(d, 'control_laws.md')}, section 6).")
    s.blocks.append(Image("pole_map.png", pole_map(d), "Pole maps per case (symlog axes, linear within "
                          "1e-5); the shaded half plane is Re s > 0."))
    grid = Grid([])
    s.blocks.append(grid)
    for n in ALL_CASES:
        prow = [[_e(r.pole.real), _e(abs(r.pole.imag)) if r.pole.imag else _e(0.0), _e(r.wn), _g(r.zeta, 4),
                 _e(r.time_constant, 3)] for r in d.poles[n]]
        grid.blocks.append(Table(["Re s [1/s]", "Im s [rad/s] (+-)", "wn [rad/s]", "zeta", "1/|Re s| [s]"],
                                 prow, f"{n}: {_CASE_TITLES[n]} — {d.cases[n].linear_verdict}", f"poles-{n}",
                                 [["num"] * 5 for _ in prow]))


def _section_checks(doc: Doc, d: ReportData) -> None:
    s = doc.section("Linearisation checks", "checks")
    s.blocks.append("Analytic path: `Model.jacobian` plus the controller Jacobian, wrapped with `control.ss`. "
                    "Finite-difference path: plant and controller as `NonlinearIOSystem`s joined by "
                    "`control.interconnect`, linearised by `control.linearize` on scaled states x = z / s "
                    "(s = 1e2 for Pi, 1 for the direction cosines, 1e3 for R and P) with the forward and "
                    "backward differences averaged. For comparison, python-control's plain call (unscaled, "
                    "one-sided, step 1e-6).")
    krow = []
    for n in CASES:
        fd, c = d.fd_checks[n], d.cases[n]
        radius = np.max(np.abs(c.eigenvalues_full))
        krow.append([n, _e(fd.scaled_central, 2), _e(fd.max_entry, 2), _e(fd.plain, 2), _e(c.reduced_mismatch, 2),
                     _e(np.max(np.abs(c.casimir_eigenvalues)) / radius, 2)])
    s.blocks.append(Table(["case", "scaled central FD vs analytic", "max entry (rel.)",
                           "plain linearize vs analytic", "reduced vs full eigenvalues",
                           "max |Casimir eigenvalue| / radius"], krow,
                          "Relative differences (Frobenius norm of the scaled matrices). For `full` the FD "
                          "includes the dissipation term's contribution, which shrinks with the FD step (below).",
                          "checks"))
    s.blocks.append(f"Invariance of the tangent space: |A V - V A_r| / |A V| = {_e(d.analysis.invariance_residual, 2)}.")
    frow = [[_e(r["step"], 0), _e(r["dissipation_norm"], 3),
             _e(r["dissipation_norm"] / r["shaping_norm"], 3) if r["shaping_norm"] > 0 else "-"]
            for r in d.dissipation_fd]
    p = d.dissipation_fd_order
    if math.isfinite(p) and p > 0.5:
        trend = (f"it shrinks like step^{_g(p, 3)} between the two largest steps, i.e. its derivative at z_e is 0 "
                 "and the full law linearises as potential shaping")
    else:
        trend = f"between the two largest steps it scales like step^{_g(p, 3)}: it does not vanish with the step"
    s.blocks.append(Table(["relative FD step", "|d[T_C2, F_C2]/dx| (scaled)", "ratio to shaping Jacobian"],
                          frow, f"Central difference of the paper's dissipation term at z_e: {trend}"
                          + ("" if d.shaping_configured else " (no shaping gains: no ratio)") + ".",
                          "dissipation-fd"))


def _section_sampled(doc: Doc, d: ReportData) -> None:
    s = doc.section("Sampled-data stability (co-simulation coupling)", "sampled")
    w = d.fastest_frequency
    shaping = d.cases["shaping"]
    s.blocks.append("The controller is sampled every communication step h. Zero-order hold (what "
                    "Gauss-Seidel and Jacobi masters do with a memoryless controller): u_k = K xi_k held over "
                    "the step, discretised with `control.sample_system`. Predictor-corrector: predict with "
                    "u_k, evaluate the controller on the predicted state, redo the step with the average. "
                    "Both use the plant's matrix exponential on the reduced model. Growth rate = "
                    "max ln|lambda| / h; added rate = ln|lambda| / h - Re s per mode (> 0 pumps energy, "
                    "< 0 numerical damping).")
    s.blocks.append(f"Potential-shaping loop ({_shaping_words(d)}; the full law has the same linearisation, "
                    f"{shaping.linear_verdict}): fastest mode omega = {_g(w, 4)} rad/s, so for poles on the "
                    f"imaginary axis ZOH adds about omega^2 h / 4 = {_e(w * w / 4, 3)} x h 1/s.")
    trow, tcls = [], []
    for r in d.sampled_shaping:
        ef = 1.0 / r.max_growth_rate if r.pumps_energy else float("inf")
        trow.append([r.scheme, _g(r.step), _e(r.max_growth_rate, 4), _e(ef, 3), _e(r.fastest_mode_added_rate, 3),
                     _e(r.min_added_rate, 3), "yes" if r.pumps_energy else "no", "yes" if r.faithful else "no"])
        tcls.append(["", "num", "num", "num", "num", "num", "bad" if r.pumps_energy else "ok",
                     "ok" if r.faithful else "warn"])
    s.blocks.append(Table(["scheme", "h [s]", "max growth rate [1/s]", "e-folding [s]",
                           "added rate, fastest mode [1/s]", "min added rate [1/s]", "pumps energy",
                           f"faithful over {DEFAULT_HORIZON:.0e} s"], trow,
                          f"Potential shaping ({_shaping_words(d)}) sampled per coupling scheme.", "sampled", tcls))
    mf = d.summary["max_faithful_step"]
    s.blocks.append(f"Largest faithful step over {DEFAULT_HORIZON:.0e} s (the sampling changes no mode's "
                    f"amplitude by more than {FAITHFUL_TOLERANCE:.0%} anywhere on the horizon; phase not "
                    f"judged): zoh {_e(mf['zoh'], 3)} s, predictor-corrector {_e(mf['predictor-corrector'], 3)} s.")
    drow, dcls = [], []
    for r in d.sampled_damping:
        drow.append([r.scheme, _g(r.step), _e(r.max_growth_rate, 4), _e(r.max_added_rate, 3),
                     "yes" if r.pumps_energy else "no", "yes" if r.faithful else "no"])
        dcls.append(["", "num", "num", "num", "bad" if r.pumps_energy else "ok", "ok" if r.faithful else "warn"])
    damping = d.cases["damping"]
    s.blocks.append(Table(["scheme", "h [s]", "max growth rate [1/s]", "max added rate [1/s]", "pumps energy",
                           "faithful"], drow, f"Damping law (D_w, D_v as configured; in continuous time max Re s "
                          f"= {_e(damping.max_real_part, 3)} 1/s, {damping.linear_verdict}).", "sampled-damping",
                          dcls))
    marginal = shaping.linear_verdict != LINEARLY_UNSTABLE
    s.blocks.append(Image("sampled_data.png", sampled_figure(d.sampled_curves, w, damping.max_real_part,
                                                              _shaping_words(d)),
                          "Left: rate added by sampling the potential-shaping loop"
                          + (", ZOH (about omega^2 h / 4) and predictor-corrector (neutral to round-off; its "
                             "numerical damping of the fastest mode grows like h^3)" if marginal else
                             f" (the loop is {shaping.linear_verdict}: the rates include its own growth)")
                          + "; the dash-dotted line is the faithfulness threshold. Right: the damping law's "
                            "slowest sampled mode."))


def _section_gains(doc: Doc, d: ReportData) -> None:
    s = doc.section("Minimum shaping gains (energy-Casimir)", "gains")
    configured = {t.gain: d.config.shaping.eta(int(t.gain[3:])) != 0.0 for t in d.thresholds}
    grow, gcls = [], []
    for t, (above, below) in zip(d.thresholds, d.threshold_verdicts):
        ref = _g(t.reference) + ("" if configured[t.gain] else " (eq 66)")
        grow.append([t.gain, ref, t.factors, _e(t.alone, 4), _g(t.alone_ratio, 4), _e(t.boundary, 4),
                     _g(t.boundary_ratio, 4), f"{above} / {below}"])
        sharp = above != LINEARLY_UNSTABLE and below == LINEARLY_UNSTABLE
        gcls.append(["", "num", "", "num", "num", "num", "num", "ok" if sharp else "warn"])
    unset = [g for g, c in configured.items() if not c]
    if not unset:
        reference = "the configured values"
    elif len(unset) == len(configured):
        reference = "the paper's eq 66 values (the config sets none of these gains)"
    else:
        reference = (f"the configured values, and the paper's eq 66 values for {', '.join(unset)}, which the "
                     "config does not set")
    violated = d.violated_factors
    if violated:
        covering = [t.gain for t in d.thresholds if set(violated) <= set(t.factors)]
        factors = " and ".join([", ".join(violated[:-1]), violated[-1]] if len(violated) > 1 else violated)
        alone = (f"the uncontrolled case violates conditions in factor{'s' if len(violated) > 1 else ''} {factors}"
                 + (f", all of which {', '.join(covering)} enter{'s' if len(covering) == 1 else ''}" if covering
                    else ", and no single gain enters all of them: no gain stabilises alone"))
    else:
        alone = "the uncontrolled case already meets every condition (certified without shaping)"
    s.blocks.append("Along each gain the projected Hessian grows monotonically, so each sign condition has one "
                    "threshold (bisection with `energy_casimir.analyse`). Reference values: " + reference + ". "
                    "'Alone': all other gains zero, the smallest value meeting the conditions of the factor(s) the "
                    f"gain enters — {alone}. 'Boundary': the other gains at their reference values, the smallest "
                    "value meeting all of eq 61 (negative: the gain could even be reversed).")
    s.blocks.append(Table(["gain", "reference", "factors", "alone: min value", "alone / reference",
                           "boundary: min value", "boundary / reference",
                           "linearisation 0.1% above / below the boundary"], grow,
                          "Minimum gains along each gain direction" + ("" if not unset else
                                                                        " ((eq 66): not set by the config)") + ".",
                          "min-gains", gcls))
    s.blocks.append("The last column checks the boundary against the spectrum: where the linearised "
                    "potential-shaping loop turns unstable exactly at the energy-Casimir boundary, the "
                    "certificate is sharp along that gain (no gyroscopically stabilised window below it).")
    natural = [t.gain for t in d.thresholds if t.alone <= 0.0]
    helped = [t.gain for t in d.thresholds if t.boundary <= 0.0 < t.alone]
    if natural or helped:
        parts = []
        if helped:
            parts.append(f"{', '.join(helped)}: the other gains make {'its' if len(helped) == 1 else 'their'} "
                         "factor definite (the position gains act on the attitude through the lever arm, "
                         "T = R x W_RR dR, with |R| = R_e)")
        if natural:
            parts.append(f"{', '.join(natural)}: {'its' if len(natural) == 1 else 'their'} factor is definite "
                         "without shaping")
        s.blocks.append("With the other gains at their reference values, these gains could be zero (or of the "
                        "opposite sign) without losing the certificate — " + "; ".join(parts) + ".")
    if math.isfinite(d.common_scale):
        s.blocks.append(f"Common scale: s x (the six reference gains) is energy-Casimir certified for "
                        f"s > {_g(d.common_scale, 5)}.")
    else:
        s.blocks.append("Common scale: no multiple of the six reference gains is energy-Casimir certified.")


def _section_damping_gains(doc: Doc, d: ReportData) -> None:
    rec = d.damping
    s = doc.section("Recommended damping-law gains", "damping-gains")
    shaping = "the configured shaping" if d.shaping_configured else "no shaping ([shaping] sets no gain)"
    s.blocks.append(f"Diagonal D_w, D_v for T = -D_w w_rel, F = -D_v v_rel on top of {shaping}: the largest "
                    f"slowest decay rate sigma* first, then the largest minimum damping ratio keeping "
                    f"{rec.fraction:.0%} of sigma*, with no pole faster than the shaping loop's fastest frequency "
                    f"({_g(d.fastest_frequency, 4)} rad/s) so the co-simulation step is not shortened.")
    configured = d.cases["damping"]
    stable = configured.max_real_part < 0.0
    configured_txt = (_e(-configured.max_real_part, 4) if stable else
                      f"none: the loop is {configured.linear_verdict} (max Re s = {_e(configured.max_real_part, 3)} 1/s)")
    if rec.slowest_decay_rate > 0.0:
        s.blocks.append(Table(["quantity", "value"], [
            ["D_w [N m s]", ", ".join(_g(x, 3) for x in rec.damping_w)],
            ["D_v [N s/m]", ", ".join(_g(x, 3) for x in rec.damping_v)],
            ["slowest decay rate [1/s]", _e(rec.slowest_decay_rate, 4)],
            ["time constant [s]", _g(1.0 / rec.slowest_decay_rate, 4)],
            ["best achievable slowest decay rate sigma* [1/s]", _e(rec.best_decay_rate, 4)],
            ["minimum damping ratio", _g(rec.min_damping_ratio, 3)],
            ["fastest pole |s| [rad/s]", _e(rec.fastest_pole, 3)],
            ["configured D_w, D_v: slowest decay rate [1/s]", configured_txt],
        ], table_id="damping-gains"))
        return
    ec = d.analysis.ec_shaping
    negative = int(np.sum(np.asarray(ec.tangent_eigenvalues) <= 0.0))
    best = f"the best found leaves max Re s = {_e(-rec.best_decay_rate, 3)} 1/s"
    if stable:  # the search's bound on the fastest pole excluded them
        text = (f"> The search found no gains within its bound on the fastest pole that make this loop "
                f"asymptotically stable ({best}); the configured D_w, D_v do, with slowest decay rate "
                f"{configured_txt} 1/s.")
    else:
        text = (f"> No diagonal damping gains make this loop asymptotically stable: {best}; the configured D_w, "
                f"D_v leave it {configured.linear_verdict} (max Re s = {_e(configured.max_real_part, 3)} 1/s).")
    if not ec.stable:
        text += (f" With {shaping} the projected Hessian has {negative} non-positive tangent eigenvalue"
                 f"{'s' if negative != 1 else ''} (§{{coefficients}}): z_e is not a minimum of the modified "
                 "energy, and damping cannot make a saddle attractive (it destabilises a gyroscopically "
                 "stabilised one). Make z_e a minimum with the shaping gains first (§{gains}).")
    s.blocks.append(text)


def _section_margins(doc: Doc, d: ReportData) -> None:
    s = doc.section("Loop at the plant input: disk margins", "margins")
    s.blocks.append("The loop broken at the plant input is L(s) = -K (sI - A)^-1 B (the closed loop is "
                    "(I + L)^-1). A balanced disk margin (Seiler, Packard and Gahinet, 2020) is a range of "
                    "gain and phase that every channel may take without losing asymptotic stability: per "
                    "channel with the other five loops closed (loop at a time, the weakest channel shown), "
                    "and a lower bound for all six channels perturbed together. `asteroid-hover linear "
                    "--export DIR` gives the matrices for other tools.")
    rows, marginal, unstable = [], [], []
    for n in CASES:
        m = d.summary["input_margins"][n]
        if not m["applies"]:
            c = d.cases[n]
            if c.linear_verdict == LINEARLY_UNSTABLE:
                unstable.append(n)
                why = "unstable"
            else:
                marginal.append(f"{n} ({c.verdict[0]})")
                why = f"poles on the imaginary axis; verdict {c.verdict[0]}"
            rows.append([n, "-", "-", "-", "-", why])
            continue
        ch, w = min(m["loop_at_a_time"].items(), key=lambda kv: kv[1]["disk_margin"])
        b = m["multiloop_bound"]
        rows.append([n, ch, f"{_g(w['gain_margin'][0], 3)} to {_g(w['gain_margin'][1], 3)}",
                     f"+-{_g(w['phase_margin_deg'], 3)}", f"{_g(b['gain_margin'][0], 3)} to "
                     f"{_g(b['gain_margin'][1], 3)}, +-{_g(b['phase_margin_deg'], 3)} deg", ""])
    s.blocks.append(Table(["case", "weakest channel", "its gain range", "its phase [deg]",
                           "all six at once: gain, phase", "why none"], rows,
                          "Balanced disk margins at the plant input (loop at a time and the multiloop bound).",
                          "margins"))
    notes = []
    if marginal:
        notes.append(f"{', '.join(marginal)} keep poles on the imaginary axis: the sensitivity is unbounded there "
                     "and no margin exists; their verdict (§{verdicts}) is what applies")
    if unstable:
        notes.append(f"{', '.join(unstable)} {'is' if len(unstable) == 1 else 'are'} linearly unstable")
    if notes:
        s.blocks.append("> Margins measure the distance to the loss of asymptotic stability. "
                        + "; ".join(notes) + ".")


def _section_truth(doc: Doc, d: ReportData) -> None:
    s = doc.section("Truth environment", "truth")
    t = d.truth
    s.blocks.append(f"The plant flies in the truth environment; the controller is designed on the {t['design']} model, "
                    "whose z_e above is the commanded point. SRP is the non-conservative (time-dependent) term; "
                    f"the tide enters the Hamiltonian through its potential ({_doc_link(d, 'environment.md')}).")
    rows = [["gravity field (truth / design)", f"{t['field']} / {t['design']}"],
            ["SRP, tide, shadow", ", ".join("on" if t[k] else "off" for k in ("srp", "tide", "shadow"))],
            ["|gravity force| of the design model at z_e [N]", _g(t["design_gravity_N"])],
            ["|truth field - design field| at z_e [N]", _g(t["field_minus_design_N"])]]
    if "sun_distance_au" in t:
        rows += [["Sun distance at t = 0 [AU]", _g(t["sun_distance_au"])],
                 ["|SRP force|, |SRP torque| at z_e, t = 0 [N, N m]", f"{_g(t['srp_force_N'])}, {_g(t['srp_torque_Nm'])}"],
                 ["|tidal force|, |gravity-gradient torque| at z_e, t = 0 [N, N m]",
                  f"{_g(t['tide_force_N'])}, {_g(t['tide_torque_Nm'])}"]]
    s.blocks.append(Table(["quantity", "value"], rows, table_id="truth"))
    frows = [[law, _g(f["spectral_radius"]), _e(f["slowest_rate_per_s"], 3), "yes" if f["stable"] else "NO",
              _g(f["mean_offset_m"]), _g(f["amplitude_m"]), _g(f["attitude_amplitude_deg"])]
             for law, f in t["floquet"].items()]
    s.blocks.append(Table(["law", "max |Floquet multiplier|", "slowest rate [1/s]", "stable",
                            "mean point - commanded [m]", "orbit amplitude [m]", "worst attitude error [deg]"],
                           frows, caption=f"The forced loop's periodic orbit: {next(iter(t['floquet'].values()))['method']} "
                                          f"(period {_g(next(iter(t['floquet'].values()))['period_s'])} s).",
                           table_id="floquet"))


def _doc_link(d: ReportData, page: str) -> str:
    """A guide of docs/: a link relative to the report when the sources' docs/ is there, else its name."""
    if d.docs_dir is not None:
        return f"[docs/{page}]({d.docs_dir}/{page})"
    return f"docs/{page} of the asteroid-hover sources"


def render_report(d: ReportData) -> Doc:
    """The report document of computed :class:`~.data.ReportData` (formatting only)."""
    doc = Doc("Linear stability report: orbit-attitude hovering at a relative equilibrium")
    doc.lead.append(f"Config `{d.config.source}` · asteroid-hover {__version__} · generated {d.generated}.")
    doc.lead.append("Energy-Casimir certificate (projected Hessian, eqs 18-27 and 43-61) cross-checked "
                    "with the eigenvalues of the closed loop linearised at z_e (python-control), and the "
                    f"effect of sampling the controller in co-simulation. How to read it: {_doc_link(d, 'report.md')}.")
    for section in (_section_verdicts, _section_parameters, _section_equilibrium, _section_coefficients,
                    _section_poles, _section_checks, _section_sampled, _section_gains):
        section(doc, d)
    if d.damping is not None:
        _section_damping_gains(doc, d)
    _section_margins(doc, d)
    if d.truth is not None:
        _section_truth(doc, d)
    return doc


def build_report(setup: Setup | Config, steps: Sequence[float] = DEFAULT_STEPS, recommend_damping: bool = True,
                 analysis: LinearAnalysis | None = None, out_dir: str | Path | None = None) -> tuple[Doc, ReportData]:
    """The report document and the data it shows: :func:`~.data.report_data`, then :func:`render_report`
    (``out_dir``: where it will be written, for the links to docs/)."""
    data = report_data(setup, steps, recommend_damping, analysis)
    data.docs_dir = _docs_href(out_dir)
    return render_report(data), data


def _docs_href(out_dir: str | Path | None) -> str | None:
    """docs/ of the sources relative to ``out_dir`` (None: no such folder, e.g. an installed wheel)."""
    if out_dir is None or not (_DOCS / "report.md").is_file():
        return None
    return Path(os.path.relpath(_DOCS, Path(out_dir).resolve())).as_posix()


def write_report(setup: Setup | Config, out_dir: str | Path = "build/report", *,
                 steps: Sequence[float] = DEFAULT_STEPS, recommend_damping: bool = True,
                 analysis: LinearAnalysis | None = None) -> dict[str, Path]:
    """Write ``index.html`` (self-contained), ``report.md`` + PNGs and ``linear.json`` into ``out_dir``.

    ``setup`` is the worked-out setup (a config is worked out here); ``analysis``, when
    given, its linear analysis (reused, not built again).

    Returns the paths: ``html``, ``markdown``, ``json`` and one per figure (``pole_map``,
    ``sampled_data``).
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    doc, data = build_report(setup, steps, recommend_damping, analysis, out_dir=out)
    paths: dict[str, Path] = {}
    for fig in doc.figures():
        p = out / fig.name
        atomic_write_bytes(p, fig.png)
        paths[fig.name.rsplit(".", 1)[0]] = p
    paths["html"] = out / "index.html"
    atomic_write_bytes(paths["html"], doc.html().encode("utf-8"))
    paths["markdown"] = out / "report.md"
    atomic_write_bytes(paths["markdown"], doc.markdown().encode("utf-8"))
    paths["json"] = out / "linear.json"
    write_json(paths["json"], data.summary)
    return paths


