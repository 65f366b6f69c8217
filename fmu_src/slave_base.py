"""What the two FMU slaves of ``fmu_src/`` share (bundled into both FMUs).

The slaves (``asteroid_spacecraft.py``, ``hovering_controller.py``) are thin
pythonfmu 0.7.0 wrappers over :mod:`asteroid_hover.core.components`.  This module
holds their common part:

* :class:`TypedReal` / :class:`TypedInteger`: variables with the extra XML
  attributes (declaredType, min, max, nominal, an output's dependencies at
  communication points and at initialisation) that :mod:`asteroid_hover.fmu.build`
  post-processes;
* :class:`SlaveBase`: parameters fixed after initialisation, the asteroid,
  spacecraft and equilibrium parameters both slaves take, building the component
  lazily with failures recorded (never raised: pythonfmu turns an exception into
  fmi2Fatal), and table-driven ``get_real`` / ``set_real``;
* :func:`finalize_python_before_library_teardown`: the exit-order fix for native
  hosts (see the function).

The build copies it into each FMU's bundle, beside the modules of
:mod:`asteroid_hover.core`, so its relative imports (``from . import dynamics``) name
the FMU's own copy of the core.  It imports pythonfmu, which every FMU carries in
``resources/pythonfmu``; nothing in the package imports it.
"""

from __future__ import annotations

import ctypes
import sys
import traceback
from pathlib import Path
from typing import Any, Callable

from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status

from . import params
from .setup import Setup

__all__ = ["PHASE_INSTANTIATED", "PHASE_INITIALISATION", "PHASE_STEPPING", "STATE_DOC",
           "TypedReal", "TypedInteger", "SlaveBase", "finalize_python_before_library_teardown"]

PHASE_INSTANTIATED, PHASE_INITIALISATION, PHASE_STEPPING = "instantiated", "initialisation", "stepping"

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
    """Extra XML attributes on a pythonfmu variable: declaredType, min, max, nominal,
    and, for outputs, ``_dependencies`` and ``_initial_dependencies`` (consumed by
    the post-processing of :mod:`asteroid_hover.fmu.build`)."""

    extra: dict[str, Any]

    def _extra_xml(self, node):
        child = node[0]
        for key, value in self.extra.items():
            if value is None:
                continue
            if key in ("_dependencies", "_initial_dependencies"):
                node.set(key, value)
            else:
                child.set(key, value if isinstance(value, str) else f"{value:.16g}")
        return node


class TypedReal(_Typed, Real):
    """A pythonfmu ``Real`` with a declared type, bounds and an exact start value.

    An output declares ``dependencies`` ("none" or "inputs": its direct dependence on
    the inputs at communication points) and ``initial_dependencies`` (the names of the
    inputs and parameters it depends on in initialisation mode, FMI 2.0
    ``ModelStructure/InitialUnknowns``).
    """

    def __init__(self, name, declared_type, min=None, max=None, nominal=None, dependencies=None,
                 initial_dependencies=None, **kwargs):
        super().__init__(name, **kwargs)
        self.extra = {"declaredType": declared_type, "min": min, "max": max, "nominal": nominal,
                      "_dependencies": dependencies,
                      "_initial_dependencies": None if initial_dependencies is None else " ".join(initial_dependencies)}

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
        self.register_variable(var_cls(
            name, causality=Fmi2Causality.parameter, variability=variability, description=description,
            getter=lambda: self._p[name], setter=lambda v: self._set_param(name, v), **extra))

    def _set_param(self, name: str, value: Any) -> None:
        if self._phase == PHASE_STEPPING:
            self.log(f"parameter {name} is fixed after initialisation; the new value {value!r} is ignored",
                     Fmi2Status.warning)
            return
        self._p[name] = value
        self._invalidate()

    def _register_body_parameters(self, axis_description: str) -> list[str]:
        """The asteroid (eq 7), spacecraft and equilibrium-axis parameters of both slaves
        (what z_e depends on); returns their names."""
        first = len(self.vars)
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
        return [v.name for v in list(self.vars.values())[first:]]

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

    def enter_initialization_mode(self):
        self._phase = PHASE_INITIALISATION

    # ----------------------------------------------------------------- fast Real access
    # pythonfmu's get_real/set_real check every variable's type on every call; the
    # co-simulation calls them twice per step, so look the accessors up in tables
    # built once (a wrong type still raises TypeError, as in pythonfmu).
    def _names(self, causality: Any) -> list[str]:
        """The names of the variables registered so far with this causality."""
        return [v.name for v in self.vars.values() if v.causality == causality]

    def _real_accessors(self) -> None:
        reals = {vr: v for vr, v in self.vars.items() if isinstance(v, Real)}
        self._real_get: dict[int, Callable[[], float]] = {vr: v.getter for vr, v in reals.items()}
        self._real_set: dict[int, Callable[[float], None]] = {
            vr: v.setter for vr, v in reals.items() if v.setter is not None}

    def get_real(self, vrs):
        try:
            get = self._real_get
            return [float(get[vr]()) for vr in vrs]
        except (KeyError, AttributeError):
            return super().get_real(vrs)

    def set_real(self, vrs, values):
        try:
            put = self._real_set
            for vr, value in zip(vrs, values):
                put[vr](value)
        except (KeyError, AttributeError):
            super().set_real(vrs, values)


def finalize_python_before_library_teardown(fmu_root: Path) -> None:
    """Native hosts only: finalise the embedded interpreter at exit, before shared-library teardown.

    In a native importer, pythonfmu's library starts the interpreter and finalises it
    from its own destructor, which runs after the destructors of numpy's bundled
    OpenBLAS/libgfortran: the process then aborts at exit ("free(): corrupted unsorted
    chunks", after all FMI calls have completed).  Registering pythonfmu's exported
    ``finalizePythonInterpreter`` with ``__cxa_atexit`` runs it before that teardown.
    It is a no-op when the host started the interpreter itself (fmpy, libcosimpy: then
    pythonfmu does not own it), so this is only done for an embedded interpreter.

    Parameters
    ----------
    fmu_root : Path
        The extracted FMU (holding ``binaries/linux64``).  Each slave calls this for
        its own FMU: the bundled package, and so this module, is shared by all FMUs
        of one build in a process.
    """
    if not sys.platform.startswith("linux") or getattr(sys, "orig_argv", [""]):
        return  # a Python process (it has a command line): nothing to do
    for lib_path in sorted((Path(fmu_root) / "binaries" / "linux64").glob("*.so")):
        lib = ctypes.CDLL(str(lib_path))  # keeps the library loaded while the handler is registered
        fn = getattr(lib, "finalizePythonInterpreter", None)
        if fn is None:
            continue
        libc = ctypes.CDLL(None)
        libc.__cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
        libc.__cxa_atexit(ctypes.cast(fn, ctypes.c_void_p), None, None)
        _KEEP.append(lib)
