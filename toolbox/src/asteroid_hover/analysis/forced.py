"""Linear analysis of the forced loop: Floquet multipliers about its periodic orbit.

With SRP and the tide the closed loop (the design controller on the truth plant) has no
equilibrium: the forcing turns with the asteroid's day.  With the asteroid's heliocentric
motion frozen (the Sun fixed in inertial space: over one rotation the Sun moves by n/omega_T,
about 1e-3 of a turn; :meth:`~asteroid_hover.core.environment.ephemeris.Ephemeris.frozen`) the
forcing is periodic with T = 2 pi / omega_T, and an asymptotically stable loop settles on a
T-periodic orbit y*(t).  **Method (Floquet)**: y* is found as the fixed point of the period map
P (settle for a few periods, then chord-Newton steps on P(y) = y); the monodromy matrix is the
derivative of P at y*, by central differences of P along a basis of the tangent space of the
Casimir manifold (the 12 coordinates xi = [dPi, theta, dR, dP] of
:func:`~asteroid_hover.analysis.linear.reduced_basis`, the Casimirs' directions removed) and
the controller's internal states; its eigenvalues are the Floquet multipliers.  The orbit is
stable when they all lie inside the unit circle; ln max |mu| / T is the slowest decay rate.
The mean point is the orbit's time average; its offset from the commanded point (the design's
z_e) and the orbit's amplitude are what station keeping costs.

Without forcing the orbit is the closed loop's equilibrium and the multipliers are
exp(lambda T) of its eigenvalues lambda (``tests/test_forced_analysis.py`` checks that against
:class:`~asteroid_hover.analysis.linear.LinearAnalysis`).  The paper's law is not analysed: its
gain eta13(t) grows with time, so the loop is not periodic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.components import attitude_error
from ..core.effort import augmented_scale, closed_loop_with_effort
from ..core.environment.plant import ForcedModel
from ..core.integrator import DOP853
from ..core.params import ParameterError
from ..core.setup import Setup
from .reduced import REDUCED_SCALE, reduced_basis

__all__ = ["ForcedLoopAnalysis", "forced_loop_analysis", "METHOD"]

#: What :func:`forced_loop_analysis` does, in the words its results carry.
METHOD = ("floquet: monodromy of the period map about the periodic orbit (Sun fixed in inertial space, "
          "T = 2 pi / omega_T), central differences on the Casimir manifold's tangent space")


@dataclass
class ForcedLoopAnalysis:
    """The forced loop's periodic orbit and its Floquet multipliers (module docstring).

    Attributes
    ----------
    law : str
    method : str
    period_s : float
    multipliers : ndarray (12 + n_x,), complex
        Sorted by decreasing modulus.
    spectral_radius : float
        max |mu|: < 1 is a stable orbit.
    slowest_rate : float
        ln(max |mu|) / T [1/s] (negative when stable).
    fixed_point_residual : float
        |P(y*) - y*| in the scaled tangent coordinates (the orbit's closure).
    mean_offset_m, amplitude_m : float
        |mean R - R_e| over the orbit and max |R(t) - mean R| [m].
    mean_attitude_offset_deg, attitude_amplitude_deg : float
        The attitude error against z_e: at the mean orbit point and its largest value on the orbit [deg].
    settle_periods : int
    """

    law: str
    method: str
    period_s: float
    multipliers: np.ndarray
    spectral_radius: float
    slowest_rate: float
    fixed_point_residual: float
    mean_offset_m: float
    amplitude_m: float
    mean_attitude_offset_deg: float
    attitude_amplitude_deg: float
    settle_periods: int
    orbit: dict[str, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def stable(self) -> bool:
        return self.spectral_radius < 1.0

    def as_dict(self) -> dict[str, Any]:
        return {"law": self.law, "method": self.method, "period_s": self.period_s,
                "multipliers": [[float(m.real), float(m.imag)] for m in self.multipliers],
                "spectral_radius": self.spectral_radius, "slowest_rate_per_s": self.slowest_rate,
                "stable": self.stable, "fixed_point_residual": self.fixed_point_residual,
                "mean_offset_m": self.mean_offset_m, "amplitude_m": self.amplitude_m,
                "mean_attitude_offset_deg": self.mean_attitude_offset_deg,
                "attitude_amplitude_deg": self.attitude_amplitude_deg, "settle_periods": self.settle_periods}


def forced_loop_analysis(setup: Setup, law: str, *, settle_periods: int = 4, rtol: float = 1e-11,
                         step: float = 1e-5, newton_steps: int = 4, samples: int = 200) -> ForcedLoopAnalysis:
    """The Floquet analysis of ``law`` (the design controller) on the setup's plant (module docstring).

    Parameters
    ----------
    setup : Setup
        Its plant (``setup.plant``: the truth environment, or the design model) and its design controller.
    law : {"none", "damping", "robust"}
    settle_periods : int
        Periods integrated from the commanded point before the Newton steps.
    rtol : float
        The integrator's relative tolerance (absolute: rtol times the state scales).
    step : float
        The differences' step, relative to the tangent coordinates' scales.
    newton_steps : int
        Most chord-Newton steps on P(y) = y.
    samples : int
        Points on the orbit for its mean and amplitude.

    Raises
    ------
    ParameterError
        The paper's law (not periodic), or a non-positive option.
    """
    if law == "paper":
        raise ParameterError("law paper: its gain eta13(t) grows with time, so the forced loop is not periodic "
                             "(no Floquet analysis); use none, damping or robust")
    if settle_periods < 1 or newton_steps < 0 or samples < 2 or not step > 0 or not rtol > 0:
        raise ParameterError("forced analysis: settle_periods >= 1, newton_steps >= 0, samples >= 2, step > 0 "
                             "and rtol > 0")
    plant = setup.plant.frozen(0.0) if isinstance(setup.plant, ForcedModel) else setup.plant
    ctrl = setup.controller(law)
    T = 2.0 * math.pi / setup.model.omega
    ode = DOP853(closed_loop_with_effort(plant, ctrl), rtol=rtol, atol=rtol * augmented_scale(ctrl),
                 min_step=1e-6, max_steps=10_000_000)
    nx = ctrl.n_states
    scale = np.r_[REDUCED_SCALE, ctrl.state_scale]

    def period_map(y: np.ndarray) -> np.ndarray:
        return ode.integrate(0.0, y, T)

    def basis(y: np.ndarray) -> np.ndarray:
        E = np.zeros((20 + nx, 12 + nx))
        E[:18, :12] = reduced_basis(y[:18])
        E[20:, 12:] = np.eye(nx)
        return E * scale[None, :]                      # scaled tangent coordinates

    z_e = setup.z_e
    y = np.r_[z_e, 0.0, 0.0, ctrl.initial_state(z_e)]
    for _ in range(settle_periods):
        y = period_map(y)
        y[18:20] = 0.0
    E = basis(y)
    L = np.linalg.pinv(E)
    cols = []
    for j in range(12 + nx):
        h = step * E[:, j]
        cols.append(L @ (period_map(y + h) - period_map(y - h)) / (2.0 * step))
    M = np.array(cols).T
    solve = np.eye(12 + nx) - M
    residual = math.inf
    for _ in range(newton_steps + 1):
        r = L @ (period_map(y) - y)
        residual = float(np.linalg.norm(r))
        if residual < 1e3 * rtol:
            break
        y = y + E @ np.linalg.solve(solve, r)
        y[18:20] = 0.0
    mu = np.linalg.eigvals(M)
    mu = mu[np.argsort(-np.abs(mu))]
    radius = float(np.abs(mu[0]))
    # the orbit: its mean point and amplitude against the commanded point
    ts = np.linspace(0.0, T, samples + 1)
    ys = [y]
    for t0, t1 in zip(ts[:-1], ts[1:]):
        ys.append(ode.integrate(t0, ys[-1], t1))
    Z = np.array(ys)[:-1, :18]
    R = Z[:, 12:15]
    mean = R.mean(axis=0)
    att = np.rad2deg(attitude_error(Z, z_e))
    z_mean = Z[np.argmin(np.linalg.norm(R - mean, axis=1))]
    return ForcedLoopAnalysis(
        law=law, method=METHOD, period_s=T, multipliers=mu, spectral_radius=radius,
        slowest_rate=math.log(radius) / T if radius > 0 else -math.inf, fixed_point_residual=residual,
        mean_offset_m=float(np.linalg.norm(mean - z_e[12:15])),
        amplitude_m=float(np.max(np.linalg.norm(R - mean, axis=1))),
        mean_attitude_offset_deg=float(np.rad2deg(attitude_error(z_mean, z_e))),
        attitude_amplitude_deg=float(att.max()), settle_periods=settle_periods,
        orbit={"t": ts[:-1], "z": Z})
