"""Hovering control laws: potential shaping (eqs 28-48) plus energy dissipation (eqs 68-72).

All laws are functions of the state z (and of time for the paper's scheduled gain)
returning u = [T, F], the control torque and force in the body frame.  They work
on one state (shape (18,)) or a batch (N, 18).  Nothing here knows about FMUs:
the controller FMU wraps :class:`HoveringController`.

Notes
-----
*Potential shaping* (eqs 41-42) with the quadratic artificial potential of eq 39:
``g = W delta`` with ``delta = [dalpha, dbeta, dgamma, dR]`` is the gradient of
Delta V, and ``T_C1 = alpha x g_a + beta x g_b + gamma x g_g + R x g_R``,
``F_C1 = -g_R``.  The closed loop stays Hamiltonian with F_C (eq 36) conserved.

*The paper's dissipation* (eqs 68-69) multiplies the unit vectors of the relative
angular velocity w = I^-1 Pi - omega gamma and the relative velocity
v = P/m - omega gamma x R by eta13(t) (F_C - F_C(z_e)).  Its magnitude does not
vanish with |v|: in continuous time it is a discontinuous (sliding-mode-like)
feedback.  ``epsilon > 0`` replaces v/|v| by v/sqrt(|v|^2 + e^2) with
e = epsilon omega_T (angular) and e = epsilon omega_T R_e (linear), for which
dF_C/dt = eta13 (F_C - F_C(z_e)) (|w|^2/sqrt(|w|^2+e^2) + ...) <= 0 still holds.
With ``epsilon = 0`` the exact law is applied and 0/0 is taken as 0.
(The first line of eq 70 has absolute-value bars that would make the rate >= 0;
the second line, with eta13 < 0, is the correct rate.)

*The damping law* (beyond the paper) ``T_C2 = -D_w w``, ``F_C2 = -D_v v`` gives
dF_C/dt = -(w' D_w w + v' D_v v) <= 0 and, by LaSalle, asymptotic stability.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from .dynamics import Model, _components, _cross, _pack
from .equilibrium import Equilibrium, find_equilibrium
from .params import Config, Dissipation, ParameterError, Shaping

__all__ = ["HoveringController", "make_controller", "LAW_CODES"]

#: Integer codes of the controller FMU's ``law`` parameter.
LAW_CODES = {"none": 0, "paper": 1, "damping": 2}


@dataclass(frozen=True)
class HoveringController:
    """Potential shaping plus an energy-dissipation law, about the equilibrium z_e.

    Parameters
    ----------
    model, equilibrium
        The plant model and the relative equilibrium to hover at.
    shaping : Shaping
        Artificial potential gains W (eq 39).
    dissipation : Dissipation
        Law "none" (potential shaping only), "paper" (eqs 68-69) or "damping".
    max_torque, max_force : float
        Actuator limits on |T| [N m] and |F| [N]; the vector is scaled down to the
        limit (direction kept).  ``inf`` means unlimited.
    """

    model: Model
    equilibrium: Equilibrium
    shaping: Shaping
    dissipation: Dissipation = Dissipation()
    max_torque: float = np.inf
    max_force: float = np.inf

    def __post_init__(self) -> None:
        for name in ("max_torque", "max_force"):
            value = getattr(self, name)
            if not value > 0.0:
                raise ParameterError(f"controller.{name}: must be > 0 (inf for unlimited), got {value}")
        F_e = float(self._F(self.equilibrium.z_e))
        object.__setattr__(self, "energy_at_equilibrium", F_e)

    # ------------------------------------------------------------- energies
    # The hot paths below use the component arithmetic of :mod:`.dynamics` (floats for
    # one state, columns for a batch): np.cross on 3-vectors costs ~15 us a call.
    def _F(self, z: np.ndarray) -> np.ndarray:
        """Variational Lagrangian F = H - sum mu_i C_i (eq 12)."""
        c = _components(z)
        a, b, g = c[3:6], c[6:9], c[9:12]
        dot = lambda u, v: u[0] * v[0] + u[1] * v[1] + u[2] * v[2]  # noqa: E731
        C = (0.5 * dot(a, a), 0.5 * dot(b, b), 0.5 * dot(g, g), dot(a, b), dot(a, g), dot(b, g))
        mu = self.equilibrium.multipliers.tolist()
        return self.model.hamiltonian(z) - sum(m * ci for m, ci in zip(mu, C))

    def artificial_potential(self, z: np.ndarray) -> np.ndarray:
        """Delta V (eq 39) [J]."""
        d = np.asarray(z, dtype=float)[..., 3:15] - self.equilibrium.z_e[3:15]
        return 0.5 * np.sum((d @ self.shaping.W) * d, axis=-1)

    def modified_energy(self, z: np.ndarray) -> np.ndarray:
        """F_C(z) = F(z) + Delta V (eq 36) [J]: conserved under potential shaping."""
        return self._F(z) + self.artificial_potential(z)

    def energy_error(self, z: np.ndarray) -> np.ndarray:
        """F_C(z) - F_C(z_e) [J]: >= 0 near a stable z_e, driven to 0 by dissipation."""
        return self.modified_energy(z) - self.energy_at_equilibrium

    # ------------------------------------------------------------- control laws
    def shaping_control(self, z: np.ndarray) -> np.ndarray:
        """Potential shaping torque and force [T_C1, F_C1] (eqs 41-42)."""
        z = np.asarray(z, dtype=float)
        g = _components((z[..., 3:15] - self.equilibrium.z_e[3:15]) @ self.shaping.W)
        c = _components(z)
        T = [0.0, 0.0, 0.0]
        for k in range(4):  # alpha x g_alpha + beta x g_beta + gamma x g_gamma + R x g_R
            cr = _cross(*c[3 + 3 * k:6 + 3 * k], *g[3 * k:3 * k + 3])
            T = [T[i] + cr[i] for i in range(3)]
        return _pack((*T, -g[9], -g[10], -g[11]), z)

    def eta13(self, t: float | np.ndarray) -> float | np.ndarray:
        """Scheduled gain eta13(t) = base * growth**(t / time) (the paper: -1.6^(t/1e4) 1e-2)."""
        d = self.dissipation
        return d.eta13_base * d.eta13_growth ** (t / d.eta13_time)

    def dissipation_control(self, t: float | np.ndarray, z: np.ndarray) -> np.ndarray:
        """Energy dissipation torque and force [T_C2, F_C2] (eqs 68-69, or the damping law)."""
        d = self.dissipation
        if d.law == "none":
            return np.zeros(np.shape(z)[:-1] + (6,))
        m = self.model
        c = _components(z)
        w = [c[i] / I - m.omega * c[9 + i] for i, I in enumerate((m.Ixx, m.Iyy, m.Izz))]
        v = _components(m.relative_velocity(z))
        if d.law == "damping":
            return _pack(tuple(-k * x for k, x in zip(d.damping_w + d.damping_v, (*w, *v))), z)
        gain = self.eta13(t) * self.energy_error(z)  # t: a time, or one per state
        e_w = d.epsilon * m.omega
        e_v = d.epsilon * m.omega * self.equilibrium.R_e
        return _pack((*_unit(w, e_w, gain), *_unit(v, e_v, gain)), z)

    def control(self, t: float | np.ndarray, z: np.ndarray) -> np.ndarray:
        """Full law u = [T_C, F_C] = shaping + dissipation (eqs 71-72), saturated to the limits."""
        u = self.shaping_control(z) + self.dissipation_control(t, z)
        return _saturate(_saturate(u, slice(0, 3), self.max_torque), slice(3, 6), self.max_force)


def _unit(v: list, eps: float, gain: Any) -> tuple:
    """gain * v / sqrt(|v|^2 + eps^2); for eps = 0 the exact unit vector with 0/0 taken as 0."""
    n = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2] + eps * eps) ** 0.5
    k = np.divide(gain, n, out=np.zeros_like(n, dtype=float), where=n > 0.0) if np.ndim(n) else \
        (gain / n if n > 0.0 else 0.0 * gain)
    return k * v[0], k * v[1], k * v[2]


def _saturate(u: np.ndarray, part: slice, limit: float) -> np.ndarray:
    if not np.isfinite(limit):
        return u
    n = np.linalg.norm(u[..., part], axis=-1, keepdims=True)
    scale = np.minimum(1.0, limit / np.maximum(n, 1e-300))
    u = u.copy()
    u[..., part] *= scale
    return u


def make_controller(config: Config, law: str | None = None, model: Model | None = None,
                    equilibrium: Equilibrium | None = None, shaping: bool = True) -> HoveringController:
    """The controller a config describes; ``law`` overrides ``[dissipation] law``.

    Parameters
    ----------
    shaping : bool
        False gives a zero artificial potential (used for the uncontrolled scenario).
    """
    model = model or Model(config.asteroid, config.spacecraft)
    equilibrium = equilibrium or find_equilibrium(config, model)
    diss = config.dissipation if law is None else replace(config.dissipation, law=law)
    return HoveringController(model, equilibrium, config.shaping if shaping else Shaping(), diss)
