"""Energy-Casimir stability of a relative equilibrium (eqs 18-27, 37-61).

The variational Lagrangian F = H - sum mu_i C_i (eq 12), plus the artificial
potential Delta V of potential shaping (eqs 36-40), has at z_e the Hessian of
eq 20 (eq 43 with shaping).  Projected on the tangent space of the invariant
manifold (eq 18) its 12 non-zero eigenvalues decide stability: all positive means
z_e is a constrained minimum, hence nonlinearly (Lyapunov) stable.

The characteristic polynomial factors by symmetry (eqs 26 and 49).  Here the
factors are computed from the model: the projected Hessian is written in an
orthonormal tangent basis (three momenta, three small rotations, position,
linear momentum), which splits into five decoupled blocks; each paper coefficient
is the factor's leading term (the paper's normalisation) times the block's monic
characteristic polynomial.  The closed forms of eqs 50-60 are used only as a test.

Both tests are decided in non-dimensional form (:func:`units`, then unit diagonal),
each against a round-off bound (:mod:`.definiteness`): the same verdict in any units
and on any machine, and ``undecided: within numerical precision`` where the margin
is within the bound.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from itertools import combinations
from typing import Any

import mpmath
import numpy as np

from ..core.dynamics import P, R, Model, casimir_gradients, casimir_hessians
from ..core.equilibrium import AXIS_DIRECTIONS, CONTINUATION_XTOL, Equilibrium, multipliers, radial_balance, \
    radial_balance_components
from ..core.params import Shaping
from .definiteness import CERTIFIED, NOT_CERTIFIED, UNDECIDED, UNIT_ROUNDOFF, decide_definite, equilibrate, \
    polynomial_coefficients
from .rounding import Rounded, Terms
from .verdicts import EC_CERTIFIED, EC_NOT_CERTIFIED, EC_UNDECIDED

__all__ = [
    "TANGENT_NAMES", "COEFFICIENT_NAMES", "StabilityResult",
    "hessian_F", "projection", "tangent_basis", "factor_supports", "characteristic_polynomial", "block_eigenvalues", "units", "entry_accuracy",
    "TangentForm", "analyse",
]

#: Coordinates of the orthonormal tangent basis (rotations about body axes x, y, z).
TANGENT_NAMES = ("Pi_x", "Pi_y", "Pi_z", "rot_x", "rot_y", "rot_z",
                 "R_x", "R_y", "R_z", "P_x", "P_y", "P_z")
#: Coefficients of eq 26 / eq 49 in the paper's order, grouped by factor.
COEFFICIENT_NAMES = ("A1", "A0", "B2", "B1", "B0", "C2", "C1", "C0", "D2", "D1", "D0")
#: Signs required by eq 27 / eq 61 (-1: < 0, +1: > 0).
REQUIRED_SIGNS = dict(zip(COEFFICIENT_NAMES, (-1, 1, -1, 1, -1, -1, 1, -1, -1, 1, -1)))


def hessian_F(model: Model, eq: Equilibrium, shaping: Shaping | None = None) -> np.ndarray:
    """Hessian of F (eq 20), or of F_C = F + Delta V with shaping (eqs 37, 40, 43), at z_e."""
    HF = model.hamiltonian_hessian(eq.z_e) - np.einsum("i,ijk->jk", eq.multipliers, casimir_hessians())
    if shaping is not None:
        HF[3:15, 3:15] += shaping.W
    return HF


def projection(z_e: np.ndarray) -> np.ndarray:
    """Projection P(z_e) onto the tangent space of the invariant manifold (eqs 18-19)."""
    K = casimir_gradients(z_e)
    return np.eye(18) - K @ np.linalg.solve(K.T @ K, K.T)


def tangent_basis(z_e: np.ndarray) -> np.ndarray:
    """Orthonormal basis E (18x12) of the tangent space, columns named by :data:`TANGENT_NAMES`.

    A small rotation theta about body axis k moves each of alpha, beta, gamma by
    e_k x b; with the 1/sqrt(2) the three rotation columns are orthonormal.
    """
    E = np.zeros((18, 12))
    E[0:3, 0:3] = np.eye(3)
    E[12:18, 6:12] = np.eye(6)
    for k in range(3):
        for b in range(3):
            E[3 + 3 * b:6 + 3 * b, 3 + k] = np.cross(np.eye(3)[k], z_e[3 + 3 * b:6 + 3 * b]) / np.sqrt(2.0)
    return E


def factor_supports(axis: str) -> dict[str, tuple[str, ...]]:
    """Supports of the factors of eq 26 in tangent coordinates, for a hovering axis.

    In the local frame (r radial, t along-track, n = z normal) the blocks are
    I: Pi_n; A: R_r, P_t; B: R_t, P_r, rot_n; C: Pi_r, rot_t, R_n; D: Pi_t, rot_r, P_n.
    """
    r, t = ("x", "y") if axis in ("u", "-u") else ("y", "x")
    return {
        "I": ("Pi_z",),
        "A": (f"R_{r}", f"P_{t}"),
        "B": (f"R_{t}", f"P_{r}", "rot_z"),
        "C": (f"Pi_{r}", f"rot_{t}", "R_z"),
        "D": (f"Pi_{t}", f"rot_{r}", "P_z"),
    }


def characteristic_polynomial(M: np.ndarray) -> np.ndarray:
    """Coefficients of det(s I - M), highest power first, from the principal minors of M.

    ``np.poly`` multiplies out the eigenvalues, which loses up to ~1e-8 relative in the
    constant term of the badly scaled blocks here (entries from 4e-6 to 350); the sums of
    principal minors (c_k = (-1)^k sum of the k x k principal minors) keep it near 1e-11.
    """
    n = M.shape[0]
    coeffs = [1.0]
    for k in range(1, n + 1):
        minors = sum(np.linalg.det(M[np.ix_(s, s)]) for s in combinations(range(n), k))
        coeffs.append((-1) ** k * float(minors))
    return np.array(coeffs)


def _leads(model: Model, eq: Equilibrium) -> dict[str, float]:
    """Leading coefficients of the factors A-D in the paper's normalisation (eq 26); the fifth factor,
    (Izz s - 1), is never judged: its root 1/Izz is positive."""
    I_r, I_t = (model.Ixx, model.Iyy) if eq.axis in ("u", "-u") else (model.Iyy, model.Ixx)
    Re, m = eq.R_e, model.m
    return {"A": m * Re**5, "B": 2 * m * Re**8, "C": 4 * I_r * Re**8, "D": 2 * m * I_t}


@dataclass(frozen=True)
class StabilityResult:
    """Outcome of the energy-Casimir analysis.

    Attributes
    ----------
    tangent_eigenvalues : ndarray, shape (12,)
        Eigenvalues of the projected Hessian on the tangent space (ascending), SI units;
        when the factors decouple, the blocks' eigenvalues computed exactly from the
        entries (:func:`block_eigenvalues`), else LAPACK's (accurate to ~1e-16 of the largest).
    projected_eigenvalues : ndarray, shape (18,)
        All eigenvalues of P Hess P (eq 25 / 44), six of them zero.
    coefficients : dict or None
        A1 ... D0 (eq 26 / 49) in SI units and the paper's normalisation; None when the
        gains couple the blocks (a general W), so that the factorisation does not hold.
    block_eigenvalues : dict
        Eigenvalues per factor ("I", "A", "B", "C", "D").
    violated : list of str
        Coefficients that break eq 27 / 61 by more than their round-off bound (judged in
        the non-dimensional units of :func:`units`; empty when certified stable).
    stable : bool
        Certified: z_e is a constrained minimum (the 12 tangent eigenvalues > 0 beyond
        the round-off bound).  False when not certified *or* undecided (see ``status``).
    hessian : ndarray (18, 18)
        Hess F (eq 20) or Hess F_C (eq 43), SI units.
    status : str
        ``energy-Casimir certified``, ``not certified`` or ``undecided: within numerical
        precision`` (:mod:`.verdicts`).
    margin, margin_bound : float
        Smallest eigenvalue of the scaled tangent Hessian (unit diagonal, dimensionless)
        and its round-off bound: certified when margin > bound, not certified when
        margin < -bound (both proven by :func:`.definiteness.decide_definite`).
    coefficients_scaled : dict or None
        A1 ... D0 in the non-dimensional units (mass m, length R_e, time 1/omega): the
        numbers whose signs are judged, computed exactly from the matrix entries (mpmath).
    coefficient_margins, coefficient_bounds : dict or None
        Per coefficient, required sign times value over its scale (the sum of the
        absolute values of its terms), and the round-off bound of that ratio.
    undecided : list of str
        Coefficients whose sign is within their round-off bound.
    eigenvalue_test, coefficient_test : str
        The two tests' own outcomes (``certified``, ``not certified``, ``undecided``;
        the coefficient test ``not applicable`` when the blocks couple).
    note : str
        Set when the two tests disagree (it is then undecided) or when only one decides.
    """

    tangent_eigenvalues: np.ndarray
    projected_eigenvalues: np.ndarray
    coefficients: dict[str, float] | None
    block_eigenvalues: dict[str, np.ndarray] = field(default_factory=dict)
    violated: list[str] = field(default_factory=list)
    stable: bool = False
    hessian: np.ndarray | None = None
    status: str = EC_NOT_CERTIFIED
    margin: float = float("nan")
    margin_bound: float = float("nan")
    scaled_eigenvalues: np.ndarray | None = None
    coefficients_scaled: dict[str, float] | None = None
    coefficient_margins: dict[str, float] | None = None
    coefficient_bounds: dict[str, float] | None = None
    undecided: list[str] = field(default_factory=list)
    eigenvalue_test: str = NOT_CERTIFIED
    coefficient_test: str = "not applicable"
    note: str = ""

    @property
    def is_undecided(self) -> bool:
        """The margin is within its round-off bound: neither certified nor refuted."""
        return self.status == EC_UNDECIDED

    @property
    def certificate(self) -> bool | None:
        """True certified, False not certified, None undecided within numerical precision."""
        return None if self.is_undecided else self.stable

    def as_dict(self, suffix: str = "") -> dict[str, Any]:
        """The certificate's JSON fields (``suffix`` appended to each name, e.g. ``_controlled``)."""
        fields = {
            "energy_casimir": self.status,
            "margin": self.margin,
            "margin_bound": self.margin_bound,
            "coefficient_test": self.coefficient_test,
            "eigenvalue_test": self.eigenvalue_test,
            "coefficients_scaled": self.coefficients_scaled,
            "coefficient_margins": self.coefficient_margins,
            "coefficient_bounds": self.coefficient_bounds,
            "undecided": self.undecided,
            "certificate_note": self.note,
        }
        return {f"{k}{suffix}": v for k, v in fields.items()}


