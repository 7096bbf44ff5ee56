"""Identification experiments on the truth plant and the models built from them.

The design-time pipeline of Wu et al. 2013, sections 3-4, split by job
(the estimation methods themselves are in :mod:`sysid`):

- :mod:`.definitions`  typed, seeded, runner-independent experiments:
                       :class:`LocalExperiment` (one per region of eq. 15),
                       :class:`GlobalExperiment` (sine setpoints over the envelope)
- :mod:`.runners`      :func:`run_experiment` in process or as a co-simulation
                       (:func:`experiment_system`); both give the same numbers
- :mod:`.tables`       the paper's Tables 2-4 (residual std/rms) and the AIC table
- :mod:`.cache`        :func:`identify`: experiments, models and tables, cached under
                       ``build/identification/<key>/``
- :mod:`.plots`        global test data plots
- :mod:`.regionsteps`  validation: steps into every region and back
- :mod:`.synthetic`    known RBF-ARX systems and seeded data (tests, benchmarks)
- :mod:`.section`      the report section
- :mod:`.repro`        the same identification under every BLAS kernel (issue 19)

Command line: ``python -m experiments.identification [--force] [--plots DIR]``
prints the tables and the AIC orders.
"""

from sysid.regions import region_bounds, region_center, region_of

from .cache import DEFAULT_CACHE, Identification, cache_key, identify
from .definitions import PAPER_ORDERS, GlobalExperiment, IdentificationConfig, LocalExperiment, default_config
from .plots import plot_global
from .regionsteps import HOME, StepResult, format_region_steps, region_step_schedule, run_region_steps
from .runners import experiment_system, run_experiment
from .section import report_section
from .tables import accuracy_tables, format_arx_order_table, format_tables, physical_model_predict

__all__ = [
    "PAPER_ORDERS", "LocalExperiment", "GlobalExperiment", "IdentificationConfig", "Identification",
    "region_of", "region_center", "region_bounds", "default_config",
    "run_experiment", "experiment_system", "physical_model_predict", "accuracy_tables",
    "identify", "cache_key", "format_tables", "format_arx_order_table", "DEFAULT_CACHE", "plot_global",
    "HOME", "StepResult", "format_region_steps", "region_step_schedule", "run_region_steps",
    "report_section",
]
