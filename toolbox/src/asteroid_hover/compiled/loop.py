"""The compiled closed loop: whole runs of N cases in C, on a thread pool, into numpy arrays.

One C call (``ah_loop_run_batch``) integrates a block of cases over the landing grid, each
case alone with its own step size (on the loop of ``ah_loop.c``: the true plant, the
nominal controller, its sensors, the effort integrals and the robust law's internal
states; by the DOP853 of the native FMUs, the stiff RODAS4 with the loop's analytic
Jacobian, or the automatic choice between them, docs/stiff.md), and writes the recorded rows of
y = [z, int |T| dt, int |F| dt, x] and of the control u into caller-provided arrays.
ctypes releases the GIL during the call, so a thread pool shares the blocks; the calling
thread only waits, polls Ctrl-C (:func:`asteroid_hover.coupling.stop_requested`: the C
loop stops after its current landing interval) and reports progress.

Examples
--------
>>> import numpy as np
>>> from asteroid_hover.core.setup import Setup
>>> from asteroid_hover.io import PAPER_CONFIG
>>> setup = Setup.load(PAPER_CONFIG)
>>> ctrl = setup.controller("damping")
>>> grid = Grid.of(np.linspace(0.0, 100.0, 6))
>>> runs = run_cases(ctrl, [setup.model], setup.z0[None, :], grid, RunOptions(rtol=1e-10, atol=1e-10))
>>> runs.status(0), runs.Y.shape
('ok', (1, 6, 20))
"""

from __future__ import annotations

import ctypes
import math
import time as _time
from concurrent.futures import FIRST_COMPLETED, ThreadPoolExecutor, wait
from dataclasses import dataclass, replace
from typing import Any, Callable, Sequence

import numpy as np

from ..core.controllers import HoveringController
from ..core.environment.plant import ForcedModel
from ..core.sensing import Sensors
from ..coupling import stop_requested
from . import library as L

__all__ = ["METHODS", "METHOD_NAMES", "STIFF_METHOD", "Grid", "RunOptions", "LoopRuns", "run_cases", "plant_constants",
           "environment_data", "plant_fields"]

#: The loop's integration methods (AhLoopSpec.method, AH_METHOD_* of ah_loop.h): DOP853
#: throughout, RODAS4 or Radau IIA throughout, or the automatic choice of ah_stiff_choice.h (the
#: default) with RODAS4 or Radau as its stiff method.
METHODS = {"auto": 2, "dop853": 0, "rosenbrock": 1, "radau": 3, "auto-radau": 4}
#: The integrators by their index in LoopRuns.method_time and method_steps (index 1: the stiff method,
#: RODAS4 or Radau: :data:`STIFF_METHOD`).
METHOD_NAMES = ("dop853", "rosenbrock")
#: The stiff method of each method.
STIFF_METHOD = {"auto": "rosenbrock", "dop853": "rosenbrock", "rosenbrock": "rosenbrock", "radau": "radau",
                "auto-radau": "radau"}


@dataclass(frozen=True)
class Grid:
    """Where the runs land and what they record.

    Attributes
    ----------
    t_land : ndarray (n_land,)
        The times every run lands on exactly (t_land[0]: the start); the controller's noise
        sample j is held over (t_land[j], t_land[j + 1]].
    record : ndarray of int (n_land,)
        For each landing time its output row, or -1 (landed on, not recorded).
    n_out : int
        Output rows per case.
    """

    t_land: np.ndarray
    record: np.ndarray
    n_out: int

    @classmethod
    def of(cls, t_land: np.ndarray, record: np.ndarray | None = None) -> "Grid":
        """A grid recording every landing time (or the rows ``record`` says)."""
        t_land = np.ascontiguousarray(t_land, dtype=float)
        if t_land.ndim != 1 or t_land.size < 2 or np.any(np.diff(t_land) <= 0) or not np.all(np.isfinite(t_land)):
            raise ValueError("t_land: must be at least two increasing finite times")
        rec = np.arange(t_land.size) if record is None else np.asarray(record)
        rec = np.ascontiguousarray(rec, dtype=np.intc)
        if rec.shape != t_land.shape:
            raise ValueError(f"record: must have one entry per landing time ({t_land.size}), got {rec.shape}")
        return cls(t_land, rec, int(rec.max()) + 1)


