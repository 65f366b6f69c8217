"""Parameter sets: asteroid, spacecraft, equilibrium choice, gains, initial state.

Parameters are read from TOML files (``models/*.toml``); the section and key names
are part of the public interface: scripts, FMU parameters and SSP parameter sets
use the same names.  All quantities are SI.

Every validation failure raises :class:`ParameterError` whose message names the
field (``section.key``) and the rule it breaks.

Examples
--------
>>> from asteroid_hover.core.params import load_config
>>> from asteroid_hover.io import PAPER_CONFIG
>>> cfg = load_config(PAPER_CONFIG)
>>> tuple(round(I, 6) for I in cfg.spacecraft.inertia)   # from sigma_x, sigma_y (eq 65)
(250000.0, 125000.0, 200000.0)
"""

from __future__ import annotations

import math
import os
import stat
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = [
    "ParameterError",
    "shown",
    "read_toml",
    "MAX_CONFIG_BYTES",
    "MAX_CONFIG_DEPTH",
    "Rule",
    "RULES",
    "Asteroid",
    "Spacecraft",
    "EquilibriumChoice",
    "Shaping",
    "GAIN_INDICES",
    "LOOP_GAIN_INDICES",
    "PAPER_GAINS",
    "Dissipation",
    "InitialCondition",
    "Gravity",
    "GRAVITY_MODELS",
    "Sun",
    "RadiationPressure",
    "Tide",
    "Shadow",
    "Design",
    "SUN_ORBITS",
    "SUN_SOURCES",
    "ENVIRONMENT_FIELDS",
    "FORCE_SWITCHES",
    "Config",
    "load_config",
    "config_from_dict",
]


class ParameterError(ValueError):
    """An invalid parameter; the message names the field and the rule."""


@dataclass(frozen=True)
class Rule:
    """The range rule of one scalar field, as data (so that other languages can be generated from it).

    A value x passes when ``low < x`` (``low_open``) or ``low <= x``, and ``x <= high``
    (``x < high`` when ``high_open``); ``message`` is the rule as the error states it.
    The native FMUs' C applies the same rules with the same messages (generated from
    :data:`RULES` by :mod:`asteroid_hover.codegen`).  The bounds keep every derived
    quantity (tau0, Ixx, the synchronous radius (mu / omega^2)^(1/3), eta13(t)) far from
    overflow and underflow in double precision while admitting every physical case.
    """

    field: str
    low: float
    high: float
    low_open: bool
    message: str
    high_open: bool = False

    def passes(self, x: float) -> bool:
        """Whether x is within the bounds (a NaN never is)."""
        return (x > self.low if self.low_open else x >= self.low) and (x < self.high if self.high_open
                                                                         else x <= self.high)

    def check(self, x: float, name: str | None = None) -> float:
        """x itself, or ParameterError naming ``name`` (default: the rule's field)."""
        ok = self.passes(x)
        if not ok:
            raise ParameterError(f"{name or self.field}: must be {self.message}, got {x:g}")
        return x


def _rule(field: str, low: float, high: float, low_open: bool, why: str = "", high_open: bool = False) -> Rule:
    lo = f"> {low:g}" if low_open else f">= {low:g}"
    hi = f"< {high:g}" if high_open else f"<= {high:g}"
    symmetric = low == -high and not (low_open or high_open)
    text = f"within +-{high:g}" if symmetric else f"{lo} and {hi}"
    return Rule(field, low, high, low_open, text + (f" ({why})" if why else ""), high_open)


#: Range rules of the scalar fields (vector fields apply theirs to each entry), by field;
#: the ``fmu.*`` rules are those of the FMU parameters that are no config field (the
#: integrator settings, the actuator limits, the integer codes of the axis and the law).
#: One list: the config checks, the pythonfmu slaves and the native FMUs' C apply it.
RULES: dict[str, Rule] = {r.field: r for r in (
    _rule("asteroid.mu", 0.0, 1e22, True, "m^3/s^2; the Sun is 1.3e20"),
    _rule("asteroid.c20", -100.0, 100.0, False),
    _rule("asteroid.c22", -100.0, 100.0, False),
    _rule("asteroid.radius", 1e-3, 1e10, False, "m"),
    _rule("asteroid.omega", 1e-12, 1e3, False, "rad/s"),
    _rule("asteroid.body_radius", 0.0, 1e10, True, "m"),
    _rule("spacecraft.mass", 1e-6, 1e12, False, "kg"),
    _rule("spacecraft.inertia", 1e-12, 1e24, False, "kg m^2"),
    _rule("spacecraft.ixx_per_mass", 1e-12, 1e8, False, "m^2"),
    _rule("spacecraft.sigma_x", -1e6, 1e6, False),
    _rule("spacecraft.sigma_y", -1e6, 1e6, False),
    _rule("shaping.W", -1e15, 1e15, False, "N m, N/m or N"),
    _rule("dissipation.eta13_base", -1e15, 0.0, False, "eq 70 needs eta13 < 0"),
    _rule("dissipation.eta13_growth", 0.0, 1e6, True),
    _rule("dissipation.eta13_time", 1e-9, 1e15, False, "s"),
    _rule("dissipation.epsilon", 0.0, 1e6, False),
    _rule("dissipation.damping_w", 0.0, 1e15, False, "N m s"),
    _rule("dissipation.damping_v", 0.0, 1e15, False, "N s/m"),
    _rule("dissipation.robust_damping_w", 0.0, 1e15, False, "N m s"),
    _rule("dissipation.robust_damping_v", 0.0, 1e15, False, "N s/m"),
    _rule("dissipation.observer_l1", 0.0, 1e3, True, "1/s"),
    _rule("dissipation.observer_l2", 0.0, 1e6, True, "1/s^2"),
    _rule("dissipation.dob_torque", 0.0, 1e3, True, "1/s"),
    _rule("dissipation.dob_force", 0.0, 1e3, True, "1/s"),
    _rule("initial.rotation_deg", -1e4, 1e4, False, "deg"),
    _rule("initial.position_offset", -1e3, 1e3, False, "fraction of R_e"),
    _rule("initial.rate_scale", -1e6, 1e6, False),
    _rule("initial.state", -1e30, 1e30, False),
    _rule("fmu.axis", 0, 3, False, "0, 1, 2, 3 = +u, -u, +v, -v"),
    _rule("fmu.gravity_model", 0, 3, False, "0, 1, 2, 3 = degree2, harmonics, ellipsoid, polyhedron"),
    _rule("fmu.reference_state", -1e30, 1e30, False),
    _rule("fmu.law", 0, 3, False, "0 = shaping only, 1 = paper, 2 = damping, 3 = robust"),
    _rule("fmu.rtol", 0.0, 1.0, True, "relative tolerance", high_open=True),
    _rule("fmu.max_step", 0.0, 1e15, False, "s; 0 = unlimited"),
    _rule("fmu.min_step", 0.0, 1e15, False, "s"),
    _rule("fmu.max_torque", 0.0, 1e15, False, "N m; 0 = unlimited"),
    _rule("fmu.max_force", 0.0, 1e15, False, "N; 0 = unlimited"),
    _rule("sun.semi_major_axis_au", 0.0, 1e6, True, "AU"),
    _rule("sun.eccentricity", 0.0, 1.0, False, "e", high_open=True),
    *(_rule(f"sun.{k}", -1e6, 1e6, False, "deg") for k in (
        "inclination_deg", "node_deg", "periapsis_deg", "mean_anomaly_deg", "pole_longitude_deg",
        "prime_meridian_deg")),
    _rule("sun.pole_latitude_deg", -90.0, 90.0, False, "deg"),
    _rule("srp.area_m2", 0.0, 1e12, True, "m^2"),
    _rule("srp.reflectivity", 0.0, 2.0, False, "C_r"),
    _rule("srp.centre_of_pressure_m", -1e6, 1e6, False, "m"),
    _rule("srp.flux_w_m2", 0.0, 1e30, True, "W/m^2"),
    _rule("fmu.sun_source", 0, 1, False, "0, 1 = ephemeris, input"),
    _rule("fmu.shadow_semi_axes", 0.0, 1e10, True, "m"),
)}


