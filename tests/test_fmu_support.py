"""Tests of fmu_support: ShellSlave, the fmi2Error status shim and build_fmu.

The probe FMUs (tests/fmu_fixtures/probe_fmu_support/) are built once per
session into a temporary folder and run through fmpy, the way any FMI master
would run them.
"""

from __future__ import annotations

import importlib.util
import json
import math
import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
)
from fmpy.validation import validate_fmu

from helpers.fmi import LOG_SINKS, fmi_callbacks

from fmu_support.build import FmuBuildError, build_fmu
from fmu_support.shell import DeclarationError, ShellSlave

FIXTURES = Path(__file__).parent / "fmu_fixtures" / "probe_fmu_support"
FMI2_DISCARD, FMI2_ERROR = 2, 3
H = 0.1


# ---------------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def fmus(tmp_path_factory) -> dict[str, Path]:
    out = tmp_path_factory.mktemp("fmus")
    return {
        "integrator": build_fmu(FIXTURES / "probe_integrator.py", out),
        "gain": build_fmu(FIXTURES / "probe_gain.py", out,
                          resource_files={"probe/offset.json": b'{"offset": 0.5}'}),
    }


class Probe:
    """An instantiated, initialised FMU whose log messages are recorded."""

    def __init__(self, filename: Path, instance_name: str, logging_on: bool = False):
        assert instance_name not in LOG_SINKS, "instance names must be unique while alive"
        self.md = read_model_description(str(filename))
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages: list[tuple[int, str]] = []
        self.instance_name = instance_name
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=extract(str(filename)),
                             modelIdentifier=self.md.coSimulation.modelIdentifier,
                             instanceName=instance_name)
        LOG_SINKS[instance_name] = self.messages
        self.fmu.instantiate(callbacks=fmi_callbacks(instance_name), loggingOn=logging_on)
        self.fmu.setupExperiment(startTime=0.0)
        self.fmu.enterInitializationMode()
        self.fmu.exitInitializationMode()

    def get(self, *names: str) -> list[float]:
        return self.fmu.getReal([self.vr[n] for n in names])

    def set(self, **values: float) -> None:
        self.fmu.setReal([self.vr[n] for n in values], list(values.values()))

    def run(self, k0: int, n: int) -> list[list[float]]:
        rows = []
        for k in range(k0, k0 + n):
            self.set(u=math.sin(0.3 * k))
            self.fmu.doStep(k * H, H)
            rows.append(self.get("y", "noise"))
        return rows

    def close(self) -> None:
        try:
            self.fmu.terminate()
            self.fmu.freeInstance()
        finally:
            LOG_SINKS.pop(self.instance_name, None)


@pytest.fixture
def probe(fmus):
    p = Probe(fmus["integrator"], "probe1")
    yield p
    p.close()


