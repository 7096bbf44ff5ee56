"""Sampled controllers take any whole multiple of their sample period (DESIGN section 11).

A doStep of ``n Ts`` (within 1e-9 relative) runs ``n`` samples on the inputs held over
the step, as a fixed-step controller exported from Simulink does; a step that is neither
``<= Ts`` nor a multiple is refused with a message naming both numbers. Checked in every
flavour (pythonfmu, native FMI 2.0, native FMI 3.0) against the same controller stepped
``n`` times at ``Ts`` with the same inputs: the outputs must be identical (same samples,
same arithmetic), and the flavours must give the same refusal text.
"""
from __future__ import annotations

from pathlib import Path

import pytest
from fmpy import extract

from helpers.fmi import FmuInstance

#: controller -> (sample period, the inputs set before each step)
TESTBED_IN = {"pitch": 25.0, "roll": 18.0, "yaw": 2.0, "pitch_ref": 27.0, "roll_ref": 22.0, "yaw_ref": 5.0}
QUAD6_IN = {"x_meas": 0.1, "y_meas": -0.2, "z_meas": 0.9, "psi_meas": 0.05, "x_ref": 0.5, "y_ref": 0.3,
            "z_ref": 1.2, "psi_ref": 0.1}
CONTROLLERS = {"PhysicalLQR": (0.1, TESTBED_IN), "GainScheduledARX": (0.1, TESTBED_IN),
               "RBFARXLQR": (0.1, TESTBED_IN), "LQG": (0.1, TESTBED_IN),
               "Quad6LQR": (0.01, QUAD6_IN), "Quad6LQG": (0.01, QUAD6_IN)}
FLAVOURS = ("pythonfmu", "native", "fmi3")


def _folder(fmu_dir: Path, flavour: str) -> Path:
    return fmu_dir if flavour == "pythonfmu" else fmu_dir / flavour


def _controller(fmu: Path, unzipdir: str, name: str) -> FmuInstance:
    """One controller instance, initialised at t = 0; its messages in ``.log``."""
    inst = FmuInstance(fmu, name, unzipdir=unzipdir, logging_on=False)
    inst.f.exitInitializationMode()
    return inst


@pytest.mark.parametrize("flavour", FLAVOURS)
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_step_of_n_periods_equals_n_steps_of_one(fmu_dir, tmp_path, name, flavour):
    fmu = _folder(fmu_dir, flavour) / f"{name}.fmu"
    if not fmu.is_file():
        pytest.fail(f"{fmu} was not built")
    Ts, inputs = CONTROLLERS[name]
    unz = extract(str(fmu), str(tmp_path / "u"))
    one, many = _controller(fmu, unz, "one"), _controller(fmu, unz, "many")
    try:
        t = 0.0
        for k, n in enumerate((3, 1, 5, 2)):  # mixed multiples, inputs changing between steps
            u = {key: val + 0.3 * k for key, val in inputs.items()}
            one.put(u, u.values())
            one.step(t, n * Ts)
            for j in range(n):
                many.put(u, u.values())
                many.step(t + j * Ts, Ts)
            t += n * Ts
            assert one.get(one.outputs) == many.get(many.outputs), f"{name} ({flavour}) after a step of {n} x Ts"
        assert any(abs(x) > 1e-9 for x in one.get(one.outputs))  # the controller really commanded something
    finally:
        one.close()
        many.close()


@pytest.mark.parametrize("case", ["not a multiple", "too many samples"])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_step_not_a_multiple_is_refused_alike(fmu_dir, tmp_path, name, case):
    from fmpy.fmi1 import FMICallException

    from fmu_support.shell import MAX_SAMPLES_PER_STEP

    Ts, inputs = CONTROLLERS[name]
    if case == "not a multiple":
        h = 2.5 * Ts
        expected = (f"communication step {h!r} s is not a whole multiple of the sample period Ts = {Ts!r} s "
                    f"(h / Ts = {h / Ts!r})")
    else:  # a multiple, but a step that would block the host
        n = 2 * MAX_SAMPLES_PER_STEP
        h = n * Ts
        expected = (f"communication step {h!r} s would run {n} samples of Ts = {Ts!r} s, more than "
                    f"{MAX_SAMPLES_PER_STEP} in one step")
    for flavour in FLAVOURS:
        fmu = _folder(fmu_dir, flavour) / f"{name}.fmu"
        inst = _controller(fmu, extract(str(fmu), str(tmp_path / flavour)), f"bad_{flavour}_{name}_{len(case)}")
        inst.put(inputs, inputs.values())
        with pytest.raises(FMICallException):
            inst.step(0.0, h)
        text = " | ".join(str(m) for _, m in inst.log)
        assert expected in text, f"{name} ({flavour}): {text}"
        inst.f.freeInstance()
