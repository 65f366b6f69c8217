"""Co-simulation master: couples a plant and a controller at a communication step h.

The coupling algorithm is written once and drives components through a small
interface, so the same code runs the FMUs (through fmpy) and the package's
in-process components (for the compiled components its C twin,
:func:`asteroid_hover.compiled.coupled.run_coupled_compiled`, makes the same calls in one
C call and shares the argument checks and :meth:`CoupledRun.finished` here):

plant
    ``set_inputs(u)``, ``do_step(t, h)``, ``read_outputs() -> z``,
    ``get_state()``, ``set_state(s)`` (rollback)
controller
    ``set_inputs(z)``, ``read_outputs(t) -> u``, ``do_step(t, h)``

Coupling schemes
----------------
``zoh-gauss-seidel``
    u_k = K(z_k) held over [t_k, t_k + h].  First order; acts like a delay of
    h/2 and pumps energy into the undamped modes of potential shaping (growth
    rate about omega^2 h / 4 for a mode of frequency omega).
``zoh-jacobi``
    Both components step from the values exchanged at the previous
    communication point, as SSP engines do (fmpy's SSP runner, libcosim): the
    plant holds u_k = K(t_k, z_{k-1}) over [t_k, t_k + h], the controller's
    output read after its own step.  First order, a delay of 3h/2: pumps energy
    about three times faster.  ``jacobi_initial_z`` / ``jacobi_initial_u`` set
    the values the components see over the first step (default z_0 and
    K(0, z_0), libcosim's initial-value propagation; fmpy's SSP runner starts
    every connector at 0).
``predictor-corrector``
    Save the plant state; step with u_k; read the predicted z; u_p = K(z_p);
    restore; step again with the constant (u_k + u_p)/2.  Second order
    (trapezoidal in the input), neutral for undamped modes up to round-off with a
    small numerical damping growing like h^3; two plant steps per communication
    step.  Needs ``getFMUstate``/``setFMUstate``.
"""

from __future__ import annotations

import signal
import threading
import time as _time
from contextlib import contextmanager
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Iterator, Protocol

import numpy as np

from .core.components import checked_inputs, checked_measurement
from .core.effort import held_effort
from .core.integrator import IntegrationError
# The scheme names live with the scenarios (bundled into the FMUs, unlike this master).
from .core.scenarios import COUPLINGS

if TYPE_CHECKING:
    from tqdm import tqdm

__all__ = ["COUPLINGS", "ComponentError", "CoupledRun", "run_coupled", "communication_steps", "checked_jacobi_initial",
           "progress_bar", "NON_FINITE_STATE", "NON_FINITE_PREDICTION", "interruptible", "stop_requested"]

_STOP = threading.Event()
#: Why a plant's step failed when it returned a non-finite state (the master's own check).
NON_FINITE_STATE = "non-finite state returned"
#: Why the predictor-corrector's prediction failed when the plant's predicted state is not finite.
NON_FINITE_PREDICTION = "non-finite predicted state z_pred returned (the prediction must be finite)"


@contextmanager
def interruptible() -> Iterator[threading.Event]:
    """Within this block Ctrl-C (SIGINT) asks the running loop to stop instead of raising.

    The simulation loops (:func:`run_coupled`, the continuous simulator) poll
    :func:`stop_requested` once per step and end with status ``"interrupted"``, keeping
    what is done.  Raising KeyboardInterrupt at an arbitrary bytecode would also raise it
    inside an FMU's Python code, which pythonfmu turns into fmi2Fatal and a crash at
    teardown.  A second Ctrl-C raises KeyboardInterrupt as usual.  Outside the main
    thread this does nothing.
    """
    if threading.current_thread() is not threading.main_thread():
        yield _STOP
        return

    def handler(signum: int, frame: Any) -> None:
        if _STOP.is_set():
            raise KeyboardInterrupt
        _STOP.set()

    _STOP.clear()
    previous = signal.signal(signal.SIGINT, handler)
    try:
        yield _STOP
    finally:
        signal.signal(signal.SIGINT, previous)
        _STOP.clear()


def stop_requested() -> bool:
    """Has Ctrl-C been pressed inside :func:`interruptible`?"""
    return _STOP.is_set()


