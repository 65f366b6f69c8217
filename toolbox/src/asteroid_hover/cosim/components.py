"""FMUs as co-simulation components (fmpy), and the mapping of a config to FMU parameters.

:class:`FMUPlant` and :class:`FMUController` give any FMI 2.0 or FMI 3.0 co-simulation
FMU with the project's variable names (``T[1]`` ... ``F[3]`` into the plant,
``Pi[1]`` ... ``P[3]`` out of it and into the controller) the component interface
of :func:`asteroid_hover.coupling.run_coupled`, so a user's own controller FMU
plugs in.  The hot calls go straight to the FMI functions with preallocated
ctypes arrays; every status is checked, and a failure raises
:class:`~.cosim.ComponentError` carrying the FMU's own log lines.

Examples
--------
>>> from asteroid_hover.core.fmu_parameters import plant_values  # doctest: +SKIP
>>> with FMUPlant("build/fmus/AsteroidSpacecraft.fmu", plant_values(setup)) as plant:  # doctest: +SKIP
...     plant.set_inputs([0.0] * 6); plant.do_step(0.0, 1.0); z = plant.read_outputs()
"""

from __future__ import annotations

import ctypes
import shutil
import tempfile
from pathlib import Path
from typing import Any, Mapping

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2Real, fmi2ValueReference)
from fmpy.fmi3 import FMU3Slave, fmi3Boolean, fmi3Float64

from ..core.components import INPUT_NAMES
from ..coupling import ComponentError
from ..core.dynamics import STATE_NAMES
from ..core.params import ParameterError
from ..io import StorageError

__all__ = ["FMUComponent", "FMUPlant", "FMUController"]

_STATUS = {0: "OK", 1: "Warning", 2: "Discard", 3: "Error", 4: "Fatal", 5: "Pending"}


