"""A user's controller FMU that asks to end the simulation at t = 2 s
(pythonfmu: do_step returns False without an error message, so fmi2Discard
with fmi2Terminated = true): in the main job a result, not a failure."""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class UserEnds(Fmi2Slave):
    description = "testbed controller interface that asks to end the simulation at t = 2 s"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for n in ("pitch", "roll", "yaw", "pitch_ref", "roll_ref", "yaw_ref"):
            setattr(self, n, 0.0)
            self.register_variable(Real(n, causality=Fmi2Causality.input))
        for n in ("Vf", "Vr", "Vl", "Vb"):
            setattr(self, n, 0.0)
            self.register_variable(Real(n, causality=Fmi2Causality.output))

    def do_step(self, t, h):
        self.Vb = 5.0
        return t < 2.0 - 1e-9
