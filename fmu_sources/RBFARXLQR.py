"""RBFARXLQR.fmu: MIMO RBF-ARX model-based global LQR of Wu et al. 2013 section 4 (thin shell).

Control law: ``controller_fmu.rbfarx_lqr.RbfArxLQRController`` (linearise the
RBF-ARX model at every sample, warm-started DARE, U = Us + dU); the model,
identified by SNPOM at build time (cached, ``experiments.identification``), is read
from ``resources/rbfarx_lqr_design.json``.
"""
from fmu_support.testbed_controller_shell import TestbedControllerShell as Fmi2Slave  # noqa: N813
from controller_fmu.gain_scheduled_arx import ModelResourceError
from controller_fmu.rbfarx_lqr import RbfArxLqrDesign, RbfArxLQRController
from fmu_support.shell import ModelError

DESIGN_FILE = "rbfarx_lqr_design.json"


class RBFARXLQR(Fmi2Slave):
    description = ("MIMO RBF-ARX model-based global LQR of Wu et al. 2013 (eq. 24-31): the RBF-ARX model "
                   "(model index pitch, roll) linearised every sample, DARE solved warm-started, "
                   "U = Us + dU with Us from the model's steady state; sampled at Ts = 0.1 s.")
    author = "quadrotor-fmus"

    def make_controller(self, u_start):
        text = self.read_resource(DESIGN_FILE)
        try:
            design = RbfArxLqrDesign.from_json(text)
        except ModelResourceError as e:
            raise ModelError(f"resource {DESIGN_FILE!r} of {self.modelName} is corrupt: {e}") from None
        return RbfArxLQRController(design, u_start=u_start), design.Ts
