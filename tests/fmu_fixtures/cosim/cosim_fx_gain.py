"""Fixture FMU: static gain y = k u with direct feedthrough (declared in ModelStructure)."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimFxGain(Fmi2Slave):
    """y = k * u, evaluated whenever y is read."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.k = 1.0
        self.u = 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("k", **par))
        self.register_variable(Real("u", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: self.k * self.u))

    def do_step(self, current_time, step_size):
        return True

    def to_xml(self, model_options=dict()):
        root = super().to_xml(model_options)
        names = [v.name for v in self.vars.values()]
        u_index = str(names.index("u") + 1)
        outputs = root.find("ModelStructure/Outputs")
        for unknown in outputs.iter("Unknown"):
            unknown.set("dependencies", u_index)
            unknown.set("dependenciesKind", "fixed")
        initial = root.find("ModelStructure").makeelement("InitialUnknowns", {})
        for unknown in outputs.iter("Unknown"):
            initial.append(initial.makeelement("Unknown", {"index": unknown.get("index"), "dependencies": u_index}))
        root.find("ModelStructure").append(initial)
        return root
