"""The linear models at z_e for other tools: python-control systems, ``.npz`` and MATLAB ``.mat``.

What a control engineer takes elsewhere from :class:`~.linear.LinearAnalysis`:

* the open-loop plant at z_e, ``dz' = A dz + G du`` with inputs u = [T, F] (body frame)
  and outputs the state (C = I, D = 0), 18 states (eq 9 linearised);
* per closed-loop case (``uncontrolled``, ``shaping``, ``full``, ``damping``, ``lqr``):
  the controller's gain ``K = du/dz`` (6 x 18) and the closed loop ``A + G K``, whose
  input is a disturbance added to the control at the plant input;
* the reduced 12-state model on the tangent space of the Casimir manifold, its basis V
  (``dz = V xi``) and per case the reduced gain ``K V`` and closed loop;
* the robust law (a controller with eight internal states x, ``robust_state_names``):
  ``robust_K = du/d[z, x]`` (6 x 26) and the closed loop on [z, x] (26 x 26; its first 18
  rows are ``[plant_A, 0] + plant_B robust_K``), reduced to [xi, x] (20 x 20);
* the loop transfer at the plant input, ``L(s) = -K (sI - A)^-1 G`` (negative-feedback
  convention: the closed loop is ``(I + L)^-1``), and its disk margins where they mean
  something (see :func:`input_margins`).

Every array carries its signal names and units (``*_names``, ``*_units``).

Examples
--------
>>> from asteroid_hover import LinearAnalysis, Setup, PAPER_CONFIG
>>> la = LinearAnalysis(Setup.load(PAPER_CONFIG))
>>> sys = closed_loop_ss(la, "damping")
>>> sys.nstates, sys.ninputs, sys.noutputs
(18, 6, 18)
>>> arrays = model_arrays(la)
>>> arrays["damping_K"].shape, arrays["reduced_V"].shape
((6, 18), (18, 12))
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import control as ct
import numpy as np
import scipy.io

from ..io import atomic_path
from ..core.controllers import ROBUST_STATE_NAMES
from .linear import ALL_CASES, INPUT_SIGNALS, STATE_SIGNALS, LinearAnalysis
from .reduced import REDUCED_NAMES
from .verdicts import ASYMPTOTICALLY_STABLE, LINEARLY_UNSTABLE

__all__ = ["STATE_UNITS", "INPUT_UNITS", "REDUCED_UNITS", "plant_ss", "closed_loop_ss", "reduced_ss",
           "loop_transfer", "input_margins", "model_arrays", "write_npz", "write_mat"]

#: Units of the 18 states (Pi, alpha, beta, gamma, R, P), of the inputs (T, F) and of the
#: reduced coordinates (dPi, theta, dR, dP).
STATE_UNITS = ("N.m.s",) * 3 + ("1",) * 9 + ("m",) * 3 + ("kg.m/s",) * 3
INPUT_UNITS = ("N.m",) * 3 + ("N",) * 3
REDUCED_UNITS = ("N.m.s",) * 3 + ("rad",) * 3 + ("m",) * 3 + ("kg.m/s",) * 3


def plant_ss(la: LinearAnalysis) -> ct.StateSpace:
    """The open-loop plant at z_e: states and outputs z (18), inputs T, F (6)."""
    A, G = la.model.jacobian(la.z_e)
    return ct.ss(A, G, np.eye(18), np.zeros((18, 6)), states=list(STATE_SIGNALS), inputs=list(INPUT_SIGNALS),
                 outputs=list(STATE_SIGNALS), name="plant")


def closed_loop_ss(la: LinearAnalysis, case: str) -> ct.StateSpace:
    """The closed loop of a case, ``A + G K``; inputs dT, dF added at the plant input."""
    return la.analytic_closed_loop(case)


def reduced_ss(la: LinearAnalysis, case: str | None = None) -> ct.StateSpace:
    """The reduced 12-state model (inputs T, F): the open-loop plant, or a case's closed loop."""
    return la.reduced_ss(case)


def loop_transfer(la: LinearAnalysis, case: str) -> ct.StateSpace:
    """The loop transfer at the plant input, ``L(s) = -K (sI - A)^-1 G`` (6 x 6).

    Built on the reduced model (the six Casimir directions are uncontrollable and
    unobservable from u, so they add only poles at the origin).
    """
    c = la.case(case)
    return ct.ss(la.Ar, la.Br, -c.K_reduced, np.zeros((6, 6)), states=list(REDUCED_NAMES),
                 inputs=list(INPUT_SIGNALS), outputs=[f"-u_{n}" for n in INPUT_SIGNALS], name=f"L_{case}")


def _disk(alpha: float) -> dict[str, Any]:
    """Gain range and phase margin of a balanced (skew 0) disk margin alpha (Seiler et al. 2020)."""
    upper = (2.0 + alpha) / (2.0 - alpha) if alpha < 2.0 else float("inf")
    return {"disk_margin": alpha, "gain_margin": [(2.0 - alpha) / (2.0 + alpha) if alpha < 2.0 else 0.0, upper],
            "phase_margin_deg": float(np.degrees(2.0 * np.arctan(alpha / 2.0)))}


