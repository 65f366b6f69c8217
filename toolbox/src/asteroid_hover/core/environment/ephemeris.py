"""The Sun's direction and distance in the asteroid frame: heliocentric orbit, pole, rotation.

The asteroid's centre moves on its heliocentric two-body orbit (ecliptic J2000 elements
a, e, i, Omega, omega and the mean anomaly M0 at t = 0; "circular" is e = 0 with no Kepler
solve), its spin axis w points to the ecliptic longitude and latitude (lambda_p, beta_p), and
it turns uniformly about w: the asteroid frame's axes are the columns of

    Q(t) = Rz(lambda_p + 90 deg) Rx(90 deg - beta_p) Rz(W0 + omega_T t)

(u at the ascending node of the equator on the ecliptic when W = 0).  The unit vector from
the asteroid to the Sun is s = -r_h / |r_h|, with r_h = Rz(Omega) Rx(i) Rz(omega) r_perifocal;
in the asteroid frame s_A = Q(t)^T s, and in the spacecraft's body frame
s_B = s_A,u alpha + s_A,v beta + s_A,w gamma (alpha, beta, gamma: eq 1).

The arithmetic is component-wise (floats, arrays of times, or symbols); the constant
rotations are worked out once.  Kepler's equation E - e sin E = M is solved by a fixed
number of Newton steps from E0 = M + e sin M (:data:`KEPLER_STEPS`: converged to round-off
for e <= 0.9, tests/test_environment.py).

Examples
--------
>>> from asteroid_hover.core.params import Sun
>>> eph = Ephemeris(Sun(), omega=1e-4)
>>> s, d = eph.direction(0.0)      # the default pole is the ecliptic's: the Sun along v at t = 0
>>> round(float(s[1]), 12), round(float(d) / AU, 12)
(1.0, 1.0)
"""

from __future__ import annotations

import math
from typing import Any, Sequence

import numpy as np

from ..ops import NUMERIC
from ..params import Sun

__all__ = ["Ephemeris", "AU", "GM_SUN", "KEPLER_STEPS", "rotation_z", "rotation_x", "orbit_data", "SUN_ELEMENTS",
           "body_direction"]

#: The astronomical unit [m] (IAU 2012).
AU = 1.495978707e11
#: The Sun's gravitational parameter [m^3/s^2] (IAU 2015 nominal GM_sun).
GM_SUN = 1.3271244e20
#: Newton steps on Kepler's equation.
KEPLER_STEPS = 8
#: Radians per degree (math.radians' factor).
_DEG = math.pi / 180.0


def rotation_z(angle: float) -> np.ndarray:
    """The rotation by ``angle`` [rad] about z (active: columns are the rotated axes)."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def rotation_x(angle: float) -> np.ndarray:
    """The rotation by ``angle`` [rad] about x."""
    c, s = math.cos(angle), math.sin(angle)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


class Ephemeris:
    """The Sun seen from the asteroid (module docstring).

    Parameters
    ----------
    sun : Sun
        The ``[sun]`` section.
    omega : float
        The asteroid's rotation rate omega_T [rad/s] (``asteroid.omega``).
    """

    def __init__(self, sun: Sun, omega: float) -> None:
        self.sun = sun
        elements = [getattr(sun, key) for key in SUN_ELEMENTS]
        data = orbit_data(elements, float(omega))
        self._M = [[float(x) for x in row] for row in data.pop("_M")]
        for key, value in data.items():   # floats: direction() is the integrators' hot path
            setattr(self, key, float(value))

    @property
    def period(self) -> float:
        """The Sun's period in the asteroid frame with the orbit frozen, 2 pi / omega_T [s]."""
        return 2.0 * math.pi / self.omega

    def anomaly(self, t: Any, ops: Any = NUMERIC) -> Any:
        """The eccentric anomaly E(t) [rad] (the mean anomaly on a circular orbit)."""
        M = self.M0 + self.mean_motion * t
        if self.e == 0.0:
            return M
        E = M + self.e * ops.sin(M)
        for _ in range(KEPLER_STEPS):
            E = E - (E - self.e * ops.sin(E) - M) / (1.0 - self.e * ops.cos(E))
        return E

    def direction(self, t: Any, ops: Any = NUMERIC) -> tuple[tuple[Any, Any, Any], Any]:
        """(s_A, d): the unit vector to the Sun in the asteroid frame and the distance [m] at time t [s]."""
        E = self.anomaly(t, ops)
        cE, sE = ops.cos(E), ops.sin(E)
        xp, yp = self.a * (cE - self.e), self._b * sE
        d = self.a * (1.0 - self.e * cE)
        M = self._M
        ex = [(M[k][0] * xp + M[k][1] * yp) / d for k in range(3)]   # P^T s, the pole frame at W = 0
        W = self.W0 + self.omega * t
        cW, sW = ops.cos(W), ops.sin(W)
        return (cW * ex[0] + sW * ex[1], cW * ex[1] - sW * ex[0], ex[2]), d

    def frozen(self, t0: float = 0.0) -> "Ephemeris":
        """This ephemeris with the asteroid's heliocentric motion stopped at t0 (the Sun fixed in
        inertial space): the forcing is then periodic with :attr:`period` (the forced loop's
        Floquet analysis, :mod:`asteroid_hover.analysis.forced`)."""
        out = Ephemeris(self.sun, self.omega)
        out.M0 = self.M0 + self.mean_motion * t0
        out.mean_motion = 0.0
        return out


