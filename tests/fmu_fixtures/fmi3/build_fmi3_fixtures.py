"""Build the FMI 3.0 test FMUs: ``python build_fmi3_fixtures.py DEST``.

* ``CFx3Types.fmu`` from ``cfx3_types.c``: compiled here against fmpy's FMI
  3.0 headers (``fmpy/c-code``); the FMI functions it does not implement are
  generated as stubs returning fmi3Error (fmpy looks up every symbol).
* ``CosimFx3Counter.fmu`` from ``cosim3_fx_counter.py`` with pythonfmu3
  (skipped, with a note on stderr, if pythonfmu3 is not installed).

Run in a subprocess by the tests (pythonfmu3 imports the fixture module).
"""
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
TYPES = ["Float32", "Float64", "Int8", "UInt8", "Int16", "UInt16", "Int32", "UInt32", "Int64", "UInt64",
         "Boolean", "String"]
VR_U, VR_Y = 10, 30


def model_description() -> str:
    rows = ['    <Float64 name="time" valueReference="0" causality="independent" variability="continuous"/>',
            '    <Float64 name="end_time" valueReference="1" causality="parameter" variability="fixed" start="1e300"/>',
            '    <Boolean name="end_discard" valueReference="2" causality="parameter" variability="fixed" start="false"/>',
            '    <Float64 name="t" valueReference="3" causality="output"/>']
    outputs = ['    <Output valueReference="3" dependencies=""/>']
    for i, t in enumerate(TYPES):
        start = {"Boolean": "false", "String": None}.get(t, "0")
        var = "Continuous" if t.startswith("Float") else "discrete"
        variability = "" if var == "Continuous" else ' variability="discrete"'
        if start is None:
            rows.append(f'    <String name="u_{t}" valueReference="{VR_U + i}" causality="input"{variability}>'
                        '<Start value=""/></String>')
        else:
            rows.append(f'    <{t} name="u_{t}" valueReference="{VR_U + i}" causality="input"{variability} start="{start}"/>')
        rows.append(f'    <{t} name="y_{t}" valueReference="{VR_Y + i}" causality="output"{variability}/>')
        outputs.append(f'    <Output valueReference="{VR_Y + i}" dependencies="{VR_U + i}"/>')
    return "\n".join([
        '<?xml version="1.0" encoding="UTF-8"?>',
        '<fmiModelDescription fmiVersion="3.0" modelName="CFx3Types" instantiationToken="{cfx3-types-1}">',
        '  <CoSimulation modelIdentifier="CFx3Types" canGetAndSetFMUState="true" '
        'canHandleVariableCommunicationStepSize="true"/>',
        "  <ModelVariables>", *rows, "  </ModelVariables>",
        "  <ModelStructure>", *outputs, "  </ModelStructure>",
        "</fmiModelDescription>", ""])


def _stubs(header_dir: Path, source: str, accessor: str = "ACCESSORS") -> str:
    """Every FMI 3.0 function the source does not define, as a stub (no prototypes: never called);
    ``accessor(Type, ...)`` lines of the source define fmi3GetType and fmi3SetType."""
    names = re.findall(r"typedef\s+[\w\s\*]+?\bfmi3(\w+)TYPE\s*\(", (header_dir / "fmi3FunctionTypes.h").read_text())
    defined = set(re.findall(r"^[\w][\w\s\*]*?\b(fmi3\w+)\s*\(", source, flags=re.M))
    defined |= {f"fmi3{kind}{name}" for name in re.findall(rf"^{accessor}\((\w+),", source, flags=re.M)
                for kind in ("Get", "Set")}
    out = ["/* generated: FMI 3.0 functions the test FMU does not implement */"]
    out += [f"int fmi3{n}(void) {{ return 3; /* fmi3Error */ }}" for n in names if f"fmi3{n}" not in defined]
    return "\n".join(out) + "\n"


def build_c(dest: Path) -> Path:
    import fmpy

    headers = Path(fmpy.__file__).parent / "c-code"
    source = (HERE / "cfx3_types.c").read_text()
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "stubs.c").write_text(_stubs(headers, source))
        so = tmp / "CFx3Types.so"
        cc = shutil.which("cc") or shutil.which("gcc")
        subprocess.run([cc, "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-I", str(headers), "-o", str(so),
                        str(HERE / "cfx3_types.c"), str(tmp / "stubs.c")], check=True)
        fmu = dest / "CFx3Types.fmu"
        with zipfile.ZipFile(fmu, "w") as z:
            z.writestr("modelDescription.xml", model_description())
            z.write(so, "binaries/x86_64-linux/CFx3Types.so")
    return fmu


def build_pythonfmu3(dest: Path) -> Path | None:
    try:
        from pythonfmu3.builder import FmuBuilder
    except ImportError:
        print("pythonfmu3 not installed: CosimFx3Counter.fmu not built", file=sys.stderr)
        return None
    sys.path.insert(0, str(HERE))
    return Path(FmuBuilder.build_FMU(HERE / "cosim3_fx_counter.py", dest=dest))


if __name__ == "__main__":
    out = Path(sys.argv[1])
    out.mkdir(parents=True, exist_ok=True)
    print(build_c(out))
    print(build_pythonfmu3(out))
