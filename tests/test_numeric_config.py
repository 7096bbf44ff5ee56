"""Numeric configuration of the String-configured FMUs (signals/numeric.py).

Some hosts cannot set String parameters (OMSimulator drops them, cofmupy sets every value
as a Real). Setpoints, Disturbance, Trajectory and Quad6LQG therefore also take their
configuration as Integer/Real parameters. Checked here, in every flavour (pythonfmu
``fmus/``, native FMI 2.0 ``fmus/native/``, native FMI 3.0 ``fmus/fmi3/``):

* the numeric form gives the outputs of the String form bit for bit, and when it is
  given (count or code > 0) the String is ignored;
* bad numeric values are refused alike in every flavour, with messages naming the FMU,
  the variable and the value;
* every shipped ``systems/*.ssd`` sets no String parameter where the numeric form
  suffices, and its numeric values are those of the experiment's Strings;
* the testbed loop of a shipped system file runs in a tiny host that applies only the
  Real/Integer/Boolean parameters of the file and follows the setpoints.
"""
from __future__ import annotations

import math
import shutil
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest
from fmpy.fmi1 import FMICallException

from helpers import ROOT
from helpers.fmi import FmuInstance
from signals import numeric as nm
from signals.schedule import PulseSchedule, SetpointSchedule

SIGNALS = ("Setpoints", "Disturbance", "Trajectory", "Quad6LQG")
HAVE_CC = shutil.which("gcc") is not None or shutil.which("cc") is not None
FLAVOURS = ("pythonfmu", "native", "fmi3") if HAVE_CC else ("pythonfmu",)
SSV = "{http://ssp-standard.org/SSP1/SystemStructureParameterValues}"
SSD = "{http://ssp-standard.org/SSP1/SystemStructureDescription}"


def _folder(fmu_dir: Path, flavour: str) -> Path:
    """The folder of one flavour in the session's build (tests/conftest.py fmu_dir)."""
    return fmu_dir if flavour == "pythonfmu" else fmu_dir / flavour


def run(path: Path, params: dict, n: int, h: float, inputs=None) -> list[list[float]]:
    """Outputs after initialization and after each of n steps of h (inputs(k) -> dict set before step k)."""
    inst = FmuInstance(path)
    try:
        for k, v in params.items():
            inst.set(k, v)
        inst.f.exitInitializationMode()
        rows = [inst.get(inst.outputs)]
        for k in range(n):
            if inputs is not None:
                for name, v in inputs(k).items():
                    inst.set(name, v)
            inst.f.doStep(k * h, h)
            rows.append(inst.get(inst.outputs))
        assert inst.errors() == []
        return rows
    finally:
        inst.close()


# ----------------------------------------------------------------------------- numeric == String
SCHEDULE = "0 22 20 0; 2.5 30 25.125 10; 4.05 22.5 20.25 -3; 7 18 33 1e-3; 7.3 0.1 -0.2 0.30000000000000004"
PULSES = "0.3 1 20 0 0 0; 0.8 0.45 0 -20 3.3 0; 2.05 1e-1 0 0 0 -7.25; 3 2 1 2 3 4"


def _sweep_schedule():
    from experiments.catalog import SWEEP_SCHEDULE

    return SWEEP_SCHEDULE


