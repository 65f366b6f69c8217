"""Machine-independent sign decisions on a symmetric matrix: a margin, a round-off bound, a verdict.

The energy-Casimir test (eqs 25-27) asks whether a symmetric matrix is positive
definite.  Its entries carry round-off, so a decision is only a decision when the
margin exceeds a bound on that round-off; in between the answer is
``undecided`` (within numerical precision), never a coin toss that changes with
the BLAS kernel or the units.

* :func:`equilibrate` scales a matrix by a congruence D M D (Sylvester's law of
  inertia keeps the signs of its eigenvalues) to unit diagonal (Jacobi scaling):
  a dimensionless matrix whose margin does not depend on the units the entries
  were given in.
* :func:`decide_definite` decides positive definiteness of the scaled matrix with
  a rigorous floating-point test: a Cholesky factorisation of M - c I run in
  plain IEEE double arithmetic (Python floats: the same operations on every
  machine, no BLAS) with the shift c covering the entry errors and the
  factorisation's backward error (Demmel 1989; Rump 2006, *Verification of
  positive definiteness*, BIT 46, 433-452); and, for the negative side, a
  Rayleigh quotient with its rounding bound.
* :func:`polynomial_coefficients` gives the characteristic polynomial's
  coefficients of a small block exactly (mpmath, from the principal minors) with
  their scale (the sum of the absolute values of the terms) and a first-order
  bound of their error from the entry errors.

Examples
--------
>>> import numpy as np
>>> M = np.array([[4.0, 1.0], [1.0, 1e-6]])        # indefinite: det < 0
>>> decide_definite(*equilibrate(M, np.zeros((2, 2)))).status
'not certified'
>>> decide_definite(*equilibrate(np.diag([1e8, 1e-8]), np.zeros((2, 2)))).status
'certified'
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from itertools import combinations, permutations

import mpmath
import numpy as np

__all__ = ["UNIT_ROUNDOFF", "CERTIFIED", "NOT_CERTIFIED", "UNDECIDED", "Definiteness", "equilibrate",
           "cholesky_succeeds", "decide_definite", "CoefficientSigns", "polynomial_coefficients"]

#: Unit round-off u of IEEE double precision (2^-53).
UNIT_ROUNDOFF = 2.0**-53
CERTIFIED, NOT_CERTIFIED, UNDECIDED = "certified", "not certified", "undecided"


def _gamma(k: int) -> float:
    """gamma_k = k u / (1 - k u) (Higham, Accuracy and Stability, eq 3.8)."""
    return k * UNIT_ROUNDOFF / (1.0 - k * UNIT_ROUNDOFF)


def equilibrate(M: np.ndarray, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Congruence D M D with unit diagonal, and the entry errors ``delta`` scaled alike.

    Parameters
    ----------
    M : ndarray (n, n)
        Symmetric matrix (any units: entry (i, j) in E / (u_i u_j)).
    delta : ndarray (n, n)
        Bounds of the entries' errors |dM_ij|, same units.

    Returns
    -------
    (Ms, delta_s) : the scaled matrix and its entry errors.  Its diagonal is +-1, except where a
    diagonal entry is zero within its error: that coordinate is scaled by 1/sqrt(delta_ii) (its
    error becomes 1), or by 1 where delta_ii is 0.
    """
    M = 0.5 * (np.asarray(M, float) + np.asarray(M, float).T)
    d = np.abs(np.diag(M))
    resolved = d > np.diag(delta)
    alt = np.where(np.diag(delta) > 0, np.diag(delta), 1.0)
    s = 1.0 / np.sqrt(np.where(resolved, d, alt))
    return M * s[:, None] * s[None, :], np.asarray(delta, float) * s[:, None] * s[None, :]


def cholesky_succeeds(A: np.ndarray) -> bool:
    """Does the Cholesky factorisation of A run to completion (every pivot > 0)?

    Plain Python floats in a fixed order: the same rounding on every machine.
    """
    n = A.shape[0]
    a = [[float(A[i, j]) for j in range(n)] for i in range(n)]
    R = [[0.0] * n for _ in range(n)]
    for j in range(n):
        s = a[j][j]
        for k in range(j):
            s -= R[k][j] * R[k][j]
        if not s > 0.0 or not math.isfinite(s):
            return False
        R[j][j] = math.sqrt(s)
        for i in range(j + 1, n):
            t = a[j][i]
            for k in range(j):
                t -= R[k][j] * R[k][i]
            R[j][i] = t / R[j][j]
    return True


def _cholesky_shift(A: np.ndarray) -> float:
    """Shift c such that success of Cholesky on fl(A - c I) proves A - c' I positive
    semidefinite with c' = c - (backward error): Demmel's bound |dA| <= gamma_{n+1}
    d d' / (1 - gamma_{n+1}), d_i = sqrt(A_ii), has 2-norm <= gamma tr(A) / (1 - gamma);
    the subtraction's rounding adds u max|A_ii - c| (Rump 2006, Lemma 2.1 and Theorem 2.3)."""
    n = A.shape[0]
    g = _gamma(n + 1)
    tr = float(np.sum(np.maximum(np.diag(A), 0.0)))
    return g / (1.0 - 2.0 * g) * tr + 2.0 * UNIT_ROUNDOFF * float(np.max(np.abs(np.diag(A)), initial=0.0))


