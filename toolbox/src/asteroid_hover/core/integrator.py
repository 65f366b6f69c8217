"""A lean, exactly restartable DOP853 integrator for one state or a batch of states.

``scipy.integrate.solve_ivp`` costs about a millisecond to set up per call, which
dominates when a co-simulation asks for two plant steps per communication step
over 1e5 steps.  :class:`DOP853` runs the same Dormand-Prince 8(5,3) pair with the
same error estimate as scipy (the tableau is in :mod:`.dop853_tableau`) and Hairer's stabilised
step-size controller of dop853.f (scipy's with ``beta=0``), but keeps everything it needs between
calls in two numbers (the proposed step ``h`` and the last accepted error ``err_old``), so a step
can be saved and replayed bit for bit (:meth:`get_state` / :meth:`set_state`).

On an (N, n) batch all cases share the step size, chosen for the worst case.
"""

from __future__ import annotations

import math
from typing import Callable, Iterator, Sequence

import numpy as np

from .dop853_tableau import A, A_EXTRA, B, C, C_EXTRA, D, E3, E5, INTERPOLATOR_POWER, N_STAGES, N_STAGES_EXTENDED

__all__ = ["IntegrationError", "INTEGRATION_FAILURES", "STALLED", "DOP853", "step_exponent", "step_factor",
           "accepted_step", "error_memory"]

# The step-size controller: Hairer's stabilised (PI, Lund) controller of dop853.f (Hairer, Norsett &
# Wanner, *Solving ODEs I*, IV.2) with scipy's safety and growth limits; one controller for the
# single-state integrator below, the batched one of :mod:`asteroid_hover.sim.ensemble` and the
# generated C (``ah_equations.h``).  BETA = 0 is scipy's (and dop853.f's default) controller.
SAFETY, MIN_FACTOR, MAX_FACTOR = 0.9, 0.2, 10.0
ERROR_EXPONENT = -1.0 / 8.0
#: The weight of the last accepted step's error in the next step's size (dop853.f's beta).
BETA = 0.04
#: The last accepted error's floor in the controller (dop853.f: facold = max(err, 1e-4)), and its
#: value before the first step.
ERR_OLD_FLOOR = 1e-4
#: Dense output interpolates only after steps whose h rho estimate (Hairer's stiffness test of
#: dop853.f, from the last two evaluations at t + h) is at most this; above it (near the explicit
#: stability bound, where the interpolant amplifies the stiff components) the steps land.
DENSE_HLAMB = 2.0
# The error estimators give f(t + h, y_new) no weight: it is evaluated for an accepted step only
# (as in dop853.f), and a rejected attempt costs N_STAGES - 1 evaluations.
assert E3[N_STAGES] == 0.0 and E5[N_STAGES] == 0.0
_E3, _E5 = E3[:N_STAGES], E5[:N_STAGES]


def step_exponent(beta: float = BETA) -> float:
    """The exponent of the error in the step factor: ERROR_EXPONENT + 0.2 beta (dop853.f's -expo1)."""
    return ERROR_EXPONENT + 0.2 * beta


#: The exponent of the error in the step factor of :data:`BETA`'s controller.
STEP_EXPONENT = step_exponent(BETA)


def step_factor(err: float | np.ndarray, beta: float = BETA) -> float | np.ndarray:
    """Factor on the step size after a rejected attempt with error norm ``err`` (elementwise).

    SAFETY err^(ERROR_EXPONENT + 0.2 beta) within [MIN_FACTOR, MAX_FACTOR] (dop853.f: a rejection
    does not look at the last accepted error); a non-finite err shrinks by MIN_FACTOR.  A number is
    computed in plain floats (fast, and Python's ``pow``, the C library's), an array with numpy.
    """
    return _factor(err, 1.0, beta)