#: Error of an entry of the tangent Hessian, in units of u times the magnitudes of the
#: terms it sums (:func:`_magnitudes`, through |E|): an a-priori allowance for the
#: operations of ``potential_hessian``, the multiplier solve and the basis products (each
#: a few tens of roundings), checked against the exact Hessian on the u and v axes (tests).
ENTRY_ROUNDOFF = 64.0


#: Off-block entries below this fraction of sqrt(|M_ii M_jj|) do not stop the factorisation (eq 26).
DECOUPLING_RTOL = 1e-12


def units(model: Model, eq: Equilibrium) -> tuple[np.ndarray, float]:
    """Units of the 12 tangent coordinates and of energy: mass m, length R_e, time 1/omega.

    Pi in m R_e^2 omega, the small rotations in rad, R in R_e, P in m R_e omega; energy in
    m R_e^2 omega^2.  The tangent Hessian in these units, diag(u) M diag(u) / E, is a
    congruence (Sylvester: same inertia) and the same matrix whatever units the config
    was written in (mass times k, lengths times L).
    """
    m, Re, w = model.m, eq.R_e, model.omega
    u = np.r_[[m * Re**2 * w] * 3, [1.0] * 3, [Re] * 3, [m * Re * w] * 3]
    return u, m * Re**2 * w**2


