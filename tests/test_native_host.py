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
import tempfile
from pathlib import Path

import numpy as np
import pytest
from filelock import FileLock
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
    # CI installs both (.ci/run): there a missing tool is an error, elsewhere a skip
    missing = pytest.fail if os.environ.get("CI") == "true" else pytest.skip
    if mingw is None or wine is None:
        missing("win64 check needs x86_64-w64-mingw32-gcc and wine64 (Debian: gcc-mingw-w64-x86-64 wine64)")
    if not (extracted[PLANT][1] / "binaries" / "win64").is_dir():
        missing("the FMUs were built without win64 binaries (no mingw-w64 at build time)")
    exe = _compile(mingw, tmp_path / "host.exe")
    cfg = _config(extracted, tmp_path / "host_win.cfg", "win64", ".dll", win=True)
    # One wine prefix per machine (creating it takes ~20 s; later runs reuse it), used under a file lock
    # beside it: suites run at once (tools/loaded_test_runs.sh) never create it together.
    prefix = Path(tempfile.gettempdir()) / f"asteroid_hover_wine_{os.getuid()}"
    env = {"PATH": os.environ.get("PATH", ""), "HOME": str(tmp_path), "WINEPREFIX": str(prefix),
           "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}
    # The previous user's wineserver lingers a few seconds after its last client; a wine started while it
    # shuts down can exit 1 without a word (seen once in CI), so wait until it is gone (`wineserver -w`).
    server = shutil.which("wineserver") or next((p for p in ("/usr/lib/wine/wineserver64",) if os.path.exists(p)), None)
    with FileLock(prefix.with_name(prefix.name + ".lock")):
        if server is not None:
            subprocess.run([server, "-w"], env=env, capture_output=True, timeout=60)
        proc = subprocess.run([wine, str(exe), "run", "Z:" + str(cfg).replace("/", "\\"), str(N_STEPS)], env=env,
                              capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]
    z_win = np.array([float(x) for x in proc.stdout.split()])
    lin = subprocess.run([str(host), "run", str(_config(extracted, tmp_path / "host.cfg")), str(N_STEPS)],
                         capture_output=True, text=True, check=True)
    z_lin = np.array([float(x) for x in lin.stdout.split()])
    err = np.abs(z_win - z_lin) / STATE_SCALE
    assert err.max() <= 1e-12, err


# ------------------------------------------------------------------ fuzz
_VALUES = ["-1", "0", "nan", "inf", "-inf", "1e300", "-1e300"]
_INPUTS = ["nan", "inf", "-inf", "1e308", "-1e308"]
_STEPS = ["0", "-1", "1e-12", "1e6", "nan", "inf"]


def _trials(extracted, n: int, seed: int = 13):
    """(model, ops, expectation) triples; an expectation maps an op index to "bad" (a non-OK
    status with at least one log line), "ok", or "any" (OK, or non-OK with a log line)."""
    from test_native_fmus import _defaults, _python_message

    rng = np.random.default_rng(seed)
    mds = {m: extracted[m][0] for m in (PLANT, CONTROLLER)}
    params = {m: [v for v in mds[m].modelVariables if v.causality == "parameter"] for m in mds}
    kinds = {"Real": "sr", "Integer": "si", "Boolean": "sb"}
    for _ in range(n):
        mi = int(rng.integers(2))
        m = (PLANT, CONTROLLER)[mi]
        vr = {v.name: v.valueReference for v in mds[m].modelVariables}
        kind = rng.choice(["parameter", "input", "step", "order"], p=[0.4, 0.25, 0.15, 0.2])
        if kind == "parameter":
            v = params[m][int(rng.integers(len(params[m])))]
            value = str(rng.choice(_VALUES))
            if v.type != "Real":
                value = {"nan": "0", "inf": "9", "-inf": "-9", "1e300": "99", "-1e300": "-99"}.get(value, value)
            p = {**_defaults(mds[m]), v.name: float(value) if v.type == "Real" else int(value)}
            try:
                bad = _python_message(m, p) is not None
            except ArithmeticError:  # e.g. radius = 1e300: radius**2 overflows in Python
                bad = True
            ops = ["i", f"{kinds[v.type]} {v.valueReference} {value}", "x", "d 0 1"]
            yield mi, ops, {2: "bad", 3: "bad"} if bad else {2: "ok", 3: "any"}
        elif kind == "input":
            names = INPUT_NAMES if m == PLANT else STATE_NAMES
            name = names[int(rng.integers(len(names)))]
            value = str(rng.choice(_INPUTS))
            out = vr["Pi[1]" if m == PLANT else "T[1]"]
            finite = value in ("1e308", "-1e308")
            # A huge finite input may fail the integration (Discard) or give outputs that are not
            # finite (getReal: Error); a non-finite one must be refused.
            yield mi, ["i", "x", f"sr {vr[name]} {value}", "d 0 1", f"g {out}"], \
                {3: "any", 4: "any"} if finite else {3: "bad"}
        elif kind == "step":
            h = str(rng.choice(_STEPS))
            yield mi, ["i", "x", f"d 0 {h}"], {2: "ok" if h == "1e-12" else "any" if h == "1e6" else "bad"}
        else:
            name = params[m][int(rng.integers(len(params[m])))]
            seqs = [
                (["d 0 1"], {0: "bad"}),
                (["x"], {0: "bad"}),
                (["i", "i"], {1: "bad"}),
                (["i", "x", "x"], {2: "bad"}),
                (["i", "x", f"{kinds[name.type]} {name.valueReference} 1"], {2: "bad"}),
                (["i", "x", "t", "d 0 1"], {3: "bad"}),
                (["i", "x", f"sr {vr['Pi[1]' if m == PLANT else 'T[1]']} 1"], {2: "bad"}),
                (["i", "x", f"g {len(mds[m].modelVariables) + 5}"], {2: "bad"}),
                (["i", "x", "S", "d 0 1", "S"], {2: "ok", 3: "ok", 4: "ok"}),
            ]
            ops, exp = seqs[int(rng.integers(len(seqs)))]
            yield mi, ops, exp


def test_fuzz_no_crash_and_every_bad_input_reported(host, extracted, tmp_path):
    """1200 trials in two host processes (a crash would kill the host: zero crashes means both
    finish), each trial a fresh instance; every bad input returns non-OK with a log line."""
    cfg = _config(extracted, tmp_path / "host.cfg")
    trials = list(_trials(extracted, 1200))
    checked = 0
    for part in (trials[:600], trials[600:]):
        script = tmp_path / "trials.txt"
        script.write_text("".join(f"{mi} {' ; '.join(ops)}\n" for mi, ops, _ in part))
        proc = subprocess.run(["env", "-i", str(host), "fuzz", str(cfg), str(script)], capture_output=True,
                              text=True, timeout=300)
        assert proc.returncode == 0, f"host crashed ({proc.returncode}): {proc.stderr[-500:]}"
        lines = proc.stdout.splitlines()
        assert len(lines) == len(part)
        for (mi, ops, expect), out in zip(part, lines):
            nums = [int(x) for x in out.split()]
            statuses, logs, finite = nums[0::3], nums[1::3], nums[2::3]
            assert len(statuses) == len(ops) and all(finite), (mi, ops, statuses)
            for k, what in expect.items():
                st, lg = statuses[k], logs[k]
                if what == "bad":
                    assert st >= 2 and lg >= 1, (mi, ops, k, statuses, logs)
                elif what == "ok":
                    assert st == 0, (mi, ops, k, statuses, logs)
                else:
                    assert st == 0 or lg >= 1, (mi, ops, k, statuses, logs)
                checked += 1
    assert checked >= 1000
