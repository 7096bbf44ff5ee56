"""The testbed closed loop with plain fmpy (no project code); prints JSON.

Gauss-Seidel in the master's order (setpoints, disturbance, plant,
controller). Used in-process by tests/test_testbed_fmus.py and, copied
alone, by a fresh interpreter with only fmpy, numpy and scipy installed.

    python run_testbed_loop.py FMU_DIR SCHEDULE PULSES SEED STOP [u_start x4]
"""
import json
import sys

from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

VOLTS = ("Vf", "Vr", "Vl", "Vb")
ANGLES = ("pitch", "roll", "yaw")
REFS = ("pitch_ref", "roll_ref", "yaw_ref")


def open_fmu(path, name):
    md = read_model_description(path)
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=extract(path),
                    modelIdentifier=md.coSimulation.modelIdentifier, instanceName=name)
    return fmu, {v.name: v.valueReference for v in md.modelVariables}


def run(fmu_dir, schedule, pulses, seed, stop, u_start=(0.0, 0.0, 0.0, 0.0), h=0.1, controller="PhysicalLQR"):
    S, sv = open_fmu(f"{fmu_dir}/Setpoints.fmu", "setpoints")
    D, dv = open_fmu(f"{fmu_dir}/Disturbance.fmu", "disturbance")
    P, pv = open_fmu(f"{fmu_dir}/QuadrotorTestbed.fmu", "plant")
    C, cv = open_fmu(f"{fmu_dir}/{controller}.fmu", "controller")
    fmus = (S, D, P, C)
    for f in fmus:
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
    S.setString([sv["schedule"]], [schedule])
    D.setString([dv["pulses"]], [pulses])
    P.setInteger([pv["seed"]], [int(seed)])
    C.setReal([cv["u_start_" + v] for v in VOLTS], list(u_start))
    for f in fmus:
        f.exitInitializationMode()
    out = {"y": [P.getReal([pv[a] for a in ANGLES])], "u": [C.getReal([cv[v] for v in VOLTS])]}
    n = int(round(stop / h))
    for k in range(n):
        t = k * h
        S.doStep(t, h)
        D.doStep(t, h)
        P.setReal([pv[v] for v in VOLTS], C.getReal([cv[v] for v in VOLTS]))
        P.setReal([pv["d" + v] for v in VOLTS], D.getReal([dv["d" + v] for v in VOLTS]))
        P.doStep(t, h)
        C.setReal([cv[a] for a in ANGLES], P.getReal([pv[a] for a in ANGLES]))
        C.setReal([cv[r] for r in REFS], S.getReal([sv[r] for r in REFS]))
        C.doStep(t, h)
        out["y"].append(P.getReal([pv[a] for a in ANGLES]))
        out["u"].append(C.getReal([cv[v] for v in VOLTS]))
    for f in fmus:
        f.terminate()
        f.freeInstance()
    return out


if __name__ == "__main__":
    a = sys.argv[1:]
    u0 = tuple(float(v) for v in a[5:9]) if len(a) >= 9 else (0.0, 0.0, 0.0, 0.0)
    print(json.dumps(run(a[0], a[1], a[2], int(a[3]), float(a[4]), u0)))
