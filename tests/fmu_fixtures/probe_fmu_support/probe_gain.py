"""Second probe FMU for fmu_support tests: a static gain with direct feedthrough.

    y = k * u    (recomputed whenever u is set: y depends on u)

It also reads its gain offset from a resource file (``probe/offset.json``).
"""
from fmu_support.shell import ShellSlave as Fmi2Slave
from fmu_support.shell import read_resource_json


class ProbeGain(Fmi2Slave):
    description = "fmu_support probe: y = k*u + offset, direct feedthrough"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_input("u", "V", "input voltage", 0.0)
        self.add_output("y", "V", "k*u + offset", 0.0, depends_on=["u"])
        self.add_parameter("k", "1", "gain", 2.0, variability="tunable")
        self.offset = 0.0

    def initialize(self):
        self.offset = float(read_resource_json(self.resources, "probe/offset.json")["offset"])
        self.inputs_changed()

    def inputs_changed(self):
        self.y = self.k * self.u + self.offset

    def step(self, t, h):
        self.inputs_changed()