class ComponentError(RuntimeError):
    """A component failed; says which one, at which communication point, and why.

    ``cause`` is the :attr:`~.core.integrator.IntegrationError.kind` of the component's
    IntegrationError ("collapse", "budget", "non-finite"), None for any other failure.
    """

    def __init__(self, component: str, t: float, reason: str, cause: str | None = None) -> None:
        super().__init__(f"{component} failed at t = {t:.9g} s: {reason}")
        self.component, self.t, self.reason, self.cause = component, t, reason, cause


class Plant(Protocol):
    name: str

    def set_inputs(self, u: np.ndarray) -> None: ...
    def do_step(self, t: float, h: float) -> None: ...
    def read_outputs(self) -> np.ndarray: ...
    def get_state(self) -> Any: ...
    def set_state(self, state: Any) -> None: ...


class Controller(Protocol):
    name: str

    def set_inputs(self, z: np.ndarray) -> None: ...
    def read_outputs(self, t: float) -> np.ndarray: ...
    def do_step(self, t: float, h: float) -> None: ...


@dataclass
class CoupledRun:
    """Raw output of :func:`run_coupled`: samples, effort integrals, run statistics."""

    t: np.ndarray
    z: np.ndarray
    u: np.ndarray
    status: str = "ok"
    message: str = ""
    stats: dict[str, Any] = field(default_factory=dict)
    #: The failing component's :attr:`ComponentError.cause` (None: none, or not an integration failure).
    cause: str | None = None

    @classmethod
    def finished(cls, t: np.ndarray, z: np.ndarray, u: np.ndarray, applied: np.ndarray, stats: dict[str, Any],
                 wall0: float, error: ComponentError | None = None, interrupted: bool = False) -> "CoupledRun":
        """A master's run from its recorded points (at least one) and every input applied.

        Parameters
        ----------
        t, z, u : ndarray (n,), (n, 18), (n, 6)
            The recorded communication points: time, plant outputs, input held from there.
        applied : ndarray (steps, 6)
            Every input held, one per communication step done (the effort integrals).
        stats : dict
            The master's counters (``steps``, ``plant_steps``, ``rollbacks``, ``coupling``,
            ``step_s``); the effort figures of :func:`~.core.effort.held_effort`, ``wall_s``
            and, on a failure, ``failed_component`` and ``failed_at_s`` are added.
        wall0 : float
            ``time.perf_counter()`` at the start.
        error : ComponentError, optional
            What ended the run (status "incomplete", its text the message).
        interrupted : bool
            Ctrl-C ended it (status "interrupted").
        """
        status, message, cause = "ok", "", None
        if error is not None:
            status, message, cause = "incomplete", str(error), error.cause
            stats["failed_component"], stats["failed_at_s"] = error.component, error.t
        elif interrupted:
            status, message = "interrupted", f"interrupted (Ctrl-C) at t = {t[-1]:g} s"
        stats.update(held_effort(applied, stats["step_s"]))
        stats["wall_s"] = _time.perf_counter() - wall0
        return cls(t, z, u, status, message, stats, cause)


def communication_steps(coupling: str, t_end: float, step: float) -> int:
    """The number of communication steps of size ``step`` over [0, t_end] (at least one; ValueError
    for an unknown ``coupling`` or a step that is not a finite number > 0)."""
    if coupling not in COUPLINGS:
        raise ValueError(f"coupling: must be one of {COUPLINGS}, got {coupling!r}")
    if not (step > 0 and np.isfinite(step)):
        raise ValueError(f"step: must be a finite number > 0, got {step}")
    return max(1, int(round(t_end / step)))


def checked_jacobi_initial(initial_z: Any, initial_u: Any) -> tuple[np.ndarray | None, np.ndarray | None]:
    """``jacobi_initial_z`` (18 finite numbers) and ``jacobi_initial_u`` (6), or None (ValueError naming the field)."""
    out = []
    for name, value, check in (("jacobi_initial_z", initial_z, checked_measurement),
                               ("jacobi_initial_u", initial_u, checked_inputs)):
        try:
            out.append(None if value is None else np.array(check(value)))
        except ValueError as exc:
            raise ValueError(f"{name}: {exc}") from None
    return out[0], out[1]


