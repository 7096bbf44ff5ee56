"""Probe FMU for fmu_support tests: an integrator with seeded coloured noise.

    y' = gain * u                     (explicit Euler per communication step)
    w  = exp(-h/tau) w + sigma sqrt(1 - exp(-2h/tau)) N(0, 1)   (hidden, seeded)
    noise = w

``w`` and the random generator are hidden state, saved by core_state(): a
restored FMU state must replay the same noise. ``fail`` makes step() raise
ModelError, a step longer than ``h_max`` is rejected (plain discard), and
``u`` is limited to [-100, 100] V.
"""
import math

import numpy as np

from fmu_support.shell import ModelError
from fmu_support.shell import ShellSlave as Fmi2Slave


class ProbeIntegrator(Fmi2Slave):
    description = "fmu_support probe: integrator y' = gain*u with seeded coloured noise"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_input("u", "V", "integrated input voltage", 0.0, lo=-100.0, hi=100.0)
        self.add_output("y", "V.s", "integral of gain*u", 0.0)
        self.add_output("noise", "V", "seeded first-order filtered noise", 0.0)
        self.add_parameter("gain", "1", "integrator gain", 1.0, variability="tunable")
        self.add_parameter("sigma", "V", "stationary noise std", 0.3, lo=0.0)
        self.add_parameter("tau", "s", "noise filter time constant", 0.5, lo=1e-6)
        self.add_parameter("seed", None, "noise seed", 7, type="Integer")
        self.add_parameter("fail", None, "raise ModelError at the next step", False,
                           type="Boolean", variability="tunable")
        self.add_parameter("h_max", "s", "longer steps are rejected (fmi2Discard, no error)", 1.0,
                           variability="tunable", lo=0.0)
        self.rng = None
        self.w = 0.0

    def initialize(self):
        self.rng = np.random.default_rng(self.seed)

    def step(self, t, h):
        if self.fail:
            raise ModelError(f"probe failure requested (y={self.y!r}, 100% on purpose)")
        if h > self.h_max:
            return False
        self.y += h * self.gain * self.u
        a = math.exp(-h / self.tau)
        self.w = a * self.w + self.sigma * math.sqrt(1.0 - a * a) * float(self.rng.standard_normal())
        self.noise = self.w

    def core_state(self):
        return {"w": self.w, "rng": None if self.rng is None else self.rng.bit_generator.state}  # PCG64: plain ints

    def restore_core_state(self, state):
        self.w = state["w"]
        if state["rng"] is None:
            self.rng = None
        else:
            if self.rng is None:
                self.rng = np.random.default_rng()
            self.rng.bit_generator.state = state["rng"]
