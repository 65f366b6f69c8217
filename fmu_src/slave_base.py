"""What the two FMU slaves of ``fmu_src/`` share (bundled into both FMUs).

The slaves (``asteroid_spacecraft.py``, ``hovering_controller.py``) are thin
pythonfmu 0.7.0 wrappers over :mod:`asteroid_hover.core.components`.  This module
holds their common part:

* :class:`TypedReal` / :class:`TypedInteger`: variables with the extra XML
  attributes (declaredType, min, max, nominal) that :mod:`asteroid_hover.fmu.build`
  post-processes (it also writes the ModelStructure, from the dependency data
  generated with the native FMUs' C: one source for both kinds);
* :class:`SlaveBase`: parameters fixed after initialisation, the asteroid,
  spacecraft and equilibrium parameters both slaves take, building the component
  lazily with failures recorded (never raised: pythonfmu turns an exception into
  fmi2Fatal), and table-driven ``get_real`` / ``set_real``;
* :func:`finalize_python_before_library_teardown`: the exit-order fix for pythonfmu's
  library teardown, in every host (see the function).

**No entry point raises.**  pythonfmu 0.7.0 turns an exception into fmi2Fatal (and then
frees the instance twice), and from Python it can return only fmi2OK for every call
but ``doStep``, which may also return fmi2Discard (``do_step`` returning False).  So
:class:`SlaveBase` owns every FMI entry point, validates what the host passes before
touching the instance, and reports a fault the closest way pythonfmu allows: a log
line with status Error naming the call, the call ignored (the instance unchanged), and
fmi2Discard for ``doStep``.  A variable that has no finite value (an invalid parameter
set, a control law that overflows) reads as 0 with such a log line, and the next
``doStep`` is discarded: a non-finite number never leaves the FMU with an OK status.

The build copies it into each FMU's bundle, beside the modules of
:mod:`asteroid_hover.core`, so its relative imports (``from . import dynamics``) name
the FMU's own copy of the core.  It imports pythonfmu, which every FMU carries in
``resources/pythonfmu``; nothing in the package imports it.
"""

from __future__ import annotations

import ctypes
import json
import math
import sys
import traceback
from pathlib import Path
from typing import Any, Callable

from pythonfmu import Boolean, Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real, String
from pythonfmu.enums import Fmi2Status

from . import params
from .setup import Setup

__all__ = ["PHASE_INSTANTIATED", "PHASE_INITIALISATION", "PHASE_STEPPING", "PHASE_TERMINATED", "STATE_DOC",
           "TypedReal", "TypedInteger", "SlaveBase", "finalize_python_before_library_teardown"]

PHASE_INSTANTIATED, PHASE_INITIALISATION, PHASE_STEPPING = "instantiated", "initialisation", "stepping"
PHASE_TERMINATED = "terminated"
PHASES = (PHASE_INSTANTIATED, PHASE_INITIALISATION, PHASE_STEPPING, PHASE_TERMINATED)
#: What each variable type reads as when it cannot be read (unknown reference, wrong type).
_FALLBACK = {Real: 0.0, Integer: 0, Boolean: False, String: ""}
_TYPE_NAMES = {Real: "a Real", Integer: "an Integer", Boolean: "a Boolean", String: "a String"}
#: What setFMUstate says of a state it did not hand out (the native FMUs' words).
FOREIGN_STATE = "not an FMU state of this instance (freed, or from another instance or FMU)"

#: State block -> (declaredType, description) of the 18 state variables.
STATE_DOC = {
    "Pi": ("AngularMomentum", "angular momentum Pi, body frame"),
    "alpha": ("DirectionCosine", "asteroid axis u (alpha) in the body frame"),
    "beta": ("DirectionCosine", "asteroid axis v (beta) in the body frame"),
    "gamma": ("DirectionCosine", "asteroid axis w (gamma, rotation axis) in the body frame"),
    "R": ("Position", "position R of the spacecraft relative to the asteroid centre, body frame"),
    "P": ("Momentum", "linear momentum P, body frame"),
}

