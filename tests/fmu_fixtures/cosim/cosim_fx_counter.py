"""Fixture FMU: Integer/Boolean signals. Each doStep: unless ``hold``,
``count += inc``; ``odd`` = count is odd (no feedthrough)."""
from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Integer


class CosimFxCounter(Fmi2Slave):
    """Integer counter with a Boolean hold input."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.inc = 1
        self.hold = False
        self.count = 0
        self.odd = False
        self.register_variable(Integer("inc", causality=Fmi2Causality.input))
        self.register_variable(Boolean("hold", causality=Fmi2Causality.input))
        self.register_variable(Integer("count", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Boolean("odd", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def do_step(self, current_time, step_size):
        if not self.hold:
            self.count += self.inc
        self.odd = self.count % 2 == 1
        return True

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root
