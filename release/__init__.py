"""The release bundle: one zip a user of another tool downloads alone (``make dist``).

Laid out the way the Modelica Reference-FMUs publish theirs::

    quadrotor-fmus-<version>/
        README.md          each FMU: interfaces, platforms, variables with units
        LICENSE.txt
        SHA256SUMS         one line per file (sha256sum -c reads it)
        fmi2/<Name>.fmu    native C, FMI 2.0 (the plants also Model Exchange)
        fmi3/<Name>.fmu    native C, FMI 3.0
        pythonfmu/<Name>.fmu   FMI 2.0 CS built with pythonfmu (needs Python + numpy/scipy)
        ssp/<system>.ssp   every shipped system, its native FMI 2.0 FMUs inside
        masterbench/<case>.ssp   the master benchmark's cases, FMUs inside

Every FMU carries every platform's binaries the build made (see build_fmus.py) and
``sources/``. ``build_bundle`` reads what ``build_fmus.py`` wrote; it builds nothing.
"""
from __future__ import annotations

import hashlib
import tempfile
import tomllib
import zipfile
from pathlib import Path
from xml.etree import ElementTree as ET

ROOT = Path(__file__).resolve().parent.parent

__all__ = ["build_bundle", "version", "fmu_summary"]

FLAVOUR_DIRS = (("fmi2", "native"), ("fmi3", "fmi3"), ("pythonfmu", "."))


def version() -> str:
    """The project's version (pyproject.toml)."""
    with open(ROOT / "pyproject.toml", "rb") as f:
        return tomllib.load(f)["project"]["version"]


def fmu_summary(fmu: Path) -> dict:
    """Interfaces, platforms and variables of one FMU, from its modelDescription and binaries."""
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
        platforms = sorted({n.split("/")[1] for n in z.namelist() if n.startswith("binaries/") and n.count("/") >= 2
                            and not n.endswith("/")})
        has_sources = any(n.startswith("sources/") for n in z.namelist())
    interfaces = [k for k, tag in (("CS", "CoSimulation"), ("ME", "ModelExchange")) if root.find(tag) is not None]
    variables = []
    fmi3 = root.get("fmiVersion", "").startswith("3")
    for el in root.find("ModelVariables"):
        if fmi3:
            typ, unit, name = el.tag, el.get("unit"), el.get("name")
        else:
            typ, unit, name = el[0].tag, el[0].get("unit"), el.get("name")
        causality = el.get("causality", "local")
        if causality in ("parameter", "input", "output"):
            variables.append({"name": name, "causality": causality, "type": typ, "unit": unit or "",
                              "description": el.get("description", "")})
    return {"name": fmu.stem, "fmiVersion": root.get("fmiVersion"), "description": root.get("description", ""),
            "interfaces": interfaces, "platforms": platforms, "sources": has_sources, "variables": variables}


