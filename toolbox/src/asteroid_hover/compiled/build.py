"""Compile the in-process library from ``codegen/c`` on first use, into a per-user cache.

The library is the generated equations (``ah_equations.c``) and fused closed loops
(``ah_loop_rhs.c``), the DOP853 of the native FMUs
(``ah_dop853.c``), the stiff RODAS4 (``ah_rosenbrock.c``), the closed loop's Jacobian
(``ah_closed_loop_jac.c``), the explicit/stiff choice (``ah_stiff_choice.c``), the plant and
controller numerics (``ah_model.c``), the closed loop (``ah_loop.c``) and the co-simulation
master (``ah_coupled.c``), compiled with the system C compiler (``$CC``, else ``cc``, ``gcc``
or ``clang`` on the PATH) as one shared library.

Why on first use rather than at install time: the package is pure Python (one wheel for
every platform, ``pip install`` needs no compiler and never fails for want of one), the C
sources ship inside it, and the machine that runs a simulation is the one that compiles
it, with its own compiler; a machine without one still runs everything through the Python
engine (one warning says so).  The cost is one compilation of about two seconds, once per
user, C sources and compiler.

The cache folder is ``$ASTEROID_HOVER_CACHE`` or the user's cache folder
(``platformdirs.user_cache_dir("asteroid-hover")``: ``~/.cache/asteroid-hover`` on Linux);
the file name carries the sha256 of the C sources, the compiler (its path and its
``--version``) and the flags, so that a changed source or another compiler builds a new
library and never loads a stale one.  A build goes to a temporary file in the cache folder
and is renamed into place (atomic on one file system): two processes building at once both
succeed and load a complete library.  Each use touches the library's file; a build
removes the libraries of other sources, compilers or flags not used for :data:`PRUNE_DAYS`
days (a library in use by another process stays readable where the system allows its
removal, and is kept where it does not).
"""

from __future__ import annotations

import ctypes
import hashlib
import os
import shlex
import shutil
import subprocess
import sys
import tempfile
import threading
import time
import warnings
from pathlib import Path

import platformdirs

from ..codegen import C_DIR

__all__ = ["SOURCES", "HEADERS", "FLAGS", "NATIVE_FLAGS", "CACHE_ENV", "BuildError", "CompiledEngineWarning",
           "compiler", "cache_dir", "compiler_identity", "native_flags", "library_path", "build_library",
           "load_library", "prune", "PRUNE_DAYS"]

#: The C files of the library (in ``codegen/c``) and the headers they include.
SOURCES = ("ah_equations.c", "ah_loop_rhs.c", "ah_forces.c", "ah_field_equations.c", "ah_field.c", "ah_carlson.c",
           "ah_polyhedron.c", "ah_dop853.c", "ah_rosenbrock.c", "ah_radau.c", "ah_closed_loop_jac.c",
           "ah_stiff_choice.c", "ah_model.c", "ah_loop.c", "ah_coupled.c")
HEADERS = ("ah_equations.h", "ah_loop_rhs.h", "ah_forces.h", "ah_field_equations.h", "ah_field.h", "ah_ode.h",
           "ah_dop853.h", "ah_rosenbrock.h", "ah_radau.h", "ah_closed_loop_jac.h", "ah_stiff_choice.h", "ah_model.h",
           "ah_loop.h", "ah_coupled.h")
#: C99, optimised (-O3: the same arithmetic as -O2, faster); no contraction into fused
#: multiply-adds, so that the arithmetic is that of the source on every target (the noise
#: generator matches core.sensing bit for bit).  Three flags that change no result: the math
#: functions need not set errno (nothing reads it; sqrt becomes one instruction), the library's
#: exported functions are not interposable, so that calls between them inside the library are
#: direct and may be inlined (the full law 2e5 s: 0.026 s against 0.030 s), and floating-point
#: operations raise no trap the library looks at (none: it never enables one nor reads the flags), so
#: that the loop's saturations and unit vectors' comparisons may be branch-free selects (the same
#: run 0.96 of the time, issue 25).
FLAGS = ("-O3", "-std=c99", "-ffp-contract=off", "-fno-math-errno", "-fno-semantic-interposition",
         "-fno-trapping-math", "-shared") + (() if sys.platform == "win32" else ("-fPIC",))
#: Added to :data:`FLAGS` where the compiler takes them (:func:`native_flags`): code for the instruction
#: sets of the machine that builds the library, the one that runs it, whose vector registers hold four
#: doubles (the DOP853 step's sums over 20 components, the fused loop's independent terms), but no fused
#: multiply-add instruction: gcc's vectorizer fuses a multiply and an add/subtract pair into one
#: (vfmaddsub) despite -ffp-contract=off where the instruction exists (FMA, AVX-512F), which moved the
#: recorded control by 5.6e-15.  So no result changes: a vector operation is the scalar IEEE operation
#: lane by lane (the paper's full law, 2e4 s: y and u the same bits, tests/test_compiled.py; x86-64 only:
#: elsewhere the flags are refused and the library is built without them).
NATIVE_FLAGS = ("-march=native", "-mno-fma", "-mno-avx512f")
#: A cached library of other sources unused for this many days is removed by the next build.
PRUNE_DAYS = 30
#: Environment variable naming the cache folder.
CACHE_ENV = "ASTEROID_HOVER_CACHE"
_SUFFIX = {"win32": ".dll", "darwin": ".dylib"}.get(sys.platform, ".so")


class BuildError(RuntimeError):
    """No C compiler, or the compiler failed (the message says which and why)."""


class CompiledEngineWarning(RuntimeWarning):
    """The compiled engine is not available: in-process runs use the Python engine."""