def _cases():
    """(id, FMU, String parameters, numeric parameters, steps, h, inputs)."""
    from experiments.catalog import PULSES as SHIPPED_PULSES

    sine = {"pitch_amplitude": 1.5, "pitch_period": 3.3, "yaw_amplitude": -0.7, "yaw_period": 1.1, "yaw_phase": 0.4}
    out = [
        ("setpoints", "Setpoints", {"schedule": SCHEDULE}, nm.schedule_parameters(SCHEDULE), 90, 0.1, None),
        ("setpoints-sines", "Setpoints", {"schedule": SCHEDULE, **sine},
         {**nm.schedule_parameters(SCHEDULE), **sine}, 90, 0.1, None),
        # the numeric form wins: the String is ignored, even when it is malformed
        ("setpoints-string-ignored", "Setpoints", {"schedule": SCHEDULE},
         {"schedule": "0 22 x", **nm.schedule_parameters(SCHEDULE)}, 90, 0.1, None),
        ("setpoints-sweep", "Setpoints", {"schedule": _sweep_schedule()}, nm.schedule_parameters(_sweep_schedule()),
         1800, 0.1, None),
        ("disturbance", "Disturbance", {"pulses": PULSES}, nm.pulses_parameters(PULSES), 60, 0.1, None),
        ("disturbance-noise", "Disturbance", {"pulses": PULSES, "noise_std": 0.3, "noise_seed": 5},
         {**nm.pulses_parameters(PULSES), "noise_std": 0.3, "noise_seed": 5}, 60, 0.1, None),
        ("disturbance-shipped", "Disturbance", {"pulses": SHIPPED_PULSES}, nm.pulses_parameters(SHIPPED_PULSES),
         700, 0.1, None),
        ("disturbance-string-ignored", "Disturbance", {"pulses": PULSES},
         {"pulses": "9 1 5", **nm.pulses_parameters(PULSES)}, 60, 0.1, None),
        ("trajectory-circle", "Trajectory", {"kind": "circle"}, {"kind_code": 1}, 300, 0.01, None),
        ("trajectory-helix", "Trajectory", {"kind": "helix", "radius": 2.5, "climb_rate": -0.03},
         {"kind_code": 2, "radius": 2.5, "climb_rate": -0.03}, 300, 0.01, None),
        ("trajectory-string-ignored", "Trajectory", {"kind": "circle"}, {"kind": "spiral", "kind_code": 1},
         300, 0.01, None),
    ]

    def meas(k):  # deterministic, varied measurements and references for the controller alone
        t = 0.01 * k
        y = {"x_meas": 0.3 * math.sin(t), "y_meas": -0.2 * math.cos(1.3 * t), "z_meas": 1.0 + 0.1 * t,
             "xdot_meas": 0.3 * math.cos(t), "phi_meas": 0.01 * math.sin(5 * t), "psi_meas": 0.02 * t,
             "x_ref": math.cos(0.3 * t), "y_ref": math.sin(0.3 * t), "z_ref": 1.0 + 0.05 * t, "psi_ref": 0.0}
        return y

    for code, reading in enumerate(nm.LQG_READING_CODES, start=1):
        for dof in (1, 2):
            out.append((f"quad6lqg-{reading}-dof{dof}", "Quad6LQG", {"reading": reading, "dof": dof},
                        {"reading_code": code, "dof": dof, "reading": "fancy"}, 150, 0.01, meas))
    return out


CASES = _cases()


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_numeric_form_equals_string_form_in_every_flavour(fmu_dir, case):
    _, fmu, by_string, by_number, n, h, inputs = case
    ref = None
    for flavour in FLAVOURS:
        path = _folder(fmu_dir, flavour) / f"{fmu}.fmu"
        a = run(path, by_string, n, h, inputs)
        b = run(path, by_number, n, h, inputs)
        assert a == b, f"{flavour}: numeric and String configuration differ"
        assert len({tuple(r) for r in a}) > 1, "the case exercises nothing"
        if ref is None:
            ref = a
        assert a == ref, f"{flavour} differs from pythonfmu"


def test_numeric_form_of_the_strings_is_exact():
    """schedule_parameters / pulses_parameters: the doubles the String parses to, and back."""
    p = nm.schedule_parameters(SCHEDULE)
    assert p["schedule_rows"] == 5 and p["schedule_t_2"] == 2.5 and p["schedule_yaw_5"] == 0.30000000000000004
    assert nm.setpoints_from_numbers(p.get, p["schedule_rows"]) == SetpointSchedule.parse(SCHEDULE)
    q = nm.pulses_parameters(PULSES)
    assert q["pulses_rows"] == 4 and q["pulses_dVb_3"] == -7.25
    assert nm.pulses_from_numbers(q.get, q["pulses_rows"]) == PulseSchedule.parse(PULSES)
    assert nm.pulses_parameters("") == {}
    too_long = "; ".join(f"{i} 1 2 3" for i in range(nm.SCHEDULE_ROWS_MAX + 1))
    assert nm.schedule_parameters(too_long) is None  # keep the String then
    assert nm.numeric_parameters("Setpoints", {"schedule": too_long}) == {"schedule": too_long}
    assert nm.numeric_parameters("Trajectory", {"kind": "helix", "radius": 2.0}) == {"kind_code": 2, "radius": 2.0}
    assert nm.numeric_parameters("Quad6LQG", {"dof": 1, "reading": "matlab"}) == {"dof": 1, "reading_code": 2}
    assert nm.numeric_parameters("Quad6LQG", {"reading": "unknown"}) == {"reading": "unknown"}
    assert nm.numeric_parameters("Other", {"schedule": SCHEDULE}) == {"schedule": SCHEDULE}


