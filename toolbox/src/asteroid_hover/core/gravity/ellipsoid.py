"""The exact exterior field of a homogeneous triaxial ellipsoid (closed form, Carlson's integrals).

For semi-axes a, b, c along x, y, z (the asteroid's u, v, w) and a point outside the body,
lambda > 0 is the largest root of sum_i x_i^2 / (a_i^2 + lambda) = 1 (the confocal
ellipsoid through the point); with D_i = a_i^2 + lambda (MacMillan, The Theory of the
Potential, 1930, sec. 40; Carlson's forms: DLMF 19.16, 19.20),

    U = 3 mu / 4 [J_0 - sum_i x_i^2 J_i],   J_0 = 2 R_F(D_1, D_2, D_3),
    J_i = 2/3 R_D(D_j, D_k, D_i)  ({i, j, k} = {1, 2, 3}),

    grad U_i = -3 mu / 2 x_i J_i,
    grad grad U_ij = -3 mu / 2 [delta_ij J_i - 2 n_i n_j / (S Delta)],

with n_i = x_i / D_i, S = sum n_i^2 and Delta = sqrt(D_1 D_2 D_3) (the integrand at
lambda vanishes, so lambda's own derivative drops out of grad U).  The third derivatives
follow from d lambda / dx_k = 2 n_k / S and d J_i / d lambda = -1 / (D_i Delta): they are
algebraic in x and lambda (:func:`_third`), exact to round-off.  Inside the body lambda = 0
and the same formulas give the interior field (quadratic in x).

lambda (the cubic's largest root: closed form, then a Newton polish) is plain arithmetic with
a few switches, Carlson's R_F and R_D are the two numeric kernels (scipy's ``elliprf``,
``elliprd`` here, their C twins in the compiled engine): :func:`ellipsoid_derivatives` runs on
floats, arrays and symbols, through ``ops`` (:mod:`asteroid_hover.core.ops`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from ..ops import NUMERIC
from ..params import ParameterError
from .field import COMPONENTS, GravityField

__all__ = ["Ellipsoid", "confocal_lambda", "ellipsoid_derivatives", "ellipsoid_coefficients", "semi_axes_for_harmonics"]


def confocal_lambda(a2: tuple[Any, Any, Any], x: Any, y: Any, z: Any, ops: Any = NUMERIC) -> Any:
    """lambda >= 0: the largest root of sum x_i^2 / (a_i^2 + lambda) = 1 (0 inside the ellipsoid).

    The cubic prod D_i - sum x_i^2 prod_{j != i} D_j = 0 in lambda, solved by its trigonometric
    form (to the cancellation of its terms) and polished by two Newton steps on
    f(lambda) = sum x_i^2 / D_i - 1 (convex and decreasing: lambda to round-off).
    Plain arithmetic and ``ops`` (floats, arrays, or symbols for the generated C).
    """
    A, B, C = a2
    q = [x * x, y * y, z * z]
    # lambda^3 + c2 lambda^2 + c1 lambda + c0 = 0
    c2 = A + B + C - q[0] - q[1] - q[2]
    c1 = A * B + B * C + C * A - q[0] * (B + C) - q[1] * (A + C) - q[2] * (A + B)
    c0 = A * B * C - q[0] * B * C - q[1] * A * C - q[2] * A * B
    # Depressed cubic t^3 + P t + Q, lambda = t - c2 / 3; three real roots (the function is a sum of
    # poles with positive residues), so the trigonometric form applies; the largest is k = 0.
    P = c1 - c2 * c2 / 3.0
    Q = 2.0 * c2 * c2 * c2 / 27.0 - c2 * c1 / 3.0 + c0
    Pn = ops.minimum(P, 0.0)
    m = 2.0 * ops.sqrt(-Pn / 3.0)
    arg = ops.where(m > 0.0, 3.0 * Q / ops.where(m > 0.0, Pn * m, 1.0), 0.0)
    lam = m * ops.cos(ops.arccos(ops.minimum(ops.maximum(arg, -1.0), 1.0)) / 3.0) - c2 / 3.0
    lam = ops.maximum(lam, 0.0)
    for _ in range(2):
        D = [A + lam, B + lam, C + lam]
        f = q[0] / D[0] + q[1] / D[1] + q[2] / D[2] - 1.0
        df = -(q[0] / (D[0] * D[0]) + q[1] / (D[1] * D[1]) + q[2] / (D[2] * D[2]))
        # f is convex and decreasing: a step from above the root lands below it, the next converges from
        # there; inside the body (f(0) < 0) the step goes below 0 and lambda stays 0.  df < 0 but at the centre.
        lam = ops.maximum(lam - f / ops.where(df < 0.0, df, -1.0), 0.0)
    return lam


def ellipsoid_derivatives(mu: Any, a2: tuple[Any, Any, Any], x: Any, y: Any, z: Any, ops: Any = NUMERIC) \
        -> tuple[Any, ...]:
    """U, grad U, grad grad U, grad^3 U (the 20 components of :data:`~.field.COMPONENTS`) of the
    homogeneous ellipsoid of G M ``mu`` and squared semi-axes ``a2`` at (x, y, z) (module docstring).

    Plain arithmetic and ``ops`` (lambda's switches, Carlson's R_F and R_D): floats, arrays, or
    symbols (the generated C calls ``ah_carlson_rf``, ``ah_carlson_rd``).
    """
    lam = confocal_lambda(a2, x, y, z, ops)
    p = (x, y, z)
    D = [a2[0] + lam, a2[1] + lam, a2[2] + lam]
    J0 = 2.0 * ops.elliprf(D[0], D[1], D[2])
    J = [2.0 / 3.0 * ops.elliprd(D[1], D[2], D[0]), 2.0 / 3.0 * ops.elliprd(D[0], D[2], D[1]),
         2.0 / 3.0 * ops.elliprd(D[0], D[1], D[2])]
    exterior = ops.where(lam > 0.0, 1.0, 0.0)
    n = [p[i] / D[i] for i in range(3)]
    S = n[0] * n[0] + n[1] * n[1] + n[2] * n[2]
    S = ops.where(lam > 0.0, S, S + 1.0)   # inside (lambda = 0) the n-terms are switched off: avoid 0/0
    Delta = (D[0] * D[1] * D[2]) ** 0.5
    U = 0.75 * mu * (J0 - p[0] * p[0] * J[0] - p[1] * p[1] * J[1] - p[2] * p[2] * J[2])
    g = [-1.5 * mu * p[i] * J[i] for i in range(3)]
    H = [-1.5 * mu * ((J[i] if i == j else 0.0) - 2.0 * n[i] * n[j] / (S * Delta) * exterior)
         for i, j in COMPONENTS[2]]
    return (U, *g, *H, *_third(mu, D, n, S, Delta, exterior))


def _third(mu: float, D: list, n: list, S: Any, Delta: Any, exterior: Any) -> list:
    """The ten third derivatives of U (COMPONENTS[3]) from the algebraic quantities at lambda."""
    lam_x = [2.0 * ni / S * exterior for ni in n]        # d lambda / dx_k (0 inside)
    h = 0.5 * (1.0 / D[0] + 1.0 / D[1] + 1.0 / D[2])     # d ln Delta / d lambda
    S3 = n[0] * n[0] / D[0] + n[1] * n[1] / D[1] + n[2] * n[2] / D[2]
    q = 1.0 / (S * Delta)
    dn = [[(1.0 / D[i] if i == k else 0.0) - n[i] / D[i] * lam_x[k] for k in range(3)] for i in range(3)]
    dS = [2.0 * n[k] / D[k] - 2.0 * lam_x[k] * S3 for k in range(3)]
    out = []
    for i, j, k in COMPONENTS[3]:
        dq = -q * (dS[k] / S + h * lam_x[k])
        d_nnq = q * (dn[i][k] * n[j] + n[i] * dn[j][k]) + n[i] * n[j] * dq
        t = (-2.0 * n[k] / (D[i] * Delta * S) if i == j else 0.0) - 2.0 * d_nnq
        out.append(-1.5 * mu * t * exterior)
    return out


class Ellipsoid(GravityField):
    """A homogeneous triaxial ellipsoid of mass mu / G and semi-axes a, b, c [m] along u, v, w.

    Examples
    --------
    >>> f = Ellipsoid(94.0, (1040.0, 285.0, 575.0))
    >>> u = f.derivatives(1e6, 0.0, 0.0)[0]
    >>> round(float(u) / (94.0 / 1e6), 6)       # a point mass far away
    1.0
    """

    kind = "ellipsoid"

    def __init__(self, mu: float, semi_axes: tuple[float, float, float]) -> None:
        a = tuple(float(s) for s in semi_axes)
        if len(a) != 3 or not all(s > 0.0 and np.isfinite(s) for s in a):
            raise ParameterError(f"gravity.semi_axes: must be three numbers > 0 [m], got {semi_axes!r}")
        self.mu, self.semi_axes = float(mu), a
        self._a2 = tuple(s * s for s in a)
        self.body_radius = max(a)

    def derivatives(self, x: Any, y: Any, z: Any) -> tuple[Any, ...]:
        comps = ellipsoid_derivatives(self.mu, self._a2, *(np.asarray(c, dtype=float) for c in (x, y, z)))
        return tuple(float(c) for c in comps) if np.ndim(comps[0]) == 0 else comps

    def inside(self, x: Any, y: Any, z: Any) -> Any:
        a2 = self._a2
        return x * x / a2[0] + y * y / a2[1] + z * z / a2[2] < 1.0

    def describe(self) -> dict[str, Any]:
        return {**super().describe(), "semi_axes": list(self.semi_axes)}


# ----------------------------------------------------------------- its harmonics
def _double_factorial(k: int) -> float:
    out = 1.0
    while k > 1:
        out *= k
        k -= 2
    return out


def ellipsoid_coefficients(semi_axes: tuple[float, float, float], radius: float, degree: int) \
        -> tuple[np.ndarray, np.ndarray]:
    """Unnormalised C_nm, S_nm of the homogeneous ellipsoid to ``degree``, reference radius ``radius``.

    An independent path from the closed form: C_nm - i S_nm = (2 - delta_m0) (n - m)! / (n + m)!
    <r^n P_nm(sin phi) exp(-i m lambda)> / R^n, the volume mean of the regular solid harmonics
    (polynomials in x, y, z from their own recursion: Phi_mm = (2m - 1)!! (x + i y)^m,
    (n - m + 1) Phi_{n+1,m} = (2n + 1) z Phi_nm - (n + m) r^2 Phi_{n-1,m}) with the monomial means
    <x^i y^j z^k> = 3 a^i b^j c^k (i-1)!! (j-1)!! (k-1)!! / (i + j + k + 3)!! (even i, j, k; else 0).
    Only even n, m are non-zero; S_nm = 0.
    """
    a, b, c = (float(s) for s in semi_axes)
    L = degree
    size = L + 1
    moments = np.zeros((size, size, size))
    for i in range(0, size, 2):
        for j in range(0, size - i, 2):
            for k in range(0, size - i - j, 2):
                moments[i, j, k] = (3.0 * a ** i * b ** j * c ** k * _double_factorial(i - 1)
                                    * _double_factorial(j - 1) * _double_factorial(k - 1)
                                    / _double_factorial(i + j + k + 3))

    def mul_z(p: np.ndarray) -> np.ndarray:
        out = np.zeros_like(p)
        out[:, :, 1:] = p[:, :, :-1]
        return out

    def mul_r2(p: np.ndarray) -> np.ndarray:
        out = np.zeros_like(p)
        out[2:, :, :] += p[:-2, :, :]
        out[:, 2:, :] += p[:, :-2, :]
        out[:, :, 2:] += p[:, :, :-2]
        return out

    def mul_xiy(p: np.ndarray) -> np.ndarray:
        out = np.zeros_like(p)
        out[1:, :, :] += p[:-1, :, :]
        out[:, 1:, :] += 1j * p[:, :-1, :]
        return out

    C, S = np.zeros((size, size)), np.zeros((size, size))
    sectorial = np.zeros((size, size, size), dtype=complex)
    sectorial[0, 0, 0] = 1.0
    for m in range(L + 1):
        if m > 0:
            sectorial = (2 * m - 1) * mul_xiy(sectorial)
        prev, cur = None, sectorial
        for n in range(m, L + 1):
            mean = np.sum(np.conj(cur) * moments)   # <conj Phi_nm> = <r^n P_nm e^{-i m lambda}>
            factor = (2.0 - (m == 0)) * _ratio(n, m) / radius ** n
            C[n, m], S[n, m] = (factor * mean.real, -factor * mean.imag)
            nxt = ((2 * n + 1) * mul_z(cur) - ((n + m) * mul_r2(prev) if prev is not None else 0.0)) / (n - m + 1)
            prev, cur = cur, nxt
    return C, S


def _ratio(n: int, m: int) -> float:
    """(n - m)! / (n + m)!"""
    out = 1.0
    for k in range(n - m + 1, n + m + 1):
        out /= k
    return out


def semi_axes_for_harmonics(mu: float, radius: float, c20: float, c22: float, density: float,
                            G: float = 6.67430e-11) -> tuple[float, float, float]:
    """The homogeneous ellipsoid of mass mu / G and ``density`` whose C20, C22 (reference ``radius``) are given.

    C20 = (2 c^2 - a^2 - b^2) / (10 R^2), C22 = (a^2 - b^2) / (20 R^2) and a b c = 3 M / (4 pi rho):
    b^2 = a^2 - 20 R^2 C22, c^2 = a^2 - 10 R^2 C22 + 5 R^2 C20, and a from the volume (bisection:
    the volume grows with a).
    """
    vol = mu / G / density
    target = 3.0 * vol / (4.0 * np.pi)
    db, dc = 20.0 * radius**2 * c22, 10.0 * radius**2 * c22 - 5.0 * radius**2 * c20
    lo = np.sqrt(max(db, dc, 0.0)) * (1.0 + 1e-15) + 1e-300
    if lo * np.sqrt(max(lo**2 - db, 0.0)) * np.sqrt(max(lo**2 - dc, 0.0)) > target:
        raise ParameterError("asteroid.c20, c22: no homogeneous ellipsoid of that density has these harmonics")
    hi = max(2.0 * lo, 1.0)
    while hi * np.sqrt(hi**2 - db) * np.sqrt(hi**2 - dc) < target:
        hi *= 2.0
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if mid * np.sqrt(mid**2 - db) * np.sqrt(mid**2 - dc) < target:
            lo = mid
        else:
            hi = mid
    a = 0.5 * (lo + hi)
    return float(a), float(np.sqrt(a**2 - db)), float(np.sqrt(a**2 - dc))
