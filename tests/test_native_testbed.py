"""Native (C) QuadrotorTestbed, Setpoints and Disturbance against their Python cores.

Each C model (native/models/<Model>.c with native/common/*.c) is compiled into a test
library and driven through ctypes (tests/helpers/native_model.py), side by side with the
pythonfmu shell of the same FMU instantiated in-process, on seeded random inputs and
parameter sets (noise and turbulence on, params_json overrides, stops hit, saturation):
the outputs must agree to 1e-9 (they are in fact bit-identical; the largest difference
seen is printed). Bad params_json and bad schedules give the same messages; plant
divergence is an error, never a NaN output. Then the same through the built FMUs
(fmus/native/*.fmu vs fmus/*.fmu) with fmpy, and the shipped closed loop with a native
plant, setpoints and disturbance against the all-pythonfmu run.
"""
from __future__ import annotations

import json
import math
import random

import numpy as np
import pytest

from helpers.native_model import NativeModel, build_native_model, python_shell, shell_log

PLANT_FIELDS = [(n, "Real") for n in ("Vf", "Vr", "Vl", "Vb", "dVf", "dVr", "dVl", "dVb", "pitch", "roll", "yaw",
                                       "pitch_true", "roll_true", "yaw_true", "stop_contact")] + \
    [("seed", "Integer")] + [(n, "Real") for n in ("pitch0", "roll0", "yaw0", "noise_std", "quantization",
                                                   "turbulence_rms", "Vmax")] + [("params_json", "String")]
SETPOINT_FIELDS = [(n, "Real") for n in ("pitch_ref", "roll_ref", "yaw_ref")] + [("schedule", "String")] + \
    [(f"{a}_{k}", "Real") for a in ("pitch", "roll", "yaw") for k in ("amplitude", "period", "phase")]
DISTURBANCE_FIELDS = [(n, "Real") for n in ("dVf", "dVr", "dVl", "dVb")] + [("pulses", "String"), ("noise_std", "Real"),
                                                                            ("noise_seed", "Integer"),
                                                                            ("noise_period", "Real")]
PLANT_OUT = ("pitch", "roll", "yaw", "pitch_true", "roll_true", "yaw_true", "stop_contact")
V_NAMES = ("Vf", "Vr", "Vl", "Vb")
WORST: dict[str, float] = {}


@pytest.fixture(scope="module")
def libs(tmp_path_factory):
    d = tmp_path_factory.mktemp("native_models")
    return {"QuadrotorTestbed": build_native_model("QuadrotorTestbed", PLANT_FIELDS, d),
            "Setpoints": build_native_model("Setpoints", SETPOINT_FIELDS, d),
            "Disturbance": build_native_model("Disturbance", DISTURBANCE_FIELDS, d)}


FIELDS = {"QuadrotorTestbed": PLANT_FIELDS, "Setpoints": SETPOINT_FIELDS, "Disturbance": DISTURBANCE_FIELDS}


class Pair:
    """The C model and the Python shell of one FMU, given the same parameters and inputs."""

    def __init__(self, libs, model, params, t0=0.0):
        self.c = NativeModel(libs[model], FIELDS[model])
        self.py = python_shell(model)
        self.py.setup_experiment(t0)
        for k, v in params.items():
            self.c.set(k, v)
            setattr(self.py, k, v)
        self.rc = self.c.initialize(t0)
        self.py.enter_initialization_mode()
        self.py.exit_initialization_mode()
        self.py_failed = any(m.status >= 3 for m in self.py.log_queue)

    def set(self, name, value):
        self.c.set(name, value)
        setattr(self.py, name, value)

    def step(self, t, h):
        rc = self.c.step(t, h)
        ok = self.py.do_step(t, h)
        return rc, ok

    def diff(self, names):
        return max(abs(self.c.get(n) - getattr(self.py, n)) for n in names)


