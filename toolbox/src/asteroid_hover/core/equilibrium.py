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
from typing import Any

import numpy as np

from .dynamics import Model, _cross, casimir_gradients
from .gravity.build import model_for
from .gravity.mutual import FieldModel
from .params import Config, EquilibriumChoice, ParameterError

__all__ = ["Equilibrium", "radial_balance", "radial_roots", "find_equilibrium", "equilibrium_state",
           "equilibrium_components", "radial_balance_components", "AXIS_DIRECTIONS",
           "inside_body_message", "check_outside_body", "continue_equilibrium", "pose_state"]

AXIS_DIRECTIONS = {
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
    reference: "Equilibrium | None" = None
    field_validity: str | None = None

    def __repr__(self) -> str:
        """Axis and radius (z_e and the multipliers are the attributes)."""
        return f"Equilibrium(axis={self.axis!r}, R_e={self.R_e:.10g}, roots={len(self.roots)})"

    @property
    def direction(self) -> np.ndarray:
        """Unit vector of the hovering axis, body frame (= asteroid frame at z_e)."""
        return AXIS_DIRECTIONS[self.axis]

    @property
    def position(self) -> np.ndarray:
        """R_e in the asteroid frame [m] (A^T R with A = [alpha beta gamma])."""
        A = np.column_stack([self.z_e[3:6], self.z_e[6:9], self.z_e[9:12]])
        return A.T @ self.z_e[12:15]

    @property
    def shift(self) -> float:
        """|R_e - R_e(degree 2)| in the asteroid frame [m] (0 without a reference)."""
        return 0.0 if self.reference is None else float(np.linalg.norm(self.position - self.reference.position))

    @property
    def attitude_shift_deg(self) -> float:
        """The rotation from the reference's attitude to this one [deg] (0 without a reference)."""
        if self.reference is None:
            return 0.0
        A = np.column_stack([self.z_e[3:6], self.z_e[6:9], self.z_e[9:12]])
        A0 = np.column_stack([self.reference.z_e[3:6], self.reference.z_e[6:9], self.reference.z_e[9:12]])
        from scipy.spatial.transform import Rotation  # scipy's solvers and rotations load where used

        return float(np.degrees(np.linalg.norm(Rotation.from_matrix(A0.T @ A).as_rotvec())))


def equilibrium_state(model: Model, axis: str, R_e: float) -> np.ndarray:
    """z_e for the hovering axis and radius (eqs 14-15)."""
    return np.array(equilibrium_components(model, AXIS_DIRECTIONS[axis].tolist(), R_e), dtype=float)


def equilibrium_components(model: Model, n: Any, R_e: Any) -> tuple[Any, ...]:
    """z_e (eqs 14-15) as 18 components, for the axis direction n and the radius R_e.

    alpha_e, beta_e, gamma_e = e1, e2, e3; Pi_e = I omega gamma_e; R_e n;
    P_e = m omega gamma_e x R (eq 13f).  Floats, columns or symbols.
    """
    g = (0.0, 0.0, 1.0)
    R = (R_e * n[0], R_e * n[1], R_e * n[2])
    w = model.omega
    P = _cross(*g, *R)
    return (model.Ixx * w * g[0], model.Iyy * w * g[1], model.Izz * w * g[2],
            1.0, 0.0, 0.0, 0.0, 1.0, 0.0, *g, *R,
            model.m * w * P[0], model.m * w * P[1], model.m * w * P[2])


def radial_balance(model: Model, axis: str, r: float | np.ndarray) -> np.ndarray:
    """Residual of the radial balance, per unit mass [m/s^2]: n.dV/dR / m - omega^2 r.

    For axis "u" this is eq 16 rearranged; its roots are the equilibrium radii.
    """
    r = np.atleast_1d(np.asarray(r, dtype=float))
    return radial_balance_components(model, AXIS_DIRECTIONS[axis].tolist(), r)


def radial_balance_components(model: Model, n: Any, r: Any) -> Any:
    """:func:`radial_balance` for the axis direction n (floats, columns or symbols)."""
    z = equilibrium_components(model, n, r)
    d = model._potential_gradient(*z[3:15])
    return (d[9] * n[0] + d[10] * n[1] + d[11] * n[2]) / model.m - model.omega**2 * r


#: The bracketing grid of :func:`radial_roots`: geometric, from ROOT_GRID_SPAN[0] to
#: ROOT_GRID_SPAN[1] times the synchronous radius, ROOT_GRID_SAMPLES points; Brent's
#: method then refines each bracket to ROOT_XTOL times its left end (and 4 eps relative).
ROOT_GRID_SPAN, ROOT_GRID_SAMPLES, ROOT_XTOL, ROOT_MAXITER = (1e-3, 1e3), 4000, 1e-14, 200


def synchronous_radius(model: Model) -> Any:
    """(mu / omega^2)^(1/3) [m]: where a point mass would orbit with the asteroid's rotation."""
    return (model.mu / model.omega**2) ** (1.0 / 3.0)


def radial_roots(model: Model, axis: str, samples: int = ROOT_GRID_SAMPLES) -> list[float]:
    """All roots of the radial balance on an axis, bracketed on a log grid and refined by Brent's method.

    The grid spans 1e-3 to 1e3 times the synchronous radius (mu/omega^2)^(1/3), which
    contains every root of the second-order field for physical parameters.
    """
    r_sync = synchronous_radius(model)
    grid = np.geomspace(ROOT_GRID_SPAN[0] * r_sync, ROOT_GRID_SPAN[1] * r_sync, samples)
    with np.errstate(all="ignore"):  # far ends of the grid may over- or underflow: no root there
        f = radial_balance(model, axis, grid)
    if not np.all(np.isfinite(f)):
        keep = np.isfinite(f)
        grid, f = grid[keep], f[keep]
    from scipy.optimize import brentq  # here, not at the top: the command line's start does not need scipy's solvers

    roots = []
    for i in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) <= 0):  # brentq returns an end where f is 0
        roots.append(brentq(lambda r: radial_balance(model, axis, r)[0], grid[i], grid[i + 1],
                            xtol=ROOT_XTOL * grid[i], rtol=4 * np.finfo(float).eps, maxiter=ROOT_MAXITER))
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
    model = model or model_for(config)
    choice = choice or config.equilibrium
    if isinstance(model, FieldModel):
        start = find_equilibrium(config, Model(config.asteroid, config.spacecraft), choice)
        return continue_equilibrium(model, start)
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
    # Within params.RULES z_e and mu are always finite: the root lies on the grid of radial_roots and
    # each term is a product of bounded parameters there (tests/test_equilibrium.py samples the box).
    z_e = equilibrium_state(model, choice.axis, R_e)
    mu, residual = multipliers(model, z_e)
    return Equilibrium(choice.axis, float(R_e), z_e, mu, tuple(roots), residual)