# ----------------------------------------------------------------------------- bad values
def _rows(prefix, columns, rows):
    out = {f"{prefix}_rows": len(rows)}
    for i, r in enumerate(rows, start=1):
        out.update({nm.row_name(prefix, c, i): v for c, v in zip(columns, r)})
    return out


SP = nm.SCHEDULE_COLUMNS
PU = nm.PULSES_COLUMNS
BAD = [
    # (id, FMU, parameters, where it fails: "set" or "init", the message)
    ("rows-too-many", "Setpoints", {"schedule_rows": 33}, "set", "rejected schedule_rows = 33 (outside [0, 32])"),
    ("rows-negative", "Setpoints", {"schedule_rows": -1}, "set", "rejected schedule_rows = -1 (outside [0, 32])"),
    ("not-finite", "Setpoints", {"schedule_pitch_1": math.inf}, "set", "rejected schedule_pitch_1 = inf (not finite)"),
    ("not-sorted", "Setpoints", _rows("schedule", SP, [(0, 22, 20, 0), (5, 30, 25, 10), (5, 22, 20, 0)]), "init",
     "parameter schedule_t_3 = 5.0: not after schedule_t_2 = 5.0 (the rows must be sorted in time)"),
    ("not-sorted-2", "Setpoints", _rows("schedule", SP, [(1.5, 22, 20, 0), (-0.25, 30, 25, 10)]), "init",
     "parameter schedule_t_2 = -0.25: not after schedule_t_1 = 1.5 (the rows must be sorted in time)"),
    ("pulses-too-many", "Disturbance", {"pulses_rows": 17}, "set", "rejected pulses_rows = 17 (outside [0, 16])"),
    ("pulses-not-finite", "Disturbance", {"pulses_dVl_16": -math.inf}, "set",
     "rejected pulses_dVl_16 = -inf (not finite)"),
    ("pulses-zero-duration", "Disturbance", _rows("pulses", PU, [(1, 1, 5, 0, 0, 0), (2, 0, 5, 0, 0, 0)]), "init",
     "parameter pulses_duration_2 = 0.0: must be positive"),
    ("pulses-negative-duration", "Disturbance", _rows("pulses", PU, [(1, -1.5, 5, 0, 0, 0)]), "init",
     "parameter pulses_duration_1 = -1.5: must be positive"),
    ("kind-code", "Trajectory", {"kind_code": 3}, "set", "rejected kind_code = 3 (outside [0, 2])"),
    ("kind-code-negative", "Trajectory", {"kind_code": -1}, "set", "rejected kind_code = -1 (outside [0, 2])"),
    ("reading-code", "Quad6LQG", {"reading_code": 4}, "set", "rejected reading_code = 4 (outside [0, 3])"),
]


@pytest.mark.parametrize("case", BAD, ids=[c[0] for c in BAD])
def test_bad_numeric_values_are_refused_alike(fmu_dir, case):
    _, fmu, params, where, message = case
    seen = {}
    for flavour in FLAVOURS:
        inst = FmuInstance(_folder(fmu_dir, flavour) / f"{fmu}.fmu")
        try:
            failed = None
            for k, v in params.items():
                try:
                    inst.set(k, v)
                except FMICallException:
                    failed = failed or ("set", k)
            if failed is None:
                with pytest.raises(FMICallException):
                    inst.f.exitInitializationMode()
                failed = ("init", None)
            assert failed[0] == where, f"{flavour}: failed at {failed}, expected {where}"
            errors = inst.errors()
            hit = [m for m in errors if message in m]
            assert hit, f"{flavour}: {message!r} not in {errors}"
            assert f"[{fmu}/{inst.name} t=0" in hit[0], f"{flavour}: the message does not name the FMU: {hit[0]}"
            if where == "set":  # the refused value is not applied
                k = failed[1]
                if inst.type[k] in ("Integer", "Int32"):
                    assert inst.get_int(k) == 0
                else:
                    assert inst.get([k]) == [0.0]
            seen[flavour] = hit[0][hit[0].index(message):].splitlines()[0]
        finally:
            inst.close()
    assert len(set(seen.values())) == 1, seen