def shown(value: Any, limit: int = 80) -> str:
    """``repr(value)`` as an error message shows it: at most ``limit`` characters (a 1e6-item
    list is not echoed whole).

    >>> shown([1.0] * 1000)
    '[1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0,... (a list of 1000 items)'
    """
    if isinstance(value, int) and value.bit_length() > 200:  # beyond any float (repr may even refuse it)
        return f"an integer of {value.bit_length()} bits"
    text = repr(value)
    if len(text) <= limit:
        return text
    size = f"a {type(value).__name__} of {len(value)} items" if hasattr(value, "__len__") else \
        f"{len(text)} characters"
    return f"{text[:limit - 20]}... ({size})"


def _number(name: str, value: Any) -> float:
    """A finite float from an int or float (TOML booleans and strings are no numbers)."""
    if isinstance(value, (bool, np.bool_)) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name}: must be a number, got {shown(value)}")
    try:
        x = float(value)
    except OverflowError:  # an integer beyond the float range
        raise ParameterError(f"{name}: must be finite, got {shown(value)}") from None
    if not math.isfinite(x):
        raise ParameterError(f"{name}: must be finite, got {x}")
    return x


def _finite(name: str, value: Any, rule: str | None = None) -> float:
    """A finite number, within ``RULES[rule or name]`` when there is one (``name`` may be ``field[i]``)."""
    x = _number(name, value)
    key = rule or name
    return RULES[key].check(x, name) if key in RULES else x


def _positive(name: str, value: Any) -> float:
    """A number > 0, within ``RULES[name]`` when there is one."""
    x = _number(name, value)
    if x <= 0.0:
        raise ParameterError(f"{name}: must be > 0, got {x}")
    return _finite(name, x)


def _vector(name: str, value: Any, n: int = 3, rule: str | None = None) -> tuple[float, ...]:
    """n finite numbers, each within ``RULES[rule or name]`` (``rule=""``: finite only)."""
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != n:
        raise ParameterError(f"{name}: must be a list of {n} numbers, got {shown(value)}")
    return tuple(_finite(f"{name}[{i + 1}]", v, name if rule is None else rule) for i, v in enumerate(value))


def _matrix3(name: str, value: Any) -> np.ndarray:
    if not isinstance(value, Sequence) or len(value) != 3:
        raise ParameterError(f"{name}: must be a 3x3 list of lists, got {shown(value)}")
    return np.array([_vector(f"{name}[{i + 1}]", row) for i, row in enumerate(value)])


@dataclass(frozen=True)
class Asteroid:
    """Uniformly rotating asteroid with a second degree and order field (eqs 7, 62-63).

    Attributes
    ----------
    mu : float
        Gravitational parameter G M [m^3/s^2].
    c20, c22 : float
        Unnormalised harmonics C20 and C22 [-].
    radius : float
        Reference (mean equatorial) radius a_e [m].
    omega : float
        Rotation rate omega_T about the maximum-moment axis w [rad/s].
    body_radius : float or None
        Circumscribing radius of the body [m]: the largest distance of its surface from
        the centre.  A relative equilibrium inside it is inside the body, where the
        second-degree field is not valid.  None (the default) takes ``radius``.
    """

    mu: float = 94.0
    c20: float = -0.2
    c22: float = 0.2
    radius: float = 500.0
    omega: float = 2.9089e-4
    body_radius: float | None = None

    def __post_init__(self) -> None:
        for key in ("mu", "radius", "omega"):
            object.__setattr__(self, key, _positive(f"asteroid.{key}", getattr(self, key)))
        for key in ("c20", "c22"):
            object.__setattr__(self, key, _finite(f"asteroid.{key}", getattr(self, key)))
        body = self.radius if self.body_radius is None else _positive("asteroid.body_radius", self.body_radius)
        object.__setattr__(self, "body_radius", body)

    @property
    def tau0(self) -> float:
        """tau0 = a_e^2 C20 [m^2] (eq 7)."""
        return harmonic_coefficient(self.radius, self.c20)

    @property
    def tau2(self) -> float:
        """tau2 = a_e^2 C22 [m^2] (eq 7)."""
        return harmonic_coefficient(self.radius, self.c22)


def harmonic_coefficient(radius: Any, harmonic: Any) -> Any:
    """tau = a_e^2 C (eq 7): tau0 from C20, tau2 from C22 (floats, arrays or symbols)."""
    return radius**2 * harmonic


