"""The native model library (codegen/c) compiled with ``cc`` and bound with ctypes, for the tests."""

from __future__ import annotations

import ctypes
import shutil
import subprocess
from pathlib import Path

import numpy as np

from asteroid_hover.codegen import C_DIR

NK, NG = 12, 44
D = ctypes.c_double


class Body(ctypes.Structure):
    _fields_ = [("p", D * 9), ("axis", ctypes.c_int)]


class Reference(ctypes.Structure):
    _fields_ = [("k", D * NK), ("R_e", D), ("z_e", D * 18), ("mu", D * 6)]


class Controller(ctypes.Structure):
    _fields_ = [("ref", Reference), ("g", D * NG), ("law", ctypes.c_int)]


def compile_library(out_dir: Path) -> ctypes.CDLL:
    """cc -O2 the model library (equations + numerics) into out_dir and load it."""
    if shutil.which("cc") is None:
        import pytest
        pytest.skip("no C compiler (cc) on this machine")
    lib = out_dir / "libah_model.so"
    sources = [str(C_DIR / "ah_equations.c"), str(C_DIR / "ah_model.c")]
    subprocess.run(["cc", "-O2", "-std=c99", "-fPIC", "-shared", "-o", str(lib), *sources, "-lm"], check=True)
    return ctypes.CDLL(str(lib))


def arr(values, n=None) -> ctypes.Array:
    values = list(np.asarray(values, dtype=float).ravel())
    return (D * (n or len(values)))(*values)


def vec(cfunc, n: int, *args) -> np.ndarray:
    out = (D * n)()
    cfunc(*args, out)
    return np.array(out[:])
