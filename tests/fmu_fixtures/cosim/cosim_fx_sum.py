"""Fixture FMU: y = a u1 + b u2 with direct feedthrough from both inputs (for algebraic loops)."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class CosimFxSum(Fmi2Slave):
    """Weighted sum, evaluated whenever y is read."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.a, self.b = 1.0, 1.0
        self.u1, self.u2 = 0.0, 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        self.register_variable(Real("a", **par))
        self.register_variable(Real("b", **par))
        self.register_variable(Real("u1", causality=Fmi2Causality.input))
        self.register_variable(Real("u2", causality=Fmi2Causality.input))
        self.register_variable(Real("y", causality=Fmi2Causality.output,
                                    getter=lambda: self.a * self.u1 + self.b * self.u2))

    def do_step(self, current_time, step_size):
        return True

    def to_xml(self, model_options=dict()):
        root = super().to_xml({**model_options, "canGetAndSetFMUstate": True})
        names = [v.name for v in self.vars.values()]
        deps = f"{names.index('u1') + 1} {names.index('u2') + 1}"
        outputs = root.find("ModelStructure/Outputs")
        initial = root.find("ModelStructure").makeelement("InitialUnknowns", {})
        for unknown in outputs.iter("Unknown"):
            unknown.set("dependencies", deps)
            unknown.set("dependenciesKind", " ".join(["fixed"] * 2))
            initial.append(initial.makeelement("Unknown", {"index": unknown.get("index"), "dependencies": deps}))
        root.find("ModelStructure").append(initial)
        return root