@dataclass(frozen=True)
class Spacecraft:
    """Rigid spacecraft: mass and principal moments of inertia (eqs 6, 64-65).

    Attributes
    ----------
    mass : float
        Mass m [kg].
    inertia : tuple of float
        Principal moments (Ixx, Iyy, Izz) [kg m^2]; must satisfy the triangle
        inequality of a rigid body.
    """

    mass: float = 5000.0
    inertia: tuple[float, float, float] = (250000.0, 125000.0, 200000.0)

    def __post_init__(self) -> None:
        object.__setattr__(self, "mass", _positive("spacecraft.mass", self.mass))
        inertia = _vector("spacecraft.inertia", self.inertia, rule="")
        for i, name in enumerate(("Ixx", "Iyy", "Izz")):
            if inertia[i] <= 0.0:
                raise ParameterError(f"spacecraft.inertia: {name} must be > 0, got {inertia[i]}")
            _finite(f"spacecraft.inertia[{i + 1}] ({name})", inertia[i], "spacecraft.inertia")
        tol = 1e-12 * sum(inertia)
        for i, name in enumerate(("Ixx", "Iyy", "Izz")):
            others = sum(inertia) - inertia[i]
            if inertia[i] > others + tol:
                raise ParameterError(
                    "spacecraft.inertia: violates the triangle inequality "
                    f"({name} = {inertia[i]:g} > sum of the other two = {others:g})"
                )
        object.__setattr__(self, "inertia", inertia)

    @classmethod
    def from_sigma(cls, mass: float, ixx_per_mass: float, sigma_x: float, sigma_y: float) -> "Spacecraft":
        """Spacecraft from the paper's mass-distribution parameters (eq 65).

        sigma_x = (Izz - Iyy)/Ixx, sigma_y = (Izz - Ixx)/Iyy, so
        Iyy = Ixx (1 - sigma_x)/(1 - sigma_y)... solved exactly below.
        """
        m = _positive("spacecraft.mass", mass)
        ixx = RULES["spacecraft.inertia"].check(m * _positive("spacecraft.ixx_per_mass", ixx_per_mass),
                                                "spacecraft.mass * ixx_per_mass (= Ixx, eq 64)")
        sx = _finite("spacecraft.sigma_x", sigma_x)
        sy = _finite("spacecraft.sigma_y", sigma_y)
        # Izz - Iyy = sx Ixx and Izz - Ixx = sy Iyy  =>  Iyy = Ixx (1 - sx)/(1 - sy).
        if sy == 1.0:
            raise ParameterError("spacecraft.sigma_y: must differ from 1 (eq 65 has no solution)")
        iyy = ixx * (1.0 - sx) / (1.0 - sy)
        izz = ixx + sy * iyy
        try:  # the moments' own checks: each > 0, within the rule, the triangle inequality
            return cls(mass=m, inertia=(ixx, iyy, izz))
        except ParameterError as exc:
            raise ParameterError(
                f"spacecraft.sigma_x, sigma_y: ({sx}, {sy}) give non-physical inertia: {exc}"
            ) from None


#: Hovering axes of the relative equilibria; the index is the FMUs' integer parameter ``axis``.
AXES = ("u", "-u", "v", "-v")


@dataclass(frozen=True)
class EquilibriumChoice:
    """Which classical relative equilibrium (eq 14): the asteroid axis and the root of eq 16.

    Attributes
    ----------
    axis : {"u", "-u", "v", "-v"}
        Principal axis of the asteroid on which the spacecraft hovers.
    root : "outer" or int
        Which root of the radial balance (eq 16) when several exist: "outer"
        (largest radius) or an index into the ascending list.
    """

    axis: str = "u"
    root: str | int = "outer"

    def __post_init__(self) -> None:
        if self.axis not in AXES:
            raise ParameterError(f"equilibrium.axis: must be one of {AXES}, got {shown(self.axis)}")
        if not (self.root == "outer" or (isinstance(self.root, int) and not isinstance(self.root, bool))):
            raise ParameterError(f"equilibrium.root: must be 'outer' or an integer index, got {shown(self.root)}")


_W_BLOCKS = ("W_aa", "W_bb", "W_gg", "W_RR", "W_ab", "W_ag", "W_bg", "W_aR", "W_bR", "W_gR")
_ETA_DIAG = {"W_aa": (1, 2, 3), "W_bb": (4, 5, 6), "W_gg": (7, 8, 9), "W_RR": (10, 11, 12)}
_SYMMETRIC = ("W_aa", "W_bb", "W_gg", "W_RR")


@dataclass(frozen=True, eq=False)
class Shaping:
    """Quadratic artificial potential Delta V (eq 39) as a 12x12 symmetric matrix W.

    The ordering is [delta alpha, delta beta, delta gamma, delta R].  The paper's
    diagonal choice (eqs 45-48) fills W_aa = diag(eta1, eta2, eta3),
    W_bb = diag(eta4, eta5, eta6), W_gg = diag(eta7, eta8, eta9),
    W_RR = diag(eta10, eta11, eta12).

    Attributes
    ----------
    W : ndarray, shape (12, 12)
        Gain matrix; units N m for the attitude blocks, N/m for W_RR, N for the mixed.
    """

    W: np.ndarray = field(default_factory=lambda: np.zeros((12, 12)))

    def __post_init__(self) -> None:
        W = np.array(self.W, dtype=float)
        if W.shape != (12, 12):
            raise ParameterError(f"shaping.W: must be 12x12, got shape {W.shape}")
        if not np.all(np.isfinite(W)):
            raise ParameterError("shaping.W: entries must be finite")
        RULES["shaping.W"].check(float(np.abs(W).max(initial=0.0)), "shaping.W (largest |entry|)")
        if not np.allclose(W, W.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(W).max())):
            raise ParameterError("shaping.W: must be symmetric (eq 39)")
        W.setflags(write=False)
        object.__setattr__(self, "W", W)

    def __eq__(self, other: object) -> bool:
        # The generated dataclass __eq__ would compare arrays elementwise and fail.
        return isinstance(other, Shaping) and np.array_equal(self.W, other.W)

    def __hash__(self) -> int:
        return hash(self.W.tobytes())

    def __repr__(self) -> str:
        """The non-zero diagonal gains (and whether W has off-diagonal terms), not the 12x12 matrix."""
        W = self.W
        gains = [f"eta{k + 1}={W[k, k]:g}" for k in range(12) if W[k, k] != 0.0]
        if np.any(W - np.diag(np.diag(W))):
            gains.append("off-diagonal W")
        return f"Shaping({', '.join(gains)})"

    @classmethod
    def from_etas(cls, **etas: float) -> "Shaping":
        """Diagonal gains of eqs 45-48: keyword arguments eta1 ... eta12 (missing = 0)."""
        W = np.zeros((12, 12))
        for key, value in etas.items():
            k = int(key[3:])
            W[k - 1, k - 1] = _finite(f"shaping.{key}", value)
        return cls(W)

    @property
    def is_zero(self) -> bool:
        return not np.any(self.W)

    def eta(self, k: int) -> float:
        """Diagonal gain eta_k (eqs 46-47), 1 <= k <= 12."""
        return float(self.W[k - 1, k - 1])

    def off_gains(self, indices: Sequence[int]) -> bool:
        """Whether W has an entry other than the diagonal gains eta_k, k in ``indices`` (which a
        component taking those gains only, the generated laws or the controller FMU, cannot represent)."""
        inside = np.zeros((12, 12), dtype=bool)
        j = [k - 1 for k in indices]
        inside[j, j] = True
        return bool(np.any(self.W[~inside]))