_KEEP: list[ctypes.CDLL] = []


class _Typed:
    """Extra XML attributes on a pythonfmu variable: declaredType, min, max, nominal."""

    extra: dict[str, Any]

    def _extra_xml(self, node):
        child = node[0]
        for key, value in self.extra.items():
            if value is not None:
                child.set(key, value if isinstance(value, str) else f"{value:.16g}")
        return node


class TypedReal(_Typed, Real):
    """A pythonfmu ``Real`` with a declared type, bounds and an exact start value."""

    def __init__(self, name, declared_type, min=None, max=None, nominal=None, **kwargs):
        super().__init__(name, **kwargs)
        self.extra = {"declaredType": declared_type, "min": min, "max": max, "nominal": nominal}

    def to_xml(self):
        node = self._extra_xml(super().to_xml())
        if self.start is not None:  # exact (pythonfmu writes 16 digits, which may not round-trip)
            node[0].set("start", repr(float(self.start)))
        return node


class TypedInteger(_Typed, Integer):
    """A pythonfmu ``Integer`` with bounds."""

    def __init__(self, name, min=None, max=None, **kwargs):
        super().__init__(name, **kwargs)
        self.extra = {"min": None if min is None else str(int(min)), "max": None if max is None else str(int(max))}

    def to_xml(self):
        return self._extra_xml(super().to_xml())