@dataclass(frozen=True)
class RunOptions:
    """How the runs are integrated.

    Attributes
    ----------
    rtol : float
        Relative tolerance.
    atol : float or ndarray (ny,)
        Absolute tolerances of y (core.effort.augmented_scale times rtol, for the callers here).
    min_step, max_step : float
        Smallest and largest step [s] (a step below min_step ends a run: a collapse).
    interval_steps, total_steps : float
        Step budgets per landing interval and over the run (inf: none); each method's
        steps count against its own (auto: a case that DOP853 gives up on goes on with
        RODAS4 and its whole budget).
    method : str
        One of :data:`METHODS`: "dop853", "rosenbrock" (RODAS4), "radau" (Radau IIA),
        "auto" (DOP853 first, RODAS4 on the stiff stretches: docs/stiff.md) or "auto-radau"
        (the same choice with Radau as the stiff method).
    """

    rtol: float
    atol: float | np.ndarray
    min_step: float = 1e-6
    max_step: float = math.inf
    interval_steps: float = math.inf
    total_steps: float = math.inf
    method: str = "auto"

    def spec(self, grid: Grid, ny: int) -> L.LoopSpec:
        """The C struct (pointing into ``grid``'s arrays, which must outlive it)."""
        if self.method not in METHODS:
            raise ValueError(f"method: must be one of {sorted(METHODS)}, got {self.method!r}")
        if not (self.rtol > 0.0 and math.isfinite(self.rtol)):
            raise ValueError(f"rtol: must be a finite number > 0, got {self.rtol}")
        atol = np.broadcast_to(np.asarray(self.atol, dtype=float), (ny,))
        if not (np.all(atol > 0.0) and np.all(np.isfinite(atol))):
            raise ValueError("atol: must be finite and > 0")
        s = L.LoopSpec()
        s.method = METHODS[self.method]
        s.rtol, s.min_step, s.max_step = float(self.rtol), float(self.min_step), float(self.max_step)
        s.atol[:ny] = atol.tolist()
        s.interval_steps, s.total_steps = float(self.interval_steps), float(self.total_steps)
        s.n_land, s.n_out = grid.t_land.size, grid.n_out
        s.t_land = L.pointer(grid.t_land)
        s.record = L.pointer(grid.record, ctypes.c_int)
        return s


@dataclass
class LoopRuns:
    """The outcome of :func:`run_cases` (N cases).

    Attributes
    ----------
    code : ndarray of int (N,)
        Status codes (:data:`~.library.STATUS_NAMES`: 0 ok, 1 step collapse, 2 step budget,
        3 non-finite, 4 interrupted).
    message : list of str
        Why a run stopped ("" when ok).
    n_recorded : ndarray of int (N,)
        Output rows written per case.
    t_reached, h : ndarray (N,)
        The time reached and the step size proposed there.
    y_final : ndarray (N, ny)
        The state reached.
    nfev, steps, rejected : ndarray (N,)
        Right-hand-side evaluations, accepted and rejected steps per case.
    jacobians : ndarray (N,)
        Closed-loop Jacobians evaluated (RODAS4's steps and the automatic choice's checks).
    method_time, method_steps : ndarray (N, 2)
        The time [s] integrated and the steps taken by each method (:data:`METHOD_NAMES`).
    switches : ndarray (N,)
        Switches between the methods (auto).
    t_first_stiff : ndarray (N,)
        Where the stiff method first took over [s] (NaN: never).
    Y, U : ndarray (N, n_out, ny), (N, n_out, 6) or None
        The recorded rows of y and of u (NaN where not reached); None when ``on_chunk`` took them.
    wall_s : float
    """

    code: np.ndarray
    message: list[str]
    n_recorded: np.ndarray
    t_reached: np.ndarray
    h: np.ndarray
    y_final: np.ndarray
    nfev: np.ndarray
    steps: np.ndarray
    rejected: np.ndarray
    jacobians: np.ndarray
    method_time: np.ndarray
    method_steps: np.ndarray
    switches: np.ndarray
    t_first_stiff: np.ndarray
    Y: np.ndarray | None
    U: np.ndarray | None
    wall_s: float
    stiff_method: str = "rosenbrock"

    def status(self, i: int) -> str:
        """The status name of case i."""
        return L.STATUS_NAMES[int(self.code[i])]

    def methods_used(self, i: int) -> str:
        """The methods that integrated case i: "dop853", the stiff one ("rosenbrock", "radau") or both
        ("dop853/rosenbrock"; "" if none)."""
        return "/".join(name for name, s in zip((METHOD_NAMES[0], self.stiff_method), self.method_time[i]) if s > 0.0)


