"""Linearisation of the closed loop at z_e with python-control, and the linear cross-check.

This module is the eigenvalue side of the stability story: the energy-Casimir
method (:mod:`asteroid_hover.analysis.energy_casimir`) gives a *sufficient* condition for
Lyapunov stability; the linearisation of the closed loop gives the spectrum.  The
two must not contradict each other, and where they differ in strength the
difference is reported, not hidden.

Pieces
------
*Systems.*  :func:`plant_system` is the plant (eq 9) as a python-control
``NonlinearIOSystem`` (states z, inputs T and F, outputs z);
:func:`controller_system` wraps any control law ``u = law(t, z)`` as a static
``NonlinearIOSystem``; :func:`closed_loop_system` connects them with
``control.interconnect`` (an external disturbance torque/force ``dT``, ``dF``
enters the plant's inputs in sum with the controller's output).

*Two linearisations.*  :func:`linearize_closed_loop` uses ``control.linearize``.
Its finite difference is one-sided with a fixed absolute step (1e-6) and no
scaling, which is useless for states of size 1e3 (positions, momenta) next to
rates of 1e-4.  So the plant is built on *scaled* states x = z / s with
s = :data:`~asteroid_hover.core.components.STATE_SCALE` (1e2 for Pi, 1 for the
direction cosines, 1e3 for R and P), linearised there, and the forward and
backward differences of ``control.linearize`` (eps = +h and -h) are averaged
into a central difference.  :func:`analytic_closed_loop` is the exact path:
:meth:`Model.jacobian` plus :func:`controller_jacobian` (closed forms for potential
shaping, the damping law and linear feedback; the paper's dissipation law has no
first-order term, see below), wrapped with ``control.ss``.  The tests require the
two to agree to a relative 1e-6.

*Reduced model* (:mod:`.reduced`).  The 18-state linearisation has six zero
eigenvalues transverse to the Casimir level set Sigma (eq 5); the cases are analysed in
the 12 tangent coordinates xi = [dPi, theta, dR, dP], where A V = V A_r exactly.

*Spectra and verdicts* (:mod:`.spectra`).  Each case's eigenvalues, with a round-off
bound on each, give the linear verdict, set beside the energy-Casimir certificate
(:func:`~asteroid_hover.analysis.spectra.cross_check`).

*The paper's dissipation law* (eqs 68-69) is eta13 (F_C - F_C(z_e)) times a unit
vector.  F_C - F_C(z_e) is quadratic at z_e (z_e is a critical point of F_C), and
the unit vector is bounded, so the law is O(|dz|^2) / max(|dz|, e): it has no
first-order term, and the linearisation of the full law equals that of potential
shaping alone.  :func:`dissipation_fd_study` shows it numerically: the central
difference of the dissipation term goes to 0 with the step.

*Sampled data* (:mod:`.sampled`).  Co-simulation samples the controller every
communication step h; :meth:`LinearAnalysis.sampled_rows` and :func:`pumps_energy` give,
per coupling scheme and step, the rate the scheme adds to each mode of a case's loop.

Examples
--------
>>> from asteroid_hover.core.params import load_config
>>> from asteroid_hover.io import PAPER_CONFIG
>>> from asteroid_hover.analysis.linear import LinearAnalysis
>>> la = LinearAnalysis(load_config(PAPER_CONFIG))
>>> r = la.case("uncontrolled")
>>> r.linear_verdict, r.energy_casimir_stable, r.agreement
('linearly unstable', False, True)
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any, Callable, Iterable, Sequence

import control as ct
import numpy as np

from ..core.controllers import ROBUST_STATE_NAMES, HoveringController
from ..core.dynamics import GAMMA, Model, hat
from .energy_casimir import StabilityResult, analyse, entry_accuracy
from .reduced import REDUCED_NAMES, REDUCED_SCALE, reduced_plant
from .sampled import (DEFAULT_HORIZON, FAITHFUL_TOLERANCE, SCHEMES, SampledRow, is_faithful, loop_grows,
                      max_faithful_step, sampled_row, scheme_pumps, scheme_rates)
from .spectra import (axis_bound, classify_spectrum, cross_check, match_eigenvalues, scaled_eigenvalues,
                      sort_eigenvalues, spectrum_bounds)
from .verdicts import combined, ec_word
from ..core.equilibrium import Equilibrium
from ..core.params import Config
from ..core.setup import Setup

from ..core.components import STATE_SCALE as _STATE_SCALE

__all__ = [
    "CASES", "DYNAMIC_CASES", "ALL_CASES", "STATE_SCALE", "STATE_SIGNALS", "INPUT_SIGNALS", "LinearFeedback",
    "CaseResult", "LinearAnalysis", "plant_system", "controller_system", "dynamic_controller_system",
    "closed_loop_system", "linearize_closed_loop", "linearize_dynamic_closed_loop", "controller_jacobian",
    "controller_state_jacobians", "analytic_closed_loop", "lqr_design", "pumps_energy", "dissipation_fd_study",
]

#: The closed-loop cases of the cross-check, in report order (static state feedback).
CASES = ("uncontrolled", "shaping", "full", "damping", "lqr")
#: Cases whose controller has internal states (the robust law's observers): linearised
#: with those states appended, 20 reduced states; shown beside CASES.
DYNAMIC_CASES = ("robust",)
ALL_CASES = CASES + DYNAMIC_CASES

#: Scales of the 18 states used for the finite differences (Pi, alpha..gamma, R, P).
STATE_SCALE = np.asarray(_STATE_SCALE, dtype=float)

_AX = ("x", "y", "z")
#: python-control signal names of the state (= plant output) and of the plant input.
STATE_SIGNALS = tuple(f"{b}_{a}" for b in ("Pi", "alpha", "beta", "gamma", "R", "P") for a in _AX)
INPUT_SIGNALS = tuple(f"{b}_{a}" for b in ("T", "F") for a in _AX)


# --------------------------------------------------------------------------- systems
def plant_system(model: Model, scale: np.ndarray | None = None, name: str = "plant") -> ct.NonlinearIOSystem:
    """The plant (eq 9) as a ``NonlinearIOSystem``: states z (or z / scale), inputs T, F, outputs z.

    Parameters
    ----------
    scale : ndarray (18,), optional
        With a scale the states are x = z / scale (so that python-control's fixed
        finite-difference step is relative); the outputs are the physical z either way.
    """
    s = np.ones(18) if scale is None else np.asarray(scale, dtype=float)
    states = [f"x_{n}" for n in STATE_SIGNALS] if scale is not None else list(STATE_SIGNALS)

    def updfcn(t, x, u, params):
        return model.vector_field(s * x, u) / s

    def outfcn(t, x, u, params):
        return s * x

    return ct.nlsys(updfcn, outfcn, states=states, inputs=list(INPUT_SIGNALS),
                    outputs=list(STATE_SIGNALS), name=name)


def controller_system(law: Callable[[float, np.ndarray], np.ndarray], name: str = "controller") -> ct.NonlinearIOSystem:
    """A static state-feedback law ``u = law(t, z)`` as a ``NonlinearIOSystem`` (inputs z, outputs T, F)."""

    def outfcn(t, x, z, params):
        z = np.asarray(z, dtype=float)
        if not np.any(z):
            # python-control's interconnect evaluates every subsystem once with its
            # inputs at 0 before propagating the signals (_compute_static_io); z = 0
            # is not a state (no attitude, R = 0), so answer 0 instead of dividing by 0.
            return np.zeros(6)
        return np.asarray(law(t, z), dtype=float)

    return ct.nlsys(None, outfcn, inputs=list(STATE_SIGNALS), outputs=list(INPUT_SIGNALS), name=name)


def dynamic_controller_system(controller: HoveringController, name: str = "controller") -> ct.NonlinearIOSystem:
    """A law with internal states x (the robust law) as a ``NonlinearIOSystem``: states x /
    ``controller.state_scale``, inputs z, outputs T, F (``control(t, z, x)``)."""
    sx = controller.state_scale

    def updfcn(t, x, z, params):
        z = np.asarray(z, dtype=float)
        if not np.any(z):  # python-control's first evaluation at zero inputs (see controller_system)
            return np.zeros(len(sx))
        return controller.state_derivative(t, z, sx * x) / sx

    def outfcn(t, x, z, params):
        z = np.asarray(z, dtype=float)
        if not np.any(z):
            return np.zeros(6)
        return controller.control(t, z, sx * x)

    return ct.nlsys(updfcn, outfcn, states=[f"x_{n}" for n in ROBUST_STATE_NAMES[:len(sx)]],
                    inputs=list(STATE_SIGNALS), outputs=list(INPUT_SIGNALS), name=name)


def linearize_dynamic_closed_loop(model: Model, controller: HoveringController, z_e: np.ndarray,
                                  eps: float = 1e-6) -> ct.StateSpace:
    """:func:`linearize_closed_loop` for a law with internal states: ``control.linearize`` (scaled,
    central) of the plant interconnected with :func:`dynamic_controller_system`, at z_e and x =
    the law's initial state there; states [z, x] in physical units."""
    s = np.r_[STATE_SCALE, controller.state_scale]
    cl = closed_loop_system(plant_system(model, STATE_SCALE), dynamic_controller_system(controller))
    x0 = np.r_[z_e, controller.initial_state(z_e)] / s
    fwd, back = (ct.linearize(cl, x0, np.zeros(6), eps=e) for e in (eps, -eps))
    A, B = 0.5 * (fwd.A + back.A), 0.5 * (fwd.B + back.B)
    names = list(STATE_SIGNALS) + list(ROBUST_STATE_NAMES[:controller.n_states])
    return ct.ss(A * s[:, None] / s[None, :], B * s[:, None], np.eye(len(s)), np.zeros((len(s), 6)),
                 states=names, inputs=[f"d{n}" for n in INPUT_SIGNALS], outputs=names, name="closed_loop_fd")


