"""The co-simulation master in C: a whole sampled run of the compiled components in one call.

:func:`run_coupled_compiled` is :func:`asteroid_hover.coupling.run_coupled` for a
:class:`~.components.CompiledPlant` and a :class:`~.components.CompiledController`: the
same schemes (zoh-gauss-seidel, zoh-jacobi with its initial values, predictor-corrector with
the exact rollback), the same component calls in the same order, so the same run bit for
bit, but all in C (``ah_coupled_run`` of ``codegen/c/ah_coupled.c``) instead of a dozen
ctypes calls and numpy operations per communication step.  The C writes the recorded points
and every input applied into numpy arrays; Python checks the arguments, turns a failure into
the :class:`~asteroid_hover.coupling.ComponentError` text the Python master gives, and
computes the effort integrals from the applied inputs (:func:`~.core.effort.held_effort`,
through :meth:`~asteroid_hover.coupling.CoupledRun.finished`).  The call runs on a worker
thread (ctypes releases the GIL); this thread shows the progress and relays Ctrl-C
(:func:`~asteroid_hover.coupling.stop_requested`: the C master stops before its next step).

Examples
--------
>>> from asteroid_hover.core.setup import Setup
>>> from asteroid_hover.io import PAPER_CONFIG
>>> setup = Setup.load(PAPER_CONFIG)
>>> ctrl = setup.controller("paper")
>>> plant = CompiledPlant(ctrl.model, setup.z0, ctrl.equilibrium)
>>> run = run_coupled_compiled(plant, CompiledController(ctrl), 100.0, 1.0, "predictor-corrector")
>>> run.status, run.t.shape, run.stats["rollbacks"]
('ok', (101,), 100)
"""

from __future__ import annotations

import ctypes
import time as _time
from typing import Any

import numpy as np

from ..core.components import checked_inputs, checked_measurement
from ..core.integrator import IntegrationError
from ..coupling import (COUPLINGS, NON_FINITE_PREDICTION, NON_FINITE_STATE, ComponentError, CoupledRun,
                        checked_jacobi_initial, communication_steps, progress_bar)
from . import library as L
from .components import CompiledController, CompiledPlant
from .loop import _drive

__all__ = ["SCHEMES", "run_coupled_compiled"]

#: The coupling schemes' codes in C (AH_SCHEME_* of ah_coupled.h).
SCHEMES = {name: L.COUPLED["AH_SCHEME_" + name.removeprefix("zoh-").replace("-", "_").upper()] for name in COUPLINGS}
_C = L.COUPLED


def _spec(coupling: str, step: float, n_steps: int, record_every: int, initial_z: np.ndarray | None,
          initial_u: np.ndarray | None) -> L.CoupledSpec:
    spec = L.CoupledSpec()
    spec.scheme, spec.h, spec.n_steps, spec.record_every = SCHEMES[coupling], float(step), n_steps, record_every
    if initial_z is not None:
        spec.have_initial_z, spec.initial_z[:] = 1, initial_z.tolist()
    if initial_u is not None:
        spec.have_initial_u, spec.initial_u[:] = 1, initial_u.tolist()
    return spec


def _error(plant: CompiledPlant, controller: CompiledController, r: L.CoupledResult) -> ComponentError:
    """The ComponentError of a failed run: the component's name and the reason as the Python master's."""
    failure, message = r.failure, r.message.decode(errors="replace")
    name = plant.name if failure in (_C["AH_FAIL_PLANT_STEP"], _C["AH_FAIL_PLANT_INPUTS"],
                                     _C["AH_FAIL_PLANT_STATE"], _C["AH_FAIL_PLANT_PREDICTION"]) else controller.name
    if failure == _C["AH_FAIL_PLANT_STEP"]:  # the integrator's code: IntegrationError.kind
        return ComponentError(name, r.failed_at, f"{IntegrationError.__name__}: {message}", L.STATUS_NAMES[r.cause])
    if failure == _C["AH_FAIL_PLANT_PREDICTION"]:
        reason = NON_FINITE_PREDICTION
    elif failure == _C["AH_FAIL_CONTROLLER_STEP"]:
        reason = f"{ValueError.__name__}: {message}"
    elif failure == _C["AH_FAIL_PLANT_STATE"]:
        reason = NON_FINITE_STATE
    else:  # non-finite inputs: in the words of the components' own checks
        plant_side = failure == _C["AH_FAIL_PLANT_INPUTS"]
        try:
            (checked_inputs if plant_side else checked_measurement)(np.array(r.bad[:6 if plant_side else 18]))
        except ValueError as exc:
            reason = f"{ValueError.__name__}: {exc}"
        else:
            raise RuntimeError(f"the C master failed on finite inputs {list(r.bad)} (failure {failure})")
    return ComponentError(name, r.failed_at, reason)


