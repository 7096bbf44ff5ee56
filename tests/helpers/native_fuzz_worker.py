"""Fuzz one native FMU in this process (run by tests/test_native_fuzz.py, one process per FMU).

    python tests/helpers/native_fuzz_worker.py FMU SEED SEQUENCES CALLS

Seeded random sequences of FMI calls: set/get of every variable with odd values (NaN,
inf, huge, negative zero, out-of-range, long and garbage strings, bad value references),
doStep with odd step sizes (tiny, huge, zero, negative, NaN, out of order times), life-cycle
calls in the wrong order, FMU state get/set/free, serialize/deserialize with corrupted,
truncated and foreign bytes. Prints one JSON line: counts and the violations found:

* any fmi2Fatal / fmi3Fatal status;
* a non-finite Real output read after a doStep that returned OK or Warning.

An FMU that also offers Model Exchange is fuzzed as an ME instance in every other sequence:
odd times (NaN, negative, backwards), odd states (NaN, inf, huge, a wrong count), the ME
calls in any mode and order, and short explicit-Euler integrations with event handling;
violations there also include a non-finite derivative, event indicator or output read with
an OK status.

A crash (signal) shows as the process's exit status; the parent test checks it.
"""
from __future__ import annotations

import json
import math
import random
import sys
import tempfile
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/: run as a script, not imported

from helpers.native_host import ERROR, FATAL, OK, WARNING, Host  # noqa: E402

ODD_REALS = [math.nan, math.inf, -math.inf, 1e308, -1e308, 5e-324, -0.0, 0.0, 1e20, -1e20, 1e6, -1e6, 1.0, -1.0,
             0.5, 100.0, -100.0, 3.0, 1e-300]
ODD_INTS = [0, 1, -1, 2, 3, 7, 100, -100, 2**31 - 1, -(2**31), 65535]
ODD_STEPS = [None, None, None, None, 1e-12, 1e-6, 0.001, 0.05, 0.3, 1.0, 10.0, 1e6, 0.0, -0.1, math.nan, math.inf]
GARBAGE_STRINGS = ["", " ", "{", "}", "[]", "{}", "null", "[1,2", '{"a":', "nan", "NaN", "1e999", "\u00e9\u20ac",
                   '{"x": NaN}', "x" * 4095, "x" * 4096, "x" * 10000, "0", "-1", "[[[[[[[[[[[[[[[[[[[[", "\\",
                   '[{"t": 0, "v": 1e308}]', '[{"t": -1}]', '[{"t": "a"}]']