def _load_script(name: str):
    spec = importlib.util.spec_from_file_location(f"_test_{name}", FIXTURES / f"{name}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod


# ---------------------------------------------------------------------- modelDescription
def test_built_fmus_validate(fmus):
    for f in fmus.values():
        assert validate_fmu(str(f)) == []


def test_model_description_units_descriptions_structure(fmus):
    md = read_model_description(str(fmus["integrator"]))
    by_name = {v.name: v for v in md.modelVariables}
    assert all(v.description for v in md.modelVariables)
    assert by_name["u"].unit == "V" and by_name["y"].unit == "V.s" and by_name["tau"].unit == "s"
    assert by_name["u"].min == "-100" and by_name["u"].max == "100"
    assert by_name["u"].causality == "input" and by_name["u"].variability == "continuous"
    assert by_name["gain"].variability == "tunable" and by_name["sigma"].variability == "fixed"
    assert by_name["y"].initial == "calculated"
    units = {u.name: u for u in md.unitDefinitions}
    assert {"V", "V.s", "s", "1"} <= set(units)
    assert units["V"].baseUnit.kg == 1 and units["V"].baseUnit.A == -1 and units["V"].baseUnit.s == -3
    assert [o.variable.name for o in md.outputs] == ["y", "noise"]
    assert all(o.dependencies == [] for o in md.outputs)
    assert [u.variable.name for u in md.initialUnknowns] == ["y", "noise"]
    assert md.coSimulation.canGetAndSetFMUstate and md.coSimulation.canSerializeFMUstate

    md_gain = read_model_description(str(fmus["gain"]))
    (out,) = md_gain.outputs
    assert [d.name for d in out.dependencies] == ["u"]  # declared feedthrough


def test_fmus_carry_only_their_import_closure(fmus):
    """The probe imports fmu_support.shell only: the FMU carries that module (vendored
    under its own prefix) and its package, and none of fmu_support's build code."""
    import zipfile

    names = zipfile.ZipFile(fmus["gain"]).namelist()
    ours = sorted(n for n in names if n.startswith("resources/") and n.endswith(".py")
                  and not n.startswith("resources/pythonfmu/"))
    prefix = ours[0].split("/")[1]
    assert prefix.startswith("_qfmu_")
    assert ours == sorted(["resources/probe_gain.py", f"resources/{prefix}/__init__.py",
                           f"resources/{prefix}/fmu_support/__init__.py", f"resources/{prefix}/fmu_support/shell.py"])
    script = zipfile.ZipFile(fmus["gain"]).read("resources/probe_gain.py").decode()
    assert f"from {prefix}.fmu_support.shell import" in script


def test_shim_replaces_linux_binary(fmus):
    import zipfile

    names = zipfile.ZipFile(fmus["integrator"]).namelist()
    assert "binaries/linux64/ProbeIntegrator.so" in names
    assert "binaries/linux64/ProbeIntegrator_pythonfmu.so" in names
    assert "binaries/win64/ProbeIntegrator.dll" in names


# ---------------------------------------------------------------------- input validation
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf, 1e6, -100.5])
def test_bad_input_is_rejected_with_fmi2error(probe, bad):
    probe.set(u=2.0)
    for k in range(3):
        probe.fmu.doStep(k * H, H)
    with pytest.raises(FMICallException) as exc:
        probe.set(u=bad)
    assert exc.value.status == FMI2_ERROR
    status, msg = probe.messages[-1]
    assert status == FMI2_ERROR
    assert "ProbeIntegrator/probe1" in msg and "u = " in msg and "t=0.3" in msg
    assert repr(bad) in msg
    assert probe.get("u") == [2.0]  # previous value kept
    probe.fmu.doStep(3 * H, H)  # instance still alive and usable
    assert probe.get("y")[0] == pytest.approx(0.8, abs=1e-12)


def test_errors_reach_the_master_without_debug_logging(probe):
    # pythonfmu drops messages unless debug logging is on: the shim turns it on
    # inside and forwards errors anyway, but not the fmi2OK chatter
    assert probe.messages == []
    with pytest.raises(FMICallException):
        probe.set(u=math.nan)
    assert len(probe.messages) == 1


def test_setting_an_output_or_fixed_parameter_after_init_is_an_error(probe):
    with pytest.raises(FMICallException) as exc:
        probe.set(y=1.0)
    assert exc.value.status == FMI2_ERROR and "output" in probe.messages[-1][1]
    with pytest.raises(FMICallException):
        probe.set(sigma=0.1)
    assert "fixed parameter 'sigma'" in probe.messages[-1][1]
    probe.set(gain=3.0)  # tunable: fine
    assert probe.get("gain") == [3.0]


# ---------------------------------------------------------------------- doStep statuses
def test_model_error_in_step_gives_fmi2error_with_message(probe):
    probe.run(0, 2)
    probe.fmu.setBoolean([probe.vr["fail"]], [True])
    with pytest.raises(FMICallException) as exc:
        probe.fmu.doStep(2 * H, H)
    assert exc.value.status == FMI2_ERROR
    status, msg = probe.messages[-1]
    assert status == FMI2_ERROR
    assert "t=0.2" in msg and "probe failure requested" in msg
    assert "100% on purpose" in msg  # a '%' survives both printf layers
    # the Python instance survived (pythonfmu alone: fmi2Fatal, instance destroyed); as the native
    # layer, it is now in FMI's error state: getters work, steps are refused until fmi2Reset
    assert math.isfinite(probe.get("y")[0])
    with pytest.raises(FMICallException):
        probe.fmu.doStep(2 * H, H)
    assert "fmi2DoStep called in the wrong state: the instance is error" in probe.messages[-1][1]
    probe.fmu.reset()
    probe.fmu.setupExperiment(startTime=0.0)
    probe.fmu.enterInitializationMode()
    probe.fmu.exitInitializationMode()
    probe.fmu.doStep(0.0, H)