def _balance_error_bound(model: Model, axis: str, r: float) -> float:
    """Bound on the rounding error of eq 16's residual (:func:`.radial_balance`) evaluated at r: the
    same arithmetic run on :class:`.rounding.Rounded` (each operation's rounding, propagated through the terms)."""
    return radial_balance_components(model, AXIS_DIRECTIONS[axis].tolist(), Rounded(r)).error


def _radius_accuracy(model: Model, eq: Equilibrium) -> float:
    """Relative accuracy of R_e: the radial balance's residual over its slope, plus its round-off
    (:func:`_balance_error_bound`); for an equilibrium continued into a truth field, the continuation's
    tolerance on R / R_e."""
    if eq.reference is not None:
        return CONTINUATION_XTOL
    f = lambda r: float(radial_balance(model, eq.axis, r)[0])  # noqa: E731
    h = 1e-6 * eq.R_e
    slope = abs(f(eq.R_e + h) - f(eq.R_e - h)) / (2.0 * h)
    noise = abs(f(eq.R_e)) + _balance_error_bound(model, eq.axis, eq.R_e)
    return noise / max(slope * eq.R_e, 1e-300)


#: Relative step of the central difference that gives the entries' change with R_e (:func:`_radius_sensitivity`).
RADIUS_STEP = 1e-6


