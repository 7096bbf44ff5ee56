"""Per-FMU module bundles (fmu_support.bundle): each pythonfmu FMU carries its
script's import closure, vendored under a package name of its own.

The isolation test fails on whole-package bundles: two FMUs shipping a module
of the same name with different contents then share whichever loaded first.
"""
from __future__ import annotations

import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import pytest

import build_fmus
from fmu_support.build import FmuBuildError, build_fmu, bundled_modules
from fmu_support.bundle import BundleError, bundle_script

from helpers import clean_env

ROOT = Path(__file__).resolve().parent.parent


def _write(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        p = root / name
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(textwrap.dedent(text))


# ---------------------------------------------------------------------- the project's FMUs
def test_each_fmu_carries_exactly_its_import_closure(fmu_dir):
    for spec in build_fmus.FMUS:
        closure = bundled_modules(build_fmus.SOURCES / f"{spec.name}.py")
        names = zipfile.ZipFile(fmu_dir / f"{spec.name}.fmu").namelist()
        ours = {n for n in names if n.startswith("resources/") and n.endswith(".py")
                and not n.startswith("resources/pythonfmu/")}
        prefix = {n.split("/")[1] for n in ours if n.count("/") > 1}
        assert len(prefix) == 1, (spec.name, prefix)
        (prefix,) = prefix
        expected = {f"resources/{spec.name}.py", f"resources/{prefix}/__init__.py"} | {
            f"resources/{prefix}/" + "/".join(m.split(".")) + ("/__init__.py" if p.name == "__init__.py" else ".py")
            for m, p in closure.items()}
        assert ours == expected, spec.name
        # no package of the repository sits at the top of resources/ any more
        assert not any(n.startswith(f"resources/{top}/") for n in names
                       for top in ("controller_fmu", "plant_model", "sysid", "signals", "prng", "fmu_support"))


def test_controller_fmus_no_longer_ship_other_controllers():
    def closure(name):
        return set(bundled_modules(build_fmus.SOURCES / f"{name}.py"))

    gs = closure("GainScheduledARX")
    assert {"controller_fmu.gain_scheduled_arx", "sysid.arx", "sysid.statespace"} <= gs
    assert not {"controller_fmu.quad6", "controller_fmu.rbfarx_lqr", "controller_fmu.testbed_lqg",
                "controller_fmu.physical_lqr", "sysid.rbfarx"} & gs
    assert "sysid.rbfarx" in closure("RBFARXLQR")
    assert not {m for m in closure("QuadrotorTestbed") if m.startswith(("controller_fmu", "sysid", "signals"))}
    assert closure("Trajectory") == {"fmu_support", "fmu_support.shell", "signals", "signals.choices",
                                     "signals.trajectory"}


# ---------------------------------------------------------------------- isolation
_PROBE = '''
    """Probe: its output is a constant of a module of package probe_pkg."""
    from fmu_support.shell import ShellSlave as Fmi2Slave
    from probe_pkg.{module} import VALUE


    class {name}(Fmi2Slave):
        description = "bundle isolation probe"

        def __init__(self, **kwargs):
            super().__init__(**kwargs)
            self.add_output("y", "1", "the bundled constant", 0.0)

        def step(self, t, h):
            self.y = float(VALUE)
'''

_RUN = '''
import json, sys
from fmpy import extract, read_model_description
from fmpy.fmi2 import FMU2Slave

out = {}
fmus = []
for path in sys.argv[1:]:
    md = read_model_description(path)
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=md.modelName)
    f.instantiate(); f.setupExperiment(startTime=0.0); f.enterInitializationMode(); f.exitInitializationMode()
    fmus.append((md.modelName, f, [v.valueReference for v in md.modelVariables if v.name == "y"]))
for name, f, vr in fmus:
    f.doStep(0.0, 0.1)
    out[name] = f.getReal(vr)[0]
for _, f, _ in fmus:
    f.terminate(); f.freeInstance()
print(json.dumps(out))
'''


@pytest.fixture(scope="module")
def probes(tmp_path_factory):
    """Three FMUs: A and B bundle probe_pkg.value from two different source trees
    (1.0 and 2.0); C bundles probe_pkg.other only."""
    base = tmp_path_factory.mktemp("bundle")
    for tree, value in (("tree_a", 1.0), ("tree_b", 2.0)):
        _write(base / tree, {"probe_pkg/__init__.py": "", "probe_pkg/value.py": f"VALUE = {value}\n",
                             "probe_pkg/other.py": "VALUE = 3.0\n"})
    for name, tree, module in (("ProbeBundleA", "tree_a", "value"), ("ProbeBundleB", "tree_b", "value"),
                               ("ProbeBundleC", "tree_b", "other")):
        _write(base / "scripts" / name, {f"{name}.py": _PROBE.format(name=name, module=module)})
    out = base / "fmus"
    paths = {}
    for name, tree, _ in (("ProbeBundleA", "tree_a", 0), ("ProbeBundleB", "tree_b", 0), ("ProbeBundleC", "tree_b", 0)):
        sys.path.insert(0, str(base / tree))  # pythonfmu imports the script at build time
        try:
            paths[name] = build_fmu(base / "scripts" / name / f"{name}.py", out, source_roots=[base / tree, ROOT])
        finally:
            sys.path.remove(str(base / tree))
            for m in [m for m in sys.modules if m.startswith(("probe_pkg", "ProbeBundle"))]:
                del sys.modules[m]  # the next build imports its own tree's probe_pkg
    (base / "run.py").write_text(_RUN)
    return base, paths


def _run(base: Path, *fmus: Path) -> dict[str, float]:
    import json

    r = subprocess.run([sys.executable, str(base / "run.py"), *map(str, fmus)], capture_output=True, text=True,
                       timeout=120, env=clean_env(), cwd=base)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout)


