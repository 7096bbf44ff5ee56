"""Fixture FMU: one mass of the two-mass oscillator (as cosim_fx_mass), as a
plain pythonfmu FMU: no dependencies declared (pythonfmu declares none), so
by the standard each output depends on every input, though none does.

    m x'' = -k x - kc (x - x_other),   x_other held over the step (exact step)
"""
import math

from pythonfmu import Fmi2Causality, Fmi2Initial, Fmi2Slave, Fmi2Variability, Real


class CosimFxPlainMass(Fmi2Slave):
    """One mass on a wall spring k and a coupling spring kc to x_other."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.m, self.k, self.kc = 1.0, 1.0, 1.0
        self.x0, self.v0 = 0.0, 0.0
        self.x_other = 0.0
        self.x, self.v = 0.0, 0.0
        par = dict(causality=Fmi2Causality.parameter, variability=Fmi2Variability.fixed)
        for name in ("m", "k", "kc", "x0", "v0"):
            self.register_variable(Real(name, **par))
        self.register_variable(Real("x_other", causality=Fmi2Causality.input))
        self.register_variable(Real("x", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))
        self.register_variable(Real("v", causality=Fmi2Causality.output, initial=Fmi2Initial.exact))

    def exit_initialization_mode(self):
        self.x, self.v = self.x0, self.v0

    def do_step(self, current_time, step_size):
        kk = self.k + self.kc
        w = math.sqrt(kk / self.m)
        xe = self.kc * self.x_other / kk
        c, s = math.cos(w * step_size), math.sin(w * step_size)
        dx = self.x - xe
        self.x, self.v = xe + dx * c + self.v / w * s, -dx * w * s + self.v * c
        return True