#: The six diagonal shaping gains the paper uses (eq 48), by index k of eta_k.
GAIN_INDICES = (2, 3, 6, 10, 11, 12)
#: The diagonal gains the generated control laws take (the compiled loop's W): the paper's six, then
#: eta5, eta9 (d beta_v, d gamma_w), which separate the 180 deg roll about R_e
#: (analysis.gains.roll_separating_gains; docs/control_laws.md 6.7). The controller FMUs take these eight
#: as their parameters ``eta<k>`` (core.fmu_parameters.GAIN_PARAMETERS).
LOOP_GAIN_INDICES = GAIN_INDICES + (5, 9)
#: Their values in the paper's simulations (eq 66): N m for eta2, eta3, eta6; N/m for eta10-12.
PAPER_GAINS = {2: 1e-4, 3: 1e-4, 6: 1e-4, 10: 1e-2, 11: 1e-4, 12: 1e-4}

DISSIPATION_LAWS = ("none", "paper", "damping", "robust")


@dataclass(frozen=True)
class Dissipation:
    """Energy dissipation law added to potential shaping.

    Attributes
    ----------
    law : {"none", "paper", "damping", "robust"}
        "paper": eqs 68-69 with the schedule
        eta13(t) = eta13_base * eta13_growth**(t / eta13_time);
        "damping": linear damping T = -D_w w_rel, F = -D_v v_rel;
        "robust": the damping law on the relative rates formed with an observer's
        estimate of omega_T, the feedforward that holds the pose at that spin, and
        disturbance observers that remove the residual torque and force (eight
        internal states; docs/control_laws.md section 6).
    eta13_base : float
        Gain at t = 0 (the paper: -1e-2); must be <= 0.  It multiplies an energy [J]:
        [N m/J] = [-] in the torque of eq 68, [N/J] = [1/m] in the force of eq 69.
    eta13_growth, eta13_time : float
        Growth factor per eta13_time seconds (the paper: 1.6 per 1e4 s).
    epsilon : float
        Regularisation of the unit vectors v/sqrt(|v|^2 + e^2), as a fraction of
        omega_T (angular) and omega_T R_e (linear); 0 is the paper's exact law.
    damping_w : tuple of float
        Angular damping D_w [N m s] (diagonal), damping law only.
    damping_v : tuple of float
        Linear damping D_v [N s/m] (diagonal), damping law only.
    robust_damping_w, robust_damping_v : tuple of float
        The robust law's damping gains [N m s], [N s/m] (diagonal, >= 0).
    observer_l1, observer_l2 : float
        Robust law: gains of the omega_T observer [1/s], [1/s^2] (> 0): its error
        obeys s^2 + l1 s + l2 = 0 to first order.
    dob_torque, dob_force : float
        Robust law: bandwidths of the disturbance observers of the residual torque
        and force [1/s] (> 0): their errors decay as exp(-L t).
    """

    law: str = "none"
    eta13_base: float = -1e-2
    eta13_growth: float = 1.6
    eta13_time: float = 1e4
    epsilon: float = 1e-6
    # Defaults: the paper's case tuned on the linearisation (gains.recommend_damping_gains):
    # slowest decay rate 1.43e-4 1/s, damping ratios >= 0.97.
    damping_w: tuple[float, float, float] = (80.0, 8000.0, 10500.0)
    damping_v: tuple[float, float, float] = (14.2, 1.84, 3.5)
    # The robust law's defaults: tuned on the linearisation with the observer and
    # integrator states (docs/control_laws.md section 6.3).
    robust_damping_w: tuple[float, float, float] = (80.0, 8000.0, 10500.0)
    robust_damping_v: tuple[float, float, float] = (1.5, 1.5, 1.5)
    observer_l1: float = 2e-3
    observer_l2: float = 1e-6
    dob_torque: float = 1e-4
    dob_force: float = 1e-4

    def __post_init__(self) -> None:
        if self.law not in DISSIPATION_LAWS:
            raise ParameterError(f"dissipation.law: must be one of {DISSIPATION_LAWS}, got {shown(self.law)}")
        object.__setattr__(self, "eta13_base", _finite("dissipation.eta13_base", self.eta13_base))
        object.__setattr__(self, "eta13_growth", _positive("dissipation.eta13_growth", self.eta13_growth))
        object.__setattr__(self, "eta13_time", _positive("dissipation.eta13_time", self.eta13_time))
        object.__setattr__(self, "epsilon", _finite("dissipation.epsilon", self.epsilon))
        for key in ("damping_w", "damping_v", "robust_damping_w", "robust_damping_v"):
            object.__setattr__(self, key, _vector(f"dissipation.{key}", getattr(self, key)))
        for key in ("observer_l1", "observer_l2", "dob_torque", "dob_force"):
            object.__setattr__(self, key, _positive(f"dissipation.{key}", getattr(self, key)))


@dataclass(frozen=True)
class InitialCondition:
    """Initial state as offsets from the equilibrium z_e, or an explicit state.

    Attributes
    ----------
    rotation_deg : tuple of float
        Rotation vector [deg] applied to the equilibrium triad alpha_e, beta_e,
        gamma_e (eq 67 uses [0, 0, 10]).
    position_offset : tuple of float
        R0 = R_e + R_e * position_offset (eq 67 uses [0, 0.03, 0.03]).
    rate_scale : float
        Pi0 = rate_scale Pi_e, P0 = rate_scale P_e, i.e. Omega_e / omega_T (eq 67: 1).
    state : tuple of float or None
        Explicit 18-state [Pi, alpha, beta, gamma, R, P]; overrides the offsets.
    """

    rotation_deg: tuple[float, float, float] = (0.0, 0.0, 10.0)
    position_offset: tuple[float, float, float] = (0.0, 0.03, 0.03)
    rate_scale: float = 1.0
    state: tuple[float, ...] | None = None

    def __post_init__(self) -> None:
        object.__setattr__(self, "rotation_deg", _vector("initial.rotation_deg", self.rotation_deg))
        object.__setattr__(self, "position_offset", _vector("initial.position_offset", self.position_offset))
        object.__setattr__(self, "rate_scale", _finite("initial.rate_scale", self.rate_scale))
        if self.state is not None:
            object.__setattr__(self, "state", _vector("initial.state", self.state, 18))


#: The gravity fields of ``[gravity] model``: the paper's (eq 7) and the truth fields.
GRAVITY_MODELS = ("degree2", "harmonics", "ellipsoid", "polyhedron")