#: The setter and getter names of each FMI version by the model description's type name.
_ACCESS = {2: {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean"},
           3: {"Float64": "Float64", "Int32": "Int32", "Boolean": "Boolean"}}
_CAST = {"Real": float, "Float64": float, "Integer": int, "Int32": int, "Boolean": bool}


class FMUComponent:
    """An instantiated, initialised FMI 2.0 or FMI 3.0 co-simulation FMU (fmpy), closed by :meth:`close`.

    Parameters
    ----------
    path : path-like
        The .fmu file.
    parameters : mapping
        Start values by variable name (Real, Integer or Boolean), set before initialisation.
    name : str
        Instance name (used in messages).
    """

    def __init__(self, path: str | Path, parameters: Mapping[str, Any] | None = None,
                 name: str | None = None, start_time: float = 0.0) -> None:
        self.path = Path(path)
        self.name = name or self.path.stem
        self.log: list[str] = []
        self.calls = 0
        self.fmu = None
        self._unzipdir = None
        md = read_model_description(str(self.path))
        self.fmi_version = int(md.fmiVersion.split(".")[0])
        if self.fmi_version not in _ACCESS:
            raise ParameterError(f"{self.path.name}: FMI {md.fmiVersion} is not supported (FMI 2.0 and 3.0 are)")
        if md.coSimulation is None:
            raise ParameterError(f"{self.path.name}: not a co-simulation FMU")
        self.variables = {v.name: v for v in md.modelVariables}
        unzipdir = tempfile.mkdtemp(prefix=f"asteroid_hover_{self.path.stem}_")
        try:
            self._unzipdir = extract(str(self.path), unzipdir=unzipdir)
        except OSError as exc:  # the temporary folder full: nothing half-extracted is left
            shutil.rmtree(unzipdir, ignore_errors=True)
            raise StorageError(unzipdir, exc, hint=f"extracting {self.path.name} into the temporary folder") from exc
        try:
            if self.fmi_version == 2:
                self.fmu = FMU2Slave(guid=md.guid, unzipDirectory=self._unzipdir,
                                     modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
                self._callbacks = self._make_callbacks()
                self.fmu.instantiate(callbacks=self._callbacks, loggingOn=True)
                self._call("setupExperiment", self.fmu.setupExperiment, startTime=start_time)
                self._call("enterInitializationMode", self.fmu.enterInitializationMode)
            else:
                self.fmu = FMU3Slave(guid=md.guid, unzipDirectory=self._unzipdir,
                                     modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
                self.fmu.instantiate(loggingOn=True, logMessage=self._log_message)
                self._call("enterInitializationMode", self.fmu.enterInitializationMode, startTime=start_time)
            for key, value in (parameters or {}).items():
                self.set_value(key, value)
            self._call("exitInitializationMode", self.fmu.exitInitializationMode)
        except BaseException:
            self.close()
            raise
        self._step_out = [fmi3Boolean(), fmi3Boolean(), fmi3Boolean(), fmi3Float64()]  # FMI 3.0 doStep's

    # ------------------------------------------------------------ plumbing
    def _make_callbacks(self) -> fmi2CallbackFunctions:
        def logger(env, instance, status, category, message):  # noqa: ANN001
            text = message.decode("utf-8", "replace") if message else ""
            self.log.append(f"[{_STATUS.get(status, status)}] {text}")

        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(logger)
        libc = ctypes.CDLL(None)
        libc.calloc.restype = ctypes.c_void_p
        self._calloc = fmi2CallbackAllocateMemoryTYPE(lambda n, size: libc.calloc(n, size))
        self._free = fmi2CallbackFreeMemoryTYPE(lambda ptr: libc.free(ctypes.c_void_p(ptr)))
        cb.allocateMemory, cb.freeMemory = self._calloc, self._free
        return cb

    def _log_message(self, env, status, category, message):  # noqa: ANN001 (fmpy's FMI 3.0 callback)
        text = message.decode("utf-8", "replace") if message else ""
        self.log.append(f"[{_STATUS.get(status, status)}] {text}")

    def _call(self, what: str, fn: Any, *args: Any, t: float = 0.0, **kwargs: Any) -> Any:
        self.calls += 1
        seen = len(self.log)
        try:
            out = fn(*args, **kwargs)
        except FMICallException as exc:
            status = _STATUS.get(getattr(exc, "status", None), "error")
            detail = "; ".join(self.log[-3:]) or "no log message"
            raise ComponentError(self.name, t, f"{what} returned {status}: {detail}") from None
        # An error the FMU logged is an error of the call, whatever status it returned: pythonfmu
        # returns OK from setFMUstate and the setters even when the slave refused them.
        faults = [m for m in self.log[seen:] if m.startswith(("[Error]", "[Fatal]"))]
        if faults:
            raise ComponentError(self.name, t, f"{what} returned OK but logged an error: {'; '.join(faults[-3:])}")
        return out

    def vr(self, names: tuple[str, ...] | list[str]) -> ctypes.Array:
        """Preallocated array of value references for ``names``."""
        missing = [n for n in names if n not in self.variables]
        if missing:
            raise ComponentError(self.name, 0.0, f"the FMU has no variable {missing[0]!r}")
        return (fmi2ValueReference * len(names))(*(self.variables[n].valueReference for n in names))

    def set_value(self, name: str, value: Any) -> None:
        """Set one variable by name, with the FMI type it has."""
        if name not in self.variables:
            raise ParameterError(f"{name}: {self.path.name} has no such variable")
        v = self.variables[name]
        kind = _ACCESS[self.fmi_version].get(v.type)
        if kind is None:
            raise ParameterError(f"{name}: variables of type {v.type} are not supported")
        self._call(f"set {name}", getattr(self.fmu, f"set{kind}"), [v.valueReference], [_CAST[v.type](value)])

    # ------------------------------------------------------------ the hot calls, preallocated
    def _set_reals(self, what: str, vr: ctypes.Array, values: ctypes.Array, t: float = 0.0) -> None:
        n = len(vr)
        if self.fmi_version == 2:
            self._call(what, self.fmu.fmi2SetReal, self.fmu.component, vr, n, values, t=t)
        else:
            self._call(what, self.fmu.fmi3SetFloat64, self.fmu.component, vr, n, values, n, t=t)

    def _get_reals(self, what: str, vr: ctypes.Array, values: ctypes.Array, t: float = 0.0) -> None:
        n = len(vr)
        if self.fmi_version == 2:
            self._call(what, self.fmu.fmi2GetReal, self.fmu.component, vr, n, values, t=t)
        else:
            self._call(what, self.fmu.fmi3GetFloat64, self.fmu.component, vr, n, values, n, t=t)

    def do_step(self, t: float, h: float) -> None:
        if self.fmi_version == 2:
            self._call("doStep", self.fmu.fmi2DoStep, self.fmu.component, t, h, 1, t=t)
        else:
            self._call("doStep", self.fmu.fmi3DoStep, self.fmu.component, t, h, fmi3Boolean(True),
                       *(ctypes.byref(x) for x in self._step_out), t=t)

    def close(self) -> None:
        """Terminate, free the instance and remove the extracted folder (safe to call twice)."""
        if self.fmu is not None:
            try:
                self.fmu.terminate()
            except Exception:  # an FMU in an error state may refuse; free it anyway
                pass
            try:
                self.fmu.freeInstance()
            except Exception:
                pass
            try:
                self.fmu.freeLibrary()
            except Exception:
                pass
            self.fmu = None
        if self._unzipdir is not None:
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            self._unzipdir = None

    def __enter__(self) -> "FMUComponent":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()


class FMUPlant(FMUComponent):
    """A plant FMU: inputs ``T[1..3]``, ``F[1..3]``, outputs the 18 state components."""

    def __init__(self, path: str | Path, parameters: Mapping[str, Any] | None = None,
                 name: str = "plant", start_time: float = 0.0) -> None:
        super().__init__(path, parameters, name, start_time)
        self._vr_u = self.vr(INPUT_NAMES)
        self._vr_z = self.vr(STATE_NAMES)
        self._u = (fmi2Real * 6)()
        self._z = (fmi2Real * 18)()
        self._saved: Any = None

    def set_inputs(self, u: np.ndarray) -> None:
        self._u[:] = [float(x) for x in u]
        self._set_reals("setReal(T, F)", self._vr_u, self._u)

    def read_outputs(self) -> np.ndarray:
        self._get_reals("getReal(state)", self._vr_z, self._z)
        return np.array(self._z[:])

    def get_state(self) -> Any:
        """getFMUstate.  One saved state is kept alive: taking a new one frees the last."""
        self._free_saved()
        get = self.fmu.getFMUstate if self.fmi_version == 2 else self.fmu.getFMUState
        self._saved = self._call("getFMUstate", get)
        return self._saved

    def set_state(self, state: Any) -> None:
        self._call("setFMUstate", self.fmu.setFMUstate if self.fmi_version == 2 else self.fmu.setFMUState, state)

    def _free_saved(self) -> None:
        if self._saved is not None:
            free = self.fmu.freeFMUstate if self.fmi_version == 2 else self.fmu.freeFMUState
            self._call("freeFMUstate", free, self._saved)
            self._saved = None

    def close(self) -> None:
        if self.fmu is not None and getattr(self, "_saved", None) is not None:
            try:
                self._free_saved()
            except ComponentError:
                pass
        super().close()


class FMUController(FMUComponent):
    """A controller FMU: inputs the 18 state components, outputs ``T[1..3]``, ``F[1..3]``."""

    def __init__(self, path: str | Path, parameters: Mapping[str, Any] | None = None,
                 name: str = "controller", start_time: float = 0.0) -> None:
        super().__init__(path, parameters, name, start_time)
        self._vr_z = self.vr(STATE_NAMES)
        self._vr_u = self.vr(INPUT_NAMES)
        self._z = (fmi2Real * 18)()
        self._u = (fmi2Real * 6)()

    def set_inputs(self, z: np.ndarray) -> None:
        self._z[:] = [float(x) for x in z]
        self._set_reals("setReal(state)", self._vr_z, self._z)

    def read_outputs(self, t: float) -> np.ndarray:
        self._get_reals("getReal(T, F)", self._vr_u, self._u, t=t)
        return np.array(self._u[:])