def input_margins(la: LinearAnalysis, case: str, omega: np.ndarray | None = None) -> dict[str, Any]:
    """Balanced disk margins at the plant input, where they apply.

    A disk margin measures how far the loop is from the edge of *asymptotic*
    stability.  Only an asymptotically stable closed loop has one: potential shaping
    alone (and the paper's eqs 68-69, whose linearisation is shaping alone) is
    at best Lyapunov stable with poles on the imaginary axis, so its sensitivity is
    unbounded there and the margin is zero by definition; the case's verdict (energy-Casimir
    certified or undecided, :func:`~.verdicts.combined`) is the statement that applies.

    With S = (I + L)^-1 and T = I - S at the plant input, the balanced disk margin of
    channel i with the other five loops closed (loop at a time) is
    ``1 / max |S_ii - 1/2|`` over frequency, and ``1 / max sigma_max(S - I/2)`` is a
    lower bound on the margin for all six channels perturbed at once (an unstructured
    bound: python-control's structured ``disk_margins`` needs minutes here).

    Returns
    -------
    dict
        ``applies`` (bool), ``reason``; if it applies, ``loop_at_a_time`` (per input
        channel: ``disk_margin``, ``gain_margin`` [lower, upper] factors,
        ``phase_margin_deg``) and ``multiloop_bound`` (the same three), over ``omega``
        (default: 1e-7 to 1 rad/s, 600 points).
    """
    c = la.case(case)
    if c.linear_verdict != ASYMPTOTICALLY_STABLE:
        if c.linear_verdict == LINEARLY_UNSTABLE:
            why = "it is unstable"
        else:  # the case's own verdict says what applies instead (never a certificate it lacks)
            verdict, reason = c.verdict
            why = f"its poles on the imaginary axis make the sensitivity unbounded; its verdict: {verdict} ({reason})"
        return {"applies": False,
                "reason": f"the {case} loop is {c.linear_verdict}: no disk margin, {why}"}
    omega = np.logspace(-7, 0, 600) if omega is None else np.asarray(omega, dtype=float)
    L = loop_transfer(la, case)(1j * omega)            # (6, 6, n_omega)
    L = np.moveaxis(np.asarray(L), -1, 0)
    S = np.linalg.inv(np.eye(6)[None] + L)
    M = S - 0.5 * np.eye(6)[None]
    per_channel = {name: _disk(float(1.0 / np.max(np.abs(M[:, i, i]))))
                   for i, name in enumerate(INPUT_SIGNALS)}
    bound = _disk(float(1.0 / np.max(np.linalg.svd(M, compute_uv=False)[:, 0])))
    return {"applies": True, "reason": "asymptotically stable closed loop", "loop_at_a_time": per_channel,
            "multiloop_bound": bound}


def model_arrays(la: LinearAnalysis) -> dict[str, np.ndarray]:
    """Every exported matrix and its signal names and units, by a flat name (``damping_A``, ...)."""
    A, G = la.model.jacobian(la.z_e)
    out: dict[str, np.ndarray] = {
        "z_e": la.z_e, "plant_A": A, "plant_B": G, "plant_C": np.eye(18), "plant_D": np.zeros((18, 6)),
        "reduced_V": la.V, "reduced_A": la.Ar, "reduced_B": la.Br,
        "state_names": np.array(STATE_SIGNALS), "state_units": np.array(STATE_UNITS),
        "input_names": np.array(INPUT_SIGNALS), "input_units": np.array(INPUT_UNITS),
        "reduced_names": np.array(REDUCED_NAMES), "reduced_units": np.array(REDUCED_UNITS),
        "cases": np.array(ALL_CASES), "robust_state_names": np.array(ROBUST_STATE_NAMES),
    }
    for name in ALL_CASES:
        c = la.case(name)
        out[f"{name}_K"] = c.K_full
        out[f"{name}_A"] = c.A_full
        out[f"{name}_reduced_K"] = c.K_reduced
        out[f"{name}_reduced_A"] = c.A_reduced
    return out


def write_npz(la: LinearAnalysis, path: str | Path) -> Path:
    """:func:`model_arrays` as a NumPy ``.npz`` archive (atomically)."""
    path = Path(path)
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        np.savez(fh, **model_arrays(la))
    return path


def write_mat(la: LinearAnalysis, path: str | Path) -> Path:
    """:func:`model_arrays` as a MATLAB ``.mat`` file (version 5, atomically); names become cell arrays."""
    path = Path(path)
    data = {k: (v.astype(object) if v.dtype.kind == "U" else v) for k, v in model_arrays(la).items()}
    with atomic_path(path) as tmp, open(tmp, "wb") as fh:
        scipy.io.savemat(fh, data, oned_as="column")
    return path
