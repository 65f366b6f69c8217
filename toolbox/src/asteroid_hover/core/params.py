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
import tomllib
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Mapping, Sequence

import numpy as np

__all__ = [
    "ParameterError",
    "RULE_TEXT",
    "RULE_PASSES",
    "FIELD_RULES",
    "check_rule",
    "Asteroid",
    "Spacecraft",
    "EquilibriumChoice",
    "Shaping",
    "GAIN_INDICES",
    "PAPER_GAINS",
    "Dissipation",
    "InitialCondition",
    "Config",
    "load_config",
    "config_from_dict",
]


class ParameterError(ValueError):
    """An invalid parameter; the message names the field and the rule."""


#: The rules of the parameter checks and their text.  A violation reads
#: ``"{field}: {RULE_TEXT[rule]}, got {value!r}"``.  The Python checks and the native
#: FMUs' C (generated from :data:`FIELD_RULES` and the FMU tables of
#: :mod:`.fmu_parameters`) apply this one list.
RULE_TEXT = {
    "finite": "must be finite",
    "positive": "must be > 0",
    "nonnegative": "must be >= 0",
    "eta13_sign": "must be <= 0 (eq 70 needs eta13 < 0)",
    "finite_nonnegative": "must be finite and >= 0",
    "limit": "must be finite and >= 0 (0 = unlimited)",
    "open_unit": "must be in (0, 1)",
    "initial_state": "initial state must be finite",
    "axis": "must be 0, 1, 2 or 3 (+u, -u, +v, -v)",
    "law": "must be 0 (shaping only), 1 (paper) or 2 (damping)",
}
#: Which values pass each rule (the C twins are in codegen/c/ah_rules.c).
RULE_PASSES = {
    "finite": math.isfinite,
    "positive": lambda x: math.isfinite(x) and x > 0.0,
    "nonnegative": lambda x: math.isfinite(x) and x >= 0.0,
    "eta13_sign": lambda x: math.isfinite(x) and x <= 0.0,
    "finite_nonnegative": lambda x: math.isfinite(x) and x >= 0.0,
    "limit": lambda x: math.isfinite(x) and x >= 0.0,
    "open_unit": lambda x: 0.0 < x < 1.0,
    "initial_state": math.isfinite,
    "axis": lambda x: 0 <= x < 4,
    "law": lambda x: 0 <= x < 3,
}
#: The rule of each scalar config field with a range (every number must also be finite).
FIELD_RULES = {
    "asteroid.mu": "positive", "asteroid.radius": "positive", "asteroid.omega": "positive",
    "asteroid.c20": "finite", "asteroid.c22": "finite",
    "spacecraft.mass": "positive",
    "dissipation.eta13_base": "eta13_sign", "dissipation.eta13_growth": "positive",
    "dissipation.eta13_time": "positive", "dissipation.epsilon": "nonnegative",
}


def check_rule(name: str, rule: str, value: Any) -> Any:
    """``value`` if it passes ``rule`` (a key of :data:`RULE_TEXT`), else ParameterError."""
    if not RULE_PASSES[rule](value):
        raise ParameterError(f"{name}: {RULE_TEXT[rule]}, got {value!r}")
    return value


def _field(name: str, value: Any) -> float:
    """A config field checked against its rule in :data:`FIELD_RULES`."""
    return check_rule(name, FIELD_RULES[name], _finite(name, value))


def _finite(name: str, value: Any) -> float:
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name}: must be a number, got {value!r}") from None
    return check_rule(name, "finite", x)


def _positive(name: str, value: Any) -> float:
    return check_rule(name, "positive", _finite(name, value))


def _vector(name: str, value: Any, n: int = 3) -> tuple[float, ...]:
    if isinstance(value, (str, bytes)) or not isinstance(value, Sequence) or len(value) != n:
        raise ParameterError(f"{name}: must be a list of {n} numbers, got {value!r}")
    return tuple(_finite(f"{name}[{i + 1}]", v) for i, v in enumerate(value))


