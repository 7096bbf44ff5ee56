"""Run the two probe FMUs with plain fmpy; print the results as JSON.

Used in-process by tests/test_fmu_support.py and, copied alone into a
temporary folder, by a fresh interpreter that has only fmpy, numpy and scipy
(the project not installed): both runs must give identical numbers.

    python run_probe.py ProbeIntegrator.fmu ProbeGain.fmu
"""
import json
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave


def open_fmu(filename, instance_name):
    md = read_model_description(filename)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(filename),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=instance_name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    return fmu, vr


def run_probe(integrator_fmu, gain_fmu, n_steps=30, h=0.1):
    """Integrator and gain in one process, interleaved; then a state replay."""
    a, va = open_fmu(integrator_fmu, "integrator")
    b, vb = open_fmu(gain_fmu, "gain")
    for fmu in (a, b):
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
    a.setReal([va["gain"]], [0.5])
    for fmu in (a, b):
        fmu.exitInitializationMode()
    out = {"time": [], "y": [], "noise": [], "gain_y": []}
    state = None
    for k in range(n_steps):
        t = k * h
        u = 1.0 + 0.1 * k
        a.setReal([va["u"]], [u])
        b.setReal([vb["u"]], [u])
        out["gain_y"].append(b.getReal([vb["y"]])[0])  # feedthrough: before the step
        a.doStep(t, h)
        b.doStep(t, h)
        y, noise = a.getReal([va["y"], va["noise"]])
        out["time"].append(t + h)
        out["y"].append(y)
        out["noise"].append(noise)
        if k == n_steps // 2 - 1:
            state = a.getFMUstate()
    blob = a.serializeFMUstate(state)
    a.freeFMUstate(state)
    restored = a.deSerializeFMUstate(blob)
    a.setFMUstate(restored)
    a.freeFMUstate(restored)
    replay = []
    for k in range(n_steps // 2, n_steps):
        a.setReal([va["u"]], [1.0 + 0.1 * k])
        a.doStep(k * h, h)
        replay.append(a.getReal([va["noise"]])[0])
    out["replay_noise"] = replay
    for fmu in (a, b):
        fmu.terminate()
        fmu.freeInstance()
    # the shell modules that ran: the FMUs' vendored copies (fmu_support.bundle)
    out["fmu_support_file"] = sorted(m.__file__ for name, m in list(sys.modules.items())
                                     if name.endswith("fmu_support.shell"))
    return out


if __name__ == "__main__":
    print(json.dumps(run_probe(sys.argv[1], sys.argv[2])))
