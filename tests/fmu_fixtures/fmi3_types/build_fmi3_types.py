"""Build the FMI 3.0 test FMU with every kind of variable: ``python build_fmi3_types.py DEST``.

``Fmi3Types.fmu`` from ``fmi3_types.c`` and ``modelDescription.xml`` (beside
this file), compiled with the host C compiler against fmpy's FMI 3.0 headers
(``fmpy/c-code``); the FMI functions the C file does not define are generated
as stubs returning fmi3Error (fmpy looks up every FMI 3.0 symbol), as for
``tests/fmu_fixtures/fmi3/build_fmi3_fixtures.py``.  Also importable:
:func:`build` (the tests' fixture calls it).
"""
from __future__ import annotations

import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

HERE = Path(__file__).resolve().parent
NAME = "Fmi3Types"


def compiler() -> str | None:
    """The host C compiler (cc or gcc), None when there is none."""
    return shutil.which("cc") or shutil.which("gcc")


def _stubs(header_dir: Path, source: str) -> str:
    """Every FMI 3.0 function the source does not define, as a stub (the fixtures' shared writer)."""
    sys.path.insert(0, str(HERE.parent / "fmi3"))
    from build_fmi3_fixtures import _stubs as stubs

    return stubs(header_dir, source, accessor="ACCESS")


def model_description(name: str = NAME, keep: set[str] | None = None) -> str:
    """modelDescription.xml with model identifier ``name``; with ``keep``, only those
    variables (and their ModelStructure outputs): the same C code behind fewer variables."""
    import xml.etree.ElementTree as ET

    root = ET.parse(HERE / "modelDescription.xml").getroot()
    root.find("CoSimulation").set("modelIdentifier", name)
    root.set("modelName", name)
    if keep is not None:
        variables = root.find("ModelVariables")
        kept = set()
        for v in list(variables):
            if v.get("name") in keep:
                kept.add(v.get("valueReference"))
            else:
                variables.remove(v)
        structure = root.find("ModelStructure")
        for o in list(structure):
            if o.get("valueReference") not in kept:
                structure.remove(o)
            elif o.get("dependencies"):
                o.set("dependencies", " ".join(d for d in o.get("dependencies").split() if d in kept))
    return ET.tostring(root, encoding="unicode")


def build(dest: Path, name: str = NAME, keep: set[str] | None = None) -> Path:
    """Compile and zip ``dest/<name>.fmu`` (:func:`model_description`); raises
    RuntimeError without a C compiler."""
    import fmpy

    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler (cc or gcc) on PATH: cannot build the FMI 3.0 test FMU")
    headers = Path(fmpy.__file__).parent / "c-code"
    source = HERE / "fmi3_types.c"
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        (tmp / "stubs.c").write_text(_stubs(headers, source.read_text()))
        so = tmp / f"{name}.so"
        subprocess.run([cc, "-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Werror", "-I", str(headers),
                        "-o", str(so), str(source), str(tmp / "stubs.c")], check=True)
        fmu = dest / f"{name}.fmu"
        with zipfile.ZipFile(fmu, "w") as z:
            z.writestr("modelDescription.xml", model_description(name, keep))
            z.write(so, f"binaries/x86_64-linux/{name}.so")
    return fmu


if __name__ == "__main__":
    print(build(Path(sys.argv[1])))
