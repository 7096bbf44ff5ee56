"""Minimal plain pythonfmu FMU that imports numpy: enough for pythonfmu 0.7's
heap corruption at the exit of a C host (see run_exit_stress.py)."""
import numpy  # noqa: F401  (without this import the exit is clean)
from pythonfmu import Fmi2Causality, Fmi2Slave, Real


class HeapMinNumpy(Fmi2Slave):
    """y = t."""

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.y = 0.0
        self.register_variable(Real("y", causality=Fmi2Causality.output))

    def do_step(self, current_time, step_size):
        self.y = current_time + step_size
        return True
