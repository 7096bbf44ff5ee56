"""The component layer of the master: one :class:`FmuComponent` per loaded FMU
instance, and a :class:`Pool` that keeps instances for reuse.

A component owns what belongs to the FMU instance itself, whatever run it
serves: loading the shared library (fmpy's ``FMU2Slave`` / ``FMU3Slave``;
Model Exchange ``FMU2Model`` / ``FMU3Model``, integrated by
:class:`cosim.me.MeComponent`), instantiation with a log sink, setup
(experiment, start values and parameters), initialization, ``reset``
(fmi2Reset / fmi3Reset), termination, freeing, and its FMU state
(fmi2GetFMUstate ...).  A :class:`~cosim.master.Simulation` binds one
component per system component for a run; the run's ports, plan and result
stay with the simulation.  This is libcosim's ``slave`` interface in Python.

The raw C side in ONE place
---------------------------
fmpy keeps the ctypes functions of a library in the private ``_functions``
dict of its FMU objects and the library in ``dll``; this module is the only
one that reads them.  :attr:`FmuComponent.functions` (name -> ctypes
function, argument and result types set), :meth:`FmuComponent.address`
(the C function pointer as an int) and :attr:`FmuComponent.handle` (the
instance pointer, ``fmi2Component`` / ``fmi3Instance``, as an int) are what
the stepping plan (:mod:`cosim.schemes`) calls, and what a compiled executor
of that plan takes over.

Reuse: the :class:`Pool`
------------------------
A pool keeps instances between runs, keyed by (FMU file as it is on disk,
component name, interface, loggingOn).  A simulation with ``pool=`` takes
its instances from the pool and gives them back when it closes: an instance
that served a run is reset (fmi2Reset / fmi3Reset) when it is taken again,
so the next run starts from the state after instantiation, with the same
rows as a fresh instance, bit for bit (tested).  The FMI 2.0 rules of
:mod:`cosim.instances` hold for reuse too:

- an instance whose run failed on it (fmi2Discard, fmi2Error, a NaN output,
  a call timeout) is freed, never reused: a new instance is made next time;
  after fmi2Error it gets fmi2FreeInstance only, no fmi2Terminate;
- after fmi2Fatal no function of that copy of the library is called again,
  for any instance (FMI 2.0, 2.1.5): its instances are left allocated (kept
  referenced here, so that their callbacks stay valid), and the FMU file is
  extracted again: later instances load a new copy of the library;
- a reset that fails is treated the same way (freed, or abandoned after
  fmi2Fatal) and a new instance is made;
- shared libraries are never unloaded (no dlclose; see
  :mod:`cosim.instances`).
"""
from __future__ import annotations

import atexit
import ctypes
import shutil
import tempfile
import threading
from collections import deque
from pathlib import Path
from typing import Callable

from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Model, FMU2Slave, fmi2Boolean, fmi2Terminated
from fmpy.fmi3 import FMU3Model, FMU3Slave

from .fmilog import make_callbacks, release
from .fmuinfo import FmuInfo, extracted_dir
from .pythonfmu_host import dedupe_sys_path, guard_exit
from .paths import resolved as _resolve

__all__ = ["FmuComponent", "Pool", "CallFailed", "library_dir"]

_STATUS = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
_LOG_LINES = 200  # per instance, as the master's

#: components left allocated after fmi2Fatal / fmi3Fatal: their callbacks must stay valid
_ABANDONED: list = []
#: extraction folders whose library returned Fatal: never called again
_POISONED: set[str] = set()
#: FMU file key -> the extraction in use after a Fatal (a new copy of the library)
_REPLACED: dict[tuple, Path] = {}
_FRESH_ROOT: list[Path] = []
_lock = threading.Lock()


def _function_table(fmu) -> list[tuple]:
    """fmpy's ``_FMU._loadFunctions`` without the ctypes side: for every FMI method of
    ``fmu``'s class, (method name, C symbol, argument names, argument types, result
    type), derived from the method's annotations exactly as fmpy 0.3 does."""
    import inspect
    import types
    import typing

    prefix = "fmi2" if type(fmu).__name__.startswith("FMU2") else "fmi3"  # (no FMI 1.0 here)
    table = []
    for name, _ in inspect.getmembers(fmu):
        if not name.startswith(prefix):
            continue
        sig = inspect.signature(getattr(fmu, name))
        argnames = [p.name for p in sig.parameters.values()]
        argtypes = [typing.get_args(p.annotation)[0] if isinstance(p.annotation, types.UnionType) else p.annotation
                    for p in sig.parameters.values()]
        restype = sig.return_annotation
        restype = ctypes.c_char_p if restype is bytes else (ctypes.c_int if restype is int else restype)
        table.append((name, name, argnames, argtypes, restype))
    return table


