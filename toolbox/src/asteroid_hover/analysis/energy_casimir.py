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
"""

from __future__ import annotations

from dataclasses import dataclass, field
from itertools import combinations

import numpy as np

from ..core.dynamics import Model, casimir_gradients, casimir_hessians
from ..core.equilibrium import Equilibrium
from ..core.params import Shaping

__all__ = [
    "TANGENT_NAMES", "COEFFICIENT_NAMES", "StabilityResult",
    "hessian_F", "projection", "tangent_basis", "factor_supports", "characteristic_polynomial", "analyse",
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
    """Leading coefficients of the factors in the paper's normalisation (eq 26)."""
    I_r, I_t = (model.Ixx, model.Iyy) if eq.axis in ("u", "-u") else (model.Iyy, model.Ixx)
    Re, m = eq.R_e, model.m
    return {"I": model.Izz, "A": m * Re**5, "B": 2 * m * Re**8, "C": 4 * I_r * Re**8, "D": 2 * m * I_t}


@dataclass(frozen=True)
class StabilityResult:
    """Outcome of the energy-Casimir analysis.

    Attributes
    ----------
    tangent_eigenvalues : ndarray, shape (12,)
        Eigenvalues of the projected Hessian on the tangent space (ascending).
    projected_eigenvalues : ndarray, shape (18,)
        All eigenvalues of P Hess P (eq 25 / 44), six of them zero.
    coefficients : dict or None
        A1 ... D0 (eq 26 / 49); None when the gains couple the blocks (a general W),
        so that the factorisation does not hold.
    block_eigenvalues : dict
        Eigenvalues per factor ("I", "A", "B", "C", "D").
    violated : list of str
        Coefficients that break eq 27 / 61 (empty when certified stable).
    stable : bool
        All 12 tangent eigenvalues > 0: energy-Casimir (Lyapunov) stable.
    """

    tangent_eigenvalues: np.ndarray
    projected_eigenvalues: np.ndarray
    coefficients: dict[str, float] | None
    block_eigenvalues: dict[str, np.ndarray] = field(default_factory=dict)
    violated: list[str] = field(default_factory=list)
    stable: bool = False
    hessian: np.ndarray | None = None


def analyse(model: Model, eq: Equilibrium, shaping: Shaping | None = None) -> StabilityResult:
    """Energy-Casimir analysis of z_e, uncontrolled or with potential shaping.

    Parameters
    ----------
    model, eq
        The system and its relative equilibrium.
    shaping : Shaping, optional
        Artificial potential (eq 39); None for the uncontrolled system.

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
    >>> res.stable, res.violated
    (False, ['A1', 'A0', 'B0', 'C0'])
    """
    HF = hessian_F(model, eq, shaping)
    Pz = projection(eq.z_e)
    projected = np.linalg.eigvalsh(Pz @ HF @ Pz)
    E = tangent_basis(eq.z_e)
    M = E.T @ HF @ E
    M = 0.5 * (M + M.T)
    tangent = np.linalg.eigvalsh(M)

    index = {n: i for i, n in enumerate(TANGENT_NAMES)}
    blocks = {k: [index[n] for n in v] for k, v in factor_supports(eq.axis).items()}
    mask = np.zeros((12, 12), dtype=bool)
    for idx in blocks.values():
        mask[np.ix_(idx, idx)] = True
    scale = np.sqrt(np.outer(np.abs(np.diag(M)), np.abs(np.diag(M)))) + 1e-300
    decoupled = np.all(np.abs(M[~mask]) <= 1e-12 * scale[~mask])

    block_eigs = {k: np.linalg.eigvalsh(M[np.ix_(i, i)]) for k, i in blocks.items()} if decoupled else {}
    coefficients = None
    violated: list[str] = []
    if decoupled:
        leads = _leads(model, eq)
        coefficients = {}
        for k in "ABCD":
            poly = leads[k] * characteristic_polynomial(M[np.ix_(blocks[k], blocks[k])])
            names = [n for n in COEFFICIENT_NAMES if n[0] == k]
            coefficients.update(zip(names, (float(c) for c in poly[1:])))
        violated = [n for n, s in REQUIRED_SIGNS.items() if not coefficients[n] * s > 0]
        # The factor (Izz s - 1) has the root 1/Izz > 0 always; eq 27 covers the rest.
    stable = bool(np.all(tangent > 0.0))
    return StabilityResult(tangent, projected, coefficients, block_eigs, violated, stable, HF)
