"""Fixture FMU: y(t) = t, failing in doStep once t >= fail_time.

mode 0: raise an exception (fmi2Fatal), 1: return False (fmi2Discard) after an
error message, 2: output NaN, 3: hang (sleep in 5 ms slices, forever: for the
master's call timeout), 4: ask to end the simulation: return False without an
error message (pythonfmu then answers fmi2Terminated = true, as after every
discard).
"""
import time

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Integer, Real
from pythonfmu.enums import Fmi2Status


class CosimFxFail(Fmi2Slave):
    """Clock output that fails on purpose."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.fail_time = 1.0
        self.mode = 0
        self.u = 0.0
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("fail_time", **par))
        self.register_variable(Integer("mode", **par))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        if current_time >= self.fail_time - 1e-12:
            if self.mode == 4:
                self.log(f"CosimFxFail: done at t={current_time}")
                return False
            self.log(f"CosimFxFail: planned failure at t={current_time}", Fmi2Status.error)
            if self.mode == 0:
                raise RuntimeError(f"planned failure at t={current_time}")
            if self.mode == 1:
                return False
            if self.mode == 3:
                while True:
                    time.sleep(0.005)
            self.y = float("nan")
            return True
        self.y = current_time + step_size
        return True

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root
