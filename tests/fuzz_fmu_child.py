"""Child process of the FMU fuzz test (tests/test_fuzz.py): random FMI call sequences.

Run as ``python fuzz_fmu_child.py PLANT_DIR CONTROLLER_DIR SEED FIRST N``: trials FIRST ...
FIRST + N - 1, each on a fresh plant and controller instance driven through fmpy's
``FMU2Slave``: parameters (good, extreme, non-finite), inputs, step sizes and times,
out-of-order calls, wrong-type and unknown value references, the other FMU's state and
foreign serialised bytes.  The same seed gives the same operations whatever the FMUs
(the pythonfmu FMUs or the native FMI 2.0 ones), so the parent compares the two kinds.
After each trial it prints one JSON line (flushed), so that the parent knows which trial
a crash of this process interrupted.

Per call it records the FMI status (0 OK ... 4 Fatal), whether a getReal returned a
non-finite value without raising (OK or Warning), and whether a non-OK status came with
a log line of status Discard or worse from that instance during the call.  Per operation
(one or a few calls) it records the trace the kinds must agree on: the worst of the
returned and the logged statuses (pythonfmu can return only OK, and Discard from doStep:
it reports a fault by an Error line), and the messages logged.
"""

from __future__ import annotations

import json
import math
import random
import sys
from ctypes import byref

from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)
from fmpy.logging import addLoggerProxy

LOG: list[tuple[str, int, str]] = []


def _logger(env, instance, status, category, message):
    LOG.append((instance.decode(), int(status), message.decode(errors="replace")))


CALLBACKS = fmi2CallbackFunctions()
CALLBACKS.logger = fmi2CallbackLoggerTYPE(_logger)
CALLBACKS.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
CALLBACKS.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
addLoggerProxy(byref(CALLBACKS))

REALS = [1.0, 0.5, -1.0, 0.0, 1e-300, -1e-300, 1e154, -1e154, 1e300, -1e300, 1e308, math.nan, math.inf, -math.inf,
         5000.0, 94.0, 0.3, 1e30]
INTS = [0, 1, 2, 3, -1, 4, 7, 2**31 - 1, -2**31]
TIMES = [0.0, 1.0, 1.5e7, 1e300, -1.0, math.nan, math.inf]
# (1e300 is in TIMES: a step of 1e300 s is only the step budget running out, seconds later)
STEPS = [1.0, 0.5, 10.0, 0.0, -1.0, 1e-300, math.nan, math.inf]


