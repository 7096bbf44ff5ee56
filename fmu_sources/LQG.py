"""LQG.fmu: LQG servo (1-DOF / 2-DOF) for the 3-DOF testbed (thin shell).

Control law: ``controller_fmu.testbed_lqg.TestbedLQGController`` on the paper's
physical model discretised at Ts = 0.1 s with a turbulence model in the Kalman
filter; the designs for dof 1 and 2, computed at build time by ``build_fmus.py``,
are read from ``resources/testbed_lqg_designs.json`` (``{"1": design, "2": design}``).
"""
from fmu_support.testbed_controller_shell import TestbedControllerShell as Fmi2Slave  # noqa: N813
from controller_fmu.lqg import LQGDesign
from controller_fmu.testbed_lqg import TestbedLQGController
from fmu_support.shell import ModelError

DESIGN_FILE = "testbed_lqg_designs.json"


class LQG(Fmi2Slave):
    description = ("LQG servo for the testbed (MATLAB lqg semantics): Kalman filter (current form) on the "
                   "measured angles with a coloured-turbulence model, LQR, integral action on the angle "
                   "errors; dof = 1 takes e = r - y, dof = 2 takes r and y separately. Ts = 0.1 s.")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("dof", None, "1: one input e = r - y; 2: r and y separately (MATLAB lqg)", 2,
                           type="Integer", lo=1, hi=2)

    def make_controller(self, u_start):
        import json

        designs = json.loads(self.read_resource(DESIGN_FILE))
        if str(self.dof) not in designs:
            raise ModelError(f"parameter dof = {self.dof!r}: expected 1 or 2")
        design = LQGDesign.from_dict(designs[str(self.dof)])
        return TestbedLQGController(design, u_start=u_start), design.Ts
