"""ShellSlave: the thin FMI 2.0 co-simulation shell every FMU of this project uses.

An FMU script imports the shell under pythonfmu's name, because pythonfmu's C++
loader finds the model class with the regex ``^class (\\w+)\\(\\s*Fmi2Slave\\s*\\)\\s*:``::

    from fmu_support.shell import ShellSlave as Fmi2Slave

    class MyFmu(Fmi2Slave):
        ...

The shell adds what pythonfmu 0.7 lacks:

* declaration helpers (`ShellSlave.add_input`, `add_output`, `add_parameter`)
  that store values as attributes and attach units, ranges and dependencies;
* input validation: a non-finite or absurd value set by the master is logged at
  fmi2Error status (FMU, instance, variable, value, time), not applied, and the
  call returns fmi2Error through the status shim (see `fmu_support.build`);
* a `do_step` wrapper: subclasses implement ``step(t, h)``; a `ModelError` is
  logged and turned into fmi2Error; nothing ever escapes to pythonfmu (which
  would turn it into fmi2Fatal and destroy the Python instance);
* the checks of the native FMI layer (native/layer/qf_layer.c,
  native/fmi2/fmi2_layer.c), with the same rules and messages, so both flavours
  accept and refuse the same calls (tests/test_flavour_checks.py compares them):
  the FMI 2.0 state machine (a call in the wrong state is fmi2Error naming the
  call and the state; after an fmi2Error of ``exitInitializationMode`` or
  ``doStep`` only getters, FMU states, ``fmi2Reset`` and ``fmi2FreeInstance``
  work), a finite start time and a stop time not before it, a finite time and a
  positive finite step size, Strings shorter than `STRING_MAX` bytes, and every
  Real output finite after initialization and after each step (else fmi2Error
  naming the output, its value and the time: the instance stops there);
* a modelDescription that `fmpy.validation.validate_fmu` accepts: units,
  UnitDefinitions, ModelStructure with Outputs and InitialUnknowns;
* full state save (registered variables + time + ``core_state()``), JSON
  serialisable.

This module must stay importable with only numpy and the bundled pythonfmu: it
runs inside the FMU.
"""

from __future__ import annotations

import copy
import json
import math
import traceback
from abc import abstractmethod
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Optional, Sequence
from xml.etree.ElementTree import Element, SubElement

from pythonfmu import Fmi2Slave
from pythonfmu.enums import Fmi2Causality, Fmi2Initial, Fmi2Status, Fmi2Variability
from pythonfmu.variables import Boolean, Integer, Real, String

__all__ = [
    "ShellSlave",
    "ModelError",
    "DeclarationError",
    "VariableSpec",
    "UNIT_DEFINITIONS",
    "samples_in_step",
    "STRING_MAX",
    "resource_path",
    "read_resource_bytes",
    "read_resource_text",
    "read_resource_json",
]


class ModelError(ValueError):
    """A model cannot go on (non-finite state, impossible parameter...).

    Raised by a subclass's ``step``; the shell logs it at fmi2Error status with
    the simulation time, and ``fmi2DoStep`` returns fmi2Error.
    """


class DeclarationError(ValueError):
    """A variable declaration is invalid (duplicate name, missing description...)."""


# SI base-unit exponents (FMI 2.0 BaseUnit attributes) and factor of each unit
# our FMUs use. Units not listed here are still declared, without a BaseUnit.
UNIT_DEFINITIONS: dict[str, dict[str, float]] = {
    "1": {},
    "s": {"s": 1},
    "m": {"m": 1},
    "kg": {"kg": 1},
    "rad": {"rad": 1},
    "deg": {"rad": 1, "factor": math.pi / 180.0},
    "rad/s": {"rad": 1, "s": -1},
    "deg/s": {"rad": 1, "s": -1, "factor": math.pi / 180.0},
    "rad/s2": {"rad": 1, "s": -2},
    "m/s": {"m": 1, "s": -1},
    "m/s2": {"m": 1, "s": -2},
    "V": {"kg": 1, "m": 2, "s": -3, "A": -1},
    "A": {"A": 1},
    "N": {"kg": 1, "m": 1, "s": -2},
    "N.m": {"kg": 1, "m": 2, "s": -2},
    "V.s": {"kg": 1, "m": 2, "s": -2, "A": -1},
    "N/V": {"A": 1, "m": -1, "s": 1},
    "kg.m2": {"kg": 1, "m": 2},
    "Hz": {"s": -1},
}

