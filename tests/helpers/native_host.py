"""A raw ctypes host for the native FMUs (FMI 2.0 and 3.0, Co-Simulation or Model Exchange), for tests.

Unlike fmpy's FMU2Slave it never raises on a status: every call returns the FMI status
as an int, and every message the FMU logs is kept in ``host.messages`` as
``(status, category, text)``. Used by tests/test_native_layer.py and by the fuzz
workers of tests/test_native_fuzz.py (tests/helpers/native_fuzz_worker.py, each in its own process).
"""
from __future__ import annotations

import ctypes as C
import tempfile
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

OK, WARNING, DISCARD, ERROR, FATAL = 0, 1, 2, 3, 4
TYPES2 = {"Real": "Real", "Integer": "Integer", "Boolean": "Boolean", "String": "String", "Enumeration": "Integer"}
TYPES3 = {"Float64": "Real", "Int32": "Integer", "Boolean": "Boolean", "String": "String"}


def extract(fmu: Path, dest: Path | None = None) -> Path:
    fmu = Path(fmu)
    if fmu.is_dir():
        return fmu
    dest = Path(dest) if dest is not None else Path(tempfile.mkdtemp(prefix=f"{fmu.stem}_"))
    with zipfile.ZipFile(fmu) as z:
        z.extractall(dest)
    return dest


class Var:
    def __init__(self, name, vr, type_, causality, variability, start, lo, hi):
        self.name, self.vr, self.type, self.causality = name, vr, type_, causality
        self.variability, self.start, self.lo, self.hi = variability, start, lo, hi

    def __repr__(self):
        return f"Var({self.name}, vr={self.vr}, {self.type}, {self.causality})"


def read_variables(unzipdir: Path) -> tuple[dict, list[Var]]:
    root = ET.parse(Path(unzipdir) / "modelDescription.xml").getroot()
    info = {"fmiVersion": root.get("fmiVersion"), "modelName": root.get("modelName")}
    cs = root.find("CoSimulation")
    me = root.find("ModelExchange")
    info["modelIdentifier"] = (cs if cs is not None else me).get("modelIdentifier")
    info["model_exchange"] = me is not None
    de = root.find("DefaultExperiment")
    info["stepSize"] = float(de.get("stepSize")) if de is not None and de.get("stepSize") else None
    out = []
    if info["fmiVersion"].startswith("2"):
        info["token"] = root.get("guid")
        for sv in root.find("ModelVariables"):
            t = sv[0]
            lo, hi = t.get("min"), t.get("max")
            out.append(Var(sv.get("name"), int(sv.get("valueReference")), TYPES2[t.tag],
                           sv.get("causality", "local"), sv.get("variability", "continuous"), t.get("start"),
                           float(lo) if lo else None, float(hi) if hi else None))
    else:
        info["token"] = root.get("instantiationToken")
        for el in root.find("ModelVariables"):
            if el.get("causality") == "independent":
                info["time_vr"] = int(el.get("valueReference"))
                continue
            lo, hi = el.get("min"), el.get("max")
            start = el.get("start")
            if el.tag == "String":
                s = el.find("Start")
                start = s.get("value") if s is not None else None
            out.append(Var(el.get("name"), int(el.get("valueReference")), TYPES3[el.tag],
                           el.get("causality", "local"), el.get("variability", "continuous"), start,
                           float(lo) if lo else None, float(hi) if hi else None))
    return info, out


LOGGER2 = C.CFUNCTYPE(None, C.c_void_p, C.c_char_p, C.c_int, C.c_char_p, C.c_char_p)
ALLOC2 = C.CFUNCTYPE(C.c_void_p, C.c_size_t, C.c_size_t)
FREE2 = C.CFUNCTYPE(None, C.c_void_p)
STEPFIN2 = C.CFUNCTYPE(None, C.c_void_p, C.c_int)
LOGGER3 = C.CFUNCTYPE(None, C.c_void_p, C.c_int, C.c_char_p, C.c_char_p)
_libc = C.CDLL(None)
_libc.calloc.restype = C.c_void_p
_libc.calloc.argtypes = [C.c_size_t, C.c_size_t]
_libc.free.argtypes = [C.c_void_p]


