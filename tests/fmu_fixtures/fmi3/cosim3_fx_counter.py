"""Fixture FMU (FMI 3.0, pythonfmu3): a step counter with outputs of the
types pythonfmu3 has, and a String echo.

Outputs after the step from t: y = t + h + u (Float64), count (Int32), total
= count * 1000 (Int64), big = 2**40 + count (UInt64), even (Boolean), label
= "n=<count>" (String), mode (Enumeration Off=1/On=2: On when count is odd),
echo = text_in (String).  From the step that reaches end_time it asks to
terminate (terminateSimulation, the step done).
"""
from enum import Enum

from pythonfmu3 import (Boolean, Enumeration, Float64, Fmi3Causality, Fmi3Slave, Fmi3Variability, Int32, Int64,
                        String, UInt64)
from pythonfmu3.enums import Fmi3Status
from pythonfmu3.fmi3slave import Fmi3StepResult
from pythonfmu3.variable_types import EnumerationType


class Mode(Enum):
    Off = 1
    On = 2


class CosimFx3Counter(Fmi3Slave):
    """Counter of steps; every output type of pythonfmu3."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.time = 0.0
        self.end_time = 1e300
        self.u = 0.0
        self.text_in = ""
        self.y = 0.0
        self.count = 0
        self.total = 0
        self.big = 2**40
        self.even = True
        self.label = "n=0"
        self.mode = 1
        self.echo = ""
        self.register_variable(Float64("time", causality=Fmi3Causality.independent,
                                       variability=Fmi3Variability.continuous))
        self.register_variable(Float64("end_time", causality=Fmi3Causality.parameter,
                                       variability=Fmi3Variability.fixed, start=1e300))
        self.register_variable(Float64("u", causality=Fmi3Causality.input, start=0.0))
        self.register_variable(String("text_in", causality=Fmi3Causality.input, start=""))
        self.register_variable(Float64("y", causality=Fmi3Causality.output))
        self.register_variable(Int32("count", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete))
        self.register_variable(Int64("total", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete))
        self.register_variable(UInt64("big", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete))
        self.register_variable(Boolean("even", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete))
        self.register_variable(String("label", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete))
        mode = Enumeration("mode", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete)
        mode.dimensions = []  # pythonfmu3 0.3.4: get_int64 reads .dimensions, which Enumeration lacks
        self.register_variable(mode, var_type=EnumerationType("Mode", values=Mode))
        self.register_variable(String("echo", causality=Fmi3Causality.output, variability=Fmi3Variability.discrete))

    def do_step(self, current_time, step_size):
        self.count += 1
        self.time = current_time + step_size
        self.y = self.time + self.u
        self.total = self.count * 1000
        self.big = 2**40 + self.count
        self.even = self.count % 2 == 0
        self.label = f"n={self.count}"
        self.mode = Mode.On.value if self.count % 2 else Mode.Off.value
        self.echo = self.text_in
        end = self.time >= self.end_time - 1e-9
        return Fmi3StepResult(status=Fmi3Status.ok, terminateSimulation=end)
