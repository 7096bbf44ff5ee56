"""Seeded FMI 2.0 fuzzer for one FMU: ``python fuzz_pythonfmu.py FMU SEED SEQUENCES``.

Run in its own process per FMU by tests/test_fuzz_pythonfmu.py (a crash
then loses one FMU's run, not the test session).  Each sequence
instantiates the FMU and makes random calls, mostly in the order FMI 2.0
allows, sometimes out of order: parameters and inputs set to random,
NaN, inf and huge values, also on outputs and unknown value references;
doStep with odd times and step sizes; FMU states got, set, serialized,
corrupted and deserialized.  FMI's rules after a status are respected:
after fmi2Error or fmi2Discard only fmi2Terminate (Discard) and
fmi2FreeInstance follow.

Checked: no call returns fmi2Fatal (or an illegal status), every fmi2Error
comes with a message of status fmi2Error, no Real output is non-finite
after a doStep that returned fmi2OK, and the process does not crash.
Prints one JSON line: {"fmu", "sequences", "calls", "statuses", "problems"}.
"""
from __future__ import annotations

import ctypes
import json
import math
import random
import sys
from pathlib import Path

from fmpy import extract, read_model_description
from fmpy.fmi2 import (FMU2Slave, calloc, fmi2Boolean, fmi2Byte, fmi2CallbackAllocateMemoryTYPE,
                       fmi2CallbackFreeMemoryTYPE, fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, fmi2FMUstate,
                       fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference, free)

ODD_REALS = [math.nan, math.inf, -math.inf, 1e300, -1e300, 1e-300, 0.0, -0.0, 1e12, -1e12]
ODD_INTS = [0, -1, 1, 2**31 - 1, -2**31, 7, 1000]