_TYPES = {"Real": Real, "Integer": Integer, "Boolean": Boolean, "String": String}


def _xml_real(x: float) -> str:
    """A bound for the modelDescription that reads back as the same double (the native FMUs
    take their bounds from it): 16 digits when they round-trip, else Python's repr (pi / 2)."""
    text = f"{x:.16g}"
    return text if float(text) == x else repr(float(x))


@dataclass
class VariableSpec:
    """What the shell knows about one declared variable, beyond pythonfmu's object."""

    name: str
    type: str
    causality: str
    variability: str
    description: str
    unit: Optional[str] = None
    lo: Optional[float] = None
    hi: Optional[float] = None
    depends_on: Optional[list[str]] = None  # outputs only; None -> no input
    initial: Optional[str] = None
    value_reference: int = -1


def _finite(x: Any) -> bool:
    try:
        return math.isfinite(x)
    except TypeError:
        return False


#: longest String value in bytes (UTF-8) plus one, as QF_STRING_MAX of the native FMUs
#: (native/include/qfmu.h): a longer value is refused, in both flavours
STRING_MAX = 4096

# FMI 2.0 co-simulation states of an instance (the native layer's QFM_* modes) and their
# names in messages (qf_mode_name of native/layer/qf_layer.c)
_INSTANTIATED, _INIT, _STEP, _TERMINATED, _ERROR = "instantiated", "init", "step", "terminated", "error"
_MODE_NAMES = {_INSTANTIATED: "instantiated", _INIT: "initialization mode", _STEP: "step complete (initialized)",
               _TERMINATED: "terminated", _ERROR: "error (after a failed call)"}
_SET_MODES = (_INSTANTIATED, _INIT, _STEP)
_GET_MODES = (_INIT, _STEP, _TERMINATED, _ERROR)


