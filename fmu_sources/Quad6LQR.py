"""Quad6LQR.fmu: Islam et al.'s LQR for the 6-DOF quadrotor (thin shell).

Control law: ``controller_fmu.quad6.Quad6LQR`` (Table 2 weights, DARE at Ts = 0.01 s),
sample and hold: ``controller_fmu.quad6.SampledController`` (variables and doStep:
``fmu_support.quad6_controller_shell``); the gain, designed at build time by ``build_fmus.py``,
is read from ``resources/quad6_lqr_design.json``.
"""
from fmu_support.quad6_controller_shell import Quad6ControllerShell as Fmi2Slave  # noqa: N813
from controller_fmu.quad6 import Quad6LQR as _Law, Quad6LQRDesign

DESIGN_FILE = "quad6_lqr_design.json"


class Quad6LQR(Fmi2Slave):
    description = ("LQR of Islam et al. (Table 2 weights) on the hover linearisation of the 6-DOF "
                   "quadrotor: u = u_ss - K (y - x_d), x_d from x_ref, y_ref, z_ref, psi_ref with "
                   "differentiated rates; samples in doStep every Ts = 0.01 s and holds (no feedthrough).")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("feedforward", None, "desired velocities from the differentiated references",
                           True, type="Boolean")

    def make_law(self):
        d = Quad6LQRDesign.from_dict(self.read_design(DESIGN_FILE))
        return _Law(d, feedforward=self.feedforward), d.Ts, d.u_ss