class Fuzzer:
    def __init__(self, path: str, seed: int):
        self.path = path
        self.md = read_model_description(path)
        self.rng = random.Random(seed)
        self.unzip = extract(path)
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName="fuzz")
        self.f = self.fmu._functions
        self.messages: list[tuple[int, str]] = []
        self.calls = 0
        self.statuses = [0] * 6
        self.problems: list[str] = []
        self.trace: list[str] = []
        self.vars = self.md.modelVariables
        self.reals_out = [v for v in self.vars if v.type == "Real" and v.causality == "output"]
        self.settable = [v for v in self.vars if v.causality in ("parameter", "input")]
        self.inputs = [v for v in self.vars if v.causality == "input"]
        de = self.md.defaultExperiment
        self.h = float(de.stepSize) if de is not None and de.stepSize else 0.01
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._alloc = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._free = fmi2CallbackFreeMemoryTYPE(free)

    def _log(self, env, name, status, category, message):
        self.messages.append((int(status), (message or b"").decode("utf-8", "replace")))

    # ------------------------------------------------------------------ calls
    def call(self, name: str, *args) -> int:
        """One FMI call; records its status and checks the rules."""
        n_msgs = len(self.messages)
        st = self.f[name](*args)
        self.calls += 1
        self.trace.append(f"{name} -> {st}")
        if 0 <= st < len(self.statuses):
            self.statuses[st] += 1
        if st == 4 or not 0 <= st <= 3:
            self.problem(f"{name} returned status {st}")
        if st == 3 and not any(s >= 3 for s, _ in self.messages[n_msgs:]):
            self.problem(f"{name} returned fmi2Error without an error message")
        return st

    def problem(self, what: str) -> None:
        self.problems.append(f"{what} (after: {'; '.join(self.trace[-6:])})")

    def value(self, v):
        r = self.rng.random()
        if v.type == "Real":
            if r < 0.12:
                return self.rng.choice(ODD_REALS)
            lo = float(v.min) if v.min is not None else -10.0
            hi = float(v.max) if v.max is not None else 10.0
            if not (math.isfinite(lo) and math.isfinite(hi)) or hi - lo > 1e6:
                lo, hi = -10.0, 10.0
            return self.rng.uniform(lo, hi) if r < 0.97 else self.rng.gauss(0.0, 1e6)
        if v.type in ("Integer", "Enumeration"):
            return self.rng.choice(ODD_INTS) if r < 0.2 else self.rng.randint(0, 5)
        if v.type == "Boolean":
            return self.rng.choice([0, 1, 0, 1, 2, -1])
        if r < 0.5 and v.start is not None:
            return v.start  # its own start value: usually valid
        choices = ["", "{", "[1, 2", "null", '{"a": NaN}', b"\xff\xfe", "x" * 5000, "[" * 2000,
                   '{"seed": 1e999}', "0"]
        return self.rng.choice(choices)

    def set_one(self, c, v, value) -> int:
        vr = (fmi2ValueReference * 1)(v.valueReference if v is not None else 987654)
        t = v.type if v is not None else "Real"
        if t == "Real":
            return self.call("fmi2SetReal", c, vr, 1, (fmi2Real * 1)(float(value)))
        if t in ("Integer", "Enumeration"):
            return self.call("fmi2SetInteger", c, vr, 1, (fmi2Integer * 1)(int(value)))
        if t == "Boolean":
            return self.call("fmi2SetBoolean", c, vr, 1, (fmi2Boolean * 1)(int(value)))
        data = value.encode("utf-8", "surrogateescape") if isinstance(value, str) else value
        return self.call("fmi2SetString", c, vr, 1, (fmi2String * 1)(data))

    def random_set(self, c) -> int:
        r = self.rng.random()
        if r < 0.02:
            return self.set_one(c, None, 1.0)  # unknown value reference
        if r < 0.04 and self.reals_out:
            return self.set_one(c, self.rng.choice(self.reals_out), 1.0)  # an output
        pool = self.settable if r < 0.4 else (self.inputs or self.settable)
        if not pool:
            return 0
        v = self.rng.choice(pool)
        return self.set_one(c, v, self.value(v))

    def check_outputs(self, c, after: str) -> int:
        n = len(self.reals_out)
        if not n:
            return 0
        vr = (fmi2ValueReference * n)(*[v.valueReference for v in self.reals_out])
        vals = (fmi2Real * n)()
        st = self.call("fmi2GetReal", c, vr, n, vals)
        if st <= 1:
            bad = [v.name for v, x in zip(self.reals_out, vals) if not math.isfinite(x)]
            if bad:
                self.problem(f"non-finite output {', '.join(bad)} after {after} returned OK")
        return st

    def states(self, c) -> int:
        """Get, serialize, corrupt, deserialize and set FMU states."""
        state = fmi2FMUstate()
        st = self.call("fmi2GetFMUstate", c, ctypes.byref(state))
        if st > 1:
            return st
        size = ctypes.c_size_t()
        st = self.call("fmi2SerializedFMUstateSize", c, state, ctypes.byref(size))
        if st <= 1:
            buf = ctypes.create_string_buffer(size.value)
            st = self.call("fmi2SerializeFMUstate", c, state, ctypes.cast(buf, ctypes.POINTER(fmi2Byte)), size.value)
            if st <= 1:
                data = bytearray(buf.raw)
                how = self.rng.choice(["intact", "flip", "truncate", "garbage", "extend", "empty", "json"])
                if how == "flip" and data:
                    for _ in range(self.rng.randint(1, 4)):
                        data[self.rng.randrange(len(data))] ^= 1 << self.rng.randrange(8)
                elif how == "truncate":
                    data = data[: self.rng.randrange(len(data) + 1)]
                elif how == "garbage":
                    data = bytearray(self.rng.randbytes(self.rng.randint(1, 600)))
                elif how == "extend":
                    data += b"\x00junk"
                elif how == "empty":
                    data = bytearray()
                elif how == "json":
                    data = bytearray(b'{"variables": {}, "time": "x"}')
                raw = ctypes.create_string_buffer(bytes(data), max(len(data), 1))
                out = fmi2FMUstate()
                st2 = self.call("fmi2DeSerializeFMUstate", c, ctypes.cast(raw, ctypes.POINTER(fmi2Byte)), len(data),
                                ctypes.byref(out))
                if st2 <= 1:
                    if how not in ("intact",) and bytes(data) != buf.raw:
                        self.problem(f"fmi2DeSerializeFMUstate accepted {how} bytes")
                    st3 = self.call("fmi2SetFMUstate", c, out)
                    self.call("fmi2FreeFMUstate", c, ctypes.byref(out))
                    if st3 > 1:
                        self.call("fmi2FreeFMUstate", c, ctypes.byref(state))
                        return st3
                elif st2 == 3:
                    # an error status ends the instance's life (FMI 2.0): free what we hold first
                    self.call("fmi2FreeFMUstate", c, ctypes.byref(state))
                    return st2
        if self.rng.random() < 0.5:
            st = self.call("fmi2SetFMUstate", c, state)
        self.call("fmi2FreeFMUstate", c, ctypes.byref(state))
        return st

    # ------------------------------------------------------------------ one sequence
    def sequence(self) -> None:
        cb = fmi2CallbackFunctions()
        cb.logger = self._logger
        cb.allocateMemory = self._alloc
        cb.freeMemory = self._free
        c = self.f["fmi2Instantiate"](b"fuzz", 1, self.md.guid.encode(),
                                      ("file://" + str(Path(self.unzip) / "resources")).encode(), ctypes.byref(cb),
                                      0, 1)
        self.calls += 1
        if not c:
            self.problem("fmi2Instantiate returned NULL")
            return
        self.trace = ["fmi2Instantiate"]
        rng = self.rng
        alive = True

        def ok(st):
            nonlocal alive
            if st >= 2:
                alive = False
            return alive

        try:
            # instantiated: parameters (sometimes a doStep before initialization)
            for _ in range(rng.randint(0, 4)):
                if not ok(self.random_set(c)):
                    return
            if rng.random() < 0.05:
                if not ok(self.call("fmi2DoStep", c, 0.0, self.h, 1)):
                    return
            t = 0.0 if rng.random() < 0.8 else rng.choice([-1.0, 1e9, 0.5])
            if not ok(self.call("fmi2SetupExperiment", c, 0, 0.0, t, 0, 0.0)):
                return
            if rng.random() < 0.03:  # exit without enter
                if not ok(self.call("fmi2ExitInitializationMode", c)):
                    return
            if not ok(self.call("fmi2EnterInitializationMode", c)):
                return
            for _ in range(rng.randint(0, 3)):
                if not ok(self.random_set(c)):
                    return
            if not ok(self.call("fmi2ExitInitializationMode", c)):
                return
            if not ok(self.check_outputs(c, "fmi2ExitInitializationMode")):
                return
            for _ in range(rng.randint(3, 25)):
                r = rng.random()
                if r < 0.35:
                    st = self.random_set(c)
                elif r < 0.8:
                    h = self.h if rng.random() < 0.7 else rng.choice(
                        [self.h / 3, self.h * 7.5, self.h * 100, 0.0, -self.h, 1e-12, math.nan, math.inf])
                    tc = t if rng.random() < 0.9 else t + rng.choice([self.h, -self.h, 1.0])
                    st = self.call("fmi2DoStep", c, tc, h, rng.choice([0, 1]))
                    if st <= 1:
                        if math.isfinite(h):
                            t = tc + h
                        if not ok(self.check_outputs(c, f"fmi2DoStep(t={tc:g}, h={h:g})")):
                            return
                elif r < 0.93:
                    st = self.states(c)
                else:
                    st = self.check_outputs(c, "a set")
                if not ok(st):
                    return
        finally:
            if not alive and self.statuses[4] == 0 and self.trace and self.trace[-1].endswith("-> 2"):
                self.call("fmi2Terminate", c)  # allowed after fmi2Discard
            elif alive:
                self.call("fmi2Terminate", c)
            if not self.trace or not self.trace[-1].endswith("-> 4"):
                self.f["fmi2FreeInstance"](c)
                self.calls += 1


def main() -> None:
    path, seed, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    fz = Fuzzer(path, seed)
    for _ in range(n):
        fz.sequence()
        if fz.statuses[4]:
            break  # after fmi2Fatal no further call to any instance of the FMU
    print(json.dumps({"fmu": Path(path).name, "sequences": n, "calls": fz.calls,
                      "statuses": dict(zip(["ok", "warning", "discard", "error", "fatal"], fz.statuses)),
                      "problems": fz.problems[:20]}))


if __name__ == "__main__":
    main()