def closed_loop_system(plant: ct.NonlinearIOSystem, controller: ct.NonlinearIOSystem,
                       name: str = "closed_loop") -> ct.InterconnectedSystem:
    """``control.interconnect`` of plant and controller; the disturbance dT, dF adds to T, F."""
    return ct.interconnect(
        [plant, controller], inplist=list(INPUT_SIGNALS),
        inputs=[f"d{n}" for n in INPUT_SIGNALS], outlist=list(STATE_SIGNALS),
        outputs=list(STATE_SIGNALS), name=name)


def linearize_closed_loop(model: Model, law: Callable[[float, np.ndarray], np.ndarray],
                          z_e: np.ndarray, t: float = 0.0, eps: float = 1e-6,
                          scale: np.ndarray | None = STATE_SCALE, central: bool = True) -> ct.StateSpace:
    """Closed loop linearised by ``control.linearize`` at z_e, returned in physical coordinates z.

    The linearisation is done on the scaled states x = z / scale; with
    ``central=True`` the forward (eps) and backward (-eps) differences of
    ``control.linearize`` are averaged (a central difference, error O(eps^2)).
    ``scale=None, central=False`` is python-control's plain behaviour.
    """
    s = np.ones(18) if scale is None else np.asarray(scale, dtype=float)
    cl = closed_loop_system(plant_system(model, scale), controller_system(law))
    x0 = np.asarray(z_e, dtype=float) / s
    u0 = np.zeros(6)
    lin = ct.linearize(cl, x0, u0, t=t, eps=eps)
    A, B = lin.A, lin.B
    if central:
        back = ct.linearize(cl, x0, u0, t=t, eps=-eps)
        A, B = 0.5 * (A + back.A), 0.5 * (B + back.B)
    # x = z / s:  A_z = S A_x S^-1, B_z = S B_x (outputs are already z, C = S).
    Az = A * s[:, None] / s[None, :]
    Bz = B * s[:, None]
    return ct.ss(Az, Bz, np.eye(18), np.zeros((18, 6)), states=list(STATE_SIGNALS),
                 inputs=[f"d{n}" for n in INPUT_SIGNALS], outputs=list(STATE_SIGNALS),
                 name="closed_loop_fd")