def plant_constants(plants: Any) -> np.ndarray:
    """The model constants (N, NK) of a sequence of Models, of a PlantBatch ((N,) parameter arrays), or of a
    TruthBatch (its plants' eq 7; the forces are :func:`environment_data`)."""
    if hasattr(plants, "plants"):
        return plant_constants([p.base if isinstance(p, ForcedModel) else p for p in plants.plants])
    if hasattr(plants, "m") and np.ndim(plants.m) == 1:
        return np.column_stack([np.asarray(c, dtype=float) for c in _by_index(plants)])
    return np.array([L.model_constants(p) for p in plants], dtype=float).reshape(-1, L.NK)


def environment_data(plants: Any) -> np.ndarray | None:
    """The environment data (N, NENV) of a TruthBatch's ForcedModels (a row of NaN: a case without
    one), or None (no case has forces)."""
    cases = getattr(plants, "plants", None)
    if cases is None or not any(isinstance(p, ForcedModel) for p in cases):
        return None
    out = np.full((len(cases), L.NENV), np.nan)
    for i, p in enumerate(cases):
        if isinstance(p, ForcedModel):
            out[i] = p.environment_data()
    return out


def _by_index(batch: Any) -> list[np.ndarray]:
    out: list[np.ndarray] = [np.empty(0)] * L.NK
    for key, value in L.DEFINES.items():
        if key.startswith("AH_K_"):
            out[int(value)] = getattr(batch, key[5:])
    return out


def plant_fields(plants: Any, n: int) -> list[Any]:
    """The AhField pointers of the N plants (:func:`~.library.field_struct`; a PlantBatch: its field, shared;
    a TruthBatch: its plants' gravity)."""
    if hasattr(plants, "plants"):
        return plant_fields([p.base if isinstance(p, ForcedModel) else p for p in plants.plants], n)
    if hasattr(plants, "m") and np.ndim(plants.m) == 1:
        return [L.field_struct(plants)] * n
    return [L.field_struct(p) for p in plants]


def _cases(controller: HoveringController, plants: Any, k: np.ndarray, z0: np.ndarray,
           sensors: Sensors | None, env: np.ndarray | None = None) -> ctypes.Array:
    """The AhLoopCase array of the N cases (``env``: their environment data, which must outlive the array)."""
    N = z0.shape[0]
    ctl = L.controller_struct(controller)
    fields = plant_fields(plants, N)
    cases = (L.LoopCase * N)()
    for i in range(N):
        c = cases[i]
        c.k[:] = k[i].tolist()
        c.ctl = ctl
        c.field = fields[i]
        c.z0[:] = z0[i].tolist()
        if env is not None and np.isfinite(env[i, 0]):
            c.env = L.pointer(env[i])
        if sensors is not None:
            c.sensor = 1
            c.s[:] = sensors.data[i].tolist()
            if sensors.sigma is not None:
                c.sigma[:] = sensors.sigma.tolist()
            c.key = int(sensors.keys[i])
    return cases


def _checked(controller: HoveringController, k: np.ndarray, z0: np.ndarray, grid: Grid,
             sensors: Sensors | None) -> None:
    N = z0.shape[0]
    if z0.ndim != 2 or z0.shape[1] != 18:
        raise ValueError(f"z0: must have shape (N, 18), got {z0.shape}")
    if k.shape != (N, L.NK):
        raise ValueError(f"plants: need one per case ({N}), got {k.shape[0]}")
    if sensors is not None:
        if sensors.keys.size != N:
            raise ValueError(f"sensors: need one per case ({N}), got {sensors.keys.size}")
        if sensors.sigma is not None and not np.array_equal(np.asarray(sensors.sample_times), grid.t_land):
            raise ValueError("sensors: the compiled engine draws the noise per landing interval: the sample "
                             "times must be the landing grid")


