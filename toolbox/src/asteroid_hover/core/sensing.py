"""What the controller reads: sensors of a dispersed spacecraft and seeded measurement noise.

The controller takes a state z and reads from it the gyros' angular velocity I^-1 Pi and
the velocity P/m with its *nominal* I and m, and the relative attitude and position as
they are.  The sensors of a dispersed spacecraft measure its true Omega = I_true^-1 Pi and
P/m_true, so the state handed over carries

    Pi_seen = (I_nominal / I_true) Pi + I_nominal n_w,     P_seen = (m_nominal / m_true) P + m_nominal n_v,
    R_seen = R + n_R,     b_seen = b + n_theta x b  (b = alpha, beta, gamma),

with the noise n = [n_R, n_v, n_theta, n_w] (12 components, 1-sigma ``sigma`` per axis)
drawn for each controller sample k and held over (t_k, t_k+1].  The draws are
counter-based (:func:`counter_normals`: splitmix64 hashes of the key, the sample and the
component, then Box-Muller), so any case and any sample are reproducible in any order,
and the compiled engine (``codegen/c/ah_loop.c``) draws the same numbers bit for bit.

:func:`sensed_components` and :func:`scaled_noise` are component-wise (floats, the columns
of a batch, or symbols: the generated C's ``ah_sensed_state``); :class:`Sensors` is the
vectorised sensor of an ensemble (:data:`asteroid_hover.sim.ensemble.Sensor`).
"""

from __future__ import annotations

import math
from typing import Any, Callable, Sequence

import numpy as np

from .dynamics import Model, _components, _cross

__all__ = ["N_NOISE", "SENSOR_DATA", "MIX_SHIFTS", "MIX_MULTIPLIERS", "COUNTER_STEP", "COMPONENT_STEP",
           "counter_normals", "scaled_noise", "sensed_components", "sensor_data", "Sensors"]

#: Noise components, in order: n_R (3) [m], n_v (3) [m/s], n_theta (3) [rad], n_w (3) [rad/s].
N_NOISE = 12
#: The per-case sensor data of :func:`sensed_components` (the generated C's array ``s``): name, size.
SENSOR_DATA = (("inertia_ratio", 3), ("mass_ratio", 1), ("inertia", 3), ("mass", 1))
#: splitmix64's finaliser: x ^= x >> s1; x *= m1; x ^= x >> s2; x *= m2; x ^= x >> s3.
MIX_SHIFTS = (30, 27, 31)
MIX_MULTIPLIERS = (0xBF58476D1CE4E5B9, 0x94D049BB133111EB)
#: The hash of (key, k) is mix(key ^ (k * COUNTER_STEP)); component j hashes base + j * COMPONENT_STEP.
COUNTER_STEP = 0x9E3779B97F4A7C15
COMPONENT_STEP = 0xD1B54A32D192ED03
_TWO_PI = 2.0 * math.pi


def _mix(x: np.ndarray) -> np.ndarray:
    """splitmix64's finaliser (wrapping uint64 arithmetic)."""
    (s1, s2, s3), (m1, m2) = MIX_SHIFTS, MIX_MULTIPLIERS
    x = x ^ (x >> np.uint64(s1))
    x = x * np.uint64(m1)
    x = x ^ (x >> np.uint64(s2))
    x = x * np.uint64(m2)
    return x ^ (x >> np.uint64(s3))


def _libm(f: Callable[[float], float], x: np.ndarray) -> np.ndarray:
    """``f`` (a :mod:`math` function: the C library's) elementwise.  numpy's own SIMD log and cos
    may differ from the C library's in the last bit; the compiled engine calls the C library."""
    return np.fromiter(map(f, x.ravel().tolist()), dtype=float, count=x.size).reshape(x.shape)


def counter_normals(keys: np.ndarray, k: np.ndarray, n: int) -> np.ndarray:
    """Standard normals (len(keys), n), a pure function of (key, k, component): counter-based
    (splitmix64 hashes of the counter, Box-Muller), so no stream has to be stored or replayed."""
    with np.errstate(over="ignore"):
        base = _mix(np.asarray(keys, dtype=np.uint64)[:, None]
                    ^ (np.asarray(k, dtype=np.uint64)[:, None] * np.uint64(COUNTER_STEP)))
        j = np.arange(2 * n, dtype=np.uint64)[None, :] * np.uint64(COMPONENT_STEP)
        h = _mix(base + j)
    u = ((h >> np.uint64(11)).astype(np.float64) + 0.5) * 2.0 ** -53
    u1, u2 = u[:, :n], u[:, n:]
    return np.sqrt(-2.0 * _libm(math.log, u1)) * _libm(math.cos, _TWO_PI * u2)


def scaled_noise(normals: Sequence[Any], sigma: Sequence[Any]) -> tuple:
    """The noise n = normals * sigma on its :data:`N_NOISE` components."""
    return tuple(normals[i] * sigma[i] for i in range(N_NOISE))


