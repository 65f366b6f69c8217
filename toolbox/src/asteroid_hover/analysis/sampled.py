"""The sampled-data loop: what a co-simulation's coupling scheme does to the linear closed loop.

Co-simulation samples the controller every communication step h.  :func:`discrete_map`
discretises the reduced closed loop (:mod:`.reduced`) for the zero-order hold
(``control.sample_system``, u_k = K xi_k held over the step), the Jacobi variant of SSP
engines and the predictor-corrector coupling, from the plant's matrix exponential;
:func:`scheme_rates` reports per mode the rate the scheme adds, ln|lambda_d| / h - Re(s)
(> 0: pumps energy, < 0: numerical damping), with each rate's round-off bound
(:func:`~asteroid_hover.analysis.spectra.spectrum_bounds`); :func:`max_faithful_step` is
the largest step whose amplitude error over a horizon stays within a tolerance.

Examples
--------
>>> import numpy as np
>>> from asteroid_hover.analysis.sampled import zoh_matrices
>>> Phi, Gam = zoh_matrices(np.zeros((1, 1)), np.ones((1, 1)), 2.0, use_control=False)
>>> float(Phi[0, 0]), float(Gam[0, 0])
(1.0, 2.0)
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import control as ct
import numpy as np
from scipy.linalg import expm
from scipy.optimize import linear_sum_assignment

from .reduced import REDUCED_SCALE
from .spectra import scaled_eigenvalues, spectrum_bounds

__all__ = ["SCHEMES", "SCHEME_ALIASES", "ROUNDOFF_REL", "FAITHFUL_TOLERANCE", "DEFAULT_HORIZON", "zoh_matrices",
           "discrete_map", "scheme_rates", "SampledRow", "amplitude_error", "is_faithful", "loop_grows",
           "scheme_pumps", "sampled_row", "max_faithful_step"]

#: Coupling schemes of the sampled-data analysis.
SCHEMES = ("zoh", "predictor-corrector")
#: The co-simulation names of the schemes (``--coupling``) and their short forms, by the scheme they are.
SCHEME_ALIASES = {
    "zoh": "zoh", "zoh-gauss-seidel": "zoh", "gauss-seidel": "zoh", "zoh-jacobi": "zoh-jacobi",
    "jacobi": "zoh-jacobi", "predictor-corrector": "predictor-corrector", "pc": "predictor-corrector",
}


def zoh_matrices(As: np.ndarray, Bs: np.ndarray, h: float, use_control: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Phi = e^{A h}, Gam = int_0^h e^{A s} ds B: ``control.sample_system`` (ZOH), or the same
    matrix exponential of [[A, B], [0, 0]] h directly (``use_control=False``, 100x faster)."""
    if use_control:
        n, m = Bs.shape
        d = ct.sample_system(ct.ss(As, Bs, np.eye(n), np.zeros((n, m))), h, method="zoh")
        return np.asarray(d.A), np.asarray(d.B)
    n, m = Bs.shape
    Maug = np.zeros((n + m, n + m))
    Maug[:n, :n] = As * h
    Maug[:n, n:] = Bs * h
    E = expm(Maug)
    return E[:n, :n], E[:n, n:]


def discrete_map(Ar: np.ndarray, Br: np.ndarray, Kr: np.ndarray, h: float, scheme: str,
                 use_control: bool = True) -> np.ndarray:
    """One communication step xi_{k+1} = M xi_k of the sampled closed loop (reduced coordinates).

    ``Kr`` is du/dxi (u = Kr xi).  Phi, Gam: the plant's exact zero-order-hold
    discretisation (``control.sample_system``, a matrix exponential; see :func:`zoh_matrices`).
    The map is returned in scaled coordinates (xi / :data:`REDUCED_SCALE`): same eigenvalues.

    * zoh (Gauss-Seidel): u_k = K xi_k held over the step: M = Phi + Gam K.
    * zoh-jacobi (SSP engines): the plant holds the controller output of the previous
      exchange, u_{k+1} = K xi_k: M = [[Phi, Gam], [K, 0]] on (xi, u), 12 + 6 states.
    * predictor-corrector: u_k = K xi_k; xi_p = Phi xi_k + Gam u_k; u_p = K xi_p;
      xi_{k+1} = Phi xi_k + Gam (u_k + u_p)/2:  M = Phi + Gam K (I + Phi + Gam K)/2.
    """
    scheme = SCHEME_ALIASES.get(scheme, scheme)
    D = REDUCED_SCALE
    As = Ar * D[None, :] / D[:, None]
    Bs = Br / D[:, None]
    Ks = Kr * D[None, :]
    Phi, Gam = zoh_matrices(As, Bs, h, use_control)
    if scheme == "zoh":
        M = Phi + Gam @ Ks
    elif scheme == "zoh-jacobi":
        n, m = Gam.shape
        M = np.zeros((n + m, n + m))
        M[:n, :n], M[:n, n:], M[n:, :n] = Phi, Gam, Ks
    elif scheme == "predictor-corrector":
        M = Phi + 0.5 * Gam @ Ks @ (np.eye(12) + Phi + Gam @ Ks)
    else:
        raise ValueError(f"scheme: must be one of {SCHEMES} (or zoh-gauss-seidel, zoh-jacobi), got {scheme!r}")
    return M  # in scaled coordinates: same eigenvalues


