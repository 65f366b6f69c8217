"""Vectorised closed-loop ensembles: many cases integrated at once on (N, 18) arrays.

One core integrating an ensemble of N cases as one array program is far faster than
N separate ``solve_ivp`` runs, because every numpy operation of eq 9 and of the
control law is paid once per step for the whole ensemble instead of once per case.

Pieces
------
:class:`PlantBatch`
    Eq 9 with *per-case* physical parameters (dispersed asteroids): the very
    expressions of :class:`~asteroid_hover.core.dynamics.Model` (its methods are borrowed,
    not copied) evaluated with (N,) parameter arrays instead of floats.
:func:`solve_ensemble`
    Dormand-Prince 8(5,3) (the coefficients, error estimate and stabilised step-size
    controller of :class:`~asteroid_hover.core.integrator.DOP853`) with **one step size per
    case**: all cases advance in lock step (one step attempt per iteration for every
    active case), but each accepts, rejects and sizes its own step, so a hard case
    does not slow the easy ones down (a shared step would be chosen for the worst
    case at every instant).  Each case lands exactly on the output times; cases that
    reach the horizon or fail (non-finite state, step collapse, step budget) leave
    the active set, and the arrays shrink with them.
:func:`run_closed_loop`
    Plant batch + one controller (the nominal model: the controller does not know
    the dispersed parameters), with the effort integrals of |T| and |F| riding along
    as two extra states (as :func:`~asteroid_hover.sim.simulate.simulate_continuous`);
    records position/attitude errors and F_C - F_C(z_e) at every output time.
:func:`reference_solve_ivp`
    The per-case reference: ``scipy.integrate.solve_ivp(method="DOP853")`` of the
    same closed loop, one case at a time (for the speed-up and the agreement check).

Examples
--------
>>> import numpy as np
>>> from asteroid_hover.core.params import load_config
>>> from asteroid_hover.io import PAPER_CONFIG
>>> from asteroid_hover.core.dynamics import Model
>>> from asteroid_hover.core.equilibrium import find_equilibrium
>>> from asteroid_hover.core.controllers import make_controller
>>> cfg = load_config(PAPER_CONFIG)
>>> model = Model(cfg.asteroid, cfg.spacecraft)
>>> ctrl = make_controller(cfg, law="damping", model=model)
>>> z0 = np.tile(ctrl.equilibrium.z_e, (3, 1)); z0[:, 13] += [1.0, 2.0, 3.0]
>>> res = run_closed_loop(PlantBatch([model] * 3), ctrl, z0, t_end=200.0, output_step=100.0)
>>> res.status.tolist(), res.position_error.shape
(['ok', 'ok', 'ok'], (3, 3))
"""

from __future__ import annotations

import math
import os
import time as _time
from dataclasses import dataclass, field
from typing import Any, Callable, Sequence

import numpy as np

from scipy.integrate import solve_ivp

from ..compiled.engine import resolve_engine, resolve_method, resolve_truth_engine, truth_unsupported
from ..compiled.library import STATUS_CODES
from ..compiled.loop import METHOD_NAMES, Grid, RunOptions, run_cases
from ..core.components import attitude_error
from ..core.controllers import HoveringController
from ..core.dynamics import Model
from ..core.environment.plant import TruthBatch
from ..core.gravity.mutual import FieldModel
from ..core.effort import augmented_scale, closed_loop_with_effort, effort_magnitudes
from ..core.dop853_tableau import A as _A, B as _B, C as _C, E3 as _E3, E5 as _E5, N_STAGES as _S
from ..core.integrator import ERR_OLD_FLOOR, accepted_step, error_memory, step_factor
from ..core.sensing import Sensors
from .stationkeeping import saturated

__all__ = ["PlantBatch", "FieldPlantBatch", "EnsembleSolution", "solve_ensemble", "ClosedLoopEnsemble", "run_closed_loop",
           "reference_solve_ivp", "output_grid", "ENSEMBLE_RTOL"]

#: Default relative tolerance of the ensemble runs (absolute: rtol x STATE_SCALE).
ENSEMBLE_RTOL = 1e-8


_PARAMS = ("mu", "m", "Ixx", "Iyy", "Izz", "omega", "tau0", "tau2", "c", "k3", "mt0", "mt2")