def _scaled_radius(model: Model, eq: Equilibrium, factor: float) -> Equilibrium:
    """z_e with R and P (eqs 13e-f, both proportional to the radius) scaled by ``factor``, and its multipliers."""
    z = np.array(eq.z_e, dtype=float)
    z[R] *= factor
    z[P] *= factor
    mu, residual = multipliers(model, z)
    return replace(eq, R_e=eq.R_e * factor, z_e=z, multipliers=mu, gradient_residual=residual)


def _radius_sensitivity(model: Model, eq: Equilibrium) -> float:
    """The largest change of an entry of Hess F (eq 20) per relative change of R_e, in units of the
    magnitudes it sums (:func:`_magnitudes`): max_ij |d HF_ij / d ln R_e| / HA_ij, each entry's own
    derivative (central difference over R_e (1 +- :data:`RADIUS_STEP`), with z_e and the multipliers
    rebuilt there), not a power rule: a near-cancellation can move far faster than its size."""
    up, down = (hessian_F(model, _scaled_radius(model, eq, 1.0 + s * RADIUS_STEP)) for s in (1.0, -1.0))
    moved = np.abs(up - down) / (2.0 * RADIUS_STEP)
    mags = _magnitudes(model, eq, None)
    return float(np.max(moved[mags > 0] / mags[mags > 0]))


def entry_accuracy(model: Model, eq: Equilibrium) -> float:
    """Relative error of a matrix entry at z_e, per unit of the magnitudes it sums:
    :data:`ENTRY_ROUNDOFF` u plus R_e's accuracy times the entries' largest sensitivity to it
    (:func:`_radius_sensitivity`)."""
    return ENTRY_ROUNDOFF * UNIT_ROUNDOFF + _radius_sensitivity(model, eq) * _radius_accuracy(model, eq)


def _potential_hessian_terms(model: Model, z_e: np.ndarray) -> np.ndarray:
    """Per entry of the potential's Hessian (eqs 21-24), the sum of the absolute values of the terms it
    is summed from: eq 7's gradient (``Model._potential_gradient``) run on :class:`.rounding.Terms`."""
    grad = model._potential_gradient(*Terms.inputs(np.asarray(z_e, float)[3:15]))
    return np.array([g.grad_size for g in grad])


