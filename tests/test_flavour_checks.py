"""Both flavours of every FMU accept and refuse the same calls with the same bad values.

For each FMU, the pythonfmu flavour (``<fmu_dir>/X.fmu``, fmu_support/shell.py) and the
native C flavour (``<fmu_dir>/native/X.fmu``, native/layer + native/fmi2), both as FMI 2.0
co-simulation through fmpy's FMU2Slave, run the same seeded cases:

* every parameter and input set to each bad value (1e308, -1e308, nan, inf, -inf, -0.0,
  1e-320; Integers 2**31 - 1, -2**31, -1; long and odd Strings) before, during or after
  initialization (the phase drawn by the seed), then initialization and three steps of
  the default step size (twelve after +-1e308: long enough for seeded noise of that std to
  overflow); a refused set ends the case;
* again with the features that the defaults leave off switched on (numeric rows, noise,
  sines), three values per variable drawn by the seed; of the numeric rows, the first, the
  last and one drawn by the seed;
* bad step sizes and communication points (0, -h, nan, inf, 1e308, 1e-320, h * 1e6, ...),
  bad start and stop times, calls in the wrong state (a step before initialization, a set
  after fmi2Terminate, a step after an fmi2Error, ...) and FMU states that carry the
  instance's state back (a step after fmi2Terminate and fmi2SetFMUstate).

The statuses of both flavours must agree call by call: both OK (fmi2OK or fmi2Warning) or
both refusing (fmi2Discard or fmi2Error); no fmi2Fatal; every fmi2Error comes with an
error message; no Real output is non-finite after a doStep that returned OK; where both
refuse with a message of the FMI layers (wrong state, bad time or step size, a rejected
value, a non-finite output), the two messages are the same text. A model's own messages may
word a fault differently (Python's and the C's JSON parser): those are counted, not compared.

Each FMU runs in its own process (``python tests/test_flavour_checks.py FMU_DIR NAME SEED``):
a pythonfmu FMU loads a Python interpreter into the host, and a crash then loses one FMU's
run, not the test session (as tests/test_fuzz_pythonfmu.py does). Instances are reused
with fmi2Reset between cases (allowed in every state, in both flavours).
"""
from __future__ import annotations

import ctypes
import json
import math
import random
import re
import subprocess
import sys
import time
import zlib
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

NAMES = ["Disturbance", "GainScheduledARX", "LQG", "PhysicalLQR", "Quad6LQG", "Quad6LQR", "Quadrotor6DOF",
         "QuadrotorTestbed", "RBFARXLQR", "Setpoints", "Trajectory"]

BAD_REALS = [1e308, -1e308, math.nan, math.inf, -math.inf, -0.0, 1e-320]
BAD_INTS = [2**31 - 1, -2**31, -1, 0, 1000]
BAD_STRINGS = ["", " ", "x" * 5000, "{", "nan", "1e308", "0 1e308 0 0", "0 nan 0 0", "\u00e9\u20ac",
               '{"tau_motor": 1e308}', '{"tau_motor": -0.0}', "[1, 2"]
BAD_BOOLS = [0, 1]
# step sizes: ("h", factor of the FMU's default step h) or ("abs", the step size itself)
BAD_STEPS = [("h", 0.0), ("h", -1.0), ("h", 1.5), ("h", 1.0 / 3.0), ("h", 1e6), ("abs", 1e-320), ("abs", 5e-324),
             ("abs", 1e308), ("abs", math.nan), ("abs", math.inf), ("abs", -math.inf), ("abs", -0.0)]
BAD_TIMES = [math.nan, math.inf, -math.inf, 1e308, -1e308, -0.0, 1e-320]

# features switched on for the second pass, per FMU (the defaults leave rows, noise and sines
# off, and a bad value there is then ignored by both flavours)
ROWS = 16
LONG_RUN = 12  # steps after a value of +-1e308 (3 after the other values)


def _active_base(name: str) -> dict:
    if name == "Setpoints":
        base = {"schedule_rows": ROWS}
        for i in range(1, ROWS + 1):
            base[f"schedule_t_{i}"] = 0.05 * (i - 1)
        for k, axis in enumerate(("pitch", "roll", "yaw")):
            base.update({f"{axis}_amplitude": 1.0, f"{axis}_period": 2.0 + k})
        return base
    if name == "Disturbance":
        base = {"pulses_rows": ROWS, "noise_std": 0.1}
        for i in range(1, ROWS + 1):
            base.update({f"pulses_t_start_{i}": 0.02 * i, f"pulses_duration_{i}": 0.1, f"pulses_dVf_{i}": 0.5})
        return base
    if name == "Trajectory":
        return {"kind_code": 2}
    if name == "Quadrotor6DOF":
        return {"noise_pos": 0.01, "noise_vel": 0.01, "noise_angle": 0.01, "noise_rate": 0.01}
    if name in ("LQG", "Quad6LQG"):
        return {"dof": 1}
    return {}


