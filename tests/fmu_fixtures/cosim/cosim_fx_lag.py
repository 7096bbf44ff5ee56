"""Fixture FMU: first-order lag T y' = u - y, exact for an input held over the step (no feedthrough)."""
import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class CosimFxLag(Fmi2Slave):
    """y(t+h) = u + (y(t) - u) exp(-h/T) with u held on [t, t+h]."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.T = 1.0
        self.y0 = 0.0
        self.u = 0.0
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("T", **par))
        self.register_variable(Real("y0", **par))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def exit_initialization_mode(self):
        self.y = self.y0

    def do_step(self, current_time, step_size):
        a = math.exp(-step_size / self.T)
        self.y = self.u + (self.y - self.u) * a
        return True

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root
