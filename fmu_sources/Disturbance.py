"""Disturbance.fmu: rectangular voltage pulses on the motor inputs from a schedule parameter (thin shell)."""
from fmu_support.shell import ModelError, ShellSlave as Fmi2Slave
from signals.numeric import PULSES_ROWS_MAX, pulses_from_numbers, row_name
from signals.schedule import PulseSchedule, ScheduleError, SumSignal, WhiteNoise

_VOLTS = ("dVf", "dVr", "dVl", "dVb")


class Disturbance(Fmi2Slave):
    description = ("Additive input disturbances for the testbed: rows 't_start duration dVf dVr dVl dVb' "
                   "[s, s, V...] (overlaps add), either in the String parameter 'pulses' (rows separated by ';') "
                   f"or, for hosts that set only numbers, as up to {PULSES_ROWS_MAX} numeric rows "
                   "pulses_t_start_<i>, pulses_duration_<i>, pulses_dV*_<i> with pulses_rows > 0 (then 'pulses' "
                   "is ignored); optional seeded white noise (noise_std, noise_seed, noise_period) is added.")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in _VOLTS:
            self.add_output(name, "V", f"disturbance voltage added to {name[1:]}", 0.0)
        self.add_parameter("pulses", None, "rows 't_start duration dVf dVr dVl dVb' separated by ';' "
                           "('' for none); ignored when pulses_rows > 0", "", type="String")
        self.add_parameter("noise_std", "V", "std of seeded white noise added to every channel, held over "
                           "noise_period (0: off)", 0.0, lo=0.0)
        self.add_parameter("noise_seed", None, "seed of the white noise (sample k: 4 normals of the "
                           "portable counter-based stream prng.Stream(seed, 1, k))", 0, type="Integer")
        self.add_parameter("noise_period", "s", "hold time of each noise sample", 0.1, lo=1e-6)
        self.add_parameter("pulses_rows", None, "numeric pulses for hosts without String parameters: "
                           f"0 (default): use the String pulses; n = 1..{PULSES_ROWS_MAX}: use rows 1..n of "
                           "pulses_t_start_<i>, pulses_duration_<i>, pulses_dVf_<i> .. pulses_dVb_<i> and ignore "
                           "pulses", 0, type="Integer", lo=0, hi=PULSES_ROWS_MAX)
        for i in range(1, PULSES_ROWS_MAX + 1):
            used = f"(used when pulses_rows >= {i})"
            self.add_parameter(row_name("pulses", "t_start", i), "s", f"numeric pulse {i}: start time {used}", 0.0)
            self.add_parameter(row_name("pulses", "duration", i), "s",
                               f"numeric pulse {i}: duration, > 0 {used}", 0.0)
            for v in _VOLTS:
                self.add_parameter(row_name("pulses", v, i), "V", f"numeric pulse {i}: voltage added to {v[1:]} "
                                   f"{used}", 0.0)
        self.sched = None

    def initialize(self):
        try:
            if self.pulses_rows != 0:  # the numeric form wins; the String is not even parsed
                try:
                    pulses = pulses_from_numbers(lambda name: getattr(self, name), self.pulses_rows)
                except ScheduleError as e:
                    raise ModelError(str(e)) from None
            else:
                pulses = PulseSchedule.parse(self.pulses)
        except ScheduleError as e:
            raise ModelError(f"parameter pulses: {e}") from None
        try:
            noise = WhiteNoise((self.noise_std,) * 4, self.noise_seed, self.noise_period)
        except ScheduleError as e:
            raise ModelError(f"noise parameters: {e}") from None
        self.sched = SumSignal((pulses, noise)) if noise.active else pulses
        self.dVf, self.dVr, self.dVl, self.dVb = self.sched.value(self.start_time)

    def step(self, t, h):
        if self.sched is None:
            raise ModelError("not initialised (parameter pulses was invalid)")
        self.dVf, self.dVr, self.dVl, self.dVb = self.sched.value(t + h)