def _magnitudes(model: Model, eq: Equilibrium, shaping: Shaping | None) -> np.ndarray:
    """What each entry of eq 20 / 43 is the sum of, in absolute values: the terms of Hess H (those of
    the potential's Hessian from :func:`_potential_hessian_terms`, not |Hess V|: an entry may be a
    near-cancellation of far larger terms), sum_i |mu_i| |Hess C_i| and |W|.  In a truth field
    (:class:`~asteroid_hover.core.gravity.mutual.FieldModel`, whose equilibrium is known only to the
    continuation's tolerance) |Hess V| itself."""
    HA = model.hamiltonian_hessian(eq.z_e)
    potential = model.potential_hessian(eq.z_e)
    HA[3:15, 3:15] -= potential
    HA = np.abs(HA)
    if type(model)._potential_gradient is Model._potential_gradient:  # eq 7; a truth field's is not plain arithmetic
        potential = np.maximum(np.abs(potential), _potential_hessian_terms(model, eq.z_e))
    HA[3:15, 3:15] += np.abs(potential)
    HA += np.einsum("i,ijk->jk", np.abs(eq.multipliers), casimir_hessians())
    if shaping is not None:
        HA[3:15, 3:15] += np.abs(shaping.W)
    return HA


def block_eigenvalues(B: np.ndarray, dps: int = 40) -> np.ndarray:
    """Eigenvalues of a small symmetric block, ascending, from its double entries in mpmath
    (``dps`` digits): each to its own size, not to the block's norm."""
    with mpmath.workdps(dps):
        ev = mpmath.eigsy(mpmath.matrix(np.asarray(B, float).tolist()), eigvals_only=True)
        return np.sort(np.array([float(v) for v in ev]))


def _leads_scaled(model: Model, eq: Equilibrium) -> dict[str, float]:
    """:func:`_leads` in the units of :func:`units` (m = R_e = 1, inertias over m R_e^2)."""
    I_r, I_t = (model.Ixx, model.Iyy) if eq.axis in ("u", "-u") else (model.Iyy, model.Ixx)
    J = model.m * eq.R_e**2
    return {"A": 1.0, "B": 2.0, "C": 4.0 * I_r / J, "D": 2.0 * I_t / J}


def _combine(eig: str, coef: str) -> tuple[str, str]:
    """One status from the two tests; a disagreement is undecided and said so."""
    words = {CERTIFIED: EC_CERTIFIED, NOT_CERTIFIED: EC_NOT_CERTIFIED, UNDECIDED: EC_UNDECIDED}
    if coef == "not applicable" or coef == eig:
        return words[eig], ""
    if UNDECIDED in (eig, coef):
        decided = coef if eig == UNDECIDED else eig
        which = "coefficient" if eig == UNDECIDED else "eigenvalue"
        other = "eigenvalue" if eig == UNDECIDED else "coefficient"
        return words[decided], f"the {which} test decides ({decided}); the {other} test is within numerical precision"
    return EC_UNDECIDED, (f"the tests disagree: eigenvalue test {eig}, coefficient test {coef} "
                          "(eqs 25 and 27 are equivalent: one of them is wrong here)")


