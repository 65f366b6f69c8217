"""Eq 9 in the truth environment: a gravity model (eq 7 or a truth field) plus the Sun's tide and SRP.

    z_dot = B(z) grad (H + V_t)(z, t) + G (u + u_srp(z, t))

(eq 8 with the tide's potential V_t added to H, and SRP the non-conservative input beside
the control, :mod:`.forces`).  Eq 9 is linear in dV/d(alpha, beta, gamma, R), and that gradient
enters only Pi_dot (eq 10) and P_dot (eq 11); so the tide's gradient enters as the wrench
:func:`~.forces.potential_wrench` of dV_t added to the control, with the gravity model's own
eq 9 evaluated once (one copy of eq 9).

The plant is time-dependent: :meth:`ForcedModel.rhs_at` takes t.  With ``[sun] source =
"input"`` the Sun's direction and distance are inputs (:meth:`ForcedModel.rhs_given_sun`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from ..dynamics import Model, _components, _pack
from ..ops import NUMERIC
from ..params import RadiationPressure, Tide
from .ephemeris import AU, GM_SUN, Ephemeris, body_direction
from .forces import potential_wrench, radiation_pressure, shadow_factor, srp_wrench, tide_gradient, tide_potential

__all__ = ["ForcedModel", "HeldSun", "TruthBatch", "ENVIRONMENT_DATA", "environment_row", "unit_direction"]

#: The data of a forced plant the generated C reads (the C array ``env``, codegen/forces.py), in
#: order, with sizes: the tide's GM_sun (0: the tide off), C_r A (0: SRP off) and the flux at 1 AU,
#: the centre of pressure, the shadow's 1/a^2 of the body's semi-axes (0: no shadow; the quadric
#: x'Dx = 1 with D = 0 is empty), and the ephemeris (:class:`.Ephemeris`: a, b, e, the mean
#: motion, M0, W0, omega_T and the constant rotation's two columns, row-major).
ENVIRONMENT_DATA = (("tide_gm", 1), ("cr_area", 1), ("flux", 1), ("r_cp", 3), ("shadow_q", 3), ("orbit_a", 1),
                    ("orbit_b", 1), ("eccentricity", 1), ("mean_motion", 1), ("M0", 1), ("W0", 1),
                    ("omega", 1), ("sun_matrix", 6))


def environment_row(tide_on: Any, srp_on: Any, shadow_on: Any, cr_area: Any, flux: Any, r_cp: Sequence[Any],
                    axes: Sequence[Any], ephemeris: Any) -> list[Any]:
    """The values of :data:`ENVIRONMENT_DATA`, each force switched by its data (the switches 0 or 1: the
    tide's GM_sun, C_r A and the shadow's 1/a^2 are 0 when off), the ephemeris's numbers
    (:func:`.ephemeris.orbit_data`).  Component-wise: the native plant FMU's ``ah_environment_setup``
    is traced from it (codegen/forces.py)."""
    e = ephemeris
    q = [srp_on * shadow_on / (a * a) for a in axes]
    return [tide_on * GM_SUN, srp_on * cr_area, flux, *r_cp, *q, e.a, e._b, e.e, e.mean_motion, e.M0, e.W0, e.omega,
            *(x for row in e._M for x in row)]


def unit_direction(s: Sequence[Any], ops: Any = NUMERIC) -> tuple[Any, Any, Any]:
    """s / |s| component-wise: the held Sun's direction (:meth:`HeldSun.set`).  The native plant FMU holds
    its Sun input by the C generated from it (``ah_unit_direction``), and its d der(z)/d sun_direction is
    traced through it (codegen/forces.py)."""
    n = ops.sqrt(s[0] * s[0] + s[1] * s[1] + s[2] * s[2])
    return s[0] / n, s[1] / n, s[2] / n


@dataclass(frozen=True)
class ForcedModel:
    """A gravity model with the Sun's tide and radiation pressure (module docstring).

    Parameters
    ----------
    base : Model
        Eq 9's gravity: :class:`~asteroid_hover.core.dynamics.Model` (eq 7) or a
        :class:`~asteroid_hover.core.gravity.mutual.FieldModel`.
    ephemeris : Ephemeris
        The Sun in the asteroid frame.
    srp, tide : RadiationPressure, Tide
        The ``[srp]`` and ``[tide]`` sections (either may be off).
    shadow_axes : tuple of float or None
        Semi-axes of the body's ellipsoid casting the cylindrical shadow (None: no shadow).
    """

    base: Model
    ephemeris: Ephemeris
    srp: RadiationPressure
    tide: Tide
    shadow_axes: tuple[float, float, float] | None = None

    def __post_init__(self) -> None:
        b = self.base
        object.__setattr__(self, "_I", (b.Ixx, b.Iyy, b.Izz))
        object.__setattr__(self, "_cr_area", self.srp.reflectivity * self.srp.area_m2)
        object.__setattr__(self, "_r_cp", tuple(self.srp.centre_of_pressure_m))
        object.__setattr__(self, "_tide_gm", GM_SUN)

    # the spacecraft and asteroid constants the consumers of a plant read
    m = property(lambda self: self.base.m)
    inertia = property(lambda self: self.base.inertia)
    omega = property(lambda self: self.base.omega)
    Ixx = property(lambda self: self.base.Ixx)
    Iyy = property(lambda self: self.base.Iyy)
    Izz = property(lambda self: self.base.Izz)
    asteroid = property(lambda self: self.base.asteroid)
    spacecraft = property(lambda self: self.base.spacecraft)

    # eq 6's H and the relative velocities (the plant's derived outputs, core.components.derived_outputs)
    _hamiltonian = property(lambda self: self.base._hamiltonian)
    hamiltonian = property(lambda self: self.base.hamiltonian)
    _relative_angular_velocity = property(lambda self: self.base._relative_angular_velocity)
    _relative_velocity = property(lambda self: self.base._relative_velocity)

    @property
    def field(self) -> Any:
        """The truth gravity field (None: eq 7)."""
        return getattr(self.base, "field", None)

    # ------------------------------------------------------------ component-wise
    def _parts(self, s_A: Any, d: Any, c: Sequence[Any], ops: Any = NUMERIC) -> tuple[tuple, tuple]:
        """The tide's wrench and the SRP wrench (each (T, F), body frame) at the state components c."""
        al, be, ga, R = c[3:6], c[6:9], c[9:12], c[12:15]
        s_B = body_direction(s_A, *al, *be, *ga)
        zero = (0.0,) * 6
        tide = zero
        if self.tide.enabled:
            k = self._tide_gm / (d * d * d)
            tide = potential_wrench(al, be, ga, R, tide_gradient(k, self.base.m, self._I, s_A, s_B, R))
        srp = zero
        if self.srp.enabled:
            nu = 1.0
            if self.shadow_axes is not None:
                r = [al[0] * R[0] + al[1] * R[1] + al[2] * R[2], be[0] * R[0] + be[1] * R[1] + be[2] * R[2],
                     ga[0] * R[0] + ga[1] * R[1] + ga[2] * R[2]]
                nu = shadow_factor(r, s_A, self.shadow_axes, ops)
            srp = srp_wrench(radiation_pressure(self.srp.flux_w_m2, d, AU), self._cr_area, nu, s_B, self._r_cp)
        return tide, srp

    def environment_components(self, s_A: Any, d: Any, c: Sequence[Any], ops: Any = NUMERIC) -> tuple:
        """The wrench (T, F) the environment adds to the control: the tide's plus SRP's."""
        tide, srp = self._parts(s_A, d, c, ops)
        return tuple(a + b for a, b in zip(tide, srp))

    def _eq9_sun(self, s_A: Any, d: Any, c: Sequence[Any], u: Sequence[Any], ops: Any = NUMERIC) -> tuple:
        """Eq 9 with the environment, the Sun given (s_A, d)."""
        e = self.environment_components(s_A, d, c, ops)
        return self.base._eq9(*c, *(ui + ei for ui, ei in zip(u, e)))

    def _eq9_at(self, t: Any, c: Sequence[Any], u: Sequence[Any], ops: Any = NUMERIC) -> tuple:
        """Eq 9 with the environment at time t (the ephemeris's Sun)."""
        s_A, d = self.ephemeris.direction(t, ops)
        return self._eq9_sun(s_A, d, c, u, ops)

    def environment_data(self) -> list[float]:
        """The values of :data:`ENVIRONMENT_DATA` (the generated C's ``env``) of this plant."""
        axes = (1.0, 1.0, 1.0) if self.shadow_axes is None else self.shadow_axes
        values = environment_row(float(self.tide.enabled), float(self.srp.enabled), float(self.shadow_axes is not None),
                                 self._cr_area, self.srp.flux_w_m2, self._r_cp, axes, self.ephemeris)
        return [float(v) for v in values]

    # ------------------------------------------------------------------ arrays
    def rhs_at(self, t: float, z: list[float], u: list[float]) -> tuple[float, ...]:
        """Eq 9 with the environment on plain lists at time t (the integrators' hot path)."""
        return self._eq9_at(t, z, u)

    def rhs_given_sun(self, s_A: Sequence[float], d: float, z: list[float], u: list[float]) -> tuple[float, ...]:
        """Eq 9 with the Sun an input: its unit vector s_A in the asteroid frame and its distance d [m]."""
        return self._eq9_sun(tuple(s_A), d, z, u)

    def vector_field_at(self, t: Any, z: np.ndarray, u: np.ndarray | None = None) -> np.ndarray:
        """Eq 9 with the environment; z of shape (18,) or (N, 18) (t a float, or (N,) times)."""
        c = _components(z)
        uc = (0.0,) * 6 if u is None else _components(u)
        return _pack(self._eq9_at(t, c, uc), z)

    def wrenches(self, t: Any, z: np.ndarray) -> dict[str, np.ndarray]:
        """The tide's and SRP's torque and force at time t: ``{"tide": (.., 6), "srp": (.., 6)}``."""
        s_A, d = self.ephemeris.direction(t)
        tide, srp = self._parts(s_A, d, _components(z))
        return {"tide": _pack(tide, z), "srp": _pack(srp, z)}

    def tide_potential(self, t: Any, z: np.ndarray) -> Any:
        """V_t(z, t) [J] (0 with the tide off)."""
        if not self.tide.enabled:
            return 0.0 * np.asarray(z, dtype=float)[..., 0]
        s_A, d = self.ephemeris.direction(t)
        c = _components(z)
        s_B = body_direction(s_A, *c[3:12])
        return tide_potential(GM_SUN / d ** 3, self.base.m, self._I, s_B, c[12:15])

    def hamiltonian_at(self, t: Any, z: np.ndarray) -> Any:
        """H + V_t [J]: the conservative part's Hamiltonian at time t."""
        return self.base.hamiltonian(z) + self.tide_potential(t, z)

    def sun_direction_body(self, t: Any, z: np.ndarray) -> np.ndarray:
        """s_B, the unit vector to the Sun in the body frame."""
        s_A, _ = self.ephemeris.direction(t)
        return _pack(body_direction(s_A, *_components(z)[3:12]), z)

    def frozen(self, t0: float = 0.0) -> "ForcedModel":
        """This plant with the Sun fixed in inertial space from t0 (:meth:`.Ephemeris.frozen`)."""
        return ForcedModel(self.base, self.ephemeris.frozen(t0), self.srp, self.tide, self.shadow_axes)