class SlaveBase(Fmi2Slave):
    """Common part of the plant and controller slaves.

    A subclass keeps its parameter values in ``self._p`` (name -> value), sets
    ``self._phase``, ``self._component = self._built_from = self._failure = None``
    in ``__init__``, and provides ``_build(p)`` (the component from parameter values
    p, raising :class:`~asteroid_hover.core.params.ParameterError` naming the parameter)
    and ``_invalidate()`` (drop cached outputs).  After registering its variables it
    calls ``_real_accessors()``.
    """

    #: Noun for messages ("the plant", "the controller").
    component_kind = "component"

    _p: dict[str, Any]
    _phase: str
    _component: Any
    _built_from: dict[str, Any] | None
    _failure: str | None

    def _build(self, p: dict[str, Any]) -> Any:  # pragma: no cover - provided by the slaves
        raise NotImplementedError

    def _invalidate(self) -> None:  # pragma: no cover - provided by the slaves
        raise NotImplementedError

    # ----------------------------------------------------------------- parameters
    def _param(self, name: str, var_cls: type, description: str, variability=Fmi2Variability.fixed,
               **extra) -> None:
        call = "setReal" if issubclass(var_cls, Real) else "setInteger" if issubclass(var_cls, Integer) else \
            "setBoolean"
        self.register_variable(var_cls(
            name, causality=Fmi2Causality.parameter, variability=variability, description=description,
            getter=lambda: self._p[name], setter=lambda v: self._set_param(call, name, v), **extra))

    def _set_param(self, call: str, name: str, value: Any) -> None:
        if self._phase in (PHASE_STEPPING, PHASE_TERMINATED):
            self._error(call, f"parameter {name} is fixed after initialisation; the new value {value!r} is ignored")
            return
        self._p[name] = value
        self._invalidate()

    def _register_body_parameters(self, axis_description: str) -> None:
        """The asteroid (eq 7), spacecraft and equilibrium-axis parameters of both slaves
        (what z_e depends on)."""
        R = TypedReal
        self._param("mu", R, "gravitational parameter G M of the asteroid (eq 7)",
                    declared_type="GravitationalParameter", min=0.0)
        self._param("c20", R, "unnormalised harmonic C20 of the asteroid field", declared_type="Dimensionless")
        self._param("c22", R, "unnormalised harmonic C22 of the asteroid field", declared_type="Dimensionless")
        self._param("radius", R, "reference radius a_e of the harmonics (tau0 = a_e^2 C20, tau2 = a_e^2 C22)",
                    declared_type="Length", min=0.0)
        self._param("omega", R, "asteroid rotation rate omega_T about its maximum-moment axis w (> 0)",
                    declared_type="AngularVelocity", min=0.0)
        self._param("mass", R, "spacecraft mass m (> 0)", declared_type="Mass", min=0.0)
        for axis in ("Ixx", "Iyy", "Izz"):
            self._param(axis, R, f"spacecraft principal moment of inertia {axis} (> 0; the three must "
                        "satisfy the triangle inequality)", declared_type="MomentOfInertia", min=0.0)
        self._param("axis", TypedInteger, axis_description, min=0, max=3)

    @staticmethod
    def _setup(config: params.Config) -> Setup:
        """The worked-out setup (model, z_e, z0) of a config built from parameter values.

        Raises ParameterError (or ValueError) with a message naming the parameter.
        """
        return Setup.from_config(config)

    # ----------------------------------------------------------------- component
    def _ensure_component(self) -> Any:
        """Build the component for the current parameters (lazily, also in initialisation mode)."""
        if self._component is not None and self._built_from == self._p:
            return self._component
        self._component, self._failure = None, None
        snapshot = dict(self._p)
        try:
            self._component = self._build(snapshot)
        except (params.ParameterError, ValueError) as exc:
            self._failure = f"invalid parameter: {exc}"
        except Exception:
            self._failure = f"cannot build {self.component_kind}:\n" + traceback.format_exc()
        self._built_from = snapshot
        self._invalidate()
        return self._component

    # ----------------------------------------------------------------- faults
    def _error(self, call: str, message: str) -> None:
        """Log a fault of the FMI call ``call`` (status Error, one line naming the call)."""
        self.log(f"{self.instance_name}: {call}: {' '.join(str(message).split())}", Fmi2Status.error)

    def _crash(self, call: str) -> None:
        """An unexpected exception inside ``call``: logged (with the traceback), never raised."""
        self.log(f"{self.instance_name}: {call}: internal error:\n{traceback.format_exc()}", Fmi2Status.error)

    def _out_of_order(self, call: str, allowed: str) -> None:
        self._error(call, f"called in the {self._phase} phase; allowed {allowed} (FMI 2.0 state machine); "
                          "ignored, the instance is unchanged")

    # ----------------------------------------------------------------- FMI state machine
    # Subclass hooks: _on_setup_experiment(t0), _on_exit_initialization(), _on_do_step(t, h) -> bool,
    # _on_terminate(), _state() -> dict, _check_state(state) -> reason or None, _restore(state).
    def setup_experiment(self, start_time, stop_time=None, tolerance=None):
        try:
            if self._phase != PHASE_INSTANTIATED:
                return self._out_of_order("setupExperiment", "only after instantiation, before "
                                                             "enterInitializationMode")
            t0 = _as_float(start_time)
            if t0 is None or not math.isfinite(t0):
                return self._error("setupExperiment", f"startTime must be finite, got {start_time!r}; ignored")
            self._on_setup_experiment(t0)
        except Exception:
            self._crash("setupExperiment")

    def enter_initialization_mode(self):
        try:
            if self._phase != PHASE_INSTANTIATED:
                return self._out_of_order("enterInitializationMode", "once, after instantiation")
            self._phase = PHASE_INITIALISATION
        except Exception:
            self._crash("enterInitializationMode")

    def exit_initialization_mode(self):
        try:
            if self._phase != PHASE_INITIALISATION:
                return self._out_of_order("exitInitializationMode", "once, after enterInitializationMode")
            self._ensure_component()
            self._phase = PHASE_STEPPING
            self._on_exit_initialization()
            if self._failure is not None:
                self._error("exitInitializationMode", self._failure)
        except Exception:
            self._crash("exitInitializationMode")

    def do_step(self, current_time, step_size):
        """fmi2DoStep: True is fmi2OK, False fmi2Discard (with the reason logged)."""
        try:
            if self._phase != PHASE_STEPPING:
                self._out_of_order("doStep", "between exitInitializationMode and terminate")
                return False
            t, h = _as_float(current_time), _as_float(step_size)
            if t is None or h is None or not (math.isfinite(t) and math.isfinite(h)):
                self._error("doStep", f"currentCommunicationPoint and communicationStepSize must be finite, got "
                                      f"({current_time!r}, {step_size!r}); step discarded")
                return False
            if not (h > 0.0 and t + h > t):
                self._error("doStep", f"the step [{t!r}, {t!r} + {h!r}] does not advance time (the step size must be "
                                      "> 0 and resolvable at this time); step discarded")
                return False
            if self._failure is not None or self._component is None:
                self._error("doStep", f"cannot step, {self._failure or 'not initialised'}; step discarded")
                return False
            if self._fault is not None:
                fault, self._fault = self._fault, None
                self._error("doStep", f"{fault}; step discarded")
                return False
            return bool(self._on_do_step(t, h))
        except Exception:
            self._crash("doStep")
            return False

    def terminate(self):
        try:
            self._phase = PHASE_TERMINATED
        except Exception:
            self._crash("terminate")

    # ----------------------------------------------------------------- variable access
    # pythonfmu's get_real/set_real check every variable's type on every call; the
    # co-simulation calls them twice per step, so look the accessors up in tables
    # built once.  Every reference and value is validated; nothing raises.
    def _real_accessors(self) -> None:
        reals = {vr: v for vr, v in self.vars.items() if isinstance(v, Real)}
        self._real_get: dict[int, Callable[[], float]] = {vr: v.getter for vr, v in reals.items()}
        self._real_set: dict[int, Callable[[float], None]] = {
            vr: v.setter for vr, v in reals.items() if v.setter is not None}
        self._fault = None  # a fault to report at the next doStep (a variable without a finite value)

    def _variable(self, call: str, vr: Any, kind: type) -> Any:
        """The variable of reference ``vr`` if it exists and is of type ``kind``, else None (logged)."""
        var = self.vars.get(vr) if isinstance(vr, int) else None
        if var is None:
            self._error(call, f"no variable with value reference {vr!r}; reads as {_FALLBACK[kind]!r}, "
                              "writes are ignored")
            return None
        if not isinstance(var, kind):
            actual = next((n for t, n in _TYPE_NAMES.items() if isinstance(var, t)), f"a {type(var).__name__}")
            self._error(call, f"variable {var.name} (value reference {vr}) is {actual}, not "
                              f"{_TYPE_NAMES[kind]}; reads as {_FALLBACK[kind]!r}, writes are ignored")
            return None
        return var

    def _get(self, call: str, vrs, kind: type, convert: Callable[[Any], Any]) -> list:
        try:
            vrs = list(vrs)
        except Exception:
            self._crash(call)
            return []
        out = []
        for vr in vrs:
            value = _FALLBACK[kind]
            try:
                var = self._variable(call, vr, kind)
                if var is not None:
                    value = convert(var.getter())
            except Exception:
                self._crash(call)
            out.append(value)
        return out

    def _set(self, call: str, vrs, values, kind: type, valid: Callable[[Any], bool]) -> None:
        try:
            pairs = list(zip(vrs, values))
        except Exception:
            return self._crash(call)
        for vr, value in pairs:
            try:
                var = self._variable(call, vr, kind)
                if var is None:
                    continue
                if var.setter is None:
                    self._error(call, f"variable {var.name} cannot be set; ignored")
                elif not valid(value):
                    self._error(call, f"{value!r} is not a valid {_TYPE_NAMES[kind]} for {var.name}; ignored")
                else:
                    var.setter(value)
            except Exception:
                self._crash(call)

    def get_real(self, vrs):
        try:
            get = self._real_get
            values = [float(get[vr]()) for vr in vrs]
        except Exception:  # an unknown or non-Real reference, a getter that failed: the slow path logs it
            values = self._get("getReal", vrs, Real, float)
        if not all(map(math.isfinite, values)):
            values = self._finite_outputs(list(vrs), values)
        return values

    def _finite_outputs(self, vrs: list, values: list[float]) -> list[float]:
        """Replace non-finite values by 0, log which, and have the next doStep discarded."""
        bad = [self.vars[vr].name for vr, v in zip(vrs, values) if not math.isfinite(v) and vr in self.vars]
        reason = f"{', '.join(bad)} {'has' if len(bad) == 1 else 'have'} no finite value"
        why = self._failure or getattr(self, "_input_error", None)
        self._error("getReal", f"{reason}{f' ({why})' if why else ''}; read as 0, the next doStep is discarded")
        self._fault = f"{reason} at the last getReal"
        return [v if math.isfinite(v) else 0.0 for v in values]

    def set_real(self, vrs, values):
        try:
            put = self._real_set
            for vr, value in zip(vrs, values):
                put[vr](float(value))
        except Exception:
            self._set("setReal", vrs, values, Real, lambda v: isinstance(v, (int, float)) and not isinstance(v, bool))

    def get_integer(self, vrs):
        return self._get("getInteger", vrs, Integer, int)

    def get_boolean(self, vrs):
        return self._get("getBoolean", vrs, Boolean, bool)

    def get_string(self, vrs):
        return self._get("getString", vrs, String, str)

    def set_integer(self, vrs, values):
        self._set("setInteger", vrs, values, Integer, lambda v: isinstance(v, int) and not isinstance(v, bool))

    def set_boolean(self, vrs, values):
        self._set("setBoolean", vrs, values, Boolean, lambda v: isinstance(v, (bool, int)))

    def set_string(self, vrs, values):
        self._set("setString", vrs, values, String, lambda v: isinstance(v, str))

    # ----------------------------------------------------------------- FMU state
    # A state names its FMU and its owner: setFMUstate takes the states this instance handed
    # out and deserialised ones (owner None), with the native FMUs' reasons.  pythonfmu 0.7.0
    # calls _fmu_state_from_bytes on the class (it cannot log), so bytes that are no state of
    # this FMU give a marker state, and setFMUstate logs why.
    def _get_fmu_state(self):
        try:
            return {"fmu": type(self).__name__, "owner": id(self), **self._state()}
        except Exception:
            self._crash("getFMUstate")
            return {"fmu": None, "invalid": "the state could not be taken (see the log)"}

    def _set_fmu_state(self, state):
        try:
            if isinstance(state, dict) and state.get("fmu") is None and isinstance(state.get("invalid"), str):
                reason = state["invalid"]  # the marker of bytes that are no state of this FMU
            elif not (isinstance(state, dict) and state.get("fmu") == type(self).__name__
                      and state.get("owner") in (None, id(self))):
                reason = FOREIGN_STATE
            else:
                why = self._state_reason(state)
                reason = None if why is None else f"corrupt state: {why}"
            if reason is not None:
                return self._error("setFMUstate", f"{reason}; ignored, the instance is unchanged")
            self._restore(state)
            self._fault = None
        except Exception:
            self._crash("setFMUstate")

    def _state_reason(self, state: dict) -> str | None:
        """Why the content of ``state`` (a state of this FMU) is invalid (None: safe to restore)."""
        params = state.get("params")
        if not isinstance(params, dict) or set(params) != set(self._p):
            return "the state's parameter set is not this FMU's"
        for name, value in params.items():
            if not isinstance(value, type(self._p[name])) and not (
                    isinstance(value, (int, float)) and isinstance(self._p[name], float)):
                return f"parameter {name} has the wrong type in the state ({type(value).__name__})"
        if state.get("phase") not in PHASES:
            return f"unknown phase {state.get('phase')!r}"
        if not (state.get("failure") is None or isinstance(state.get("failure"), str)):
            return "malformed failure field"
        return self._check_state(state)

    @staticmethod
    def _fmu_state_to_bytes(state):
        try:
            return json.dumps(state).encode("utf-8")
        except Exception:  # not a state of ours: serialise a marker that setFMUstate rejects
            return json.dumps({"fmu": None, "invalid": "the state could not be serialised"}).encode("utf-8")

    @classmethod
    def _fmu_state_from_bytes(cls, state):
        """A state any instance of this FMU takes (owner None), or a marker saying why not."""
        try:
            data = json.loads(bytes(state).decode("utf-8"))
        except Exception:
            data = None
        if isinstance(data, dict) and data.get("fmu") is None and isinstance(data.get("invalid"), str):
            return {"fmu": None, "invalid": data["invalid"]}  # a marker, serialised
        if not (isinstance(data, dict) and isinstance(data.get("fmu"), str)):
            return {"fmu": None, "invalid": "the bytes are not a serialised FMU state"}
        if data["fmu"] != cls.__name__:
            return {"fmu": None, "invalid": "the bytes are a state of another FMU"}
        return {**data, "owner": None}


