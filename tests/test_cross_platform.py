"""The native FMUs' Windows and ARM binaries run the testbed loops as on x86-64 Linux (DESIGN 11, Platforms).

A C host (benchmarks/fmi2_host.c, fmi3_host.c) cross-compiled with Debian's
mingw-w64 (static .exe, run under Wine) or aarch64 gcc (static, run under
qemu-aarch64 -L /usr/aarch64-linux-gnu) runs plant + each testbed controller
(Gauss-Seidel, 600 steps = 60 s) on the FMUs' own binaries:

* FMI 2.0 binaries/win64/<id>.dll under Wine,
* FMI 3.0 binaries/x86_64-windows/<id>.dll under Wine,
* FMI 3.0 binaries/aarch64-linux/<id>.so under QEMU (FMI 2.0 names no ARM platform),

and must exit 0 with the trajectories of the same host built for x86-64 Linux
on binaries/linux64 (x86_64-linux).

Tolerance, TOL = 1e-9 absolute on every output (angles in deg, voltages in V)
and time equal: the C code is the same, but libm is not (glibc x86-64, mingw's
msvcrt under Wine, glibc aarch64: sin, cos, exp, tanh, pow may differ in the
last bit), and an aarch64 compiler may fuse multiply-adds. Measured over 60 s
(the FMUs' own cross-built binaries): Windows vs Linux at most 5.1e-14
(RBFARXLQR; 3.6e-15 to 7.1e-15 for the others, only the plant's unquantized
"*_true" angles differ), ARM vs x86-64 at most 1.2e-14 (RBFARXLQR; 0, bit for
bit, for the others); the ARM FMUs rebuilt with -O3 -ffp-contract=fast (FMA
everywhere) differ by at most 1.7e-12. The closed loop does not amplify these: the controllers
see the encoder-quantized angles, which are equal bit for bit in every run.
A difference of one encoder count (a quantized angle crossing a step
differently) would break 1e-9 by orders of magnitude and is a real
platform difference, so the tolerance is not widened for it.
"""
from __future__ import annotations

import time
import zipfile
from pathlib import Path

import numpy as np
import pytest

import cosim
from benchmarks.c_host import (TARGETS, build_host, find_cc, missing_tools, parse_rows, platform_folder,
                               run_host, stop_wine, write_plan)

ROOT = Path(__file__).resolve().parents[1]
SYSTEMS = ROOT / "systems"
TESTBED_LOOPS = ["testbed_physicallqr_simultaneous", "testbed_gainscheduledarx_simultaneous",
                 "testbed_rbfarxlqr_simultaneous", "testbed_lqg1_simultaneous", "testbed_lqg2_simultaneous"]
CASES = [(2, "win64"), (3, "win64"), (3, "aarch64")]
N_STEPS = 600  # 60 s at the loops' 0.1 s
TOL = 1e-9
_LIB_EXT = {"win64": ".dll", "aarch64": ".so", "native": ".so"}

pytestmark = pytest.mark.skipif(find_cc() is None, reason="no C compiler: the reference Linux host cannot be built")


def _flavour(fmu_dir: Path, fmi_version: int) -> Path:
    return fmu_dir / ("native" if fmi_version == 2 else "fmi3")


def _check_binaries(fmus: Path, system, fmi_version: int, target: str) -> None:
    """Fail when an FMU lacks the platform's binary although its cross compiler is here
    (the native build should have made it); skip naming the package otherwise."""
    from cosim.fmuinfo import fmu_info

    folder = platform_folder(target, fmi_version)
    missing = []
    for c in system.components:
        fmu = fmus / c.source.name
        member = f"binaries/{folder}/{fmu_info(fmu).model_identifier}{_LIB_EXT[target]}"
        with zipfile.ZipFile(fmu) as z:
            if member not in z.namelist():
                missing.append(f"{fmu.name}: {member}")
    if not missing:
        return
    t = TARGETS[target]
    if find_cc(target) is not None:
        pytest.fail(f"{t.cc[0]} is installed, so the native build should have cross-compiled the FMI "
                    f"{fmi_version}.0 FMUs for {folder}; missing: {missing}")
    pytest.skip(f"FMI {fmi_version}.0 FMUs carry no binaries/{folder} ({len(missing)} missing): "
                f"install Debian package {t.cc_package} and rebuild")