def _rayleigh_upper(A: np.ndarray, x: np.ndarray) -> float:
    """An upper bound of x' A x / x' x (rounding of the sums in plain Python floats included)."""
    n = A.shape[0]
    xs = [float(v) for v in x]
    num = 0.0
    mag = 0.0
    for i in range(n):
        for j in range(n):
            num += xs[i] * float(A[i, j]) * xs[j]
            mag += abs(xs[i] * float(A[i, j]) * xs[j])
    den = math.fsum(v * v for v in xs)
    g = _gamma(n * n + 2)
    return (num + g * mag) / (den * (1.0 - g))


@dataclass(frozen=True)
class Definiteness:
    """Positive definiteness of a scaled symmetric matrix, decided against a bound.

    Attributes
    ----------
    status : str
        ``certified`` (positive definite for every matrix within the entry errors),
        ``not certified`` (an eigenvalue is negative for every such matrix) or
        ``undecided`` (the margin is within the bound).
    margin : float
        Smallest eigenvalue of the scaled matrix (unit diagonal: a relative number).
    bound : float
        Round-off bound of the margin: entry errors (2-norm, via the Frobenius norm)
        plus the Cholesky test's backward error.
    eigenvalues : ndarray
        All eigenvalues of the scaled matrix, ascending.
    """

    status: str
    margin: float
    bound: float
    eigenvalues: np.ndarray


def decide_definite(Ms: np.ndarray, delta: np.ndarray) -> Definiteness:
    """Decide positive definiteness of ``Ms`` whose entries are known to within ``delta``.

    Certified: Cholesky succeeds on Ms - c I with c = ||delta||_F + the
    factorisation's backward error (so the smallest eigenvalue of every matrix
    within delta is > 0).  Not certified: the Rayleigh quotient of the computed
    eigenvector of the smallest eigenvalue, plus its rounding and ||delta||_F, is
    < 0.  Otherwise undecided.  The eigenvalues (LAPACK, kernel-dependent in the
    last bits) only give the reported margin and the test vector.
    """
    Ms = 0.5 * (Ms + Ms.T)
    entry = float(np.linalg.norm(delta))
    shift = entry + _cholesky_shift(Ms)
    shift *= 1.0 + 4.0 * UNIT_ROUNDOFF
    w, V = np.linalg.eigh(Ms)
    bound = shift
    if cholesky_succeeds(Ms - shift * np.eye(Ms.shape[0])):
        status = CERTIFIED
    elif _rayleigh_upper(Ms, V[:, 0]) + entry < 0.0:
        status = NOT_CERTIFIED
    else:
        status = UNDECIDED
    return Definiteness(status, float(w[0]), float(bound), w)


# ------------------------------------------------------------------ characteristic polynomial
@dataclass(frozen=True)
class CoefficientSigns:
    """Coefficients c_1..c_n of det(s I - M) (monic, c_0 = 1 left out), exactly from the entries.

    Attributes
    ----------
    values : list of float
        c_k = (-1)^k (sum of the k x k principal minors), rounded once from mpmath.
    scales : list of float
        Sum over those minors of the absolute values of their terms (the permanent of |M_S|):
        what the coefficient is the cancellation of.
    bounds : list of float
        First-order bound of |dc_k| from the entry errors delta (each term with one factor
        replaced by its error).
    """

    values: list[float]
    scales: list[float]
    bounds: list[float]


def polynomial_coefficients(M: np.ndarray, delta: np.ndarray, dps: int = 50) -> CoefficientSigns:
    """Coefficients of det(s I - M) for a small symmetric block, exact from its double entries.

    Each k x k principal minor is expanded over permutations in mpmath (``dps``
    digits: products and sums of the binary entries are exact), so the sign of a
    coefficient is that of the matrix as stored; the bound says how far the stored
    matrix may be from the one meant.
    """
    n = M.shape[0]
    with mpmath.workdps(dps):
        A = [[mpmath.mpf(float(M[i, j])) for j in range(n)] for i in range(n)]
        D = [[mpmath.mpf(float(delta[i, j])) for j in range(n)] for i in range(n)]
        values, scales, bounds = [], [], []
        for k in range(1, n + 1):
            total, scale, bound = mpmath.mpf(0), mpmath.mpf(0), mpmath.mpf(0)
            for S in combinations(range(n), k):
                for perm in permutations(range(k)):
                    sign = _perm_sign(perm)
                    factors = [A[S[i]][S[perm[i]]] for i in range(k)]
                    errs = [D[S[i]][S[perm[i]]] for i in range(k)]
                    term = mpmath.fprod(factors)
                    total += sign * term
                    scale += abs(term)
                    for l in range(k):
                        bound += errs[l] * mpmath.fprod(abs(f) for m, f in enumerate(factors) if m != l)
            values.append(float((-1) ** k * total))
            scales.append(float(scale))
            bounds.append(float(bound))
    return CoefficientSigns(values, scales, bounds)


def _perm_sign(perm: tuple[int, ...]) -> int:
    sign, seen = 1, list(perm)
    for i in range(len(seen)):
        while seen[i] != i:
            j = seen[i]
            seen[i], seen[j] = seen[j], seen[i]
            sign = -sign
    return sign