# ---------------------------------------------------------------------- the plant
def _random_params(rng: random.Random) -> tuple[dict, dict]:
    """FMU parameters and params_json overrides that switch effects on and off."""
    o: dict = {}
    if rng.random() < 0.25:
        o["thrust_law"] = "linear"
        o["V_bias"] = rng.choice([0.0, 6.0])
    if rng.random() < 0.3:
        o["tau_motor"] = rng.choice([0.0, rng.uniform(0.01, 0.1)])
    if rng.random() < 0.3:
        o["coulomb_width"] = rng.choice([0.0, rng.uniform(0.005, 0.05)])
    if rng.random() < 0.3:
        o["body_gyro"] = False
    if rng.random() < 0.3:
        o["h_rotor"] = rng.choice([0.0, rng.uniform(0.0, 5e-3)])
    if rng.random() < 0.3:
        o.update(Jxy=0.0, Jxz=0.0, Jyz=0.0)
    elif rng.random() < 0.5:
        o.update(Jxy=rng.uniform(-0.005, 0.005), Jxz=rng.uniform(-0.005, 0.005), Jyz=rng.uniform(-0.005, 0.005))
    if rng.random() < 0.3:
        o.update(cg_x=0.0, cg_y=0.0, cg_z=0.0)
    if rng.random() < 0.5:  # narrow stops: hit often
        o["pitch_stops_deg"] = [rng.uniform(5, 15), rng.uniform(28, 40)]
        o["roll_stops_deg"] = [rng.uniform(5, 15), rng.uniform(25, 35)]
        o["yaw_stops_deg"] = [rng.uniform(-40, -10), rng.uniform(10, 40)]
    if rng.random() < 0.5:
        o["reverse_ratio"] = rng.uniform(0.0, 1.0)
        o["kappa"] = rng.uniform(0.0, 0.1)
        o["v_deadzone"] = rng.choice([0.0, rng.uniform(0.2, 2.0)])
    if rng.random() < 0.4:
        o["max_substep"] = rng.uniform(0.004, 0.02)
        o["turbulence_tau"] = rng.choice([0.0, rng.uniform(0.1, 2.0)])
    if rng.random() < 0.3:  # start beyond a stop (the plant starts resting on it)
        o["pitch_stops_deg"] = [rng.uniform(15, 21), rng.uniform(23, 30)]
    fmu = {"seed": rng.randrange(-2 ** 31, 2 ** 31), "noise_std": rng.choice([0.0, 0.02, rng.uniform(0, 0.2)]),
           "quantization": rng.choice([0.0, 360.0 / 4096.0, rng.uniform(0.01, 0.3)]),
           "turbulence_rms": rng.choice([0.0, 0.3, rng.uniform(0, 1.5)]), "Vmax": rng.uniform(8.0, 24.0),
           "pitch0": rng.uniform(10, 34), "roll0": rng.uniform(10, 30), "yaw0": rng.uniform(-20, 20),
           "params_json": json.dumps(o) if o or rng.random() < 0.5 else ""}
    return fmu, o


@pytest.mark.parametrize("case", range(12))
def test_native_plant_equals_the_python_core_on_random_inputs_and_parameters(libs, case):
    rng = random.Random(1000 + case)
    fmu, _ = _random_params(rng)
    t0 = rng.choice([0.0, 0.0, 3.7])
    pair = Pair(libs, "QuadrotorTestbed", fmu, t0)
    assert pair.rc == 0 and not pair.py_failed, (pair.c.log(), shell_log(pair.py))
    worst = pair.diff(PLANT_OUT)
    hit = saturated = 0
    t = t0
    V = [0.0, 0.0, 0.0, 4.0]
    for k in range(250):
        # a random walk of the commands with bursts beyond Vmax (saturation) and pulses on dV
        V = [0.8 * v + rng.gauss(0.0, 4.0) for v in V]
        if rng.random() < 0.1:
            V[rng.randrange(4)] = rng.choice([-1, 1]) * rng.uniform(25.0, 60.0)
        saturated += any(abs(v) > fmu["Vmax"] for v in V)
        for n, v in zip(V_NAMES, V):
            pair.set(n, v)
        for n in V_NAMES:
            pair.set("d" + n, rng.gauss(0.0, 2.0) if rng.random() < 0.2 else 0.0)
        h = 0.1 if rng.random() < 0.8 else rng.choice([0.05, 0.013, 0.2, 0.31])
        rc, ok = pair.step(t, h)
        if rc != 0 or not ok:  # a parameter set may diverge: then both, with the same message
            assert rc == 3 and not ok and pair.c.log().strip() in shell_log(pair.py)
            print(f"case {case} diverged at step {k}: {pair.c.log().strip()}")
            break
        t += h
        worst = max(worst, pair.diff(PLANT_OUT))
        hit += pair.c.get("stop_contact") == 1.0
    WORST["plant"] = max(WORST.get("plant", 0.0), worst)
    print(f"case {case}: largest |C - Python| over 250 steps: {worst:.3g} (stop contact in {hit} steps, "
          f"saturated commands in {saturated})")
    assert worst <= 1e-9
    if case == 0:
        assert hit > 0 and saturated > 0