# ============================================================================ worker (one FMU)

class Flavour:
    """One FMU flavour: an instance driven through the raw FMI 2.0 functions; statuses and messages."""

    def __init__(self, path: Path, label: str):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import (FMU2Slave, calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                               fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)

        self.label = label
        self.md = read_model_description(str(path))
        self.unzip = extract(str(path))
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=self.unzip,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=label)
        self.f = self.fmu._functions
        self.messages: list[tuple[int, str]] = []
        self._logger = fmi2CallbackLoggerTYPE(self._log)
        self._cb = fmi2CallbackFunctions()
        self._cb.logger = self._logger
        self._cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
        self._cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
        self.vars = {v.name: v for v in self.md.modelVariables}
        self.outputs = [v for v in self.md.modelVariables if v.type == "Real" and v.causality == "output"]
        self.state = None  # the FMU state of the last "getstate"
        resources = "file://" + str(Path(self.unzip) / "resources")
        self.c = self.f["fmi2Instantiate"](label.encode(), 1, self.md.guid.encode(), resources.encode(),
                                           ctypes.byref(self._cb), 0, 0)
        if not self.c:
            raise RuntimeError(f"{path}: fmi2Instantiate returned NULL: {self.messages}")

    def _log(self, env, name, status, category, message):
        self.messages.append((int(status), (message or b"").decode("utf-8", "replace")))

    def free(self) -> None:
        if self.state is not None:
            self.f["fmi2FreeFMUstate"](self.c, ctypes.byref(self.state))
        self.f["fmi2FreeInstance"](self.c)

    # ------------------------------------------------------------------ one operation
    def run(self, op: tuple) -> tuple[int, str]:
        """Run one operation; (status, note) where note tells a non-finite output after an OK step."""
        from fmpy.fmi2 import fmi2Boolean, fmi2FMUstate, fmi2Integer, fmi2Real, fmi2String, fmi2ValueReference

        kind, c, f = op[0], self.c, self.f
        if kind == "reset":
            return f["fmi2Reset"](c), ""
        if kind == "setup":
            start, stop = op[1], op[2]
            return f["fmi2SetupExperiment"](c, 0, 0.0, start, 0 if stop is None else 1,
                                            0.0 if stop is None else stop), ""
        if kind == "enter":
            return f["fmi2EnterInitializationMode"](c), ""
        if kind == "exit":
            return f["fmi2ExitInitializationMode"](c), ""
        if kind == "terminate":
            return f["fmi2Terminate"](c), ""
        if kind == "step":
            return f["fmi2DoStep"](c, op[1], op[2], 1), ""
        if kind == "getstate":
            if self.state is not None:
                f["fmi2FreeFMUstate"](c, ctypes.byref(self.state))
            self.state = fmi2FMUstate()
            return f["fmi2GetFMUstate"](c, ctypes.byref(self.state)), ""
        if kind == "setstate":
            return f["fmi2SetFMUstate"](c, self.state), ""
        if kind == "outputs":
            n = len(self.outputs)
            vals = (fmi2Real * n)()
            st = f["fmi2GetReal"](c, (fmi2ValueReference * n)(*[v.valueReference for v in self.outputs]), n, vals)
            bad = [f"{v.name} = {x!r}" for v, x in zip(self.outputs, vals) if not math.isfinite(x)]
            return st, (", ".join(bad) if st <= 1 and bad else "")
        if kind == "base":  # the switched-on features: one call per type
            st = 0
            for t, setter, ctype in (("Real", "fmi2SetReal", fmi2Real), ("Integer", "fmi2SetInteger", fmi2Integer)):
                items = [(self.vars[k].valueReference, x) for k, x in op[1].items() if self.vars[k].type == t]
                if items:
                    st = max(st, f[setter](c, (fmi2ValueReference * len(items))(*[vr for vr, _ in items]),
                                           len(items), (ctype * len(items))(*[x for _, x in items])))
            return st, ""
        if kind == "set":
            v = self.vars[op[1]]
            value = op[2]
            vr = (fmi2ValueReference * 1)(v.valueReference)
            if v.type == "Real":
                return f["fmi2SetReal"](c, vr, 1, (fmi2Real * 1)(float(value))), ""
            if v.type in ("Integer", "Enumeration"):
                return f["fmi2SetInteger"](c, vr, 1, (fmi2Integer * 1)(int(value))), ""
            if v.type == "Boolean":
                return f["fmi2SetBoolean"](c, vr, 1, (fmi2Boolean * 1)(int(value))), ""
            return f["fmi2SetString"](c, vr, 1, (fmi2String * 1)(str(value).encode("utf-8"))), ""
        raise ValueError(op)

    def case(self, ops: list[tuple]) -> list[dict]:
        """Run a case after fmi2Reset: per operation its status, whether an fmi2Error had an error
        message, a non-finite output after an OK step, and the last error message. A refused set
        of the case's bad value (a "probe") ends the case: what follows is the default run."""
        self.run(("reset",))
        out = []
        last_step_ok = False
        for op in ops:
            n = len(self.messages)
            st, note = self.run(op)
            if op[0] == "outputs" and not last_step_ok:
                note = ""  # non-finite outputs matter only after an OK step
            if op[0] == "step":
                last_step_ok = st <= 1
            new = self.messages[n:]
            errors = [m for s, m in new if s >= 3]
            out.append({"status": st, "message": bool(errors) or st < 3, "note": note,
                        "error": errors[-1][:300] if errors else ""})
            if op[-1] == "probe" and st >= 2:
                break
        return out


