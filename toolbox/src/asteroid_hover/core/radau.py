"""Radau IIA of order 5 in Python: the twin of the compiled engine's ``codegen/c/ah_radau.c``.

The same algorithm (``radau5.f``, Hairer & Wanner, *Solving ODEs II*, IV.8; constants from
:mod:`.radau_tableau`), the same state between calls and the same arithmetic, each sum in the
order of the C (plain floats, no numpy reductions), so that the two agree to the last bit where the
C library's ``pow`` and ``sqrt`` are Python's: the tests hold the C to it.  It is for checking the C,
not for speed (the engine's runs use the C).  ``ah_radau.h`` documents the method: simplified
Newton iterations on the transformed collocation system (one real and one complex LU of
``mu / h I - J`` and ``(alpha - i beta) / h I - J``), the contraction-rate test, the embedded error
estimate filtered by ``(mu / h I - J)^-1``, Gustafsson's predictive step control, the Jacobian kept
while Newton converges fast, the collocation polynomial as dense output and Newton's start.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, field
from typing import Callable, Sequence

from . import radau_tableau as R

__all__ = ["OK", "COLLAPSE", "BUDGET", "NONFINITE", "Counters", "Radau"]

#: The statuses of ``ah_ode.h``.
OK, COLLAPSE, BUDGET, NONFINITE = 0, 1, 2, 3
_EPS = sys.float_info.epsilon
_MAX_NONFINITE = 10
_RENEW, _CURRENT, _OLD = 0, 1, 2
_NODES, _T, _TI, _E, _P = (R.NODES.tolist(), R.T.ravel().tolist(), R.TI.ravel().tolist(), R.E.tolist(),
                           R.P.ravel().tolist())
Fun = Callable[[float, list], Sequence[float]]


@dataclass
class Counters:
    """What an integration cost (``AhOdeCounters``)."""
    nfev: float = 0.0
    njev: float = 0.0
    naccept: float = 0.0
    nreject: float = 0.0
    ndecomp: float = 0.0


def _finite(x: Sequence[float]) -> bool:
    return all(math.isfinite(v) for v in x)


def _rms(x: Sequence[float], scale: Sequence[float]) -> float:
    acc = 0.0
    for v, s in zip(x, scale):
        v = v / s
        acc += v * v
    return math.sqrt(acc / len(x))


def _fed(J: list, n: int) -> int:
    """``ah_fed``: n less the trailing all-zero columns of J."""
    m = n
    while m > 1:
        if any(J[i * n + m - 1] != 0.0 for i in range(n)):
            return m
        m -= 1
    return m


def _lu_factor(a: list, m: int, n: int, piv: list) -> bool:
    """``ah_lu_factor``: in-place LU with partial pivoting of the leading m x m block; False: singular."""
    for c in range(m):
        p, best = c, abs(a[c * n + c])
        for r in range(c + 1, m):
            if abs(a[r * n + c]) > best:
                best, p = abs(a[r * n + c]), r
        if not (best > 0.0) or not math.isfinite(best):
            return False
        piv[c] = p
        if p != c:
            for j in range(m):
                a[c * n + j], a[p * n + j] = a[p * n + j], a[c * n + j]
        inv = 1.0 / a[c * n + c]
        for r in range(c + 1, m):
            f = a[r * n + c] * inv
            a[r * n + c] = f
            if f != 0.0:
                for j in range(c + 1, m):
                    a[r * n + j] -= f * a[c * n + j]
    return True


def _lu_solve(a: list, m: int, n: int, piv: list, b: list) -> None:
    for c in range(m):
        if piv[c] != c:
            b[c], b[piv[c]] = b[piv[c]], b[c]
    for i in range(1, m):
        acc = b[i]
        for j in range(i):
            acc -= a[i * n + j] * b[j]
        b[i] = acc
    for i in range(m - 1, -1, -1):
        acc = b[i]
        for j in range(m - 1, i, -1):
            acc -= a[i * n + j] * b[j]
        b[i] = acc / a[i * n + i]


def _lu_factor_complex(ar: list, ai: list, m: int, n: int, piv: list) -> bool:
    for c in range(m):
        p, best = c, abs(ar[c * n + c]) + abs(ai[c * n + c])
        for r in range(c + 1, m):
            v = abs(ar[r * n + c]) + abs(ai[r * n + c])
            if v > best:
                best, p = v, r
        if not (best > 0.0) or not math.isfinite(best):
            return False
        piv[c] = p
        if p != c:
            for j in range(m):
                ar[c * n + j], ar[p * n + j] = ar[p * n + j], ar[c * n + j]
                ai[c * n + j], ai[p * n + j] = ai[p * n + j], ai[c * n + j]
        dr, di = ar[c * n + c], ai[c * n + c]
        d2 = dr * dr + di * di
        ir, ii = dr / d2, -di / d2
        for r in range(c + 1, m):
            xr, xi = ar[r * n + c], ai[r * n + c]
            fr, fi = xr * ir - xi * ii, xr * ii + xi * ir
            ar[r * n + c], ai[r * n + c] = fr, fi
            if fr != 0.0 or fi != 0.0:
                for j in range(c + 1, m):
                    cr, ci = ar[c * n + j], ai[c * n + j]
                    ar[r * n + j] -= fr * cr - fi * ci
                    ai[r * n + j] -= fr * ci + fi * cr
    return True


def _divide(br: float, bi: float, dr: float, di: float) -> tuple[float, float]:
    d2 = dr * dr + di * di
    return (br * dr + bi * di) / d2, (bi * dr - br * di) / d2


def _lu_solve_complex(ar: list, ai: list, m: int, n: int, piv: list, br: list, bi: list) -> None:
    for c in range(m):
        if piv[c] != c:
            p = piv[c]
            br[c], br[p] = br[p], br[c]
            bi[c], bi[p] = bi[p], bi[c]
    for i in range(1, m):
        sr, si = br[i], bi[i]
        for j in range(i):
            lr, li = ar[i * n + j], ai[i * n + j]
            sr -= lr * br[j] - li * bi[j]
            si -= lr * bi[j] + li * br[j]
        br[i], bi[i] = sr, si
    for i in range(m - 1, -1, -1):
        sr, si = br[i], bi[i]
        for j in range(m - 1, i, -1):
            ur, ui = ar[i * n + j], ai[i * n + j]
            sr -= ur * br[j] - ui * bi[j]
            si -= ur * bi[j] + ui * br[j]
        br[i], bi[i] = _divide(sr, si, ar[i * n + i], ai[i * n + i])


@dataclass
class Radau:
    """``AhRadau`` and its functions: Radau IIA on y' = fun(t, y) with the Jacobian jac(t, y) (n x n,
    nested or row-major; None: forward differences).

    Parameters
    ----------
    n, rtol, atol, max_step, min_step
        As ``ah_radau_init`` (atol: n values); a setting out of range raises ValueError with
        its rule.
    """

    n: int
    rtol: float
    atol: Sequence[float]
    max_step: float = math.inf
    min_step: float = 0.0
    h: float = math.nan
    h_prev: float = math.nan
    err_prev: float = math.nan
    jac_state: int = _RENEW
    m: int = 0
    lu_h: float = math.nan
    t_old: float = 0.0
    h_old: float = 0.0
    t_q: float = math.nan
    have_q: bool = False
    count: Counters = field(default_factory=Counters)

    def __post_init__(self) -> None:
        n = self.n
        if not 1 <= n <= 32:
            raise ValueError(f"n: must be 1 .. 32, got {n}")
        if not (0.0 < self.rtol < 1.0):
            raise ValueError(f"rtol: must be > 0 and < 1, got {self.rtol:g}")
        if not self.max_step > 0.0:
            raise ValueError(f"max_step: must be > 0, got {self.max_step:g}")
        if not (self.min_step >= 0.0 and math.isfinite(self.min_step)):
            raise ValueError(f"min_step: must be finite and >= 0, got {self.min_step:g}")
        self.atol = [float(a) for a in self.atol]
        for i, a in enumerate(self.atol):
            if not (a > 0.0 and math.isfinite(a)):
                raise ValueError(f"atol[{i}]: must be finite and > 0, got {a:g}")
        self.newton_tol = max(10.0 * _EPS / self.rtol, min(0.03, math.sqrt(self.rtol)))
        self.J = [0.0] * (n * n)
        self.lu_re, self.lu_cr, self.lu_ci = [0.0] * (n * n), [0.0] * (n * n), [0.0] * (n * n)
        self.piv_re, self.piv_c = [0] * n, [0] * n
        self.y_old = [0.0] * n
        self.q = [[0.0] * n for _ in range(3)]

    # ---------------------------------------------------------------- the pieces of ah_radau.c
    def _fun(self, fun: Fun, t: float, y: list) -> list:
        self.count.nfev += 1
        return [float(v) for v in fun(t, list(y))]

    def _jacobian(self, fun: Fun, jac: Fun | None, t: float, y: list, f0: list) -> None:
        """``ah_jacobian``, then the fed states and no LUs."""
        n = self.n
        if jac is not None:
            J = jac(t, list(y))
            self.J = [float(v) for row in J for v in (row if hasattr(row, "__len__") else [row])]
            self.count.njev += 1
        else:
            yp = list(y)
            for j in range(n):
                yp[j] = y[j] + math.sqrt(_EPS) * max(abs(y[j]), self.atol[j] / self.rtol)
                d = yp[j] - y[j]
                fp = [float(v) for v in fun(t, list(yp))]
                for i in range(n):
                    self.J[i * n + j] = (fp[i] - f0[i]) / d
                yp[j] = y[j]
            self.count.nfev += n
        self.jac_state = _CURRENT
        self.m = _fed(self.J, n)
        self.lu_h = math.nan

    def _initial_step(self, fun: Fun, t: float, y: list, f0: list, t1: float) -> float:
        """``ah_initial_step`` for the order of the error estimate."""
        scale = [a + abs(v) * self.rtol for a, v in zip(self.atol, y)]
        d0, d1 = _rms(y, scale), _rms(f0, scale)
        h0 = min(1e-6 if (d0 < 1e-5 or d1 < 1e-5) else 0.01 * d0 / d1, t1 - t)
        f1 = self._fun(fun, t + h0, [v + h0 * f for v, f in zip(y, f0)])
        dm = max(d1, _rms([a - b for a, b in zip(f1, f0)], scale) / h0)
        h1 = max(1e-6, h0 * 1e-3) if dm <= 1e-15 else math.pow(0.01 / dm, 1.0 / (R.ERROR_ORDER + 1))
        return min(min(100.0 * h0, h1), self.max_step)

    def _factor(self, h: float) -> bool:
        n, mr, cr, ci = self.n, R.MU_REAL / h, R.ALPHA / h, -R.BETA / h
        self.lu_re = [-v for v in self.J]
        self.lu_cr = [-v for v in self.J]
        self.lu_ci = [0.0] * (n * n)
        for i in range(n):
            self.lu_re[i * n + i] += mr
            self.lu_cr[i * n + i] += cr
            self.lu_ci[i * n + i] = ci
        self.count.ndecomp += 2
        self.lu_h = math.nan
        if not _lu_factor(self.lu_re, self.m, n, self.piv_re):
            return False
        if not _lu_factor_complex(self.lu_cr, self.lu_ci, self.m, n, self.piv_c):
            return False
        self.lu_h = h
        return True

    def _solve_real(self, b: list) -> None:
        n, m, mr = self.n, self.m, R.MU_REAL / self.lu_h
        _lu_solve(self.lu_re, m, n, self.piv_re, b)
        for i in range(m, n):
            acc = b[i]
            for j in range(m):
                acc -= self.lu_re[i * n + j] * b[j]
            b[i] = acc / mr

    def _solve_complex(self, br: list, bi: list) -> None:
        n, m = self.n, self.m
        _lu_solve_complex(self.lu_cr, self.lu_ci, m, n, self.piv_c, br, bi)
        for i in range(m, n):
            sr, si = br[i], bi[i]
            for j in range(m):
                sr -= self.lu_cr[i * n + j] * br[j]
                si -= self.lu_cr[i * n + j] * bi[j]
            br[i], bi[i] = _divide(sr, si, R.ALPHA / self.lu_h, -R.BETA / self.lu_h)

    def _predict(self, t: float, y: list, h: float) -> list:
        have = self.have_q and t == self.t_q
        Z = []
        for i in range(3):
            if not have:
                Z.append([0.0] * self.n)
                continue
            x = (t + _NODES[i] * h - self.t_old) / self.h_old
            x2 = x * x
            x3 = x2 * x
            q0, q1, q2 = self.q
            Z.append([(yo + (a * x + b * x2 + c * x3)) - v for yo, a, b, c, v in zip(self.y_old, q0, q1, q2, y)])
        return Z

    def _newton(self, fun: Fun, t: float, y: list, h: float, scale: list, Z: list) -> tuple[int, int, float]:
        """1 converged, 0 not, -1 non-finite; the iterations; the last rate (NaN: none).  Z in place."""
        n, ti, T = self.n, _TI, _T
        mr, ar, br = R.MU_REAL / h, R.ALPHA / h, R.BETA / h
        W = [[ti[i * 3] * Z[0][c] + ti[i * 3 + 1] * Z[1][c] + ti[i * 3 + 2] * Z[2][c] for c in range(n)]
             for i in range(3)]
        rate, norm_old, k = math.nan, math.nan, 0
        for k in range(R.NEWTON_MAXITER):
            F = []
            for i in range(3):
                F.append(self._fun(fun, t + _NODES[i] * h, [a + b for a, b in zip(y, Z[i])]))
                if not _finite(F[i]):
                    return -1, k + 1, rate
            d0 = [ti[0] * F[0][c] + ti[1] * F[1][c] + ti[2] * F[2][c] - mr * W[0][c] for c in range(n)]
            d1 = [ti[3] * F[0][c] + ti[4] * F[1][c] + ti[5] * F[2][c] - (ar * W[1][c] + br * W[2][c])
                  for c in range(n)]
            d2 = [ti[6] * F[0][c] + ti[7] * F[1][c] + ti[8] * F[2][c] - (ar * W[2][c] - br * W[1][c])
                  for c in range(n)]
            self._solve_real(d0)
            self._solve_complex(d1, d2)
            acc = 0.0
            for c in range(n):
                a, b, e = d0[c] / scale[c], d1[c] / scale[c], d2[c] / scale[c]
                acc += a * a + b * b + e * e
            norm = math.sqrt(acc / (3 * n))
            if not math.isfinite(norm):
                return -1, k + 1, rate
            if k > 0:
                rate = norm / norm_old
                if rate >= 1.0 or math.pow(rate, R.NEWTON_MAXITER - k) / (1.0 - rate) * norm > self.newton_tol:
                    return 0, k + 1, rate
            for c in range(n):
                W[0][c] += d0[c]
                W[1][c] += d1[c]
                W[2][c] += d2[c]
            for i in range(3):
                Z[i][:] = [T[i * 3] * W[0][c] + T[i * 3 + 1] * W[1][c] + T[i * 3 + 2] * W[2][c] for c in range(n)]
            if norm == 0.0 or (k > 0 and rate / (1.0 - rate) * norm < self.newton_tol):
                return 1, k + 1, rate
            norm_old = norm
        return 0, k + 1, rate

    def _error_norm(self, fun: Fun, t: float, y: list, f0: list, y_new: list, h: float, Z: list,
                    refine: bool) -> float:
        n = self.n
        ze = [(_E[0] * Z[0][c] + _E[1] * Z[1][c] + _E[2] * Z[2][c]) / h for c in range(n)]
        e = [f0[c] + ze[c] for c in range(n)]
        scale = [self.atol[c] + self.rtol * max(abs(y[c]), abs(y_new[c])) for c in range(n)]
        self._solve_real(e)
        norm = _rms(e, scale)
        if refine and norm > 1.0 and math.isfinite(norm):
            fe = self._fun(fun, t, [a + b for a, b in zip(y, e)])
            e = [fe[c] + ze[c] for c in range(n)]
            self._solve_real(e)
            norm = _rms(e, scale)
        return norm if math.isfinite(norm) else math.inf

    def _predicted_factor(self, h: float, err: float) -> float:
        multiplier = 1.0 if (math.isnan(self.h_prev) or err == 0.0) else \
            h / self.h_prev * math.pow(self.err_prev / err, -R.ERROR_EXPONENT)
        return min(1.0, multiplier) * (math.inf if err == 0.0 else math.pow(err, R.ERROR_EXPONENT))

    def _step(self, fun: Fun, jac: Fun | None, t: float, y: list, f0: list, t1: float):
        """One accepted step: (status, message, t_new, y_new, h)."""
        n = self.n
        if self.jac_state == _RENEW:
            self._jacobian(fun, jac, t, y, f0)
        scale = [self.atol[c] + abs(y[c]) * self.rtol for c in range(n)]
        h_abs = min(self.h, self.max_step)
        rejected, nonfinite, err, rate, safety, iterations = False, 0, math.inf, math.nan, R.SAFETY, 0
        while True:
            h = min(h_abs, t1 - t)
            if h_abs < self.min_step:
                what = "non-finite state or derivative" if nonfinite else "step size collapsed"
                return (NONFINITE if nonfinite else COLLAPSE), f"{what} at t = {t:.9g} s", t, None, h
            while True:
                Z = self._predict(t, y, h)
                converged = -1
                if self.lu_h == h or self._factor(h):
                    converged, iterations, rate = self._newton(fun, t, y, h, scale, Z)
                if converged == 1 or self.jac_state == _CURRENT:
                    break
                self._jacobian(fun, jac, t, y, f0)
            if converged == 1:
                y_new = [a + b for a, b in zip(y, Z[2])]
                err = self._error_norm(fun, t, y, f0, y_new, h, Z, rejected) if _finite(y_new) else math.inf
            if converged == -1 or (converged == 1 and not math.isfinite(err)):
                self.count.nreject += 1
                nonfinite += 1
                if nonfinite >= _MAX_NONFINITE:
                    return NONFINITE, f"non-finite state or derivative near t = {t:.9g} s", t, None, h
                h_abs, rejected = h * R.MIN_FACTOR, True
                continue
            nonfinite = 0
            if converged == 0:
                self.count.nreject += 1
                h_abs, rejected = 0.5 * h, True
                continue
            safety = R.SAFETY * (2 * R.NEWTON_MAXITER + 1) / (2 * R.NEWTON_MAXITER + iterations)
            if err <= 1.0:
                break
            h_abs = h * max(R.MIN_FACTOR, safety * self._predicted_factor(h, err))
            rejected = True
            self.count.nreject += 1
        self.count.naccept += 1
        fac = min(R.MAX_FACTOR, safety * self._predicted_factor(h, err))
        renew = iterations > 2 and rate > R.JACOBIAN_RATE
        if rejected:
            fac = min(1.0, fac)
        if not renew and 1.0 <= fac <= R.KEEP_FACTOR:
            fac = 1.0
        self.h_prev, self.err_prev = h, max(1e-2, err)
        self.h = max(h_abs if h < h_abs else 0.0, h * fac)
        self.jac_state = _RENEW if renew else _OLD
        t_new = t1 if h == t1 - t else t + h
        P = _P
        self.q = [[Z[0][c] * P[k] + Z[1][c] * P[3 + k] + Z[2][c] * P[6 + k] for c in range(n)] for k in range(3)]
        self.y_old, self.t_old, self.h_old, self.t_q, self.have_q = list(y), t, h, t_new, True
        return OK, "", t_new, y_new, h

    # ---------------------------------------------------------------- ah_radau_integrate
    def integrate(self, fun: Fun, jac: Fun | None, t: float, y: Sequence[float], t1: float,
                  max_steps: float = math.inf) -> tuple[int, str, float, list]:
        """Advance y(t) to exactly t1 (``ah_radau_integrate``): (status, message, t reached, y there)."""
        y = [float(v) for v in y]
        t0 = t
        if not t1 >= t:
            raise ValueError(f"t1 = {t1:.9g} s is before t = {t:.9g} s (or not a number)")
        if t1 == t:
            return OK, "", t, y
        f0 = self._fun(fun, t, y)
        if not _finite(f0):
            return NONFINITE, f"non-finite derivative at t = {t:.9g} s", t, y
        if math.isnan(self.h):
            self.h = self._initial_step(fun, t, y, f0, t1)
        steps = 0.0
        while t < t1:
            status, msg, t_new, y_new, _ = self._step(fun, jac, t, y, f0, t1)
            if status != OK:
                return status, msg, t, y
            t, y = t_new, y_new
            steps += 1.0
            if t < t1:
                if steps >= max_steps:
                    return BUDGET, f"more than {max_steps:.0f} steps between t = {t0:.9g} s and {t1:.9g} s", t, y
                f0 = self._fun(fun, t, y)
                if not _finite(f0):
                    return NONFINITE, f"non-finite derivative at t = {t:.9g} s", t, y
        return OK, "", t1, y

    def dense(self, t: float) -> list:
        """The last step's collocation polynomial at t (in [t_old, t_old + h_old])."""
        x = (t - self.t_old) / self.h_old
        x2 = x * x
        x3 = x2 * x
        return [yo + (a * x + b * x2 + c * x3) for yo, a, b, c in zip(self.y_old, *self.q)]
