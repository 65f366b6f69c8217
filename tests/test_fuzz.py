"""Fuzz tests of the faults and bad input of issue 16 (bounded in time).

``test_fmu_fuzz``: random FMI call sequences over both pythonfmu FMUs (parameters,
inputs, step sizes and times, out-of-order calls, wrong-type and unknown references,
the other FMU's state, foreign serialised bytes), run in child processes
(``fuzz_fmu_child.py``) so that a crash is counted, not fatal.  Asserted: no host
crash, no fmi2Fatal (a slave method never raises), no getReal returning fmi2OK with a
non-finite value, and a log line for every non-OK status.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from fmpy import extract

HERE = Path(__file__).resolve().parent
#: Trials per child process and child processes: about 30 s on one core.
TRIALS_PER_CHILD, CHILDREN, SEED = 40, 8, 16


@pytest.fixture(scope="module")
def extracted(fmu_dir):
    dirs = {p.stem: extract(str(p)) for p in sorted(Path(fmu_dir).glob("*.fmu"))}
    yield dirs
    for d in dirs.values():
        shutil.rmtree(d, ignore_errors=True)


def _run_child(extracted: dict, first: int, n: int) -> tuple[list[dict], int]:
    """Trials first .. first + n - 1 in child processes; a crash ends a child, the next one resumes."""
    done: list[dict] = []
    crashes = 0
    index = first
    while index < first + n:
        proc = subprocess.run(
            [sys.executable, str(HERE / "fuzz_fmu_child.py"), extracted["AsteroidSpacecraft"],
             extracted["HoveringController"], str(SEED), str(index), str(first + n - index)],
            capture_output=True, text=True, timeout=120, env={**os.environ, "PYTHONWARNINGS": "ignore"})
        lines = [json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{")]
        done += lines
        index += len(lines)
        if proc.returncode != 0:  # the trial `index` (or, past the last one, the exit) crashed the host
            crashes += 1
            done.append({"trial": index, "crashed": proc.returncode, "at_exit": index >= first + n,
                         "stderr": proc.stderr[-2000:]})
            index += 1
    return done, crashes


def test_fmu_fuzz(extracted, capsys):
    t0 = time.perf_counter()
    trials, crashes = [], 0
    for c in range(CHILDREN):
        got, n_crash = _run_child(extracted, c * TRIALS_PER_CHILD, TRIALS_PER_CHILD)
        trials += got
        crashes += n_crash
    wall = time.perf_counter() - t0
    statuses: dict[str, int] = {}
    for t in trials:
        for k, v in t.get("statuses", {}).items():
            statuses[k] = statuses.get(k, 0) + v
    names = {"0": "OK", "1": "Warning", "2": "Discard", "3": "Error", "4": "Fatal", "5": "Pending"}
    counts = {names[k]: v for k, v in sorted(statuses.items())}
    ok_nonfinite = [x for t in trials for x in t.get("ok_nonfinite", [])]
    unlogged = [x for t in trials for x in t.get("unlogged", [])]
    with capsys.disabled():
        print(f"\nFMU fuzz: {len(trials)} trials in {CHILDREN}+{crashes} processes, "
              f"{sum(t.get('calls', 0) for t in trials)} calls, statuses {counts}, crashes {crashes}, "
              f"OK with non-finite {len(ok_nonfinite)}, unlogged non-OK {len(unlogged)}, {wall:.1f} s")
    assert crashes == 0, [t for t in trials if "crashed" in t][:2]
    assert len(trials) == CHILDREN * TRIALS_PER_CHILD
    assert counts.get("Fatal", 0) == 0
    assert not ok_nonfinite, ok_nonfinite[:5]
    assert not unlogged, unlogged[:5]
    # the fuzzer reached the faults it is for: discarded steps and stepping that worked
    assert counts.get("Discard", 0) > 20 and counts.get("OK", 0) > 1000