# ------------------------------------------------------------------ truth fields
def pose_state(model: Model, attitude: np.ndarray, R: np.ndarray) -> np.ndarray:
    """The relative-equilibrium state of a pose: [alpha beta gamma] = ``attitude``, position R (body
    frame), the spacecraft turning with the asteroid: Pi = I omega gamma, P = m omega gamma x R (eqs 13a, 13f)."""
    g = attitude[:, 2]
    w = model.omega
    return np.concatenate([model.inertia * w * g, attitude[:, 0], attitude[:, 1], g, R,
                           model.m * w * np.cross(g, R)])


#: Continuation of an equilibrium from degree 2 into a truth field: the largest homotopy step
#: (fraction of the way), the smallest one before giving up, the solver's tolerance on the scaled
#: pose (R / R_e, rotation vector [rad]) and the largest distance of a step's solution from its
#: secant prediction (scaled): a larger one is a jump to another branch, and the step is halved.
CONTINUATION_STEP, CONTINUATION_MIN_STEP, CONTINUATION_XTOL, CONTINUATION_JUMP = 0.25, 1.0 / 1024.0, 1e-13, 0.03


def continue_equilibrium(model: FieldModel, start: Equilibrium) -> Equilibrium:
    """The relative equilibrium of ``model``'s field continued from a degree-2 one.

    The unknowns are the pose (the position R and a rotation of the attitude: the Casimir
    constraints hold by construction); the equations are Pi_dot = 0 and P_dot = 0 of eq 9 with
    the momenta of the pose (:func:`pose_state`).  The potential is carried from degree 2 to the
    field along V_s = (1 - s) V_2 + s V (the rates are linear in V), s from 0 to 1 in steps that
    halve when a solve fails, each solve (scipy's hybrid Powell method) started from the last.
    A solve that tries a pose where either potential is not finite (degree 2's 1/r^5 at the
    centre) has failed.

    Raises
    ------
    ParameterError
        When the continuation does not reach s = 1 (no equilibrium near the degree-2 one).
    """
    from scipy.optimize import root
    from scipy.spatial.transform import Rotation

    degree2 = Model(model.asteroid, model.spacecraft)
    R0 = float(start.R_e)
    A0 = np.column_stack([start.z_e[3:6], start.z_e[6:9], start.z_e[9:12]])
    force, torque = model.m * model.omega**2 * R0, model.omega**2 * float(np.max(model.inertia))

    def pose(x: np.ndarray) -> np.ndarray:
        return pose_state(model, A0 @ Rotation.from_rotvec(x[3:6]).as_matrix(), R0 * x[0:3])

    def rates(mdl: Model, x: np.ndarray) -> np.ndarray:
        try:
            f = mdl.rhs_list(pose(x).tolist(), [0.0] * 6)
            r = np.array([f[0] / torque, f[1] / torque, f[2] / torque, f[15] / force, f[16] / force, f[17] / force])
        except (ZeroDivisionError, OverflowError):  # plain float arithmetic at R = 0
            r = np.full(6, np.nan)
        if not np.all(np.isfinite(r)):  # e.g. degree 2's 1/r^5 at a trial R near the centre: no equilibrium there
            raise FloatingPointError(f"a trial pose at |R| = {R0 * float(np.linalg.norm(x[0:3])):.3g} m, "
                                     "where the potential is singular")
        return r

    x = np.concatenate([start.z_e[12:15] / R0, np.zeros(3)])
    s, step, slope = 0.0, CONTINUATION_STEP, np.zeros(6)
    while s < 1.0:
        target = min(1.0, s + step)
        guess = x + slope * (target - s)       # the secant prediction along the branch
        try:
            sol = root(lambda y: (1.0 - target) * rates(degree2, y) + target * rates(model, y), guess,
                       method="hybr", options={"xtol": CONTINUATION_XTOL})
            why = sol.message.strip() if not sol.success else "the branch turns back: it meets another root"
            found = sol.success and np.all(np.isfinite(sol.x)) and np.max(np.abs(sol.x - guess)) <= CONTINUATION_JUMP
        except FloatingPointError as exc:  # the solve left the fields' domain: a failed step
            why, found = f"the solve reached {exc}", False
        if found:
            slope = (sol.x - x) / (target - s)
            x, s = sol.x, target
            step = min(2.0 * step, CONTINUATION_STEP)
        else:
            step /= 2.0
            if step < CONTINUATION_MIN_STEP:
                raise ParameterError(
                    f"gravity.model: the {start.axis}-axis equilibrium of degree 2 (R_e = {R0:.6g} m) does not "
                    f"continue into the {model.field.kind} field (it ends {s:.3g} of the way: {why})")
    z_e = pose(x)
    with np.errstate(all="ignore"):
        mu, residual = multipliers(model, z_e)
    A = np.column_stack([z_e[3:6], z_e[6:9], z_e[9:12]])
    validity = model.field.validity(A.T @ z_e[12:15])
    R_e = float(np.linalg.norm(z_e[12:15]))
    return Equilibrium(start.axis, R_e, z_e, mu, (R_e,), residual, reference=start, field_validity=validity)


def inside_body_message(config: Config, eq: Equilibrium) -> str | None:
    """A warning when z_e lies inside the body's circumscribing sphere, else None.

    Inside ``asteroid.body_radius`` the spacecraft would be inside the asteroid, and the
    second-degree field (eq 7) is not valid there: such an equilibrium is no hovering point.
    """
    if eq.reference is not None:  # a truth field: the field itself says where it holds
        return None if eq.field_validity is None else (
            f"the relative equilibrium R_e = {eq.R_e:.4g} m ({eq.axis} axis, continued from degree 2) is not valid: "
            f"{eq.field_validity}")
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
