"""Quad6LQG.fmu: Islam et al.'s 1-DOF / 2-DOF LQG for the 6-DOF quadrotor (thin shell).

Control law: ``controller_fmu.quad6.Quad6LQG`` (``controller_fmu.lqg`` core, Tables 3-4
weights), sample and hold: ``controller_fmu.quad6.SampledController``.  The designs for
both ``dof`` and every reading of ``controller_fmu.quad6.LQG_READINGS`` are computed at
build time by ``build_fmus.py`` and read from ``resources/quad6_lqg_designs.json``
(``{reading: {"1": design, "2": design}}``).  Readings (parameter ``reading``):

* ``state_reference`` (default): the Kalman filter sees u and y; the regulator acts on
  (x_hat - x_ref), x_ref from the references and their differentiated rates, plus
  integral action on r - y (Islam's eq. (16)-(18));
* ``matlab``: MATLAB ``lqg(..., '2dof')``, the reference enters only the integrators;
* ``matlab_qxu_neg``: as ``matlab`` with QXU = 1e-5 I (QI = 1e5 I).

With ``dof = 1`` the estimator is fed the error (every reading: same structure).
"""
from fmu_support.shell import ModelError, ShellSlave as Fmi2Slave, read_resource_json
from controller_fmu.lqg import LQGDesign
from controller_fmu.quad6 import REF_NAMES, Quad6LQG as _Law, SampledController
from plant_model.quadrotor6dof import STATE_NAMES

DESIGN_FILE = "quad6_lqg_designs.json"
EPS_T = 1e-9
_UNITS = {"x": "m", "y": "m", "z": "m", "xdot": "m/s", "ydot": "m/s", "zdot": "m/s",
          "phi": "rad", "theta": "rad", "psi": "rad", "p": "rad/s", "q": "rad/s", "r": "rad/s"}


class Quad6LQG(Fmi2Slave):
    description = ("LQG servo of Islam et al. (Kalman filter on the 12 measured states, LQR, integral "
                   "action on x, y, z, psi): dof = 1 takes e = r - y, dof = 2 takes r and y separately "
                   "(parameter reading: where r enters). Samples in doStep every Ts = 0.01 s and holds "
                   "(no feedthrough).")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for name in STATE_NAMES:
            self.add_input(name + "_meas", _UNITS[name], f"measured {name}", 1.0 if name == "z" else 0.0,
                           lo=-1e6, hi=1e6)
        for name in REF_NAMES:
            self.add_input(name, "rad" if name == "psi_ref" else "m", f"reference {name[:-4]}",
                           1.0 if name == "z_ref" else 0.0, lo=-1e6, hi=1e6)
        self.add_output("U1", "N", "total thrust command", 0.0)
        for name, axis in (("U2", "roll"), ("U3", "pitch"), ("U4", "yaw")):
            self.add_output(name, "N.m", f"{axis} moment command", 0.0)
        self.add_parameter("dof", None, "1: one input e = r - y; 2: r and y separately (MATLAB lqg)", 2,
                           type="Integer", lo=1, hi=2)
        self.add_parameter("reading", None, "2-DOF reading: 'state_reference' (u = u_ss - Kx (xhat - x_ref) "
                           "- Ki xi, QXU = QI = 1e5 I), 'matlab' (MATLAB lqg 2dof: r only through the "
                           "integrators, QXU = QI = 1e5 I) or 'matlab_qxu_neg' (as matlab, QXU = 1e-5 I)",
                           "state_reference", type="String")
        self.add_parameter("feedforward", None, "desired velocities from the differentiated references "
                           "(used by dof = 1 and reading state_reference)", True, type="Boolean")
        self.sampled = None

    def initialize(self):
        try:
            designs = read_resource_json(self.resources, DESIGN_FILE)
        except OSError as e:
            raise ModelError(f"cannot read the designs: {e}") from None
        if self.reading not in designs:
            raise ModelError(f"parameter reading = {self.reading!r}: expected one of {sorted(designs)}")
        if self.dof not in (1, 2):
            raise ModelError(f"parameter dof = {self.dof!r}: expected 1 or 2")
        d = LQGDesign.from_dict(designs[self.reading][str(self.dof)])
        self.sampled = SampledController(_Law(d, feedforward=self.feedforward), d.Ts, d.u_op, self.start_time)
        self._publish()

    def _publish(self):
        self.U1, self.U2, self.U3, self.U4 = (float(v) for v in self.sampled.u)

    def step(self, t, h):
        if self.sampled is None:
            raise ModelError("controller not initialised (initialization failed earlier)")
        if h > self.sampled.Ts + EPS_T:
            raise ModelError(f"communication step {h} s is longer than the sample period Ts = {self.sampled.Ts} s")
        y = [getattr(self, n + "_meas") for n in STATE_NAMES]
        r = [getattr(self, n) for n in REF_NAMES]
        try:
            self.sampled.sample(t, y, r)
        except ArithmeticError as e:
            raise ModelError(str(e)) from None
        self._publish()

    def core_state(self):
        return {} if self.sampled is None else self.sampled.get_state()

    def restore_core_state(self, state):
        if state and self.sampled is not None:
            self.sampled.set_state(state)