#: Relative accuracy of a discrete map's entries when no better figure is given (64 u): growth
#: rates within their bound from it (:func:`scheme_rates`) count as zero.
ROUNDOFF_REL = 64.0 * 2.0**-53


def scheme_rates(A_cl: np.ndarray, Ar: np.ndarray, Br: np.ndarray, Kr: np.ndarray, h: float,
                 scheme: str, use_control: bool = True, rel: float = ROUNDOFF_REL) -> dict[str, Any]:
    """Per-mode rates of a sampled closed loop against the continuous one.

    Each discrete eigenvalue lambda is matched to the continuous s with the
    nearest exp(s h); the *added rate* is ln|lambda|/h - Re(s) (> 0 pumps energy,
    < 0 is numerical damping).  ``rate_bounds``: the round-off bound of each rate,
    |d lambda| / (|lambda| h) with |d lambda| from :func:`spectrum_bounds` (entries to ``rel``).
    """
    s = scaled_eigenvalues(A_cl, REDUCED_SCALE)
    M = discrete_map(Ar, Br, Kr, h, scheme, use_control)
    if not np.all(np.isfinite(M)):  # the map overflows at this step: rates far beyond 1/h, none to match
        n = len(s)
        return dict(scheme=SCHEME_ALIASES.get(scheme, scheme), step=float(h), max_growth_rate=math.inf,
                    max_added_rate=math.inf, min_added_rate=math.nan, spectral_radius=math.inf,
                    added_rates=np.full(n, math.inf), rates=np.full(n, math.inf), rate_bounds=np.zeros(n),
                    continuous=s, discrete=np.full(n, complex(math.nan)))
    lam, lam_bounds = spectrum_bounds(M, max(rel, ROUNDOFF_REL))
    cost = np.abs(lam[:, None] - np.exp(s[None, :] * h))
    rows, cols = linear_sum_assignment(cost)
    with np.errstate(divide="ignore"):
        rate = np.log(np.abs(lam[rows])) / h
        bounds = lam_bounds[rows] / (np.maximum(np.abs(lam[rows]), 1e-300) * h)
    added = rate - s[cols].real
    return dict(scheme=SCHEME_ALIASES.get(scheme, scheme), step=float(h),
                max_growth_rate=float(np.max(rate)),
                max_added_rate=float(np.max(added)), min_added_rate=float(np.min(added)),
                spectral_radius=float(np.max(np.abs(lam))),
                added_rates=added, continuous=s[cols], discrete=lam[rows], rates=rate, rate_bounds=bounds)


@dataclass(frozen=True)
class SampledRow:
    """One row of the sampled-data table."""

    case: str
    scheme: str
    step: float
    max_growth_rate: float           # max ln|lambda|/h [1/s]
    max_added_rate: float            # max over modes of ln|lambda|/h - Re(s) [1/s]
    min_added_rate: float            # most negative: the numerical damping [1/s]
    fastest_mode_added_rate: float   # added rate of the fastest continuous mode [1/s]
    faithful: bool                   # max |added| * horizon <= tolerance
    pumps_energy: bool

    def as_dict(self) -> dict[str, Any]:
        return {k: getattr(self, k) for k in self.__dataclass_fields__}