def progress_bar(total: int, progress: bool, *, desc: str, unit: str = "step", **options: Any) -> tqdm:
    """The one progress bar of every run and study: tqdm on stderr, shown after 1 s when ``progress``
    is on and stderr is a terminal (a log file or a pipe gets no bar); ``options`` go to tqdm."""
    from tqdm.auto import tqdm  # here: the command line's start does not import it

    return tqdm(total=total, disable=None if progress else True, delay=1.0, unit=unit, desc=desc, **options)


def _guard(name: str, t: float, fn: Any, *args: Any) -> Any:
    try:
        return fn(*args)
    except ComponentError:
        raise
    except Exception as exc:  # any failure of a component ends the run cleanly
        cause = exc.kind if isinstance(exc, IntegrationError) else None
        raise ComponentError(name, t, f"{type(exc).__name__}: {exc}", cause) from exc


# Each coupling scheme is two moves around the shared plant step of run_coupled:
# ``input(t, z)``, the input u the plant holds over [t, t + h] (the controller fed and
# read as the scheme says), and ``after_plant_step(t)``, what the controller does once
# the plant has stepped.

class _GaussSeidel:
    """zoh-gauss-seidel: u_k = K(t_k, z_k), then the controller steps."""

    def __init__(self, controller: Controller, h: float) -> None:
        self.controller, self.h = controller, h

    def input(self, t: float, z: np.ndarray) -> np.ndarray:
        c = self.controller
        _guard(c.name, t, c.set_inputs, z)
        return _guard(c.name, t, c.read_outputs, t)

    def after_plant_step(self, t: float) -> None:
        _guard(self.controller.name, t, self.controller.do_step, t, self.h)


class _Jacobi(_GaussSeidel):
    """zoh-jacobi: both components step from the values of the previous point."""

    def __init__(self, controller: Controller, h: float, z0: np.ndarray,
                 initial_z: np.ndarray | None, initial_u: np.ndarray | None) -> None:
        # initial_z, initial_u: float arrays from checked_jacobi_initial, or None
        super().__init__(controller, h)
        self.first_z = initial_z
        self.u_prev = super().input(0.0, z0 if initial_z is None else initial_z) if initial_u is None else initial_u

    def input(self, t: float, z: np.ndarray) -> np.ndarray:
        # The controller sees the plant's outputs of the previous point (z_in = z_k, not
        # yet advanced), over the first step jacobi_initial_z if given.
        z_in = z if self.first_z is None else self.first_z
        self.first_z = None
        _guard(self.controller.name, t, self.controller.set_inputs, z_in)
        return self.u_prev

    def after_plant_step(self, t: float) -> None:
        super().after_plant_step(t)
        # the controller's output at t + h, from its input z_in
        self.u_prev = _guard(self.controller.name, t + self.h, self.controller.read_outputs, t + self.h)


class _PredictorCorrector(_GaussSeidel):
    """predictor-corrector: predict with u_k, roll back, hold (u_k + K(t_k + h, z_pred)) / 2."""

    def __init__(self, plant: Plant, controller: Controller, h: float, stats: dict[str, Any]) -> None:
        super().__init__(controller, h)
        self.plant, self.stats = plant, stats

    def input(self, t: float, z: np.ndarray) -> np.ndarray:
        p, c, h = self.plant, self.controller, self.h
        u = super().input(t, z)
        saved = _guard(p.name, t, p.get_state)
        _guard(p.name, t, p.set_inputs, u)
        _guard(p.name, t, p.do_step, t, h)
        z_pred = _guard(p.name, t, p.read_outputs)
        if not np.all(np.isfinite(z_pred)):
            raise ComponentError(p.name, t, NON_FINITE_PREDICTION)
        # The controller moves to t + h first: its output there is the corrector's.
        _guard(c.name, t, c.do_step, t, h)
        _guard(c.name, t + h, c.set_inputs, z_pred)
        u_pred = _guard(c.name, t + h, c.read_outputs, t + h)
        _guard(p.name, t, p.set_state, saved)
        self.stats["plant_steps"] += 1
        self.stats["rollbacks"] += 1
        return 0.5 * (u + u_pred)

    def after_plant_step(self, t: float) -> None:
        pass  # the controller stepped in the prediction