def _fmt(x) -> str:
    return repr(x) if not isinstance(x, str) else repr(x if len(x) < 40 else x[:20] + f"...({len(x)} chars)")


def _describe(ops: list[tuple]) -> str:
    parts = []
    for op in ops:
        if op[0] == "base":
            parts.append("[features on: numeric rows, noise, sines]")
        elif op[0] == "set":
            parts.append(f"set {op[1]}={_fmt(op[2])}")
        elif op[0] == "step":
            parts.append(f"doStep({op[1]!r}, {op[2]!r})")
        elif op[0] == "setup":
            parts.append(f"setup({op[1]!r}{'' if op[2] is None else ', stop=' + repr(op[2])})")
        else:
            parts.append(op[0])
    return "; ".join(parts)


def _bad_values(v) -> list:
    if v.type == "Real":
        return BAD_REALS
    if v.type in ("Integer", "Enumeration"):
        return BAD_INTS
    if v.type == "Boolean":
        return BAD_BOOLS
    return BAD_STRINGS


def _row_index(name: str):
    m = re.search(r"_(\d+)$", name)
    return int(m.group(1)) if m else None


def cases_for(md, name: str, seed: int, common: set[str]) -> list[list[tuple]]:
    """The seeded cases of one FMU (lists of operations; each starts after fmi2Reset) on the
    variables of ``md`` named in ``common``."""
    rng = random.Random(seed)
    de = md.defaultExperiment
    h = float(de.stepSize) if de is not None and de.stepSize else 0.01
    variables = [v for v in md.modelVariables if v.name in common]
    settable = [v for v in variables if v.causality in ("parameter", "input")]
    row_indices = sorted({i for i in map(_row_index, (v.name for v in settable)) if i is not None})
    # rows: the first, the last and one more drawn by the seed (the others run the same code)
    rows = sorted({row_indices[0], row_indices[-1], rng.choice(row_indices)}) if row_indices else []

    def init(base: dict, before: list[tuple] = (), during: list[tuple] = ()) -> list[tuple]:
        ops = ([("base", base)] if base else []) + list(before)
        ops += [("setup", 0.0, None), ("enter",)]
        ops += list(during) + [("exit",), ("outputs",)]
        return ops

    def steps(t0: float, n: int = 3) -> list[tuple]:
        ops = []
        for k in range(n):
            ops += [("step", t0 + k * h, h), ("outputs",)]
        return ops

    out: list[list[tuple]] = []
    active = _active_base(name)
    for base, pool in (({}, settable), (active, settable if active else [])):
        for v in pool:
            i = _row_index(v.name)
            if i is not None and (i not in rows or not base):
                continue  # rows matter only when the numeric form is on
            values = _bad_values(v)
            if base:  # second pass: a seeded part of the values
                values = rng.sample(values, min(3, len(values)))
            for x in values:
                phases = ["instantiated", "init"] + (["step"] if v.causality == "input"
                                                     or v.variability == "tunable" else [])
                phase = rng.choice(phases)
                set_op = [("set", v.name, x, "probe")]
                # huge values: long enough for a noise sample beyond 1.8 sigma to overflow
                n = LONG_RUN if isinstance(x, float) and abs(x) == 1e308 else 3
                if phase == "instantiated":
                    out.append(init(base, before=set_op) + steps(0.0, n))
                elif phase == "init":
                    out.append(init(base, during=set_op) + steps(0.0, n))
                else:
                    out.append(init(base) + steps(0.0, 1) + set_op + steps(h, n))
            if v.causality == "parameter" and v.variability == "fixed" and v.start is not None:
                # a fixed parameter after initialization: refused, whatever the value
                start = {"Real": float, "Integer": int, "Boolean": lambda s: s in ("true", "1")}.get(v.type, str)
                out.append(init(base) + steps(0.0, 1) + [("set", v.name, start(v.start))] + steps(h, 1))
    for kind, x in BAD_STEPS:
        hh = x * h if kind == "h" else x
        out.append(init({}) + [("step", 0.0, hh), ("outputs",)] + steps(0.0 if not hh > 0 else hh, 1))
    for t in (math.nan, math.inf, -math.inf):
        out.append(init({}) + [("step", t, h), ("outputs",)])
    for t in BAD_TIMES:
        out.append([("setup", t, None), ("enter",), ("exit",), ("outputs",), ("step", t, h), ("outputs",)])
    out.append([("setup", 0.0, -1.0), ("enter",), ("exit",), ("step", 0.0, h)])
    out.append([("setup", 1.0, 1.0), ("enter",), ("exit",), ("step", 1.0, h)])
    # calls in the wrong state
    out.append([("step", 0.0, h), ("outputs",), ("setup", 0.0, None), ("enter",), ("exit",), ("step", 0.0, h)])
    out.append([("setup", 0.0, None), ("exit",), ("enter",), ("enter",), ("exit",), ("exit",), ("step", 0.0, h)])
    out.append([("setup", 0.0, None), ("enter",), ("step", 0.0, h), ("outputs",), ("exit",), ("setup", 0.0, None),
                ("step", 0.0, h)])
    out.append([("outputs",), ("setup", 0.0, None), ("enter",), ("outputs",), ("exit",), ("terminate",),
                ("outputs",), ("step", 0.0, h), ("terminate",), ("enter",)])
    out.append([("terminate",), ("setup", 0.0, None), ("enter",), ("terminate",), ("exit",)])
    # an FMU state carries the instance's state (mode): back to step mode after fmi2Terminate, and
    # back to "instantiated" (no step; initialization again) from a state taken before it
    out.append(init({}) + steps(0.0, 1) + [("getstate",), ("terminate",), ("setstate",)] + steps(h, 2))
    out.append([("getstate",)] + init({}) + steps(0.0, 1) + [("setstate",), ("step", h, h), ("outputs",),
                                                              ("setup", 0.0, None), ("enter",), ("exit",)]
               + steps(0.0, 2))
    inputs = [v for v in variables if v.causality == "input" and v.type == "Real"]
    if inputs:
        out.append(init({}) + steps(0.0, 1) + [("terminate",), ("set", inputs[0].name, 0.0), ("step", h, h)])
    outputs = [v for v in variables if v.causality == "output"]
    for v in outputs[:2]:
        out.append(init({}) + [("set", v.name, 0.0)] + steps(0.0, 1))
    return out