def _readme(ver: str, fmus: dict[str, list[Path]], ssps: list[Path], cases: list[Path]) -> str:
    lines = [f"# Quadrotor attitude-control FMUs {ver}", "",
             "The FMI co-simulation set for quadrotor attitude control: the nonlinear 3-DOF testbed of Wu et al. "
             "2013 and the 6-DOF quadrotor of Islam et al. as plants, their controllers (physical-model LQR, ARX "
             "gain-scheduled LQR, RBF-ARX global LQR, LQG; 6-DOF LQR and LQG) and signal FMUs. Connect them by "
             "matching names, or open one of the SSP files in `ssp/`.", "",
             "## Which file", "",
             "- `fmi2/`: C, FMI 2.0, no Python needed. The plants (QuadrotorTestbed, Quadrotor6DOF) offer Model "
             "Exchange and Co-Simulation in one FMU (pick Model Exchange to integrate them with your tool's "
             "solver); the controllers and signals are sampled, Co-Simulation only, and take any whole multiple "
             "of their sample period as communication step.",
             "- `fmi3/`: the same models, FMI 3.0.",
             "- `pythonfmu/`: FMI 2.0 Co-Simulation built with pythonfmu: the host needs Python 3 with numpy and "
             "scipy (and, for a C host, libpython preloaded). Prefer `fmi2/` or `fmi3/`.",
             "- `ssp/`: every shipped experiment as an SSP 1.0 file with its FMUs inside (libcosim: "
             "`osp:FixedStepAlgorithm` and per-component step hints are set).",
             "- `masterbench/`: the master benchmark's cases (exact answers), for people testing masters.",
             "", "Binaries: see each FMU's platforms below; `sources/` and `sources/buildDescription.xml` rebuild "
             "the native FMUs anywhere else (e.g. macOS).", "",
             "Check the download: `sha256sum -c SHA256SUMS`.", ""]
    for folder, paths in fmus.items():
        lines += [f"## {folder}/", ""]
        for p in paths:
            s = fmu_summary(p)
            lines += [f"### {s['name']} (FMI {s['fmiVersion']}; {' + '.join(s['interfaces'])}; "
                      f"binaries: {', '.join(s['platforms']) or 'none'}{'; sources' if s['sources'] else ''})", "",
                      s["description"], "", "| variable | causality | type | unit | description |",
                      "|---|---|---|---|---|"]
            for v in s["variables"]:
                d = v["description"].replace("|", "\\|")
                lines.append(f"| `{v['name']}` | {v['causality']} | {v['type']} | {v['unit']} | {d} |")
            lines.append("")
    lines += ["## ssp/", ""] + [f"- `{p.name}`" for p in ssps] + [""]
    lines += ["## masterbench/", ""] + [f"- `{p.name}`" for p in cases] + [""]
    return "\n".join(lines)


def _ssps(fmu_dir: Path, systems: Path, dest: Path) -> list[Path]:
    import cosim

    out = []
    for ssd in sorted(systems.glob("*.ssd")):
        system = cosim.load_system(ssd).with_fmu_dir(fmu_dir)
        out.append(cosim.write_ssp(system, dest / f"{ssd.stem}.ssp"))
    return out


def build_bundle(out_dir: Path = ROOT / "dist", fmus: Path = ROOT / "fmus", systems: Path = ROOT / "systems",
                 masterbench: Path | None = None) -> Path:
    """Write ``out_dir/quadrotor-fmus-<version>.zip`` from the built FMUs; returns its path.

    Raises FileNotFoundError naming what is missing (run ``python build_fmus.py`` first).
    """
    ver = version()
    top = f"quadrotor-fmus-{ver}"
    masterbench = fmus / "masterbench" if masterbench is None else masterbench
    found: dict[str, list[Path]] = {}
    for folder, sub in FLAVOUR_DIRS:
        d = fmus / sub
        found[folder] = sorted(d.glob("*.fmu"))
        if not found[folder]:
            raise FileNotFoundError(f"no FMUs in {d}: run python build_fmus.py first")
    cases = sorted(masterbench.glob("*.ssp"))
    if not cases:
        raise FileNotFoundError(f"no master benchmark cases in {masterbench}: run python build_fmus.py first")
    license_file = ROOT / "LICENSE.txt"
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    out = out_dir / f"{top}.zip"
    with tempfile.TemporaryDirectory() as tmp:
        ssps = _ssps(fmus / "native", systems, Path(tmp))
        files: list[tuple[str, Path | bytes]] = [("LICENSE.txt", license_file)]
        files += [(f"{folder}/{p.name}", p) for folder, paths in found.items() for p in paths]
        files += [(f"ssp/{p.name}", p) for p in ssps]
        files += [(f"masterbench/{p.name}", p) for p in cases]
        files.append(("README.md", _readme(ver, found, ssps, cases).encode()))
        sums = []
        tmp_out = out.with_suffix(".zip.tmp")
        with zipfile.ZipFile(tmp_out, "w", zipfile.ZIP_DEFLATED) as z:
            for arc, src in files:
                data = src if isinstance(src, bytes) else Path(src).read_bytes()
                z.writestr(f"{top}/{arc}", data)
                sums.append(f"{hashlib.sha256(data).hexdigest()}  {arc}")
            z.writestr(f"{top}/SHA256SUMS", "\n".join(sums) + "\n")
        tmp_out.replace(out)
    return out
