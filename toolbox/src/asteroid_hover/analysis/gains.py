"""Gain studies on the linear model: minimum shaping gains and damping-law gains.

*Minimum shaping gains* (eqs 50-61).  Along each of the paper's gain directions
eta2, eta3, eta6, eta10, eta11, eta12 the projected Hessian grows monotonically
(adding k e_i e_i' to W adds a positive semidefinite term, so no eigenvalue of the
projected Hessian decreases: Weyl), hence each sign condition of eq 61 has one
threshold and bisection finds it.  Three searches, all with
:func:`asteroid_hover.analysis.energy_casimir.analyse` and its sign conditions:

* **alone**: the gain alone (all others 0): the smallest value at which the sign
  conditions of the factor(s) it enters (A, B, C or D of eq 49) hold.  No single
  gain makes the equilibrium energy-Casimir stable on its own, because the
  uncontrolled case violates conditions in three factors (A, B, C).
* **boundary**: the others at the config's (eq 66) values: the smallest value of
  this gain for which all of eq 61 holds.  It can be negative (eta6: the D factor
  is already definite without shaping) or zero.
* **common scale**: the smallest s such that s times all the config's gains is
  energy-Casimir stable.

*Damping-law gains.*  :func:`recommend_damping_gains` picks diagonal D_w, D_v for
T = -D_w w_rel, F = -D_v v_rel on top of the config's shaping: first the largest
achievable slowest decay rate sigma* = min_i(-Re s_i) (differential evolution in
log gains), then, among gains that keep at least ``fraction`` sigma*, the one with
the largest minimum damping ratio; both under the constraint that no pole is
faster than the shaping loop's fastest frequency (so the damping law does not
shorten the time scale that sets the co-simulation step).  Each search runs until
its population has converged (the spread of the objective within ``tol`` of its
size), not for a fixed number of generations: the optimum *values* are then the
same on every machine, while the gains themselves need not be (the optimum is flat
in some of them, e.g. D_v along the normal).

*Robust-law gains.*  :func:`recommend_robust_gains`: the damping gains above for the body, the
observers by a rule from the resulting slowest decay rate (:data:`OBSERVER_SPEEDUP`).

*Shaping gains transported to another body.*  :func:`transported_shaping_gains`: each of the
reference design's gains (the paper's eq 66 at its asteroid) such that the shaped stiffness of F_C
(eq 36: H_F's diagonal plus W, eqs 45-48) along its coordinate, in the body's own unit (m omega_T^2,
times |R_e|^2 for the attitude), is the reference's.

*Separating the 180 deg roll about R_e.*  :func:`roll_separating_gains`: the diagonal weights on the
two direction cosines the roll moves by cos phi - 1 (eta5, eta9 at the u axis) that make F_C along
the roll K (1 - cos phi), so the roll, a rest point with z_e's own verdict under eqs 45-48, is a maximum.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Callable, Sequence

import numpy as np
from scipy.optimize import differential_evolution

from ..core.controllers import HoveringController
from ..core.dynamics import Model, hat
from ..core.equilibrium import Equilibrium
from ..core.params import GAIN_INDICES, PAPER_GAINS, Config, Dissipation, Shaping
from ..core.setup import Setup
from .energy_casimir import TangentForm, hessian_F
from .linear import controller_jacobian
from .reduced import REDUCED_SCALE
from .spectra import classify_spectrum, scaled_eigenvalues, spectrum_bounds

__all__ = ["GAIN_INDICES", "PAPER_GAINS", "GainThreshold", "min_gains", "common_scale", "spectral_verdicts",
           "DampingRecommendation", "recommend_damping_gains", "damping_spectrum", "OBSERVER_SPEEDUP",
           "RobustRecommendation", "recommend_robust_gains", "transported_shaping_gains",
           "roll_separating_gains", "threshold", "factors_of", "factor_conditions", "round_sig"]

# GAIN_INDICES, PAPER_GAINS (eq 66: the unit of "scaled from the paper's values" when a
# config has a zero gain) come from params.


@dataclass(frozen=True)
class GainThreshold:
    """Threshold of one shaping gain.

    Attributes
    ----------
    gain : str
        "eta2" ... "eta12".
    reference : float
        The config's value (eq 66 for the paper), the unit of the ``*_ratio`` fields.
    factors : str
        The factors of eq 49 the gain enters ("B", "AC", ...).
    alone : float
        Smallest value, all other gains 0, at which the sign conditions of
        ``factors`` hold (nan if none found within 1e12 x reference).
    boundary : float
        Smallest value, the other gains at their config values, at which all of
        eq 61 holds (nan if none; -inf if it holds for every value searched).
    """

    gain: str
    reference: float
    factors: str
    alone: float
    boundary: float

    @property
    def alone_ratio(self) -> float:
        return self.alone / self.reference

    @property
    def boundary_ratio(self) -> float:
        return self.boundary / self.reference

    def as_dict(self) -> dict[str, Any]:
        return dict(gain=self.gain, reference=self.reference, factors=self.factors, alone=self.alone,
                    alone_ratio=self.alone_ratio, boundary=self.boundary, boundary_ratio=self.boundary_ratio)


def _etas(shaping: Shaping) -> dict[int, float]:
    return {k: shaping.eta(k) for k in GAIN_INDICES}


def _scaled(form: TangentForm, shaping: Shaping | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The scaled tangent Hessian with ``shaping``, its entries' error bounds and the off-block entries
    neglected (:meth:`.TangentForm.scaled`, :meth:`.TangentForm.decoupling`)."""
    _, _, Mn, delta = form.scaled(shaping)
    decoupled, neglected = form.decoupling(Mn, delta)
    if not decoupled:  # pragma: no cover - diagonal gains never couple the factors
        raise RuntimeError("gains couple the factors of eq 49; the sign conditions do not apply")
    return Mn, delta, neglected


