"""Disturbance.fmu: rectangular voltage pulses on the motor inputs from a schedule parameter (thin shell)."""
from fmu_support.shell import ModelError, ShellSlave as Fmi2Slave
from signals.schedule import PulseSchedule, ScheduleError, SumSignal, WhiteNoise


class Disturbance(Fmi2Slave):
    description = ("Additive input disturbances for the testbed: parameter 'pulses' holds rows "
                   "'t_start duration dVf dVr dVl dVb' [s, s, V...] separated by ';' (overlaps add); "
                   "optional seeded white noise (noise_std, noise_seed, noise_period) is added.")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in ("dVf", "dVr", "dVl", "dVb"):
            self.add_output(name, "V", f"disturbance voltage added to {name[1:]}", 0.0)
        self.add_parameter("pulses", None, "rows 't_start duration dVf dVr dVl dVb' separated by ';' "
                           "('' for none)", "", type="String")
        self.add_parameter("noise_std", "V", "std of seeded white noise added to every channel, held over "
                           "noise_period (0: off)", 0.0, lo=0.0)
        self.add_parameter("noise_seed", None, "seed of the white noise (sample k: 4 normals of the "
                           "portable counter-based stream prng.Stream(seed, 1, k))", 0, type="Integer")
        self.add_parameter("noise_period", "s", "hold time of each noise sample", 0.1, lo=1e-6)
        self.sched = None

    def initialize(self):
        try:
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