class Fmu:
    def __init__(self, directory: str, name: str):
        self.md = read_model_description(directory)
        self.name = name
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.by_kind: dict[tuple[str, str], list] = {}
        for v in self.md.modelVariables:
            self.by_kind.setdefault((v.causality, v.type), []).append(v)
        self.outputs = [v.valueReference for v in self.md.modelVariables if v.causality == "output"]
        self.slave = FMU2Slave(guid=self.md.guid, unzipDirectory=directory,
                               modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.slave.instantiate(loggingOn=True, callbacks=CALLBACKS)
        self.t = 0.0

    def vrs(self, causality: str, kind: str) -> list[int]:
        return [v.valueReference for v in self.by_kind.get((causality, kind), [])]


class Trial:
    def __init__(self, rng: random.Random):
        self.rng = rng
        self.statuses: dict[int, int] = {}
        self.ok_nonfinite: list[str] = []
        self.unlogged: list[str] = []
        self.calls = 0
        self.trace: list[list] = []  # per operation: [name, worst status, messages, calls]

    def call(self, fmu: Fmu, what: str, fn, *args):
        """Run one FMI call; returns (effective status, result): the worst of the returned status
        and the statuses logged by the instance (0 or 1: the call did what it was asked)."""
        n_log = len(LOG)
        self.calls += 1
        try:
            result, status = fn(*args), 0
        except FMICallException as exc:
            result, status = None, int(exc.status)
        self.statuses[status] = self.statuses.get(status, 0) + 1
        mine = [(s, m) for i, s, m in LOG[n_log:] if i == fmu.name]
        if status >= 2 and not any(s >= 2 for s, _ in mine):
            self.unlogged.append(f"{fmu.name} {what} -> {status}")
        if status == 0 and isinstance(result, list) and what.startswith("getReal"):
            if not all(math.isfinite(v) for v in result):
                self.ok_nonfinite.append(f"{fmu.name} {what}: {result}")
        effective = max([status] + [s for s, _ in mine])
        if self.trace:
            entry = self.trace[-1]
            entry[1] = max(entry[1], effective)
            entry[2] += [m for _, m in mine]
            entry[3].append(what)
        return effective, result

    # ------------------------------------------------------------------ operations
    def op(self, fmu: Fmu, other: Fmu) -> None:
        self.trace.append([f"{fmu.name.split('_')[0]} op", 0, [], []])
        self._op(fmu, other)

    def _op(self, fmu: Fmu, other: Fmu) -> None:
        r, s = self.rng, fmu.slave
        kind = r.choice(["param", "param", "input", "input", "step", "step", "step", "outputs", "outputs",
                         "setup", "enter", "exit", "wrongtype", "foreign_state", "foreign_bytes", "own_state",
                         "terminate", "loop"])
        if kind == "param":
            v = r.choice([v for v in fmu.md.modelVariables if v.causality == "parameter"])
            value = (r.choice(REALS) if v.type == "Real" else r.choice(INTS) if v.type == "Integer"
                     else r.choice([True, False]))
            setter = {"Real": s.setReal, "Integer": s.setInteger, "Boolean": s.setBoolean}[v.type]
            self.call(fmu, f"set {v.name}={value!r}", setter, [v.valueReference], [value])
        elif kind == "input":
            vrs = fmu.vrs("input", "Real")
            vr = r.choice(vrs)
            value = r.choice(REALS) if r.random() < 0.5 else r.gauss(0.0, 1e3)
            self.call(fmu, f"setReal input {vr}={value!r}", s.setReal, [vr], [value])
        elif kind == "step":
            t = fmu.t if r.random() < 0.7 else r.choice(TIMES)
            h = r.choice(STEPS)
            status, _ = self.call(fmu, f"doStep({t!r}, {h!r})", s.doStep, t, h)
            if status <= 1:
                fmu.t = t + h
                self.call(fmu, "getReal outputs after doStep", s.getReal, fmu.outputs)
        elif kind == "outputs":
            self.call(fmu, "getReal outputs", s.getReal, fmu.outputs)
        elif kind == "setup":
            t = r.choice(TIMES)
            self.call(fmu, f"setupExperiment({t!r})", lambda: s.setupExperiment(startTime=t))
        elif kind == "enter":
            self.call(fmu, "enterInitializationMode", s.enterInitializationMode)
        elif kind == "exit":
            self.call(fmu, "exitInitializationMode", s.exitInitializationMode)
        elif kind == "wrongtype":
            real = r.choice(fmu.outputs)
            integer = (fmu.vrs("parameter", "Integer") or [real])[0]
            choice = r.randrange(6)
            if choice == 0:
                self.call(fmu, "getBoolean on a Real", s.getBoolean, [real])
            elif choice == 1:
                self.call(fmu, "getInteger on a Real", s.getInteger, [real])
            elif choice == 2:
                self.call(fmu, "getReal on an Integer", s.getReal, [integer])
            elif choice == 3:
                self.call(fmu, "getReal unknown vr", s.getReal, [99_999])
            elif choice == 4:
                self.call(fmu, "setInteger on a Real", s.setInteger, [real], [3])
            else:
                self.call(fmu, "getString on a Real", s.getString, [real])
        elif kind == "foreign_state":
            status, state = self.call(other, "getFMUstate (other)", other.slave.getFMUstate)
            if status <= 1:
                self.call(fmu, "setFMUstate(other's state)", s.setFMUstate, state)
                self.call(other, "freeFMUstate (other)", other.slave.freeFMUstate, state)
        elif kind == "foreign_bytes":
            if r.random() < 0.5:
                status, state = self.call(other, "getFMUstate (other)", other.slave.getFMUstate)
                if status != 0:
                    return
                _, data = self.call(other, "serializeFMUstate (other)", other.slave.serializeFMUstate, state)
                self.call(other, "freeFMUstate (other)", other.slave.freeFMUstate, state)
                if data is None:
                    return
            else:
                data = bytes(r.randrange(256) for _ in range(r.randrange(1, 200)))
            status, state = self.call(fmu, "deSerializeFMUstate(foreign bytes)", s.deSerializeFMUstate, data)
            if status <= 1:
                self.call(fmu, "setFMUstate(deserialised foreign bytes)", s.setFMUstate, state)
                self.call(fmu, "freeFMUstate", s.freeFMUstate, state)
        elif kind == "own_state":
            status, state = self.call(fmu, "getFMUstate", s.getFMUstate)
            if status <= 1:
                _, data = self.call(fmu, "serializeFMUstate", s.serializeFMUstate, state)
                if data is not None:
                    st2 = self.call(fmu, "deSerializeFMUstate", s.deSerializeFMUstate, data)[1]
                    if st2 is not None:
                        self.call(fmu, "setFMUstate", s.setFMUstate, st2)
                        self.call(fmu, "freeFMUstate", s.freeFMUstate, st2)
                self.call(fmu, "freeFMUstate", s.freeFMUstate, state)
        elif kind == "terminate":
            self.call(fmu, "terminate", s.terminate)
        else:  # one closed-loop communication step: plant state -> controller -> plant
            plant, ctrl = (fmu, other) if "Asteroid" in fmu.name else (other, fmu)
            st, z = self.call(plant, "getReal plant state", plant.slave.getReal, plant.vrs("output", "Real")[:18])
            if st > 1:
                return
            self.call(ctrl, "setReal controller inputs", ctrl.slave.setReal, ctrl.vrs("input", "Real"), z)
            st, u = self.call(ctrl, "getReal controller outputs", ctrl.slave.getReal, ctrl.outputs[:6])
            if st > 1:
                return
            self.call(plant, "setReal plant inputs", plant.slave.setReal, plant.vrs("input", "Real"), u)
            for f in (plant, ctrl):
                if self.call(f, f"doStep({f.t!r}, 1)", f.slave.doStep, f.t, 1.0)[0] <= 1:
                    f.t += 1.0


def run_trial(plant_dir: str, controller_dir: str, seed: int, index: int) -> dict:
    rng = random.Random(seed * 1_000_003 + index)
    trial = Trial(rng)
    plant = Fmu(plant_dir, f"AsteroidSpacecraft_{index}")
    ctrl = Fmu(controller_dir, f"HoveringController_{index}")
    pair = [plant, ctrl]
    if rng.random() < 0.7:  # usually a regular start, so that stepping is fuzzed too
        for f in pair:
            t0 = 0.0 if rng.random() < 0.8 else rng.choice([1.5e7, 1e6])
            trial.trace.append([f"{f.name.split('_')[0]} setup and enter", 0, [], []])
            trial.call(f, f"setupExperiment({t0})", lambda: f.slave.setupExperiment(startTime=t0))
            f.t = t0
            trial.call(f, "enterInitializationMode", f.slave.enterInitializationMode)
            for _ in range(rng.randrange(3)):
                trial.op(f, pair[1 - pair.index(f)]) if rng.random() < 0.3 else None
            trial.trace.append([f"{f.name.split('_')[0]} exit", 0, [], []])
            trial.call(f, "exitInitializationMode", f.slave.exitInitializationMode)
    for _ in range(rng.randrange(15, 40)):
        f = rng.choice(pair)
        trial.op(f, pair[1 - pair.index(f)])
    trial.trace.append(["terminate", 0, [], []])
    for f in pair:
        trial.call(f, "terminate", f.slave.terminate)
        f.slave.freeInstance()
    return {"trial": index, "calls": trial.calls, "statuses": trial.statuses,
            "ok_nonfinite": trial.ok_nonfinite, "unlogged": trial.unlogged, "trace": trial.trace}


def main() -> None:
    plant_dir, controller_dir, seed, first, n = sys.argv[1], sys.argv[2], *map(int, sys.argv[3:6])
    for index in range(first, first + n):
        print(json.dumps(run_trial(plant_dir, controller_dir, seed, index)), flush=True)
    # Every instance is freed; the process then exits normally, and a crash at exit counts
    # (pythonfmu's teardown at exit is made safe by the slaves: docs/fmus.md).


if __name__ == "__main__":
    main()