# --------------------------------------------------------------- controller Jacobians
@dataclass(frozen=True)
class LinearFeedback:
    """Linear state feedback u = -K_z (z - z_e) with K_z of shape (6, 18) (e.g. an LQR gain)."""

    K: np.ndarray
    z_e: np.ndarray

    def control(self, t: float, z: np.ndarray) -> np.ndarray:
        return -(np.asarray(z, dtype=float) - self.z_e) @ self.K.T

    def jacobian(self) -> np.ndarray:
        return -self.K


def _shaping_jacobian(ctrl: HoveringController, z: np.ndarray) -> np.ndarray:
    """d[T_C1, F_C1]/dz (eqs 41-42), exact for any z.

    T = sum_b b x g_b + R x g_R with g = W delta:
    dT/db = -hat(g_b), dT/d delta = [hat(alpha) hat(beta) hat(gamma) hat(R)] W, dF/d delta = -W_R.
    """
    W = ctrl.shaping.W
    g = W @ (z[3:15] - ctrl.equilibrium.z_e[3:15])
    J = np.zeros((6, 18))
    lever = np.hstack([hat(z[3 * k + 3:3 * k + 6]) for k in range(4)])  # 3x12: alpha, beta, gamma, R
    J[0:3, 3:15] = lever @ W
    for k in range(4):
        J[0:3, 3 + 3 * k:6 + 3 * k] -= hat(g[3 * k:3 * k + 3])
    J[3:6, 3:15] = -W[9:12, :]
    return J


def _damping_jacobian(ctrl: HoveringController, z: np.ndarray) -> np.ndarray:
    """d[-D_w w, -D_v v]/dz with w = I^-1 Pi - omega gamma, v = P/m - omega gamma x R."""
    m = ctrl.model
    Dw = np.asarray(ctrl.dissipation.damping_w)
    Dv = np.asarray(ctrl.dissipation.damping_v)
    dw = np.zeros((3, 18))
    dw[:, 0:3] = np.diag(1.0 / m.inertia)
    dw[:, GAMMA] = -m.omega * np.eye(3)
    dv = np.zeros((3, 18))
    dv[:, 15:18] = np.eye(3) / m.m
    dv[:, GAMMA] = m.omega * hat(z[12:15])       # d(gamma x R)/d gamma = -hat(R)
    dv[:, 12:15] = -m.omega * hat(z[GAMMA])      # d(gamma x R)/dR = hat(gamma)
    return np.vstack([-Dw[:, None] * dw, -Dv[:, None] * dv])


def _central_fd(law: Callable[[float, np.ndarray], np.ndarray], t: float, z: np.ndarray,
                step: float = 1e-6, scale: np.ndarray = STATE_SCALE) -> np.ndarray:
    """Central difference d law/dz with relative steps step * scale (6x18)."""
    J = np.zeros((6, 18))
    for k in range(18):
        dz = np.zeros(18)
        dz[k] = step * scale[k]
        J[:, k] = (np.asarray(law(t, z + dz)) - np.asarray(law(t, z - dz))) / (2.0 * dz[k])
    return J


