"""The reduced (tangent) coordinates of the linearised loop on the Casimir leaf.

The 18-state linearisation at z_e has six zero eigenvalues transverse to the Casimir
level set Sigma (eq 5: alpha, beta, gamma stay orthonormal).  :func:`reduced_basis` gives
the tangent coordinates xi = [dPi, theta, dR, dP] (12 states) with d b = b_e x theta for
b = alpha, beta, gamma: theta is the small rotation of the spacecraft relative to the
asteroid frame, in body axes (theta_dot = w_rel to first order).  The flow of eq 9 keeps
Sigma invariant for any T, F, so A V = V A_r exactly and the spectrum of A is that of A_r
plus six zeros; :func:`reduced_plant` reports the residual of that identity.

Examples
--------
>>> import numpy as np
>>> from asteroid_hover.analysis.reduced import reduced_basis
>>> reduced_basis(np.r_[np.zeros(3), np.eye(3).ravel(), [1e3, 0, 0], np.zeros(3)]).shape
(18, 12)
"""

from __future__ import annotations

import numpy as np

from ..core.dynamics import ALPHA, BETA, GAMMA, Model, hat

__all__ = ["REDUCED_SCALE", "REDUCED_NAMES", "reduced_basis", "reduced_plant"]

#: Scales of the reduced states [dPi, theta, dR, dP].
REDUCED_SCALE = np.array([1e2] * 3 + [1.0] * 3 + [1e3] * 6)
#: Reduced (tangent) coordinates, by component.
REDUCED_NAMES = tuple(f"{b}_{a}" for b in ("dPi", "theta", "dR", "dP") for a in ("x", "y", "z"))


def reduced_basis(z_e: np.ndarray) -> np.ndarray:
    """V (18x12): dz = V xi for the tangent coordinates xi = [dPi, theta, dR, dP].

    d alpha = alpha_e x theta (likewise beta, gamma): theta is the body's small
    rotation relative to the asteroid frame, in body axes (theta_dot = w_rel).
    """
    V = np.zeros((18, 12))
    V[0:3, 0:3] = np.eye(3)
    V[12:18, 6:12] = np.eye(6)
    for b, blk in enumerate((ALPHA, BETA, GAMMA)):
        V[blk, 3:6] = hat(z_e[blk])
    return V


def reduced_plant(model: Model, z_e: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float]:
    """Open-loop reduced plant (A_r, B_r), the basis V and the invariance residual |A V - V A_r| / |A V|."""
    A, G = model.jacobian(z_e)
    V = reduced_basis(z_e)
    L = np.linalg.pinv(V)
    Ar = L @ A @ V
    Br = L @ G
    res = np.linalg.norm(A @ V - V @ Ar) / max(np.linalg.norm(A @ V), 1e-300)
    return Ar, Br, V, float(res)
