"""System identification for the Wu et al. 2013 testbed (design time and runtime).

Runtime parts (model evaluation, linearisation, state space, DARE) need numpy
and scipy only; they run inside the controller FMUs.

- :mod:`sysid.data`       IdData: typed experiment record, validation, npz storage
- :mod:`sysid.arx`        MIMO ARX with offset (eq. 16), least squares, AIC order search
- :mod:`sysid.statespace` incremental model -> state space with integral states
                          (eq. 19-20, 26-27); its LQR is :mod:`controller_fmu.lqr`
- :mod:`sysid.rbfarx`     MIMO RBF-ARX (eq. 24-28) and its SNPOM estimator

The identification experiments on the truth plant (definitions, runners,
cache, Tables 2-4) are in :mod:`experiments.identification`, the SNPOM
timing in :mod:`benchmarks.bench_snpom`.
"""

from .arx import ArxModel, OrderSearchResult, SteadyStateError, fit_arx, order_search
from .data import INPUT_NAMES, OUTPUT_NAMES, TS, IdData, IdDataError
from .rbfarx import LocalArx, RbfArxFit, RbfArxModel, StartResult, fit_rbfarx, rbf_basis
from .statespace import StateSpace, incremental_state_space, observer_state

__all__ = [
    "INPUT_NAMES", "OUTPUT_NAMES", "TS",
    "ArxModel", "IdData", "IdDataError", "LocalArx", "OrderSearchResult",
    "RbfArxFit", "RbfArxModel", "StartResult", "StateSpace", "SteadyStateError",
    "fit_arx", "fit_rbfarx", "incremental_state_space",
    "observer_state", "order_search", "rbf_basis",
]