#: messages of the FMI layers (fmu_support/shell.py, native/layer, native/fmi2): the same text in both
#: flavours (the models' own messages may differ in wording, e.g. two JSON parsers)
LAYER_MESSAGE = re.compile(r"called in the wrong state|^fmi2DoStep: rejected|^fmi2SetupExperiment: |^rejected "
                           r"|failed: output \S+ = \S+ is not finite|^fixed parameter|^variable '|^no variable")


def _norm(st: int) -> str:
    return {0: "ok", 1: "ok", 2: "refused", 3: "refused"}.get(st, f"status {st}")


def worker(fmu_dir: Path, name: str, seed: int) -> dict:
    t0 = time.perf_counter()
    # one instance name for both: the messages' prefixes "[Model/instance t=...]" are then equal
    py = Flavour(fmu_dir / f"{name}.fmu", "flavours")
    nat = Flavour(fmu_dir / "native" / f"{name}.fmu", "flavours")
    # the native plants also offer Model Exchange, with variables of their own (states,
    # derivatives, event indicators, noise_period): the cases use the variables of both
    cases = cases_for(py.md, name, seed, set(py.vars) & set(nat.vars))
    problems: list[str] = []
    calls = refused = same_text = model_text = 0
    for ops in cases:
        a, b = py.case(ops), nat.case(ops)
        calls += len(b)
        refused += sum(r["status"] >= 2 for r in b)
        sa, sb = [_norm(r["status"]) for r in a], [_norm(r["status"]) for r in b]
        if sa != sb:
            k = next((j for j, (x, y) in enumerate(zip(sa, sb)) if x != y), min(len(sa), len(sb)) - 1)
            problems.append(f"{_describe(ops)}\n    call {k + 1} ({_describe([ops[k]])}): pythonfmu {sa[k]}, "
                            f"native {sb[k]}\n    pythonfmu: {a[k]['error']}\n    native: {b[k]['error']}")
        for j, (ra, rb) in enumerate(zip(a, b)):
            if not (ra["error"] and rb["error"]):
                continue
            if ra["error"] == rb["error"]:
                same_text += 1
            elif any(LAYER_MESSAGE.search(m.split("] ", 1)[-1]) for m in (ra["error"], rb["error"])):
                problems.append(f"{_describe(ops)}\n    call {j + 1} ({_describe([ops[j]])}): "
                                f"the flavours' messages differ\n    pythonfmu: {ra['error']}\n"
                                f"    native: {rb['error']}")
            else:
                model_text += 1  # a model's own message (e.g. Python's and the C's JSON parser)
        for label, res in (("pythonfmu", a), ("native", b)):
            for j, r in enumerate(res):  # the first violation of each case and flavour
                if r["status"] >= 4:
                    problems.append(f"{label}: call {j + 1} ({_describe([ops[j]])}) returned {r['status']} in "
                                    f"{_describe(ops)}")
                elif not r["message"]:
                    problems.append(f"{label}: call {j + 1} ({_describe([ops[j]])}) returned fmi2Error without "
                                    f"an error message in {_describe(ops)}")
                elif r["note"]:
                    problems.append(f"{label}: non-finite output {r['note']} after the OK step before call {j + 1} "
                                    f"in {_describe(ops)}")
                else:
                    continue
                break
    py.free()
    nat.free()
    return {"fmu": name, "cases": len(cases), "calls": calls, "refused": refused, "problems": problems,
            "same_text": same_text, "model_text": model_text, "seconds": round(time.perf_counter() - t0, 2)}


