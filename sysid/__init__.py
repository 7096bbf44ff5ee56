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

from __future__ import annotations

import importlib
from typing import Any

#: public name -> submodule.  Imported on first use (PEP 562), so that a
#: controller FMU that runs ``sysid.arx`` neither imports nor has to carry
#: ``sysid.rbfarx`` (an FMU bundles what its modules import: fmu_support.bundle).
_EXPORTS = {
    **dict.fromkeys(("ArxModel", "OrderSearchResult", "SteadyStateError", "fit_arx", "order_search"), "arx"),
    **dict.fromkeys(("INPUT_NAMES", "OUTPUT_NAMES", "TS", "IdData", "IdDataError"), "data"),
    **dict.fromkeys(("LocalArx", "RbfArxFit", "RbfArxModel", "StartResult", "fit_rbfarx", "rbf_basis"), "rbfarx"),
    **dict.fromkeys(("StateSpace", "incremental_state_space", "observer_state"), "statespace"),
}
__all__ = sorted(_EXPORTS)


def __getattr__(name: str) -> Any:
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module 'sysid' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