def _conditions_hold(form: TangentForm, etas: dict[int, float], factors: str) -> bool:
    """Whether eq 61's sign conditions in ``factors`` hold with the diagonal gains ``etas``: the
    coefficient margins of :func:`.energy_casimir.analyse`, factor by factor, up to the first that fails."""
    scaled = _scaled(form, Shaping.from_etas(**{f"eta{k}": v for k, v in etas.items()}))
    # The signs in non-dimensional units (exact from the matrix entries): the same threshold in any units.
    return all(all(margin > 0 for _, margin, _ in form.coefficient_signs(*scaled, f).values())
               for f in "ABCD" if f in factors)


def threshold(ok: Callable[[float], bool], ref: float, rtol: float = 1e-6, span: float = 1e12) -> float:
    """Smallest x with ``ok(x)`` for a monotone predicate (False below, True above), by bisection.

    ``ref`` (> 0) sets the first bracket and the scale; -inf when ``ok`` holds down to
    ``-span * ref``, nan when it fails up to ``span * ref``; otherwise the upper end of a
    bracket of relative width ``rtol``.
    """
    if ok(0.0):
        lo, hi = -ref, 0.0
        while ok(lo):
            hi, lo = lo, 2.0 * lo
            if -lo > span * ref:
                return -np.inf
    else:
        lo, hi = 0.0, ref
        while not ok(hi):
            lo, hi = hi, 2.0 * hi
            if hi > span * ref:
                return np.nan
    while hi - lo > rtol * max(abs(hi), abs(lo), 1e-300) and hi - lo > 1e-300:
        mid = 0.5 * (lo + hi)
        lo, hi = (lo, mid) if ok(mid) else (mid, hi)
    return float(hi)


def factors_of(form: TangentForm, k: int, ref: float) -> str:
    """The factors of eq 49 (letters of "ABCD") whose sign conditions eta_k enters: those whose
    margins move, beyond their round-off bounds, when eta_k goes from 0 to ``ref`` (``form``: the
    :class:`~.energy_casimir.TangentForm` at the equilibrium)."""
    def signs(shaping: Shaping | None) -> dict[str, tuple[float, float, float]]:
        scaled = _scaled(form, shaping)
        return {n: v for f in "ABCD" for n, v in form.coefficient_signs(*scaled, f).items()}

    s0, s1 = signs(None), signs(Shaping.from_etas(**{f"eta{k}": ref}))
    changed = {n[0] for n in s0 if abs(s1[n][1] - s0[n][1]) > s0[n][2] + s1[n][2]}
    return "".join(sorted(changed))


def factor_conditions(model: Model, eq: Equilibrium, k: int, ref: float) -> Callable[[dict[int, float]], bool]:
    """The sign conditions of eq 61 in the factors eta_k enters (:func:`factors_of`), as a predicate on
    a set of gains ``{index: value}`` (the gains not named are zero)."""
    form = TangentForm.at(model, eq)
    factors = factors_of(form, k, ref)
    return lambda etas: _conditions_hold(form, etas, factors)