class PlantBatch:
    """Eq 9 for N cases with per-case parameters (shape (N,) arrays in place of floats).

    The methods are :class:`~asteroid_hover.core.dynamics.Model`'s own, so there is one copy
    of each equation: its component arithmetic is elementwise and broadcasts (N,)
    parameters against the (N,) columns of an (N, 18) state.

    Parameters
    ----------
    models : sequence of Model
        One model per case (repeat one model for an undispersed ensemble).  Models in a truth
        field (:class:`~asteroid_hover.core.gravity.mutual.FieldModel`) must share one field and
        inertia term (the cases disperse the spacecraft, not the body's shape): the batch is then
        a :class:`FieldPlantBatch`.
    """

    def __new__(cls, models: Sequence[Model] | None = None) -> "PlantBatch":
        if cls is PlantBatch and models is not None and any(getattr(m, "field", None) is not None for m in models):
            cls = FieldPlantBatch
        return super().__new__(cls)

    _potential_terms = Model._potential_terms
    _potential_gradient = Model._potential_gradient
    _eq9 = Model._eq9
    _potential = Model._potential
    potential = Model.potential
    _hamiltonian = Model._hamiltonian
    hamiltonian = Model.hamiltonian
    _relative_angular_velocity = Model._relative_angular_velocity
    _relative_velocity = Model._relative_velocity
    relative_velocity = Model.relative_velocity

    def __init__(self, models: Sequence[Model]) -> None:
        if len(models) == 0:
            raise ValueError("models: need at least one case")
        for name in _PARAMS:
            setattr(self, name, np.array([getattr(m, name) for m in models], dtype=float))
        self.inertia = np.array([m.inertia for m in models], dtype=float)

    def _from_arrays(self, arrays: dict[str, Any]) -> "PlantBatch":
        """A batch of the same kind (and field) with these parameters."""
        obj = type(self).__new__(type(self))
        for name, value in {**self._shared_attributes(), **arrays}.items():
            setattr(obj, name, value)
        return obj

    def _shared_attributes(self) -> dict[str, Any]:
        return {}

    def __len__(self) -> int:
        return int(self.m.shape[0])

    def take(self, idx: np.ndarray) -> "PlantBatch":
        """The sub-batch of the cases ``idx``."""
        return self._from_arrays({n: getattr(self, n)[idx] for n in (*_PARAMS, "inertia")})

    def case(self, j: int) -> "PlantBatch":
        """Case j alone with plain float parameters (the fast scalar path of eq 9, as Model.rhs_list)."""
        obj = self._from_arrays({n: float(getattr(self, n)[j]) for n in _PARAMS})
        obj.inertia = self.inertia[j].copy()
        return obj

    def rhs_list(self, z: list[float], u: list[float]) -> tuple[float, ...]:
        """Eq 9 on plain lists (a :meth:`case` only)."""
        return self._eq9(*z, *u)

    rhs_at = Model.rhs_at

    def columns_at(self, t: np.ndarray, zc: np.ndarray, uc: np.ndarray) -> tuple[np.ndarray, ...]:
        """Eq 9 on the columns zc (18, Na), uc (6, Na) (autonomous: t is not used)."""
        return self._eq9(*zc, *uc)

    def vector_field(self, z: np.ndarray, u: np.ndarray) -> np.ndarray:
        """Eq 9 with control u = [T, F] on an (N, 18) batch (N = len(self))."""
        zc = [z[:, k] for k in range(18)]
        uc = [u[:, k] for k in range(6)]
        return np.stack(self._eq9(*zc, *uc), axis=1)


class FieldPlantBatch(PlantBatch):
    """A :class:`PlantBatch` in a truth field (the potential of
    :class:`~asteroid_hover.core.gravity.mutual.FieldModel`, its one copy; the field shared by the cases).

    Attributes
    ----------
    field : GravityField
    inertia_term : str
    """

    _terms = FieldModel._terms
    _potential = FieldModel._potential
    _potential_gradient = FieldModel._potential_gradient

    def __init__(self, models: Sequence[Model]) -> None:
        fields = {(id(getattr(m, "field", None)), getattr(m, "inertia_term", None)) for m in models}
        if len(fields) != 1:
            raise ValueError("models: the cases of a batch in a truth field must share one field and inertia term")
        super().__init__(models)
        m0 = models[0]
        self.field, self.inertia_term = m0.field, m0.inertia_term
        self._inertia_field, self._shared = m0._inertia_field, m0._shared

    def _shared_attributes(self) -> dict[str, Any]:
        return {n: getattr(self, n) for n in ("field", "inertia_term", "_inertia_field", "_shared")}


def output_grid(t_end: float, step: float) -> np.ndarray:
    """0, step, 2 step, ..., t_end (the last interval shorter if step does not divide t_end)."""
    if not (t_end > 0 and step > 0 and math.isfinite(t_end) and math.isfinite(step)):
        raise ValueError(f"t_end, output_step: must be finite and > 0, got {t_end}, {step}")
    n = max(1, int(np.ceil(t_end / step - 1e-9)))
    if abs(n * step - t_end) <= 1e-9 * t_end:
        return np.linspace(0.0, t_end, n + 1)
    return np.r_[np.arange(n) * step, t_end]


@dataclass
class EnsembleSolution:
    """Outcome of :func:`solve_ensemble`.

    Attributes
    ----------
    t : ndarray (n_out,)
        Output times [s].
    y : ndarray (n_out, N, n) or None
        States at the output times (None when ``keep=False``); NaN after a failure.
    y_final : ndarray (N, n)
        Last state reached per case.
    t_final : ndarray (N,)
        Time reached per case (= t[-1] unless the case failed).
    status : ndarray of str (N,)
        "ok" or "failed".
    message : list of str
        Why a case failed ("" when ok).
    steps, rejected, nfev : ndarray (N,)
        Accepted and rejected steps per case; right-hand-side evaluations in the
        ensemble (one evaluation of the whole active set counts once).
    iterations : int
        Lock-step iterations (step attempts of the active set).
    wall_s : float
    """

    t: np.ndarray
    y: np.ndarray | None
    y_final: np.ndarray
    t_final: np.ndarray
    status: np.ndarray
    message: list[str]
    steps: np.ndarray
    rejected: np.ndarray
    nfev: int
    iterations: int
    wall_s: float