@dataclass(frozen=True)
class Gravity:
    """The asteroid's gravity field (``[gravity]``): the paper's degree 2 (the default) or a truth field.

    Attributes
    ----------
    model : {"degree2", "harmonics", "ellipsoid", "polyhedron"}
        "degree2": eq 7 with ``[asteroid]`` mu, c20, c22, radius (the paper's field);
        "harmonics": C_nm, S_nm from ``coefficients`` (an ICGEM .gfc file), or the homogeneous
        ellipsoid's own to ``degree``; "ellipsoid": the exact homogeneous ellipsoid of
        ``semi_axes``; "polyhedron": the constant-density polyhedron of ``shape`` (an OBJ or
        vertex-facet file), or the geodesic mesh of the ellipsoid with ``mesh_frequency``.
        The ellipsoid and the polyhedron have G M = ``asteroid.mu``; the harmonics the file's.
    inertia_term : {"full", "point_mass"} or None
        The spacecraft-inertia term of the mutual potential: the whole 1/2 tr(I grad grad U)
        ("full", the truth fields' default) or its point-mass part only ("point_mass": the
        paper's truncation of eqs 6-7).  degree2 is always the paper's.
    semi_axes : tuple of float or None
        The body's ellipsoid: semi-axes along u, v, w [m].
    density : float or None
        [kg/m^3]: with no ``semi_axes``, the ellipsoid of this density that has the
        asteroid's c20, c22 at its radius (G = 6.67430e-11).
    coefficients : str or None
        Path of the coefficient file (relative paths: from the config file's folder).
    degree : int or None
        Degree and order to keep (default: the file's, or 16 for the ellipsoid's own).
    shape : str or None
        Path of the polyhedron's mesh (relative: from the config file's folder).
    shape_unit : float
        Metres per mesh unit (1000 for a mesh in km).
    mesh_frequency : int
        Geodesic frequency nu of the generated ellipsoid mesh: 20 nu^2 faces (10: 2000).
    """

    model: str = "degree2"
    inertia_term: str | None = None
    semi_axes: tuple[float, float, float] | None = None
    density: float | None = None
    coefficients: str | None = None
    degree: int | None = None
    shape: str | None = None
    shape_unit: float = 1.0
    mesh_frequency: int = 10

    def __post_init__(self) -> None:
        if self.model not in GRAVITY_MODELS:
            raise ParameterError(f"gravity.model: must be one of {GRAVITY_MODELS}, got {self.model!r}")
        if self.inertia_term not in (None, "full", "point_mass"):
            raise ParameterError(f"gravity.inertia_term: must be 'full' or 'point_mass', got {self.inertia_term!r}")
        if self.model == "degree2" and self.inertia_term == "full":
            raise ParameterError("gravity.inertia_term: degree2 is eq 7, whose inertia term sees the point mass only "
                                 "(use model harmonics for the full term)")
        if self.semi_axes is not None:
            object.__setattr__(self, "semi_axes", _vector("gravity.semi_axes", self.semi_axes))
            for i, a in enumerate(self.semi_axes):
                if not a > 0.0:
                    raise ParameterError(f"gravity.semi_axes[{i + 1}]: must be > 0 [m], got {a:g}")
        if self.density is not None:
            object.__setattr__(self, "density", _positive("gravity.density", self.density))
            if self.semi_axes is not None:
                raise ParameterError("gravity.density: give either semi_axes or density, not both")
        object.__setattr__(self, "shape_unit", _positive("gravity.shape_unit", self.shape_unit))
        for key in ("degree", "mesh_frequency"):
            value = getattr(self, key)
            if value is not None and (isinstance(value, bool) or not isinstance(value, int)
                                      or not 1 <= value <= (40 if key == "degree" else 400)):
                raise ParameterError(f"gravity.{key}: must be an integer 1..{40 if key == 'degree' else 400}, "
                                     f"got {value!r}")
        for key in ("coefficients", "shape"):
            value = getattr(self, key)
            if value is not None and not isinstance(value, str):
                raise ParameterError(f"gravity.{key}: must be a path (a string), got {value!r}")
        has_ellipsoid = self.semi_axes is not None or self.density is not None
        needs = {"harmonics": self.coefficients is not None or has_ellipsoid,
                 "ellipsoid": has_ellipsoid, "polyhedron": self.shape is not None or has_ellipsoid}
        if not needs.get(self.model, True):
            what = {"harmonics": "coefficients (a .gfc file) or the ellipsoid (semi_axes or density)",
                    "ellipsoid": "semi_axes or density", "polyhedron": "shape (a mesh file) or the ellipsoid "
                    "(semi_axes or density)"}[self.model]
            raise ParameterError(f"gravity.model: {self.model} needs {what}")

    def with_model(self, model: str, source: str = "--gravity") -> "Gravity":
        """The same section with ``model`` instead (degree2 drops ``inertia_term``); ParameterError
        names ``source`` when the section lacks what the model needs."""
        try:
            return replace(self, model=model, inertia_term=None if model == "degree2" else self.inertia_term)
        except ParameterError as exc:
            raise ParameterError(f"{source} {model}: {exc}") from None

    @property
    def truth(self) -> bool:
        """Whether the field is a truth field (not the paper's degree 2)."""
        return self.model != "degree2"

    @property
    def inertia(self) -> str:
        """The inertia term in force: "point_mass" for degree2, else ``inertia_term`` (default "full")."""
        return "point_mass" if not self.truth else (self.inertia_term or "full")


#: The asteroid's heliocentric orbit in ``[sun] orbit``.
SUN_ORBITS = ("circular", "keplerian")
#: ``[sun] source``: the Sun from the orbit, or an input of the plant (the FMU code is the index).
SUN_SOURCES = ("ephemeris", "input")


def _flag(name: str, value: Any) -> bool:
    if not isinstance(value, (bool, np.bool_)):
        raise ParameterError(f"{name}: must be true or false, got {value!r}")
    return bool(value)