#: Faithfulness: the largest amplitude error the sampling may cause over the horizon (10 %).
FAITHFUL_TOLERANCE = 0.1
#: Default horizon [s] for faithfulness: the paper's potential-shaping run.
DEFAULT_HORIZON = 2e5


def amplitude_error(continuous: np.ndarray, added: np.ndarray, horizon: float) -> float:
    """Largest amplitude error over [0, T] that the added rates cause, per unit amplitude.

    For a mode with exact rate a = Re s and added rate d, the sampled amplitude is
    e^{(a+d)t} against e^{at}; the error max_t e^{at} |e^{dt} - 1| is measured
    relative to the initial amplitude (a <= 0) or to the exact amplitude (a > 0).
    An undamped mode gives |e^{dT} - 1| ~ |d| T; a mode that has decayed long
    before T contributes little however large d is.
    """
    t = np.concatenate([[0.0], np.geomspace(1e-6 * horizon, horizon, 400)])
    a = np.asarray(continuous).real[:, None]
    d = np.asarray(added)[:, None]
    err = np.exp(np.minimum(a, 0.0) * t[None, :]) * np.abs(np.expm1(np.minimum(d * t[None, :], 50.0)))
    return float(np.max(err))


def is_faithful(r: dict[str, Any], horizon: float, tolerance: float) -> bool:
    """The sampling changes no mode's amplitude by more than ``tolerance`` over ``horizon``
    (:func:`amplitude_error` of :func:`scheme_rates`' output ``r``)."""
    return amplitude_error(r["continuous"], r["added_rates"], horizon) <= tolerance


def loop_grows(r: dict[str, Any]) -> bool:
    """Some mode of the sampled loop grows beyond the round-off bound of its rate."""
    return bool(np.any(r["rates"] > r["rate_bounds"]))


def scheme_pumps(r: dict[str, Any]) -> bool:
    """The sampled loop grows, and the growth comes from the sampling: some mode's rate exceeds
    its bound and its continuous-time rate by more than that bound."""
    b = r["rate_bounds"]
    return bool(loop_grows(r) and np.any(r["added_rates"] > b))


def sampled_row(case: str, A_cl: np.ndarray, Ar: np.ndarray, Br: np.ndarray, Kr: np.ndarray, h: float, scheme: str,
                horizon: float, rel: float = ROUNDOFF_REL) -> SampledRow:
    """One row of the sampled-data table: :func:`scheme_rates` of the loop ``A_cl`` (reduced plant
    ``Ar``, ``Br``, feedback ``Kr``) at step ``h``, judged for faithfulness over ``horizon``."""
    r = scheme_rates(A_cl, Ar, Br, Kr, h, scheme, rel=rel)
    fastest = int(np.argmax(np.abs(r["continuous"])))
    return SampledRow(case, r["scheme"], float(h), r["max_growth_rate"], r["max_added_rate"],
                      r["min_added_rate"], float(r["added_rates"][fastest]),
                      is_faithful(r, horizon, FAITHFUL_TOLERANCE), scheme_pumps(r))


def max_faithful_step(A_cl, Ar, Br, Kr, scheme: str, horizon: float = DEFAULT_HORIZON,
                      tolerance: float = FAITHFUL_TOLERANCE, h_min: float = 1e-4,
                      h_max: float = 1e3) -> float:
    """Largest communication step h such that every step up to h keeps the sampled loop faithful.

    Faithful over ``horizon`` T: :func:`amplitude_error` <= tolerance, i.e. the
    sampling changes no mode's amplitude by more than 10 % (default) of its size
    anywhere on [0, T]; for an undamped mode that is |added rate| T <= 0.1.  Only
    amplitudes (energy) are judged, not phase.  A log grid finds the first failure,
    bisection refines it (to 0.1 %).  Returns ``h_max`` if none fails, 0 if h_min fails.
    """
    def ok(h: float) -> bool:
        r = scheme_rates(A_cl, Ar, Br, Kr, h, scheme, use_control=False)
        return is_faithful(r, horizon, tolerance)

    grid = np.geomspace(h_min, h_max, 61)
    if not ok(grid[0]):
        return 0.0
    lo = grid[0]
    for h in grid[1:]:
        if not ok(h):
            hi = h
            break
        lo = h
    else:
        return float(h_max)
    while hi / lo > 1.001:
        mid = np.sqrt(lo * hi)
        lo, hi = (mid, hi) if ok(mid) else (lo, mid)
    return float(lo)
