"""Gains designed within the actuator limits: the command at the dispersed insertion bounded.

At the first measurement the damping and the robust law command (the robust law's observers start
at omega_hat = omega_T and zero disturbance estimates, so its command there is the damping law's on the
model's relative rates)

    u(z0) = sum_j eta_j b_j(z0) + [-D_w w(z0), -D_v v(z0)],

linear in the gains: b_j = [T_C1, F_C1] of eqs 41-42 for the unit weight W = e_j e_j' (the eight loop
gains, ``params.LOOP_GAIN_INDICES``), w, v the relative rates.  The insertion is
z0(zeta) = :func:`~asteroid_hover.core.setup.dispersed_state` of the nominal z (the config's
``[initial]``, eq 67, or z_e) with the Monte Carlo's insertion errors sigma zeta (position, attitude,
angular velocity, velocity: 12 draws), zeta in the ball |zeta| <= n_sigma.  To second order in zeta
(the shaping's torque R x g_R is a product of two position errors) a gain's command is bounded by

    beta_j = |b_j(z_nom)| + n_sigma ||d b_j / d zeta||_2 + n_sigma^2 / 2 ||d^2 b_j / d zeta^2||

for |T| and for |F| apart, and the design's by the same expression with sum_j eta_j b_j
(:func:`insertion_bound`; exact for the terms at most quadratic, the rotations' higher orders left to
``margin``).

:func:`limited_gains` keeps the config's shaping (its signs and its ratios) and caps each gain
so that no gain's bound exceeds its share of each limit, ``margin`` L / n (n the gains acting on that
actuator: the shaping gains the config sets and the three damping gains); the triangle inequality then
bounds the sum by ``margin`` L.  The capped shaping must still be energy-Casimir stable (eq 61); the
damping gains are designed on the capped loop's linearisation within their caps
(:func:`~asteroid_hover.analysis.gains.recommend_robust_gains` with ``upper``), the observers by its
rule.  When the capped shaping is not energy-Casimir stable, each capped gain that breaks the factors of
eq 49 it enters is raised alone (the others capped) above its threshold there (``ec_factor``) and named:
that shaping's bound is the command the paper's shaping needs at that insertion, the figure to hold
against the limits (``within_limits`` False: no design within them).

A radial stiffness eta10 (needed by the A factor of eq 49 at an unstable equilibrium) commands the torque
R x g_R = eta10 dR_1 (R x e_1): second order at z_e, first order in the radial error times the lateral
offset at eq 67's insertion (0.03 R_e per axis), which grows with R_e, and of two errors at z_e.

*What the thrusters can recover* (:func:`unstable_mode_demand`, whatever the law): a real unstable mode
of the uncontrolled linearisation, q = w' xi (w its left eigenvector in the reduced coordinates), obeys
q' = lambda q + w' B_r u; with |T| <= T_max, |F| <= F_max it can be brought back only if
lambda |q0| < |w_T| T_max + |w_F| F_max.  The ratio of the two is the share of the limits the mode alone
needs at the insertion (>= 1: lost to first order).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np

from ..core.controllers import HoveringController
from ..core.params import GAIN_INDICES, LOOP_GAIN_INDICES, Dissipation, ParameterError, Shaping
from ..core.setup import Setup, dispersed_state
from .energy_casimir import analyse
from .gains import RobustRecommendation, factor_conditions, recommend_robust_gains, round_sig, threshold
from .linear import LinearAnalysis
from .reduced import reduced_plant

__all__ = ["INSERTION_KEYS", "LimitedDesign", "effort_basis", "insertion_bound", "limited_gains", "unstable_mode_demand"]

#: The 12 insertion errors of a Monte Carlo draw (:func:`~asteroid_hover.core.setup.dispersed_state`),
#: in the order of the four sigmas (position [m], attitude [deg], rate [rad/s], velocity [m/s]).
INSERTION_KEYS = ("dx_m", "dy_m", "dz_m", "rx_deg", "ry_deg", "rz_deg", "wx_rad_s", "wy_rad_s", "wz_rad_s",
                  "vx_m_s", "vy_m_s", "vz_m_s")
#: The gains of the basis: the eight loop shaping gains, then D_w (3) and D_v (3).
BASIS_NAMES = tuple(f"eta{k}" for k in LOOP_GAIN_INDICES) + tuple(f"damping_w[{i}]" for i in range(3)) + \
    tuple(f"damping_v[{i}]" for i in range(3))
_FD_STEP = 1e-2   # central differences in zeta (units of sigma): the basis is at most quadratic but for rotations


def _check(name: str, value: float, rule: str, ok: bool) -> float:
    if not ok:
        raise ParameterError(f"{name}: must be {rule}, got {value!r}")
    return float(value)


def _sigmas(sigma: Sequence[float]) -> np.ndarray:
    s = np.asarray(sigma, dtype=float)
    if s.shape != (4,):
        raise ParameterError(f"sigma: must be the four insertion errors (position m, attitude deg, rate rad/s, "
                             f"velocity m/s), got {sigma!r}")
    for name, v in zip(("position", "attitude", "rate", "velocity"), s):
        _check(f"sigma {name}", float(v), "a finite number >= 0", bool(np.isfinite(v) and v >= 0))
    return np.repeat(s, 3)


def effort_basis(setup: Setup) -> Callable[[np.ndarray], np.ndarray]:
    """z -> the commands b_j(z) (6, 14) of the unit gains :data:`BASIS_NAMES` at the state z: eqs 41-42's
    [T_C1, F_C1] for W = e_j e_j', then -w_i e_{T,i} and -v_i e_{F,i} (the damping terms)."""
    model, eq = setup.model, setup.equilibrium
    laws = [HoveringController(model, eq, Shaping.from_etas(**{f"eta{k}": 1.0}), Dissipation(law="none"))
            for k in LOOP_GAIN_INDICES]

    def basis(z: np.ndarray) -> np.ndarray:
        rates = np.r_[model.relative_angular_velocity(z), model.relative_velocity(z)]
        return np.column_stack([law.shaping_control(z) for law in laws] + list(-np.diag(rates)))

    return basis


