"""Classical relative equilibria on the asteroid's principal axes (eqs 12-17).

The body frame is parallel to the asteroid frame (alpha_e, beta_e, gamma_e = e1,
e2, e3, eq 14), the spacecraft rotates with the asteroid (eq 15) and sits on the
axis u or v at the radius where gravity balances the centrifugal term.  For the
u axis that balance is eq 16; here it is solved in the general form
``n . dV/dR(R_e n) = m omega^2 R_e`` (eq 13e with eq 13f), with the model's own
potential gradient, so any axis and sign uses one code path.  The multipliers
mu_i (eq 17) follow from grad H(z_e) = K(z_e) mu (eq 12).

Examples
--------
>>> from asteroid_hover.core.params import load_config
>>> from asteroid_hover.io import PAPER_CONFIG
>>> from asteroid_hover.core.equilibrium import find_equilibrium
>>> eq = find_equilibrium(load_config(PAPER_CONFIG))
>>> round(eq.R_e, 3)
1156.518
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.optimize import brentq

from .dynamics import Model, casimir_gradients
from .params import Config, EquilibriumChoice, ParameterError

__all__ = ["Equilibrium", "radial_balance", "radial_roots", "find_equilibrium", "equilibrium_state",
           "inside_body_message", "check_outside_body"]

_AXIS_DIRECTIONS = {
    "u": np.array([1.0, 0.0, 0.0]),
    "-u": np.array([-1.0, 0.0, 0.0]),
    "v": np.array([0.0, 1.0, 0.0]),
    "-v": np.array([0.0, -1.0, 0.0]),
}


@dataclass(frozen=True)
class Equilibrium:
    """A relative equilibrium z_e with its multipliers.

    Attributes
    ----------
    axis : str
        Asteroid axis ("u", "-u", "v", "-v").
    R_e : float
        Orbital radius [m] (root of eq 16).
    z_e : ndarray, shape (18,)
        Equilibrium state (eqs 14-15).
    multipliers : ndarray, shape (6,)
        mu_1 ... mu_6 (eq 17).
    roots : tuple of float
        All roots of the radial balance found on the axis (ascending).
    gradient_residual : float
        max |grad F(z_e)|, relative to max |grad H(z_e)| (0 up to round-off).
    """

    axis: str
    R_e: float
    z_e: np.ndarray
    multipliers: np.ndarray
    roots: tuple[float, ...]
    gradient_residual: float

    @property
    def direction(self) -> np.ndarray:
        """Unit vector of the hovering axis, body frame (= asteroid frame at z_e)."""
        return _AXIS_DIRECTIONS[self.axis]


def equilibrium_state(model: Model, axis: str, R_e: float) -> np.ndarray:
    """z_e for the hovering axis and radius (eqs 14-15)."""
    n = _AXIS_DIRECTIONS[axis]
    gamma = np.array([0.0, 0.0, 1.0])
    R = R_e * n
    z = np.zeros(18)
    z[3:12] = np.eye(3).ravel()          # alpha_e, beta_e, gamma_e = e1, e2, e3
    z[0:3] = model.inertia * model.omega * gamma        # Pi_e = I omega gamma_e
    z[12:15] = R
    z[15:18] = model.m * model.omega * np.cross(gamma, R)  # P_e (eq 13f)
    return z


def radial_balance(model: Model, axis: str, r: float | np.ndarray) -> np.ndarray:
    """Residual of the radial balance, per unit mass [m/s^2]: n.dV/dR / m - omega^2 r.

    For axis "u" this is eq 16 rearranged; its roots are the equilibrium radii.
    """
    r = np.atleast_1d(np.asarray(r, dtype=float))
    n = _AXIS_DIRECTIONS[axis]
    z = np.tile(equilibrium_state(model, axis, 1.0), (r.size, 1))
    z[:, 12:15] = r[:, None] * n
    dV_dR = model.potential_gradient(z)[:, 9:12]
    return dV_dR @ n / model.m - model.omega**2 * r


def radial_roots(model: Model, axis: str, samples: int = 4000) -> list[float]:
    """All roots of the radial balance on an axis, bracketed on a log grid and refined by Brent's method.

    The grid spans 1e-3 to 1e3 times the synchronous radius (mu/omega^2)^(1/3), which
    contains every root of the second-order field for physical parameters.
    """
    r_sync = (model.mu / model.omega**2) ** (1.0 / 3.0)
    grid = np.geomspace(1e-3 * r_sync, 1e3 * r_sync, samples)
    with np.errstate(all="ignore"):  # far ends of the grid may over- or underflow: no root there
        f = radial_balance(model, axis, grid)
    if not np.all(np.isfinite(f)):
        keep = np.isfinite(f)
        grid, f = grid[keep], f[keep]
    roots = []
    for i in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) <= 0):
        if f[i] == 0.0:
            roots.append(float(grid[i]))
            continue
        roots.append(brentq(lambda r: radial_balance(model, axis, r)[0], grid[i], grid[i + 1],
                            xtol=1e-14 * grid[i], rtol=4 * np.finfo(float).eps, maxiter=200))
    return sorted(set(roots))


def multipliers(model: Model, z_e: np.ndarray) -> tuple[np.ndarray, float]:
    """Multipliers mu_i solving grad H(z_e) = K(z_e) mu (eq 12) and the residual of grad F."""
    g = model.hamiltonian_gradient(z_e)
    K = casimir_gradients(z_e)
    mu, *_ = np.linalg.lstsq(K, g, rcond=None)
    residual = np.max(np.abs(g - K @ mu)) / max(np.max(np.abs(g)), 1e-300)
    return mu, float(residual)


def find_equilibrium(config: Config, model: Model | None = None,
                     choice: EquilibriumChoice | None = None) -> Equilibrium:
    """The relative equilibrium selected by ``config.equilibrium``.

    Raises
    ------
    ParameterError
        When the radial balance (eq 16) has no root on the chosen axis, or the
        requested root index does not exist.
    """
    model = model or Model(config.asteroid, config.spacecraft)
    choice = choice or config.equilibrium
    roots = radial_roots(model, choice.axis)
    if not roots:
        raise ParameterError(
            f"equilibrium.axis: no relative equilibrium on the {choice.axis} axis "
            "(the radial balance, eq 16, has no root)"
        )
    if choice.root == "outer":
        R_e = roots[-1]
    else:
        try:
            R_e = roots[choice.root]
        except IndexError:
            raise ParameterError(
                f"equilibrium.root: index {choice.root} out of range; eq 16 has {len(roots)} root(s) "
                f"{[round(r, 3) for r in roots]}"
            ) from None
    z_e = equilibrium_state(model, choice.axis, R_e)
    with np.errstate(all="ignore"):
        mu, residual = multipliers(model, z_e)
    if not (np.all(np.isfinite(z_e)) and np.all(np.isfinite(mu))):
        raise ParameterError(
            "asteroid, spacecraft: the relative equilibrium is not representable in double precision "
            f"(R_e = {R_e:g} m; non-finite momenta or multipliers): the parameters are too extreme together")
    return Equilibrium(choice.axis, float(R_e), z_e, mu, tuple(roots), residual)


def inside_body_message(config: Config, eq: Equilibrium) -> str | None:
    """A warning when z_e lies inside the body's circumscribing sphere, else None.

    Inside ``asteroid.body_radius`` the spacecraft would be inside the asteroid, and the
    second-degree field (eq 7) is not valid there: such an equilibrium is no hovering point.
    """
    body = config.asteroid.body_radius
    if eq.R_e >= body:
        return None
    return (f"the relative equilibrium R_e = {eq.R_e:.4g} m on the {eq.axis} axis is INSIDE the body "
            f"(asteroid.body_radius = {body:g} m, R_e / body radius = {eq.R_e / body:.3g}): the second-degree "
            "field is not valid there and the spacecraft would be inside the asteroid")


def check_outside_body(config: Config, eq: Equilibrium, allow: bool = False) -> str | None:
    """Raise ParameterError (``equilibrium``) for an equilibrium inside the body, unless ``allow``.

    Returns the warning of :func:`inside_body_message` when allowed (None when outside).
    """
    message = inside_body_message(config, eq)
    if message is not None and not allow:
        raise ParameterError(f"equilibrium: {message}; run anyway with --allow-inside-body "
                             "(allow_inside_body=True)")
    return message