def min_gains(setup: Setup | Config, rtol: float = 1e-6) -> list[GainThreshold]:
    """Thresholds of eta2, eta3, eta6, eta10, eta11, eta12 (see the module notes).

    Parameters
    ----------
    setup : Setup or Config
        The worked-out setup (a config is worked out here).
    rtol : float
        Relative accuracy of the bisections.

    Examples
    --------
    >>> from asteroid_hover.core.setup import Setup
    >>> from asteroid_hover.io import PAPER_CONFIG
    >>> rows = {r.gain: r for r in min_gains(Setup.load(PAPER_CONFIG))}
    >>> rows["eta10"].factors
    'A'
    """
    setup = Setup.of(setup)
    form = TangentForm.at(setup.model, setup.equilibrium)
    base = _etas(setup.config.shaping)
    out = []
    for k in GAIN_INDICES:
        ref = base[k] if base[k] != 0.0 else PAPER_GAINS[k]
        factors = factors_of(form, k, ref)
        alone = threshold(lambda x: _conditions_hold(form, {k: x}, factors), abs(ref), rtol)
        others = dict(base)

        def all_hold(x: float) -> bool:
            others[k] = x
            return _conditions_hold(form, others, "ABCD")

        boundary = threshold(all_hold, abs(ref), rtol)
        out.append(GainThreshold(f"eta{k}", ref, factors, alone, boundary))
    return out


def common_scale(setup: Setup | Config, rtol: float = 1e-6) -> float:
    """Smallest s > 0 such that s times the config's six gains is energy-Casimir stable (nan if none)."""
    setup = Setup.of(setup)
    form = TangentForm.at(setup.model, setup.equilibrium)
    base = {k: (v if v != 0.0 else PAPER_GAINS[k]) for k, v in _etas(setup.config.shaping).items()}
    s = threshold(lambda x: _conditions_hold(form, {k: x * v for k, v in base.items()}, "ABCD"),
                   1.0, rtol)
    return float(max(s, 0.0)) if np.isfinite(s) else s


def spectral_verdicts(analysis: Any, gain: str, value: float, rel: float = 1e-3) -> tuple[str, str]:
    """Linear verdicts of the potential-shaping loop just above and just below ``value`` of one gain.

    The other gains stay at the config's values.  At an energy-Casimir boundary a
    Hessian eigenvalue crosses zero; if the spectrum changes there too, the
    certificate is sharp along that direction (no gyroscopic window).
    """
    k = int(gain[3:])
    base = _etas(analysis.config.shaping)
    out = []
    for v in (value + rel * abs(value), value - rel * abs(value)):
        etas = dict(base)
        etas[k] = v
        ctrl = HoveringController(analysis.model, analysis.equilibrium,
                                  Shaping.from_etas(**{f"eta{i}": x for i, x in etas.items()}), Dissipation())
        A = analysis.Ar + analysis.Br @ controller_jacobian(ctrl) @ analysis.V
        w, bounds = spectrum_bounds(A * REDUCED_SCALE[None, :] / REDUCED_SCALE[:, None], analysis.entry_accuracy)
        out.append(classify_spectrum(w, bounds=bounds))
    return out[0], out[1]