def run_coupled_compiled(plant: CompiledPlant, controller: CompiledController, t_end: float, step: float,
                         coupling: str = "predictor-corrector", record_every: int = 1, progress: bool = False,
                         jacobi_initial_u: np.ndarray | None = None,
                         jacobi_initial_z: np.ndarray | None = None) -> CoupledRun:
    """Run the closed loop of the compiled components from t = 0 to t_end in one C call.

    Parameters and result are those of :func:`asteroid_hover.coupling.run_coupled` (the same
    run bit for bit); the components are left as that master leaves them (the plant's C state
    and work counters, the controller's internal states and last inputs).

    Parameters
    ----------
    plant : CompiledPlant
    controller : CompiledController
    t_end, step : float
        Horizon and communication step [s]; t_end is rounded to whole steps.
    coupling : str
        One of :data:`~asteroid_hover.coupling.COUPLINGS`.
    record_every : int
        Record every n-th communication point (the effort integrals use every step).
    progress : bool
        Show a progress bar.
    jacobi_initial_u, jacobi_initial_z : ndarray, optional
        For ``zoh-jacobi``: the inputs of the plant and of the controller over the first step.

    Returns
    -------
    CoupledRun
    """
    if not (isinstance(plant, CompiledPlant) and isinstance(controller, CompiledController)):
        raise TypeError(f"the C master couples a CompiledPlant and a CompiledController, got {type(plant).__name__} "
                        f"and {type(controller).__name__} (coupling.run_coupled drives any components)")
    n_steps = communication_steps(coupling, t_end, step)
    if not (isinstance(record_every, (int, np.integer)) and record_every >= 1):
        raise ValueError(f"record_every: must be an integer >= 1, got {record_every!r}")
    spec = _spec(coupling, step, n_steps, int(record_every), *checked_jacobi_initial(jacobi_initial_z,
                                                                                   jacobi_initial_u))
    lib = L.library()
    rows = (n_steps - 1) // int(record_every) + 2
    T, Z, U, A = np.empty(rows), np.empty((rows, 18)), np.empty((rows, 6)), np.empty((n_steps, 6))
    zc = np.array(controller._z, dtype=float)
    res, control = L.CoupledResult(), L.LoopControl()
    wall0 = _time.perf_counter()

    def work(_: int) -> tuple[Any, None, None]:
        lib.ah_coupled_run(ctypes.byref(plant._p), ctypes.byref(controller._c), L.pointer(zc), ctypes.byref(spec),
                           *(L.pointer(a) for a in (T, Z, U, A)), ctypes.byref(res), ctypes.byref(control))
        return None, None, None

    bar = progress_bar(n_steps, progress, desc=f"cosim {coupling}")
    try:
        _drive(work, 1, 1, [control], None, lambda _cases, steps: bar.update(steps - bar.n))
    finally:
        bar.close()
    controller._z = zc
    if res.status == _C["AH_COUPLED_INVALID"]:
        raise ValueError(res.message.decode(errors="replace"))
    error = _error(plant, controller, res) if res.status == _C["AH_COUPLED_FAILED"] else None
    if error is not None and res.n_recorded == 0:
        raise error  # zoh-jacobi's first output failed: run_coupled raises there too
    n = res.n_recorded
    stats: dict[str, Any] = {"steps": res.steps, "plant_steps": res.plant_steps, "rollbacks": res.rollbacks,
                             "coupling": coupling, "step_s": step}
    return CoupledRun.finished(T[:n].copy(), Z[:n].copy(), U[:n].copy(), A[:res.steps], stats, wall0, error,
                               res.status == _C["AH_COUPLED_INTERRUPTED"])