def controller_jacobian(controller: Any, z: np.ndarray | None = None, t: float = 0.0) -> np.ndarray:
    """du/dz (6x18) of a static control law at z (default: at its equilibrium).

    Closed forms for :class:`~asteroid_hover.core.controllers.HoveringController`
    (potential shaping; the damping law; the paper's law at z_e, where its
    derivative is exactly zero) and :class:`LinearFeedback`; any other object with
    ``control(t, z)`` gets a scaled central difference.  A law with internal states
    (the robust law) has no static du/dz: ValueError (its loop is linearised with
    :func:`controller_state_jacobians`, see :func:`analytic_closed_loop`).
    """
    if isinstance(controller, LinearFeedback):
        return controller.jacobian()
    if isinstance(controller, HoveringController):
        if controller.n_states:
            raise ValueError(f"the {controller.dissipation.law} law has internal states: du/dz alone does not "
                             "describe it (use controller_state_jacobians)")
        z_e = controller.equilibrium.z_e
        z = z_e if z is None else np.asarray(z, dtype=float)
        J = _shaping_jacobian(controller, z)
        law = controller.dissipation.law
        if law == "damping":
            J = J + _damping_jacobian(controller, z)
        elif law == "paper" and not np.array_equal(z, z_e):
            # Away from z_e the paper's law has a first-order term: difference it.
            J = J + _central_fd(controller.dissipation_control, t, z)
        # law == "paper" at z_e: eta13 (F_C - F_C(z_e)) u is O(|dz|^2), derivative 0.
        return J
    z = np.asarray(z, dtype=float)
    return _central_fd(controller.control, t, z)


def analytic_closed_loop(model: Model, controller: Any, z_e: np.ndarray) -> ct.StateSpace:
    """The closed-loop linearisation at z_e as a ``control.ss`` named ``closed_loop`` (inputs dT, dF,
    outputs the states).

    A static law: A + G K (18 states).  A law with internal states x (the robust law):
    [[A + G K_z, G K_x], [X_z, X_x]] on [z, x] (:func:`controller_state_jacobians`, at x =
    its initial state at z_e), 18 + n_x states.
    """
    A, G = model.jacobian(z_e)
    inputs = [f"d{n}" for n in INPUT_SIGNALS]
    if isinstance(controller, HoveringController) and controller.n_states:
        Kz, Kx, Xz, Xx = controller_state_jacobians(controller, z_e)
        names = list(STATE_SIGNALS) + list(ROBUST_STATE_NAMES)
        n = len(names)
        return ct.ss(np.block([[A + G @ Kz, G @ Kx], [Xz, Xx]]), np.vstack([G, np.zeros((n - 18, 6))]),
                     np.eye(n), np.zeros((n, 6)), states=names, inputs=inputs, outputs=names, name="closed_loop")
    K = controller_jacobian(controller, z_e)
    return ct.ss(A + G @ K, G, np.eye(18), np.zeros((18, 6)), states=list(STATE_SIGNALS),
                 inputs=inputs, outputs=list(STATE_SIGNALS), name="closed_loop")


# --------------------------------------------------------------------- reduced model
def _reduced_ss(Ar: np.ndarray, Br: np.ndarray, name: str,
                names: Sequence[str] = REDUCED_NAMES) -> ct.StateSpace:
    n = len(names)
    return ct.ss(Ar, Br, np.eye(n), np.zeros((n, 6)), states=list(names),
                 inputs=list(INPUT_SIGNALS), outputs=list(names), name=name)


def controller_state_jacobians(controller: HoveringController, z: np.ndarray | None = None,
                               step: float = 1e-6) -> tuple[np.ndarray, ...]:
    """du/dz, du/dx, dx'/dz, dx'/dx of a controller with internal states x, at z (default z_e)
    and x = its :meth:`~asteroid_hover.core.controllers.HoveringController.initial_state` there.

    du/dz is the shaping's closed form plus a central difference of the dissipation
    term; the rest are central differences with relative steps ``step`` times the state
    scales (the robust law is smooth and at most cubic in the states: error ~ step^2).
    """
    z = controller.equilibrium.z_e if z is None else np.asarray(z, dtype=float)
    x = controller.initial_state(z)
    sx = controller.state_scale
    Kz = _shaping_jacobian(controller, z) + _central_fd(lambda t, zz: controller.dissipation_control(t, zz, x),
                                                        0.0, z, step)
    Xz = np.column_stack([(controller.state_derivative(0.0, z + dz, x) - controller.state_derivative(0.0, z - dz, x))
                          / (2 * dz[k]) for k, dz in enumerate(np.diag(step * STATE_SCALE))])
    Kx, Xx = (np.column_stack([(f(x + dx) - f(x - dx)) / (2 * dx[k]) for k, dx in enumerate(np.diag(step * sx))])
              for f in (lambda xx: controller.control(0.0, z, xx), lambda xx: controller.state_derivative(0.0, z, xx)))
    return Kz, Kx, Xz, Xx


