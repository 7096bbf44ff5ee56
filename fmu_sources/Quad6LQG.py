"""Quad6LQG.fmu: Islam et al.'s 1-DOF / 2-DOF LQG for the 6-DOF quadrotor (thin shell).

Control law: ``controller_fmu.quad6.Quad6LQG`` (``controller_fmu.lqg`` core, Tables 3-4
weights), sample and hold: ``controller_fmu.quad6.SampledController`` (variables and
doStep: ``fmu_support.quad6_controller_shell``).  The designs for both ``dof`` and every reading
of ``controller_fmu.quad6.LQG_READINGS`` are computed at build time by ``build_fmus.py``
and read from ``resources/quad6_lqg_designs.json``
(``{reading: {"1": design, "2": design}}``).  Readings (parameter ``reading``, or for hosts
that set only numbers the Integer ``reading_code``: 1, 2, 3 in this order, 0 = use ``reading``):

* ``state_reference`` (default): the Kalman filter sees u and y; the regulator acts on
  (x_hat - x_ref), x_ref from the references and their differentiated rates, plus
  integral action on r - y (Islam's eq. (16)-(18));
* ``matlab``: MATLAB ``lqg(..., '2dof')``, the reference enters only the integrators;
* ``matlab_qxu_neg``: as ``matlab`` with QXU = 1e-5 I (QI = 1e5 I).

With ``dof = 1`` the estimator is fed the error (every reading: same structure).
"""
from fmu_support.quad6_controller_shell import Quad6ControllerShell as Fmi2Slave  # noqa: N813
from controller_fmu.lqg import LQGDesign
from controller_fmu.quad6 import Quad6LQG as _Law
from fmu_support.shell import ModelError
from signals.choices import LQG_READING_CODES, choice_from_code

DESIGN_FILE = "quad6_lqg_designs.json"


class Quad6LQG(Fmi2Slave):
    description = ("LQG servo of Islam et al. (Kalman filter on the 12 measured states, LQR, integral "
                   "action on x, y, z, psi): dof = 1 takes e = r - y, dof = 2 takes r and y separately "
                   "(parameter reading: where r enters). Samples in doStep every Ts = 0.01 s and holds "
                   "(no feedthrough).")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("dof", None, "1: one input e = r - y; 2: r and y separately (MATLAB lqg)", 2,
                           type="Integer", lo=1, hi=2)
        self.add_parameter("reading", None, "2-DOF reading: 'state_reference' (u = u_ss - Kx (xhat - x_ref) "
                           "- Ki xi, QXU = QI = 1e5 I), 'matlab' (MATLAB lqg 2dof: r only through the "
                           "integrators, QXU = QI = 1e5 I) or 'matlab_qxu_neg' (as matlab, QXU = 1e-5 I); "
                           "ignored when reading_code > 0", "state_reference", type="String")
        self.add_parameter("feedforward", None, "desired velocities from the differentiated references "
                           "(used by dof = 1 and reading state_reference)", True, type="Boolean")
        self.add_parameter("reading_code", None, "the reading as a number, for hosts without String parameters: "
                           "0 (default): use the String reading; 1: state_reference, 2: matlab, "
                           "3: matlab_qxu_neg (reading is then ignored)", 0, type="Integer", lo=0,
                           hi=len(LQG_READING_CODES))

    def make_law(self):
        try:
            reading = choice_from_code("reading_code", self.reading_code, LQG_READING_CODES, "reading")
        except ValueError as e:
            raise ModelError(str(e)) from None
        if reading is None:
            reading = self.reading
        designs = self.read_design(DESIGN_FILE, "designs")
        if reading not in designs:
            raise ModelError(f"parameter reading = {reading!r}: expected one of {sorted(designs)}")
        if self.dof not in (1, 2):
            raise ModelError(f"parameter dof = {self.dof!r}: expected 1 or 2")
        d = LQGDesign.from_dict(designs[reading][str(self.dof)])
        return _Law(d, feedforward=self.feedforward), d.Ts, d.u_op
