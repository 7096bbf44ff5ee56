"""QuadrotorTestbed.fmu: truth model of the Wu et al. 2013 3-DOF testbed (thin shell).

Physics: ``plant_model.testbed.TestbedPlant``; parameters: ``plant_model.params``.
The native twin (native/models/QuadrotorTestbed.c) gives the same values and messages.
"""
import json

from fmu_support.shell import ModelError, ShellSlave as Fmi2Slave
from plant_model.params import ENCODER_ZERO_DEG, TestbedParams
from plant_model.testbed import PlantDivergedError, TestbedPlant


def _no_constant(name):
    # json accepts NaN and Infinity, strict JSON (and the native flavour) does not
    raise ValueError(f"{name} is not allowed")

VOLT_ABSURD = 1000.0  # |V| beyond this is a bad input, not a saturating command
_DEFAULT = TestbedParams()


class QuadrotorTestbed(Fmi2Slave):
    description = ("Nonlinear truth model of the distinctive 3-DOF quadrotor testbed of Wu et al. 2013: "
                   "quadratic thrust around a 12 V bias, 40 ms rotor lag, CG below the pivot, friction, "
                   "reaction and gyroscopic torques, encoder quantization and noise, rigid inelastic stops, "
                   "turbulence.")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        for v in ("Vf", "Vr", "Vl", "Vb"):
            self.add_input(v, "V", f"command voltage of motor {v[1:]} (deviation from the driver bias), "
                           "saturated at +-Vmax", 0.0, lo=-VOLT_ABSURD, hi=VOLT_ABSURD)
        for v in ("Vf", "Vr", "Vl", "Vb"):
            self.add_input("d" + v, "V", f"additive disturbance voltage on {v}", 0.0,
                           lo=-VOLT_ABSURD, hi=VOLT_ABSURD)
        z = ENCODER_ZERO_DEG
        for name, z0 in zip(("pitch", "roll", "yaw"), z):
            self.add_output(name, "deg", f"measured {name} angle (encoder zero: horizontal reads "
                            f"pitch 22, roll 20, yaw 0), quantized and noisy", z0)
        for name, z0 in zip(("pitch", "roll", "yaw"), z):
            self.add_output(name + "_true", "deg", f"true {name} angle, noise-free (for analysis)", z0)
        self.add_output("stop_contact", "1", "1 if an axis hit or rested on a mechanical stop during the last "
                        "communication step, else 0 (Model Exchange: 1 while an axis rests on a stop)", 0.0)
        self.add_parameter("seed", None, "seed of sensor noise and turbulence (portable generator "
                           "prng.Stream(seed, purpose): purpose 1 sensor noise, 2 turbulence)", 0, type="Integer")
        for name, z0 in zip(("pitch0", "roll0", "yaw0"), z):
            self.add_parameter(name, "deg", f"initial {name[:-1]} angle (encoder degrees)", z0)
        self.add_parameter("noise_std", "deg", "std of the Gaussian angle-sensor noise",
                           _DEFAULT.noise_std_deg, lo=0.0)
        self.add_parameter("quantization", "deg", "encoder resolution (0: off)", _DEFAULT.quantization_deg, lo=0.0)
        self.add_parameter("turbulence_rms", "V", "rms of the coloured turbulence on the motor voltages",
                           _DEFAULT.turbulence_rms, lo=0.0)
        self.add_parameter("Vmax", "V", "command saturation", _DEFAULT.Vmax, lo=0.0)
        self.add_parameter("params_json", None, "JSON object overriding any field of "
                           "plant_model.params.TestbedParams (e.g. {\"tau_motor\": 0.05}); '' for none",
                           "", type="String")
        self.plant = None

    def initialize(self):
        try:
            text = self.params_json.strip(" \t\n\r")
            overrides = json.loads(text, parse_constant=_no_constant) if text else {}
        except ValueError as e:
            raise ModelError(f"parameter params_json is not valid JSON: {e}") from None
        if not isinstance(overrides, dict):
            raise ModelError("parameter params_json must be a JSON object")
        fields = TestbedParams().to_dict()
        fields.update(noise_std_deg=self.noise_std, quantization_deg=self.quantization,
                      turbulence_rms=self.turbulence_rms, Vmax=self.Vmax)
        fields.update(overrides)
        try:
            params = TestbedParams.from_dict(fields)
        except (TypeError, ValueError) as e:
            raise ModelError(f"parameters (params_json, noise_std, quantization, turbulence_rms, Vmax): {e}") from None
        try:
            self.plant = TestbedPlant(params, seed=self.seed, initial_deg=(self.pitch0, self.roll0, self.yaw0),
                                      t0=self.start_time)
        except (ValueError, PlantDivergedError) as e:
            raise ModelError(str(e)) from None
        self._publish()

    def _publish(self):
        p = self.plant
        self.pitch, self.roll, self.yaw = p.y_meas
        self.pitch_true, self.roll_true, self.yaw_true = p.angles_deg
        self.stop_contact = 1.0 if p.stop_contact() else 0.0

    def step(self, t, h):
        if self.plant is None:
            raise ModelError("plant not initialised (initialization failed earlier)")
        try:
            self.plant.step((self.Vf, self.Vr, self.Vl, self.Vb), (self.dVf, self.dVr, self.dVl, self.dVb), h)
        except (ValueError, PlantDivergedError) as e:
            raise ModelError(str(e)) from None
        self._publish()

    def core_state(self):
        return {} if self.plant is None else self.plant.get_state()

    def restore_core_state(self, state):
        if state and self.plant is not None:
            self.plant.set_state(state)