@pytest.fixture(scope="module")
def hosts(c_hosts):
    """The C hosts by (FMI version, target) (tests/conftest.py c_hosts); Wine stopped after the module."""
    yield c_hosts
    stop_wine()


@pytest.fixture(scope="module")
def linux_runs(hosts, fmu_dir, tmp_path_factory):
    """The x86-64 Linux host's rows, by (FMI version, loop), computed once."""
    rows: dict[tuple[int, str], tuple[np.ndarray, list[str]]] = {}

    def get(fmi_version: int, name: str):
        if (fmi_version, name) not in rows:
            system = cosim.load_system(SYSTEMS / f"{name}.ssd")
            work = tmp_path_factory.mktemp(f"linux_fmi{fmi_version}")
            plan, cols = write_plan(system, _flavour(fmu_dir, fmi_version), work, N_STEPS, fmi_version)
            run = run_host(hosts(fmi_version, "native"), plan, timeout=120)
            assert run.returncode == 0, f"Linux FMI {fmi_version} host failed ({run.returncode}):\n{run.stderr[-3000:]}"
            rows[fmi_version, name] = (parse_rows(run.stdout), cols)
        return rows[fmi_version, name]

    return get


@pytest.mark.parametrize("fmi_version, target", CASES, ids=[f"fmi{v}-{t}" for v, t in CASES])
@pytest.mark.parametrize("name", TESTBED_LOOPS)
def test_cross_compiled_host_equals_linux_x86_64(name, fmi_version, target, fmu_dir, hosts, linux_runs, tmp_path):
    system = cosim.load_system(SYSTEMS / f"{name}.ssd")
    fmus = _flavour(fmu_dir, fmi_version)
    _check_binaries(fmus, system, fmi_version, target)
    why = missing_tools(target)
    if why:
        pytest.skip(why)
    plan, cols = write_plan(system, fmus, tmp_path, N_STEPS, fmi_version, target)
    t0 = time.perf_counter()
    run = run_host(hosts(fmi_version, target), plan, target, timeout=300)
    wall = time.perf_counter() - t0
    folder = platform_folder(target, fmi_version)
    assert run.returncode == 0, f"{target} FMI {fmi_version} host on binaries/{folder} failed " \
                                f"({run.returncode}):\n{run.stderr[-3000:]}"
    got = parse_rows(run.stdout)
    ref, ref_cols = linux_runs(fmi_version, name)
    assert cols == ref_cols
    assert got.shape == ref.shape == (N_STEPS + 1, len(cols) + 1)
    assert np.array_equal(got[:, 0], ref[:, 0])
    diff = np.abs(got[:, 1:] - ref[:, 1:]).max(axis=0)
    worst = int(np.argmax(diff))
    angles = [cols.index(f"plant.{a}") for a in ("pitch", "roll", "yaw") if f"plant.{a}" in cols]
    print(f"{name} FMI {fmi_version}.0 binaries/{folder} ({target}) vs x86_64 Linux: largest difference "
          f"{diff[worst]:.3g} ({cols[worst]}), measured angles {diff[angles].max() if angles else 0:.3g}, "
          f"{wall:.2f} s wall")
    assert diff[worst] <= TOL, f"{cols[worst]} differs by {diff[worst]:.3g} > {TOL}"


@pytest.mark.parametrize("target", ["win64", "aarch64"])
def test_missing_tools_name_the_debian_packages(target, monkeypatch):
    import benchmarks.c_host as c_host

    monkeypatch.setattr(c_host, "_which", lambda names: None)
    why = missing_tools(target)
    t = TARGETS[target]
    assert t.cc_package in why and t.runner_package in why, why
    with pytest.raises(RuntimeError, match=t.cc_package):
        build_host(Path("unused"), 3, target)