class ShellSlave(Fmi2Slave):
    """Base class of all FMUs of this project (see module docstring).

    Subclasses declare variables in ``__init__`` (after ``super().__init__(**kwargs)``)
    and implement `step`; if they keep state outside registered variables they
    implement `core_state` / `restore_core_state`.

    Attributes
    ----------
    time : float
        Current simulation time: the start time after ``setup_experiment``,
        ``t + h`` after each successful ``do_step``.
    """

    #: human description of the FMU; subclasses override
    description: Optional[str] = None

    def __init__(self, **kwargs: Any) -> None:
        super().__init__(**kwargs)
        self.time: float = 0.0
        self.start_time: float = 0.0
        self.stop_time: Optional[float] = None
        self._specs: dict[int, VariableSpec] = {}
        self._by_name: dict[str, VariableSpec] = {}
        self._real_outputs: list[str] = []
        self._initialized = False  # initialize() ran (or a state of an initialized instance was set)
        self._mode = _INSTANTIATED
        self._state_set_in_init = False  # see exit_initialization_mode

    # ------------------------------------------------------------------ declaration
    def _declare(self, spec: VariableSpec, start: Any) -> None:
        if not spec.name or not spec.name.isidentifier():
            raise DeclarationError(f"{type(self).__name__}: variable name {spec.name!r} is not an identifier")
        if spec.name in self._by_name:
            raise DeclarationError(f"{type(self).__name__}: variable {spec.name!r} declared twice")
        if hasattr(type(self), spec.name) or spec.name in ("time", "vars", "resources", "instance_name"):
            raise DeclarationError(
                f"{type(self).__name__}: variable {spec.name!r} would shadow an attribute of the class")
        if not spec.description or not spec.description.strip():
            raise DeclarationError(f"{type(self).__name__}: variable {spec.name!r} needs a description")
        if spec.type not in _TYPES:
            raise DeclarationError(
                f"{type(self).__name__}: variable {spec.name!r} has type {spec.type!r}, not one of {sorted(_TYPES)}")
        if spec.unit is not None and spec.type != "Real":
            raise DeclarationError(f"{type(self).__name__}: unit on non-Real variable {spec.name!r}")
        if spec.type == "Real":
            start = float(start)
            if spec.initial != "calculated" and not _finite(start):
                raise DeclarationError(f"{type(self).__name__}: start of {spec.name!r} is {start!r}, not finite")
            if (spec.lo is not None and start < spec.lo) or (spec.hi is not None and start > spec.hi):
                raise DeclarationError(
                    f"{type(self).__name__}: start {start!r} of {spec.name!r} outside [{spec.lo}, {spec.hi}]")
        elif spec.type == "Integer":
            start = int(start)
        elif spec.type == "Boolean":
            start = bool(start)
        else:
            start = str(start)
        setattr(self, spec.name, start)
        var = _TYPES[spec.type](
            spec.name,
            causality=Fmi2Causality[spec.causality],
            variability=Fmi2Variability[spec.variability],
            initial=Fmi2Initial[spec.initial] if spec.initial else None,
            description=spec.description,
        )
        self.register_variable(var, nested=False)
        spec.value_reference = var.value_reference
        self._specs[var.value_reference] = spec
        self._by_name[spec.name] = spec
        if spec.type == "Real" and spec.causality == "output":
            self._real_outputs.append(spec.name)

    def add_input(self, name: str, unit: Optional[str], description: str, start: float,
                  lo: Optional[float] = None, hi: Optional[float] = None) -> None:
        """Declare a continuous Real input stored as ``self.<name>``.

        Parameters
        ----------
        lo, hi
            Bounds beyond which a value is absurd (written as min/max in the
            modelDescription); a value outside is rejected with fmi2Error.
        """
        self._declare(VariableSpec(name, "Real", "input", "continuous", description, unit, lo, hi), start)

    def add_output(self, name: str, unit: Optional[str], description: str, start: float,
                   depends_on: Sequence[str] = ()) -> None:
        """Declare a continuous Real output stored as ``self.<name>``.

        Parameters
        ----------
        start
            Initial attribute value (the output is ``initial="calculated"``:
            the master reads it after initialisation).
        depends_on
            Names of inputs this output depends on directly (feedthrough).
            Empty (the default): the output depends on no input.
        """
        self._declare(VariableSpec(name, "Real", "output", "continuous", description, unit,
                                   depends_on=list(depends_on), initial="calculated"), start)

    def add_parameter(self, name: str, unit: Optional[str], description: str, start: Any,
                      type: str = "Real", variability: str = "fixed",
                      lo: Optional[float] = None, hi: Optional[float] = None) -> None:
        """Declare a parameter (``type`` Real/Integer/Boolean/String, ``variability`` fixed/tunable).

        A fixed parameter can be set only before ``exitInitializationMode``;
        a tunable one also between steps.
        """
        if variability not in ("fixed", "tunable"):
            raise DeclarationError(f"{self.__class__.__name__}: parameter {name!r} variability must be "
                                   f"fixed or tunable, not {variability!r}")
        self._declare(VariableSpec(name, type, "parameter", variability, description, unit, lo, hi,
                                   initial="exact"), start)

    # ------------------------------------------------------------------ logging
    def _prefix(self) -> str:
        return f"[{self.modelName}/{self.instance_name} t={self.time:.9g}]"

    def log(self, msg: str, status: Fmi2Status = Fmi2Status.ok, category: Optional[str] = None,
            debug: Any = None) -> None:
        # pythonfmu's C++ passes the message as the logger's *format* string:
        # escape '%' so a host formatting it prints the text unchanged.
        super().log(msg.replace("%", "%%"), status, category)

    def log_info(self, msg: str) -> None:
        """Log at fmi2OK with the FMU/instance/time prefix."""
        self.log(f"{self._prefix()} {msg}", Fmi2Status.ok)

    def log_warning(self, msg: str) -> None:
        """Log at fmi2Warning with the FMU/instance/time prefix."""
        self.log(f"{self._prefix()} {msg}", Fmi2Status.warning)

    def log_error(self, msg: str) -> None:
        """Log at fmi2Error: with the status shim, the current FMI call then returns fmi2Error."""
        self.log(f"{self._prefix()} {msg}", Fmi2Status.error)

    # ------------------------------------------------------------------ life cycle
    def _in_mode(self, fn: str, modes: Sequence[str]) -> bool:
        """True if the instance is in one of ``modes``; else log fmi2Error naming the call and the state
        (the native layer's check at the start of every FMI call)."""
        if self._mode in modes:
            return True
        self.log_error(f"{fn} called in the wrong state: the instance is {_MODE_NAMES[self._mode]}")
        return False

    def setup_experiment(self, start_time: float, stop_time: Optional[float] = None,
                         tolerance: Optional[float] = None) -> None:
        if not self._in_mode("fmi2SetupExperiment", (_INSTANTIATED,)):
            return
        if not _finite(start_time):
            self.log_error(f"fmi2SetupExperiment: start time {start_time!r} is not finite")
            return
        if stop_time is not None and not stop_time >= start_time:
            self.log_error(f"fmi2SetupExperiment: stop time {stop_time!r} is before the start time {start_time!r}")
            return
        self.start_time = float(start_time)
        self.time = float(start_time)
        self.stop_time = stop_time

    def enter_initialization_mode(self) -> None:
        if self._in_mode("fmi2EnterInitializationMode", (_INSTANTIATED,)):
            self._mode = _INIT

    def exit_initialization_mode(self) -> None:
        if self._mode == _STEP and self._state_set_in_init:
            # a state of an initialized instance was set during initialization mode: it built
            # the core already; the instance goes on from that state (the native layer refuses
            # this call there: the restored state is in step mode)
            self._state_set_in_init = False
            return
        if not self._in_mode("fmi2ExitInitializationMode", (_INIT,)):
            return
        self._initialized = True
        try:
            self.initialize()
        except ModelError as e:
            self._mode = _ERROR
            self.log_error(f"initialization failed: {e}")
            return
        except Exception as e:  # never escape to pythonfmu
            self._mode = _ERROR
            self._log_exception("initialization failed", e)
            return
        if self._outputs_finite("initialization failed"):
            self._mode = _STEP
        else:
            self._mode = _ERROR

    def terminate(self) -> None:
        if self._in_mode("fmi2Terminate", (_STEP,)):
            self._mode = _TERMINATED

    def _outputs_finite(self, what: str) -> bool:
        """True if every Real output is finite; else log fmi2Error naming the first that is not
        (``check_outputs`` of the native layer, same message)."""
        for name in self._real_outputs:
            value = getattr(self, name)
            if not _finite(value):
                self.log_error(f"{what}: output {name} = {value!r} is not finite (a model fault); "
                               "the instance stops here")
                return False
        return True

    def initialize(self) -> None:
        """Hook called at ``exitInitializationMode`` (parameters are final). Default: nothing."""

    @abstractmethod
    def step(self, t: float, h: float) -> Optional[bool]:
        """Advance the model from ``t`` to ``t + h``.

        Raise `ModelError` when the model cannot go on (-> fmi2Error with the
        message). Return False to reject the step without an error
        (-> fmi2Discard). Return None (or True) on success.
        """

    def do_step(self, current_time: float, step_size: float) -> bool:
        """fmi2DoStep: checks, `step`, then every Real output finite (False: fmi2Discard, or
        fmi2Error through the status shim when an error was logged)."""
        if not self._in_mode("fmi2DoStep", (_STEP,)):
            return False
        if not (_finite(current_time) and _finite(step_size) and step_size > 0.0):
            self.log_error(f"fmi2DoStep: rejected step from t={current_time!r} with h={step_size!r} (the "
                           "communication point must be finite and the step size positive and finite)")
            return False
        what = f"step from t={current_time!r} with h={step_size!r} failed"
        try:
            ok = self.step(current_time, step_size)
        except ModelError as e:
            self._mode = _ERROR
            self.log_error(f"{what}: {e}")
            return False
        except Exception as e:
            self._mode = _ERROR
            self._log_exception(what, e)
            return False
        if ok is False:  # a plain rejection (fmi2Discard): the instance may go on
            return False
        if not self._outputs_finite(what):
            self._mode = _ERROR
            return False
        self.time = current_time + step_size
        return True

    def _log_exception(self, what: str, e: BaseException) -> None:
        tb = "".join(traceback.format_exception(type(e), e, e.__traceback__))
        self.log_error(f"{what}: {type(e).__name__}: {e}\n{tb}")

    # ------------------------------------------------------------------ set with validation
    def _check_settable(self, vr: int, expected: str) -> Optional[VariableSpec]:
        spec = self._specs.get(vr)
        if spec is None:
            self.log_error(f"no variable with valueReference {vr}")
            return None
        if spec.type != expected:
            self.log_error(f"variable {spec.name!r} (valueReference {vr}) is {spec.type}, not {expected}")
            return None
        if spec.causality not in ("input", "parameter"):
            self.log_error(f"variable {spec.name!r} is an {spec.causality}; it cannot be set")
            return None
        if spec.causality == "parameter" and spec.variability == "fixed" and self._mode not in (_INSTANTIATED, _INIT):
            self.log_error(f"fixed parameter {spec.name!r} cannot be set after initialization")
            return None
        return spec

    def set_real(self, vrs: Sequence[int], values: Sequence[float]) -> None:
        if not self._in_mode("fmi2SetReal", _SET_MODES):
            return
        changed = False
        try:
            for vr, value in zip(vrs, values):
                spec = self._check_settable(vr, "Real")
                if spec is None:
                    continue
                if not _finite(value):
                    self.log_error(f"rejected {spec.name} = {value!r} (not finite); "
                                   f"keeping {getattr(self, spec.name)!r}")
                    continue
                if (spec.lo is not None and value < spec.lo) or (spec.hi is not None and value > spec.hi):
                    self.log_error(f"rejected {spec.name} = {value!r} [{spec.unit}] (absurd: outside "
                                   f"[{spec.lo}, {spec.hi}]); keeping {getattr(self, spec.name)!r}")
                    continue
                setattr(self, spec.name, float(value))
                changed = True
            if changed:
                self.inputs_changed()
        except Exception as e:
            self._log_exception("fmi2SetReal failed", e)

    def inputs_changed(self) -> None:
        """Hook called after fmi2SetReal applied at least one value.

        FMUs with direct feedthrough (outputs declared with ``depends_on``)
        recompute those outputs here. Default: nothing.
        """

    def _set_plain(self, kind: str, conv: Any, vrs: Sequence[int], values: Sequence[Any]) -> None:
        if not self._in_mode(f"fmi2Set{kind}", _SET_MODES):
            return
        try:
            for vr, value in zip(vrs, values):
                spec = self._check_settable(vr, kind)
                if spec is None:
                    continue
                if kind == "Integer" and ((spec.lo is not None and value < spec.lo)
                                          or (spec.hi is not None and value > spec.hi)):
                    self.log_error(f"rejected {spec.name} = {value!r} (outside [{spec.lo}, {spec.hi}])")
                    continue
                if kind == "String" and len(str(value).encode("utf-8", "surrogatepass")) >= STRING_MAX:
                    self.log_error(f"rejected {spec.name}: the String is longer than {STRING_MAX - 1} bytes; "
                                   "keeping the old value")
                    continue
                setattr(self, spec.name, conv(value))
        except Exception as e:
            self._log_exception(f"fmi2Set{kind} failed", e)

    def set_integer(self, vrs: Sequence[int], values: Sequence[int]) -> None:
        self._set_plain("Integer", int, vrs, values)

    def set_boolean(self, vrs: Sequence[int], values: Sequence[bool]) -> None:
        self._set_plain("Boolean", bool, vrs, values)

    def set_string(self, vrs: Sequence[int], values: Sequence[str]) -> None:
        self._set_plain("String", str, vrs, values)

    # getters: pythonfmu's raise on a bad reference (-> fmi2Fatal); log instead
    def _get_plain(self, kind: str, conv: Any, default: Any, vrs: Sequence[int]) -> list:
        if not self._in_mode(f"fmi2Get{kind}", _GET_MODES):
            return [default] * len(vrs)
        out = []
        for vr in vrs:
            spec = self._specs.get(vr)
            try:
                if spec is None or spec.type != kind:
                    raise TypeError(f"valueReference {vr} is not a {kind} variable")
                out.append(conv(getattr(self, spec.name)))
            except Exception as e:
                self.log_error(f"fmi2Get{kind} failed: {e}")
                out.append(default)
        return out

    def get_real(self, vrs: Sequence[int]) -> list[float]:
        return self._get_plain("Real", float, math.nan, vrs)

    def get_integer(self, vrs: Sequence[int]) -> list[int]:
        return self._get_plain("Integer", int, 0, vrs)

    def get_boolean(self, vrs: Sequence[int]) -> list[bool]:
        return self._get_plain("Boolean", bool, False, vrs)

    def get_string(self, vrs: Sequence[int]) -> list[str]:
        return self._get_plain("String", str, "", vrs)

    # ------------------------------------------------------------------ state
    def core_state(self) -> dict[str, Any]:
        """Internal state not held in registered variables, as JSON-able data.

        Override in subclasses with hidden state (integrator memory, RNG,
        filters...): plain floats, ints, strings, lists and dicts (the cores keep their
        random streams as :class:`prng.Stream` state).
        """
        return {}

    def restore_core_state(self, state: dict[str, Any]) -> None:
        """Inverse of `core_state`."""

    def _get_fmu_state(self) -> dict[str, Any]:
        try:
            state = {
                "variables": {s.name: getattr(self, s.name) for s in self._specs.values()},
                "time": self.time,
                "start_time": self.start_time,
                "initialized": self._initialized,
                "mode": self._mode,
                "core": self.core_state(),
            }
            # round trip: proves the state serialisable now (not at serialize time,
            # where pythonfmu cannot log) and detaches it from live objects
            return json.loads(json.dumps(state, allow_nan=True))
        except Exception as e:
            self._log_exception("fmi2GetFMUstate failed (state not JSON-able?)", e)
            return {}

    def _set_fmu_state(self, state: dict[str, Any]) -> None:
        try:
            if not state:
                raise ValueError("empty FMU state (its fmi2GetFMUstate had failed)")
            state = copy.deepcopy(state)  # the same state may be restored again later
            was_initialized = self._initialized
            for name, value in state["variables"].items():
                if name not in self._by_name:
                    raise KeyError(f"FMU state has unknown variable {name!r}")
                setattr(self, name, value)
            self.time = float(state["time"])
            self.start_time = float(state["start_time"])
            self._initialized = bool(state["initialized"])
            mode = state.get("mode", _STEP if self._initialized else _INSTANTIATED)  # states before modes
            if mode not in _MODE_NAMES:
                raise ValueError(f"FMU state has an invalid mode {mode!r}")
            self._state_set_in_init = self._mode == _INIT and mode == _STEP
            self._mode = mode
            if self._initialized and not was_initialized:
                # a state of an initialised instance set into one that never left
                # initialization mode: build the core from the restored parameters first
                self.initialize()
            self.restore_core_state(state["core"])
        except Exception as e:
            self._log_exception("fmi2SetFMUstate failed", e)

    # ------------------------------------------------------------------ resources
    def resource_path(self, name: str) -> Path:
        """Path of a file in the FMU's resources folder (see `resource_path`)."""
        return resource_path(self.resources, name)

    # ------------------------------------------------------------------ modelDescription
    def to_xml(self, model_options: dict[str, str] = dict()) -> Element:
        options = {"canGetAndSetFMUstate": True, "canSerializeFMUstate": True, **model_options}
        saved, self._mode = self._mode, _INIT  # pythonfmu reads the start values through the getters
        try:
            root = super().to_xml(options)
        finally:
            self._mode = saved
        # units, ranges on Real variables
        index_of = {}
        for i, sv in enumerate(root.find("ModelVariables")):
            vr = int(sv.get("valueReference"))
            spec = self._specs.get(vr)
            if spec is None:
                continue
            index_of[spec.name] = i + 1
            typed = sv[0]
            if spec.unit is not None:
                typed.set("unit", spec.unit)
            if spec.lo is not None:
                typed.set("min", _xml_real(spec.lo) if spec.type == "Real" else str(int(spec.lo)))
            if spec.hi is not None:
                typed.set("max", _xml_real(spec.hi) if spec.type == "Real" else str(int(spec.hi)))
        # UnitDefinitions directly after CoSimulation (schema order)
        units = sorted({s.unit for s in self._specs.values() if s.unit is not None})
        if units:
            ud = Element("UnitDefinitions")
            for u in units:
                unit_el = SubElement(ud, "Unit", {"name": u})
                base = UNIT_DEFINITIONS.get(u)
                if base:
                    SubElement(unit_el, "BaseUnit", {k: (repr(float(v)) if k == "factor" else str(int(v)))
                                                     for k, v in base.items()})
            pos = list(root).index(root.find("CoSimulation")) + 1
            root.insert(pos, ud)
        # ModelStructure: Outputs and InitialUnknowns with declared dependencies
        structure = root.find("ModelStructure")
        for child in list(structure):
            structure.remove(child)
        outputs = [s for s in self._specs.values() if s.causality == "output"]
        if outputs:
            out_el = SubElement(structure, "Outputs")
            init_el = Element("InitialUnknowns")
            for s in outputs:
                deps = []
                for d in s.depends_on or []:
                    dspec = self._by_name.get(d)
                    if dspec is None or dspec.causality != "input":
                        raise DeclarationError(
                            f"{type(self).__name__}: output {s.name!r} depends on {d!r}, which is not an input")
                    deps.append(str(index_of[d]))
                attrib = {"index": str(index_of[s.name]), "dependencies": " ".join(deps)}
                SubElement(out_el, "Unknown", attrib)
                if s.initial in ("calculated", "approx"):
                    SubElement(init_el, "Unknown", dict(attrib))
            if len(init_el):
                structure.append(init_el)
        return root


