"""Quadrotor6DOF.fmu: the nonlinear 12-state quadrotor of Islam et al. (thin shell).

Physics: ``plant_model.quadrotor6dof.QuadrotorPlant`` (eq. (1)-(13), translational
and rotational drag, rotor gyroscopic term, RK4); parameters: Islam's Table 1.
"""
import math

from fmu_support.shell import ModelError, ShellSlave as Fmi2Slave
from plant_model.quadrotor6dof import (STATE_NAMES, STATE_UNITS, QuadrotorCrash, QuadrotorParams,
                                       QuadrotorPlant, hover_state)

U_ABSURD = 1.0e4  # |U| beyond this [N or N m] is a bad input, not a command
_P = QuadrotorParams()
_DESCR = {"x": "position x (inertial)", "y": "position y (inertial)", "z": "height z (inertial, up)",
          "xdot": "velocity dx/dt", "ydot": "velocity dy/dt", "zdot": "velocity dz/dt",
          "phi": "roll angle", "theta": "pitch angle", "psi": "yaw angle",
          "p": "body roll rate", "q": "body pitch rate", "r": "body yaw rate"}
#: Table 1 parameters exposed as FMU parameters: (name, unit, description)
_TABLE1 = (("Jx", "kg.m2", "moment of inertia about body x"), ("Jy", "kg.m2", "moment of inertia about body y"),
           ("Jz", "kg.m2", "moment of inertia about body z"), ("Jr", "kg.m2", "rotor (motor) inertia"),
           ("l", "m", "arm length"), ("kf", None, "thrust coefficient [N s2]"),
           ("kM", None, "moment coefficient [N m s2]"), ("m", "kg", "mass"), ("g", "m/s2", "gravity"),
           ("ktx", None, "translational drag x [N s/m]"), ("kty", None, "translational drag y [N s/m]"),
           ("ktz", None, "translational drag z [N s/m]"), ("krx", None, "rotational drag x [N m s]"),
           ("kry", None, "rotational drag y [N m s]"), ("krz", None, "rotational drag z [N m s]"))


class Quadrotor6DOF(Fmi2Slave):
    description = ("Nonlinear 6-DOF quadrotor of Islam et al. (eq. 1-13): thrust U1 and body moments "
                   "U2..U4, translational and rotational drag, rotor gyroscopic term, RK4; outputs the "
                   "12 states and seeded noisy measurements <state>_meas. A crash (below the floor, "
                   "tilt beyond max_tilt) or a non-finite state is an fmi2Error.")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        hover = _P.m * _P.g
        self.add_input("U1", "N", "total thrust command", hover, lo=-U_ABSURD, hi=U_ABSURD)
        for name, axis in (("U2", "roll"), ("U3", "pitch"), ("U4", "yaw")):
            self.add_input(name, "N.m", f"{axis} moment command", 0.0, lo=-U_ABSURD, hi=U_ABSURD)
        self.add_input("dU1", "N", "additive disturbance on U1", 0.0, lo=-U_ABSURD, hi=U_ABSURD)
        for name, axis in (("dU2", "U2"), ("dU3", "U3"), ("dU4", "U4")):
            self.add_input(name, "N.m", f"additive disturbance on {axis}", 0.0, lo=-U_ABSURD, hi=U_ABSURD)
        x0 = hover_state(0.0, 0.0, 1.0)
        for i, name in enumerate(STATE_NAMES):
            self.add_output(name, STATE_UNITS[name], f"true state: {_DESCR[name]}", float(x0[i]))
        for i, name in enumerate(STATE_NAMES):
            self.add_output(name + "_meas", STATE_UNITS[name], f"measured {_DESCR[name]} (state plus seeded "
                            "Gaussian noise)", float(x0[i]))
        for name in ("x0", "y0", "z0", "psi0"):
            start = 1.0 if name == "z0" else 0.0
            self.add_parameter(name, "rad" if name == "psi0" else "m",
                               f"initial {name[:-1]} (the craft starts hovering at rest)", start)
        self.add_parameter("seed", None, "seed of the measurement noise (portable stream prng.Stream(seed, 1): xoshiro256** + Box-Muller, same draws in the Python and native FMUs)", 0, type="Integer")
        self.add_parameter("noise_pos", "m", "noise std on x_meas, y_meas, z_meas", 0.0, lo=0.0)
        self.add_parameter("noise_vel", "m/s", "noise std on xdot_meas, ydot_meas, zdot_meas", 0.0, lo=0.0)
        self.add_parameter("noise_angle", "rad", "noise std on phi_meas, theta_meas, psi_meas", 0.0, lo=0.0)
        self.add_parameter("noise_rate", "rad/s", "noise std on p_meas, q_meas, r_meas", 0.0, lo=0.0)
        self.add_parameter("substeps", None, "RK4 substeps per communication step", 2, type="Integer",
                           lo=1, hi=1000)
        for name, unit, descr in _TABLE1:
            self.add_parameter(name, unit, f"{descr} (Islam Table 1)", getattr(_P, name), lo=0.0)
        self.add_parameter("z_floor", "m", "crash when z falls below this", _P.z_floor)
        self.add_parameter("max_tilt", "rad", "crash when |phi| or |theta| exceeds this", _P.max_tilt,
                           lo=0.0, hi=math.pi / 2)
        self.plant = None

    def initialize(self):
        fields = {name: getattr(self, name) for name, _, _ in _TABLE1}
        try:
            params = QuadrotorParams(z_floor=self.z_floor, max_tilt=self.max_tilt, **fields)
        except ValueError as e:  # a parameter that divides is not > 0
            raise ModelError(str(e)) from None
        noise = [self.noise_pos] * 3 + [self.noise_vel] * 3 + [self.noise_angle] * 3 + [self.noise_rate] * 3
        try:
            self.plant = QuadrotorPlant(params, hover_state(self.x0, self.y0, self.z0, self.psi0),
                                        noise_std=noise, seed=self.seed, t0=self.start_time,
                                        substeps=self.substeps)
        except QuadrotorCrash as e:
            raise ModelError(f"initial state: {e}") from None
        self._publish()

    def _publish(self):
        p = self.plant
        for i, name in enumerate(STATE_NAMES):
            setattr(self, name, float(p.x[i]))
            setattr(self, name + "_meas", float(p.y_meas[i]))

    def step(self, t, h):
        if self.plant is None:
            raise ModelError("plant not initialised (initialization failed earlier)")
        try:
            self.plant.step((self.U1, self.U2, self.U3, self.U4), (self.dU1, self.dU2, self.dU3, self.dU4),
                            h, t=t)
        except QuadrotorCrash as e:
            raise ModelError(str(e)) from None
        self._publish()

    def core_state(self):
        return {} if self.plant is None else self.plant.get_state()

    def restore_core_state(self, state):
        if state and self.plant is not None:
            self.plant.set_state(state)