def compiler() -> list[str] | None:
    """The compiler command: ``$CC`` (split like a shell word list), else cc, gcc or clang; None if none."""
    cc = os.environ.get("CC", "").strip()
    if cc:
        argv = shlex.split(cc)
        exe = shutil.which(argv[0])
        return [exe, *argv[1:]] if exe else None
    for name in ("cc", "gcc", "clang"):
        exe = shutil.which(name)
        if exe:
            return [exe]
    return None


def cache_dir() -> Path:
    """``$ASTEROID_HOVER_CACHE``, else the user's cache folder for asteroid-hover."""
    return Path(os.environ.get(CACHE_ENV) or platformdirs.user_cache_dir("asteroid-hover"))


def compiler_identity(cc: list[str]) -> bytes:
    """The compiler's path, arguments and ``--version`` text (part of the cache key)."""
    try:
        proc = subprocess.run([*cc, "--version"], capture_output=True, text=True, timeout=60)
        version = proc.stdout + proc.stderr
    except (OSError, subprocess.SubprocessError) as exc:
        version = f"(no --version: {exc})"
    return "\0".join([*cc, version]).encode()


_NATIVE: dict[tuple[str, ...], tuple[tuple[str, ...], bytes]] = {}


def native_flags(cc: list[str]) -> tuple[tuple[str, ...], bytes]:
    """:data:`NATIVE_FLAGS` and the instruction sets they select here (the compiler's predefined macros
    with them: part of the cache key, so that a cache shared by machines of other processors holds a
    library for each), or ``()`` and ``b""`` where the compiler does not take them; asked once per
    process and compiler."""
    key = tuple(cc)
    if key not in _NATIVE:
        try:
            proc = subprocess.run([*cc, *NATIVE_FLAGS, "-dM", "-E", "-x", "c", os.devnull], capture_output=True,
                                  text=True, timeout=60)
            ok = proc.returncode == 0 and bool(proc.stdout.strip())
        except (OSError, subprocess.SubprocessError):
            ok = False
        _NATIVE[key] = (NATIVE_FLAGS, proc.stdout.encode()) if ok else ((), b"")
    return _NATIVE[key]


def library_path(cc: list[str], source_dir: Path = C_DIR, cache: Path | None = None) -> Path:
    """Where the library of these sources, compiler and flags (and the instruction sets of
    :func:`native_flags`) lives in the cache."""
    h = hashlib.sha256()
    for name in (*SOURCES, *HEADERS):
        h.update(name.encode() + b"\0" + (Path(source_dir) / name).read_bytes())
    h.update(compiler_identity(cc))
    native, target = native_flags(cc)
    h.update("\0".join(FLAGS + native).encode() + b"\0" + target)
    return (cache or cache_dir()) / f"libah_loop-{h.hexdigest()[:24]}{_SUFFIX}"


def build_library(source_dir: Path = C_DIR, cache: Path | None = None) -> Path:
    """The compiled library of ``source_dir``: from the cache, or compiled into it now.

    Raises
    ------
    BuildError
        No compiler (``$CC`` unset or not found, no cc/gcc/clang on the PATH), or it failed.
    """
    cc = compiler()
    if cc is None:
        cc_env = os.environ.get("CC", "").strip()
        raise BuildError(f"CC={cc_env!r} is not found" if cc_env else "no C compiler (cc, gcc, clang) on the PATH")
    path = library_path(cc, Path(source_dir), cache)
    if path.exists():
        os.utime(path)  # its last use, for the pruning of other builds
        return path
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.stem + ".", suffix=".tmp" + _SUFFIX, dir=path.parent)
    os.close(fd)
    try:
        sources = [str(Path(source_dir) / name) for name in SOURCES]
        proc = subprocess.run([*cc, *FLAGS, *native_flags(cc)[0], f"-I{source_dir}", "-o", tmp, *sources, "-lm"],
                              capture_output=True, text=True, timeout=600)
        if proc.returncode != 0:
            raise BuildError(f"{shlex.join(cc)} failed (exit {proc.returncode}): {proc.stderr.strip()[-2000:]}")
        os.chmod(tmp, 0o755)
        os.replace(tmp, path)  # atomic: a concurrent build renames an identical library over it
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    prune(path, "libah_loop-*")
    return path


def prune(keep: Path, pattern: str) -> None:
    """Remove the entries of ``keep``'s folder matching ``pattern`` (the cache's other builds, and
    left-over temporary ones) unused for :data:`PRUNE_DAYS` days; files or folders."""
    cutoff = time.time() - PRUNE_DAYS * 86400.0
    for old in keep.parent.glob(pattern):
        try:
            if old != keep and old.stat().st_mtime < cutoff:
                shutil.rmtree(old) if old.is_dir() else old.unlink()
        except OSError:  # gone already, or loaded elsewhere where the system forbids removal
            pass


_LOCK = threading.Lock()
_STATE: dict[str, object] = {}


def load_library() -> ctypes.CDLL | None:
    """The process's compiled library (built on first use), or None with one warning per process.

    The warning (:class:`CompiledEngineWarning`) says that in-process runs use the Python
    engine, about 50 times slower, and how to get the compiled one.
    """
    with _LOCK:
        if "lib" not in _STATE:
            try:
                _STATE["lib"] = ctypes.CDLL(str(build_library()))
            except (BuildError, OSError, subprocess.SubprocessError) as exc:
                _STATE["lib"] = None
                warnings.warn(f"asteroid_hover: the compiled engine is not available ({exc}): in-process runs use "
                              "the Python engine, slower by about 50 times. Install a C compiler (e.g. gcc) or set "
                              "CC to one; pass engine='python' (--engine python) to choose it without this warning.",
                              CompiledEngineWarning, stacklevel=3)
        return _STATE["lib"]