@dataclass(frozen=True)
class Sun:
    """Where the Sun is (``[sun]``): the asteroid's heliocentric orbit, its pole and its rotation.

    Used by ``[srp]`` and ``[tide]`` (nothing else reads it; with both off it changes nothing).
    The angles are ecliptic (J2000) and in degrees; docs/environment.md gives the rotations.

    Attributes
    ----------
    orbit : {"circular", "keplerian"}
        "circular": radius ``semi_major_axis_au`` (``eccentricity`` must be 0); "keplerian":
        the two-body ellipse of the elements below (Kepler's equation solved at each time).
    semi_major_axis_au : float
        Semi-major axis [AU] (> 0).
    eccentricity : float
        [-], 0 <= e < 1.
    inclination_deg, node_deg, periapsis_deg : float
        Inclination, longitude of the ascending node, argument of perihelion [deg].
    mean_anomaly_deg : float
        Mean anomaly at t = 0 [deg] (0: the run starts at perihelion).
    pole_longitude_deg, pole_latitude_deg : float
        Ecliptic longitude and latitude of the spin axis w [deg] (latitude in [-90, 90]).
    prime_meridian_deg : float
        Rotation angle of the u axis at t = 0 [deg], from the ascending node of the
        asteroid's equator on the ecliptic; it grows as ``asteroid.omega`` t.
    source : {"ephemeris", "input"}
        "ephemeris": the Sun's direction and distance from the orbit above; "input": they are
        inputs of the plant (an FMU importer drives them from its own ephemeris).
    """

    orbit: str = "circular"
    semi_major_axis_au: float = 1.0
    eccentricity: float = 0.0
    inclination_deg: float = 0.0
    node_deg: float = 0.0
    periapsis_deg: float = 0.0
    mean_anomaly_deg: float = 0.0
    pole_longitude_deg: float = 0.0
    pole_latitude_deg: float = 90.0
    prime_meridian_deg: float = 0.0
    source: str = "ephemeris"

    def __post_init__(self) -> None:
        if self.orbit not in SUN_ORBITS:
            raise ParameterError(f"sun.orbit: must be one of {SUN_ORBITS}, got {self.orbit!r}")
        if self.source not in SUN_SOURCES:
            raise ParameterError(f"sun.source: must be 'ephemeris' or 'input', got {self.source!r}")
        object.__setattr__(self, "semi_major_axis_au", _positive("sun.semi_major_axis_au", self.semi_major_axis_au))
        e = _finite("sun.eccentricity", self.eccentricity)
        if self.orbit == "circular" and e != 0.0:
            raise ParameterError(f"sun.eccentricity: a circular orbit has 0, got {e:g} (use orbit = 'keplerian')")
        object.__setattr__(self, "eccentricity", e)
        for key in ("inclination_deg", "node_deg", "periapsis_deg", "mean_anomaly_deg", "pole_longitude_deg",
                    "prime_meridian_deg"):
            object.__setattr__(self, key, _finite(f"sun.{key}", getattr(self, key)))
        object.__setattr__(self, "pole_latitude_deg", _finite("sun.pole_latitude_deg", self.pole_latitude_deg))


@dataclass(frozen=True)
class RadiationPressure:
    """Solar radiation pressure on a cannonball spacecraft (``[srp]``; off by default).

    F = -nu P(d) C_r A s (s the unit vector to the Sun, P(d) = flux (1 AU / d)^2 / c, nu = 0 in
    the body's shadow when ``[shadow]`` is on), applied at the centre of pressure: the torque
    is r_cp x F.  The spacecraft's mass is ``[spacecraft] mass``.

    Attributes
    ----------
    enabled : bool
    area_m2 : float
        Cross-section A [m^2] (> 0).
    reflectivity : float
        C_r [-] in [0, 2] (1: all absorbed, 2: all reflected specularly).
    centre_of_pressure_m : tuple of float
        Centre of pressure relative to the centre of mass, body frame [m].
    flux_w_m2 : float
        Solar flux at 1 AU [W/m^2] (default 1361, the total solar irradiance).
    """

    enabled: bool = False
    area_m2: float = 50.0
    reflectivity: float = 1.3
    centre_of_pressure_m: tuple[float, float, float] = (0.0, 0.0, 0.0)
    flux_w_m2: float = 1361.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "enabled", _flag("srp.enabled", self.enabled))
        object.__setattr__(self, "area_m2", _positive("srp.area_m2", self.area_m2))
        object.__setattr__(self, "reflectivity", _finite("srp.reflectivity", self.reflectivity))
        object.__setattr__(self, "centre_of_pressure_m", _vector("srp.centre_of_pressure_m",
                                                                  self.centre_of_pressure_m))
        object.__setattr__(self, "flux_w_m2", _positive("srp.flux_w_m2", self.flux_w_m2))


@dataclass(frozen=True)
class Tide:
    """The Sun's tide (``[tide]``; off by default): the third-body potential of the Sun relative to
    the asteroid's centre, to second order in the spacecraft's size (the tidal acceleration and
    the gravity-gradient torque), docs/environment.md.

    Attributes
    ----------
    enabled : bool
    """

    enabled: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "enabled", _flag("tide.enabled", self.enabled))


@dataclass(frozen=True)
class Shadow:
    """The body's shadow on the spacecraft (``[shadow]``; off by default): SRP is zero where the
    Sun's rays through the spacecraft meet the body first.

    Attributes
    ----------
    enabled : bool
    model : {"cylinder"}
        A cylindrical shadow (parallel rays, no penumbra) of the body's ellipsoid (``[gravity]``
        semi_axes or density), or of the sphere of ``asteroid.body_radius`` without one.
    """

    enabled: bool = False
    model: str = "cylinder"

    def __post_init__(self) -> None:
        object.__setattr__(self, "enabled", _flag("shadow.enabled", self.enabled))
        if self.model != "cylinder":
            raise ParameterError(f"shadow.model: must be 'cylinder', got {self.model!r}")


#: The keys of ``[sun]``, ``[srp]``, ``[tide]`` and ``[shadow]`` a plant takes as parameters (the plant
#: FMUs by these names, a vector's entries as ``key[1]`` ...; :mod:`.fmu_parameters`): (field, size, unit,
#: meaning).  The numbers' ranges are ``RULES[field]`` (the sections' checks above apply them); the
#: choice ``source`` is the index of its name in :data:`SUN_SOURCES`.  ``sun.orbit`` is no parameter: it
#: is "circular" exactly when the eccentricity is 0 (the two give the same Sun); nor is
#: ``shadow.model``, which has one choice.
ENVIRONMENT_FIELDS: tuple[tuple[str, int, str, str], ...] = (
    ("sun.semi_major_axis_au", 1, "AU", "a, the orbit's semi-major axis"),
    ("sun.eccentricity", 1, "-", "e in [0, 1) (0: the circular orbit)"),
    ("sun.inclination_deg", 1, "deg", "i, the orbit's inclination (ecliptic J2000)"),
    ("sun.node_deg", 1, "deg", "Omega, the longitude of the ascending node (ecliptic J2000)"),
    ("sun.periapsis_deg", 1, "deg", "omega, the argument of perihelion"),
    ("sun.mean_anomaly_deg", 1, "deg", "M at t = 0"),
    ("sun.pole_longitude_deg", 1, "deg", "the spin axis w, ecliptic longitude"),
    ("sun.pole_latitude_deg", 1, "deg", "the spin axis w, ecliptic latitude"),
    ("sun.prime_meridian_deg", 1, "deg", "the rotation angle W of u at t = 0 (from the equator's ascending node)"),
    ("sun.source", 1, "-", "0 = ephemeris (the orbit above), 1 = input (the importer drives the Sun)"),
    ("srp.enabled", 1, "-", "cannonball solar radiation pressure"),
    ("srp.area_m2", 1, "m^2", "A, the cross-section"),
    ("srp.reflectivity", 1, "-", "C_r in [0, 2]"),
    ("srp.centre_of_pressure_m", 3, "m", "r_cp, body frame, from the centre of mass"),
    ("srp.flux_w_m2", 1, "W/m^2", "the solar flux at 1 AU"),
    ("tide.enabled", 1, "-", "the Sun's tidal acceleration and gravity-gradient torque"),
    ("shadow.enabled", 1, "-", "the body's cylindrical shadow on SRP (acts on SRP only)"),
)