@dataclass(frozen=True)
class TangentForm:
    """The shaping-independent part of the analysis of z_e: eq 20's Hessian, its terms' magnitudes,
    the tangent basis, the units and the factors' supports.

    Built once (:meth:`at`), it gives the tangent Hessian of eq 25 / 44 for any shaping
    (:meth:`scaled`) and the sign conditions of eq 27 / 61 factor by factor
    (:meth:`coefficient_signs`): :func:`analyse` runs on it, and so do the gain bisections of
    :mod:`.gains`, which then repeat neither the shaping-independent work nor the eigenvalue test.

    Attributes
    ----------
    model, eq
        The system and its relative equilibrium.
    hessian : ndarray (18, 18)
        Hess F at z_e (eq 20), SI units.
    magnitudes : ndarray (18, 18)
        ``_magnitudes`` without shaping: what each entry of eq 20 is the sum of.
    basis : ndarray (18, 12)
        :func:`tangent_basis`.
    units : ndarray (12,)
        and ``energy``: :func:`units`.
    accuracy : float
        :func:`entry_accuracy`.
    blocks : dict
        Factor ("I", "A" ... "D") -> its tangent coordinates' indices (:func:`factor_supports`).
    """

    model: Model
    eq: Equilibrium
    hessian: np.ndarray
    magnitudes: np.ndarray
    basis: np.ndarray
    units: np.ndarray
    energy: float
    accuracy: float
    blocks: dict[str, list[int]]

    @classmethod
    def at(cls, model: Model, eq: Equilibrium) -> "TangentForm":
        """The form of ``model`` at ``eq``."""
        magnitudes = _magnitudes(model, eq, None)
        u, energy = units(model, eq)
        index = {n: i for i, n in enumerate(TANGENT_NAMES)}
        blocks = {k: [index[n] for n in v] for k, v in factor_supports(eq.axis).items()}
        return cls(model, eq, hessian_F(model, eq), magnitudes, tangent_basis(eq.z_e), u, energy,
                   entry_accuracy(model, eq), blocks)

    def scaled(self, shaping: Shaping | None) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Hess F_C (eq 43; eq 20 without shaping), the tangent Hessian M (SI), M in the units of
        :func:`units` and the bounds of its entries' errors."""
        HF, HA = self.hessian.copy(), self.magnitudes.copy()
        if shaping is not None:
            HF[3:15, 3:15] += shaping.W
            HA[3:15, 3:15] += np.abs(shaping.W)
        E, u = self.basis, self.units
        M = E.T @ HF @ E
        M = 0.5 * (M + M.T)
        Mn = M * u[:, None] * u[None, :] / self.energy
        Tn = np.abs(E).T @ HA @ np.abs(E) * u[:, None] * u[None, :] / self.energy
        return HF, M, Mn, self.accuracy * Tn

    def decoupling(self, Mn: np.ndarray, delta: np.ndarray) -> tuple[bool, np.ndarray]:
        """Whether the factors decouple (eq 26 / 49), and per coordinate the off-block entries neglected.

        Decoupled: each off-block entry within its round-off, or below :data:`DECOUPLING_RTOL` of its
        pair's scale (a coupling the factorisation may neglect: :meth:`coefficient_signs` adds it to the
        blocks' entry errors, so the sign conditions' bounds cover it).
        """
        mask = np.zeros((12, 12), dtype=bool)
        for idx in self.blocks.values():
            mask[np.ix_(idx, idx)] = True
        pair = np.sqrt(np.outer(np.abs(np.diag(Mn)), np.abs(np.diag(Mn))))
        decoupled = bool(np.all(np.abs(Mn[~mask]) <= np.maximum(delta, DECOUPLING_RTOL * pair)[~mask]))
        return decoupled, np.sum(np.where(mask, 0.0, np.abs(Mn)), axis=1)

    def coefficient_signs(self, Mn: np.ndarray, delta: np.ndarray, neglected: np.ndarray,
                          factor: str) -> dict[str, tuple[float, float, float]]:
        """The coefficients of one factor of eq 26 / 49 ("A" ... "D"), exact from the entries of the
        scaled tangent Hessian (:func:`.definiteness.polynomial_coefficients`): name -> (value in the
        units of :func:`units` and the paper's normalisation, required sign times value over its scale,
        the round-off bound of that ratio)."""
        idx = self.blocks[factor]
        sub = np.ix_(idx, idx)
        exact = polynomial_coefficients(Mn[sub], delta[sub] + np.diag(neglected[idx]))
        lead = _leads_scaled(self.model, self.eq)[factor]
        names = [n for n in COEFFICIENT_NAMES if n[0] == factor]
        return {n: (lead * c, REQUIRED_SIGNS[n] * c / sc if sc > 0 else 0.0, b / sc if sc > 0 else float("inf"))
                for n, c, sc, b in zip(names, exact.values, exact.scales, exact.bounds)}