def _factor(err, err_old, beta: float):
    """clip(SAFETY err^(ERROR_EXPONENT + 0.2 beta) err_old^beta, MIN_FACTOR, MAX_FACTOR); err = 0: MAX_FACTOR."""
    e = step_exponent(beta)
    if np.ndim(err) == 0 and np.ndim(err_old) == 0:
        err = float(err)
        if err == 0.0:
            return MAX_FACTOR
        if not math.isfinite(err):
            return MIN_FACTOR
        return min(MAX_FACTOR, max(MIN_FACTOR, SAFETY * err**e * float(err_old)**beta))
    with np.errstate(divide="ignore", invalid="ignore"):
        raw = np.where(np.isfinite(err), SAFETY * err**e * np.asarray(err_old, dtype=float)**beta, MIN_FACTOR)
    return np.where(err == 0.0, MAX_FACTOR, np.minimum(MAX_FACTOR, np.maximum(MIN_FACTOR, raw)))


def accepted_step(h: float | np.ndarray, h_natural: float | np.ndarray, err: float | np.ndarray,
                  err_old: float | np.ndarray, after_rejection: bool | np.ndarray,
                  beta: float = BETA) -> float | np.ndarray:
    """The step size proposed after an accepted step h with error norm ``err`` (elementwise).

    dop853.f's stabilised controller: h clip(SAFETY err^(ERROR_EXPONENT + 0.2 beta) err_old^beta,
    MIN_FACTOR, MAX_FACTOR), ``err_old`` the previous accepted step's error (:func:`error_memory`).
    No growth right after a rejection; a step clipped to land on an output time (h < h_natural)
    keeps the natural size for the next one.
    """
    factor = _factor(err, err_old, beta)
    if np.ndim(h) == 0:
        if after_rejection:
            factor = min(1.0, factor)
        return max(h_natural if h < h_natural else 0.0, h * factor)
    factor = np.where(after_rejection, np.minimum(1.0, factor), factor)
    return np.maximum(np.where(h < h_natural, h_natural, 0.0), h * factor)


def error_memory(err: float | np.ndarray) -> float | np.ndarray:
    """The err_old that an accepted step with error norm ``err`` leaves to the next: max(err, ERR_OLD_FLOOR)."""
    return max(float(err), ERR_OLD_FLOOR) if np.ndim(err) == 0 else np.maximum(err, ERR_OLD_FLOOR)


#: The kinds of :class:`IntegrationError` (the compiled integrators' status names, ``ah_ode.h``).
INTEGRATION_FAILURES = ("collapse", "budget", "non-finite")
#: The kinds that say the step stalled: the right-hand side is not smooth there (a law switching).
STALLED = frozenset({"collapse", "budget"})


class IntegrationError(RuntimeError):
    """The integrator could not advance.

    Parameters
    ----------
    message : str
        Why, and where.
    kind : str, optional
        One of :data:`INTEGRATION_FAILURES`: the step fell below ``min_step`` (``"collapse"``),
        the step budget ran out (``"budget"``), or a state or derivative is not finite
        (``"non-finite"``); None: not classified (e.g. another solver's failure).  Callers
        dispatch on it, never on the message.
    """

    def __init__(self, message: str, kind: str | None = None) -> None:
        if kind is not None and kind not in INTEGRATION_FAILURES:
            raise ValueError(f"kind: must be one of {', '.join(INTEGRATION_FAILURES)}, got {kind!r}")
        super().__init__(message)
        self.kind = kind


