"""Fuzz tests of the faults and bad input of issues 16 and 27 (bounded in time).

``test_fmu_fuzz``: random FMI call sequences over the pythonfmu FMUs and the native FMI 2.0
FMUs (parameters, inputs, step sizes and times, out-of-order calls, wrong-type and unknown
references, the other FMU's state, foreign serialised bytes), run in child processes
(``fuzz_fmu_child.py``) so that a crash is counted, not fatal.  Asserted for each kind: no
host crash, no fmi2Fatal (a slave method never raises), no getReal returning a non-finite
value without an error status, and a log line for every non-OK status; and that the two
kinds behave alike: the same seed, the same operations, the same worst status and the same
messages operation by operation.

``test_native_fmus_under_sanitizers``: the native FMUs' sources built with AddressSanitizer
and UBSan, driven by the bare C host (``tests/c_host/host.c``) in FMI 2.0 and 3.0 through
the FMU-state cases (the other model's state, freed states, random bytes, a random body
behind a valid header, bit flips, short buffers), the robust law's unbounded steps, huge
inputs and directional/adjoint derivative calls (valid and invalid): no sanitizer finding, no crash, every non-OK status logged, no non-finite value
with OK or Warning.
"""

from __future__ import annotations

import json
import os
import re
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from fmpy import extract


HERE = Path(__file__).resolve().parent
#: Trials per case and cases of test_fmu_fuzz (trial i is seeded by i alone, so the split does not change
#: the trials).  Each case runs its trials in one child process per kind (a start-up each, 1.7 s with
#: pythonfmu) and checks them whole, so that pytest-xdist can run the cases on different workers.
TRIALS_PER_CASE, CASES, SEED = 160, 2, 16
KINDS = ("pythonfmu", "native")
#: pythonfmu 0.7.0 deserialises on the class (it cannot log there), so bytes that are no
#: state of the FMU are refused at the next setFMUstate, where the native FMUs refuse them at
#: deSerializeFMUstate: the kinds agree on the reason, given by either call.
_STATE_REFUSAL = re.compile(r"^(?P<who>[^:]+): (?:deSerializeFMUstate|setFMUstate): (?P<why>.*); "
                            r"(?:refused|ignored, the instance is unchanged)$", re.S)


@pytest.fixture(scope="module")
def extracted(fmu_dir, native_fmus):
    dirs = {("pythonfmu", p.stem): extract(str(p)) for p in sorted(Path(fmu_dir).glob("*.fmu"))}
    dirs.update({("native", m): extract(str(p)) for m, p in native_fmus[2].items()})
    yield dirs
    for d in dirs.values():
        shutil.rmtree(d, ignore_errors=True)


def _run_child(extracted: dict, kind: str, first: int, n: int) -> tuple[list[dict], int]:
    """Trials first .. first + n - 1 in child processes; a crash ends a child, the next one resumes."""
    done: list[dict] = []
    crashes = 0
    index = first
    while index < first + n:
        proc = subprocess.run(
            [sys.executable, str(HERE / "fuzz_fmu_child.py"), extracted[kind, "AsteroidSpacecraft"],
             extracted[kind, "HoveringController"], str(SEED), str(index), str(first + n - index)],
            capture_output=True, text=True, timeout=300, env={**os.environ, "PYTHONWARNINGS": "ignore"})
        lines = [json.loads(x) for x in proc.stdout.splitlines() if x.startswith("{")]
        done += lines
        index += len(lines)
        if proc.returncode != 0:  # the trial `index` (or, past the last one, the exit) crashed the host
            crashes += 1
            done.append({"trial": index, "crashed": proc.returncode, "at_exit": index >= first + n,
                         "stderr": proc.stderr[-2000:]})
            index += 1
    return done, crashes


def _normalised(trace: list) -> list:
    """A trial's trace as the kinds must agree on it: per operation, the worst status and the
    messages (FMU-state refusals by their reason, whichever call gave it)."""
    def norm(message: str) -> str:
        m = _STATE_REFUSAL.match(message)
        return f"{m['who']}: FMU state refused: {m['why']}" if m else message
    return [(status, sorted(map(norm, messages))) for _, status, messages, _ in trace]