_TABLES: dict[type, list[tuple]] = {}
#: (fmpy class, library handle) -> the bound functions: libraries are never unloaded (see
#: cosim.instances), so a handle always names the same loaded copy of a library
_BOUND: dict[tuple, dict] = {}


class _CachedTable:
    """Mixin over an fmpy FMU class: the function table (fmpy derives it from
    ~35 ``inspect.signature`` calls, about 1 ms per instance) is computed once
    per class, and the ctypes functions (argument and result types set) once per
    loaded library: later instances of the same library share them."""

    def _loadFunctions(self) -> None:
        key = (type(self), self.dll._handle)
        with _lock:
            bound = _BOUND.get(key)
            if bound is None:
                table = _TABLES.get(type(self))
                if table is None:
                    table = _TABLES[type(self)] = _function_table(self)
                bound = {}
                for name, c_name, argnames, argtypes, restype in table:
                    c_fun = getattr(self.dll, c_name)
                    c_fun.argnames = argnames
                    c_fun.argtypes = argtypes
                    c_fun.restype = restype
                    bound[name] = c_fun
                _BOUND[key] = bound
        self._functions.update(bound)


class FMU2SlaveCached(_CachedTable, FMU2Slave):
    """:class:`fmpy.fmi2.FMU2Slave` with the function table cached per class."""


class FMU2ModelCached(_CachedTable, FMU2Model):
    """:class:`fmpy.fmi2.FMU2Model` with the function table cached per class."""


class FMU3SlaveCached(_CachedTable, FMU3Slave):
    """:class:`fmpy.fmi3.FMU3Slave` with the function table cached per class."""


class FMU3ModelCached(_CachedTable, FMU3Model):
    """:class:`fmpy.fmi3.FMU3Model` with the function table cached per class."""


class CallFailed(Exception):
    """An FMI call of a component (or loading its library) failed.

    ``call`` is the function (``"load shared library"`` when the library
    does not load), ``status`` the FMI status returned (None: none, e.g. a
    NULL instance), ``reason`` the text for the master's message.
    """

    def __init__(self, call: str, status: int | None, reason: str):
        super().__init__(f"{call}: {reason}")
        self.call, self.status, self.reason = call, status, reason


def _file_key(path: Path) -> tuple:
    st = path.stat()
    return (str(path), st.st_size, st.st_mtime_ns)


def library_dir(path: str | Path) -> Path:
    """Folder the library of the FMU file ``path`` is loaded from: the
    process's extraction (:func:`cosim.fmuinfo.extracted_dir`), or, once a
    library copy returned Fatal, a new extraction (a new copy of the library)."""
    path = _resolve(Path(path))
    key = _file_key(path)
    with _lock:
        d = _REPLACED.get(key)
    if d is None:
        d = extracted_dir(path)
    if str(d) not in _POISONED:
        return d
    from fmpy import extract

    with _lock:
        if not _FRESH_ROOT:
            _FRESH_ROOT.append(Path(tempfile.mkdtemp(prefix="cosim_fresh_fmus_")))
            atexit.register(shutil.rmtree, _FRESH_ROOT[0], True)
        d = Path(tempfile.mkdtemp(prefix=path.stem + "_", dir=_FRESH_ROOT[0]))
        extract(str(path), unzipdir=str(d))
        _REPLACED[key] = d
    return d


class _Record:
    """Where a component's messages go while no simulation holds it."""

    __slots__ = ("log", "errors_logged")

    def __init__(self) -> None:
        self.log: deque = deque(maxlen=_LOG_LINES)
        self.errors_logged = 0