def test_out_of_range_codes_have_one_message():
    """The initialization check behind the min/max (an FMU state, a host that ignores min/max):
    the texts the C models build with qf_choice_from_code / qf_numeric_rows."""
    with pytest.raises(ValueError, match=r"^parameter kind_code = 5: expected 0 \(use the String parameter kind\), "
                                         r"1 \('circle'\), 2 \('helix'\)$"):
        nm.choice_from_code("kind_code", 5, nm.TRAJECTORY_KINDS, "kind")
    with pytest.raises(ValueError, match=r"^parameter schedule_rows = 40: expected 0 \(use the String parameter "
                                         r"schedule\) to 32 rows$"):
        nm.setpoints_from_numbers(lambda name: 0.0, 40)
    assert nm.choice_from_code("reading_code", 0, nm.LQG_READING_CODES, "reading") is None
    assert nm.choice_from_code("reading_code", 3, nm.LQG_READING_CODES, "reading") == "matlab_qxu_neg"


# ----------------------------------------------------------------------------- shipped systems
SHIPPED = sorted((ROOT / "systems").glob("*.ssd"))


def _ssd_parameters(path: Path) -> dict[str, tuple[str, dict[str, tuple[str, str]]]]:
    """component -> (FMU file stem, {parameter: (SSV type, value text)}) from the XML."""
    out = {}
    for comp in ET.parse(path).getroot().iter(f"{SSD}Component"):
        params = {}
        for p in comp.iter(f"{SSV}Parameter"):
            (typed,) = list(p)
            params[p.get("name")] = (typed.tag.replace(SSV, ""), typed.get("value"))
        out[comp.get("name")] = (Path(comp.get("source")).stem, params)
    return out


def test_shipped_systems_set_no_string_where_the_numeric_form_suffices():
    assert len(SHIPPED) >= 57
    strings = 0
    for path in SHIPPED:
        for cname, (fmu, params) in _ssd_parameters(path).items():
            for pname, (ptype, value) in params.items():
                if ptype != "String":
                    continue
                strings += 1
                num = nm.NUMERIC_FORMS.get(fmu, {}).get(pname)
                assert num is None or num(value) is None, \
                    f"{path.name}: {cname}.{pname} is a String although its numeric form suffices"
    assert strings == 0  # every shipped schedule fits: no String at all


def test_shipped_systems_carry_the_experiments_values():
    """The numeric parameters of every shipped file are the experiment's Strings, parsed
    (the testbed catalog, the 6-DOF study): same doubles, so the same trajectories."""
    import cosim
    from experiments.systems import numeric_form, quad6_systems, shipped

    expected = {s.name: numeric_form(s) for s in [e.system() for e in shipped()] + quad6_systems()}
    assert sorted(expected) == sorted(p.stem for p in SHIPPED)
    for e in shipped():
        back = cosim.load_system(ROOT / "systems" / f"{e.name}.ssd")
        sp = back.component("setpoints").parameters
        assert nm.setpoints_from_numbers(sp.get, sp["schedule_rows"]) == SetpointSchedule.parse(e.schedule)
        dp = back.component("disturbance").parameters
        pulses = nm.pulses_from_numbers(dp.get, dp["pulses_rows"]) if dp else PulseSchedule.parse("")
        assert pulses == PulseSchedule.parse(e.pulses)
    for path in SHIPPED:
        back = cosim.load_system(path)
        ref = expected[path.stem]
        for c in ref.components:
            got = back.component(c.name).parameters
            assert got == c.parameters, f"{path.name}: {c.name}"
            assert {k: type(v) for k, v in got.items()} == {k: type(v) for k, v in c.parameters.items()}