def _matrix3(name: str, value: Any) -> np.ndarray:
    if not isinstance(value, Sequence) or len(value) != 3:
        raise ParameterError(f"{name}: must be a 3x3 list of lists, got {value!r}")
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
    """

    mu: float = 94.0
    c20: float = -0.2
    c22: float = 0.2
    radius: float = 500.0
    omega: float = 2.9089e-4

    def __post_init__(self) -> None:
        for key in ("mu", "radius", "omega", "c20", "c22"):
            object.__setattr__(self, key, _field(f"asteroid.{key}", getattr(self, key)))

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
        object.__setattr__(self, "mass", _field("spacecraft.mass", self.mass))
        inertia = _vector("spacecraft.inertia", self.inertia)
        for i, name in enumerate(("Ixx", "Iyy", "Izz")):
            if inertia[i] <= 0.0:
                raise ParameterError(f"spacecraft.inertia: {name} must be > 0, got {inertia[i]}")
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
        ixx = m * _positive("spacecraft.ixx_per_mass", ixx_per_mass)
        sx = _finite("spacecraft.sigma_x", sigma_x)
        sy = _finite("spacecraft.sigma_y", sigma_y)
        # Izz - Iyy = sx Ixx and Izz - Ixx = sy Iyy  =>  Iyy = Ixx (1 - sx)/(1 - sy).
        if sy == 1.0:
            raise ParameterError("spacecraft.sigma_y: must differ from 1 (eq 65 has no solution)")
        iyy = ixx * (1.0 - sx) / (1.0 - sy)
        izz = ixx + sy * iyy
        if iyy <= 0.0 or izz <= 0.0:
            raise ParameterError(
                f"spacecraft.sigma_x, sigma_y: ({sx}, {sy}) give non-physical inertia "
                f"(Iyy = {iyy:g}, Izz = {izz:g}; both must be > 0)"
            )
        try:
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
            raise ParameterError(f"equilibrium.axis: must be one of {AXES}, got {self.axis!r}")
        if not (self.root == "outer" or (isinstance(self.root, int) and not isinstance(self.root, bool))):
            raise ParameterError(f"equilibrium.root: must be 'outer' or an integer index, got {self.root!r}")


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
        if not np.allclose(W, W.T, rtol=0.0, atol=1e-12 * max(1.0, np.abs(W).max())):
            raise ParameterError("shaping.W: must be symmetric (eq 39)")
        W.setflags(write=False)
        object.__setattr__(self, "W", W)

    def __eq__(self, other: object) -> bool:
        # The generated dataclass __eq__ would compare arrays elementwise and fail.
        return isinstance(other, Shaping) and np.array_equal(self.W, other.W)

    def __hash__(self) -> int:
        return hash(self.W.tobytes())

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


#: The six diagonal shaping gains the paper uses (eq 48), by index k of eta_k.
GAIN_INDICES = (2, 3, 6, 10, 11, 12)
#: Their values in the paper's simulations (eq 66): N m for eta2, eta3, eta6; N/m for eta10-12.
PAPER_GAINS = {2: 1e-4, 3: 1e-4, 6: 1e-4, 10: 1e-2, 11: 1e-4, 12: 1e-4}

DISSIPATION_LAWS = ("none", "paper", "damping")


@dataclass(frozen=True)
class Dissipation:
    """Energy dissipation law added to potential shaping.

    Attributes
    ----------
    law : {"none", "paper", "damping"}
        "paper": eqs 68-69 with the schedule
        eta13(t) = eta13_base * eta13_growth**(t / eta13_time);
        "damping": linear damping T = -D_w w_rel, F = -D_v v_rel.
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

    def __post_init__(self) -> None:
        if self.law not in DISSIPATION_LAWS:
            raise ParameterError(f"dissipation.law: must be one of {DISSIPATION_LAWS}, got {self.law!r}")
        for key in ("eta13_base", "eta13_growth", "eta13_time", "epsilon"):
            object.__setattr__(self, key, _field(f"dissipation.{key}", getattr(self, key)))
        for key in ("damping_w", "damping_v"):
            vec = _vector(f"dissipation.{key}", getattr(self, key))
            if min(vec) < 0.0:
                raise ParameterError(f"dissipation.{key}: entries must be >= 0, got {vec}")
            object.__setattr__(self, key, vec)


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


@dataclass(frozen=True)
class Config:
    """A complete parameter set (one TOML file)."""

    asteroid: Asteroid = field(default_factory=Asteroid)
    spacecraft: Spacecraft = field(default_factory=Spacecraft)
    equilibrium: EquilibriumChoice = field(default_factory=EquilibriumChoice)
    shaping: Shaping = field(default_factory=Shaping)
    dissipation: Dissipation = field(default_factory=Dissipation)
    initial: InitialCondition = field(default_factory=InitialCondition)
    scenarios: Mapping[str, Mapping[str, Any]] = field(default_factory=dict)
    source: str = "<defaults>"

    def with_(self, **sections: Any) -> "Config":
        """A copy with whole sections replaced (``cfg.with_(shaping=Shaping())``)."""
        return replace(self, **sections)


_KEYS: dict[str, set[str]] = {
    "asteroid": {"mu", "c20", "c22", "radius", "omega"},
    "spacecraft": {"mass", "inertia", "ixx_per_mass", "sigma_x", "sigma_y"},
    "equilibrium": {"axis", "root"},
    "shaping": {f"eta{k}" for k in range(1, 13)} | set(_W_BLOCKS),
    "dissipation": {
        "law", "eta13_base", "eta13_growth", "eta13_time", "epsilon", "damping_w", "damping_v",
    },
    "initial": {"rotation_deg", "position_offset", "rate_scale", "state"},
}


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
        # the block at (y, x) of the 4x4 block matrix.
        r, c = (row, col) if row == col else (col, row)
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
        return Spacecraft(mass=_positive("spacecraft.mass", mass), inertia=data["inertia"])
    if sigma_keys & set(data):
        missing = sorted(sigma_keys - set(data))
        if missing:
            raise ParameterError(f"spacecraft.{missing[0]}: required with the sigma form (eq 65)")
        return Spacecraft.from_sigma(mass, data["ixx_per_mass"], data["sigma_x"], data["sigma_y"])
    return Spacecraft(mass=_positive("spacecraft.mass", mass))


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
    scen = data.get("scenario", {})
    if not isinstance(scen, Mapping):
        raise ParameterError("scenario: must be a table of tables")
    return Config(**sections, scenarios=dict(scen), source=source)


def load_config(path: str | Path) -> Config:
    """Read and validate a TOML parameter file.

    Raises
    ------
    ParameterError
        On unreadable files, TOML syntax errors and every invalid value.
    """
    path = Path(path)
    try:
        text = path.read_text(encoding="utf-8")
    except OSError as exc:
        raise ParameterError(f"{path}: cannot read ({exc.strerror})") from None
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ParameterError(f"{path}: invalid TOML ({exc})") from None
    return config_from_dict(data, source=str(path))
