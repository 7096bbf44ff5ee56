"""The floor of the testbed benchmarks: a hand-written Gauss-Seidel fmpy loop.

Used by :mod:`benchmarks.bench_master` and :mod:`benchmarks.testbed_flight`:
the four FMUs of a testbed system (``setpoints``, ``disturbance``, ``plant``,
``controller``) stepped with fmpy's own ``setReal`` / ``getReal`` / ``doStep``,
no recording beyond reading the values it passes on.
"""
from __future__ import annotations

import time
from pathlib import Path

_V, _A, _R = ("Vf", "Vr", "Vl", "Vb"), ("pitch", "roll", "yaw"), ("pitch_ref", "roll_ref", "yaw_ref")


def load_system(ssd: Path, fmu_dir: Path):
    """The ``cosim.System`` of ``ssd`` with every component's FMU taken from ``fmu_dir``
    (a relative ``fmu_dir`` is taken from the working directory)."""
    import cosim

    system = cosim.load_system(ssd)
    fmu_dir = Path(fmu_dir).resolve()
    for c in system.components:
        c.source = fmu_dir / c.source.name
    return system


def run_minimal_loop(system, stop: float, h: float, include_init: bool = False) -> float:
    """Seconds of ``round(stop / h)`` macro steps of ``h`` over ``system`` (a ``cosim.System``).

    Every component's parameters are set in initialization mode.  With
    ``include_init`` the time counts instantiation and initialization too;
    without it only the macro steps.
    """
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    f, vr = {}, {}
    for c in system.components:
        path = str(system.resolve(c))
        md = read_model_description(path)
        f[c.name] = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                              modelIdentifier=md.coSimulation.modelIdentifier, instanceName=c.name)
        vr[c.name] = {v.name: (v.valueReference, v.type) for v in md.modelVariables}
    t_init = time.perf_counter()
    for c in system.components:
        s = f[c.name]
        s.instantiate()
        s.setupExperiment(startTime=0.0)
        s.enterInitializationMode()
        setters = {"Real": s.setReal, "Integer": s.setInteger, "Boolean": s.setBoolean, "String": s.setString}
        for name, value in c.parameters.items():
            ref, typ = vr[c.name][name]
            setters[typ]([ref], [value])
    for s in f.values():
        s.exitInitializationMode()
    ref = {k: {n: v[0] for n, v in d.items()} for k, d in vr.items()}
    c_u, p_u = [ref["controller"][v] for v in _V], [ref["plant"][v] for v in _V]
    d_o, p_d = [ref["disturbance"]["d" + v] for v in _V], [ref["plant"]["d" + v] for v in _V]
    p_y, c_y = [ref["plant"][a] for a in _A], [ref["controller"][a] for a in _A]
    s_r, c_r = [ref["setpoints"][r] for r in _R], [ref["controller"][r] for r in _R]
    S, D, P, C = f["setpoints"], f["disturbance"], f["plant"], f["controller"]
    t0 = t_init if include_init else time.perf_counter()
    for k in range(int(round(stop / h))):
        t = k * h
        S.doStep(t, h)
        D.doStep(t, h)
        P.setReal(p_u, C.getReal(c_u))
        P.setReal(p_d, D.getReal(d_o))
        P.doStep(t, h)
        C.setReal(c_y, P.getReal(p_y))
        C.setReal(c_r, S.getReal(s_r))
        C.doStep(t, h)
    el = time.perf_counter() - t0
    for s in f.values():
        s.terminate()
        s.freeInstance()
    return el