# ----------------------------------------------------------------------------- a numbers-only host
def _numbers_only_run(ssd: Path, folder: Path) -> dict[str, np.ndarray]:
    """A host that knows no String: it applies the Real/Integer/Boolean parameters of the
    file, drops every String (as OMSimulator does), and steps the components Gauss-Seidel
    in file order at the file's Gauss-Seidel step (``cosim:StepSize``, else the osp base step:
    the step hints for single-rate Jacobi masters do not apply to a Gauss-Seidel host)."""
    root = ET.parse(ssd).getroot()
    ns = {"ssd": SSD[1:-1]}
    mine = root.find(".//{urn:quadrotor-fmus:cosim:1}StepSize")
    step = float(mine.get("value") if mine is not None else
                 root.find(".//{http://opensimulationplatform.com/SSP/OSPAnnotations}FixedStepAlgorithm")
                 .get("baseStepSize"))
    de = root.find(".//ssd:DefaultExperiment", ns)
    t0, t1 = float(de.get("startTime")), float(de.get("stopTime"))
    insts, order = {}, []
    for cname, (fmu, params) in _ssd_parameters(ssd).items():
        inst = FmuInstance(folder / f"{fmu}.fmu", start_time=t0)
        for pname, (ptype, value) in params.items():
            if ptype == "Real":
                inst.set(pname, float(value))
            elif ptype == "Integer":
                inst.set(pname, int(value))
            elif ptype == "Boolean":
                inst.set(pname, value == "true")
        insts[cname] = inst
        order.append(cname)
    links = {}  # (component, input) -> (component, output)
    for k in root.iter(f"{SSD}Connection"):
        links[(k.get("endElement"), k.get("endConnector"))] = (k.get("startElement"), k.get("startConnector"))
    try:
        for inst in insts.values():
            inst.f.exitInitializationMode()
        rec = {f"{c}.{o}": [insts[c].get([o])[0]] for c in order for o in insts[c].outputs}
        n = int(round((t1 - t0) / step))
        for k in range(n):
            t = t0 + k * step
            for c in order:
                for (dst, port), (src, out) in links.items():
                    if dst == c:
                        insts[c].set(port, insts[src].get([out])[0])
                insts[c].f.doStep(t, step)
            for c in order:
                for o in insts[c].outputs:
                    rec[f"{c}.{o}"].append(insts[c].get([o])[0])
        for inst in insts.values():
            assert inst.errors() == []
        return {k: np.asarray(v) for k, v in rec.items()}
    finally:
        for inst in insts.values():
            inst.close()


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler: the native flavour is not built")
def test_testbed_loop_runs_in_a_host_that_sets_only_numbers(fmu_dir, tmp_path):
    """systems/testbed_physicallqr_one_by_one.ssd with the native FMUs (plain C, as OMSimulator
    would load them): the setpoints are the experiment's schedule at every step, and the
    loop follows them (RMS pitch error 1.0 deg, as under cosim). The same file written with
    the String schedule (as before) loses the schedule in this host: several degrees off."""
    import cosim
    from experiments.catalog import KINDS
    from experiments.systems import shipped

    def rms(rec, against=None):
        return {a: float(np.sqrt(np.mean((rec[f"plant.{a}"] - (rec[f"setpoints.{a}_ref"] if against is None
                                                               else against[:, i])) ** 2)))
                for i, a in enumerate(("pitch", "roll", "yaw"))}

    ssd = ROOT / "systems" / "testbed_physicallqr_one_by_one.ssd"
    rec = _numbers_only_run(ssd, fmu_dir / "native")
    sched = SetpointSchedule.parse(KINDS["one_by_one"]["schedule"])
    t = 0.1 * np.arange(len(rec["setpoints.pitch_ref"]))
    want = np.array([sched.value(x) for x in t])
    got = np.column_stack([rec[f"setpoints.{a}_ref"] for a in ("pitch", "roll", "yaw")])
    assert np.array_equal(got, want)
    err = rms(rec)
    print(f"\n  numbers-only host, {ssd.name}: RMS error {err} deg")
    assert err["pitch"] < 2.0 and err["roll"] < 2.0 and err["yaw"] < 3.0
    # the old form: the String schedule, which this host drops
    (e,) = [e for e in shipped() if e.name == ssd.stem]
    system = e.system(fmu_dir=fmu_dir / "native", base_dir=None)
    assert isinstance(system.component("setpoints").parameters["schedule"], str)
    old = _numbers_only_run(cosim.write_ssd(system, tmp_path / ssd.name), fmu_dir / "native")
    lost = rms(old, want)
    print(f"  the same loop configured by the String schedule: RMS error {lost} deg")
    assert lost["pitch"] > 5.0


@pytest.mark.skipif(not HAVE_CC, reason="no C compiler: the native flavour is not built")
@pytest.mark.parametrize("stem", ["testbed_physicallqr_anti_disturbance", "quad6_helix_disturbance_lqg2dof_matlab"])
def test_numbers_only_host_gives_the_shipped_trajectories(fmu_dir, stem):
    """A shipped loop (numeric pulses; numeric kind_code and reading_code) in the numbers-only
    host equals our master's run of the same file, every recorded output, bit for bit."""
    import warnings

    import cosim

    ssd = ROOT / "systems" / f"{stem}.ssd"
    rec = _numbers_only_run(ssd, fmu_dir / "native")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        ref = cosim.simulate(str(ssd), fmu_dir=fmu_dir / "native")
    assert len(ref) == len(rec["plant." + ("pitch" if stem.startswith("testbed") else "x")])
    common = [n for n in ref.names if n in rec]
    assert len(common) >= 10
    for n in common:
        assert np.array_equal(np.asarray(ref[n], dtype=float), rec[n]), n