def _expansion(setup: Setup, z_nom: np.ndarray, sigma: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """b(z_nom) (6, 14), its first and second derivatives in zeta (12, 6, 14) and (12, 12, 6, 14), by
    central differences of the insertion (exact to round-off for the terms at most quadratic in zeta)."""
    basis, model = effort_basis(setup), setup.model

    def at(zeta: np.ndarray) -> np.ndarray:
        return basis(dispersed_state(model, model, z_nom, dict(zip(INSERTION_KEYS, zeta * sigma))))

    h, e = _FD_STEP, np.eye(12)
    b0 = at(np.zeros(12))
    plus, minus = [at(h * e[a]) for a in range(12)], [at(-h * e[a]) for a in range(12)]
    slopes = np.array([(p - m) / (2 * h) for p, m in zip(plus, minus)])
    curv = np.empty((12, 12, 6, 14))
    for a in range(12):
        curv[a, a] = (plus[a] - 2 * b0 + minus[a]) / h ** 2
        for c in range(a):
            curv[a, c] = curv[c, a] = (at(h * (e[a] + e[c])) - at(h * (e[a] - e[c])) - at(h * (e[c] - e[a]))
                                       + at(-h * (e[a] + e[c]))) / (4 * h ** 2)
    return b0, slopes, curv


def insertion_bound(expansion: tuple[np.ndarray, np.ndarray, np.ndarray], gains: np.ndarray,
                    n_sigma: float) -> tuple[float, float]:
    """Bounds of |T| and |F| commanded by ``gains`` (14, :data:`BASIS_NAMES`) over the ball |zeta| <= n_sigma,
    to second order: |u(z_nom)| + n_sigma ||du/dzeta||_2 + n_sigma^2 / 2 (sum_i ||H_i||_2^2)^(1/2), H_i
    the Hessian in zeta of the component u_i (each of T and F apart)."""
    b0, slopes, curv = expansion
    u0, du, H = b0 @ gains, slopes @ gains, curv @ gains          # (6,), (12, 6), (12, 12, 6)
    out = []
    for s in (slice(0, 3), slice(3, 6)):
        second = np.sqrt(sum(np.linalg.norm(H[:, :, i], 2) ** 2 for i in range(s.start, s.stop)))
        out.append(float(np.linalg.norm(u0[s]) + n_sigma * np.linalg.norm(du[:, s], 2) + 0.5 * n_sigma ** 2 * second))
    return out[0], out[1]


@dataclass(frozen=True)
class LimitedDesign:
    """Gains for the actuator limits at a dispersed insertion (:func:`limited_gains`).

    Attributes
    ----------
    within_limits : bool
        Whether the design's ``bound`` is within ``limits`` (both |T| and |F|).
    raised : tuple of str
        The shaping gains raised above their caps to their energy-Casimir thresholds (empty when
        the capped shaping is certified).
    shaping : Shaping
        The shaping: the config's gains, each capped at its share of the limits, those of ``raised``
        at ``ec_factor`` times their thresholds.
    robust : RobustRecommendation
        The damping and robust laws' gains designed within their caps.
    bound : (float, float)
        Bound of |T| [N m], |F| [N] commanded at the insertion (:func:`insertion_bound`).
    limits : (float, float)
        max_torque [N m], max_force [N].
    gain_bounds : dict
        Per gain of :data:`BASIS_NAMES`: its bound per unit gain, (|T|, |F|).
    verdicts : dict
        The energy-Casimir test of the shaping and the linear analysis of the damping and robust cases.
    """

    within_limits: bool
    raised: tuple[str, ...]
    shaping: Shaping
    robust: RobustRecommendation
    bound: tuple[float, float]
    limits: tuple[float, float]
    gain_bounds: dict[str, tuple[float, float]]
    verdicts: dict[str, Any]

    def sections(self) -> dict[str, dict[str, Any]]:
        """The ``[shaping]`` and ``[dissipation]`` keys of the design (three significant digits)."""
        shaping = {f"eta{k}": round_sig(self.shaping.eta(k)) for k in LOOP_GAIN_INDICES if self.shaping.eta(k) != 0.0}
        return {"shaping": shaping, "dissipation": self.robust.dissipation()}

    def as_dict(self) -> dict[str, Any]:
        return dict(within_limits=self.within_limits, raised=list(self.raised), **self.sections(),
                    bound_torque_Nm=self.bound[0], bound_force_N=self.bound[1], max_torque_Nm=self.limits[0],
                    max_force_N=self.limits[1], verdicts=self.verdicts,
                    gain_bounds={k: list(v) for k, v in self.gain_bounds.items()})


def limited_gains(setup: Setup, max_torque: float, max_force: float, sigma: Sequence[float],
                  n_sigma: float = 3.0, around: str = "initial", margin: float = 0.8, ec_factor: float = 2.0,
                  **search: Any) -> LimitedDesign:
    """The config's shaping capped and the damping and robust laws' gains designed so that the command
    at the dispersed insertion stays within the actuator limits where energy-Casimir stability allows
    (module notes).

    Parameters
    ----------
    setup : Setup
        The body, its design model, z_e, ``[initial]`` and shaping (diagonal: eqs 45-48).
    max_torque, max_force : float
        The actuator limits [N m], [N] (finite, > 0).
    sigma : sequence of 4 floats
        The Monte Carlo's 1-sigma insertion errors per axis: position [m], attitude [deg], angular
        velocity [rad/s], velocity [m/s] (``studies.montecarlo.Dispersion``).
    n_sigma : float
        Radius of the dispersion ball in sigmas.
    around : {"initial", "equilibrium"}
        The nominal insertion: the config's ``[initial]`` (eq 67) or z_e.
    margin : float
        Share of each limit the gains' bounds may use together, in (0, 1].
    ec_factor : float
        A capped gain that breaks eq 61 is set to its threshold plus (ec_factor - 1) times its size
        (> 1: off the boundary, where the loop is marginal).
    **search
        Passed to :func:`~asteroid_hover.analysis.gains.recommend_damping_gains`.

    Returns
    -------
    LimitedDesign

    Raises
    ------
    ParameterError
        On a limit, sigma, n_sigma, margin, ec_factor or ``around`` out of range, or a shaping the
        generated laws cannot take (an off-diagonal W).
    """
    limits = (_check("max_torque", max_torque, "a finite number > 0", bool(np.isfinite(max_torque) and max_torque > 0)),
              _check("max_force", max_force, "a finite number > 0", bool(np.isfinite(max_force) and max_force > 0)))
    n_sigma = _check("n_sigma", n_sigma, "a finite number > 0", bool(np.isfinite(n_sigma) and n_sigma > 0))
    margin = _check("margin", margin, "in (0, 1]", bool(0 < margin <= 1))
    ec_factor = _check("ec_factor", ec_factor, "a finite number > 1", bool(np.isfinite(ec_factor) and ec_factor > 1))
    z_nom = setup.nominal(around)
    shaping = setup.config.shaping
    if shaping.off_gains(LOOP_GAIN_INDICES):
        raise ParameterError(f"shaping: the design caps the diagonal gains eta{', eta'.join(map(str, LOOP_GAIN_INDICES))}; "
                             "W has other entries")
    expansion = _expansion(setup, z_nom, _sigmas(sigma))
    per_gain = np.array([insertion_bound(expansion, g, n_sigma) for g in np.eye(14)])  # (14, 2)
    eta = np.array([shaping.eta(k) for k in LOOP_GAIN_INDICES])
    acting = (per_gain > 1e-12 * per_gain.max(axis=0)) & np.r_[eta != 0.0, [True] * 6][:, None]
    share = margin * np.asarray(limits) / np.maximum(acting.sum(axis=0), 1)
    with np.errstate(divide="ignore"):
        caps = np.min(np.where(acting, share / per_gain, np.inf), axis=1)     # (14,) the largest |gain| allowed
    capped = {k: float(np.sign(e) * min(abs(e), caps[j])) for j, (k, e) in enumerate(zip(LOOP_GAIN_INDICES, eta))}
    etas, raised = _raise_to_thresholds(setup, capped, shaping, ec_factor)
    final = Shaping.from_etas(**{f"eta{k}": v for k, v in etas.items() if v != 0.0})
    certified = analyse(setup.model, setup.equilibrium, final)
    design = replace(setup, config=replace(setup.config, shaping=final))
    rec = recommend_robust_gains(LinearAnalysis(design), upper=caps[8:], **search)
    d = rec.damping
    bound = insertion_bound(expansion, np.r_[[etas[k] for k in LOOP_GAIN_INDICES], d.damping_w, d.damping_v], n_sigma)
    la = LinearAnalysis(replace(design, config=replace(design.config, dissipation=replace(
        design.config.dissipation, **rec.dissipation()))))
    verdicts = {"energy_casimir": certified.status,
                **{case: dict(max_real_part=la.case(case).max_real_part, verdict=la.case(case).verdict[0])
                   for case in ("damping", "robust")}}
    return LimitedDesign(bool(bound[0] <= limits[0] and bound[1] <= limits[1]), raised, final, rec, bound, limits,
                         {name: (float(t), float(f)) for name, (t, f) in zip(BASIS_NAMES, per_gain)}, verdicts)


def _raise_to_thresholds(setup: Setup, capped: dict[int, float], reference: Shaping,
                         ec_factor: float) -> tuple[dict[int, float], tuple[str, ...]]:
    """The capped gains with each capped gain of eq 66 that breaks the factors of eq 49 it enters (the
    others at their capped values; :func:`~asteroid_hover.analysis.gains.min_gains`' rule) raised to its
    threshold t there, plus (ec_factor - 1) |t|: the least energy-Casimir stable shaping along the gains'
    own directions.  Returns the gains and the names of those raised."""
    model, eq = setup.model, setup.equilibrium
    etas, raised = dict(capped), []
    for k in GAIN_INDICES:
        ref = reference.eta(k)
        if ref == 0.0 or etas[k] == ref:
            continue
        enters = factor_conditions(model, eq, k, ref)

        def holds(x: float, k: int = k, enters: Callable[[dict[int, float]], bool] = enters) -> bool:
            return enters({**etas, k: x})

        if not holds(etas[k]):
            t = threshold(holds, abs(ref))
            etas[k] = t + (ec_factor - 1.0) * abs(t)
            raised.append(f"eta{k}")
    return etas, tuple(raised)


def unstable_mode_demand(setup: Setup, z0: np.ndarray, max_torque: float, max_force: float) -> list[dict[str, float]]:
    """Per real unstable mode of the uncontrolled loop at z_e (module notes): its rate lambda [1/s], the
    control rate lambda |q0| it needs at the insertion ``z0``, what the limits give at most,
    |w_T| max_torque + |w_F| max_force, and their ratio (the linearisation of the design model)."""
    Ar, Br, V, _ = reduced_plant(setup.model, setup.z_e)
    rates, left = np.linalg.eig(Ar.T)
    xi = np.linalg.pinv(V) @ (np.asarray(z0, dtype=float) - setup.z_e)
    out = []
    for k in np.flatnonzero((rates.real > 0) & (np.abs(rates.imag) <= 1e-9 * np.abs(rates))):
        w = left[:, k].real
        wb = w @ Br
        need = float(rates[k].real * abs(w @ xi))
        available = float(np.linalg.norm(wb[:3]) * max_torque + np.linalg.norm(wb[3:]) * max_force)
        out.append(dict(rate=float(rates[k].real), need=need, available=available, ratio=need / available))
    return sorted(out, key=lambda m: -m["ratio"])
