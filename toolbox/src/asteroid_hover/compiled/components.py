"""The plant and the controller in C as co-simulation components (the sampled mode, compiled).

They satisfy the component interface of :func:`asteroid_hover.coupling.run_coupled`, as
:class:`~asteroid_hover.core.components.PlantComponent` and
:class:`~asteroid_hover.core.components.ControllerComponent` do, so that the Python
master couples them with every scheme (zoh-gauss-seidel, zoh-jacobi, predictor-corrector
with exact rollback); :func:`~.coupled.run_coupled_compiled` runs the same master in C on
their structs (one call for a whole run).  The plant's communication step is ``ah_plant_step`` (the DOP853 of
the native FMUs, the same budget as PlantComponent.do_step); its state is the C struct,
copied whole by :meth:`CompiledPlant.get_state` (a rollback replays bit for bit).  The
controller runs the generated law and, for the robust law, the RK4 step of its internal
states (``ah_controller_step``).
"""

from __future__ import annotations

import ctypes
import math

import numpy as np

from ..core.components import STATE_SCALE, checked_inputs, checked_measurement, checked_state
from ..core.controllers import HoveringController
from ..core.dynamics import Model
from ..core.equilibrium import Equilibrium
from ..core.integrator import IntegrationError
from . import library as L

__all__ = ["CompiledPlant", "CompiledController"]


def _library() -> ctypes.CDLL:
    lib = L.library()
    if lib is None:
        raise RuntimeError("the compiled engine is not available (no C compiler): use the Python components")
    return lib


class CompiledPlant:
    """Eq 9 with the inputs held, stepped in C (the plant interface of run_coupled).

    Parameters are those of :class:`~asteroid_hover.core.components.PlantComponent`.
    """

    name = "plant (compiled)"

    def __init__(self, model: Model, z0: np.ndarray, equilibrium: Equilibrium, rtol: float = 1e-10,
                 max_step: float = math.inf, min_step: float = 1e-9) -> None:
        self._lib = _library()
        p = L.Plant()
        p.ref.k[:] = L.model_constants(model).tolist()
        p.ref.R_e = float(equilibrium.R_e)
        p.ref.z_e[:] = np.asarray(equilibrium.z_e, dtype=float).tolist()
        p.ode.rtol, p.ode.max_step, p.ode.min_step, p.ode.h = float(rtol), float(max_step), float(min_step), math.nan
        p.ode.atol[:18] = (rtol * STATE_SCALE).tolist()
        p.z[:] = checked_state(z0).tolist()
        p.field = L.field_struct(model)   # eq 7's (NULL) or the model's truth field
        self._p = p
        self._msg = ctypes.create_string_buffer(L.MSG)

    @property
    def nfev(self) -> int:
        """Right-hand-side evaluations so far (a statistic: not rolled back)."""
        return int(self._p.count.nfev)

    def set_inputs(self, u: np.ndarray) -> None:
        """Hold u = [T, F] (body frame, N m and N) over the next step."""
        self._p.u[:] = checked_inputs(u).tolist()

    def do_step(self, t: float, h: float) -> None:
        """Integrate over [t, t + h] with the held inputs (IntegrationError on failure, state kept)."""
        code = self._lib.ah_plant_step(ctypes.byref(self._p), t, h, self._msg, L.MSG)
        if code != 0:
            raise IntegrationError(self._msg.value.decode(errors="replace"), L.STATUS_NAMES[code])

    def read_outputs(self) -> np.ndarray:
        """The coupling outputs: the state z (a copy)."""
        return np.array(self._p.z)

    def get_state(self) -> bytes:
        """The whole C state (time, z, inputs, integrator) as bytes: :meth:`set_state` replays bit for bit."""
        return bytes(self._p)

    def set_state(self, state: bytes) -> None:
        """Restore :meth:`get_state`; the work counters keep counting (statistics, not state)."""
        count = L.Counters.from_buffer_copy(self._p.count)
        ctypes.memmove(ctypes.byref(self._p), state, ctypes.sizeof(L.Plant))
        self._p.count = count


class CompiledController:
    """The nominal controller in C (the controller interface of run_coupled).

    As :class:`~asteroid_hover.core.components.ControllerComponent`: the outputs at t are the
    law at the inputs set at t and the internal states, which start from the first
    measurement and are integrated over each step with the inputs held.
    """

    name = "controller (compiled)"

    def __init__(self, controller: HoveringController) -> None:
        self._lib = _library()
        self.controller = controller
        self._c = L.controller_struct(controller)
        self._z = np.ascontiguousarray(controller.equilibrium.z_e, dtype=float).copy()
        self._msg = ctypes.create_string_buffer(L.MSG)

    def set_inputs(self, z: np.ndarray) -> None:
        self._z = np.ascontiguousarray(checked_measurement(z))

    def read_outputs(self, t: float) -> np.ndarray:
        """u = [T, F] at time t for the current inputs and internal states."""
        u = np.empty(6)
        self._lib.ah_controller_output(ctypes.byref(self._c), t, L.pointer(self._z), L.pointer(u))
        return u

    def do_step(self, t: float, h: float) -> None:
        """Integrate the internal states over [t, t + h] with the inputs held (none: nothing to do)."""
        if self._lib.ah_controller_step(ctypes.byref(self._c), t, h, L.pointer(self._z), self._msg, L.MSG) != 0:
            raise ValueError(self._msg.value.decode(errors="replace"))