def _initial_steps(fun: Callable, t: np.ndarray, y: np.ndarray, f0: np.ndarray, rtol: float,
                   atol: np.ndarray, max_step: float) -> np.ndarray:
    """Hairer's starting-step heuristic per case (scipy's select_initial_step, order 7); y of shape (n, N)."""
    scale = atol[:, None] + np.abs(y) * rtol
    d0 = np.sqrt(np.mean((y / scale) ** 2, axis=0))
    d1 = np.sqrt(np.mean((f0 / scale) ** 2, axis=0))
    h0 = np.where((d0 < 1e-5) | (d1 < 1e-5), 1e-6, 0.01 * d0 / np.maximum(d1, 1e-300))
    f1 = fun(t + h0, y + h0 * f0)
    d2 = np.sqrt(np.mean(((f1 - f0) / scale) ** 2, axis=0)) / h0
    dm = np.maximum(d1, d2)
    h1 = np.where(dm <= 1e-15, np.maximum(1e-6, h0 * 1e-3), (0.01 / np.maximum(dm, 1e-300)) ** (1.0 / 8.0))
    return np.minimum(np.minimum(100.0 * h0, h1), max_step)


class _Landings:
    """The states at the output times: stored (``keep``) and/or delivered to ``on_output`` in batches."""

    def __init__(self, t_out: np.ndarray, y0: np.ndarray, keep: bool,
                 on_output: Callable[[np.ndarray, np.ndarray, np.ndarray], None] | None) -> None:
        N, n = y0.shape
        self.Y = np.full((t_out.size, N, n), np.nan) if keep else None
        self.on_output = on_output
        self.buf: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self.buffered = 0
        if keep:
            self.Y[0] = y0
        if on_output is not None:
            on_output(np.zeros(N, dtype=np.int64), np.arange(N), y0)

    def land(self, ks: np.ndarray, cases: np.ndarray, ys: np.ndarray, active: int) -> None:
        """Cases ``cases`` reached t_out[ks] with states ``ys`` (rows)."""
        if self.Y is not None:
            self.Y[ks, cases] = ys
        if self.on_output is not None:
            self.buf.append((ks.copy(), cases, ys))
            self.buffered += cases.size
            if self.buffered >= max(256, active):
                self.flush()

    def flush(self) -> None:
        if self.buffered and self.on_output is not None:
            self.on_output(*(np.concatenate(part) for part in zip(*self.buf)))
        self.buf.clear()
        self.buffered = 0