#: The [sun] keys :func:`orbit_data` takes, in order.
SUN_ELEMENTS = ("semi_major_axis_au", "eccentricity", "inclination_deg", "node_deg", "periapsis_deg",
                "mean_anomaly_deg", "pole_longitude_deg", "pole_latitude_deg", "prime_meridian_deg")


def _rz(angle: Any, ops: Any) -> tuple:
    c, s = ops.cos(angle), ops.sin(angle)
    return ((c, -s, 0.0), (s, c, 0.0), (0.0, 0.0, 1.0))


def _rx(angle: Any, ops: Any) -> tuple:
    c, s = ops.cos(angle), ops.sin(angle)
    return ((1.0, 0.0, 0.0), (0.0, c, -s), (0.0, s, c))


def _mul(A: Sequence[Sequence[Any]], B: Sequence[Sequence[Any]]) -> tuple:
    return tuple(tuple(A[i][0] * B[0][j] + A[i][1] * B[1][j] + A[i][2] * B[2][j] for j in range(3))
                 for i in range(3))


def orbit_data(elements: Sequence[Any], omega: Any, ops: Any = NUMERIC) -> dict[str, Any]:
    """The :class:`Ephemeris`' numbers of the ``[sun]`` elements (:data:`SUN_ELEMENTS`, in order) and
    omega_T: a, b, e, the mean motion, M0, W0, omega_T and the constant rotation M (3 x 2).

    Component-wise (floats or symbols): the native plant FMU's ``ah_environment_setup`` is traced from it.
    """
    a_au, e, inc, node, peri, mean_anomaly, lon, lat, meridian = elements
    a = a_au * AU
    orbit = _mul(_mul(_rz(node * _DEG, ops), _rx(inc * _DEG, ops)), _rz(peri * _DEG, ops))
    pole = _mul(_rz(lon * _DEG + math.pi / 2, ops), _rx(math.pi / 2 - lat * _DEG, ops))
    # s_A = Rz(W)^T P^T (-orbit r_p / |r_p|): P^T orbit is constant, its first two columns suffice
    M = [[-(pole[0][k] * orbit[0][j] + pole[1][k] * orbit[1][j] + pole[2][k] * orbit[2][j]) for j in (0, 1)]
         for k in range(3)]
    return {"a": a, "_b": a * ops.sqrt(1.0 - e * e), "e": e, "mean_motion": ops.sqrt(GM_SUN / (a * a * a)),
            "M0": mean_anomaly * _DEG, "W0": meridian * _DEG, "omega": omega, "_M": M}


def body_direction(s_A: Any, a1: Any, a2: Any, a3: Any, b1: Any, b2: Any, b3: Any,
                   g1: Any, g2: Any, g3: Any) -> tuple[Any, Any, Any]:
    """s_B = s_u alpha + s_v beta + s_w gamma: an asteroid-frame vector in the body frame."""
    return (s_A[0] * a1 + s_A[1] * b1 + s_A[2] * g1, s_A[0] * a2 + s_A[1] * b2 + s_A[2] * g2,
            s_A[0] * a3 + s_A[1] * b3 + s_A[2] * g3)
