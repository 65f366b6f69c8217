"""What an FMI host needs to run the pythonfmu FMUs, and a check of a given host setup.

The FMUs' native library (pythonfmu 0.7.0's ``libpythonfmu-export``) runs the slaves
in an embedded Python interpreter and does **not** link libpython:

* a *Python* host (fmpy, libcosimpy, anything running in a Python process) has the
  interpreter loaded already; the bundled model code then needs **numpy and scipy**
  importable by that Python (without scipy, libcosimpy reports only ``Unable to create
  execution from path``);
* a *native* host (fmusim, FMI Library, OMSimulator, commercial tools) must preload a
  shared libpython (``LD_PRELOAD``), and the embedded interpreter finds numpy and scipy
  only through ``PYTHONPATH``.  Without them the host fails with a message that never
  names them: an undefined ``_Py_NoneStruct``, a bind error, or a segmentation fault.

:func:`probe` asks a given Python (in a child process) for its libpython and where it
imports numpy and scipy from; :func:`fmu_env` turns that into the shell lines for a
native host, :func:`check_host` checks a host setup and says what is missing
(``asteroid-hover fmu-env``, ``asteroid-hover doctor``).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Mapping

__all__ = ["REQUIRED_MODULES", "RUNTIME_REQUIREMENTS", "Check", "probe", "fmu_env", "check_host"]

#: What the bundled model code imports besides the standard library.
REQUIRED_MODULES = ("numpy", "scipy")

#: One paragraph for the model descriptions and documentation/index.html.
RUNTIME_REQUIREMENTS = (
    "Runs Python (pythonfmu 0.7.0): the importing or embedded Python 3 needs numpy and scipy. "
    "Native (non-Python) importers must start with LD_PRELOAD=<shared libpython3.x> and "
    "PYTHONPATH=<site-packages with numpy and scipy>, else loading fails with e.g. "
    "'undefined symbol: _Py_NoneStruct' or a crash without a message; "
    "`asteroid-hover fmu-env` prints the settings, `asteroid-hover doctor` checks a setup.")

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
    """Shell lines that let a *native* FMI importer run these FMUs with a given Python.

    ``LD_PRELOAD`` names its shared libpython, ``PYTHONPATH`` the site-packages it
    imports numpy and scipy from.  Python hosts (fmpy, libcosimpy) need neither, but
    their Python needs numpy and scipy.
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
    lines.append("# only if the importer cannot find the standard library: "
                 f"export PYTHONHOME={info['base_prefix']}")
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
        (from ``env``) and that numpy and scipy import from ``PYTHONPATH`` alone.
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
                            "(sets LD_PRELOAD and PYTHONPATH)"))
    return checks
