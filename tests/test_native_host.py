"""The native FMUs in a host written in C (FMI headers and dlopen only): no Python anywhere.

The host (``tests/c_host/host.c``) is compiled here with ``cc`` (and for win64 with
mingw-w64, run under wine64).  It runs the closed loop with the FMUs' default parameters
(the paper's body, z0 of eq 67, the full law) and prints the final state; the same loop
driven from Python through fmpy on the same binaries must give the same bits.  The fuzz
test feeds it invalid parameters, inputs, step sizes and calls out of order.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract, read_model_description

from asteroid_hover.core.components import INPUT_NAMES, STATE_SCALE
from asteroid_hover.core.dynamics import STATE_NAMES
from asteroid_hover.fmu.native import FMI_HEADER_DIR

from native_lib import Fmi2

HOST = Path(__file__).parent / "c_host" / "host.c"
PLANT, CONTROLLER = "AsteroidSpacecraft", "HoveringController"
N_STEPS = 1000


def _compile(compiler: str, out: Path) -> Path:
    libs = [] if compiler.endswith("mingw32-gcc") else ["-ldl"]
    subprocess.run([compiler, "-O2", "-std=c99", "-D_POSIX_C_SOURCE=200809L", f"-I{FMI_HEADER_DIR}", str(HOST),
                    "-o", str(out), *libs, "-lm"], check=True)
    return out


@pytest.fixture(scope="module")
def extracted(native_fmus):
    return {m: (read_model_description(str(native_fmus[2][m])), Path(extract(str(native_fmus[2][m]))))
            for m in (PLANT, CONTROLLER)}


def _config(extracted, path: Path, platform: str = "linux64", ext: str = ".so", win: bool = False) -> Path:
    lines = []
    for m in (PLANT, CONTROLLER):
        md, root = extracted[m]
        lib = root / "binaries" / platform / f"{m}{ext}"
        lines += ["Z:" + str(lib).replace("/", "\\") if win else str(lib), md.guid]
    vr = {m: {v.name: v.valueReference for v in extracted[m][0].modelVariables} for m in (PLANT, CONTROLLER)}
    lines += [str(vr[PLANT][n]) for n in INPUT_NAMES] + [str(vr[PLANT][n]) for n in STATE_NAMES]
    lines += [str(vr[CONTROLLER][n]) for n in STATE_NAMES] + [str(vr[CONTROLLER][n]) for n in INPUT_NAMES]
    path.write_text("\n".join(lines) + "\n")
    return path


def _python_loop(native_fmus) -> np.ndarray:
    """The host's loop (zero-order hold, Gauss-Seidel, h = 1 s) through fmpy."""
    plant, ctrl = Fmi2(native_fmus[2][PLANT], "plant"), Fmi2(native_fmus[2][CONTROLLER], "controller")
    try:
        assert plant.init() == 0 and ctrl.init() == 0
        vz, vcz = [plant.vr[n] for n in STATE_NAMES], [ctrl.vr[n] for n in STATE_NAMES]
        vcu, vu = [ctrl.vr[n] for n in INPUT_NAMES], [plant.vr[n] for n in INPUT_NAMES]
        t = 0.0
        for _ in range(N_STEPS):
            ctrl.fmu.setReal(vcz, plant.fmu.getReal(vz))
            plant.fmu.setReal(vu, ctrl.fmu.getReal(vcu))
            plant.fmu.doStep(t, 1.0)
            ctrl.fmu.doStep(t, 1.0)
            t += 1.0
        return np.array(plant.fmu.getReal(vz))
    finally:
        plant.close()
        ctrl.close()


@pytest.fixture(scope="module")
def host(tmp_path_factory):
    if shutil.which("cc") is None:
        pytest.skip("no C compiler (cc)")
    return _compile("cc", tmp_path_factory.mktemp("host") / "host")


def test_c_host_runs_the_closed_loop_with_an_empty_environment(host, extracted, native_fmus, tmp_path):
    cfg = _config(extracted, tmp_path / "host.cfg")
    proc = subprocess.run(["env", "-i", str(host), "run", str(cfg), str(N_STEPS)], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr
    z = np.array([float(x) for x in proc.stdout.split()])
    assert z.shape == (18,) and np.all(np.isfinite(z))
    assert np.array_equal(z, _python_loop(native_fmus))  # the same binary, the same calls: the same bits


def test_win64_binaries_under_wine(extracted, native_fmus, tmp_path, host):
    """A host cross-compiled for win64 runs the win64 plant and controller under wine64 and
    matches the linux64 run to 1e-12 of each state block's scale (STATE_SCALE, as the other
    agreement tests): another compiler and C library (mingw's pow, sin, cos differ from glibc's
    in the last bit), so round-off only; measured ~2e-13."""
    mingw = shutil.which("x86_64-w64-mingw32-gcc")
    wine = shutil.which("wine64") or next((p for p in ("/usr/lib/wine/wine64",) if os.path.exists(p)), None)
    if mingw is None or wine is None:
        pytest.skip("win64 check needs x86_64-w64-mingw32-gcc and wine64 (Debian: gcc-mingw-w64-x86-64 wine64)")
    if not (extracted[PLANT][1] / "binaries" / "win64").is_dir():
        pytest.skip("the FMUs were built without win64 binaries (no mingw-w64 at build time)")
    exe = _compile(mingw, tmp_path / "host.exe")
    cfg = _config(extracted, tmp_path / "host_win.cfg", "win64", ".dll", win=True)
    env = {"PATH": os.environ.get("PATH", ""), "HOME": str(tmp_path), "WINEPREFIX": str(tmp_path / "wine"),
           "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}
    proc = subprocess.run([wine, str(exe), "run", "Z:" + str(cfg).replace("/", "\\"), str(N_STEPS)], env=env,
                          capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    z_win = np.array([float(x) for x in proc.stdout.split()])
    lin = subprocess.run([str(host), "run", str(_config(extracted, tmp_path / "host.cfg")), str(N_STEPS)],
                         capture_output=True, text=True, check=True)
    z_lin = np.array([float(x) for x in lin.stdout.split()])
    err = np.abs(z_win - z_lin) / STATE_SCALE
    assert err.max() <= 1e-12, err