def _attempt(fun: Callable[[np.ndarray, np.ndarray], np.ndarray], t: np.ndarray, y: np.ndarray, f: np.ndarray,
             hh: np.ndarray, K: np.ndarray, rtol: float, atol_c: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One DOP853 step attempt of every active case (its own step hh): y_new, f_new and the error norms.

    The stages and the error estimate of :class:`~asteroid_hover.core.integrator.DOP853` on
    component-major (n, Na) arrays; a non-finite result has the error norm inf (rejected).
    """
    n = y.shape[0]
    K[0] = f
    for s in range(1, _S):
        dy = np.tensordot(_A[s, :s], K[:s], axes=1)
        K[s] = fun(t + _C[s] * hh, y + hh * dy)
    y_new = y + hh * np.tensordot(_B, K[:_S], axes=1)
    f_new = np.asarray(fun(t + hh, y_new), dtype=float)
    K[_S] = f_new
    scale = atol_c + np.maximum(np.abs(y), np.abs(y_new)) * rtol
    err5 = np.tensordot(_E5, K, axes=1) / scale
    err3 = np.tensordot(_E3, K, axes=1) / scale
    e5 = np.sum(err5 * err5, axis=0)
    e3 = np.sum(err3 * err3, axis=0)
    denom = e5 + 0.01 * e3
    with np.errstate(invalid="ignore", divide="ignore"):
        err = np.where(denom > 0.0, hh * e5 / np.sqrt(np.where(denom > 0.0, denom, 1.0) * n), 0.0)
    finite = np.isfinite(err) & np.all(np.isfinite(y_new), axis=0)
    return y_new, f_new, np.where(finite, err, np.inf)


def _failure(reason_budget: bool, finite: bool, t: float, h: float, min_step: float, max_steps: int) -> str:
    if reason_budget:
        return f"more than {max_steps} steps (t = {t:.9g} s)"
    if not finite:
        return f"non-finite state or derivative near t = {t:.9g} s"
    return (f"step size collapsed to {h:.3g} s at t = {t:.9g} s (below min_step = "
            f"{min_step:g} s): the closed loop is too stiff here for an explicit integrator")


def _checked(y0: Any, t_out: Any) -> tuple[np.ndarray, np.ndarray]:
    y0 = np.array(y0, dtype=float)
    if y0.ndim != 2:
        raise ValueError(f"y0: must have shape (N, n), got {y0.shape}")
    t_out = np.asarray(t_out, dtype=float)
    if t_out.ndim != 1 or t_out.size < 2 or np.any(np.diff(t_out) <= 0):
        raise ValueError("t_out: must be at least two increasing times")
    return y0, t_out


def _land(landings: _Landings, landed: np.ndarray, k_next: np.ndarray, idx: np.ndarray, t: np.ndarray,
          y: np.ndarray, f: np.ndarray, refresh: Callable | None) -> int:
    """Deliver the landed cases' states, advance their targets and, with ``refresh``, evaluate
    their derivative again just after the landing time (in place); returns the evaluations."""
    li = np.flatnonzero(landed)
    landings.land(k_next[li], idx[li], y[:, li].T, idx.size)
    k_next[li] += 1
    if refresh is None:
        return 0
    f[:, li] = np.asarray(refresh(np.where(landed, np.nextafter(t, np.inf), t), y), dtype=float)[:, li]
    return 1


def solve_ensemble(make_fun: Callable[[np.ndarray], Callable[[np.ndarray, np.ndarray], np.ndarray]],
                   y0: np.ndarray, t_out: np.ndarray, *, rtol: float = ENSEMBLE_RTOL,
                   atol: float | np.ndarray = 1e-8, max_step: float = np.inf, min_step: float = 1e-6,
                   max_steps: int = 1_000_000, keep: bool = True,
                   on_output: Callable[[int, np.ndarray, np.ndarray], None] | None = None,
                   progress: Callable[[int], None] | None = None,
                   refresh_at_landings: bool = False) -> EnsembleSolution:
    """Integrate N independent ODEs with per-case adaptive DOP853 steps, in lock step.

    Parameters
    ----------
    make_fun : callable
        ``make_fun(idx) -> fun`` with ``fun(t, y) -> dy/dt`` for the cases ``idx``: ``t`` (Na,),
        ``y`` (n, Na) component-major; called again whenever the active set shrinks.
    y0 : ndarray (N, n)
    t_out : ndarray (n_out,)
        Increasing output times; t_out[0] is every case's initial time.
    rtol, atol, max_step, min_step, max_steps
        As DOP853 (atol per component); a step below min_step or max_steps exceeded fails the case.
    keep : bool
        Store the states at every output time (DOP853's tableau and step control, per case).
    on_output : callable, optional
        ``on_output(ks, idx, y)``: cases ``idx[i]`` reached t_out[ks[i]] with states ``y[i]``;
        batched, in time order per case, all delivered before the function returns.
    progress : callable, optional
        ``progress(k)``: k cases just left the active set (component-major (n, Na) states inside).
    refresh_at_landings : bool
        The right-hand side jumps at the output times (an input held over (t_k, t_k+1]):
        after landing on t_k a case's derivative is evaluated again just after t_k.
    """
    wall0 = _time.perf_counter()
    y0, t_out = _checked(y0, t_out)
    N, n = y0.shape
    atol = np.broadcast_to(np.asarray(atol, dtype=float), (n,)).copy()
    atol_c = atol[:, None]
    landings = _Landings(t_out, y0, keep, on_output)
    status, message = np.array(["ok"] * N, dtype=object), [""] * N
    steps, rejected = np.zeros(N, dtype=np.int64), np.zeros(N, dtype=np.int64)
    t_final = np.full(N, t_out[0])
    y_final = y0.copy()

    # Active-set arrays (compressed when cases leave); y, f are (n, Na).
    idx = np.arange(N)
    fun = make_fun(idx)
    t = np.full(N, t_out[0])
    y = np.ascontiguousarray(y0.T)
    f = np.asarray(fun(t, y), dtype=float)
    h = _initial_steps(fun, t, y, np.where(np.isfinite(f), f, 0.0), rtol, atol, max_step)
    nfev = 2
    k_next = np.ones(N, dtype=np.int64)
    was_rejected = np.zeros(N, dtype=bool)
    err_old = np.full(N, ERR_OLD_FLOOR)   # the stabilised controller's memory, per case
    iterations = 0
    leave = ~np.all(np.isfinite(f), axis=0)
    for i in np.flatnonzero(leave):
        status[idx[i]], message[idx[i]] = "failed", f"non-finite derivative at t = {t[i]:.9g} s"

    while True:
        if np.any(leave):
            landings.flush()  # the leaving cases' last outputs are delivered before they leave
            stay = ~leave
            t_final[idx[leave]] = t[leave]
            y_final[idx[leave]] = y[:, leave].T
            if progress is not None:
                progress(int(np.count_nonzero(leave)))
            idx, t, h, k_next, was_rejected, err_old = (a[stay] for a in (idx, t, h, k_next, was_rejected, err_old))
            y, f = np.ascontiguousarray(y[:, stay]), np.ascontiguousarray(f[:, stay])
            if idx.size == 0:
                break
            fun = make_fun(idx)
        iterations += 1
        target = t_out[k_next]
        h_nat = np.minimum(h, max_step)
        hh = np.minimum(h_nat, target - t)
        y_new, f_new, err = _attempt(fun, t, y, f, hh, np.empty((_S + 1, n, idx.size)), rtol, atol_c)
        nfev += _S
        acc = err < 1.0
        h = np.where(acc, accepted_step(hh, h_nat, err, err_old, was_rejected), hh * step_factor(err))
        err_old = np.where(acc, error_memory(err), err_old)
        was_rejected = ~acc
        landed = acc & (hh >= target - t)
        t = np.where(acc, np.where(landed, target, t + hh), t)
        if np.all(acc):
            y, f = y_new, f_new
        else:
            y = np.where(acc, y_new, y)
            f = np.where(acc, f_new, f)
        steps[idx[acc]] += 1
        rejected[idx[~acc]] += 1
        if np.any(landed):
            nfev += _land(landings, landed, k_next, idx, t, y, f, fun if refresh_at_landings else None)
        finished = k_next >= t_out.size
        collapse = ~acc & (h < min_step)
        budget = steps[idx] > max_steps
        leave = finished | collapse | budget
        for i in np.flatnonzero(leave & ~finished):
            status[idx[i]] = "failed"
            message[idx[i]] = _failure(bool(budget[i]), bool(np.isfinite(err[i])), t[i], h[i], min_step, max_steps)
    landings.flush()
    return EnsembleSolution(t_out, landings.Y, y_final, t_final, status, message, steps, rejected, nfev, iterations,
                            _time.perf_counter() - wall0)


@dataclass
class ClosedLoopEnsemble:
    """Closed-loop runs of an ensemble (errors relative to the controller's z_e).

    Attributes
    ----------
    t : ndarray (n_out,)
        Output times [s].
    position_error : ndarray (N, n_out)
        |R - R_e| [m] (NaN after a failure).
    attitude_error_deg : ndarray (N, n_out)
        Rotation angle between the attitude and that of z_e [deg].
    energy_error : ndarray (N, n_out)
        F_C(z) - F_C(z_e) [J] of the controller's (nominal) modified energy.
    z_final : ndarray (N, 18)
    torque_impulse_Nms, force_impulse_Ns : ndarray (N,)
        Integrals of |T| and |F| over the run.
    peak_torque_Nm, peak_force_N : ndarray (N,)
        Largest |T|, |F| at the output times.
    solution : EnsembleSolution
        The ensemble integration (before any fallback).
    status : ndarray of str (N,)
        "ok" or "failed" (after the fallback, if any).
    message : list of str
        Why a case failed, or how it was finished ("" for the ensemble alone).
    t_reached : ndarray (N,)
        Time reached per case [s].
    method : list of str
        What integrated each case: the Python engine "ensemble" or "ensemble+LSODA" (finished
        by the stiff fallback); the compiled engine the methods used, "dop853", "rosenbrock"
        or "dop853/rosenbrock" (the automatic choice switched), "+LSODA" after a fallback
        (method "dop853" only).
    z : ndarray (n_out, N, 18) or None
        Full states at the output times (``keep_states=True``).
    impulse : ndarray (N, n_out, 2) or None
        int |T| dt and int |F| dt at the output times (NaN after a failure).
    saturated_fraction : ndarray (N, 2) or None
        The fractions of the recorded samples with |T|, |F| at the controller's limits.
    """

    t: np.ndarray
    position_error: np.ndarray
    attitude_error_deg: np.ndarray
    energy_error: np.ndarray
    z_final: np.ndarray
    torque_impulse_Nms: np.ndarray
    force_impulse_Ns: np.ndarray
    peak_torque_Nm: np.ndarray
    peak_force_N: np.ndarray
    solution: EnsembleSolution
    status: np.ndarray
    message: list[str]
    t_reached: np.ndarray
    method: list[str]
    z: np.ndarray | None = None
    stats: dict[str, Any] = field(default_factory=dict)
    impulse: np.ndarray | None = None
    saturated_fraction: np.ndarray | None = None


#: ``sensor(t, idx, z) -> z_seen``: what the controller reads for the cases ``idx`` at the
#: times ``t`` (both (Na,)) when the plant's states are ``z`` (Na, 18).
Sensor = Callable[[np.ndarray, np.ndarray, np.ndarray], np.ndarray]


def run_closed_loop(plant: PlantBatch | TruthBatch, controller: HoveringController, z0: np.ndarray, t_end: float,
                    output_step: float, *, rtol: float = ENSEMBLE_RTOL, min_step: float = 1e-6,
                    max_step: float = np.inf, max_steps: int = 1_000_000, keep_states: bool = False,
                    stiff_fallback: str | None = None, fallback_timeout: float = 600.0,
                    progress: Callable[[int], None] | None = None, sensor: Sensor | None = None,
                    sample_step: float | None = None, engine: str | None = "python",
                    threads: int | None = None, method: str | None = None) -> ClosedLoopEnsemble:
    """Integrate plant batch + controller for every case from z0 (N, 18) to t_end.

    The controller (one law, its own model and z_e) sees the plant's state only, or
    what ``sensor`` makes of it (e.g. gyro and velocity readings of a dispersed
    spacecraft, measurement noise); the plant may have other parameters per case.  A
    controller with internal states (the robust law) integrates them with the plant:
    y = [z, int |T| dt, int |F| dt, x], x starting at ``controller.initial_state`` of
    the first measurement.  Absolute tolerances are rtol times
    :func:`~asteroid_hover.core.effort.augmented_scale`, as in
    :func:`~asteroid_hover.sim.simulate.simulate_continuous`.

    ``sample_step`` [s]: the sensor's readings are held over each interval
    (k h, (k + 1) h] (sampled noise); every case then lands on each sample time and its
    derivative is refreshed there (``output_step`` must be a multiple of it).

    ``stiff_fallback="LSODA"`` (or "Radau", "BDF"): a case that leaves the ensemble
    because its step budget ran out or its step size collapsed (a stiff stretch, e.g. the
    paper's law sliding along w_rel = 0) is finished alone by that implicit-capable
    ``solve_ivp`` method, from its last output time, so that one stiff case does not hold
    the whole ensemble in lock step; ``fallback_timeout`` [s of wall time] bounds it.

    ``engine="compiled"`` (None: compiled when available, see :func:`~.simulate.simulate`)
    runs the cases one by one in C (:func:`asteroid_hover.compiled.loop.run_cases`, the
    DOP853 of the native FMUs, each case with its own step size) on ``threads`` threads
    (default: one per core), with the same result: the same tolerances, landing grid,
    budget (``max_steps`` accepted steps per case) and fallback.  Its ``sensor`` must then be
    a :class:`~asteroid_hover.core.sensing.Sensors` (the C draws the same noise); its
    ``solution.nfev`` counts every case's evaluations and ``solution.iterations`` the step
    attempts of the longest case.

    ``method`` (compiled engine; Python: None or "dop853"): "auto" (None) starts each case with
    DOP853 and switches to the stiff RODAS4 (the loop's analytic Jacobian) when DOP853 spends its
    budget, collapses or the loop stays stiff, and back (docs/stiff.md), each method with its own
    ``max_steps``: stiff cases finish in C, ``stiff_fallback`` applies to the Python engine and
    ``method="dop853"`` only; "rosenbrock": RODAS4 throughout.  Per case in ``stats`` ((N,)):
    ``dop853_s``, ``rosenbrock_s`` (time on each), ``method_switches``, ``first_stiff_s`` (NaN:
    never); ``stiff_cases``: how many used RODAS4.
    """
    z0 = np.array(z0, dtype=float)
    if z0.ndim != 2 or z0.shape[1] != 18 or z0.shape[0] != len(plant):
        raise ValueError(f"z0: must have shape ({len(plant)}, 18), got {z0.shape}")
    N = z0.shape[0]
    t_out = output_grid(t_end, output_step)
    t_land, record = _landing_grid(t_out, t_end, output_step, sample_step)
    rec = _Recorder(controller, t_out, N, keep_states, sensor)
    engine = resolve_truth_engine(engine, truth_unsupported(plant.plants), controller) if isinstance(plant, TruthBatch) \
        else resolve_engine(engine, controller)
    method = resolve_method(method, engine)
    if engine == "compiled":
        return _compiled_closed_loop(plant, controller, z0, t_out, Grid.of(t_land, record), rec,
                                     dict(rtol=rtol, min_step=min_step, max_step=max_step, max_steps=max_steps,
                                          stiff_fallback=stiff_fallback if method == "dop853" else None,
                                          fallback_timeout=fallback_timeout, method=method),
                                     progress, sensor, threads)
    seen = (lambda t, idx, z: z) if sensor is None else sensor
    n_x = controller.n_states

    def make_fun(idx: np.ndarray) -> Callable[[np.ndarray, np.ndarray], np.ndarray]:
        sub = plant.take(idx)

        def fun(t: np.ndarray, y: np.ndarray) -> np.ndarray:
            # y is component-major (20 + n_x, Na); the controller takes (Na, 18): a transposed view.
            z = seen(t, idx, y[:18].T)
            x = y[20:].T
            u = controller.control(t, z, x)
            out = np.empty_like(y)
            for k, v in enumerate(sub.columns_at(t, y[:18], u.T)):
                out[k] = v
            out[18], out[19] = effort_magnitudes(u.T)
            if n_x:
                out[20:] = controller.state_derivative(t, z, x, u).T
            return out

        return fun

    last_k = np.zeros(N, dtype=np.int64)
    y0 = np.c_[z0, np.zeros((N, 2)), controller.initial_state(seen(np.zeros(N), np.arange(N), z0))]
    last_y = y0.copy()

    def on_output(ks: np.ndarray, idx: np.ndarray, y: np.ndarray) -> None:
        keep = record[ks] >= 0
        ks, idx, y = record[ks[keep]], idx[keep], y[keep]
        np.maximum.at(last_k, idx, ks)
        latest = ks == last_k[idx]
        last_y[idx[latest]] = y[latest]
        rec.record(ks, idx, y)

    atol = rtol * augmented_scale(controller)
    sol = solve_ensemble(make_fun, y0, t_land, rtol=rtol, atol=atol, max_step=max_step, min_step=min_step,
                         max_steps=max_steps, keep=False, on_output=on_output, progress=progress,
                         refresh_at_landings=sample_step is not None)
    return _finished(sol, plant, controller, t_out, last_k, last_y, rec, sensor, stiff_fallback, rtol, atol,
                     fallback_timeout, "python")


def _finished(sol: EnsembleSolution, plant: PlantBatch, controller: HoveringController, t_out: np.ndarray,
              last_k: np.ndarray, last_y: np.ndarray, rec: "_Recorder", sensor: "Sensor | None",
              stiff_fallback: str | None, rtol: float, atol: np.ndarray, fallback_timeout: float,
              engine: str) -> ClosedLoopEnsemble:
    """The ensemble's result after the fallbacks (both engines)."""
    status, message, method, y_final, t_reached, fallback_wall, n_fallback = _fallbacks(
        sol, plant, controller, t_out, last_k, last_y, rec, sensor, stiff_fallback, rtol, atol, fallback_timeout)
    stats = {"wall_s": sol.wall_s + fallback_wall, "ensemble_wall_s": sol.wall_s, "fallback_wall_s": fallback_wall,
             "fallback_cases": n_fallback, "iterations": sol.iterations, "nfev": sol.nfev,
             "steps_max": int(sol.steps.max()), "steps_mean": float(sol.steps.mean()), "cases": len(plant),
             "engine": engine, "method": "dop853"}
    return ClosedLoopEnsemble(t_out, rec.pos, rec.att, rec.energy, y_final[:, :18], y_final[:, 18], y_final[:, 19],
                              rec.peak_T, rec.peak_F, sol, status, message, t_reached, method, rec.states, stats,
                              impulse=rec.impulse,
                              saturated_fraction=rec.saturated / np.maximum(rec.samples, 1)[:, None])


def _compiled_closed_loop(plant: PlantBatch, controller: HoveringController, z0: np.ndarray, t_out: np.ndarray,
                          grid: Grid, rec: "_Recorder", opts: dict[str, Any], progress: Callable[[int], None] | None,
                          sensor: Sensor | None, threads: int | None) -> ClosedLoopEnsemble:
    """:func:`run_closed_loop` through the compiled engine (case by case in C, on a thread pool)."""
    if sensor is not None and not isinstance(sensor, Sensors):
        raise ValueError("sensor: the compiled engine runs a core.sensing.Sensors only (a Python callable cannot "
                         "run in C); use engine='python'")
    N, ny = z0.shape[0], 20 + controller.n_states
    atol = opts["rtol"] * augmented_scale(controller)
    options = RunOptions(rtol=opts["rtol"], atol=atol, min_step=opts["min_step"], max_step=opts["max_step"],
                         total_steps=opts["max_steps"], method=opts["method"])
    last_k, last_y = np.zeros(N, dtype=np.int64), np.full((N, ny), np.nan)

    def on_chunk(cases: slice, Y: np.ndarray, U: np.ndarray) -> None:
        reached = np.isfinite(Y[:, :, 0])
        i, ks = np.nonzero(reached)
        idx = cases.start + i
        rec.record(ks, idx, Y[i, ks], U[i, ks])
        last = reached.shape[1] - 1 - np.argmax(reached[:, ::-1], axis=1)
        last_k[cases] = last
        last_y[cases] = Y[np.arange(Y.shape[0]), last]

    done = [0]

    def on_progress(cases: int, intervals: int) -> None:
        if progress is not None and cases > done[0]:
            progress(cases - done[0])
            done[0] = cases

    runs = run_cases(controller, plant, z0, grid, options, sensors=sensor, threads=threads or os.cpu_count() or 1,
                     on_chunk=on_chunk, on_progress=on_progress)
    code = STATUS_CODES
    if np.any(runs.code == code["interrupted"]):  # Ctrl-C inside asteroid_hover.coupling.interruptible
        raise KeyboardInterrupt
    failed = runs.code != code["ok"]
    # the engine's own words: the method that stopped (under auto the stiff one: a DOP853 collapse or spent
    # budget hands over), where and why
    message = [runs.message[j] if bad else "" for j, bad in enumerate(failed)]
    status = np.where(failed, "failed", "ok").astype(object)
    sol = EnsembleSolution(grid.t_land, None, runs.y_final, runs.t_reached, status, message,
                           runs.steps.astype(np.int64), runs.rejected.astype(np.int64), int(runs.nfev.sum()),
                           int((runs.steps + runs.rejected).max()), runs.wall_s)
    res = _finished(sol, plant, controller, t_out, last_k, last_y, rec, sensor, opts["stiff_fallback"],
                    opts["rtol"], atol, opts["fallback_timeout"], "compiled")
    for j in range(N):
        res.method[j] = res.method[j].replace("ensemble", runs.methods_used(j) or opts["method"], 1)
    res.stats.update({f"{name}_s": runs.method_time[:, k] for k, name in enumerate(METHOD_NAMES)},
                     method=opts["method"], method_switches=runs.switches, first_stiff_s=runs.t_first_stiff,
                     stiff_cases=int(np.count_nonzero(runs.method_time[:, 1] > 0.0)))
    return res


def _fallbacks(sol: EnsembleSolution, plant: PlantBatch, controller: HoveringController, t_out: np.ndarray,
               last_k: np.ndarray, last_y: np.ndarray, rec: "_Recorder", sensor: "Sensor | None",
               stiff_fallback: str | None, rtol: float, atol: np.ndarray, fallback_timeout: float) -> tuple:
    """The cases the ensemble gave up on, finished alone by ``stiff_fallback`` (see run_closed_loop)."""
    N = sol.status.size
    status = sol.status.copy()
    message = list(sol.message)
    method = ["ensemble"] * N
    y_final = sol.y_final.copy()
    t_reached = sol.t_final.copy()
    fallback_wall, n_fallback = 0.0, 0
    if stiff_fallback is not None:
        for j in np.flatnonzero(status != "ok"):
            if "non-finite" in message[j]:
                continue
            k0 = int(last_k[j])
            measure = None if sensor is None else _one_case_sensor(sensor, int(j))
            r, note, wall = _finish_alone(plant.case(int(j)), controller, t_out, k0, last_y[j], stiff_fallback,
                                          rtol, atol, fallback_timeout, measure)
            fallback_wall += wall
            n_fallback += 1
            why = message[j]
            if r is None:
                message[j] = f"{why}; {stiff_fallback} fallback from t = {t_out[k0]:g} s failed: {note}"
                continue
            rec.record(np.arange(k0 + 1, t_out.size), np.full(t_out.size - k0 - 1, j), r.y.T)
            status[j] = "ok"
            method[j] = f"ensemble+{stiff_fallback}"
            message[j] = f"{why}; finished by {stiff_fallback} from t = {t_out[k0]:g} s ({r.nfev} evaluations)"
            y_final[j] = r.y[:, -1]
            t_reached[j] = t_out[-1]
    return status, message, method, y_final, t_reached, fallback_wall, n_fallback


def _landing_grid(t_out: np.ndarray, t_end: float, output_step: float,
                  sample_step: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The times every case lands on and, for each, its index in t_out (-1: not recorded)."""
    if sample_step is None:
        return t_out, np.arange(t_out.size)
    ratio = output_step / sample_step
    if not (sample_step > 0 and abs(ratio - round(ratio)) <= 1e-9 * ratio):
        raise ValueError(f"sample_step: must divide output_step ({output_step} s), got {sample_step}")
    t_land = output_grid(t_end, sample_step)
    record = np.full(t_land.size, -1, dtype=np.int64)
    k = np.searchsorted(t_out, t_land)
    hit = (k < t_out.size) & (np.abs(t_out[np.minimum(k, t_out.size - 1)] - t_land) <= 1e-9 * t_end)
    record[hit] = k[hit]
    return t_land, record


class _Recorder:
    """Errors against the controller's z_e, F_C - F_C(z_e) and peak effort at the recorded times."""

    def __init__(self, controller: HoveringController, t_out: np.ndarray, N: int, keep_states: bool,
                 sensor: Sensor | None) -> None:
        self.controller, self.t_out, self.sensor = controller, t_out, sensor
        self.pos, self.att, self.energy = (np.full((N, t_out.size), np.nan) for _ in range(3))
        self.peak_T = np.zeros(N)
        self.peak_F = np.zeros(N)
        self.impulse = np.full((N, t_out.size, 2), np.nan)
        self.saturated = np.zeros((N, 2))                       # samples with |T|, |F| at the limit
        self.samples = np.zeros(N)
        self.states = np.full((t_out.size, N, 18), np.nan) if keep_states else None

    def record(self, ks: np.ndarray, idx: np.ndarray, y: np.ndarray, u: np.ndarray | None = None) -> None:
        """Cases ``idx`` at t_out[ks] with the augmented states ``y`` (rows) and, when known, the
        control ``u`` applied just before (rows; else computed here from what the sensors read)."""
        ctrl, z_e = self.controller, self.controller.equilibrium.z_e
        z = y[:, :18]
        self.pos[idx, ks] = np.linalg.norm(z[:, 12:15] - z_e[12:15], axis=1)
        self.att[idx, ks] = np.rad2deg(attitude_error(z, z_e))
        self.energy[idx, ks] = ctrl.energy_error(z)
        if u is None:
            t = self.t_out[ks]
            seen = z if self.sensor is None else self.sensor(t, idx, z)
            u = ctrl.control(t, seen, y[:, 20:])
        torque, force = effort_magnitudes(u.T)
        np.maximum.at(self.peak_T, idx, torque)
        np.maximum.at(self.peak_F, idx, force)
        self.impulse[idx, ks] = y[:, 18:20]
        np.add.at(self.saturated, (idx, 0), saturated(torque, ctrl.max_torque))
        np.add.at(self.saturated, (idx, 1), saturated(force, ctrl.max_force))
        np.add.at(self.samples, idx, 1.0)
        if self.states is not None:
            self.states[ks, idx] = z


def _one_case_sensor(sensor: Sensor, j: int) -> Callable[[float, np.ndarray], np.ndarray]:
    """``sensor`` for case j alone, on one state (the fallback's scalar path)."""
    case = np.array([j])
    return lambda t, z: sensor(np.array([t]), case, z[None, :])[0]


class _FallbackTimeout(Exception):
    pass


def _timed(rhs: Callable[[float, np.ndarray], list[float]], timeout: float | None,
           reached: list[float] | None = None) -> Callable[[float, np.ndarray], list[float]]:
    """``rhs`` that raises _FallbackTimeout after ``timeout`` s of wall time (and records the time reached)."""
    w0 = _time.perf_counter()

    def timed(t: float, y: np.ndarray) -> list[float]:
        if timeout is not None and _time.perf_counter() - w0 > timeout:
            raise _FallbackTimeout
        if reached is not None:
            reached[0] = max(reached[0], t)
        return rhs(t, y)

    return timed


def _finish_alone(one: PlantBatch, controller: HoveringController, t_out: np.ndarray, k0: int, y0: np.ndarray,
                  method: str, rtol: float, atol: np.ndarray, timeout: float,
                  measure: Callable[[float, np.ndarray], np.ndarray] | None = None) -> tuple[Any, str, float]:
    """Finish one case alone with ``solve_ivp(method)`` from t_out[k0]: (result or None, note, wall time)."""
    w0 = _time.perf_counter()
    rhs = _timed(closed_loop_with_effort(one, controller, measure), timeout)
    try:
        r = solve_ivp(rhs, (t_out[k0], t_out[-1]), y0, method=method, t_eval=t_out[k0 + 1:], rtol=rtol, atol=atol)
        ok, note = bool(r.success) and r.t.size == t_out.size - k0 - 1, r.message
    except _FallbackTimeout:
        r, ok, note = None, False, f"timed out after {timeout:g} s"
    return (r if ok else None), note, _time.perf_counter() - w0


def reference_solve_ivp(plant: Model, controller: HoveringController, z0: np.ndarray, t_end: float,
                        output_step: float, *, rtol: float = ENSEMBLE_RTOL, method: str = "DOP853",
                        timeout: float | None = None) -> dict[str, Any]:
    """One case with ``scipy.integrate.solve_ivp`` (DOP853 by default): the per-case reference.

    Same closed loop, tolerances and effort integrals as :func:`run_closed_loop`.
    Returns t, z (n_out, 18), the effort integrals, status ("ok", "failed" or "timeout":
    ``timeout`` seconds of wall time exceeded, t_reached then says how far it got), nfev
    and wall_s.
    """
    t_out = output_grid(t_end, output_step)
    wall0 = _time.perf_counter()
    reached = [0.0]
    rhs = _timed(closed_loop_with_effort(plant, controller), timeout, reached)
    try:
        sol = solve_ivp(rhs, (0.0, t_out[-1]), np.r_[z0, 0.0, 0.0, controller.initial_state(z0)], method=method,
                        t_eval=t_out, rtol=rtol, atol=rtol * augmented_scale(controller))
    except _FallbackTimeout:
        return {"t": t_out[:0], "z": np.empty((0, 18)), "status": "timeout", "t_reached": reached[0],
                "message": f"stopped after {timeout:g} s of wall time at t = {reached[0]:.6g} s",
                "nfev": -1, "wall_s": _time.perf_counter() - wall0}
    wall = _time.perf_counter() - wall0
    Y = sol.y.T
    return {"t": sol.t, "z": Y[:, :18], "torque_impulse_Nms": float(Y[-1, 18]),
            "force_impulse_Ns": float(Y[-1, 19]), "status": "ok" if sol.success else "failed",
            "t_reached": float(sol.t[-1]) if sol.t.size else 0.0,
            "message": sol.message, "nfev": int(sol.nfev), "wall_s": wall}