class HeldSun:
    """The Sun as an input (``[sun] source = "input"``): an ephemeris whose :meth:`direction` is the Sun
    last set, at any time (a plant FMU's ``sun_direction``, ``sun_distance`` held over a step).

    Parameters
    ----------
    s_A : sequence of float
        The direction to the Sun in the asteroid frame (normalised here; not zero).
    d : float
        The distance [m] (> 0).
    """

    def __init__(self, s_A: Sequence[float] = (1.0, 0.0, 0.0), d: float = AU) -> None:
        self.set(s_A, d)

    def set(self, s_A: Sequence[float], d: float) -> None:
        """Hold the Sun (s_A, d); ValueError naming the input if it is not finite, s_A zero or d not > 0."""
        s = [float(x) for x in s_A]
        n = math.sqrt(sum(x * x for x in s))
        if not (math.isfinite(n) and n > 0.0):
            raise ValueError(f"sun_direction: must be a finite non-zero vector, got {s}")
        if not (math.isfinite(d) and d > 0.0):
            raise ValueError(f"sun_distance: must be finite and > 0, got {d}")
        self.s_A, self.d = tuple(float(x) for x in unit_direction(s)), float(d)

    def direction(self, t: Any, ops: Any = NUMERIC) -> tuple[tuple[float, float, float], float]:
        """(s_A, d) as held, whatever t."""
        return self.s_A, self.d


