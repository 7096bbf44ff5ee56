"""Quad6LQR.fmu: Islam et al.'s LQR for the 6-DOF quadrotor (thin shell).

Control law: ``controller_fmu.quad6.Quad6LQR`` (Table 2 weights, DARE at Ts = 0.01 s),
sample and hold: ``controller_fmu.quad6.SampledController``; the gain, designed at
build time by ``build_fmus.py``, is read from ``resources/quad6_lqr_design.json``.
"""
from fmu_support.shell import ModelError, ShellSlave as Fmi2Slave, read_resource_json
from controller_fmu.quad6 import REF_NAMES, Quad6LQR as _Law, Quad6LQRDesign, SampledController
from plant_model.quadrotor6dof import STATE_NAMES

DESIGN_FILE = "quad6_lqr_design.json"
EPS_T = 1e-9
_UNITS = {"x": "m", "y": "m", "z": "m", "xdot": "m/s", "ydot": "m/s", "zdot": "m/s",
          "phi": "rad", "theta": "rad", "psi": "rad", "p": "rad/s", "q": "rad/s", "r": "rad/s"}


class Quad6LQR(Fmi2Slave):
    description = ("LQR of Islam et al. (Table 2 weights) on the hover linearisation of the 6-DOF "
                   "quadrotor: u = u_ss - K (y - x_d), x_d from x_ref, y_ref, z_ref, psi_ref with "
                   "differentiated rates; samples in doStep every Ts = 0.01 s and holds (no feedthrough).")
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
        self.add_parameter("feedforward", None, "desired velocities from the differentiated references",
                           True, type="Boolean")
        self.sampled = None

    def make_law(self):
        d = Quad6LQRDesign.from_dict(read_resource_json(self.resources, DESIGN_FILE))
        return _Law(d, feedforward=self.feedforward), d.Ts, d.u_ss

    def initialize(self):
        try:
            law, Ts, u0 = self.make_law()
        except OSError as e:
            raise ModelError(f"cannot read the design: {e}") from None
        self.sampled = SampledController(law, Ts, u0, self.start_time)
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