def test_plain_discard_stays_discard(probe):
    with pytest.raises(FMICallException) as exc:
        probe.fmu.doStep(0.0, 5.0)  # longer than h_max: rejected, no error
    assert exc.value.status == FMI2_DISCARD
    assert probe.messages == []


# ---------------------------------------------------------------------- FMU state
def test_get_set_fmu_state_replays_exactly(probe):
    probe.run(0, 10)
    state = probe.fmu.getFMUstate()
    first = probe.run(10, 10)
    probe.fmu.setFMUstate(state)
    second = probe.run(10, 10)
    probe.fmu.setFMUstate(state)  # the same state twice
    third = probe.run(10, 10)
    probe.fmu.freeFMUstate(state)
    assert first == second == third
    assert len({row[1] for row in first}) == 10  # the noise really varies


def test_serialized_fmu_state_replays_exactly(fmus, probe):
    probe.run(0, 10)
    state = probe.fmu.getFMUstate()
    blob = probe.fmu.serializeFMUstate(state)
    probe.fmu.freeFMUstate(state)
    first = probe.run(10, 10)
    # into another instance of the same FMU
    other = Probe(fmus["integrator"], "probe2")
    try:
        restored = other.fmu.deSerializeFMUstate(blob)
        other.fmu.setFMUstate(restored)
        other.fmu.freeFMUstate(restored)
        assert other.run(10, 10) == first
    finally:
        other.close()


# ---------------------------------------------------------------------- several FMUs
def test_two_fmus_and_two_instances_in_one_process(fmus):
    a1 = Probe(fmus["integrator"], "a1")
    a2 = Probe(fmus["integrator"], "a2")
    g = Probe(fmus["gain"], "g")
    try:
        a2.set(gain=2.0)
        for k in range(5):
            for p in (a1, a2):
                p.set(u=1.0)
                p.fmu.doStep(k * H, H)
            g.set(u=float(k))
            assert g.get("y") == [2.0 * k + 0.5]  # feedthrough + resource file
            g.fmu.doStep(k * H, H)
        assert a1.get("y")[0] == pytest.approx(0.5, abs=1e-12)
        assert a2.get("y")[0] == pytest.approx(1.0, abs=1e-12)
        with pytest.raises(FMICallException):
            a2.set(u=math.nan)
        assert "ProbeIntegrator/a2" in a2.messages[-1][1] and a1.messages == [] and g.messages == []
    finally:
        for p in (a1, a2, g):
            p.close()


def test_subprocess_runs_and_exits_cleanly(fmus, tmp_path):
    """Two shimmed FMUs loaded, freed and unloaded in one process: no crash at exit."""
    shutil.copy(FIXTURES / "run_probe.py", tmp_path)
    res = subprocess.run([sys.executable, "run_probe.py", str(fmus["integrator"]), str(fmus["gain"])],
                         cwd=tmp_path, capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    out = json.loads(res.stdout)
    assert out["replay_noise"] == out["noise"][15:]


def test_fmu_runs_in_fresh_venv_with_only_fmpy_numpy_scipy(fmus, tmp_path, fresh_python):
    """Self-contained: the project is neither installed nor on the path."""
    py = fresh_python
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "VIRTUAL_ENV", "PYTHONHOME")}
    work = tmp_path / "work"
    work.mkdir()
    shutil.copy(FIXTURES / "run_probe.py", work)
    res = subprocess.run([str(py), "run_probe.py", str(fmus["integrator"]), str(fmus["gain"])],
                         cwd=work, capture_output=True, text=True, timeout=120, env=env)
    assert res.returncode == 0, res.stderr
    fresh = json.loads(res.stdout)
    shells = fresh.pop("fmu_support_file")  # the bundled copies ran, under their own package names
    assert len(shells) == 1 and "/resources/_qfmu_" in shells[0] and shells[0].endswith("/fmu_support/shell.py")

    run_probe = _load_script("run_probe").run_probe
    here = run_probe(str(fmus["integrator"]), str(fmus["gain"]))
    here.pop("fmu_support_file")
    assert fresh == here
    assert fresh["replay_noise"] == fresh["noise"][15:]


