"""Fixture FMU: one mass of a linear two-mass oscillator, exact for a held input.

    m x'' = -k x - kc (x - x_other),   x_other held over the step

Closed form over a step h: w^2 = (k + kc)/m, xe = kc x_other/(k + kc),
x(t+h) = xe + (x - xe) cos(w h) + v/w sin(w h),  v(t+h) = -(x - xe) w sin(w h) + v cos(w h).
Outputs x, v depend on no input.  Full state by get/set FMU state.

Step rejection on purpose: a step from t in [discard_from, discard_to) longer
than max_step returns fmi2Discard (with corrupt = true it first spoils its
own state, so only a restored state gives the right answer).
"""
import math

from pythonfmu import Boolean, Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class CosimFxMass(Fmi2Slave):
    """One mass on a wall spring k and a coupling spring kc to x_other."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m, self.k, self.kc = 1.0, 1.0, 1.0
        self.x0, self.v0 = 0.0, 0.0
        self.discard_from, self.discard_to, self.max_step = 0.0, 0.0, 1e300
        self.corrupt = False
        self.x_other = 0.0
        self.x, self.v = 0.0, 0.0
        self.n_discards = 0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        for name in ("m", "k", "kc", "x0", "v0", "discard_from", "discard_to", "max_step"):
            self.register_variable(Real(name, **par))
        self.register_variable(Boolean("corrupt", **par))
        self.register_variable(Real("x_other", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Real("v", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def exit_initialization_mode(self):
        self.x, self.v = self.x0, self.v0

    def do_step(self, current_time, step_size):
        if self.discard_from - 1e-12 <= current_time < self.discard_to - 1e-12 and step_size > self.max_step * (1 + 1e-12):
            self.n_discards += 1
            if self.corrupt:
                self.x, self.v = 1e3, -1e3
            return False
        kk = self.k + self.kc
        w = math.sqrt(kk / self.m)
        xe = self.kc * self.x_other / kk
        c, s = math.cos(w * step_size), math.sin(w * step_size)
        dx = self.x - xe
        self.x, self.v = xe + dx * c + self.v / w * s, -dx * w * s + self.v * c
        return True

    def _get_fmu_state(self):
        return {"x": self.x, "v": self.v, "x_other": self.x_other}

    def _set_fmu_state(self, state):
        self.x, self.v, self.x_other = state["x"], state["v"], state["x_other"]

    def to_xml(self, model_options=dict()):
        root = super().to_xml({**model_options, "canGetAndSetFMUstate": True})
        for unknown in root.iter("Unknown"):
            unknown.set("dependencies", "")
        return root
