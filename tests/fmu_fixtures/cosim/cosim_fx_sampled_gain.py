"""Fixture FMU: sampled P controller u = k (r - y), y sampled in doStep, u held (no feedthrough)."""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class CosimFxSampledGain(Fmi2Slave):
    """At the end of doStep(t, h): u = k (r - y(t sampled))."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.r = 0.0
        self.u0 = 0.0
        self.y = 0.0
        self.u = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("k", **par))
        self.register_variable(Real("r", **par))
        self.register_variable(Real("u0", **par))
        self.register_variable(Real("y", causality=Fmi2Causality.input))
        self.register_variable(Real("u", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def exit_initialization_mode(self):
        self.u = self.u0

    def do_step(self, current_time, step_size):
        self.u = self.k * (self.r - self.y)
        return True

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root