# ============================================================================ the test

def _run(fmu_dir: Path, name: str) -> dict:
    seed = zlib.crc32(name.encode())  # fixed per FMU
    p = subprocess.run([sys.executable, __file__, str(fmu_dir), name, str(seed)], capture_output=True, text=True,
                       timeout=600)
    report = {"fmu": name, "seed": seed, "returncode": p.returncode, "stderr": p.stderr[-3000:]}
    lines = p.stdout.strip().splitlines()
    if lines:
        try:
            report.update(json.loads(lines[-1]))
        except ValueError:
            report["stdout"] = p.stdout[-3000:]
    return report


def test_both_flavours_accept_and_refuse_the_same_calls(fmu_dir, capsys):
    missing = [n for n in NAMES if not all((d / f"{n}.fmu").is_file() for d in (fmu_dir, fmu_dir / "native"))]
    assert not missing, f"the session build made no pythonfmu or native FMU for {missing}"
    t0 = time.perf_counter()
    with ThreadPoolExecutor(max_workers=2) as pool:
        reports = list(pool.map(lambda n: _run(fmu_dir, n), NAMES))
    wall = time.perf_counter() - t0
    bad = [r for r in reports if r["returncode"] != 0 or r.get("problems") or "cases" not in r]
    with capsys.disabled():
        print(f"\nflavour checks: {len(NAMES)} FMUs x 2 flavours, {sum(r.get('cases', 0) for r in reports)} cases, "
              f"{sum(r.get('calls', 0) for r in reports)} calls per flavour "
              f"({sum(r.get('refused', 0) for r in reports)} refused by both; error messages: "
              f"{sum(r.get('same_text', 0) for r in reports)} the same text, "
              f"{sum(r.get('model_text', 0) for r in reports)} a model's own wording), {wall:.1f} s")
    lines = []
    for r in bad:
        lines.append(f"{r['fmu']} (seed {r['seed']}, exit {r['returncode']}): {len(r.get('problems', []))} problems")
        lines += ["  " + p for p in r.get("problems", [])[:12]]
        if r["returncode"] != 0 or "cases" not in r:
            lines.append("  stderr: " + r["stderr"])
    assert not bad, "\n".join(lines)


if __name__ == "__main__":
    print(json.dumps(worker(Path(sys.argv[1]), sys.argv[2], int(sys.argv[3]))))
