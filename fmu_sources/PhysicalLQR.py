"""PhysicalLQR.fmu: the physical-model LQR of Wu et al. 2013 section 2 (thin shell).

Control law: ``controller_fmu.physical_lqr.PhysicalLQRController``; the gain,
designed at build time by ``build_fmus.py``, is read from
``resources/physical_lqr_design.json``.
"""
from fmu_support.testbed_controller_shell import TestbedControllerShell as Fmi2Slave  # noqa: N813
from controller_fmu.physical_lqr import PhysicalLQRController, PhysicalLQRDesign

DESIGN_FILE = "physical_lqr_design.json"


class PhysicalLQR(Fmi2Slave):
    description = ("Physical-model LQR of Wu et al. 2013 (eq. 5-13): continuous LQR on the nominal "
                   "linear model, sampled at Ts = 0.1 s, rates from measured angles, Us = 0.")
    author = "quadrotor-fmus"

    def make_controller(self, u_start):
        design = PhysicalLQRDesign.from_json(self.read_resource(DESIGN_FILE))
        return PhysicalLQRController(design, u_start=u_start), design.Ts
