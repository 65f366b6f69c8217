"""Eigenvalues of the linearised loop, their round-off bounds, and the verdict they give.

:func:`scaled_eigenvalues` computes a spectrum on the state-scaled matrix,
:func:`match_eigenvalues` pairs the reduced spectrum with the full one,
:func:`spectrum_bounds` bounds each eigenvalue's error for entries known to a relative
accuracy, :func:`classify_spectrum` turns the spectrum into the linear verdict
(:mod:`.verdicts`), and :func:`cross_check` sets that verdict beside the energy-Casimir
certificate (eqs 18-27, 44-61): the two must not contradict each other.

Examples
--------
>>> import numpy as np
>>> from asteroid_hover.analysis.spectra import classify_spectrum, spectrum_bounds
>>> w, bounds = spectrum_bounds(np.array([[0.0, 1.0], [-1.0, 0.0]]), 1e-15)
>>> classify_spectrum(w, bounds=bounds)
'spectrally stable (marginal)'
"""

from __future__ import annotations

import numpy as np
from scipy.linalg import eig, matrix_balance
from scipy.optimize import linear_sum_assignment

from .verdicts import ASYMPTOTICALLY_STABLE, EC_UNDECIDED, LINEARLY_UNSTABLE, SPECTRALLY_STABLE

__all__ = ["IMAG_AXIS_RTOL", "scaled_eigenvalues", "sort_eigenvalues", "match_eigenvalues", "spectrum_bounds",
           "classify_spectrum", "cross_check", "axis_bound"]

#: Without per-eigenvalue bounds (:func:`spectrum_bounds`): |Re s| below this fraction of the
#: spectral radius counts as "on the imaginary axis".
IMAG_AXIS_RTOL = 1e-9


def scaled_eigenvalues(A: np.ndarray, scale: np.ndarray) -> np.ndarray:
    """Eigenvalues of A computed on the similar matrix S^-1 A S, S = diag(scale).

    The state's components span many orders of magnitude (metres, radians, momenta), so the
    balanced matrix is better conditioned and its eigenvalues carry less round-off; they are
    A's own (a similarity transform).

    Parameters
    ----------
    A : ndarray, shape (n, n)
        The matrix, in the state's units.
    scale : ndarray, shape (n,)
        Each state component's scale (e.g. :data:`STATE_SCALE` or :data:`REDUCED_SCALE`).

    Returns
    -------
    ndarray, shape (n,)
        The eigenvalues, complex, in numpy's order.
    """
    return np.linalg.eigvals(A * scale[None, :] / scale[:, None])


def sort_eigenvalues(ev: np.ndarray) -> np.ndarray:
    """The least stable first: decreasing real part (equal to 1e-14 1/s counts as a tie, which groups
    a marginal spectrum's round-off), ties by decreasing imaginary part."""
    ev = np.asarray(ev, dtype=complex)
    return ev[np.lexsort((ev.imag, np.round(ev.real, 14)))][::-1]


def match_eigenvalues(reduced: np.ndarray, full: np.ndarray) -> tuple[float, np.ndarray]:
    """Match the 12 reduced eigenvalues to the 18 full ones (assignment on |difference|).

    Returns the largest mismatch relative to the spectral radius, and the six
    unmatched full eigenvalues (which should be zero: the Casimir directions).
    """
    reduced, full = np.asarray(reduced), np.asarray(full)
    cost = np.abs(reduced[:, None] - full[None, :])
    rows, cols = linear_sum_assignment(cost)
    radius = max(np.max(np.abs(full)), 1e-300)
    mismatch = float(np.max(cost[rows, cols]) / radius)
    rest = np.delete(full, cols)
    return mismatch, rest


def spectrum_bounds(A: np.ndarray, rel: float) -> tuple[np.ndarray, np.ndarray]:
    """Eigenvalues of A and a first-order bound of each one's error, for entries known to ``rel``.

    A is balanced first (a diagonal similarity in powers of two, LAPACK's ``gebal``:
    the same matrix, up to factors of 2, whatever units the states were written in).
    ``gebal``'s permutation is not used: it isolates the eigenvalues of rows or columns
    that are zero off the diagonal, the loops' matrices have none, and where there are
    some, the bound depends on the units with or without it. The error of eigenvalue i
    is then at most rel ||A||_F kappa_i with kappa_i =
    |x_i| |y_i| / |y_i^H x_i| its condition number (right and left eigenvectors).
    Near a double eigenvalue kappa grows like 1/sqrt(separation), so a pair that the
    entries' error could move off the imaginary axis gets a bound that says so.
    """
    B, _ = matrix_balance(np.asarray(A, dtype=float), permute=False)
    w, vl, vr = eig(B, left=True, right=True)
    overlap = np.abs(np.sum(np.conj(vl) * vr, axis=0))
    kappa = np.linalg.norm(vl, axis=0) * np.linalg.norm(vr, axis=0) / np.maximum(overlap, 1e-300)
    return w, np.minimum(rel * np.linalg.norm(B) * kappa, np.inf)


def classify_spectrum(eigs: np.ndarray, rtol: float = IMAG_AXIS_RTOL, bounds: np.ndarray | None = None) -> str:
    """The spectrum's verdict (:mod:`.verdicts`): ``linearly unstable`` (some Re s > 0),
    ``asymptotically stable`` (all Re s < 0) or ``spectrally stable (marginal)`` (the rest:
    eigenvalues on the imaginary axis within numerical precision: |Re s_i| within its bound
    from :func:`spectrum_bounds`, or without bounds within ``rtol`` of the spectral radius)."""
    eigs = np.asarray(eigs)
    tol = rtol * max(np.max(np.abs(eigs)), 1e-300) if bounds is None else np.asarray(bounds)
    re = eigs.real
    if np.any(re > tol):
        return LINEARLY_UNSTABLE
    if np.all(re < -tol):
        return ASYMPTOTICALLY_STABLE
    return SPECTRALLY_STABLE


def cross_check(ec_stable: bool, verdict: str, dissipative: bool, ec_undecided: bool = False) -> tuple[bool, str]:
    """Apply the cross-check rules; returns (agreement, outcome).

    * energy-Casimir definite => spectrum on the imaginary axis (Hamiltonian
      closed loop) or in the closed left half plane (with dissipation);
    * an eigenvalue with Re > 0 => unstable, and the Hessian cannot be definite;
    * spectrally stable without an energy-Casimir certificate is a legitimate
      outcome (gyroscopic stabilisation, or a law that is not of shaping form):
      consistent, reported as such.
    """
    if verdict == LINEARLY_UNSTABLE:
        if ec_stable:
            return False, "contradiction: energy-Casimir certified but an eigenvalue has Re > 0"
        return True, "agree: linearly unstable and not certified (eigenvalue with Re > 0, Hessian indefinite)"
    if ec_stable:
        if not dissipative and verdict != SPECTRALLY_STABLE:
            return False, "contradiction: Hamiltonian closed loop with eigenvalues off the imaginary axis"
        return True, f"agree: energy-Casimir certified and {verdict}"
    if ec_undecided:
        return True, f"consistent: {verdict}; energy-Casimir {EC_UNDECIDED}"
    return True, f"consistent: {verdict} but not energy-Casimir certified"


def axis_bound(w: np.ndarray, bounds: np.ndarray) -> float:
    """The bound of the eigenvalue whose real part is largest relative to its bound."""
    return float(bounds[int(np.argmax(w.real / np.maximum(bounds, 1e-300)))])