# ------------------------------------------------------------------- damping law
def _damping_blocks(model: Model, z_e: np.ndarray, V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """dw/dxi and dv/dxi (3x12 each) at z_e, for T = -D_w w, F = -D_v v."""
    dw = np.zeros((3, 18))
    dw[:, 0:3] = np.diag(1.0 / model.inertia)
    dw[:, 9:12] = -model.omega * np.eye(3)
    dv = np.zeros((3, 18))
    dv[:, 15:18] = np.eye(3) / model.m
    dv[:, 9:12] = model.omega * hat(z_e[12:15])
    dv[:, 12:15] = -model.omega * hat(z_e[9:12])
    return dw @ V, dv @ V


def _damping_terms(analysis: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What the damping law's loop is made of: the shaping loop's reduced matrix, the input matrix and
    dw/dxi, dv/dxi (:func:`_damping_blocks`); the searches of :func:`recommend_damping_gains` build it once."""
    dw, dv = _damping_blocks(analysis.model, analysis.z_e, analysis.V)
    return analysis.case("shaping").A_reduced, analysis.Br, dw, dv


def _damping_poles(terms: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray], damping_w: Sequence[float],
                   damping_v: Sequence[float]) -> np.ndarray:
    """:func:`damping_spectrum` from the loop's :func:`_damping_terms`."""
    A0, Br, dw, dv = terms
    K = -np.vstack([np.asarray(damping_w, float)[:, None] * dw, np.asarray(damping_v, float)[:, None] * dv])
    return scaled_eigenvalues(A0 + Br @ K, REDUCED_SCALE)


def damping_spectrum(analysis: Any, damping_w: Sequence[float], damping_v: Sequence[float]) -> np.ndarray:
    """Reduced closed-loop poles (12) of shaping plus the damping law with the given diagonal gains."""
    return _damping_poles(_damping_terms(analysis), damping_w, damping_v)


@dataclass(frozen=True)
class DampingRecommendation:
    """Recommended damping-law gains and the resulting spectrum."""

    damping_w: tuple[float, float, float]      # N m s
    damping_v: tuple[float, float, float]      # N s/m
    slowest_decay_rate: float                  # min(-Re s) [1/s] with the rounded gains
    min_damping_ratio: float
    fastest_pole: float                        # max |s| [rad/s]
    best_decay_rate: float                     # sigma*, stage 1 (unrounded)
    fraction: float
    poles: np.ndarray
    generations: tuple[int, int] = (0, 0)      # of the two searches, each run to convergence

    def as_dict(self) -> dict[str, Any]:
        return dict(damping_w=list(self.damping_w), damping_v=list(self.damping_v),
                    slowest_decay_rate=self.slowest_decay_rate, min_damping_ratio=self.min_damping_ratio,
                    fastest_pole=self.fastest_pole, best_decay_rate=self.best_decay_rate,
                    fraction=self.fraction, generations=list(self.generations))


def round_sig(x: float, digits: int = 3) -> float:
    """``x`` rounded to ``digits`` significant digits (the precision the recommended gains are quoted in)."""
    if x == 0.0:
        return 0.0
    return float(np.format_float_positional(x, precision=digits, unique=False, fractional=False, trim="-"))


def recommend_damping_gains(analysis: Any, fraction: float = 0.95, seed: int = 1, maxiter: int = 2000,
                            max_rate: float | None = None, tol: float = 1e-4,
                            upper: Sequence[float] | None = None) -> DampingRecommendation:
    """Diagonal D_w, D_v for the damping law: fast convergence, well damped (see module notes).

    Parameters
    ----------
    analysis : asteroid_hover.analysis.linear.LinearAnalysis
    fraction : float
        Share of the best slowest decay rate kept while maximising the damping ratio.
    max_rate : float, optional
        Largest allowed |s| [rad/s]; default the shaping loop's fastest frequency.
    maxiter : int
        Cap on the generations of each search (the paper's case converges in 100-200).
    tol : float
        Convergence: the population's objective values spread by at most ``tol`` times
        their mean (scipy's ``differential_evolution`` criterion, ``atol`` = 0).
    upper : sequence of 6 floats, optional
        Caps on D_w (N m s, 3) and D_v (N s/m, 3), e.g. from the actuator limits
        (:func:`~asteroid_hover.analysis.limited_gains.limited_gains`): each search interval ends
        there (and starts at most 1e-3 times below it).

    Raises
    ------
    RuntimeError
        When a search has not converged within ``maxiter`` generations.

    The search is over log D_w in [1e-1, 1e6] N m s and log D_v in [1e-3, 1e3] N s/m;
    the gains are rounded to three significant digits and re-evaluated.
    """
    wmax = analysis.fastest_frequency("shaping") if max_rate is None else float(max_rate)
    bounds = [(np.log(1e-1), np.log(1e6))] * 3 + [(np.log(1e-3), np.log(1e3))] * 3
    if upper is not None:
        caps = np.log(np.asarray(upper, dtype=float))
        bounds = [(min(lo, c - np.log(1e3)), min(hi, c)) for (lo, hi), c in zip(bounds, caps)]

    terms = _damping_terms(analysis)

    def poles(p: np.ndarray) -> np.ndarray:
        d = np.exp(p)
        return _damping_poles(terms, d[:3], d[3:])

    def too_fast(e: np.ndarray) -> float:
        return max(0.0, np.max(np.abs(e)) / wmax - 1.0)

    def stage1(p: np.ndarray) -> float:
        e = poles(p)
        return float(np.max(e.real) / wmax + too_fast(e))

    def search(objective, stage: str):
        r = differential_evolution(objective, bounds, seed=seed, tol=tol, atol=0.0, maxiter=maxiter, polish=False)
        if not r.success:
            raise RuntimeError(f"recommend_damping_gains: the {stage} search did not converge in {maxiter} "
                               f"generations ({r.message})")
        return r

    r1 = search(stage1, "decay-rate")
    best = float(-np.max(poles(r1.x).real))

    def stage2(p: np.ndarray) -> float:
        e = poles(p)
        decay = -np.max(e.real)
        zeta = np.min(-e.real / np.abs(e))
        return float(-zeta + 100.0 * max(0.0, fraction * best - decay) / best + 100.0 * too_fast(e))

    r2 = search(stage2, "damping-ratio")
    cap = np.inf * np.ones(6) if upper is None else np.asarray(upper, dtype=float)
    d = [min(round_sig(float(v)), float(c)) for v, c in zip(np.exp(r2.x), cap)]  # three digits, within the caps
    Dw, Dv = tuple(d[:3]), tuple(d[3:])
    e = damping_spectrum(analysis, Dw, Dv)
    return DampingRecommendation(Dw, Dv, float(-np.max(e.real)), float(np.min(-e.real / np.abs(e))),
                                 float(np.max(np.abs(e))), best, fraction, e, (int(r1.nit), int(r2.nit)))


# -------------------------------------------------------------------- robust law
#: The robust law's observer rule (docs/control_laws.md section 6.3): the omega_T observer is
#: critically damped (s^2 + l1 s + l2 = (s + omega_n)^2) at omega_n = OBSERVER_SPEEDUP times the
#: damping loop's slowest decay rate sigma, ten times faster than the hover loop; the disturbance
#: observers are as slow as the hover loop, L = sigma (velocity noise passes into F as L m n_v).
OBSERVER_SPEEDUP = 10.0


@dataclass(frozen=True)
class RobustRecommendation:
    """The robust law's gains for a body: its damping gains and its observers' (:func:`recommend_robust_gains`)."""

    damping: DampingRecommendation             # D_w, D_v: the damping law's and the robust law's
    observer_l1: float                         # 1/s
    observer_l2: float                         # 1/s^2
    dob: float                                 # dob_torque = dob_force [1/s]

    def dissipation(self) -> dict[str, Any]:
        """The ``[dissipation]`` keys these gains set (the damping law's and the robust law's)."""
        d = self.damping
        return dict(damping_w=list(d.damping_w), damping_v=list(d.damping_v), robust_damping_w=list(d.damping_w),
                    robust_damping_v=list(d.damping_v), observer_l1=self.observer_l1, observer_l2=self.observer_l2,
                    dob_torque=self.dob, dob_force=self.dob)


def recommend_robust_gains(analysis: Any, **kwargs: Any) -> RobustRecommendation:
    """The robust law's gains designed for the body of ``analysis``: D_w, D_v by
    :func:`recommend_damping_gains` (``kwargs``) on its linearisation, the observers by the rule of
    :data:`OBSERVER_SPEEDUP` from the resulting slowest decay rate sigma (three significant digits).

    The robust law's linearisation separates (:meth:`.LinearAnalysis._analyse_dynamic_case`): its
    poles are the damping law's with D_w, D_v, -omega_n (twice) and -L (six times), so its slowest
    decay rate is sigma.
    """
    d = recommend_damping_gains(analysis, **kwargs)
    omega_n = OBSERVER_SPEEDUP * d.slowest_decay_rate
    return RobustRecommendation(d, round_sig(2.0 * omega_n), round_sig(omega_n ** 2),
                                round_sig(d.slowest_decay_rate))


def transported_shaping_gains(setup: Setup, reference: Setup) -> Shaping:
    """The shaping gains of ``reference`` (its config's W, diagonal: eqs 45-48) carried to the body of
    ``setup`` by dimensional similarity (three significant digits).

    For each gain the reference sets (its nonzero diagonal entries: eq 66's eta2, eta3, eta6, eta10,
    eta11, eta12), the shaped stiffness k = H_F[j, j] + eta along its coordinate j of z (eq 36:
    F_C = F + Delta V; H_F the Hessian of eq 12 with the equilibrium's Casimir multipliers) is set to
    the reference's in the body's own unit: eta = kappa u - H_F[j, j], kappa = k_ref / u_ref.  The hover's
    time scale is 1/omega_T, so u = m omega_T^2 for the position R (N/m) and u = m omega_T^2 |R_e|^2
    for the direction cosines alpha, beta, gamma (N m: the orbital angular stiffness, which H_F's gamma
    entries equal to a few per cent at the paper's asteroid and at Bennu).  At the reference body this
    returns its own gains.

    Parameters
    ----------
    setup : Setup
        The body to design for (its model, equilibrium and config).
    reference : Setup
        The design to transport (the paper's eq 66 at its asteroid: ``Setup.load(PAPER_CONFIG)``).

    Returns
    -------
    Shaping
        The reference's W with its nonzero entries replaced.
    """
    def stiffness(s: Setup) -> tuple[np.ndarray, np.ndarray]:
        unit = s.model.m * s.model.omega ** 2
        r2 = float(np.dot(s.z_e[12:15], s.z_e[12:15]))
        return np.diag(hessian_F(s.model, s.equilibrium))[3:15], np.r_[[unit * r2] * 9, [unit] * 3]

    W_ref = np.asarray(reference.config.shaping.W)
    if np.count_nonzero(W_ref - np.diag(np.diag(W_ref))):
        raise ValueError("transported_shaping_gains: the reference's W must be diagonal (eqs 45-48)")
    (h_ref, u_ref), (h, u) = stiffness(reference), stiffness(setup)
    eta_ref = np.diag(W_ref)
    W = np.zeros((12, 12))
    for j in np.flatnonzero(eta_ref):
        W[j, j] = round_sig(float((h_ref[j] + eta_ref[j]) / u_ref[j] * u[j] - h[j]))
    return Shaping(W)


def roll_separating_gains(setup: Setup) -> Shaping:
    """The config's shaping with diagonal weights that make the 180 deg roll about R_e a saddle.

    Rolling the whole relative equilibrium z_e by phi about R_e (every vector of z rotated with the
    body) keeps the Casimirs; eq 12's F along it is (k/2) sin^2 phi, so the roll phi = pi is a rest point
    with z_e's own stiffness: the shaping of eqs 45-48 through first-order weights (eta6 on
    d beta_w = sin phi at the u axis) adds (eta6/2) sin^2 phi and cannot tell the two apart.  Of the two
    direction-cosine vectors the roll turns (beta, gamma at the u axis), the diagonal entry along their
    own equilibrium axis moves by cos phi - 1: weights eta_a, eta_b there (eta5, eta9 at the u axis) add
    (eta_a + eta_b)/2 (1 - cos phi)^2, nothing at z_e to second order (their coordinates are normal to
    the invariant manifold: the energy-Casimir test at z_e and the linearisation are unchanged).  With
    eta_a = eta_b = K/2, K = v' (H_F + W) v the shaped roll stiffness at z_e (v = dz/dphi), the shaped
    F_C along the roll is K (1 - cos phi): one minimum on the circle, the roll a maximum of curvature -K
    (still a rest point: the new gradient there is along beta, gamma themselves, taken by the Casimirs'
    multipliers).  Three significant digits, as :func:`transported_shaping_gains`.

    Parameters
    ----------
    setup : Setup
        The body, its equilibrium and its config's shaping (eqs 45-48).

    Returns
    -------
    Shaping
        The config's W with the two diagonal entries set.

    Raises
    ------
    ValueError
        When z_e's direction cosines are not the frame's axes (the entries would not move by cos phi - 1).
    """
    z_e, W = setup.z_e, np.array(setup.config.shaping.W)
    n = z_e[12:15] / np.linalg.norm(z_e[12:15])
    v = np.concatenate([np.cross(z_e[3 * i:3 * i + 3], n) for i in range(6)])
    K = float(v @ hessian_F(setup.model, setup.equilibrium, setup.config.shaping) @ v)
    turned = [3 * i + int(np.argmax(np.abs(z_e[3 + 3 * i:6 + 3 * i]))) for i in range(3)
              if abs(float(np.dot(z_e[3 + 3 * i:6 + 3 * i], n))) < 0.5]
    for j in turned:
        if abs(abs(z_e[3 + j]) - 1.0) > 1e-12:
            raise ValueError("roll_separating_gains: z_e's direction cosines must be the frame's axes (eqs 14-15)")
        W[j, j] = round_sig(K / 2)
    return Shaping(W)