def run_coupled(plant: Plant, controller: Controller, t_end: float, step: float,
                coupling: str = "predictor-corrector", record_every: int = 1,
                progress: bool = False, jacobi_initial_u: np.ndarray | None = None,
                jacobi_initial_z: np.ndarray | None = None) -> CoupledRun:
    """Run the closed loop from t = 0 to t_end with communication step ``step``.

    Parameters
    ----------
    plant, controller
        Components (FMU adapters or in-process objects).
    t_end, step : float
        Horizon and communication step [s]; t_end is rounded to whole steps.
    coupling : str
        One of :data:`COUPLINGS`.
    record_every : int
        Record every n-th communication point (the effort integrals use every step).
    progress : bool
        Show a progress bar.
    jacobi_initial_u : ndarray, optional
        For ``zoh-jacobi``: the plant's input over the first step (default: the
        controller's output at t = 0 for ``jacobi_initial_z``).
    jacobi_initial_z : ndarray, optional
        For ``zoh-jacobi``: the controller's input over the first step (default: the
        plant's initial outputs z_0).  fmpy's SSP runner: zeros for both.  Both must be
        finite (ValueError naming the field).

    Returns
    -------
    CoupledRun
        With ``status`` "ok", or "incomplete" and a ``message`` naming the failing
        component and time; the samples up to the last good step are kept.  The
        ``stats`` hold the effort figures of :func:`~.core.effort.held_effort`.

    Raises
    ------
    ComponentError
        When a component fails before the first communication point (z_0, or zoh-jacobi's first
        input): there is nothing to keep.
    ValueError
        For an unknown ``coupling``, a bad ``step`` or bad Jacobi initial values (naming the field).
    """
    n_steps = communication_steps(coupling, t_end, step)
    jacobi_initial_z, jacobi_initial_u = checked_jacobi_initial(jacobi_initial_z, jacobi_initial_u)
    times, states, controls, applied = [], [], [], []
    stats: dict[str, Any] = {"steps": 0, "plant_steps": 0, "rollbacks": 0, "coupling": coupling, "step_s": step}
    error, interrupted = None, False
    wall0 = _time.perf_counter()
    t = 0.0
    z = _guard(plant.name, t, plant.read_outputs)
    if coupling == "zoh-jacobi":
        scheme = _Jacobi(controller, step, z, jacobi_initial_z, jacobi_initial_u)
    elif coupling == "predictor-corrector":
        scheme = _PredictorCorrector(plant, controller, step, stats)
    else:
        scheme = _GaussSeidel(controller, step)
    bar = progress_bar(n_steps, progress, desc=f"cosim {coupling}")
    try:
        for k in range(n_steps):
            t = k * step
            if _STOP.is_set():
                raise KeyboardInterrupt
            u = scheme.input(t, z)
            if k % record_every == 0:
                times.append(t)
                states.append(z)
                controls.append(u)
            _guard(plant.name, t, plant.set_inputs, u)
            _guard(plant.name, t, plant.do_step, t, step)
            scheme.after_plant_step(t)
            z_new = _guard(plant.name, t, plant.read_outputs)
            if not np.all(np.isfinite(z_new)):  # z stays the last good point
                raise ComponentError(plant.name, t, NON_FINITE_STATE)
            z = z_new
            applied.append(u)
            stats["plant_steps"] += 1
            stats["steps"] += 1
            bar.update(1)
        t = n_steps * step
        times.append(t)
        states.append(z)
        controls.append(u)
    except ComponentError as exc:
        if times and times[-1] < t:  # keep the last good communication point
            times.append(t)
            states.append(z)
            controls.append(controls[-1])
        error = exc
    except KeyboardInterrupt:  # Ctrl-C: keep the communication points done
        interrupted = True
    finally:
        bar.close()
    if not times:
        times, states, controls = [0.0], [z], [np.zeros(6)]
    return CoupledRun.finished(np.array(times), np.array(states), np.array(controls),
                               np.array(applied).reshape(-1, 6), stats, wall0, error, interrupted)