@pytest.mark.parametrize("case", range(CASES))
def test_fmu_fuzz(extracted, capsys, case):
    """Trials ``case * TRIALS_PER_CASE`` on, each kind in a child process (see the module notes)."""
    runs = {}
    for kind in KINDS:
        t0 = time.perf_counter()
        trials, crashes = _run_child(extracted, kind, case * TRIALS_PER_CASE, TRIALS_PER_CASE)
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
            print(f"\nFMU fuzz, {kind}, case {case}: {len(trials)} trials in 1+{crashes} processes, "
                  f"{sum(t.get('calls', 0) for t in trials)} calls, statuses {counts}, crashes {crashes}, "
                  f"non-finite without an error status {len(ok_nonfinite)}, unlogged non-OK {len(unlogged)}, "
                  f"{wall:.1f} s")
        assert crashes == 0, [t for t in trials if "crashed" in t][:2]
        assert len(trials) == TRIALS_PER_CASE
        assert counts.get("Fatal", 0) == 0
        assert not ok_nonfinite, ok_nonfinite[:5]
        assert not unlogged, unlogged[:5]
        # the fuzzer reached the faults it is for: discarded steps and stepping that worked
        assert counts.get("Discard", 0) > 20 and counts.get("OK", 0) > 1000
        runs[kind] = {t["trial"]: t for t in trials}
    # the two kinds alike: the same statuses and messages, operation by operation
    differ = [(i, a["trace"], runs["native"][i]["trace"]) for i, a in runs["pythonfmu"].items()
              if _normalised(a["trace"]) != _normalised(runs["native"][i]["trace"])]
    n_ops = sum(len(t["trace"]) for t in runs["native"].values())
    n_faults = sum(st >= 2 for t in runs["native"].values() for _, st, _, _ in t["trace"])
    with capsys.disabled():
        print(f"kinds alike: {len(runs['native']) - len(differ)} of {len(runs['native'])} trials, {n_ops} "
              f"operations ({n_faults} refused or discarded)")
    if differ:
        i, a, b = differ[0]
        first = next(k for k, (x, y) in enumerate(zip(_normalised(a), _normalised(b))) if x != y)
        pytest.fail(f"{len(differ)} trials differ; trial {i}, operation {first}: pythonfmu {a[first]} != "
                    f"native {b[first]}")
    assert n_faults > 1000


# --------------------------------------------------------------------------- native FMUs under sanitizers
# A copy of both native FMUs' sources/, built with AddressSanitizer and UndefinedBehaviorSanitizer
# (every finding fatal), driven by the bare C host of tests/c_host in FMI 2.0 and FMI 3.0: the
# FMU-state cases of issue 27 (the other model's state, a freed state, random bytes, a random
# body behind a valid header, bit flips, short buffers), unbounded steps of the robust law,
# huge inputs, the calls that returned Error silently, derivative calls (issue 26) and
# test_native_host's trials.
SANITIZE = ["-g", "-O1", "-fsanitize=address,undefined", "-fno-sanitize-recover=all", "-fno-omit-frame-pointer"]
#: The sources that are the same C in every FMU (compiled once); the rest (C_SOURCES) per model.
SHARED_SOURCES = ("ah_equations.c", "ah_forces.c", "ah_dop853.c", "ah_model.c")
SANITIZER_ENV = {"ASAN_OPTIONS": "halt_on_error=1:detect_leaks=1:abort_on_error=0:exitcode=99",
                 "UBSAN_OPTIONS": "halt_on_error=1:print_stacktrace=1"}
#: The first bytes of a serialised native state (magic, size, GUID) that "B" keeps.
STATE_HEADER = 72
PLANT, CONTROLLER = "AsteroidSpacecraft", "HoveringController"


def _sanitizers_work(tmp: Path) -> bool:
    src = tmp / "probe.c"
    src.write_text("#include <stdlib.h>\nint main(void) { char *p = malloc(2); p[1] = 0; free(p); return 0; }\n")
    proc = subprocess.run(["cc", *SANITIZE, str(src), "-o", str(tmp / "probe")], capture_output=True)
    return proc.returncode == 0 and subprocess.run([str(tmp / "probe")]).returncode == 0


