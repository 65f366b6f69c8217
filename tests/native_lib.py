"""The native model library (codegen/c) bound with ctypes, for the tests."""

from __future__ import annotations

import ctypes
import re
from pathlib import Path

import numpy as np

from asteroid_hover.codegen import C_DIR

#: The array sizes of the generated header (AH_NK, AH_NG, AH_N_ROBUST_STATES).
_DEFINES = dict(re.findall(r"#define (AH_\w+) (\S+)", (C_DIR / "ah_equations.h").read_text(encoding="utf-8")))
NK, NG, NX = (int(_DEFINES[n]) for n in ("AH_NK", "AH_NG", "AH_N_ROBUST_STATES"))
D = ctypes.c_double


class Body(ctypes.Structure):
    _fields_ = [("p", D * 9), ("axis", ctypes.c_int)]


class Reference(ctypes.Structure):
    _fields_ = [("k", D * NK), ("R_e", D), ("z_e", D * 18), ("mu", D * 6)]


class Controller(ctypes.Structure):
    _fields_ = [("ref", Reference), ("g", D * NG), ("law", ctypes.c_int), ("x", D * NX), ("have_x", ctypes.c_int),
                ("field", ctypes.c_void_p)]   # its model's truth field: NULL (eq 7's)


def model_library() -> ctypes.CDLL:
    """The model library (equations + numerics): the compiled engine's library of codegen/c, from its
    cache (:func:`asteroid_hover.compiled.build.build_library`, compiled there on first use), so the
    suite compiles that C once; a new handle, so that setting a function's ``restype`` stays local."""
    from asteroid_hover.compiled import build

    if build.compiler() is None:
        import pytest
        pytest.skip("no C compiler (cc) on this machine")
    return ctypes.CDLL(str(build.build_library()))


def arr(values, n=None) -> ctypes.Array:
    values = list(np.asarray(values, dtype=float).ravel())
    return (D * (n or len(values)))(*values)


def vec(cfunc, n: int, *args) -> np.ndarray:
    out = (D * n)()
    cfunc(*args, out)
    return np.array(out[:])


# ------------------------------------------------------------------ an FMI 2.0 instance through fmpy
from fmpy import extract, read_model_description  # noqa: E402
from fmpy.fmi1 import FMICallException  # noqa: E402
from fmpy.fmi2 import FMU2Slave, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE  # noqa: E402
from fmpy.fmi2 import fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE  # noqa: E402


class Fmi2:
    """One FMI 2.0 CS instance (fmpy) that records its log; calls return the fmi2Status."""

    _extracted: dict[str, tuple] = {}

    def __init__(self, fmu: Path, name: str = "inst") -> None:
        key = str(fmu)
        if key not in self._extracted:
            self._extracted[key] = (read_model_description(key), extract(key))
        self.md, unzipdir = self._extracted[key]
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.types = {v.name: v.type for v in self.md.modelVariables}
        self.log: list[tuple[int, str]] = []
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        cb = fmi2CallbackFunctions()
        cb.logger = fmi2CallbackLoggerTYPE(
            lambda env, inst, status, cat, msg: self.log.append((status, msg.decode(errors="replace"))))
        libc = ctypes.CDLL(None)
        libc.calloc.restype = ctypes.c_void_p
        cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(lambda n, size: libc.calloc(n, size))
        cb.freeMemory = fmi2CallbackFreeMemoryTYPE(lambda p: libc.free(ctypes.c_void_p(p)))
        self._cb = cb
        self.fmu.instantiate(loggingOn=True, callbacks=cb)

    def status(self, fn, *args) -> int:
        """The status of an fmpy call (fmpy raises on Error and worse)."""
        try:
            fn(*args)
            return 0
        except FMICallException as exc:
            return exc.status

    def set(self, name: str, value) -> int:
        kind = self.types[name]
        fn = {"Real": self.fmu.setReal, "Integer": self.fmu.setInteger, "Boolean": self.fmu.setBoolean}[kind]
        cast = {"Real": float, "Integer": int, "Boolean": bool}[kind]
        return self.status(fn, [self.vr[name]], [cast(value)])

    def get(self, names) -> np.ndarray:
        return np.array(self.fmu.getReal([self.vr[n] for n in names]))

    def init(self, params: dict | None = None, start: float = 0.0) -> int:
        self.fmu.setupExperiment(startTime=start)
        self.fmu.enterInitializationMode()
        for k, v in (params or {}).items():
            self.set(k, v)
        return self.status(self.fmu.exitInitializationMode)

    def step(self, t: float, h: float) -> int:
        return self.status(self.fmu.doStep, t, h)

    def close(self) -> None:
        try:
            self.fmu.terminate()
        except FMICallException:
            pass
        self.fmu.freeInstance()  # the library stays loaded: other instances may share it
