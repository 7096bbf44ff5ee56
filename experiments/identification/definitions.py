"""Identification experiment definitions (Wu et al. 2013, sections 3-4).

* :class:`LocalExperiment` -- one per working region of eq. (15): the
  physical-model LQR holds the region's centre, seeded white noise on the
  four motor inputs (Disturbance FMU ``noise_std``/``noise_seed``) plus the
  plant's own turbulence make the rig swing a little inside the region;
* :class:`GlobalExperiment` -- sine setpoints (Setpoints FMU
  ``<axis>_amplitude/_period/_phase``) swinging the whole envelope plus
  small white input noise, 1,400 samples at Ts = 0.1 s; the first 800
  identify, the last 600 test.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, replace
from typing import Any

from plant_model.params import TestbedParams
from sysid.regions import region_center

#: Paper orders (section 3.1 and 4.1): ny, nu, nk (and h = 1 for the RBF-ARX).
PAPER_ORDERS = {"ny": 3, "nu": 1, "nk": 2, "h": 1}

# ---------------------------------------------------------------------- experiment definitions
@dataclass(frozen=True)
class LocalExperiment:
    """Hold one region's centre with the physical LQR and excite with white input noise.

    Attributes
    ----------
    region : int
        1..16 (eq. 15); the setpoint is the region's centre, yaw 0.
    n_samples : int
        Samples recorded after ``settle`` seconds.
    n_identify : int
        The first ``n_identify`` recorded samples identify the region's ARX
        model; the rest is the local test data of Tables 2-4.
    noise_std : float
        Std [V] of the white noise on each motor input, held for Ts.
    noise_seed, plant_seed : int
        Seeds of the input noise and of the plant (sensor noise, turbulence).
    settle : float
        Seconds run before recording starts (the start transient).
    """

    region: int
    n_samples: int = 1000
    n_identify: int = 600
    noise_std: float = 1.0
    noise_seed: int = 0
    plant_seed: int = 0
    settle: float = 5.0

    @property
    def setpoint(self) -> tuple[float, float, float]:
        p, r = region_center(self.region)
        return (p, r, 0.0)

    @property
    def name(self) -> str:
        return f"region_{self.region:02d}"


@dataclass(frozen=True)
class GlobalExperiment:
    """Sine setpoints over the whole envelope plus white input noise (paper Fig. 14).

    ``ref(t) = offset + amplitude * sin(2 pi t / period + phase)`` per axis
    (pitch, roll, yaw). The default periods are incommensurate so that
    (pitch, roll) covers the envelope in a Lissajous pattern in 140 s.
    """

    n_samples: int = 1400
    n_identify: int = 800
    offset: tuple[float, float, float] = (22.0, 20.0, 0.0)
    amplitude: tuple[float, float, float] = (16.0, 11.0, 10.0)
    period: tuple[float, float, float] = (41.0, 27.0, 33.0)
    phase: tuple[float, float, float] = (0.0, 0.0, 0.0)
    noise_std: float = 1.0
    noise_seed: int = 100
    plant_seed: int = 100
    settle: float = 5.0

    @property
    def name(self) -> str:
        return "global"


@dataclass(frozen=True)
class IdentificationConfig:
    """Everything that determines the identified models (and the cache key)."""

    params: Any = None  # plant_model.params.TestbedParams; None = defaults
    local: tuple[LocalExperiment, ...] = ()
    global_: GlobalExperiment = field(default_factory=GlobalExperiment)
    arx_grid: tuple[tuple[int, ...], tuple[int, ...], tuple[int, ...]] = ((1, 2, 3, 4), (1, 2, 3), (1, 2, 3))
    #: RBF-ARX candidate orders (ny, nu, nk, h) scored by the AIC of eq. (28)
    rbf_grid: tuple[tuple[int, int, int, int], ...] = ((2, 1, 2, 1), (3, 1, 2, 1), (3, 1, 2, 2), (3, 1, 1, 1),
                                                      (3, 2, 1, 1), (3, 2, 1, 2), (4, 3, 1, 1))
    #: seeded SNPOM starts of the chosen candidate and of every candidate of the grid (several local
    #: minima: the lowest cost wins, ties to the lowest start index; equal counts reuse the grid's fit)
    rbf_starts: int = 3
    rbf_grid_starts: int = 3
    rbf_seed: int = 0
    physical_lqr: dict = field(default_factory=dict)  # overrides of design_physical_lqr()

    def plant_params(self):
        return self.params if self.params is not None else TestbedParams()

    def to_jsonable(self) -> dict[str, Any]:
        return {"params": self.plant_params().to_dict(),
                "local": [asdict(e) for e in self.local], "global": asdict(self.global_),
                "arx_grid": [list(g) for g in self.arx_grid], "rbf_grid": [list(g) for g in self.rbf_grid],
                "rbf_starts": self.rbf_starts, "rbf_grid_starts": self.rbf_grid_starts,
                "rbf_seed": self.rbf_seed, "physical_lqr": dict(self.physical_lqr)}


def default_config(**changes: Any) -> IdentificationConfig:
    """16 local experiments (seeds 1..16) and the global one, with the defaults above."""
    local = tuple(LocalExperiment(region=i, noise_seed=i, plant_seed=i) for i in range(1, 17))
    return replace(IdentificationConfig(local=local), **changes)