@pytest.fixture(scope="module")
def sanitized(native_fmus, tmp_path_factory):
    """{FMI version: (host, config, state sizes by model)} of the sanitizer build."""
    from fmpy import read_model_description
    from test_native_host import HOST, _config

    from asteroid_hover.fmu.native import C_SOURCES, FMI_HEADER_DIR

    tmp = tmp_path_factory.mktemp("sanitized")
    if shutil.which("cc") is None or not _sanitizers_work(tmp):
        if os.environ.get("CI"):
            pytest.fail("CI needs cc with AddressSanitizer and UBSan (Debian: gcc, libasan8, libubsan1)")
        pytest.skip("no cc with -fsanitize=address,undefined")
    out = {}
    objects: list[str] = []
    for version in (2, 3):
        extracted = {}
        for model in (PLANT, CONTROLLER):
            root = Path(extract(str(native_fmus[version][model]), unzipdir=str(tmp / f"{model}{version}")))
            src = root / "sources"
            if not objects:  # the equations and numerics: the same C in every FMU
                for name in SHARED_SOURCES:
                    obj = tmp / f"{name}.o"
                    subprocess.run(["cc", *SANITIZE, "-fPIC", "-std=c99", "-c", str(src / name), "-o", str(obj)],
                                   check=True)
                    objects.append(str(obj))
            lib = root / "binaries" / "sanitized" / f"{model}.so"
            lib.parent.mkdir(parents=True)
            glue = [str(src / n) for n in (*(n for n in C_SOURCES if n not in SHARED_SOURCES), f"fmi{version}.c")]
            subprocess.run(["cc", *SANITIZE, "-shared", "-fPIC", "-std=c99", f"-I{src}", *glue, *objects, "-o",
                            str(lib), "-lm"], check=True)
            extracted[model] = (read_model_description(str(root)), root)
        host = tmp / f"host{version}"
        subprocess.run(["cc", *SANITIZE, "-std=c99", "-D_POSIX_C_SOURCE=200809L", *(["-DFMI3"] if version == 3 else []),
                        f"-I{FMI_HEADER_DIR}", str(HOST), "-o", str(host), "-ldl", "-lm"], check=True)
        cfg = _config(extracted, tmp / f"host{version}.cfg", platform="sanitized")
        out[version] = (host, cfg, extracted)
    return out


