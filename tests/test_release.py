"""The release bundle (``make dist``, package ``release``) works with no repository around.

The zip is unpacked in an empty folder and used from a subprocess whose working
directory is that folder and whose ``sys.path`` has no entry of this repository (the
project's editable install is hidden too), as a user of another tool would: the checksums
hold, every FMU of every flavour runs in ``fmpy.simulate_fmu`` (the plants also as Model
Exchange), and one shipped SSP runs in libcosim and follows its setpoints without touching
a stop.
"""
from __future__ import annotations

import hashlib
import json
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

from release import build_bundle, fmu_summary, version

ROOT = Path(__file__).resolve().parent.parent

# what runs inside the unpacked bundle: no repository module may be importable
_ISOLATE = f"""
import sys
sys.path[:] = [p for p in sys.path if p and (not p.startswith({str(ROOT)!r}) or "site-packages" in p)]
sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in type(f).__module__.lower()
                    and "editable" not in repr(f).lower()]
for m in ("cosim", "plant_model", "fmu_support", "release"):
    try:
        __import__(m)
    except ImportError:
        pass
    else:
        raise SystemExit(f"the repository's {{m}} is importable: the test would not be isolated")
"""


@pytest.fixture(scope="module")
def bundle(fmu_dir, masterbench_fmus, tmp_path_factory) -> Path:
    """The zip built from the session's FMUs (masterbench's beside them, as build_fmus.py's main()
    makes them), unpacked in an empty folder; the unpacked top folder."""
    out = build_bundle(tmp_path_factory.mktemp("dist"), fmu_dir, ROOT / "systems")
    assert out.name == f"quadrotor-fmus-{version()}.zip"
    dest = tmp_path_factory.mktemp("user")
    with zipfile.ZipFile(out) as z:
        z.extractall(dest)
    return dest / f"quadrotor-fmus-{version()}"


def _run_isolated(code: str, cwd: Path, timeout: float = 900) -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH",)}
    p = subprocess.run([sys.executable, "-c", _ISOLATE + textwrap.dedent(code)], cwd=cwd, env=env,
                       capture_output=True, text=True, timeout=timeout)
    assert p.returncode == 0, p.stderr[-4000:]
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_bundle_contents_and_checksums(bundle, fmu_dir):
    names = {p.relative_to(bundle).as_posix() for p in bundle.rglob("*") if p.is_file()}
    assert {"README.md", "LICENSE.txt", "SHA256SUMS"} <= names
    for folder, sub in (("fmi2", "native"), ("fmi3", "fmi3"), ("pythonfmu", ".")):
        built = sorted(p.name for p in (fmu_dir / sub).glob("*.fmu"))
        assert built and sorted(p.name for p in (bundle / folder).glob("*.fmu")) == built, folder
    ssd = sorted(p.stem for p in (ROOT / "systems").glob("*.ssd"))
    assert sorted(p.stem for p in (bundle / "ssp").glob("*.ssp")) == ssd
    assert len(list((bundle / "masterbench").glob("*.ssp"))) >= 10
    listed = {}
    for line in (bundle / "SHA256SUMS").read_text().splitlines():
        digest, name = line.split("  ", 1)
        listed[name] = digest
    assert set(listed) == names - {"SHA256SUMS"}
    for name, digest in listed.items():
        assert hashlib.sha256((bundle / name).read_bytes()).hexdigest() == digest, name
    readme = (bundle / "README.md").read_text()
    for p in (bundle / "fmi2").glob("*.fmu"):
        s = fmu_summary(p)
        assert f"### {p.stem} (FMI 2.0" in readme
        for v in s["variables"]:
            assert f"| `{v['name']}` |" in readme
    plants = [fmu_summary(bundle / "fmi2" / f"{n}.fmu") for n in ("QuadrotorTestbed", "Quadrotor6DOF")]
    assert all(s["interfaces"] == ["CS", "ME"] for s in plants)
    assert all(s["sources"] for s in plants)


def test_every_fmu_simulates_in_fmpy_without_the_repository(bundle):
    report = _run_isolated("""
        import json, math
        from pathlib import Path
        import numpy as np
        from fmpy import read_model_description, simulate_fmu
        out = {}
        for fmu in sorted(Path(".").glob("*/*.fmu")):
            md = read_model_description(str(fmu))
            step = float(md.defaultExperiment.stepSize) if md.defaultExperiment and md.defaultExperiment.stepSize else 0.1
            types = ["CoSimulation"] + (["ModelExchange"] if md.modelExchange is not None else [])
            for t in types:
                r = simulate_fmu(str(fmu), fmi_type=t, stop_time=20 * step, output_interval=step)
                vals = [float(r[n][-1]) for n in r.dtype.names if n != "time"
                        and np.issubdtype(r[n].dtype, np.floating)]
                out[f"{fmu}:{t}"] = [len(r), all(math.isfinite(v) for v in vals), float(r["time"][-1]), 20 * step]
        print(json.dumps(out))
    """, bundle)
    assert len(report) >= 3 * 11 + 4  # 11 FMUs in 3 flavours, the plants twice more (ME, both FMI versions)
    for key, (rows, finite, t_end, stop) in report.items():
        # Model Exchange adds a row at every event (the noise grid's time events)
        assert (rows == 21 if key.endswith("CoSimulation") else rows >= 21) and finite, key
        assert abs(t_end - stop) <= 1e-9 * stop, key


def test_one_ssp_runs_in_libcosim_without_the_repository(bundle):
    pytest.importorskip("libcosimpy")
    report = _run_isolated("""
        import json
        import numpy as np
        from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
        log_output_level(CosimLogLevel.WARNING)
        from libcosimpy.CosimExecution import CosimExecution
        from libcosimpy.CosimObserver import CosimObserver
        ex = CosimExecution.from_ssp_file("ssp/testbed_physicallqr_one_by_one.ssp")
        obs = CosimObserver.create_last_value()
        ex.add_observer(obs)
        idx = {i.name.decode(): i.index for i in ex.slave_infos()}
        ref = {(i.name.decode(), v.name.decode()): v.reference for i in ex.slave_infos()
               for v in ex.slave_variables(i.index)}
        pl, sp = idx["plant"], idx["setpoints"]
        err, contact, n = [], 0, 6000  # 60 s on the file's 0.01 s base step
        for _ in range(n):
            ex.step(1)
            p = obs.last_real_values(pl, [ref[("plant", "pitch_true")]])[0]
            r = obs.last_real_values(sp, [ref[("setpoints", "pitch_ref")]])[0]
            contact += obs.last_real_values(pl, [ref[("plant", "stop_contact")]])[0] > 0
            err.append(p - r)
        e = np.array(err[1000:])  # after the first 10 s
        print(json.dumps({"rms_pitch_error": float(np.sqrt(np.mean(e ** 2))), "contact_rows": int(contact),
                          "t": ex.status().current_time * 1e-9}))
    """, bundle)
    print(f"\nlibcosim, bundle ssp/testbed_physicallqr_one_by_one.ssp: {report}")
    assert report["contact_rows"] == 0
    assert report["rms_pitch_error"] < 1.0  # our Gauss-Seidel: 0.44 deg
