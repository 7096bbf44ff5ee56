"""Disturbance.fmu: rectangular voltage pulses on the motor inputs from a schedule parameter (thin shell)."""
from fmu_support.shell import ModelError, ShellSlave as Fmi2Slave
from signals.schedule import PulseSchedule, ScheduleError


class Disturbance(Fmi2Slave):
    description = ("Additive input-disturbance pulses for the testbed: parameter 'pulses' holds rows "
                   "'t_start duration dVf dVr dVl dVb' [s, s, V...] separated by ';' (overlaps add).")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in ("dVf", "dVr", "dVl", "dVb"):
            self.add_output(name, "V", f"disturbance voltage added to {name[1:]}", 0.0)
        self.add_parameter("pulses", None, "rows 't_start duration dVf dVr dVl dVb' separated by ';' "
                           "('' for none)", "", type="String")
        self.sched = None

    def initialize(self):
        try:
            self.sched = PulseSchedule.parse(self.pulses)
        except ScheduleError as e:
            raise ModelError(f"parameter pulses: {e}") from None
        self.dVf, self.dVr, self.dVl, self.dVb = self.sched.value(self.start_time)

    def step(self, t, h):
        if self.sched is None:
            raise ModelError("not initialised (parameter pulses was invalid)")
        self.dVf, self.dVr, self.dVl, self.dVb = self.sched.value(t + h)