def analyse(model: Model, eq: Equilibrium, shaping: Shaping | None = None,
            form: "TangentForm | None" = None) -> StabilityResult:
    """Energy-Casimir analysis of z_e, uncontrolled or with potential shaping.

    Both tests are decided in non-dimensional form (:func:`units`, then unit
    diagonal), against round-off bounds: the eigenvalue test (eq 25 / 44) with a
    rigorous shifted Cholesky factorisation (:func:`.definiteness.decide_definite`),
    the sign conditions (eq 27 / 61) on coefficients computed exactly in mpmath.
    Within a bound the outcome is ``undecided: within numerical precision``.

    Parameters
    ----------
    model, eq
        The system and its relative equilibrium.
    shaping : Shaping, optional
        Artificial potential (eq 39); None for the uncontrolled system.
    form : TangentForm, optional
        ``TangentForm.at(model, eq)``, when the caller has built it already (its entry accuracy is
        wanted beside the verdict); built here otherwise.

    Returns
    -------
    StabilityResult

    Examples
    --------
    >>> from asteroid_hover.core.params import load_config
    >>> from asteroid_hover.io import PAPER_CONFIG
    >>> from asteroid_hover.core.dynamics import Model
    >>> from asteroid_hover.core.equilibrium import find_equilibrium
    >>> cfg = load_config(PAPER_CONFIG)
    >>> model = Model(cfg.asteroid, cfg.spacecraft)
    >>> res = analyse(model, find_equilibrium(cfg, model))
    >>> res.stable, res.violated, res.status
    (False, ['A1', 'A0', 'B0', 'C0'], 'not certified')
    """
    form = TangentForm.at(model, eq) if form is None else form
    HF, M, Mn, delta = form.scaled(shaping)
    Pz = projection(eq.z_e)
    projected = np.linalg.eigvalsh(Pz @ HF @ Pz)
    tangent = np.linalg.eigvalsh(M)
    # Both tests in non-dimensional form (the units' congruence) against the entries' error bounds;
    # the eigenvalue test sees the whole matrix.
    definite = decide_definite(*equilibrate(Mn, delta))
    blocks = form.blocks
    decoupled, neglected = form.decoupling(Mn, delta)

    # Decoupled, the SI eigenvalues are the blocks' (eq 26), exact from the stored entries: a
    # block may hold 1e-13 next to 5e6, which eigvalsh resolves only to ~1e-9.
    block_eigs = {k: block_eigenvalues(M[np.ix_(i, i)]) for k, i in blocks.items()} if decoupled else {}
    if decoupled:
        tangent = np.sort(np.concatenate(list(block_eigs.values())))
    coefficients = scaled = margins = bounds = None
    violated: list[str] = []
    undecided: list[str] = []
    coef_test = "not applicable"
    if decoupled:
        leads = _leads(model, eq)
        coefficients, scaled, margins, bounds = {}, {}, {}, {}
        for k in "ABCD":
            poly = leads[k] * characteristic_polynomial(M[np.ix_(blocks[k], blocks[k])])
            names = [n for n in COEFFICIENT_NAMES if n[0] == k]
            coefficients.update(zip(names, (float(c) for c in poly[1:])))
            for n, (value, margin, bound) in form.coefficient_signs(Mn, delta, neglected, k).items():
                scaled[n], margins[n], bounds[n] = value, margin, bound
        # The factor (Izz s - 1) has the root 1/Izz > 0 always; eq 27 covers the rest.
        violated = [n for n in COEFFICIENT_NAMES if margins[n] < -bounds[n]]
        undecided = [n for n in COEFFICIENT_NAMES if abs(margins[n]) <= bounds[n]]
        coef_test = NOT_CERTIFIED if violated else (UNDECIDED if undecided else CERTIFIED)
    status, note = _combine(definite.status, coef_test)
    return StabilityResult(tangent, projected, coefficients, block_eigs, violated, status == EC_CERTIFIED, HF,
                           status, definite.margin, definite.bound, definite.eigenvalues, scaled, margins, bounds,
                           undecided, definite.status, coef_test, note)