# ---------------------------------------------------------------------- resources
#: most samples one doStep of a sampled controller runs (a longer step is refused: it would
#: block the host for minutes; 1e5 samples of the slowest controller take about a second)
MAX_SAMPLES_PER_STEP = 100000


def samples_in_step(h: float, Ts: float, eps_t: float = 1e-9) -> int:
    """How many samples of period ``Ts`` a sampled controller runs in a communication step ``h``.

    1 when ``h <= Ts + eps_t`` (a sample when one is due, as a controller stepped at a
    faster base rate does); ``n`` when ``h`` is ``n Ts`` within 1e-9 relative (``n``
    samples on the inputs held at the start of the step, as a fixed-step controller
    exported from Simulink does). Any other step raises :class:`ModelError` naming both
    numbers (the native twins: ``qf_ctl_samples`` in native/common/ctlshell.h).
    """
    if h <= Ts + eps_t:
        return 1
    n = round(h / Ts) if math.isfinite(h / Ts) else None  # h = 1e308: h / Ts = inf
    if n is not None and abs(h - n * Ts) <= 1e-9 * h:
        if n > MAX_SAMPLES_PER_STEP:
            raise ModelError(f"communication step {h} s would run {n} samples of Ts = {Ts} s, more than "
                             f"{MAX_SAMPLES_PER_STEP} in one step")
        return int(n)
    raise ModelError(f"communication step {h} s is not a whole multiple of the sample period Ts = {Ts} s "
                     f"(h / Ts = {h / Ts})")


def resource_path(resources: Optional[str], name: str) -> Path:
    """Path of ``name`` (relative, '/'-separated) inside an FMU's resources folder.

    Parameters
    ----------
    resources
        The FMU's ``self.resources`` (a directory path given by pythonfmu).

    Raises
    ------
    FileNotFoundError
        Naming the file and the folder searched.
    """
    if resources is None:
        raise FileNotFoundError(f"resource {name!r}: the FMU instance has no resources folder")
    base = Path(resources)
    p = base.joinpath(*name.split("/"))
    if not p.is_file():
        raise FileNotFoundError(f"resource {name!r} not found in {base}")
    return p


def read_resource_bytes(resources: Optional[str], name: str) -> bytes:
    """Bytes of a resource file (see `resource_path`)."""
    return resource_path(resources, name).read_bytes()


def read_resource_text(resources: Optional[str], name: str) -> str:
    """UTF-8 text of a resource file (see `resource_path`)."""
    return resource_path(resources, name).read_text(encoding="utf-8")


def read_resource_json(resources: Optional[str], name: str) -> Any:
    """Parsed JSON of a resource file (see `resource_path`)."""
    return json.loads(read_resource_text(resources, name))