class DOP853:
    """Explicit Runge-Kutta 8(5,3) with error control (Hairer, Norsett & Wanner).

    Parameters
    ----------
    fun : callable
        ``fun(t, y) -> dy/dt``; y is an ndarray of shape (n,) or (N, n); the
        result may be any sequence convertible to that shape.
    rtol : float
        Relative tolerance.
    atol : float or array_like of shape (n,)
        Absolute tolerance per component (scale it to the component's magnitude).
    max_step : float
        Largest step [s].
    min_step : float
        A step below this [s] is a collapse (a discontinuous right-hand side, a
        singularity): :class:`IntegrationError` is raised instead of crawling on.
    max_steps : int
        Step budget per :meth:`integrate` call.
    first_step : float, optional
        The first step [s] (default: Hairer's starting step).
    beta : float
        The stabilised controller's weight of the last accepted error (:data:`BETA`; 0: scipy's
        controller, step for step).

    Examples
    --------
    >>> import numpy as np
    >>> ode = DOP853(lambda t, y: -y, rtol=1e-10, atol=1e-12)
    >>> y1 = ode.integrate(0.0, np.array([1.0]), 1.0)
    >>> bool(abs(y1[0] - np.exp(-1.0)) < 1e-9)
    True
    """

    def __init__(self, fun: Callable[[float, np.ndarray], Sequence[float] | np.ndarray], rtol: float,
                 atol: float | np.ndarray, max_step: float = np.inf, min_step: float = 1e-9,
                 max_steps: int = 1_000_000, first_step: float | None = None, beta: float = BETA) -> None:
        if not (rtol > 0.0 and np.isfinite(rtol)):
            raise ValueError(f"rtol: must be a finite number > 0, got {rtol}")
        atol = np.asarray(atol, dtype=float)
        if not (np.all(atol > 0.0) and np.all(np.isfinite(atol))):
            raise ValueError("atol: must be finite and > 0")
        if not max_step > 0.0:
            raise ValueError(f"max_step: must be > 0, got {max_step}")
        if not 0.0 <= beta <= 0.2:
            raise ValueError(f"beta: must be in [0, 0.2] (dop853.f's rule), got {beta}")
        self.fun = fun
        self.rtol = float(rtol)
        self.atol = atol
        self.max_step = float(max_step)
        self.min_step = float(min_step)
        self.max_steps = int(max_steps)
        self.h = float(first_step) if first_step else None
        self.err_old = ERR_OLD_FLOOR
        self.beta = float(beta)
        self.nfev = 0
        self.naccept = 0
        self.nreject = 0
        self.hlamb = 0.0  # the last step's h rho estimate (dense output)

    # ----------------------------------------------------------------- state
    def get_state(self) -> dict[str, float | None]:
        """Everything that decides the next steps (JSON-serialisable): the proposed step size and
        the last accepted step's error (the controller's memory)."""
        return {"h": self.h, "err_old": self.err_old}

    def set_state(self, state: dict) -> None:
        """Restore :meth:`get_state`; the following steps replay bit for bit.

        The work counters ``nfev``, ``naccept``, ``nreject`` are statistics, not state:
        they keep counting across a rollback, so they measure the work really done.
        """
        self.h = None if state["h"] is None else float(state["h"])
        self.err_old = float(state["err_old"])

    # ----------------------------------------------------------------- stepping
    def _f(self, t: float, y: np.ndarray) -> np.ndarray:
        self.nfev += 1
        return np.asarray(self.fun(t, y), dtype=float)

    def _error_norm(self, K: np.ndarray, h: float, scale: np.ndarray) -> float:
        err5 = (_E5 @ K).reshape(scale.shape) / scale
        err3 = (_E3 @ K).reshape(scale.shape) / scale
        e5 = np.sum(err5 * err5, axis=-1)
        e3 = np.sum(err3 * err3, axis=-1)
        denom = e5 + 0.01 * e3
        n = scale.shape[-1]
        # A zero error is a perfect step; a NaN one (a state or derivative that became
        # non-finite) must stay NaN so that the step is rejected, never counted as perfect.
        zero_or_nan = np.where(np.isnan(denom), np.nan, 0.0)
        norm = np.where(denom > 0.0, h * e5 / np.sqrt(np.where(denom > 0.0, denom, 1.0) * n), zero_or_nan)
        return float(np.max(norm))

    def _initial_step(self, t: float, y: np.ndarray, f0: np.ndarray) -> float:
        """Hairer's starting-step heuristic (as scipy's select_initial_step, order 7)."""
        scale = self.atol + np.abs(y) * self.rtol
        d0 = np.sqrt(np.mean((y / scale) ** 2))
        d1 = np.sqrt(np.mean((f0 / scale) ** 2))
        h0 = 1e-6 if d0 < 1e-5 or d1 < 1e-5 else 0.01 * d0 / d1
        f1 = self._f(t + h0, y + h0 * f0)
        d2 = np.sqrt(np.mean(((f1 - f0) / scale) ** 2)) / h0
        h1 = max(1e-6, h0 * 1e-3) if max(d1, d2) <= 1e-15 else (0.01 / max(d1, d2)) ** (1.0 / 8.0)
        return min(100.0 * h0, h1, self.max_step)

    def integrate(self, t0: float, y0: np.ndarray, t1: float) -> np.ndarray:
        """Advance from (t0, y0) to exactly t1 with error control; returns y(t1).

        Raises
        ------
        IntegrationError
            On a step below ``min_step``, more than ``max_steps`` steps, or a
            non-finite state or derivative (an overflow included: such a step is
            rejected, never accepted with a NaN error taken as zero).
        """
        with np.errstate(over="ignore", invalid="ignore"):  # overflow is detected, not warned about
            try:
                return self._advance(t0, y0, t1)
            except (OverflowError, ZeroDivisionError) as exc:  # float arithmetic in fun
                raise IntegrationError(f"non-finite state or derivative after t = {t0:.9g} s ({exc})",
                                       kind="non-finite") from None

    def _start(self, t: float, y: np.ndarray) -> np.ndarray:
        """f(t, y), checked; the starting step if none is proposed yet."""
        f = self._f(t, y)
        if not np.all(np.isfinite(f)):
            raise IntegrationError(f"non-finite derivative at t = {t:.9g}", kind="non-finite")
        if self.h is None:
            self.h = self._initial_step(t, y, f)
            self.err_old = ERR_OLD_FLOOR
        return f

    def _step(self, t: float, y: np.ndarray, f: np.ndarray, t1: float, K: np.ndarray) -> tuple[float, np.ndarray,
                                                                                                   np.ndarray, float]:
        """One accepted step from (t, y), f = f(t, y), towards t1 (the last one clipped to land on it):
        (t_new, y_new, f_new, h); K[:N_STAGES + 1] holds its stages (flattened)."""
        shape = y.shape
        flat = y.ndim == 1
        h_abs = min(self.h, self.max_step)
        rejected = False
        while True:
            h = min(h_abs, t1 - t)
            # The last step may be clipped to land on t1; a clipped step is no collapse.
            if h_abs < self.min_step:
                raise IntegrationError(
                    f"step size collapsed to {h_abs:.3g} s at t = {t:.9g} s (below min_step = "
                    f"{self.min_step:g} s): the right-hand side is not smooth here (e.g. a "
                    "discontinuous control law) or the tolerance is too tight for double precision",
                    kind="collapse")
            K[0] = f.ravel()
            hA = h * A
            fun = self.fun
            if flat:  # one state: no reshapes, the sequence fun returns goes straight into K
                for s in range(1, N_STAGES):
                    y_last = y + hA[s, :s] @ K[:s]
                    K[s] = fun(t + C[s] * h, y_last)
                y_new = y + (h * B) @ K[:N_STAGES]
            else:
                for s in range(1, N_STAGES):
                    y_last = y + (hA[s, :s] @ K[:s]).reshape(shape)
                    K[s] = np.ravel(fun(t + C[s] * h, y_last))
                y_new = y + ((h * B) @ K[:N_STAGES]).reshape(shape)
            self.nfev += N_STAGES - 1
            scale = self.atol + np.maximum(np.abs(y), np.abs(y_new)) * self.rtol
            err = self._error_norm(K[:N_STAGES], h, scale)
            if not (np.isfinite(err) and np.isfinite(y_new).all()):
                raise IntegrationError(f"non-finite state or derivative near t = {t:.9g} s", kind="non-finite")
            if err < 1.0:
                self.h = accepted_step(h, h_abs, err, self.err_old, rejected, self.beta)
                self.err_old = error_memory(err)
                self.naccept += 1
                f_new = self._f(t + h, y_new)
                K[N_STAGES] = f_new.ravel()
                # Hairer's stiffness estimate h rho (dop853.f): the last two evaluations, both at t + h
                num = float(np.sum((K[N_STAGES] - K[N_STAGES - 1]) ** 2))
                den = float(np.sum((y_new - y_last).ravel() ** 2))
                self.hlamb = h * math.sqrt(num / den) if den > 0.0 else 0.0
                return (t1 if h == t1 - t else t + h), y_new, f_new, h
            h_abs = h * step_factor(err, self.beta)
            rejected = True
            self.nreject += 1

    def _budget_error(self, t0: float, t1: float, t: float, steps: int) -> IntegrationError:
        return IntegrationError(
            f"step size collapsed: more than {self.max_steps} steps between t = {t0:.9g} s and "
            f"{t1:.9g} s (mean step {(t - t0) / steps:.3g} s, stuck near t = {t:.9g} s): the "
            "right-hand side is not smooth here (e.g. a discontinuous control law)", kind="budget")

    def _advance(self, t0: float, y0: np.ndarray, t1: float) -> np.ndarray:
        y = np.array(y0, dtype=float)
        t = float(t0)
        if t1 < t:
            raise ValueError(f"t1 = {t1} is before t0 = {t0}")
        if t1 == t:
            return y
        f = self._start(t, y)
        K = np.empty((N_STAGES + 1, y.size))  # stages, flattened so that each combination is one matmul
        steps = 0
        while t < t1:
            t, y, f, _ = self._step(t, y, f, t1, K)
            steps += 1
            if steps > self.max_steps:
                raise self._budget_error(t0, t1, t, steps)
        return y

    def dense(self, t0: float, y0: np.ndarray, times: Sequence[float]) -> Iterator[np.ndarray]:
        """y at each of ``times`` (increasing, after t0) from one run that lands on the last only.

        The steps go on through the times before it, and y there is the seventh-order
        interpolant of the step that holds it (Hairer's dense output of DOP853, dop853.f's
        CONTD8 and scipy's ``Dop853DenseOutput``: three more stages, computed only for a step
        that holds a time); after a step near the stability bound (its h rho estimate above
        :data:`DENSE_HLAMB`) the next lands on the next time instead.  ``max_steps`` bounds the
        steps from one time to the next.  One
        state (y0 of shape (n,)) only.

        Raises
        ------
        IntegrationError
            As :meth:`integrate`; the values yielded before it stand.
        """
        with np.errstate(over="ignore", invalid="ignore"):
            try:
                yield from self._dense(t0, y0, times)
            except (OverflowError, ZeroDivisionError) as exc:
                raise IntegrationError(f"non-finite state or derivative after t = {t0:.9g} s ({exc})",
                                       kind="non-finite") from None

    def _dense(self, t0: float, y0: np.ndarray, times: Sequence[float]) -> Iterator[np.ndarray]:
        y = np.array(y0, dtype=float)
        t, t_stop = float(t0), float(times[-1])
        f = self._start(t, y)
        K = np.empty((N_STAGES_EXTENDED, y.size))
        t_old = y_old = f_old = h = None
        extended = False
        self.hlamb = 0.0
        t_prev = t
        for t_out in times:
            steps = 0
            while t < t_out:
                t_old, y_old, f_old = t, y, f
                # near the stability bound the interpolant amplifies the stiff components: land
                t, y, f, h = self._step(t, y, f, t_out if self.hlamb > DENSE_HLAMB else t_stop, K)
                extended = False
                steps += 1
                if steps > self.max_steps:
                    raise self._budget_error(t_prev, t_out, t, steps)
            if t_out == t:
                yield y.copy()
            else:
                if not extended:  # the three more stages of this step's interpolant
                    for s, (a, c) in enumerate(zip(A_EXTRA, C_EXTRA), start=N_STAGES + 1):
                        K[s] = self._f(t_old + c * h, y_old + (h * a[:s]) @ K[:s])
                    extended = True
                yield _interpolate(t_old, h, y_old, f_old, y, f, K, t_out)
            t_prev = t_out


def _interpolate(t_old: float, h: float, y_old: np.ndarray, f_old: np.ndarray, y: np.ndarray, f: np.ndarray,
                 K: np.ndarray, t: float) -> np.ndarray:
    """The seventh-order interpolant of the step [t_old, t_old + h] at t (scipy's Dop853DenseOutput)."""
    dy = y - y_old
    F = np.empty((INTERPOLATOR_POWER, y.size))
    F[0] = dy
    F[1] = h * f_old - dy
    F[2] = 2.0 * dy - h * (f + f_old)
    F[3:] = h * (D @ K)
    x = (t - t_old) / h
    out = np.zeros_like(y_old)
    for i, row in enumerate(F[::-1]):
        out += row
        out *= x if i % 2 == 0 else 1.0 - x
    return out + y_old