class Callbacks2(C.Structure):
    _fields_ = [("logger", LOGGER2), ("allocateMemory", ALLOC2), ("freeMemory", FREE2),
                ("stepFinished", STEPFIN2), ("componentEnvironment", C.c_void_p)]


_CT = {"Real": C.c_double, "Integer": C.c_int, "Boolean": C.c_int, "String": C.c_char_p}
_CT3 = {"Real": C.c_double, "Integer": C.c_int32, "Boolean": C.c_bool, "String": C.c_char_p}


class Host:
    """One instance of a native FMU (FMI 2.0 or 3.0), raw calls returning statuses."""

    def __init__(self, fmu: Path, instance: str = "inst", logging_on: bool = False, unzipdir: Path | None = None,
                 me: bool = False):
        self.dir = extract(Path(fmu), unzipdir)
        self.info, self.vars = read_variables(self.dir)
        self.by_name = {v.name: v for v in self.vars}
        self.version = 3 if self.info["fmiVersion"].startswith("3") else 2
        mid = self.info["modelIdentifier"]
        plat = "linux64" if self.version == 2 else "x86_64-linux"
        self.dll = C.CDLL(str(self.dir / "binaries" / plat / f"{mid}.so"))
        self.messages: list[tuple[int, str, str]] = []
        self.instance_name = instance
        self.c = None
        self._keep = []
        p = "fmi2" if self.version == 2 else "fmi3"
        self.p = p
        self.me = me  # instantiate for Model Exchange
        if self.version == 2:
            self._logger = LOGGER2(self._log2)
            self._callbacks = Callbacks2(self._logger, ALLOC2(lambda n, s: _libc.calloc(n, s)),
                                         FREE2(lambda q: _libc.free(q)), STEPFIN2(0), None)
            f = self.dll.fmi2Instantiate
            f.restype = C.c_void_p
            f.argtypes = [C.c_char_p, C.c_int, C.c_char_p, C.c_char_p, C.POINTER(Callbacks2), C.c_int, C.c_int]
        else:
            self._logger = LOGGER3(self._log3)
            f = self.dll.fmi3InstantiateCoSimulation
            f.restype = C.c_void_p
            f.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, C.c_bool, C.c_bool, C.c_bool, C.c_bool,
                          C.c_void_p, C.c_size_t, C.c_void_p, LOGGER3, C.c_void_p]
            if me:
                f = self.dll.fmi3InstantiateModelExchange
                f.restype = C.c_void_p
                f.argtypes = [C.c_char_p, C.c_char_p, C.c_char_p, C.c_bool, C.c_bool, C.c_void_p, LOGGER3]
        self.logging_on = logging_on

    # ---------------------------------------------------------------- logging
    def _log2(self, env, name, status, category, message):
        self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

    def _log3(self, env, status, category, message):
        self.messages.append((status, (category or b"").decode(), (message or b"").decode()))

    def errors(self) -> list[str]:
        return [m for s, _, m in self.messages if s >= ERROR]

    def clear(self):
        self.messages.clear()

    # ---------------------------------------------------------------- life cycle
    def fn(self, name, restype=C.c_int, argtypes=None):
        f = getattr(self.dll, f"{self.p}{name}")
        f.restype = restype
        if argtypes is not None:
            f.argtypes = argtypes
        return f

    def instantiate(self, token: str | None = None, resource_uri: str | None = "default", name: str | None = None):
        token = self.info["token"] if token is None else token
        if self.version == 2:
            uri = (self.dir / "resources").as_uri() if resource_uri == "default" else resource_uri
            self.c = self.dll.fmi2Instantiate((name if name is not None else self.instance_name).encode(),
                                              0 if self.me else 1,
                                              token.encode(), uri.encode() if uri else None,
                                              C.byref(self._callbacks), 0, int(self.logging_on))
        else:
            path = str(self.dir / "resources") + "/" if resource_uri == "default" else resource_uri
            if self.me:
                self.c = self.dll.fmi3InstantiateModelExchange(
                    (name if name is not None else self.instance_name).encode(), token.encode(),
                    path.encode() if path else None, False, bool(self.logging_on), None, self._logger)
                return self.c
            self.c = self.dll.fmi3InstantiateCoSimulation(
                (name if name is not None else self.instance_name).encode(), token.encode(),
                path.encode() if path else None, False, bool(self.logging_on), False, False, None, 0, None,
                self._logger, None)
        return self.c

    def setup(self, start: float = 0.0, stop: float | None = None) -> int:
        if self.version == 2:
            f = self.fn("SetupExperiment", argtypes=[C.c_void_p, C.c_int, C.c_double, C.c_double, C.c_int, C.c_double])
            return f(self.c, 0, 0.0, start, int(stop is not None), stop or 0.0)
        self._start, self._stop = start, stop
        return OK

    def enter_init(self) -> int:
        if self.version == 2:
            return self.fn("EnterInitializationMode", argtypes=[C.c_void_p])(self.c)
        f = self.fn("EnterInitializationMode", argtypes=[C.c_void_p, C.c_bool, C.c_double, C.c_double, C.c_bool,
                                                         C.c_double])
        start, stop = getattr(self, "_start", 0.0), getattr(self, "_stop", None)
        return f(self.c, False, 0.0, start, stop is not None, stop or 0.0)

    def exit_init(self) -> int:
        return self.fn("ExitInitializationMode", argtypes=[C.c_void_p])(self.c)

    def init(self, start: float = 0.0, **values) -> int:
        st = max(self.setup(start), OK)
        for k, v in values.items():
            st = max(st, self.set(k, v))
        st = max(st, self.enter_init())
        return max(st, self.exit_init())

    def do_step(self, t: float, h: float) -> int:
        if self.version == 2:
            f = self.fn("DoStep", argtypes=[C.c_void_p, C.c_double, C.c_double, C.c_int])
            return f(self.c, t, h, 1)
        f = self.fn("DoStep", argtypes=[C.c_void_p, C.c_double, C.c_double, C.c_bool, C.POINTER(C.c_bool),
                                        C.POINTER(C.c_bool), C.POINTER(C.c_bool), C.POINTER(C.c_double)])
        ev, term, early, last = C.c_bool(), C.c_bool(), C.c_bool(), C.c_double()
        st = f(self.c, t, h, True, C.byref(ev), C.byref(term), C.byref(early), C.byref(last))
        self.last_step3 = (ev.value, term.value, early.value, last.value)
        return st

    def terminated(self) -> bool:
        """FMI 2.0: fmi2GetBooleanStatus(fmi2Terminated); FMI 3.0: the last DoStep's terminateSimulation."""
        if self.version == 3:
            return bool(getattr(self, "last_step3", (0, 0))[1])
        v = C.c_int()
        self.fn("GetBooleanStatus", argtypes=[C.c_void_p, C.c_int, C.POINTER(C.c_int)])(self.c, 3, C.byref(v))
        return bool(v.value)

    def terminate(self) -> int:
        return self.fn("Terminate", argtypes=[C.c_void_p])(self.c)

    def reset(self) -> int:
        return self.fn("Reset", argtypes=[C.c_void_p])(self.c)

    def free(self) -> None:
        if self.c:
            self.fn("FreeInstance", restype=None, argtypes=[C.c_void_p])(self.c)
            self.c = None

    # ---------------------------------------------------------------- values
    def _fname(self, kind, type_):
        if self.version == 2:
            return f"{kind}{type_}"
        return f"{kind}{ {'Real': 'Float64', 'Integer': 'Int32', 'Boolean': 'Boolean', 'String': 'String'}[type_]}"

    def set_raw(self, type_: str, vrs: list[int], values: list) -> int:
        ct = (_CT if self.version == 2 else _CT3)[type_]
        n = len(vrs)
        vr_arr = (C.c_uint * n)(*vrs)
        if type_ == "String":
            vals = (C.c_char_p * n)(*[None if v is None else (v.encode() if isinstance(v, str) else v)
                                      for v in values])
        else:
            vals = (ct * n)(*values)
        f = getattr(self.dll, f"{self.p}{self._fname('Set', type_)}")
        f.restype = C.c_int
        if self.version == 2:
            return f(C.c_void_p(self.c), vr_arr, C.c_size_t(n), vals)
        return f(C.c_void_p(self.c), vr_arr, C.c_size_t(n), vals, C.c_size_t(n))

    def get_raw(self, type_: str, vrs: list[int]) -> tuple[int, list]:
        ct = (_CT if self.version == 2 else _CT3)[type_]
        n = len(vrs)
        vr_arr = (C.c_uint * n)(*vrs)
        vals = (ct * max(n, 1))()
        f = getattr(self.dll, f"{self.p}{self._fname('Get', type_)}")
        f.restype = C.c_int
        if self.version == 2:
            st = f(C.c_void_p(self.c), vr_arr, C.c_size_t(n), vals)
        else:
            st = f(C.c_void_p(self.c), vr_arr, C.c_size_t(n), vals, C.c_size_t(n))
        out = list(vals)[:n]
        if type_ == "String":
            out = [v.decode() if v is not None else None for v in out]
        elif type_ == "Boolean":
            out = [bool(v) for v in out]
        return st, out

    def set(self, name: str, value) -> int:
        v = self.by_name[name]
        return self.set_raw(v.type, [v.vr], [value])

    def get(self, name: str):
        v = self.by_name[name]
        st, out = self.get_raw(v.type, [v.vr])
        return out[0] if st <= WARNING else (st, out[0])

    # ---------------------------------------------------------------- FMU state
    def _st(self, name):
        return name if self.version == 2 else name.replace("FMUstate", "FMUState").replace("DeSerialize",
                                                                                             "Deserialize")

    def get_state(self, state: C.c_void_p | None = None) -> tuple[int, C.c_void_p]:
        state = state if state is not None else C.c_void_p()
        f = self.fn(self._st("GetFMUstate"), argtypes=[C.c_void_p, C.POINTER(C.c_void_p)])
        return f(self.c, C.byref(state)), state

    def set_state(self, state) -> int:
        return self.fn(self._st("SetFMUstate"), argtypes=[C.c_void_p, C.c_void_p])(self.c, state)

    def free_state(self, state: C.c_void_p) -> int:
        return self.fn(self._st("FreeFMUstate"), argtypes=[C.c_void_p, C.POINTER(C.c_void_p)])(self.c,
                                                                                             C.byref(state))

    def serialize(self, state) -> tuple[int, bytes]:
        size = C.c_size_t()
        st = self.fn(self._st("SerializedFMUstateSize"),
                     argtypes=[C.c_void_p, C.c_void_p, C.POINTER(C.c_size_t)])(self.c, state, C.byref(size))
        if st > WARNING:
            return st, b""
        buf = (C.c_char * size.value)()
        st = self.fn(self._st("SerializeFMUstate"), argtypes=[C.c_void_p, C.c_void_p, C.c_void_p, C.c_size_t])(
            self.c, state, buf, size)
        return st, bytes(buf)

    def deserialize(self, data: bytes) -> tuple[int, C.c_void_p]:
        state = C.c_void_p()
        buf = C.create_string_buffer(data, len(data)) if data else None
        st = self.fn(self._st("DeSerializeFMUstate"),
                     argtypes=[C.c_void_p, C.c_void_p, C.c_size_t, C.POINTER(C.c_void_p)])(
            self.c, buf, len(data), C.byref(state))
        return st, state

    def outputs(self, type_: str = "Real") -> dict:
        vs = [v for v in self.vars if v.causality == "output" and v.type == type_]
        st, vals = self.get_raw(type_, [v.vr for v in vs])
        return {v.name: x for v, x in zip(vs, vals)}

    # ---------------------------------------------------------------- Model Exchange
    def n_states(self) -> int:
        """Number of continuous states (from the modelDescription's derivatives)."""
        if not hasattr(self, "_nx"):
            root = ET.parse(self.dir / "modelDescription.xml").getroot()
            ms = root.find("ModelStructure")
            if self.version == 2:
                d = ms.find("Derivatives")
                self._nx = 0 if d is None else len(d)
                self._nz = int(root.get("numberOfEventIndicators", "0"))
            else:
                self._nx = len(ms.findall("ContinuousStateDerivative"))
                self._nz = len(ms.findall("EventIndicator"))
        return self._nx

    def n_indicators(self) -> int:
        self.n_states()
        return self._nz

    def set_time(self, t: float) -> int:
        return self.fn("SetTime", argtypes=[C.c_void_p, C.c_double])(self.c, t)

    def enter_event_mode(self) -> int:
        if self.version == 2:
            return self.fn("EnterEventMode", argtypes=[C.c_void_p])(self.c)
        return self.fn("EnterEventMode", argtypes=[C.c_void_p])(self.c)

    def enter_continuous_time_mode(self) -> int:
        return self.fn("EnterContinuousTimeMode", argtypes=[C.c_void_p])(self.c)

    def new_discrete_states(self) -> tuple[int, dict]:
        """fmi2NewDiscreteStates / fmi3UpdateDiscreteStates; the event info as a dict."""
        if self.version == 2:
            class EventInfo(C.Structure):
                _fields_ = [("newDiscreteStatesNeeded", C.c_int), ("terminateSimulation", C.c_int),
                            ("nominalsOfContinuousStatesChanged", C.c_int),
                            ("valuesOfContinuousStatesChanged", C.c_int), ("nextEventTimeDefined", C.c_int),
                            ("nextEventTime", C.c_double)]
            ei = EventInfo()
            st = self.fn("NewDiscreteStates", argtypes=[C.c_void_p, C.POINTER(EventInfo)])(self.c, C.byref(ei))
            return st, {k: getattr(ei, k) for k, _ in EventInfo._fields_}
        b = [C.c_bool() for _ in range(5)]
        nt = C.c_double()
        st = self.fn("UpdateDiscreteStates", argtypes=[C.c_void_p, *[C.POINTER(C.c_bool)] * 5,
                                                        C.POINTER(C.c_double)])(self.c, *[C.byref(x) for x in b],
                                                                                C.byref(nt))
        keys = ("newDiscreteStatesNeeded", "terminateSimulation", "nominalsOfContinuousStatesChanged",
                "valuesOfContinuousStatesChanged", "nextEventTimeDefined")
        return st, {**{k: x.value for k, x in zip(keys, b)}, "nextEventTime": nt.value}

    def completed_integrator_step(self) -> tuple[int, bool, bool]:
        if self.version == 2:
            ev, term = C.c_int(), C.c_int()
            st = self.fn("CompletedIntegratorStep", argtypes=[C.c_void_p, C.c_int, C.POINTER(C.c_int),
                                                               C.POINTER(C.c_int)])(self.c, 1, C.byref(ev),
                                                                                    C.byref(term))
        else:
            ev, term = C.c_bool(), C.c_bool()
            st = self.fn("CompletedIntegratorStep", argtypes=[C.c_void_p, C.c_bool, C.POINTER(C.c_bool),
                                                               C.POINTER(C.c_bool)])(self.c, True, C.byref(ev),
                                                                                     C.byref(term))
        return st, bool(ev.value), bool(term.value)

    def _vector(self, name2: str, name3: str, n: int, setter: bool = False, values=None) -> tuple[int, list]:
        arr = (C.c_double * max(n, 1))(*(values or []))
        f = self.fn(name2 if self.version == 2 else name3, argtypes=[C.c_void_p, C.c_void_p, C.c_size_t])
        st = f(self.c, arr, n)
        return st, list(arr)[:n]

    def set_states(self, x: list[float], n: int | None = None) -> int:
        return self._vector("SetContinuousStates", "SetContinuousStates", len(x) if n is None else n,
                            values=list(x))[0]

    def get_states(self, n: int | None = None) -> tuple[int, list]:
        return self._vector("GetContinuousStates", "GetContinuousStates", self.n_states() if n is None else n)

    def get_derivatives(self, n: int | None = None) -> tuple[int, list]:
        return self._vector("GetDerivatives", "GetContinuousStateDerivatives", self.n_states() if n is None else n)

    def get_event_indicators(self, n: int | None = None) -> tuple[int, list]:
        return self._vector("GetEventIndicators", "GetEventIndicators", self.n_indicators() if n is None else n)

    def get_nominals(self, n: int | None = None) -> tuple[int, list]:
        return self._vector("GetNominalsOfContinuousStates", "GetNominalsOfContinuousStates",
                            self.n_states() if n is None else n)