class Fuzzer:
    def __init__(self, fmu: Path, seed: int):
        self.rnd = random.Random(seed)
        self.tmp = Path(tempfile.mkdtemp(prefix="fuzz_"))
        self.fmu = fmu
        self.cs_host = Host(fmu, instance="fuzz", unzipdir=self.tmp / "u")
        self.me_host = Host(self.cs_host.dir, instance="fuzz_me", me=True) \
            if self.cs_host.info.get("model_exchange") else None
        self.h = self.cs_host
        self.calls = 0
        self.violations: list[str] = []
        self.statuses = [0, 0, 0, 0, 0]
        self.step = self.h.info.get("stepSize") or 0.1
        self.t = 0.0
        self.states = []
        self.blobs = []
        self.log = []

    def note(self, what: str, st: int) -> int:
        self.calls += 1
        if 0 <= st < len(self.statuses):
            self.statuses[st] += 1
        if len(self.log) > 40:
            self.log.pop(0)
        self.log.append(f"{what} -> {st}")
        if st == FATAL:
            self.violations.append(f"fatal status from {what}; last calls: {self.log[-8:]}")
        return st

    # --------------------------------------------------------------- values
    def real_value(self, v):
        r = self.rnd.random()
        if r < 0.4 and v.start is not None:
            try:
                base = float(v.start)
            except ValueError:
                base = 0.0
            return base + self.rnd.gauss(0, 1) * (abs(base) + 1)
        if r < 0.55 and v.lo is not None and v.hi is not None:
            return self.rnd.uniform(v.lo, v.hi)
        return self.rnd.choice(ODD_REALS)

    def string_value(self, v):
        r = self.rnd.random()
        s = v.start or ""
        if r < 0.3:
            return s
        if r < 0.6 and s:
            chars = list(s)
            for _ in range(self.rnd.randint(1, 4)):
                op = self.rnd.random()
                i = self.rnd.randrange(len(chars) + 1)
                if op < 0.4 and chars:
                    del chars[min(i, len(chars) - 1)]
                elif op < 0.8:
                    chars.insert(i, self.rnd.choice('{}[],:"0123456789.-e tnaf'))
                else:
                    chars[min(i, len(chars) - 1)] = self.rnd.choice("0123456789-.")
            return "".join(chars)
        return self.rnd.choice(GARBAGE_STRINGS)

    def settable(self):
        return [v for v in self.h.vars if v.causality in ("input", "parameter")]

    def op_set(self):
        vs = self.h.vars if self.rnd.random() < 0.1 else self.settable()
        if not vs:
            return
        v = self.rnd.choice(vs)
        if v.type == "Real":
            val = self.real_value(v)
        elif v.type == "Integer":
            val = self.rnd.choice(ODD_INTS) if self.rnd.random() < 0.5 else int(float(v.start or 0)) + \
                self.rnd.randint(-3, 3)
        elif v.type == "Boolean":
            val = self.rnd.random() < 0.5
        else:
            val = self.string_value(v)
        if self.rnd.random() < 0.05:
            vr = self.rnd.choice([10**6, 2**32 - 1, v.vr + 1000])
            self.note(f"set {v.type} bad vr {vr}", self.h.set_raw(v.type, [vr], [val]))
            return
        self.note(f"set {v.name}={val!r:.60}", self.h.set_raw(v.type, [v.vr], [val]))

    def op_get(self):
        if not self.h.vars:
            return
        vs = self.rnd.sample(self.h.vars, min(len(self.h.vars), self.rnd.randint(1, 6)))
        for t in ("Real", "Integer", "Boolean", "String"):
            sel = [v.vr for v in vs if v.type == t]
            if self.rnd.random() < 0.05:
                sel.append(10**6)
            if sel:
                st, _ = self.h.get_raw(t, sel)
                self.note(f"get {t} {sel}", st)

    def op_step(self):
        h = self.rnd.choice(ODD_STEPS)
        h = self.step if h is None else h
        t = self.t
        if self.rnd.random() < 0.05:
            t = self.rnd.choice([self.t - self.step, self.t + 5 * self.step, math.nan, -1.0])
        st = self.note(f"doStep t={t} h={h}", self.h.do_step(t, h))
        if st == ERROR and self.rnd.random() < 0.5:  # go on exploring from a fresh start
            self.note("reset", self.h.reset())
            self.t = 0.0
            self.note("init", self.h.init(0.0))
            return
        if st in (OK, WARNING):
            self.t = t + h
            st2, outs = self.h.get_raw("Real", [v.vr for v in self.h.vars
                                                if v.causality == "output" and v.type == "Real"])
            self.note("get outputs", st2)
            bad = {v.name: x for v, x in zip([v for v in self.h.vars if v.causality == "output"
                                              and v.type == "Real"], outs) if not math.isfinite(x)}
            if st2 <= WARNING and bad:
                self.violations.append(f"non-finite outputs {bad} after an OK step to t={self.t}; "
                                       f"last calls: {self.log[-8:]}")

    # --------------------------------------------------------------- Model Exchange
    def _check_finite(self, what: str, st: int, values: list) -> None:
        bad = [x for x in values if not math.isfinite(x)]
        if st <= WARNING and bad:
            self.violations.append(f"non-finite {what} {bad[:4]} with status {st} at t={self.t}; "
                                   f"last calls: {self.log[-8:]}")

    def _real_outputs(self) -> None:
        outs = [v for v in self.h.vars if v.causality == "output" and v.type == "Real"]
        st, vals = self.h.get_raw("Real", [v.vr for v in outs])
        self.note("get outputs", st)
        self._check_finite("outputs", st, vals)

    def _event_iteration(self) -> None:
        h = self.h
        self.note("enterEventMode", h.enter_event_mode())
        for _ in range(5):
            st, info = h.new_discrete_states()
            self.note("newDiscreteStates", st)
            if st > WARNING or not info["newDiscreteStatesNeeded"]:
                break
        self.note("enterContinuousTimeMode", h.enter_continuous_time_mode())

    def op_me(self):
        h = self.h
        nx, nz = h.n_states(), h.n_indicators()
        r = self.rnd.random()
        if r < 0.35:  # a short explicit-Euler integration, as a simple host would do it
            dt = self.rnd.choice([1e-4, 1e-3, 0.01, 0.05])
            for _ in range(self.rnd.randint(1, 10)):
                st, dx = h.get_derivatives()
                self.note("getDerivatives", st)
                self._check_finite("derivatives", st, dx)
                st, x = h.get_states()
                self.note("getContinuousStates", st)
                if st > WARNING:
                    return
                self.t += dt
                self.note(f"setTime {self.t}", h.set_time(self.t))
                self.note("setContinuousStates", h.set_states([a + dt * b for a, b in zip(x, dx)]))
                st, z = h.get_event_indicators()
                self.note("getEventIndicators", st)
                self._check_finite("event indicators", st, z)
                st, enter, term = h.completed_integrator_step()
                self.note("completedIntegratorStep", st)
                if st > WARNING or term:
                    return
                if enter:
                    self._event_iteration()
            self._real_outputs()
        elif r < 0.5:
            t = self.rnd.choice([self.t, self.t + 0.01, self.t - 1.0, -1.0, math.nan, math.inf, 1e300, -0.0])
            if self.note(f"setTime {t}", h.set_time(t)) == OK:
                self.t = t
        elif r < 0.65:
            st, x = h.get_states()
            self.note("getContinuousStates", st)
            if st <= WARNING:
                x = [a if self.rnd.random() < 0.7 else self.rnd.choice(ODD_REALS) for a in x]
            n = nx if self.rnd.random() < 0.9 else self.rnd.choice([0, nx + 1, max(nx - 1, 0)])
            x = (x + [0.0] * (n - len(x)))[:n] if st <= WARNING else [0.0] * n
            self.note(f"setContinuousStates n={n}", h.set_states(x, n))
        elif r < 0.75:
            n = nz if self.rnd.random() < 0.9 else nz + 2
            st, z = h.get_event_indicators(n)
            self.note("getEventIndicators", st)
            self._check_finite("event indicators", st, z[:nz])
            st, dx = h.get_derivatives(nx if self.rnd.random() < 0.9 else nx + 3)
            self.note("getDerivatives", st)
            self._check_finite("derivatives", st, dx[:nx])
            self.note("getNominals", h.get_nominals()[0])
        elif r < 0.9:
            call = self.rnd.choice(["event", "ct", "nds", "cis", "iter"])
            if call == "event":
                self.note("enterEventMode", h.enter_event_mode())
            elif call == "ct":
                self.note("enterContinuousTimeMode", h.enter_continuous_time_mode())
            elif call == "nds":
                self.note("newDiscreteStates", h.new_discrete_states()[0])
            elif call == "cis":
                self.note("completedIntegratorStep", h.completed_integrator_step()[0])
            else:
                self._event_iteration()
        else:
            self.note("doStep on an ME instance", h.do_step(self.t, 0.1))

    def op_lifecycle(self):
        r = self.rnd.random()
        h = self.h
        if r < 0.2:
            self.note("setup", h.setup(self.rnd.choice([0.0, 0.0, 1.0, -5.0, math.nan])))
        elif r < 0.4:
            self.note("enterInit", h.enter_init())
        elif r < 0.6:
            self.note("exitInit", h.exit_init())
        elif r < 0.75:
            self.note("terminate", h.terminate())
        elif r < 0.9:
            self.note("reset", h.reset())
            self.t = 0.0
        else:
            self.note("terminated?", OK if h.terminated() in (True, False) else FATAL)

    def op_state(self):
        r = self.rnd.random()
        h = self.h
        if r < 0.3 or not self.states:
            st, s = h.get_state()
            if self.note("getState", st) == OK:
                self.states.append(s)
        elif r < 0.55:
            self.note("setState", h.set_state(self.rnd.choice(self.states)))
        elif r < 0.65:
            s = self.states.pop(self.rnd.randrange(len(self.states)))
            self.note("freeState", h.free_state(s))
        elif r < 0.8:
            st, data = h.serialize(self.rnd.choice(self.states))
            if self.note("serialize", st) == OK:
                self.blobs.append(data)
        else:
            data = self.rnd.choice(self.blobs) if self.blobs else b""
            mode = self.rnd.random()
            if data and mode < 0.3:
                b = bytearray(data)
                for _ in range(self.rnd.randint(1, 8)):
                    b[self.rnd.randrange(len(b))] ^= 1 << self.rnd.randrange(8)
                data = bytes(b)
            elif data and mode < 0.5:
                data = data[: self.rnd.randrange(len(data))]
            elif mode < 0.6:
                data = bytes(self.rnd.randrange(256) for _ in range(self.rnd.randint(0, 300)))
            st, s = h.deserialize(data)
            if self.note("deserialize", st) == OK:
                self.states.append(s)
                if self.rnd.random() < 0.7:
                    self.note("setState(deserialized)", h.set_state(s))

    def sequence(self, calls: int, me: bool = False) -> None:
        self.h = h = self.me_host if me else self.cs_host
        if self.rnd.random() < 0.05:
            h2 = Host(self.h.dir, instance="wrong")  # the extracted folder: never rewrite a loaded .so
            self.note("instantiate wrong token", 0 if h2.instantiate(token="{bad}") is None else FATAL)
        if not h.instantiate():
            self.violations.append(f"instantiate failed: {h.messages[-3:]}")
            return
        self.calls += 1
        self.t = 0.0
        self.states, self.blobs = [], self.blobs[-4:]
        if self.rnd.random() < 0.8:
            self.note("setup", h.setup(0.0))
            for _ in range(self.rnd.randint(0, 3)):
                self.op_set()
            self.note("enterInit", h.enter_init())
            self.note("exitInit", h.exit_init())
        ops = [(self.op_me if me else self.op_step, 0.45), (self.op_set, 0.25), (self.op_get, 0.12),
               (self.op_state, 0.12), (self.op_lifecycle, 0.06)]
        if me and self.rnd.random() < 0.8:
            self._event_iteration()
        for _ in range(calls):
            r, acc = self.rnd.random(), 0.0
            for op, w in ops:
                acc += w
                if r < acc:
                    op()
                    break
            if len(h.messages) > 1000:
                h.messages.clear()
        for s in self.states:
            h.free_state(s)
        self.states = []
        h.free()
        h.messages.clear()


def main(argv: list[str]) -> int:
    fmu, seed, sequences, calls = Path(argv[0]), int(argv[1]), int(argv[2]), int(argv[3])
    f = Fuzzer(fmu, seed)
    for k in range(sequences):
        f.sequence(calls, me=f.me_host is not None and k % 2 == 1)
    print(json.dumps({"fmu": str(fmu), "sequences": sequences, "calls": f.calls, "statuses": f.statuses,
                      "model_exchange": f.me_host is not None,
                      "violations": f.violations[:20], "n_violations": len(f.violations)}))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