class TruthBatch:
    """N plants of the truth environment for the Python ensemble (:func:`asteroid_hover.sim.ensemble.run_closed_loop`).

    Each case is its own plant (a :class:`ForcedModel`, or a gravity model without forces):
    :meth:`columns_at` evaluates them case by case on the (18, Na) columns.
    """

    def __init__(self, plants: Sequence[Any]) -> None:
        if len(plants) == 0:
            raise ValueError("plants: need at least one case")
        self.plants = list(plants)
        self.inertia = np.array([p.inertia for p in self.plants], dtype=float)
        self.m = np.array([p.m for p in self.plants], dtype=float)

    def __len__(self) -> int:
        return len(self.plants)

    def take(self, idx: np.ndarray) -> "TruthBatch":
        return TruthBatch([self.plants[int(i)] for i in idx])

    def case(self, j: int) -> Any:
        return self.plants[j]

    def columns_at(self, t: np.ndarray, zc: np.ndarray, uc: np.ndarray) -> list[np.ndarray]:
        """Eq 9 of each case on the columns zc (18, Na), uc (6, Na) at its time t (Na,)."""
        t = np.broadcast_to(np.asarray(t, dtype=float), (zc.shape[1],))
        rows = [p.rhs_at(float(t[k]), zc[:, k].tolist(), uc[:, k].tolist()) for k, p in enumerate(self.plants)]
        return list(np.array(rows, dtype=float).T)