def sensed_components(c: Sequence[Any], inertia_ratio: Sequence[Any], mass_ratio: Any, inertia: Sequence[Any],
                      mass: Any, noise: Sequence[Any] | None = None) -> tuple:
    """The state the controller reads (module docstring) on the 18 components of z.

    ``inertia_ratio`` = I_nominal / I_true (3), ``mass_ratio`` = m_nominal / m_true,
    ``inertia``, ``mass``: the nominal I (3) and m; ``noise``: the :data:`N_NOISE` components
    of n (None: exact readings of the dispersed spacecraft).
    """
    pi = [c[i] * inertia_ratio[i] for i in range(3)]
    p = [c[15 + i] * mass_ratio for i in range(3)]
    if noise is None:
        return (*pi, *c[3:15], *p)
    triad = []
    for k in range(3):  # b turned by the small rotation vector n_theta (first order: |n_theta| ~ 1e-3 rad)
        b = c[3 + 3 * k:6 + 3 * k]
        cr = _cross(*noise[6:9], *b)
        triad += [b[i] + cr[i] for i in range(3)]
    return (*(pi[i] + inertia[i] * noise[9 + i] for i in range(3)), *triad,
            *(c[12 + i] + noise[i] for i in range(3)), *(p[i] + mass * noise[3 + i] for i in range(3)))


def sensor_data(nominal: Model, plants: Sequence[Model]) -> np.ndarray:
    """The :data:`SENSOR_DATA` of each case (len(plants), 8): the ratios and the nominal I, m."""
    ratio = nominal.inertia / np.array([p.inertia for p in plants], dtype=float).reshape(-1, 3)
    mass_ratio = nominal.m / np.array([p.m for p in plants], dtype=float)
    n = ratio.shape[0]
    return np.c_[ratio, mass_ratio, np.tile(nominal.inertia, (n, 1)), np.full(n, nominal.m)]


class Sensors:
    """What the controller reads of the dispersed plants: an :data:`~asteroid_hover.sim.ensemble.Sensor`.

    Parameters
    ----------
    nominal : Model
        The controller's model.
    plants : sequence of Model
        The dispersed plants, one per case.
    keys : ndarray of uint64
        One noise key per case.
    sigma : ndarray (12,) or None
        1-sigma of the noise components (:data:`N_NOISE`); None or all zero: no noise.
    sample_times : ndarray or None
        The controller's sample times (the ensemble's landing grid) when there is noise.
    """

    def __init__(self, nominal: Model, plants: Sequence[Model], keys: np.ndarray, sigma: np.ndarray | None,
                 sample_times: np.ndarray | None) -> None:
        #: The per-case :data:`SENSOR_DATA` (N, 8).
        self.data = sensor_data(nominal, plants)
        self.inertia_ratio, self.mass_ratio = self.data[:, 0:3], self.data[:, 3]
        self.nominal = nominal
        self.keys = np.asarray(keys, dtype=np.uint64)
        self.sigma = None if sigma is None or not np.any(sigma) else np.asarray(sigma, dtype=float)
        self.sample_times = sample_times

    def __call__(self, t: np.ndarray, idx: np.ndarray, z: np.ndarray) -> np.ndarray:
        z = np.asarray(z, dtype=float)
        noise = None
        if self.sigma is not None:
            # sample k holds over (t_k, t_k+1]: t_k itself still reads sample k - 1
            k = np.maximum(np.searchsorted(self.sample_times, np.broadcast_to(t, idx.shape), side="left") - 1, 0)
            noise = self._noise(idx, k)
        if z.shape[0] == 1:  # one case (a fallback's scalar path): plain floats, the same arithmetic
            i = int(idx[0])
            seen = sensed_components(z[0].tolist(), self.inertia_ratio[i].tolist(), float(self.mass_ratio[i]),
                                     self.nominal.inertia.tolist(), float(self.nominal.m),
                                     None if noise is None else noise[0].tolist())
            return np.array(seen)[None, :]
        seen = sensed_components(_components(z), self.inertia_ratio[idx].T, self.mass_ratio[idx],
                                 self.nominal.inertia, self.nominal.m, None if noise is None else list(noise.T))
        return np.stack(seen, axis=-1)

    def _noise(self, idx: np.ndarray, k: np.ndarray) -> np.ndarray:
        """The noise of cases idx at samples k, drawn once per (case, sample) (the stages of a
        step all read the same sample; the last sample of each case is kept).  A case may come
        several times with different samples (the recorder's batched landings)."""
        if not hasattr(self, "_k"):
            self._k = np.full(self.keys.size, -1, dtype=np.int64)
            self._n = np.zeros((self.keys.size, N_NOISE))
        out = self._n[idx]
        new = self._k[idx] != k
        if np.any(new):
            rows = idx[new]
            normals = counter_normals(self.keys[rows], k[new], N_NOISE)
            out[new] = np.stack(scaled_noise(normals.T, self.sigma), axis=-1)
            self._n[rows], self._k[rows] = out[new], k[new]
        return out