def run_cases(controller: HoveringController, plants: Any, z0: np.ndarray, grid: Grid, options: RunOptions, *,
              sensors: Sensors | None = None, threads: int = 1, chunk_size: int | None = None,
              on_chunk: Callable[[slice, np.ndarray, np.ndarray], None] | None = None,
              on_progress: Callable[[int, int], None] | None = None) -> LoopRuns:
    """Run N closed-loop cases in C: the true plants ``plants``, the nominal ``controller``.

    Parameters
    ----------
    controller : HoveringController
        The nominal controller (its model, z_e, law, gains, actuator limits).
    plants : sequence of Model, or PlantBatch
        The true plant of each case.
    z0 : ndarray (N, 18)
        Initial states; the internal states start from the first measurement.
    grid, options
        Landing and recording grid; tolerances, budgets, method.
    sensors : Sensors, optional
        What the controller reads (core.sensing); None: the plant's state.
    threads : int
        Threads sharing the blocks of cases.
    chunk_size : int, optional
        Cases per C call (default: N / (4 threads), at most 64).
    on_chunk : callable, optional
        ``on_chunk(cases, Y, U)`` with the recorded rows of a finished block (called in this
        thread; the arrays are then dropped: memory stays bounded for large N).
    on_progress : callable, optional
        ``on_progress(cases_done, intervals_done)``, totals, about ten times a second.

    Returns
    -------
    LoopRuns
    """
    lib = L.library()
    if lib is None:
        raise RuntimeError("the compiled engine is not available (no C compiler): use the Python engine")
    wall0 = _time.perf_counter()
    z0 = np.ascontiguousarray(z0, dtype=float)
    k = plant_constants(plants)
    _checked(controller, k, z0, grid, sensors)
    N, ny = z0.shape[0], 20 + controller.n_states
    spec = options.spec(grid, ny)
    env = environment_data(plants)
    cases = _cases(controller, plants, k, z0, sensors, env)
    results = (L.LoopResult * N)()
    size = chunk_size or max(1, min(64, math.ceil(N / (4 * max(1, threads)))))
    blocks = [slice(a, min(N, a + size)) for a in range(0, N, size)]
    controls = [L.LoopControl() for _ in blocks]
    Y = U = None
    if on_chunk is None:
        Y, U = np.full((N, grid.n_out, ny), np.nan), np.full((N, grid.n_out, 6), np.nan)

    def work(b: int) -> tuple[slice, np.ndarray, np.ndarray]:
        sl = blocks[b]
        n = sl.stop - sl.start
        y = Y[sl] if Y is not None else np.full((n, grid.n_out, ny), np.nan)
        u = U[sl] if U is not None else np.full((n, grid.n_out, 6), np.nan)
        lib.ah_loop_run_batch(n, _at(cases, sl.start), ctypes.byref(spec), L.pointer(y), L.pointer(u),
                              _at(results, sl.start), ctypes.byref(controls[b]))
        return sl, y, u

    _drive(work, len(blocks), threads, controls, on_chunk, on_progress)
    return replace(_collect(results, ny, Y, U, _time.perf_counter() - wall0), stiff_method=STIFF_METHOD[options.method])


def _at(array: ctypes.Array, i: int) -> Any:
    """A pointer to element i of a ctypes array of structs."""
    return ctypes.cast(ctypes.addressof(array) + i * ctypes.sizeof(array._type_), ctypes.POINTER(array._type_))


def _drive(work: Callable[[int], tuple], n_blocks: int, threads: int, controls: Sequence[L.LoopControl],
           on_chunk: Callable | None, on_progress: Callable | None) -> None:
    """Run the blocks on the pool; this thread waits, relays Ctrl-C to the C loops, reports progress."""
    with ThreadPoolExecutor(max_workers=max(1, threads), thread_name_prefix="ah-loop") as pool:
        pending = {pool.submit(work, b) for b in range(n_blocks)}
        try:
            while pending:
                done, pending = wait(pending, timeout=0.1, return_when=FIRST_COMPLETED)
                if stop_requested():
                    for c in controls:
                        c.stop = 1
                for f in done:
                    sl, y, u = f.result()
                    if on_chunk is not None:
                        on_chunk(sl, y, u)
                if on_progress is not None:
                    on_progress(sum(c.cases for c in controls), sum(c.intervals for c in controls))
        finally:  # an error here (or a second Ctrl-C) stops the other blocks too
            for c in controls:
                c.stop = 1


def _collect(results: ctypes.Array, ny: int, Y: np.ndarray | None, U: np.ndarray | None, wall: float) -> LoopRuns:
    rs = list(results)
    return LoopRuns(
        code=np.array([r.status for r in rs], dtype=int),
        message=[r.message.decode(errors="replace") for r in rs],
        n_recorded=np.array([r.n_recorded for r in rs], dtype=int),
        t_reached=np.array([r.t_reached for r in rs]), h=np.array([r.h for r in rs]),
        y_final=np.array([r.y_final[:ny] for r in rs]).reshape(len(rs), ny),
        nfev=np.array([r.count.nfev for r in rs]), steps=np.array([r.count.naccept for r in rs]),
        rejected=np.array([r.count.nreject for r in rs]), jacobians=np.array([r.count.njev for r in rs]),
        method_time=np.array([list(r.method_time) for r in rs]).reshape(len(rs), 2),
        method_steps=np.array([list(r.method_steps) for r in rs]).reshape(len(rs), 2),
        switches=np.array([r.switches for r in rs]), t_first_stiff=np.array([r.t_first_stiff for r in rs]),
        Y=Y, U=U, wall_s=wall)