def _state_trials(extracted, version: int, n: int, seed: int = 27):
    """(model, ops, expectation) of the FMU-state, step-budget and huge-input cases; an
    expectation maps an op index to "bad" (non-OK with a log line), "ok" or "any"."""
    rng = np.random.default_rng(seed)
    for _ in range(n):
        mi = int(rng.integers(2))
        md = extracted[(PLANT, CONTROLLER)[mi]][0]
        vr = {v.name: v.valueReference for v in md.modelVariables}
        out = vr["Pi[1]" if mi == 0 else "T[1]"]
        size = STATE_HEADER + 8 * int(rng.integers(1, 600))  # a plausible length; the real one is also tried
        kind = rng.choice(["foreign", "freed", "blob", "body", "flip", "short", "roundtrip", "other_bytes",
                           "budget", "huge", "silent", "derivative"])
        if kind == "foreign":  # the other model's state: set, get reusing it, free, serialise
            yield mi, ["i", "x", "O 0", "P 0", "G 0", "F 0", "Q 0 4096", "d 0 1", f"g {out}"], \
                {3: "bad", 4: "bad", 5: "bad", 6: "bad", 7: "ok", 8: "ok"}
        elif kind == "freed":  # set, get, free, serialise a freed state
            yield mi, ["i", "x", "G 0", "F 0", "P 0", "G 0", "F 0", "Q 0 4096", "R 0 1", "d 0 1", f"g {out}"], \
                {3: "ok", 4: "bad", 5: "bad", 6: "bad", 7: "bad", 8: "bad", 9: "ok", 10: "ok"}
        elif kind == "blob":  # random bytes of a random length
            length = int(rng.choice([0, 1, 8, STATE_HEADER - 1, STATE_HEADER, size, int(rng.integers(1, 20_000))]))
            yield mi, ["i", "x", f"Z 1 {length}", "P 1", "d 0 1"], {2: "bad", 3: "bad", 4: "ok"}
        elif kind == "body":  # a valid header, a random body
            yield mi, ["i", "x", f"B 1 {STATE_HEADER}", "P 1", "d 0 1"], {2: "bad", 3: "bad", 4: "ok"}
        elif kind == "flip":  # one bit of a real state flipped: refused, or a state that steps safely
            bit = int(rng.integers(0, 8 * 2300))
            yield mi, ["i", "x", "d 0 1", f"X 1 {bit}", "P 1", "d 1 1", f"g {out}", "G 1", "R 1 2", "P 2",
                       "d 2 1"], {k: "any" for k in range(3, 11)}
        elif kind == "short":  # serialising into a buffer too short
            yield mi, ["i", "x", "G 0", f"Q 0 {int(rng.choice([0, 1, STATE_HEADER, 1000]))}"], {2: "ok", 3: "bad"}
        elif kind == "roundtrip":
            yield mi, ["i", "x", "d 0 1", "G 0", "R 0 1", "P 1", "d 1 1", "P 0", "d 1 1"], \
                {k: "ok" for k in range(2, 9)}
        elif kind == "other_bytes":  # the other model's serialised state
            yield mi, ["i", "x", "Y 1", "P 1"], {2: "bad", 3: "bad"}
        elif kind == "budget":  # the robust law's observers over huge steps: Discard at once
            h = str(rng.choice(["1e7", "1e9", "1e12", "1e300"]))
            yield 1, ["i", f"si {_vr(extracted, CONTROLLER, 'law')} 3", "x", f"d 0 {h}", "d 0 10"], \
                {1: "ok", 3: "bad", 4: "ok"}
        elif kind == "huge":  # huge finite inputs: Error (never a Warning with a non-finite value)
            name, value = [("Pi[3]", "-1e308"), ("P[2]", "1e154"), ("R[1]", "1e154")][int(rng.integers(3))]
            cvr = _vr(extracted, CONTROLLER, name)
            yield 1, ["i", "x", f"sr {cvr} {value}", f"g {_vr(extracted, CONTROLLER, 'T[1]')}", "d 0 1"], \
                {2: "ok", 3: "any", 4: "any"}
        elif kind == "derivative":  # directional (and FMI 3.0 adjoint) derivatives, in and after initialisation
            yield mi, *_derivative_trial(md, version, rng)
        else:  # calls that used to return Error without a log line
            ops = ["i", "x", "e 1", "e 0", "G 0", "Q 0 3"] + (["c"] if version == 2 else [])
            yield mi, ops, {2: "bad", 3: "ok", 4: "ok", 5: "bad", **({6: "bad"} if version == 2 else {})}


def _derivative_trial(md, version: int, rng) -> tuple[list[str], dict[int, str]]:
    """Derivative calls (FMI 3.0: the adjoint too), in or after initialisation, with a valid or an
    invalid unknown (an output; a parameter, an input, no variable) or known (an input; a
    parameter, an output that is no state, no variable, FMI 3.0's time) and a finite or a
    non-finite seed: Error with a log line for every invalid call, OK for a valid one (the
    sensitivity finite; energy_error and a seed of 1e308 may have none)."""
    by = {c: [v for v in md.modelVariables if v.causality == c] for c in ("output", "input", "parameter")}
    states = {id(v.derivative) for v in md.modelVariables if v.derivative is not None}  # knowns as well

    def pick(variables) -> int:
        return variables[int(rng.integers(len(variables)))].valueReference

    unknown, known = pick(by["output"]), pick(by["input"])
    seed = str(rng.choice(["1", "-0.25", "1e308", "nan", "inf"]))
    bad_unknowns = [pick(by["parameter"]), pick(by["input"]), 10**6]
    bad_knowns = [pick(by["parameter"]), pick([v for v in by["output"] if id(v) not in states]), 10**6,
                  *(v.valueReference for v in md.modelVariables if v.causality == "independent")]
    which = rng.random()
    if which < 0.25:
        unknown = bad_unknowns[int(rng.integers(len(bad_unknowns)))]
    elif which < 0.5:
        known = bad_knowns[int(rng.integers(len(bad_knowns)))]
    valid = which >= 0.5 and seed not in ("nan", "inf")
    energy = unknown in {v.valueReference for v in by["output"] if v.name == "energy_error"}
    expect = ("any" if seed == "1e308" or energy else "ok") if valid else "bad"
    ops = ["i"] + (["x"] if rng.random() < 0.7 else []) + [f"{op} {unknown} {known} {seed}"
                                                            for op in ("D", "A")[:version - 1]]
    return ops, {i: expect for i, op in enumerate(ops) if op[0] in "DA"}