def test_native_plant_state_copy_replays_the_same_future(libs):
    """ModelData is the whole instance: a memcpy saved mid-run replays the identical future."""
    m = NativeModel(libs["QuadrotorTestbed"], PLANT_FIELDS)
    m.set("seed", 9)
    assert m.initialize() == 0
    rng = random.Random(3)
    inputs = [[rng.gauss(0, 5) for _ in range(4)] for _ in range(60)]

    def run(seq, k0):
        out = []
        for k, V in enumerate(seq):
            for n, v in zip(V_NAMES, V):
                m.set(n, v)
            assert m.step((k0 + k) * 0.1, 0.1) == 0
            out.append([m.get(n) for n in PLANT_OUT])
        return out

    run(inputs[:20], 0)
    saved = m.save()
    first = run(inputs[20:], 20)
    m.restore(saved)
    assert run(inputs[20:], 20) == first


def _core_message(pylog: str) -> str:
    """The ModelError text of a Python shell's error log: after 'initialization failed: ' (and an
    exception name 'ModelError: ', if the shell prints one), before any traceback."""
    assert "ModelError: " in pylog or "initialization failed: " in pylog, pylog
    text = pylog.split("ModelError: ", 1)[1] if "ModelError: " in pylog else pylog.split("initialization failed: ", 1)[1]
    return text.split("\nTraceback", 1)[0].strip()


BAD_PARAMS = [
    '{"bogus": 1, "alpha": 2, "bogus": 3}',
    '{"Jp": -1}',
    '{"Jp": 0, "mass": -2.5, "tau_motor": -1e-3, "noise_std_deg": -0.1}',
    '{"Jp": 1e999}',
    '{"Jp": "heavy"}',
    '{"thrust_law": "cubic"}',
    '{"thrust_law": "caf\\u00e9 it\'s \\u20ac\\ud83d\\ude00"}',
    '{"thrust_law": 3, "body_gyro": 1, "Lf": null, "Lb": [1], "g": {"a": 1}}',
    '{"pitch_stops_deg": [44, 0]}',
    '{"roll_stops_deg": [1]}',
    '{"yaw_stops_deg": [1, true]}',
    '{"V_bias": 0.0}',
    '{"yaw_ref_voltage": -4, "kf_yaw": 0}',
    '{"V_bias": 1e-300}',
    '{"v_deadzone": 1e10}',
    '{"Jxy": 0.1}',
    '{"Jxz": 0.07, "Jyz": 0.08}',
    '{"reverse_ratio": -1.0, "Vmax": 0}',
    '{"max_substep": 0, "turbulence_tau": -0.5, "quantization_deg": -1}',
    '{"Jp": 1, "Jp": -1}',
    '{"v_deadzone_yaw": 1e300}',
    '{"thrust_law": "linear", "V_bias": 0.0, "yaw_ref_voltage": 0.0}',
]


@pytest.mark.parametrize("text", BAD_PARAMS)
def test_bad_params_json_gives_the_python_message(libs, text):
    pair = Pair(libs, "QuadrotorTestbed", {"params_json": text})
    if not pair.py_failed:  # a valid one (the linear law needs no bias): both accept it
        assert pair.rc == 0, pair.c.log()
        return
    expected = _core_message(shell_log(pair.py))
    assert pair.rc == 3
    assert pair.c.log().strip() == expected
    # and stepping the failed instance is refused by both
    rc, ok = pair.step(0.0, 0.1)
    assert rc == 3 and not ok
    assert "plant not initialised (initialization failed earlier)" in pair.c.log()
    # the shell refuses it itself (its FMI state machine, as the native layer would) or its core does
    assert ("plant not initialised (initialization failed earlier)" in shell_log(pair.py)
            or "fmi2DoStep called in the wrong state" in shell_log(pair.py))


def test_bad_fmu_parameters_give_the_python_message(libs):
    """Values the FMI layer would refuse already (below min): the model refuses them too, by the same text."""
    for params in ({"noise_std": -1.0}, {"Vmax": 0.0, "quantization": -0.5}, {"turbulence_rms": math.nan}):
        pair = Pair(libs, "QuadrotorTestbed", params)
        assert pair.py_failed and pair.rc == 3
        assert pair.c.log().strip() == _core_message(shell_log(pair.py))


