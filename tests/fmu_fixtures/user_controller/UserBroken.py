"""A user's controller FMU that breaks at t = 2 s (logs an error and returns
fmi2Discard): the main job must go on.  (A discard without an error message
would read as a request to end the simulation, pythonfmu then answering
fmi2Terminated = true: a result, not a failure; see UserEnds.py.)"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Real
from pythonfmu.enums import Fmi2Status


class UserBroken(Fmi2Slave):
    description = "testbed controller interface that fails at t = 2 s"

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
        if t >= 2.0 - 1e-9:
            self.log(f"UserBroken: broken at t={t}", Fmi2Status.error)
            return False
        return True