def _vr(extracted, model: str, name: str) -> int:
    return next(v.valueReference for v in extracted[model][0].modelVariables if v.name == name)


def _run_host(host: Path, cfg: Path, trials: list, tmp: Path, env: dict) -> tuple[dict, str]:
    """Run the trials in one host process; (counts, stderr).  Asserts the expectations, a log
    line for every non-OK status, and no non-finite value with OK or Warning."""
    script = tmp / "trials.txt"
    script.write_text("".join(f"{mi} {k} | {' ; '.join(ops)}\n" for k, (mi, ops, _) in enumerate(trials)))
    proc = subprocess.run([str(host), "fuzz", str(cfg), str(script)], capture_output=True, text=True, timeout=600,
                          env={"PATH": os.environ.get("PATH", ""), **env})
    findings = [x for x in proc.stderr.splitlines() if "Sanitizer" in x or "runtime error" in x]
    assert proc.returncode == 0 and not findings, f"host failed ({proc.returncode}): {proc.stderr[-3000:]}"
    lines = proc.stdout.splitlines()
    assert len(lines) == len(trials)
    counts = {"calls": 0, "non_ok": 0, "unlogged": 0, "nonfinite_ok": 0, "flips_refused": 0, "flips": 0}
    for (mi, ops, expect), line in zip(trials, lines):
        nums = [int(x) for x in line.split()]
        statuses, logs, finite = nums[0::3], nums[1::3], nums[2::3]
        assert len(statuses) == len(ops), (mi, ops, line)
        counts["calls"] += len(ops)
        counts["non_ok"] += sum(st != 0 for st in statuses)
        counts["unlogged"] += sum(st != 0 and lg == 0 for st, lg in zip(statuses, logs))
        counts["nonfinite_ok"] += sum(not f for f in finite)
        for k, what in expect.items():
            st, lg = statuses[k], logs[k]
            assert st != 4, (mi, ops, k, statuses)  # never Fatal
            if what == "bad":
                assert st >= 2 and lg >= 1, (mi, ops, k, statuses, logs)
            elif what == "ok":
                assert st == 0, (mi, ops, k, statuses, logs)
        if len(ops) > 3 and ops[3].startswith("X"):
            counts["flips"] += 1
            counts["flips_refused"] += statuses[3] != 0
    assert counts["unlogged"] == 0 and counts["nonfinite_ok"] == 0, counts
    return counts, proc.stderr


@pytest.mark.sanitizers
@pytest.mark.parametrize("version", [2, 3])
def test_native_fmus_under_sanitizers(sanitized, version, tmp_path, capsys):
    """0 sanitizer findings (ASan, UBSan, LeakSanitizer at exit), 0 host crashes, 0 non-OK
    without a log line, 0 non-finite values with OK or Warning, every bad state refused."""
    from test_native_host import _trials

    host, cfg, extracted = sanitized[version]
    trials = list(_state_trials(extracted, version, 2000))
    if version == 2:  # test_native_host's parameter, input, step and call-order trials too
        trials += list(_trials(extracted, 1000, seed=27))
    t0 = time.perf_counter()
    counts, _ = _run_host(host, cfg, trials, tmp_path, SANITIZER_ENV)
    with capsys.disabled():
        print(f"\nsanitized native FMI {version}.0: {len(trials)} trials, {counts['calls']} calls, "
              f"{counts['non_ok']} non-OK (all logged), {counts['flips']} bit flips ({counts['flips_refused']} "
              f"refused), 0 findings, {time.perf_counter() - t0:.1f} s")
    assert counts["flips"] > 20 and 0 < counts["flips_refused"] < counts["flips"]