class FmuComponent:
    """One loaded FMU instance (see the module docstring).

    Parameters
    ----------
    name : str
        Instance name (``instanceName`` of the instantiate call).
    path : Path
        The FMU file.
    info : FmuInfo
        Its model description summary (:func:`cosim.fmuinfo.fmu_info`).
    interface : {"cs", "me"}
        Co-Simulation, or Model Exchange (integrated by the master).
    logging_on : bool
        ``loggingOn`` of the instantiate call.

    Attributes
    ----------
    fmi : {"fmi2", "fmi3"}
        Prefix of the FMI functions.
    fmu : object
        The fmpy FMU object (``FMU2Slave``, ``FMU3Slave``, ``FMU2Model``,
        ``FMU3Model``) once loaded; its public methods are used where speed
        does not matter.
    handle : int or None
        The instance pointer (``fmi2Component`` / ``fmi3Instance``).
    functions : dict of str to ctypes function
        The library's FMI functions by name (fmpy's table; argument and
        result types set).  Raw: no status check, no logging.
    state : str
        ``new``, ``loaded``, ``instantiated``, ``initializing``,
        ``initialized``, ``terminated``, ``freed`` or ``abandoned``.
    runs : int
        Runs this instance has served (reset between them).
    """

    def __init__(self, name: str, path: Path, info: FmuInfo, interface: str = "cs", *, logging_on: bool = True):
        self.name = name
        self.path = Path(path)
        self.info = info
        self.interface = interface
        self.logging_on = bool(logging_on)
        self.fmi = f"fmi{info.fmi_major}"
        self.fmu = None
        self.handle: int | None = None
        self.functions: dict[str, Callable] = {}
        self.state = "new"
        self.runs = 0
        self.library: Path | None = None  # the extraction folder the library was loaded from
        self.pool_key: tuple | None = None  # set by the pool that made it
        self.callbacks = None  # FMI 2.0 callback structure (kept alive with the instance)
        self.log_key = 0
        self._own = _Record()
        self._target = self._own  # object with .log (deque) and .errors_logged (int)

    def __repr__(self) -> str:
        return f"FmuComponent({self.name!r}, {self.path.name}, {self.fmi}, {self.interface}, {self.state})"

    # ------------------------------------------------------------------ messages

    @property
    def log(self) -> deque:
        """The log the component's messages go to now."""
        return self._target.log

    def bind(self, record) -> None:
        """Send the instance's messages to ``record.log`` (a deque) and count
        those of status Error or Fatal in ``record.errors_logged`` (the
        master's per-run record of the component); None: the component's own."""
        self._target = self._own if record is None else record

    def _sink(self, status: int, instance_name: str, category: str, text: str) -> None:
        target = self._target
        label = _STATUS[status] if 0 <= status < len(_STATUS) else str(status)
        target.log.append(f"[{label}] {category}: {text}".rstrip())
        if status >= 3:
            target.errors_logged += 1

    # ------------------------------------------------------------------ life cycle

    def instantiate(self) -> None:
        """Load the library and instantiate (fmi2Instantiate,
        fmi3InstantiateCoSimulation / ModelExchange).

        Raises
        ------
        CallFailed
            ``call`` "load shared library" if the library does not load, else
            the instantiate function (the instance is then not allocated).
        """
        if self.state != "new":
            raise RuntimeError(f"{self!r}: instantiate() on an instance that is {self.state}")
        md = self.info.model_description
        fmi3 = self.fmi == "fmi3"
        me = self.interface == "me"
        if me:
            cls, element = (FMU3ModelCached if fmi3 else FMU2ModelCached), md.modelExchange
        else:
            cls, element = (FMU3SlaveCached if fmi3 else FMU2SlaveCached), md.coSimulation
        try:
            self.library = library_dir(self.path)
            fmu = cls(guid=md.guid, unzipDirectory=str(self.library), modelIdentifier=element.modelIdentifier,
                      instanceName=self.name)
        except Exception as exc:  # fmpy raises plain Exception for a missing/unloadable library
            raise CallFailed("load shared library", None, str(exc)) from exc
        self.fmu = fmu
        self.state = "loaded"
        try:
            if fmi3:
                sink = self._sink

                def log_message(env, status, category, message, _sink=sink, _name=self.name):
                    _sink(int(status), _name, (category or b"").decode("utf-8", "replace"),
                          (message or b"").decode("utf-8", "replace"))

                if me:
                    fmu.instantiate(visible=False, loggingOn=self.logging_on, logMessage=log_message)
                else:  # no event mode, no early return: plain fixed communication steps
                    fmu.instantiate(visible=False, loggingOn=self.logging_on, eventModeUsed=False,
                                    earlyReturnAllowed=False, logMessage=log_message)
            else:
                # one process-wide logger routes messages by instance (see cosim.fmilog)
                self.callbacks, self.log_key = make_callbacks(self._sink)
                fmu.instantiate(callbacks=self.callbacks, loggingOn=self.logging_on)
        except FMICallException as exc:
            self._drop_log()
            raise CallFailed(exc.function, exc.status, str(exc)) from exc
        except Exception as exc:  # fmpy: "Failed to instantiate model"
            self._drop_log()
            raise CallFailed(f"{self.fmi}Instantiate", None, str(exc)) from exc
        self.state = "instantiated"
        # fmpy's private table of the library's functions: read here, and only here
        self.functions = fmu._functions
        self.handle = fmu.component
        # pythonfmu adds to sys.path at every instantiation (pythonfmu3 too); a plain pythonfmu
        # 2.0 library needs the exit fix (valgrind shows no exit bug of pythonfmu3's)
        dedupe_sys_path()
        if not fmi3:
            guard_exit(self.functions["fmi2GetVersion"])

    def _drop_log(self) -> None:
        if self.log_key:
            release(self.log_key)
            self.log_key = 0

    def setup_experiment(self, start_time: float) -> None:
        """FMI 2.0 fmi2SetupExperiment (no tolerance, no stop time); raises FMICallException."""
        self.fmu.setupExperiment(startTime=start_time, stopTime=None)

    def enter_initialization(self, start_time: float) -> None:
        """fmi2EnterInitializationMode (FMI 3.0: fmi3EnterInitializationMode at
        ``start_time``, no tolerance, no stop time); raises FMICallException."""
        if self.fmi == "fmi3":
            self.fmu.enterInitializationMode(startTime=start_time)
        else:
            self.fmu.enterInitializationMode()
        self.state = "initializing"

    def exit_initialization(self) -> None:
        """fmi2ExitInitializationMode / fmi3ExitInitializationMode; raises FMICallException."""
        self.fmu.exitInitializationMode()
        self.state = "initialized"

    def termination_requested(self) -> bool:
        """FMI 2.0, after fmi2DoStep returned fmi2Discard: fmi2GetBooleanStatus(fmi2Terminated)
        (False when the call fails or the FMU does not answer)."""
        flag = fmi2Boolean(0)
        try:
            st = self.functions["fmi2GetBooleanStatus"](self.handle, fmi2Terminated, ctypes.byref(flag))
        except (KeyError, ctypes.ArgumentError):
            return False
        return st <= 1 and bool(flag.value)

    def terminate(self) -> None:
        """fmi2Terminate / fmi3Terminate; raises FMICallException."""
        self.fmu.terminate()
        self.state = "terminated"

    def reset(self) -> int:
        """fmi2Reset / fmi3Reset: back to the state after instantiation; returns the status
        (> 1: the instance cannot be reused)."""
        st = self.functions[f"{self.fmi}Reset"](self.handle)
        if st <= 1:
            self.state = "instantiated"
        return st

    def free(self) -> None:
        """fmi2FreeInstance / fmi3FreeInstance (not fmpy's freeInstance(), which unloads the
        library, see :mod:`cosim.instances`); an error while freeing is logged, never raised."""
        if self.state in ("instantiated", "initializing", "initialized", "terminated"):
            try:
                getattr(self.fmu, f"{self.fmi}FreeInstance")(self.handle)
            except FMICallException as exc:
                self.log.append(f"[master] {self.fmi}FreeInstance failed: {exc}")
        if self.state not in ("abandoned",):
            self.state = "freed"
        self._drop_log()
        self.fmu = None
        self.handle = None
        self.functions = {}
        self._target = self._own

    def abandon(self) -> None:
        """After Fatal: no further call; the instance stays allocated (and referenced)."""
        if self.state != "abandoned":
            self.log.append(f"[master] {self.fmi}Fatal: instance left allocated, no further FMI calls")
            self.state = "abandoned"
            _ABANDONED.append(self)
            if self.library is not None:
                _POISONED.add(str(self.library))

    @property
    def poisoned(self) -> bool:
        """Its library copy returned Fatal (for this or another instance)."""
        return self.library is not None and str(self.library) in _POISONED

    @property
    def reusable(self) -> bool:
        return self.state in ("instantiated", "terminated") and not self.poisoned

    # ------------------------------------------------------------------ FMU state (rollback)

    def get_state(self):
        return self.fmu.getFMUState() if self.fmi == "fmi3" else self.fmu.getFMUstate()

    def set_state(self, state) -> None:
        if self.fmi == "fmi3":
            self.fmu.setFMUState(state)
        else:
            self.fmu.setFMUstate(state)

    def free_state(self, state) -> None:
        if self.fmi == "fmi3":
            self.fmu.freeFMUState(state)
        else:
            self.fmu.freeFMUstate(state)

    # ------------------------------------------------------------------ the raw C side

    def function(self, name: str) -> Callable:
        """The raw ctypes function ``name`` (e.g. ``"fmi2DoStep"``) of the library."""
        try:
            return self.functions[name]
        except KeyError:
            raise KeyError(f"{self.name} ({self.path.name}): the library has no function {name!r} "
                           f"(state {self.state})") from None

    def address(self, name: str) -> int:
        """The C function pointer of ``name`` as an int (for a compiled executor)."""
        return ctypes.cast(self.function(name), ctypes.c_void_p).value