def _as_float(value: Any) -> float | None:
    """``value`` as a float if it is a real number (not a bool), else None."""
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        return None
    return float(value)


def numbers(value: Any, n: int, finite: bool = True) -> bool:
    """Is ``value`` a list of ``n`` real numbers (all finite when ``finite``)?"""
    return (isinstance(value, list) and len(value) == n
            and all(_as_float(v) is not None and (not finite or math.isfinite(v)) for v in value))


def finalize_python_before_library_teardown(fmu_root: Path) -> None:
    """Reset pythonfmu's interpreter state at exit before its library's teardown, in every host.

    pythonfmu 0.7.0 keeps its interpreter state in a namespace-scope ``std::shared_ptr``, whose
    destructor ``__cxa_atexit`` runs at exit, and resets that pointer again from the library's ELF
    destructor (``onLibraryUnload`` -> ``finalizePythonInterpreter``), which ``_dl_fini`` runs after
    the ``__cxa_atexit`` handlers: the reset then writes through the destroyed pointer's stale
    control block, a use after free (valgrind: "Invalid read ... in finalizePythonInterpreter",
    block freed in ``__run_exit_handlers``) that corrupts the heap or frees it twice, so a host
    sometimes aborts at exit after every FMI call has returned ("free(): corrupted unsorted
    chunks", PythonFMU issue #228).  In a native host that embeds Python the late reset also
    finalises the interpreter after numpy's bundled OpenBLAS/libgfortran are gone.  Registering
    ``finalizePythonInterpreter`` with ``__cxa_atexit`` now, after the library's statics, runs it
    first: the pointer is reset while it is alive (finalising the interpreter only where
    pythonfmu started it), and the two later resets find it empty.

    Parameters
    ----------
    fmu_root : Path
        The extracted FMU (holding ``binaries/linux64``).  Each slave calls this for
        its own FMU: the bundled package, and so this module, is shared by all FMUs
        of one build in a process.  The library is kept loaded (the handler must outlive no
        unload).
    """
    if not sys.platform.startswith("linux"):
        return  # the ELF teardown order above; on Windows pythonfmu resets it from DllMain (not examined)
    for lib_path in sorted((Path(fmu_root) / "binaries" / "linux64").glob("*.so")):
        lib = ctypes.CDLL(str(lib_path))  # keeps the library loaded while the handler is registered
        fn = getattr(lib, "finalizePythonInterpreter", None)
        if fn is None:
            continue
        libc = ctypes.CDLL(None)
        libc.__cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        libc.__cxa_atexit(ctypes.cast(fn, ctypes.c_void_p), None, None)
        _KEEP.append(lib)
