"""Fixture FMU: a step source y(t) = v0 for t < t_step, v1 afterwards (no inputs)."""
from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real, Boolean, String


class CosimFxSource(Fmi2Slave):
    """Step source; the output at a communication point t is s(t)."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.v0 = 0.0
        self.v1 = 1.0
        self.t_step = 0.0
        self.enabled = True
        self.label = "src"
        self.y = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("v0", **par))
        self.register_variable(Real("v1", **par))
        self.register_variable(Real("t_step", **par))
        self.register_variable(Boolean("enabled", **par))
        self.register_variable(String("label", **par))
        self.register_variable(Real("y", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def _value(self, t):
        if not self.enabled:
            return 0.0
        return self.v1 if t >= self.t_step - 1e-12 else self.v0

    def exit_initialization_mode(self):
        self.y = self._value(self._t0)

    def setup_experiment(self, start_time, stop_time, tolerance):
        self._t0 = start_time

    def do_step(self, current_time, step_size):
        self.y = self._value(current_time + step_size)
        return True

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root
