"""GainScheduledARX.fmu: ARX model-set gain-scheduled LQR of Wu et al. 2013 section 3 (thin shell).

Control law: ``controller_fmu.gain_scheduled_arx.GainScheduledARXController``;
the 16 region ARX models and their DARE gains, identified and designed at
build time by ``build_fmus.py`` (cached identification, ``experiments.identification``),
are read from ``resources/gain_scheduled_arx_design.json``.
"""
from fmu_support.testbed_controller_shell import TestbedControllerShell as Fmi2Slave  # noqa: N813
from controller_fmu.gain_scheduled_arx import (DEFAULT_THRESHOLD, GainScheduledARXController,
                                               GainScheduledDesign, ModelResourceError)
from fmu_support.shell import ModelError

DESIGN_FILE = "gain_scheduled_arx_design.json"


class GainScheduledARX(Fmi2Slave):
    description = ("ARX model-set gain-scheduled LQR of Wu et al. 2013 (eq. 16-23): one identified MIMO "
                   "ARX model and DARE gain per working region (eq. 15), U = Us + dU, gain switching by a "
                   "relay with hysteresis; sampled at Ts = 0.1 s.")
    author = "quadrotor-fmus"

    def __init__(self, **kwargs):
        super().__init__(**kwargs)
        self.add_parameter("threshold", "deg", "relay hysteresis: the active region's gain is kept until "
                           "pitch or roll leaves the region by more than this", DEFAULT_THRESHOLD, lo=0.0, hi=20.0)
        self.add_output("region", "1", "active working region 1..16 of eq. (15) (0 before the first sample)", 0.0)

    def make_controller(self, u_start):
        text = self.read_resource(DESIGN_FILE)
        try:
            design = GainScheduledDesign.from_json(text)
        except ModelResourceError as e:
            raise ModelError(f"resource {DESIGN_FILE!r} of {self.modelName} is corrupt: {e}") from None
        return GainScheduledARXController(design, threshold=self.threshold, u_start=u_start), design.Ts

    def _publish(self):
        super()._publish()
        self.region = float(self.controller.region)
