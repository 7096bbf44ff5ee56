"""A third-party testbed controller: plain pythonfmu, none of this project's code.

Per-axis PID on the angle errors (encoder degrees), mixed onto the four
motors with the Y geometry (front against the two side rotors for pitch,
right against left for roll, the back rotor for yaw). It stands for "your
own controller FMU" in the README recipe and its test.
"""
from pythonfmu import Fmi2Causality, Fmi2Slave, Fmi2Variability, Real


class UserPID(Fmi2Slave):
    description = "third-party PID for the Wu et al. testbed (recipe example)"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for n in ("pitch", "roll", "yaw", "pitch_ref", "roll_ref", "yaw_ref"):
            setattr(self, n, {"pitch_ref": 22.0, "roll_ref": 20.0}.get(n, 0.0))
            self.register_variable(Real(n, causality=Fmi2Causality.input))
        for n in ("Vf", "Vr", "Vl", "Vb"):
            setattr(self, n, 0.0)
            self.register_variable(Real(n, causality=Fmi2Causality.output))
        self.kp, self.ki, self.kd = 0.6, 0.25, 0.5  # V/deg, V/(deg s), V s/deg
        for n in ("kp", "ki", "kd"):
            self.register_variable(Real(n, causality=Fmi2Causality.parameter,
                                        variability=Fmi2Variability.tunable))
        self.z = [0.0, 0.0, 0.0]
        self.prev = None

    def do_step(self, t, h):
        y = (self.pitch, self.roll, self.yaw)
        e = (self.pitch_ref - y[0], self.roll_ref - y[1], self.yaw_ref - y[2])
        d = (0.0, 0.0, 0.0) if self.prev is None else tuple((b - a) / h for a, b in zip(self.prev, y))
        self.prev = y
        self.z = [z + h * ei for z, ei in zip(self.z, e)]
        u = [self.kp * e[i] + self.ki * self.z[i] - self.kd * d[i] for i in range(3)]
        # pitch up: more thrust behind (sides), less in front; roll right: right up, left down
        self.Vf = max(-24.0, min(24.0, -u[0] / 1.5))
        self.Vr = max(-24.0, min(24.0, u[0] / 3.0 + u[1] / 2.0))
        self.Vl = max(-24.0, min(24.0, u[0] / 3.0 - u[1] / 2.0))
        self.Vb = max(-24.0, min(24.0, u[2] + 5.0))
        return True

    def _get_fmu_state(self):
        return {"z": list(self.z), "prev": self.prev, **super()._get_fmu_state()}
