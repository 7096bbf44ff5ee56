"""Setpoints.fmu: piecewise-constant attitude setpoints from a schedule parameter (thin shell)."""
from fmu_support.shell import ModelError, ShellSlave as Fmi2Slave
from signals.schedule import ScheduleError, SetpointSchedule

DEFAULT_SCHEDULE = "0 22 20 0"


class Setpoints(Fmi2Slave):
    description = ("Piecewise-constant setpoints for the testbed: parameter 'schedule' holds rows "
                   "'t pitch_ref roll_ref yaw_ref' [s, deg] separated by ';'.")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, z in (("pitch_ref", 22.0), ("roll_ref", 20.0), ("yaw_ref", 0.0)):
            self.add_output(name, "deg", f"setpoint of {name[:-4]} (encoder degrees)", z)
        self.add_parameter("schedule", None, "rows 't pitch_ref roll_ref yaw_ref' separated by ';' "
                           "(from t on, hold these values)", DEFAULT_SCHEDULE, type="String")
        self.sched = None

    def initialize(self):
        try:
            self.sched = SetpointSchedule.parse(self.schedule)
        except ScheduleError as e:
            raise ModelError(f"parameter schedule: {e}") from None
        self.pitch_ref, self.roll_ref, self.yaw_ref = self.sched.value(self.start_time)

    def step(self, t, h):
        if self.sched is None:
            raise ModelError("not initialised (parameter schedule was invalid)")
        self.pitch_ref, self.roll_ref, self.yaw_ref = self.sched.value(t + h)