# ---------------------------------------------------------------------- build errors, no shim
def test_build_without_shim_degrades_to_discard(tmp_path):
    f = build_fmu(FIXTURES / "probe_integrator.py", tmp_path, shim=False)
    assert validate_fmu(str(f)) == []
    p = Probe(f, "noshim", logging_on=True)  # pythonfmu alone logs only with debug logging on
    try:
        p.set(u=math.nan)  # fmi2OK: pythonfmu cannot return fmi2Error...
        assert p.get("u") == [0.0]  # ...but the value is still rejected
        assert p.messages[-1][0] == FMI2_ERROR and "not finite" in p.messages[-1][1]
        p.fmu.setBoolean([p.vr["fail"]], [True])
        with pytest.raises(FMICallException) as exc:
            p.fmu.doStep(0.0, H)
        assert exc.value.status == FMI2_DISCARD
    finally:
        p.close()


def test_build_rejects_invalid_fmu_listing_problems(tmp_path):
    bad = tmp_path / "probe_bad_unit.py"
    bad.write_text(
        "from fmu_support.shell import ShellSlave as Fmi2Slave\n\n\n"
        "class ProbeBadUnit(Fmi2Slave):\n"
        "    def __init__(self, **kwargs):\n"
        "        super().__init__(**kwargs)\n"
        "        self.add_output('y', 'V', 'output', 0.0)\n"
        "        self.add_input('u', 'V', 'input', 0.0)\n"
        "    def to_xml(self, model_options=dict()):\n"
        "        root = super().to_xml(model_options)\n"
        "        root.find('ModelStructure').clear()\n"  # outputs no longer listed
        "        return root\n"
        "    def step(self, t, h):\n"
        "        pass\n")
    with pytest.raises(FmuBuildError, match=r"ProbeBadUnit\.fmu .*fails fmpy validation"):
        build_fmu(bad, tmp_path / "out")
    assert not (tmp_path / "out" / "ProbeBadUnit.fmu").exists()


def test_resource_name_must_be_relative(tmp_path):
    with pytest.raises(FmuBuildError, match="not a relative path"):
        build_fmu(FIXTURES / "probe_gain.py", tmp_path, resource_files={"../x.json": b"{}"})


# ---------------------------------------------------------------------- pure Python
def test_shell_in_python_rejects_and_logs():
    mod = _load_script("probe_integrator")
    s = mod.ProbeIntegrator(instance_name="py", resources=None)
    s.setup_experiment(1.5)
    s.set_real([s._by_name["u"].value_reference], [float("nan")])
    assert s.u == 0.0
    (msg,) = s.log_queue
    assert int(msg.status) == FMI2_ERROR and "t=1.5" in msg.msg and "u = nan" in msg.msg


def test_declaration_errors_name_the_variable():
    class NoDescription(ShellSlave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_input("u", "V", "", 0.0)

        def step(self, t, h):
            pass

    with pytest.raises(DeclarationError, match="'u' needs a description"):
        NoDescription(instance_name="x")

    class Duplicate(ShellSlave):
        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_input("u", "V", "a", 0.0)
            self.add_output("u", "V", "b", 0.0)

        def step(self, t, h):
            pass

    with pytest.raises(DeclarationError, match="'u' declared twice"):
        Duplicate(instance_name="x")


def test_no_c_compiler_builds_without_shim_and_warns(tmp_path, monkeypatch):
    import zipfile

    from fmu_support.build import ShimUnavailableWarning

    monkeypatch.setenv("CC", str(tmp_path / "no-such-cc"))
    with pytest.warns(ShimUnavailableWarning, match="without the status shim"):
        f = build_fmu(FIXTURES / "probe_gain.py", tmp_path, cache_dir=tmp_path / "cache",
                      resource_files={"probe/offset.json": b'{"offset": 0.5}'})
    names = zipfile.ZipFile(f).namelist()
    assert "binaries/linux64/ProbeGain.so" in names
    assert "binaries/linux64/ProbeGain_pythonfmu.so" not in names