class Pool:
    """FMU instances kept for reuse across runs (see the module docstring).

    ``with Pool() as pool:`` frees every kept instance at the end
    (:meth:`close`).  Counters: ``instantiations`` (new instances made),
    ``reuses`` (instances reset and handed out again).

    Examples
    --------
    >>> with cosim.Pool() as pool:                                  # doctest: +SKIP
    ...     sim = cosim.Simulation(system, stop_time=20.0, pool=pool)
    ...     first = sim.run()
    ...     second = sim.rerun(parameters={"plant": {"Jp": 0.03}})  # same instances, fmi2Reset
    """

    def __init__(self) -> None:
        self._idle: dict[tuple, list[FmuComponent]] = {}
        self._closed = False
        self.instantiations = 0
        self.reuses = 0

    @staticmethod
    def key(path: Path, name: str, interface: str, logging_on: bool) -> tuple:
        """The pool key of an instance: the FMU file as it is now (path, size,
        modification time), the component name, the interface, loggingOn."""
        path = Path(path)
        return (*_file_key(path if path.is_absolute() else path.resolve()), name, interface, bool(logging_on))

    def acquire(self, name: str, path: Path, info: FmuInfo, interface: str = "cs", *, logging_on: bool = True,
                record=None) -> FmuComponent:
        """An instantiated component for a new run: a kept one, reset if it ran
        before, or a new one; its messages go to ``record`` (see :meth:`FmuComponent.bind`).

        Raises
        ------
        CallFailed
            If a new instance cannot be loaded or instantiated.
        """
        if self._closed:
            raise RuntimeError("the pool is closed")
        key = self.key(path, name, interface, logging_on)
        idle = self._idle.get(key)
        while idle:
            comp = idle.pop()
            if comp.poisoned:  # another instance of its library copy returned Fatal
                comp.abandon()
                continue
            comp.bind(record)
            st = comp.reset()  # every kept instance served a run
            if st > 1:
                comp.log.append(f"[master] {comp.fmi}Reset returned {comp.fmi}{_STATUS[st] if st < 6 else st}: "
                                "a new instance is made")
                if st >= 4:
                    comp.abandon()
                else:
                    comp.free()
                continue
            comp.runs += 1
            self.reuses += 1
            return comp
        comp = FmuComponent(name, path, info, interface, logging_on=logging_on)
        comp.pool_key = key
        comp.bind(record)
        comp.instantiate()
        comp.runs = 1
        self.instantiations += 1
        return comp

    def release(self, comp: FmuComponent, *, healthy: bool = True) -> None:
        """Give ``comp`` back after a run: kept if ``healthy`` and reusable (instantiated
        or terminated, its library not poisoned), else freed (abandoned after Fatal)."""
        if comp.poisoned:
            comp.abandon()
        elif healthy and comp.reusable and not self._closed:
            comp.bind(None)
            self._idle.setdefault(comp.pool_key, []).append(comp)
        else:
            comp.free()

    @property
    def idle(self) -> list[FmuComponent]:
        """The instances kept now (not in use by a simulation)."""
        return [c for cs in self._idle.values() for c in cs]

    def close(self) -> None:
        """Free every kept instance (abandoned ones excepted); the pool can no longer lend."""
        self._closed = True
        idle, self._idle = self._idle, {}
        for comps in idle.values():
            for comp in comps:
                if comp.poisoned:
                    comp.abandon()
                    continue
                if comp.state == "initialized":  # (a kept instance is instantiated or terminated)
                    try:
                        comp.terminate()
                    except FMICallException:
                        pass
                comp.free()

    def __enter__(self) -> "Pool":
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()