#: The switches of :data:`ENVIRONMENT_FIELDS` that make the plant forced (:attr:`Config.forces`: any of them on;
#: the shadow acts on SRP only). The native plant FMU reads the same list (generated, ``ah_force_switch_names``).
FORCE_SWITCHES = ("srp.enabled", "tide.enabled")


@dataclass(frozen=True)
class Design:
    """The model the controller is designed on (``[design]``), apart from the truth the plant flies in.

    Attributes
    ----------
    gravity : str or None
        The design field: a ``[gravity]`` model name ("degree2": the paper's eq 7 with
        ``[asteroid]``) taken with the rest of ``[gravity]``; None (the default): the config's own
        ``[gravity]`` model, so that truth and design agree.  The controller's z_e is the design
        model's equilibrium; SRP and the tide are never in the design model.
    """

    gravity: str | None = None

    def __post_init__(self) -> None:
        if self.gravity is not None and self.gravity not in GRAVITY_MODELS:
            raise ParameterError(f"design.gravity: must be one of {GRAVITY_MODELS}, got {self.gravity!r}")


@dataclass(frozen=True)
class Config:
    """A complete parameter set (one TOML file)."""

    asteroid: Asteroid = field(default_factory=Asteroid)
    spacecraft: Spacecraft = field(default_factory=Spacecraft)
    equilibrium: EquilibriumChoice = field(default_factory=EquilibriumChoice)
    shaping: Shaping = field(default_factory=Shaping)
    dissipation: Dissipation = field(default_factory=Dissipation)
    initial: InitialCondition = field(default_factory=InitialCondition)
    gravity: Gravity = field(default_factory=Gravity)
    sun: Sun = field(default_factory=Sun)
    srp: RadiationPressure = field(default_factory=RadiationPressure)
    tide: Tide = field(default_factory=Tide)
    shadow: Shadow = field(default_factory=Shadow)
    design: Design = field(default_factory=Design)
    scenarios: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    source: str = "<defaults>"

    def with_(self, **sections: Any) -> "Config":
        """A copy with whole sections replaced (``cfg.with_(shaping=Shaping())``)."""
        return replace(self, **sections)

    @property
    def forces(self) -> bool:
        """Whether a force beyond gravity is on (a switch of :data:`FORCE_SWITCHES`: ``[srp]`` or ``[tide]``)."""
        return any(getattr(getattr(self, section), key) for section, key in (f.split(".") for f in FORCE_SWITCHES))

    def design_config(self) -> "Config":
        """The config the controller is designed on: ``[gravity]`` with ``[design] gravity``'s model,
        no force beyond gravity (``self`` when they agree already)."""
        model = self.design.gravity or self.gravity.model
        if model == self.gravity.model and not self.forces:
            return self
        return replace(self, gravity=self.gravity.with_model(model, "design.gravity"), srp=RadiationPressure(),
                       tide=Tide(), shadow=Shadow(), design=Design())


_KEYS: dict[str, set[str]] = {
    "asteroid": {"mu", "c20", "c22", "radius", "omega", "body_radius"},
    "spacecraft": {"mass", "inertia", "ixx_per_mass", "sigma_x", "sigma_y"},
    "equilibrium": {"axis", "root"},
    "shaping": {f"eta{k}" for k in range(1, 13)} | set(_W_BLOCKS),
    "dissipation": {
        "law", "eta13_base", "eta13_growth", "eta13_time", "epsilon", "damping_w", "damping_v",
        "robust_damping_w", "robust_damping_v", "observer_l1", "observer_l2", "dob_torque", "dob_force",
    },
    "initial": {"rotation_deg", "position_offset", "rate_scale", "state"},
    "gravity": {"model", "inertia_term", "semi_axes", "density", "coefficients", "degree", "shape", "shape_unit",
                "mesh_frequency"},
    "sun": {"orbit", "semi_major_axis_au", "eccentricity", "inclination_deg", "node_deg", "periapsis_deg",
            "mean_anomaly_deg", "pole_longitude_deg", "pole_latitude_deg", "prime_meridian_deg", "source"},
    "srp": {"enabled", "area_m2", "reflectivity", "centre_of_pressure_m", "flux_w_m2"},
    "tide": {"enabled"},
    "shadow": {"enabled", "model"},
    "design": {"gravity"},
}

#: The sections of the truth environment beyond gravity and their dataclasses.
_ENVIRONMENT_SECTIONS = {"sun": Sun, "srp": RadiationPressure, "tide": Tide, "shadow": Shadow, "design": Design}


def _check_keys(section: str, data: Mapping[str, Any]) -> None:
    unknown = sorted(set(data) - _KEYS[section])
    if unknown:
        raise ParameterError(
            f"{section}.{unknown[0]}: unknown key (allowed: {', '.join(sorted(_KEYS[section]))})"
        )


def _shaping_from_dict(data: Mapping[str, Any]) -> Shaping:
    _check_keys("shaping", data)
    W = np.zeros((12, 12))
    index = {"a": 0, "b": 1, "g": 2, "R": 3}
    for block in _W_BLOCKS:
        row, col = index[block[2]], index[block[3]]
        # Eq 39 stores the lower blocks W_ab (rows beta, cols alpha) etc.; W_xy is
        # the block at (y, x) of the 4x4 block matrix (a diagonal block W_xx at (x, x)).
        r, c = col, row
        etas = [k for k in _ETA_DIAG.get(block, ()) if f"eta{k}" in data]
        if block in data:
            if etas:
                raise ParameterError(f"shaping.{block}: give either {block} or eta{etas[0]}, not both")
            M = _matrix3(f"shaping.{block}", data[block])
            if block in _SYMMETRIC and not np.allclose(M, M.T):
                raise ParameterError(f"shaping.{block}: must be symmetric (eq 39)")
            W[3 * r:3 * r + 3, 3 * c:3 * c + 3] = M
            if r != c:
                W[3 * c:3 * c + 3, 3 * r:3 * r + 3] = M.T
        for k in etas:
            W[k - 1, k - 1] = _finite(f"shaping.eta{k}", data[f"eta{k}"])
    return Shaping(W)