# ------------------------------------------------------------------------------ LQR
#: Bryson's-rule maxima of the LQR baseline: state per component, input per component.
LQR_STATE_MAX = dict(dPi=1e-4, theta=np.deg2rad(0.1), dR=1.0, dP=1e-3)   # rad/s, rad, m, m/s
LQR_INPUT_MAX = dict(T=1.0, F=0.1)                                        # N m, N


def lqr_design(model: Model, z_e: np.ndarray, state_max: dict[str, float] | None = None,
               input_max: dict[str, float] | None = None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """LQR baseline on the reduced model, Bryson's rule: Q = diag(1/x_max^2), R = diag(1/u_max^2).

    Maxima (defaults :data:`LQR_STATE_MAX`, :data:`LQR_INPUT_MAX`): angular rate
    error 1e-4 rad/s (dPi_max = I_k 1e-4), attitude 0.1 deg, position 1 m,
    velocity 1 mm/s (dP_max = m 1e-3); torque 1 N m, force 0.1 N (the order of
    the potential-shaping law's peak effort on eq 67).

    Returns (K_r (6x12, u = -K_r xi), Q, R).
    """
    sm = {**LQR_STATE_MAX, **(state_max or {})}
    im = {**LQR_INPUT_MAX, **(input_max or {})}
    xmax = np.r_[model.inertia * sm["dPi"], [sm["theta"]] * 3, [sm["dR"]] * 3, [model.m * sm["dP"]] * 3]
    umax = np.r_[[im["T"]] * 3, [im["F"]] * 3]
    Q = np.diag(1.0 / xmax**2)
    Rw = np.diag(1.0 / umax**2)
    Ar, Br, _, _ = reduced_plant(model, z_e)
    # Solve in scaled coordinates for conditioning, map back: xi = D x.
    D = REDUCED_SCALE
    K_s, _, _ = ct.lqr(Ar * D[None, :] / D[:, None], Br / D[:, None], Q * np.outer(D, D), Rw)
    K = np.asarray(K_s) / D[None, :]
    return K, Q, Rw


# ------------------------------------------------------------------- the analysis
@dataclass
class CaseResult:
    """Linearisation and cross-check of one closed-loop case."""

    name: str
    controller: Any
    A_full: np.ndarray
    A_reduced: np.ndarray
    K_full: np.ndarray                 # du/dz (6x18)
    K_reduced: np.ndarray              # du/dxi (6x12)
    eigenvalues_full: np.ndarray
    eigenvalues_reduced: np.ndarray
    casimir_eigenvalues: np.ndarray    # the six unmatched full eigenvalues (~0)
    reduced_mismatch: float            # relative, reduced vs full
    B_reduced: np.ndarray              # d xi_dot / du (12x6)
    energy_casimir: StabilityResult | None
    energy_casimir_stable: bool
    dissipative: bool
    linear_verdict: str
    agreement: bool
    outcome: str
    note: str = ""
    #: Names and scales of the reduced states: xi, then a dynamic controller's internal states.
    reduced_names: tuple[str, ...] = REDUCED_NAMES
    reduced_scale: np.ndarray = field(default_factory=lambda: REDUCED_SCALE)
    #: Round-off bound [1/s] of the real part of the eigenvalue nearest to deciding the verdict
    #: (:func:`spectrum_bounds`): real parts within their bounds count as on the imaginary axis.
    axis_bound: float = float("nan")

    @property
    def max_real_part(self) -> float:
        return float(np.max(self.eigenvalues_reduced.real))

    @property
    def certified(self) -> bool | None:
        """The energy-Casimir certificate (None: the test does not apply to this law; False also
        when undecided within numerical precision, see :attr:`certificate`)."""
        return None if self.energy_casimir is None else self.energy_casimir_stable

    @property
    def certificate(self) -> str:
        """The energy-Casimir status word (:mod:`.verdicts`), ``not applicable`` for LQR."""
        return ec_word(None if self.energy_casimir is None else self.energy_casimir.status)

    @property
    def verdict(self) -> tuple[str, str]:
        """The combined verdict and its reason (:func:`.verdicts.combined`)."""
        return combined(self.certificate, self.linear_verdict)

    @property
    def reduced_ss(self) -> ct.StateSpace:
        return _reduced_ss(self.A_reduced, self.B_reduced, f"{self.name}_reduced", self.reduced_names)

    def damp(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(wn, zeta, poles) of the reduced closed loop via ``control.damp`` (no printing)."""
        D = self.reduced_scale  # similarity transform: same poles, better conditioned
        n = D.size
        As = self.A_reduced * D[None, :] / D[:, None]
        wn, zeta, poles = ct.damp(ct.ss(As, np.zeros((n, 1)), np.eye(n), np.zeros((n, 1))), doprint=False)
        return np.asarray(wn), np.asarray(zeta), np.asarray(poles)

    def as_dict(self) -> dict[str, Any]:
        """The JSON content of ``asteroid-hover linear`` for this case."""
        pairs = lambda ev: [[float(e.real), float(e.imag)] for e in ev]  # noqa: E731
        return {
            "eigenvalues_reduced": pairs(self.eigenvalues_reduced),
            "eigenvalues_full": pairs(self.eigenvalues_full),
            "max_real_part": self.max_real_part,
            "imaginary_axis_bound": self.axis_bound,
            "energy_casimir_stable": self.energy_casimir_stable,
            "energy_casimir": self.certificate,
            "energy_casimir_margin": None if self.energy_casimir is None else self.energy_casimir.margin,
            "energy_casimir_margin_bound": None if self.energy_casimir is None else self.energy_casimir.margin_bound,
            "linear_verdict": self.linear_verdict,
            "verdict": self.verdict[0],
            "verdict_reason": self.verdict[1],
            "agreement": self.agreement,
            "outcome": self.outcome,
            "reduced_vs_full_mismatch": self.reduced_mismatch,
            "note": self.note,
        }


class LinearAnalysis:
    """All linear results for one config: cases, reduced model, sampled data.

    Parameters
    ----------
    setup : Setup or Config
        The worked-out setup (a config is worked out here).
    damping : (D_w, D_v), optional
        Overrides ``[dissipation] damping_w, damping_v`` for the damping case.
    """

    def __init__(self, setup: Setup | Config,
                 damping: tuple[Sequence[float], Sequence[float]] | None = None) -> None:
        self.setup = Setup.of(setup)
        self.config = self.setup.config
        self.model = self.setup.model
        self.equilibrium: Equilibrium = self.setup.equilibrium
        self.z_e = self.equilibrium.z_e
        self.Ar, self.Br, self.V, self.invariance_residual = reduced_plant(self.model, self.z_e)
        self.damping = damping
        self._cases: dict[str, CaseResult] = {}

    # ------------------------------------------------------------ controllers
    def controller(self, case: str) -> Any:
        setup = self.setup
        if case == "uncontrolled":
            return setup.controller("none", shaping=False)
        if case == "shaping":
            return setup.controller("none")
        if case == "full":
            return setup.controller("paper")
        if case == "damping":
            ctrl = setup.controller("damping")
            if self.damping is not None:
                diss = replace(ctrl.dissipation, damping_w=tuple(self.damping[0]), damping_v=tuple(self.damping[1]))
                ctrl = HoveringController(setup.model, setup.equilibrium, ctrl.shaping, diss)
            return ctrl
        if case == "lqr":
            return LinearFeedback(self.lqr_gain @ np.linalg.pinv(self.V), self.z_e)
        if case == "robust":
            return setup.controller("robust")
        raise ValueError(f"case: must be one of {ALL_CASES}, got {case!r}")

    @cached_property
    def lqr_gain(self) -> np.ndarray:
        """K_r of the LQR baseline (u = -K_r xi), see :func:`lqr_design`."""
        return lqr_design(self.model, self.z_e)[0]

    @cached_property
    def entry_accuracy(self) -> float:
        """Relative accuracy of the linearisation's entries (:func:`.energy_casimir.entry_accuracy`)."""
        return entry_accuracy(self.model, self.equilibrium)

    @cached_property
    def ec_uncontrolled(self) -> StabilityResult:
        return analyse(self.model, self.equilibrium)

    @cached_property
    def ec_shaping(self) -> StabilityResult:
        return analyse(self.model, self.equilibrium, self.config.shaping)

    # ------------------------------------------------------------------ cases
    def case(self, name: str) -> CaseResult:
        if name not in self._cases:
            self._cases[name] = self._analyse_case(name)
        return self._cases[name]

    def cases(self) -> dict[str, CaseResult]:
        return {n: self.case(n) for n in CASES}

    def _analyse_dynamic_case(self, name: str) -> CaseResult:
        """A controller with internal states x: the loop [z, x] (26 states), reduced to [xi, x] (20).

        The robust law's observer errors are decoupled to first order (separation): its
        spectrum is the damping law's with the robust gains, plus the omega_T observer's
        s^2 + l1 s + l2 and the disturbance observers' -L_T, -L_F (three each).
        """
        ctrl = self.controller(name)
        A, G = self.model.jacobian(self.z_e)
        Kz, Kx, Xz, Xx = controller_state_jacobians(ctrl)
        n_x = ctrl.n_states
        A_full = np.block([[A + G @ Kz, G @ Kx], [Xz, Xx]])
        A_red = np.block([[self.Ar + self.Br @ Kz @ self.V, self.Br @ Kx], [Xz @ self.V, Xx]])
        B_red = np.vstack([self.Br, np.zeros((n_x, 6))])
        scale_full = np.r_[STATE_SCALE, ctrl.state_scale]
        scale_red = np.r_[REDUCED_SCALE, ctrl.state_scale]
        ev_full = sort_eigenvalues(scaled_eigenvalues(A_full, scale_full))
        ev_red = sort_eigenvalues(scaled_eigenvalues(A_red, scale_red))
        mismatch, rest = match_eigenvalues(ev_red, ev_full)
        w, bounds = spectrum_bounds(A_red * scale_red[None, :] / scale_red[:, None], self.entry_accuracy)
        verdict = classify_spectrum(w, bounds=bounds)
        ec = self.ec_shaping
        agreement, outcome = cross_check(bool(ec.stable), verdict, True, ec.is_undecided)
        d = ctrl.dissipation
        note = ("shaping + damping on rates formed with the estimated omega_T, hover feedforward and "
                "disturbance observers; the observer errors decouple to first order, so the spectrum is the "
                f"damping law's (robust gains) plus the omega_T observer (s^2 + {d.observer_l1:g} s + "
                f"{d.observer_l2:g}) and -{d.dob_torque:g}, -{d.dob_force:g} 1/s (disturbance observers, "
                "three each). The energy-Casimir certificate is the shaping's; F_C is not a Lyapunov function "
                "of the loop with its observers.")
        K_full = np.hstack([Kz, Kx])
        return CaseResult(name, ctrl, A_full, A_red, K_full, np.hstack([Kz @ self.V, Kx]), ev_full, ev_red, rest,
                          mismatch, B_red, ec, bool(ec.stable), True, verdict, agreement, outcome, note,
                          reduced_names=REDUCED_NAMES + tuple(ROBUST_STATE_NAMES), reduced_scale=scale_red,
                          axis_bound=axis_bound(w, bounds))

    def _analyse_case(self, name: str) -> CaseResult:
        if name in DYNAMIC_CASES:
            return self._analyse_dynamic_case(name)
        ctrl = self.controller(name)
        A, G = self.model.jacobian(self.z_e)
        K = controller_jacobian(ctrl, self.z_e)
        A_full = A + G @ K
        Kr = K @ self.V
        A_red = self.Ar + self.Br @ Kr
        ev_full = sort_eigenvalues(scaled_eigenvalues(A_full, STATE_SCALE))
        ev_red = sort_eigenvalues(scaled_eigenvalues(A_red, REDUCED_SCALE))
        mismatch, rest = match_eigenvalues(ev_red, ev_full)
        w, bounds = spectrum_bounds(A_red * REDUCED_SCALE[None, :] / REDUCED_SCALE[:, None], self.entry_accuracy)
        verdict = classify_spectrum(w, bounds=bounds)
        note = ""
        if name == "uncontrolled":
            ec = self.ec_uncontrolled
            dissipative = False
        elif name in ("shaping", "full", "damping"):
            ec = self.ec_shaping
            dissipative = name != "shaping"
            if name == "full":
                note = ("eqs 68-69 are eta13 (F_C - F_C(z_e)) times a unit vector: quadratic, no "
                        "first-order term; the linearisation equals potential shaping alone, so it "
                        "cannot show the asymptotic convergence (a nonlinear effect).")
        else:  # lqr: not of potential-shaping form; the uncontrolled Hessian is indefinite
            ec = None
            dissipative = True
            note = ("LQR is not a potential-shaping law: the energy-Casimir method gives no "
                    "certificate (the uncontrolled Hessian is indefinite); its Lyapunov function is "
                    "the Riccati quadratic form.")
        ec_stable = bool(ec.stable) if ec is not None else False
        agreement, outcome = cross_check(ec_stable, verdict, dissipative, ec is not None and ec.is_undecided)
        return CaseResult(name, ctrl, A_full, A_red, K, Kr, ev_full, ev_red, rest, mismatch, self.Br,
                          ec, ec_stable, dissipative, verdict, agreement, outcome, note,
                          axis_bound=axis_bound(w, bounds))

    def reduced_ss(self, name: str | None = None) -> ct.StateSpace:
        """The reduced model as a ``StateSpace`` (inputs T, F): open loop, or closed loop of a case."""
        if name is None:
            return _reduced_ss(self.Ar, self.Br, "plant_reduced")
        return self.case(name).reduced_ss

    def fd_closed_loop(self, name: str, eps: float = 1e-6) -> ct.StateSpace:
        """``control.linearize`` (scaled, central) of the interconnected closed loop of a case
        (with the law's internal states for the robust case)."""
        ctrl = self.controller(name)
        if isinstance(ctrl, HoveringController) and ctrl.n_states:
            return linearize_dynamic_closed_loop(self.model, ctrl, self.z_e, eps=eps)
        return linearize_closed_loop(self.model, ctrl.control, self.z_e, eps=eps)

    def analytic_closed_loop(self, name: str) -> ct.StateSpace:
        return analytic_closed_loop(self.model, self.controller(name), self.z_e)

    # ------------------------------------------------------------ sampled data
    def sampled_rows(self, steps: Iterable[float] = (0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50),
                     case: str = "shaping", schemes: Sequence[str] = SCHEMES,
                     horizon: float = DEFAULT_HORIZON) -> list[SampledRow]:
        c = self.case(case)
        return [sampled_row(case, c.A_reduced, self.Ar, self.Br, c.K_reduced, float(h), s, horizon, self.entry_accuracy)
                for s in schemes for h in steps]

    def max_faithful_step(self, scheme: str, case: str = "shaping", horizon: float = DEFAULT_HORIZON,
                          tolerance: float = FAITHFUL_TOLERANCE) -> float:
        c = self.case(case)
        return max_faithful_step(c.A_reduced, self.Ar, self.Br, c.K_reduced, scheme, horizon, tolerance)

    def fastest_frequency(self, case: str = "shaping") -> float:
        return float(np.max(np.abs(self.case(case).eigenvalues_reduced)))

    def summary(self, steps: Iterable[float] = (0.1, 0.2, 0.5, 1, 2, 5, 10, 20, 50)) -> dict[str, Any]:
        """The JSON of ``asteroid-hover linear``: per case, plus ``sampled_data`` (shaping case)."""
        out: dict[str, Any] = {n: self.case(n).as_dict() for n in ALL_CASES}
        out["sampled_data"] = [
            {"case": r.case, "scheme": r.scheme, "step": r.step, "max_growth_rate": r.max_growth_rate,
             "max_added_rate": r.max_added_rate, "min_added_rate": r.min_added_rate,
             "pumps_energy": r.pumps_energy, "faithful": r.faithful}
            for r in self.sampled_rows(steps)]
        out["equilibrium"] = {"axis": self.equilibrium.axis, "R_e": self.equilibrium.R_e}
        out["reduced_model"] = {"states": list(REDUCED_NAMES), "invariance_residual": self.invariance_residual}
        return out


# ---------------------------------------------------------------- helpers for the CLI
def pumps_energy(config: Config, scheme: str, step: float, case: str = "shaping",
                 analysis: LinearAnalysis | None = None, horizon: float = DEFAULT_HORIZON) -> dict[str, Any]:
    """Does a coupling scheme at a communication step pump energy into the closed loop?

    For the co-simulation CLI's warning.  The closed loop of ``case`` (default the
    undamped potential-shaping loop, the critical one; the full law has the same
    linearisation) is discretised as in :func:`discrete_map`.  ``pumps`` is True
    when the sampled loop grows (a mode's ln|lambda|/h above its round-off bound,
    :func:`scheme_rates`) and the growth comes from the sampling (some mode's rate
    exceeds its continuous-time rate by more than that bound): warn on it.
    ``unstable``: the sampled loop grows at all; ``e_folding_s`` = 1 / growth rate
    (inf when not growing); ``faithful``: see :func:`max_faithful_step`.
    ``scheme`` accepts the co-simulation names: zoh-gauss-seidel is the zero-order
    hold u_k = K z_k; zoh-jacobi adds the one-step delay of SSP engines (about three
    times the growth).

    Examples
    --------
    >>> from asteroid_hover.core.params import load_config
    >>> from asteroid_hover.io import PAPER_CONFIG
    >>> w = pumps_energy(load_config(PAPER_CONFIG), "zoh-gauss-seidel", 1.0)
    >>> w["pumps"], round(w["e_folding_s"], -2)
    (True, 3700.0)
    """
    la = analysis or LinearAnalysis(config)
    c = la.case(case)
    h = float(step)
    r = scheme_rates(c.A_reduced, la.Ar, la.Br, c.K_reduced, h, scheme, rel=la.entry_accuracy)
    growth = r["max_growth_rate"]
    grows = loop_grows(r)
    return dict(scheme=r["scheme"], step=h, case=case, pumps=scheme_pumps(r), unstable=grows,
                max_growth_rate=growth, max_added_rate=r["max_added_rate"],
                e_folding_s=float(1.0 / growth) if grows else float("inf"),
                faithful=is_faithful(r, horizon, FAITHFUL_TOLERANCE), horizon=float(horizon))


def dissipation_fd_study(analysis: LinearAnalysis, steps: Sequence[float] = (1e-2, 1e-3, 1e-4, 1e-5, 1e-6, 1e-7),
                         t: float = 0.0) -> list[dict[str, float]]:
    """Central finite differences of the paper's dissipation term (eqs 68-69) at z_e.

    For each relative step (times :data:`STATE_SCALE`) the norm of the FD Jacobian
    of [T_C2, F_C2], in scaled units (du per unit relative state), next to that of
    the shaping term for comparison: the dissipation column shrinks with the step
    (O(step)), i.e. its derivative at z_e is 0.
    """
    ctrl = analysis.controller("full")
    z = analysis.z_e
    ref = np.linalg.norm(_shaping_jacobian(ctrl, z) * STATE_SCALE[None, :])
    out = []
    for h in steps:
        J = _central_fd(ctrl.dissipation_control, t, z, step=h)
        out.append(dict(step=float(h), dissipation_norm=float(np.linalg.norm(J * STATE_SCALE[None, :])),
                        shaping_norm=float(ref)))
    return out