@pytest.mark.parametrize("text", ["{oops", "[1, 2]", '"text"', '{"Jp": NaN}', '{"Jp": Infinity}', "{} x", "{'a': 1}"])
def test_invalid_json_is_refused_by_both(libs, text):
    """JSON syntax errors: the same first words (the detail comes from each parser)."""
    pair = Pair(libs, "QuadrotorTestbed", {"params_json": text})
    assert pair.py_failed and pair.rc == 3
    py_msg, c_msg = _core_message(shell_log(pair.py)), pair.c.log().strip()
    if text.startswith("[") or text.startswith('"'):
        assert c_msg == py_msg == "parameter params_json must be a JSON object"
    else:
        assert py_msg.startswith("parameter params_json is not valid JSON: ")
        assert c_msg.startswith("parameter params_json is not valid JSON: JSON: ")


def test_blank_params_json_and_defaults_agree(libs):
    pair = Pair(libs, "QuadrotorTestbed", {"params_json": " \t\n\r ", "seed": 4})
    assert pair.rc == 0 and not pair.py_failed
    for k in range(30):
        pair.set("Vb", 4.9)
        pair.step(k * 0.1, 0.1)
        assert pair.diff(PLANT_OUT) == 0.0


def _diverge(pair):
    for k in range(400):
        pair.set("Vf", 24.0 if (k // 7) % 2 else -24.0)
        rc, ok = pair.step(k * 0.1, 0.1)
        if rc != 0 or not ok:
            return k, rc, ok
    return None, 0, True


def test_divergence_is_an_error_with_the_python_message_never_a_nan_output(libs):
    """Negative viscous friction pumps energy in until the state overflows (no stops: 1e999 is an
    infinite stop in both JSON readers; rigid stops would hold the state finite)."""
    inf_stops = "[-1e999, 1e999]"
    pj = ('{"b_pitch": -50.0, "b_roll": -50.0, "b_yaw": -50.0, '
          f'"pitch_stops_deg": {inf_stops}, "roll_stops_deg": {inf_stops}, "yaw_stops_deg": {inf_stops}}}')
    pair = Pair(libs, "QuadrotorTestbed", {"params_json": pj})
    assert pair.rc == 0 and not pair.py_failed
    k, rc, ok = _diverge(pair)
    assert k is not None, "the plant did not diverge"
    assert rc == 3 and not ok
    c_msg = pair.c.log().strip()
    assert "is not finite at t = " in c_msg
    assert c_msg in shell_log(pair.py)
    for n in PLANT_OUT:  # outputs keep the last finite values
        assert math.isfinite(pair.c.get(n)) and pair.c.get(n) == getattr(pair.py, n)
    print(f"diverged at step {k}: {c_msg}")


def test_absurd_noise_is_an_error_not_an_infinite_output(libs):
    pair = Pair(libs, "QuadrotorTestbed", {"noise_std": 1e308, "quantization": 0.0, "seed": 1})
    if pair.rc == 0:  # the first draw may be small: step until a measurement overflows
        for k in range(50):
            rc, ok = pair.step(k * 0.1, 0.1)
            if rc:
                break
        assert rc == 3 and not ok
    assert pair.c.log().strip() in shell_log(pair.py)
    assert "measured " in pair.c.log() and "is not finite" in pair.c.log()
    q = Pair(libs, "QuadrotorTestbed", {"quantization": 1e-320})
    assert q.rc == 3 and q.py_failed and "measured pitch" in q.c.log()
    assert q.c.log().strip() == _core_message(shell_log(q.py))


def test_bad_step_sizes_are_refused_with_the_python_message(libs):
    """The core's own refusals (the FMI layers and the shell refuse h <= 0 or non-finite first)."""
    from plant_model.params import TestbedParams
    from plant_model.testbed import TestbedPlant

    for h in (0.0, -0.1, math.inf, math.nan, 1e5):
        m = NativeModel(libs["QuadrotorTestbed"], PLANT_FIELDS)
        assert m.initialize() == 0
        assert m.step(0.0, h) == 3
        with pytest.raises(ValueError) as exc:
            TestbedPlant(TestbedParams()).step([0.0] * 4, [0.0] * 4, h)
        assert m.log().strip() == str(exc.value)
    pair = Pair(libs, "QuadrotorTestbed", {})  # through the shell: h = 1e5 reaches the core
    rc, ok = pair.step(0.0, 1e5)
    assert rc == 3 and not ok and pair.c.log().strip() in shell_log(pair.py)


# ---------------------------------------------------------------------- signals
def _random_schedule(rng, width, n):
    rows, t = [], rng.uniform(-1, 1)
    for _ in range(n):
        if width == 4:
            rows.append([t, rng.uniform(2, 42), rng.uniform(5, 35), rng.uniform(-30, 30)])
            t += rng.choice([0.1, 0.35, 1.0, rng.uniform(0.01, 5)])
        else:
            rows.append([rng.uniform(-1, 20), rng.choice([0.1, 0.5, rng.uniform(0.01, 5)])]
                        + [rng.choice([0.0, rng.uniform(-20, 20)]) for _ in range(4)])
    seps = [";", "; ", "\n", " ;\n ;"]
    fmt = [lambda v: repr(v), lambda v: f"{v:.3f}", lambda v: f"{v:.6e}", lambda v: f"{v:g}"]
    return rng.choice(seps).join(rng.choice([" ", ", ", "\t", " ,"]).join(rng.choice(fmt)(v) for v in r)
                                 for r in rows)


@pytest.mark.parametrize("case", range(8))
def test_native_setpoints_equal_the_python_core(libs, case):
    rng = random.Random(2000 + case)
    params = {"schedule": _random_schedule(rng, 4, rng.randrange(1, 25))}
    for a in ("pitch", "roll", "yaw"):
        if rng.random() < 0.6:
            params.update({f"{a}_amplitude": rng.uniform(-5, 5), f"{a}_period": rng.choice([0.0, rng.uniform(0.5, 20)]),
                           f"{a}_phase": rng.uniform(-3, 3)})
    t0 = rng.choice([0.0, 1.3])
    pair = Pair(libs, "Setpoints", params, t0)
    assert pair.rc == 0 and not pair.py_failed, (pair.c.log(), shell_log(pair.py))
    names = ("pitch_ref", "roll_ref", "yaw_ref")
    worst, t = pair.diff(names), t0
    for _ in range(400):
        h = rng.choice([0.1, 0.1, 0.01, 0.25])
        rc, ok = pair.step(t, h)
        assert rc == 0 and ok
        t += h
        worst = max(worst, pair.diff(names))
    WORST["setpoints"] = max(WORST.get("setpoints", 0.0), worst)
    assert worst <= 1e-9


@pytest.mark.parametrize("case", range(8))
def test_native_disturbance_equals_the_python_core(libs, case):
    rng = random.Random(3000 + case)
    params = {"pulses": _random_schedule(rng, 6, rng.randrange(0, 12)) if case else "",
              "noise_std": rng.choice([0.0, 0.3, rng.uniform(0, 3)]), "noise_seed": rng.randrange(-2 ** 31, 2 ** 31),
              "noise_period": rng.choice([0.1, 0.05, rng.uniform(0.01, 1.0)])}
    t0 = rng.choice([0.0, -0.35, 2.0])
    pair = Pair(libs, "Disturbance", params, t0)
    assert pair.rc == 0 and not pair.py_failed, (pair.c.log(), shell_log(pair.py))
    names = ("dVf", "dVr", "dVl", "dVb")
    worst, t = pair.diff(names), t0
    for _ in range(400):
        h = rng.choice([0.1, 0.1, 0.03, 0.2])
        rc, ok = pair.step(t, h)
        assert rc == 0 and ok
        t += h
        worst = max(worst, pair.diff(names))
    WORST["disturbance"] = max(WORST.get("disturbance", 0.0), worst)
    assert worst <= 1e-9


def test_disturbance_noise_index_beyond_2_64_matches_python(libs):
    """The counter k = floor(t / T) is taken modulo 2**64 in both languages."""
    for t in (1e19, 3.3e19, 1e25, 1e300):
        pair = Pair(libs, "Disturbance", {"noise_std": 1.0, "noise_seed": 5, "noise_period": 1.0}, t)
        assert pair.rc == 0
        assert pair.diff(("dVf", "dVr", "dVl", "dVb")) == 0.0


BAD_SCHEDULES = [
    "0 22 20", "0 22 20 0; 0 30 25 10", "0 22 x 0", "0 22 nan 0", "", " ; \n ;", ",,,", "0 22 20 0;; 5 1 2",
    "0 22 20 0; 5 3\u00e9 1 1", "0 1_0 2 3", "0 0x10 2 3", "0 \u0661 2 3", "0 1e999 2 3", "0 -inf 2 3",
    "0 'a' 2 3", "0 \"a' 2 3", "0 a\\b 2 3", "0 22 20 0 1", "1 2 3 4; 0.5 1 1 1", "0 1.5.2 2 3", "0 +.5e-3 .5 5.",
    "0 . 2 3", "0 e5 2 3", "0 1e 2 3", "0\xa022 20 0", "0 22 20 0\x0b", "0 \U0001f600 1 2", "0\x1f1 2 3 4",
]


@pytest.mark.parametrize("text", BAD_SCHEDULES)
def test_bad_setpoint_schedules_give_the_python_message(libs, text):
    pair = Pair(libs, "Setpoints", {"schedule": text})
    if not pair.py_failed:  # a valid one (e.g. '+.5e-3 .5 5.'): both accept it, same values
        assert pair.rc == 0 and pair.diff(("pitch_ref", "roll_ref", "yaw_ref")) == 0.0
        return
    assert pair.rc == 3
    assert pair.c.log().strip() == _core_message(shell_log(pair.py))
    rc, ok = pair.step(0.0, 0.1)
    assert rc == 3 and not ok
    assert pair.c.log().strip().endswith("not initialised (parameter schedule was invalid)")


@pytest.mark.parametrize("text", ["1 -1 0 0 0 0", "1 0 0 0 0 0", "1 1 0 0 0", "0 1 2 3 4 q", "1 1 1 1 1 inf",
                                  "0 1 0 0 0 0; 2 1 0 0 0 0 0", "\t0,1,2,3,4,5;\n\n1 0 1 1 1 1"])
def test_bad_pulses_give_the_python_message(libs, text):
    pair = Pair(libs, "Disturbance", {"pulses": text})
    assert pair.py_failed and pair.rc == 3
    assert pair.c.log().strip() == _core_message(shell_log(pair.py))


def test_bad_sine_and_noise_parameters_give_the_python_message(libs):
    for params in ({"pitch_period": -1.0}, {"roll_amplitude": math.inf}, {"yaw_phase": math.nan, "yaw_period": -2.0}):
        pair = Pair(libs, "Setpoints", params)
        assert pair.py_failed and pair.rc == 3
        assert pair.c.log().strip() == _core_message(shell_log(pair.py))
    for params in ({"noise_std": -0.5}, {"noise_period": 0.0}, {"noise_std": math.nan}):
        pair = Pair(libs, "Disturbance", params)
        assert pair.py_failed and pair.rc == 3
        assert pair.c.log().strip() == _core_message(shell_log(pair.py))


def test_python_repr_and_ascii_helpers(libs, tmp_path):
    """qf_repr_double == repr(float) and qf_ascii_repr == ascii(str), on many values."""
    import ctypes

    from fmu_support.native_build import compile_native_library
    from helpers.native_model import NATIVE

    acc = tmp_path / "acc.c"
    acc.write_text('#include "schedule.h"\n#define E __attribute__((visibility("default")))\n'
                   "E void r(double x, char *o) { qf_repr_double(x, o, 64); }\n"
                   "E void a(const char *s, size_t n, char *o) { qf_ascii_repr(s, n, o, 4096); }\n")
    so = compile_native_library([acc, NATIVE / "common" / "schedule.c", NATIVE / "common" / "qf_repr.c"], tmp_path / "h.so",
                                [NATIVE / "common"])
    lib = ctypes.CDLL(str(so))
    lib.r.argtypes = [ctypes.c_double, ctypes.c_char_p]
    lib.a.argtypes = [ctypes.c_char_p, ctypes.c_size_t, ctypes.c_char_p]
    out = ctypes.create_string_buffer(4096)
    rng = np.random.default_rng(0)
    vals = [0.0, -0.0, 1.0, 0.1, 1e16, 1e15, 123456789012345678.0, 1e-4, 1e-5, 5e-324, 1.7976931348623157e308,
            math.inf, -math.inf, math.nan, 2.5, 1 / 3, 2.0 ** 60, 2.0 ** -30, 9.999999999999999e15]
    vals += list(rng.standard_normal(300) * 10.0 ** rng.integers(-30, 30, 300))
    vals += list(rng.integers(-10 ** 6, 10 ** 6, 100) / 8.0)
    vals += [float(np.frombuffer(rng.bytes(8), dtype=np.float64)[0]) for _ in range(300)]
    for v in vals:
        lib.r(v, out)
        assert out.value.decode() == repr(float(v)), v
    for s in ["abc", "it's", 'say "hi"', "both ' and \"", "tab\there", "caf\u00e9", "\u20ac\U0001f600", "\x00\x1f\x7f",
              "back\\slash", "\xa0\x85"]:
        raw = s.encode("utf-8")
        lib.a(raw, len(raw), out)
        assert out.value.decode() == ascii(s), s


def test_report_the_largest_difference():
    """(Runs last in this module: prints the largest |C - Python| seen by the equality tests.)"""
    print("largest |C - Python| seen: " + ", ".join(f"{k} {v:.3g}" for k, v in sorted(WORST.items())))
    assert all(v <= 1e-9 for v in WORST.values())


# ---------------------------------------------------------------------- through the FMUs (fmpy)
@pytest.fixture(scope="module")
def built(fmu_dir):
    """Every FMU of build_fmus.py in all flavours (tests/conftest.py); read-only."""
    return fmu_dir


def _open_fmu(path, name):
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave
    from fmpy.fmi3 import FMU3Slave

    md = read_model_description(str(path))
    cls = FMU3Slave if md.fmiVersion.startswith("3") else FMU2Slave
    f = cls(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier=md.coSimulation.modelIdentifier,
            instanceName=name)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    if cls is FMU3Slave:
        f.instantiate()
        f.enterInitializationMode(startTime=0.0)
        f.setReal = f.setFloat64
        f.getReal = f.getFloat64
        f.setInteger = f.setInt32
    else:
        f.instantiate()
        f.setupExperiment(startTime=0.0)
        f.enterInitializationMode()
    return f, vr


@pytest.mark.parametrize("flavour", ["native", "fmi3"])
def test_native_plant_fmu_equals_the_pythonfmu_plant_fmu(built, flavour):
    """Same parameters and the same inputs each step: identical outputs over 300 steps."""
    rng = random.Random(77)
    fmus = [_open_fmu(built / "QuadrotorTestbed.fmu", "py"), _open_fmu(built / flavour / "QuadrotorTestbed.fmu", "c")]
    pj = json.dumps({"tau_motor": 0.05, "Jxy": 0.003, "pitch_stops_deg": [10.0, 34.0], "reverse_ratio": 0.5})
    for f, vr in fmus:
        f.setInteger([vr["seed"]], [12345])
        f.setReal([vr["turbulence_rms"], vr["noise_std"]], [0.6, 0.05])
        f.setString([vr["params_json"]], [pj])
        f.exitInitializationMode()
    outs = list(PLANT_OUT)
    worst = 0.0
    for k in range(300):
        V = [rng.gauss(0, 8) for _ in range(4)] + [rng.gauss(0, 1) for _ in range(4)]
        res = []
        for f, vr in fmus:
            f.setReal([vr[n] for n in V_NAMES + tuple("d" + n for n in V_NAMES)], V)
            f.doStep(k * 0.1, 0.1)
            res.append(f.getReal([vr[n] for n in outs]))
        worst = max(worst, float(np.max(np.abs(np.subtract(res[0], res[1])))))
    for f, _ in fmus:
        f.terminate()
        f.freeInstance()
    WORST[f"plant FMU ({flavour})"] = worst
    assert worst <= 1e-9


def test_native_signal_fmus_equal_the_pythonfmu_ones(built):
    cases = [("Setpoints", {"schedule": "0 22 20 0; 3 30 25 10; 8 22 20 0"},
              {"pitch_amplitude": 2.0, "pitch_period": 7.0}, ("pitch_ref", "roll_ref", "yaw_ref")),
             ("Disturbance", {"pulses": "5 1 20 0 0 0; 5.5 2 0 -3 1 0"}, {"noise_std": 0.4, "noise_period": 0.2},
              ("dVf", "dVr", "dVl", "dVb"))]
    for name, strings, reals, outs in cases:
        fmus = [_open_fmu(built / f"{name}.fmu", "py"), _open_fmu(built / "native" / f"{name}.fmu", "c")]
        for f, vr in fmus:
            for k, v in strings.items():
                f.setString([vr[k]], [v])
            f.setReal([vr[k] for k in reals], list(reals.values()))
            if name == "Disturbance":
                f.setInteger([vr["noise_seed"]], [-7])
            f.exitInitializationMode()
        for k in range(150):
            res = []
            for f, vr in fmus:
                f.doStep(k * 0.1, 0.1)
                res.append(f.getReal([vr[n] for n in outs]))
            assert res[0] == res[1], (name, k)
        for f, _ in fmus:
            f.terminate()
            f.freeInstance()


@pytest.mark.parametrize("flavour", ["native", "fmi3"])
def test_native_plant_fmu_state_replays_the_same_future(built, flavour):
    """get/set and serialized FMU state of the native plant (integrator, turbulence, both generator
    streams) replay the identical future, and equal the pythonfmu plant's future."""
    fmus = {"c": _open_fmu(built / flavour / "QuadrotorTestbed.fmu", "c"),
            "py": _open_fmu(built / "QuadrotorTestbed.fmu", "py")}
    for f, vr in fmus.values():
        f.setInteger([vr["seed"]], [31])
        f.exitInitializationMode()
    f, vr = fmus["c"]
    rng = random.Random(5)
    u = [[rng.gauss(0, 6) for _ in range(4)] for _ in range(80)]

    def run(fmu, vr, k0, k1):
        out = []
        for k in range(k0, k1):
            fmu.setReal([vr[n] for n in V_NAMES], u[k])
            fmu.doStep(k * 0.1, 0.1)
            out.append(fmu.getReal([vr[n] for n in PLANT_OUT]))
        return out

    if flavour == "native":
        get, put, ser, deser = f.getFMUstate, f.setFMUstate, f.serializeFMUstate, f.deSerializeFMUstate
    else:
        get, put, ser, deser = f.getFMUState, f.setFMUState, f.serializeFMUState, f.deserializeFMUState
    run(f, vr, 0, 30)
    state = get()
    blob = ser(state)
    first = run(f, vr, 30, 80)
    put(state)
    second = run(f, vr, 30, 80)
    put(deser(blob))
    third = run(f, vr, 30, 80)
    assert first == second == third
    fp, vrp = fmus["py"]
    run(fp, vrp, 0, 30)
    assert run(fp, vrp, 30, 80) == first
    for f, _ in fmus.values():
        f.terminate()
        f.freeInstance()


def test_native_fmu_reports_a_bad_params_json_with_the_python_text(built):
    from fmpy.fmi1 import FMICallException

    from helpers.fmi import LOG_SINKS, fmi_callbacks
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    path = built / "native" / "QuadrotorTestbed.fmu"
    md = read_model_description(str(path))
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(str(path)), modelIdentifier="QuadrotorTestbed",
                  instanceName="native_bad")
    f.instantiate(callbacks=fmi_callbacks("native_bad"), loggingOn=True)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    f.setString([vr["params_json"]], ['{"V_bias": 0.0, "bogus": 1}'])
    with pytest.raises(FMICallException):
        f.exitInitializationMode()
    text = "\n".join(m for _, m in LOG_SINKS["native_bad"])
    assert "unknown TestbedParams fields: bogus" in text and "QuadrotorTestbed/native_bad" in text
    f.freeInstance()


def test_native_plant_fmu_ships_its_generated_parameter_code(built):
    """sources/QuadrotorTestbed_params.h (the parameter code generated from plant_model/params.py)
    is in both native flavours, as the generator writes it."""
    import zipfile

    from fmu_support.native_codegen import model_generated_sources

    want = model_generated_sources("QuadrotorTestbed")["QuadrotorTestbed_params.h"]
    for flavour in ("native", "fmi3"):
        with zipfile.ZipFile(built / flavour / "QuadrotorTestbed.fmu") as z:
            assert z.read("sources/QuadrotorTestbed_params.h").decode() == want, flavour
            assert "QuadrotorTestbed_params.h" not in z.read("modelDescription.xml").decode()  # a header, no SourceFile


@pytest.mark.parametrize("algorithm", ["gauss-seidel", "jacobi"])
def test_shipped_loop_with_native_plant_and_signals_equals_the_pythonfmu_loop(built, algorithm):
    """systems/testbed_physical_lqr.ssd with plant, setpoints and disturbance native (PhysicalLQR
    stays pythonfmu until its C model lands): the same results as the all-pythonfmu run."""
    import cosim
    from helpers import ROOT

    def run(native):
        system = cosim.load_system(ROOT / "systems" / "testbed_physical_lqr.ssd")
        for c in system.components:
            name = c.source.name
            c.source = (built / "native" / name) if native and name != "PhysicalLQR.fmu" else built / name
        system.component("disturbance").parameters["pulses"] = "4 1 15 0 0 0"
        return cosim.simulate(system, stop_time=20.0, algorithm=algorithm)

    a, b = run(False), run(True)
    worst = 0.0
    for f in a.data.dtype.names:
        worst = max(worst, float(np.max(np.abs(a.data[f] - b.data[f]))))
    WORST[f"closed loop ({algorithm})"] = worst
    assert worst <= 1e-9


def test_report_the_largest_difference_through_fmus():
    print("largest |C - Python| seen: " + ", ".join(f"{k} {v:.3g}" for k, v in sorted(WORST.items())))
    assert all(v <= 1e-9 for v in WORST.values())
