"""FMU instances through fmpy for tests, with every message kept per instance.

One process-wide logger routes FMU messages by instance (:mod:`cosim.fmilog`); the tests
register a list per instance name in :data:`LOG_SINKS`.
"""
from __future__ import annotations

from itertools import count
from pathlib import Path

#: instance name -> the (status, message) pairs that instance logged
LOG_SINKS: dict[str, list] = {}

#: FMI 3.0 numeric scalar types of the CFx3Types test FMU (tests/fmu_fixtures/fmi3)
FMI3_NUMERIC = ["Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64"]

_NAMES = count()


def fmi_callbacks(instance_name: str):
    """FMI 2.0 callbacks for one instance whose (status, message) pairs go to LOG_SINKS[instance_name]."""
    from cosim.fmilog import make_callbacks

    sink = LOG_SINKS.setdefault(instance_name, [])
    cb, _ = make_callbacks(lambda status, inst, cat, msg: sink.append((status, msg)))
    return cb


def open_fmu2(path: Path, instance: str | None = None):
    """An FMI 2.0 Co-Simulation instance in initialization mode at t = 0, logging on.

    Returns ``(fmu, {name: value reference}, log)``; ``log`` is the instance's list in
    :data:`LOG_SINKS`. Without ``instance`` the name is the model's, made unique.
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(path))
    inst = instance or f"{Path(path).stem.lower()}{next(_NAMES)}"
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=inst)
    fmu.instantiate(callbacks=fmi_callbacks(inst), loggingOn=True)
    fmu.setupExperiment(startTime=0.0)
    fmu.enterInitializationMode()
    return fmu, {v.name: v.valueReference for v in md.modelVariables}, LOG_SINKS[inst]


def texts(log: list) -> list[str]:
    """The message texts of a LOG_SINKS list."""
    return [m for _, m in log]


class FmuInstance:
    """One FMI 2.0 or 3.0 Co-Simulation instance through fmpy, left in initialization mode at
    ``start_time``; variables set and read by name; messages in :data:`LOG_SINKS` [``name``] as
    (status, text).

    ``name`` defaults to the model name made unique; ``unzipdir`` to a fresh extraction.
    """

    def __init__(self, path: Path, name: str | None = None, start_time: float = 0.0, *,
                 unzipdir: str | None = None, logging_on: bool = True):
        from fmpy import extract, read_model_description
        from fmpy.fmi2 import FMU2Slave
        from fmpy.fmi3 import FMU3Slave

        md = read_model_description(str(path))
        self.md = md
        self.fmi3 = md.fmiVersion.startswith("3")
        self.name = name or f"{md.modelName.lower()}{next(_NAMES)}"
        self.vr = {v.name: v.valueReference for v in md.modelVariables}
        self.type = {v.name: v.type for v in md.modelVariables}
        self.outputs = [v.name for v in md.modelVariables if v.causality == "output"]
        self.log = LOG_SINKS.setdefault(self.name, [])
        self.log.clear()
        cls = FMU3Slave if self.fmi3 else FMU2Slave
        self.f = cls(guid=md.instantiationToken if self.fmi3 else md.guid,
                     unzipDirectory=unzipdir or extract(str(path)),
                     modelIdentifier=md.coSimulation.modelIdentifier, instanceName=self.name)
        if self.fmi3:
            self.f.instantiate(loggingOn=logging_on,
                               logMessage=lambda env, status, cat, msg: self.log.append((status, msg.decode())))
            self.f.enterInitializationMode(startTime=start_time)
        else:
            self._cb = fmi_callbacks(self.name)  # kept alive with the instance
            self.f.instantiate(callbacks=self._cb, loggingOn=logging_on)
            self.f.setupExperiment(startTime=start_time)
            self.f.enterInitializationMode()

    def set(self, name: str, value) -> None:
        """Set one variable of any type (Real/Float64, Integer/Int32, Boolean, String)."""
        t, vr = self.type[name], [self.vr[name]]
        if t in ("Real", "Float64"):
            (self.f.setFloat64 if self.fmi3 else self.f.setReal)(vr, [float(value)])
        elif t in ("Integer", "Int32"):
            (self.f.setInt32 if self.fmi3 else self.f.setInteger)(vr, [int(value)])
        elif t == "Boolean":
            self.f.setBoolean(vr, [bool(value)])
        else:
            self.f.setString(vr, [str(value)])

    def put(self, names, values) -> None:
        """Set Real (Float64) variables."""
        vrs = [self.vr[n] for n in names]
        (self.f.setFloat64 if self.fmi3 else self.f.setReal)(vrs, [float(v) for v in values])

    def get(self, names) -> list[float]:
        """Real (Float64) variables."""
        vrs = [self.vr[n] for n in names]
        return list((self.f.getFloat64 if self.fmi3 else self.f.getReal)(vrs))

    def get_int(self, name: str) -> int:
        return (self.f.getInt32 if self.fmi3 else self.f.getInteger)([self.vr[name]])[0]

    def step(self, t: float, h: float):
        return self.f.doStep(currentCommunicationPoint=t, communicationStepSize=h)

    def errors(self) -> list[str]:
        """Messages logged with status Error or Fatal."""
        return [m for s, m in self.log if int(s) >= 3]

    def close(self) -> None:
        """Terminate (an instance in an error state may refuse) and free."""
        from fmpy.fmi1 import FMICallException

        try:
            self.f.terminate()
        except FMICallException:
            pass
        self.f.freeInstance()