def _spacecraft_from_dict(data: Mapping[str, Any]) -> Spacecraft:
    _check_keys("spacecraft", data)
    sigma_keys = {"ixx_per_mass", "sigma_x", "sigma_y"}
    mass = data.get("mass", Spacecraft.mass)
    if "inertia" in data:
        both = sorted(sigma_keys & set(data))
        if both:
            raise ParameterError(f"spacecraft.{both[0]}: give either inertia or ixx_per_mass/sigma_x/sigma_y")
        return Spacecraft(mass=mass, inertia=data["inertia"])
    if sigma_keys & set(data):
        missing = sorted(sigma_keys - set(data))
        if missing:
            raise ParameterError(f"spacecraft.{missing[0]}: required with the sigma form (eq 65)")
        return Spacecraft.from_sigma(mass, data["ixx_per_mass"], data["sigma_x"], data["sigma_y"])
    return Spacecraft(mass=mass)


def _gravity_from_dict(data: Mapping[str, Any], source: str) -> Gravity:
    """``[gravity]`` with its file paths made absolute (relative ones from the config file's folder)."""
    _check_keys("gravity", data)
    values = dict(data)
    base = Path(source).parent if Path(source).is_file() else Path.cwd()
    for key in ("coefficients", "shape"):
        if isinstance(values.get(key), str):
            values[key] = str((base / values[key]).resolve())
    return Gravity(**values)


def config_from_dict(data: Mapping[str, Any], source: str = "<dict>") -> Config:
    """Build and validate a :class:`Config` from a nested mapping (a parsed TOML file).

    Sections are optional; a missing section takes the paper's defaults (eqs 62-67),
    except ``shaping`` (zero gains) and ``dissipation`` (law "none").
    The table ``[scenario.NAME]`` holds scenario settings, see :mod:`asteroid_hover.core.scenarios`.
    """
    allowed = set(_KEYS) | {"scenario"}
    unknown = sorted(set(data) - allowed)
    if unknown:
        raise ParameterError(f"{unknown[0]}: unknown section (allowed: {', '.join(sorted(allowed))})")
    for section in _KEYS:
        if section in data and not isinstance(data[section], Mapping):
            raise ParameterError(f"{section}: must be a table")
    sections: dict[str, Any] = {}
    if "asteroid" in data:
        _check_keys("asteroid", data["asteroid"])
        sections["asteroid"] = Asteroid(**data["asteroid"])
    if "spacecraft" in data:
        sections["spacecraft"] = _spacecraft_from_dict(data["spacecraft"])
    if "equilibrium" in data:
        _check_keys("equilibrium", data["equilibrium"])
        sections["equilibrium"] = EquilibriumChoice(**data["equilibrium"])
    if "shaping" in data:
        sections["shaping"] = _shaping_from_dict(data["shaping"])
    if "dissipation" in data:
        _check_keys("dissipation", data["dissipation"])
        sections["dissipation"] = Dissipation(**data["dissipation"])
    if "initial" in data:
        _check_keys("initial", data["initial"])
        sections["initial"] = InitialCondition(**data["initial"])
    if "gravity" in data:
        sections["gravity"] = _gravity_from_dict(data["gravity"], source)
    for section, cls in _ENVIRONMENT_SECTIONS.items():
        if section in data:
            _check_keys(section, data[section])
            sections[section] = cls(**data[section])
    scen = data.get("scenario", {})
    if not isinstance(scen, Mapping):
        raise ParameterError("scenario: must be a table of tables")
    return Config(**sections, scenarios=dict(scen), source=source)


#: The largest parameter file read [bytes] (the shipped ones have about 5 kB).
MAX_CONFIG_BYTES = 1_000_000
#: The deepest nesting of tables and arrays in a parameter file (the format uses 3).
MAX_CONFIG_DEPTH = 16


def _depth(value: Any) -> int:
    if isinstance(value, dict):
        return 1 + max(map(_depth, value.values()), default=0)
    if isinstance(value, list):
        return 1 + max(map(_depth, value), default=0)
    return 0


def read_toml(path: str | Path) -> dict[str, Any]:
    """The parsed TOML of a parameter file, read with the limits of a parameter file.

    A regular file only (not a FIFO, a device such as ``/dev/zero``, a folder), at most
    :data:`MAX_CONFIG_BYTES`, UTF-8 (a byte-order mark is skipped), tables and arrays nested
    at most :data:`MAX_CONFIG_DEPTH` deep: checked before anything is parsed.

    Raises
    ------
    ParameterError
        Naming the file and the rule it breaks.
    """
    path = Path(path)
    try:
        info = os.stat(path)
        if not stat.S_ISREG(info.st_mode):
            raise ParameterError(f"{path}: not a regular file (a parameter file is a TOML text file)")
        if info.st_size > MAX_CONFIG_BYTES:
            raise ParameterError(f"{path}: {info.st_size:,} bytes, more than a parameter file's limit of "
                                 f"{MAX_CONFIG_BYTES:,}")
        with open(path, "rb") as fh:
            data = fh.read(MAX_CONFIG_BYTES + 1)
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read ({exc.strerror})") from None
    if len(data) > MAX_CONFIG_BYTES:  # it grew while being read
        raise ParameterError(f"{path}: more than a parameter file's limit of {MAX_CONFIG_BYTES:,} bytes")
    if data.startswith(b"\xef\xbb\xbf"):  # a UTF-8 byte-order mark (some editors write one)
        data = data[3:]
    try:
        text = data.decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ParameterError(f"{path}: not UTF-8 text (byte {exc.start}: {exc.reason}); "
                             "TOML files are UTF-8") from None
    try:
        parsed = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: invalid TOML ({exc})") from None
    except RecursionError:
        parsed = None
    if parsed is None or _depth(parsed) > MAX_CONFIG_DEPTH:
        raise ParameterError(f"{path}: tables and arrays nested more than {MAX_CONFIG_DEPTH} deep (a parameter "
                             "file nests 3)")
    return parsed


def load_config(path: str | Path) -> Config:
    """Read (:func:`read_toml`) and validate a TOML parameter file.

    Raises
    ------
    ParameterError
        On unreadable files, files that are no parameter file, TOML syntax errors and every
        invalid value.
    """
    return config_from_dict(read_toml(path), source=str(Path(path)))