def test_two_fmus_with_different_copies_of_one_module_each_run_their_own(probes):
    base, p = probes
    assert _run(base, p["ProbeBundleA"], p["ProbeBundleB"]) == {"ProbeBundleA": 1.0, "ProbeBundleB": 2.0}
    assert _run(base, p["ProbeBundleB"], p["ProbeBundleA"]) == {"ProbeBundleB": 2.0, "ProbeBundleA": 1.0}


def test_an_fmu_finds_its_module_when_another_fmu_loaded_the_package_first(probes):
    base, p = probes
    names = zipfile.ZipFile(p["ProbeBundleC"]).namelist()
    assert not any(n.endswith("probe_pkg/value.py") for n in names)  # C carries only what it runs
    assert _run(base, p["ProbeBundleA"], p["ProbeBundleC"]) == {"ProbeBundleA": 1.0, "ProbeBundleC": 3.0}


# ---------------------------------------------------------------------- the rewriting
def test_imports_are_rewritten_under_the_prefix_and_lines_kept(tmp_path):
    _write(tmp_path, {
        "pkg/__init__.py": "",
        "pkg/a.py": '''\
            """Docstring mentioning 'from pkg.b import X' (left alone)."""
            from __future__ import annotations
            import math
            import pkg
            import pkg.b as pb
            from pkg import b
            from . import c
            from .c import Z
            from pkg.b import (
                X,
            )


            def f():
                from pkg.d import W  # inside a function: bundled too
                return W + math.pi
            ''',
        "pkg/b.py": "X = 1\n",
        "pkg/c.py": "Z = 2\n",
        "pkg/d.py": "W = 3\n",
        "Script.py": "from pkg.a import f\nimport numpy\n",
    })
    b = bundle_script(tmp_path / "Script.py", [tmp_path])
    assert b.modules == ("pkg", "pkg.a", "pkg.b", "pkg.c", "pkg.d")
    p = b.prefix
    a = b.files[f"{p}/pkg/a.py"].decode()
    src = (tmp_path / "pkg" / "a.py").read_text()
    assert a.count("\n") == src.count("\n")
    assert "Docstring mentioning 'from pkg.b import X'" in a
    for line in (f"from {p} import pkg", f"import {p}.pkg.b as pb", f"from {p}.pkg import b", "from . import c",
                 "from .c import Z", f"from {p}.pkg.b import (", f"    from {p}.pkg.d import W  # inside a function: bundled too", "import math"):
        assert line in a.splitlines(), line
    assert b.files["Script.py"].decode() == f"from {p}.pkg.a import f\nimport numpy\n"
    # content-addressed: the same files give the same prefix, a change another
    assert bundle_script(tmp_path / "Script.py", [tmp_path]).prefix == p
    (tmp_path / "pkg" / "d.py").write_text("W = 4\n")
    assert bundle_script(tmp_path / "Script.py", [tmp_path]).prefix != p


@pytest.mark.parametrize("source, message", [
    ("import pkg.b\n", "'import pkg.b' binds the project package"),
    ("from pkg.missing import X\n", "imports 'pkg.missing', which is not a module of project package 'pkg'"),
    ("from . import b\n", "relative import outside a package"),
])
def test_unbundlable_imports_are_refused_by_file_and_line(tmp_path, source, message):
    _write(tmp_path, {"pkg/__init__.py": "", "pkg/b.py": "X = 1\n", "Script.py": "import os\n" + source})
    with pytest.raises(BundleError) as exc:
        bundle_script(tmp_path / "Script.py", [tmp_path])
    assert message in str(exc.value) and f"{tmp_path / 'Script.py'}:2" in str(exc.value)


def test_build_fmu_names_the_script_when_bundling_fails(tmp_path):
    _write(tmp_path, {"BadProbe.py": "from fmu_support.no_such_module import X\n"})
    with pytest.raises(FmuBuildError, match=r"BadProbe.py: its modules cannot be bundled: .*BadProbe.py:1: "
                                            r"imports 'fmu_support.no_such_module'"):
        build_fmu(tmp_path / "BadProbe.py", tmp_path / "out")
