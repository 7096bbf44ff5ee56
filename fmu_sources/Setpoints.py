"""Setpoints.fmu: piecewise-constant attitude setpoints from a schedule parameter (thin shell)."""
from fmu_support.shell import ModelError, ShellSlave as Fmi2Slave
from signals.numeric import SCHEDULE_ROWS_MAX, row_name, setpoints_from_numbers
from signals.schedule import ScheduleError, SetpointSchedule, SineWave, SumSignal

DEFAULT_SCHEDULE = "0 22 20 0"


class Setpoints(Fmi2Slave):
    description = ("Piecewise-constant setpoints for the testbed: rows 't pitch_ref roll_ref yaw_ref' [s, deg], "
                   "either in the String parameter 'schedule' (rows separated by ';') or, for hosts that set "
                   f"only numbers, as up to {SCHEDULE_ROWS_MAX} numeric rows schedule_t_<i>, schedule_pitch_<i>, "
                   "schedule_roll_<i>, schedule_yaw_<i> with schedule_rows > 0 (then 'schedule' is ignored); "
                   "optional sines (<axis>_amplitude, <axis>_period, <axis>_phase) are added to it.")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name, z in (("pitch_ref", 22.0), ("roll_ref", 20.0), ("yaw_ref", 0.0)):
            self.add_output(name, "deg", f"setpoint of {name[:-4]} (encoder degrees)", z)
        self.add_parameter("schedule", None, "rows 't pitch_ref roll_ref yaw_ref' separated by ';' "
                           "(from t on, hold these values); ignored when schedule_rows > 0", DEFAULT_SCHEDULE,
                           type="String")
        for axis in ("pitch", "roll", "yaw"):
            self.add_parameter(axis + "_amplitude", "deg", f"amplitude of a sine added to {axis}_ref (0: off)", 0.0)
            self.add_parameter(axis + "_period", "s", f"period of the sine on {axis}_ref (0: off)", 0.0, lo=0.0)
            self.add_parameter(axis + "_phase", "rad", f"phase of the sine on {axis}_ref at t = 0", 0.0)
        self.add_parameter("schedule_rows", None, "numeric schedule for hosts without String parameters: "
                           f"0 (default): use the String schedule; n = 1..{SCHEDULE_ROWS_MAX}: use rows 1..n of "
                           "schedule_t_<i>, schedule_pitch_<i>, schedule_roll_<i>, schedule_yaw_<i> and ignore "
                           "schedule (times strictly increasing)", 0, type="Integer", lo=0, hi=SCHEDULE_ROWS_MAX)
        for i in range(1, SCHEDULE_ROWS_MAX + 1):
            self.add_parameter(row_name("schedule", "t", i), "s",
                               f"numeric schedule row {i}: from this time on (used when schedule_rows >= {i})", 0.0)
            for axis in ("pitch", "roll", "yaw"):
                self.add_parameter(row_name("schedule", axis, i), "deg",
                                   f"numeric schedule row {i}: {axis}_ref (used when schedule_rows >= {i})", 0.0)
        self.sched = None

    def initialize(self):
        try:
            if self.schedule_rows != 0:  # the numeric form wins; the String is not even parsed
                try:
                    sched = setpoints_from_numbers(lambda name: getattr(self, name), self.schedule_rows)
                except ScheduleError as e:
                    raise ModelError(str(e)) from None
            else:
                sched = SetpointSchedule.parse(self.schedule)
            sine = SineWave((self.pitch_amplitude, self.roll_amplitude, self.yaw_amplitude),
                            (self.pitch_period, self.roll_period, self.yaw_period),
                            (self.pitch_phase, self.roll_phase, self.yaw_phase))
        except ScheduleError as e:
            raise ModelError(f"parameter schedule: {e}") from None
        active = any(a != 0.0 and p > 0.0 for a, p in zip(sine.amplitude, sine.period))
        self.sched = SumSignal((sched, sine)) if active else sched
        self.pitch_ref, self.roll_ref, self.yaw_ref = self.sched.value(self.start_time)

    def step(self, t, h):
        if self.sched is None:
            raise ModelError("not initialised (parameter schedule was invalid)")
        self.pitch_ref, self.roll_ref, self.yaw_ref = self.sched.value(t + h)
