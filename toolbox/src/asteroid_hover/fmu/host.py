"""What an FMI host needs to run each kind of FMU, and a check of a given host setup.

The **native** FMUs (:mod:`.native`) are compiled C: they need nothing at run time, only a
binary for the host's platform (or a C compiler for their ``sources/``).

The **pythonfmu** FMUs' native library (pythonfmu 0.7.0's ``libpythonfmu-export``) runs the
slaves in an embedded Python interpreter and does **not** link libpython:

* a *Python* host (fmpy, libcosimpy, anything running in a Python process) has the
  interpreter loaded already; the bundled model code then needs **numpy and scipy**
  importable by that Python (without scipy, libcosimpy reports only ``Unable to create
  execution from path``);
* a *native* host (fmusim, FMI Library, OMSimulator, commercial tools) must preload a
  shared libpython (``LD_PRELOAD``), the embedded interpreter finds numpy and scipy only
  through ``PYTHONPATH``, and its standard library through ``PYTHONHOME`` where the host's
  own environment hides it (OMSimulator's command line).  Without them the host fails with
  a message that never names them: an undefined ``_Py_NoneStruct``, a bind error, a
  segmentation fault, or (no standard library) pythonfmu logging with a NULL category.

:func:`runtime_requirements` is the one text per kind that the model descriptions'
``description``, the FMUs' ``documentation/index.html`` and the README say.
:func:`probe` asks a given Python (in a child process) for its libpython and where it
imports numpy and scipy from; :func:`fmu_env` turns that into the shell lines for a
native host, :func:`check_host` checks a host setup for the pythonfmu FMUs and
:func:`check_native_fmus` the native FMUs' binaries (``asteroid-hover fmu-env``,
``asteroid-hover doctor``).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import zipfile
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

from . import FMI_VERSIONS, FMU_KINDS, native_paths

__all__ = ["REQUIRED_MODULES", "NATIVE_HOST_VARIABLES", "runtime_requirements", "requirements_markdown",
           "Check", "probe", "fmu_env", "check_host", "check_native_fmus"]

#: What the bundled model code imports besides the standard library.
REQUIRED_MODULES = ("numpy", "scipy")
#: The environment variables a native host needs for the pythonfmu FMUs (fmu_env prints them all).
NATIVE_HOST_VARIABLES = ("LD_PRELOAD", "PYTHONPATH", "PYTHONHOME")

_REQUIREMENTS = {
    "native": ("Native FMU: C generated from the model's Python equations and compiled; it needs nothing at run "
               "time (no Python, no environment settings). Binaries: {platforms}; sources/ builds it for any "
               "other platform with a C99 compiler."),
    "pythonfmu": ("Runs Python (pythonfmu 0.7.0): the importing or embedded Python 3 needs numpy and scipy. "
                  "Native (non-Python) importers must start with LD_PRELOAD=<shared libpython3.x>, "
                  "PYTHONPATH=<site-packages with numpy and scipy> and PYTHONHOME=<that Python's prefix> (the "
                  "embedded interpreter's standard library, where the host's environment hides it), else loading "
                  "fails with e.g. 'undefined symbol: _Py_NoneStruct' or a crash without a message; "
                  "`asteroid-hover fmu-env` prints the settings, `asteroid-hover doctor --fmus pythonfmu` checks a "
                  "setup."),
}


def runtime_requirements(kind: str, platforms: tuple[str, ...] = ()) -> str:
    """What an FMU of ``kind`` needs at run time, in one paragraph (``platforms``: the native
    FMU's binaries folders)."""
    if kind not in FMU_KINDS:
        raise ValueError(f"kind: must be one of {FMU_KINDS}, got {kind!r}")
    return _REQUIREMENTS[kind].format(platforms=", ".join(platforms) or "none")


def requirements_markdown() -> str:
    """The README's table of what each kind needs (from :func:`runtime_requirements`)."""
    rows = [("native", "`build/fmus/native/fmi2`, `fmi3`",
             runtime_requirements("native", ("linux64", "win64 (FMI 3.0: x86_64-linux, x86_64-windows)"))),
            ("pythonfmu", "`build/fmus/*.fmu`", runtime_requirements("pythonfmu"))]
    lines = ["| Kind | Where | What it needs at run time |", "|---|---|---|"]
    cell = {"|": "\\|", "<": "&lt;", ">": "&gt;"}
    lines += [f"| {kind} | {where} | {''.join(cell.get(c, c) for c in text)} |" for kind, where, text in rows]
    return "\n".join(lines) + "\n"

# Run by the probed Python itself: standard library only, so it works on any Python 3.
_PROBE = r"""
import importlib, json, sys, sysconfig
from pathlib import Path

def libpython():
    libdir = sysconfig.get_config_var("LIBDIR") or ""
    for key in ("INSTSONAME", "LDLIBRARY"):
        name = sysconfig.get_config_var(key)
        if name and (name.endswith((".so", ".dylib")) or ".so." in name):
            path = Path(libdir) / name
            if path.is_file():
                return str(path)
    return None

modules = {}
for name in sys.argv[1:]:
    try:
        module = importlib.import_module(name)
        modules[name] = {"site": str(Path(module.__file__).resolve().parents[1]),
                         "version": getattr(module, "__version__", "?")}
    except Exception as exc:
        modules[name] = {"error": f"{type(exc).__name__}: {exc}"}
print(json.dumps({"executable": sys.executable, "version": sys.version.split()[0],
                  "minor": "%d.%d" % sys.version_info[:2], "base_prefix": sys.base_prefix,
                  "libpython": libpython(), "modules": modules}))
"""


def probe(python: str | Path | None = None, *, isolated_site: bool = False,
          env: Mapping[str, str] | None = None) -> dict[str, Any]:
    """Ask a Python about itself: version, shared libpython, numpy and scipy (imported).

    Parameters
    ----------
    python : path, optional
        The interpreter (default: this one).
    isolated_site : bool
        Run it with ``-S`` (no site-packages): numpy and scipy then come from
        ``PYTHONPATH`` alone, as in the interpreter a native host embeds.
    env : mapping, optional
        The environment (default: this process's).

    Raises
    ------
    ParameterError
        The interpreter cannot be run.
    """
    from ..core.params import ParameterError

    exe = str(python or sys.executable)
    cmd = [exe, *(["-S"] if isolated_site else []), "-c", _PROBE, *REQUIRED_MODULES]
    try:
        proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120,
                              env=dict(os.environ if env is None else env))
    except (OSError, subprocess.SubprocessError) as exc:
        raise ParameterError(f"--python: cannot run {exe}: {exc}") from None
    if proc.returncode != 0:
        raise ParameterError(f"--python: {exe} failed: {proc.stderr.strip()[-500:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def fmu_env(python: str | Path | None = None) -> str:
    """Shell lines that let a *native* FMI importer run the pythonfmu FMUs with a given Python.

    ``LD_PRELOAD`` names its shared libpython, ``PYTHONPATH`` the site-packages it
    imports numpy and scipy from, ``PYTHONHOME`` its prefix (where the embedded
    interpreter finds the standard library).  Python hosts (fmpy, libcosimpy) need none
    of them, but their Python needs numpy and scipy.
    """
    info = probe(python)
    lines = [f"# Python {info['version']} ({info['executable']})"]
    if info["libpython"] is None:
        lines.append("# WARNING: this Python has no shared libpython (built without --enable-shared);"
                     " native FMI importers cannot load the FMUs with it.")
    else:
        lines.append(f"export LD_PRELOAD={info['libpython']}")
    paths: list[str] = []
    for name, found in info["modules"].items():
        if "site" not in found:
            lines.append(f"# WARNING: {name} is not installed for this Python.")
        elif found["site"] not in paths:
            paths.append(found["site"])
    if paths:
        lines.append("export PYTHONPATH=" + os.pathsep.join(paths))
    lines.append(f"export PYTHONHOME={info['base_prefix']}")
    return "\n".join(lines)


@dataclass(frozen=True)
class Check:
    """One line of :func:`check_host`: what was checked, whether it holds, what to do if not."""

    what: str
    ok: bool
    detail: str
    fix: str = ""


def check_host(python: str | Path | None = None, *, native: bool = True,
               env: Mapping[str, str] | None = None) -> list[Check]:
    """Check a host setup for the pythonfmu FMUs; one :class:`Check` per requirement.

    Parameters
    ----------
    python : path, optional
        The Python the host uses (a Python host) or embeds (a native host: the one whose
        libpython is preloaded); default this one.
    native : bool
        A native (non-Python) host: also check the shared libpython, ``LD_PRELOAD``
        (from ``env``), that numpy and scipy import from ``PYTHONPATH`` alone and that
        ``PYTHONHOME`` names that Python's prefix.
    env : mapping, optional
        The host's environment (default: this process's).
    """
    env = dict(os.environ if env is None else env)
    info = probe(python, env=env)
    who = f"Python {info['version']} ({info['executable']})"
    checks = []
    for name, found in info["modules"].items():
        checks.append(Check(f"{name} importable by {who}", "site" in found,
                            f"{name} {found['version']} in {found['site']}" if "site" in found else found["error"],
                            f"{info['executable']} -m pip install numpy scipy"))
    if not native:
        return checks
    lib = info["libpython"]
    checks.append(Check("shared libpython", lib is not None, lib or "none: this Python was built without "
                        "--enable-shared", "use a Python built with --enable-shared (most distribution and "
                        "pyenv builds with PYTHON_CONFIGURE_OPTS=--enable-shared)"))
    preload = [p for p in env.get("LD_PRELOAD", "").replace(":", " ").split() if "libpython" in Path(p).name]
    want = f"libpython{info['minor']}"
    good = [p for p in preload if Path(p).name.startswith(want) and Path(p).is_file()]
    checks.append(Check(f"LD_PRELOAD names {want}", bool(good),
                        f"LD_PRELOAD={env.get('LD_PRELOAD', '')!r}" if env.get("LD_PRELOAD") else "LD_PRELOAD is not set",
                        f"export LD_PRELOAD={lib}" if lib else "no shared libpython to preload"))
    embedded = probe(python, isolated_site=True, env={k: v for k, v in env.items() if k != "LD_PRELOAD"})
    for name, found in embedded["modules"].items():
        checks.append(Check(f"{name} importable from PYTHONPATH alone (the embedded interpreter)", "site" in found,
                            f"from {found['site']}" if "site" in found else
                            f"PYTHONPATH={env.get('PYTHONPATH', '')!r}: {found['error']}",
                            f"eval \"$(asteroid-hover fmu-env{f' --python {python}' if python else ''})\" "
                            "(sets LD_PRELOAD, PYTHONPATH and PYTHONHOME)"))
    home = env.get("PYTHONHOME", "")
    stdlib = Path(home) / "lib" / f"python{info['minor']}" / "os.py"
    checks.append(Check("PYTHONHOME names the standard library of the embedded Python", bool(home) and stdlib.is_file(),
                        f"PYTHONHOME={home!r}" + ("" if not home or stdlib.is_file() else f": no {stdlib}")
                        if home else "PYTHONHOME is not set (a host that hides the standard library then fails)",
                        f"export PYTHONHOME={info['base_prefix']}"))
    return checks


def check_native_fmus(fmu_dir: str | Path = "build/fmus") -> list[Check]:
    """Check the native FMUs for this platform: each built one has a binary for it.

    Nothing else to check: they need no Python and no settings.  Not built yet: a C
    compiler must be there for ``build-fmus`` (the FMUs are compiled here).
    """
    from fmpy import platform, platform_tuple  # the binaries/ folder names of this platform

    paths = [p for v in FMI_VERSIONS for p in native_paths(fmu_dir, v).values()]
    built = [p for p in paths if p.is_file()]
    if not built:
        cc = shutil.which("cc")
        return [Check("native FMUs built, or a C compiler to build them", cc is not None,
                      f"none in {Path(fmu_dir) / 'native'}; `asteroid-hover build-fmus` compiles them with {cc}"
                      if cc else f"none in {Path(fmu_dir) / 'native'} and no `cc` on the PATH",
                      "install a C compiler (Debian: apt-get install gcc), then asteroid-hover build-fmus")]
    checks = []
    for path in built:
        folder = platform if path.parent.name == "fmi2" else platform_tuple
        with zipfile.ZipFile(path) as z:
            binaries = sorted(n for n in z.namelist() if n.startswith(f"binaries/{folder}/"))
        checks.append(Check(f"{path} has a {folder} binary", bool(binaries), ", ".join(binaries) or
                            f"no binaries/{folder}/ (built on another platform)",
                            "asteroid-hover build-fmus on this machine, or compile sources/ (docs/fmus.md)"))
    return checks
