"""Export a closed loop as ONE container FMU with fmu-manipulation-toolbox.

:func:`export_container` writes the toolbox's JSON description and runs
``fmucontainer -container loop.json -fmu-directory DIR`` (keys ``name,
step_size, fmu, link, input, output, start``).  The container then runs in
any FMI 2.0 importer (fmpy: ``fmpy.simulate_fmu(container,
output_interval=h, start_values=container_start_values(container))``).

What maps to what:

* each component's FMU is embedded as ``<component>_<FMU file>`` (so two
  components of one FMU file are two embedded FMUs, and the container's own
  local names never clash with the exposed outputs);
* every output of every component is exposed as ``<component>.<output>``
  (the field names of :class:`cosim.Result`);
* connections become links; parameters become start values, except
  strings that contain a space or are empty: fmu-manipulation-toolbox 2.0
  splits a string start value at spaces into array elements (and rejects
  it for a scalar port), so those are exposed as container parameters
  ``<component>.<parameter>`` with the value as their start value in the
  container's modelDescription.  A host must set them (fmpy does not apply
  start values by itself): :func:`container_start_values` lists them;
* ``sequential=False`` (default): the container's parallel mode, a Jacobi
  scheme equal to our ``algorithm="jacobi"``; ``sequential=True``: the
  embedded FMUs step one after another in our Gauss-Seidel stepping order,
  equal to ``algorithm="gauss-seidel"``.

Limits: one communication step for all (no multi-rate, no rejection: the
container has ``canGetAndSetFMUstate="false"``); algebraic loops are not
iterated.
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import xml.etree.ElementTree as ET
import zipfile
from pathlib import Path

from .fmuinfo import fmu_info
from .graph import stepping_order
from .system import System
from .validation import check_system

__all__ = ["export_container", "container_description", "container_start_values"]


def _embedded_name(component: str, source: Path) -> str:
    return f"{component}_{source.name}"


def _start_text(vtype: str, value) -> str | None:
    """The toolbox's start value text, or None when it cannot carry the value."""
    if vtype == "Boolean":
        return "true" if value else "false"
    if vtype in ("Integer", "Enumeration"):
        return str(int(value))
    if vtype == "Real":
        return repr(float(value))
    text = str(value)
    return None if (text == "" or any(ch.isspace() for ch in text)) else text


def container_description(system: System, *, sequential: bool = False, step: float | None = None) -> tuple[dict, dict[str, str]]:
    """The fmucontainer JSON description of ``system`` and the container
    parameters it exposes (name -> value) for string values it cannot start.

    Raises
    ------
    SystemValidationError
        If the system has problems (listed).
    ValueError
        If the system cannot become a container (no step size, multi-rate).
    """
    h = system.step_size if step is None else step
    check_system(system, stop_time=system.stop_time if system.stop_time is not None else system.start_time, step=h)
    multi = [c.name for c in system.components if c.step_multiple != 1]
    if multi:
        raise ValueError(f"{system.label}: a container has one step; multi-rate components {', '.join(multi)}")
    me = [c.name for c in system.components if getattr(c, "interface", "cs") == "me"]
    if me:
        raise ValueError(f"{system.label}: a container embeds Co-Simulation FMUs; component"
                         f"{'s' if len(me) > 1 else ''} {', '.join(me)} set to Model Exchange "
                         "(the container cannot integrate it)")
    infos = {c.name: fmu_info(system.resolve(c)) for c in system.components}
    names = [c.name for c in system.components]
    order = stepping_order(names, infos, system.connections, label=system.label) if sequential else names
    emb = {c.name: _embedded_name(c.name, system.resolve(c)) for c in system.components}
    desc: dict = {
        "name": "container.fmu",
        "step_size": float(h),
        "mt": False,
        "sequential": bool(sequential),
        "auto_link": False,
        "auto_input": False,
        "auto_output": False,
        "auto_parameter": False,
        "auto_local": False,
        "fmu": [emb[n] for n in order],
        "link": [[emb[k.start_element], k.start_connector, emb[k.end_element], k.end_connector]
                 for k in system.connections],
        "input": [],
        "output": [],
        "start": [],
    }
    exposed: dict[str, str] = {}
    for c in system.components:
        info = infos[c.name]
        for out in info.outputs:
            desc["output"].append([emb[c.name], out, f"{c.name}.{out}"])
        for pname, value in c.parameters.items():
            vtype = info.variables[pname].type
            text = _start_text(vtype, value)
            if text is None:
                desc["input"].append([f"{c.name}.{pname}", emb[c.name], pname])
                exposed[f"{c.name}.{pname}"] = str(value)
            else:
                desc["start"].append([emb[c.name], pname, text])
    return desc, exposed


def export_container(system: System, path: str | Path, *, sequential: bool = False,
                     step: float | None = None, keep_json: bool = True) -> Path:
    """Build ``path`` (a container FMU) from ``system`` with ``fmucontainer``.

    Parameters
    ----------
    system : System
    path : path-like
        The container FMU to write; its stem is the container's model identifier.
    sequential : bool
        Step the embedded FMUs one after another (Gauss-Seidel order) instead
        of in parallel (Jacobi).
    step : float, optional
        Container step (default: the system's step size).
    keep_json : bool
        Also write the JSON description beside the FMU (``<stem>.json``).

    Returns
    -------
    Path

    Raises
    ------
    RuntimeError
        If fmu-manipulation-toolbox is missing or ``fmucontainer`` fails
        (its log in the message).
    """
    path = Path(path).resolve()
    desc, exposed = container_description(system, sequential=sequential, step=step)
    desc["name"] = path.name
    with tempfile.TemporaryDirectory(prefix="cosim_container_") as tmp:
        work = Path(tmp)
        for c in system.components:
            shutil.copyfile(system.resolve(c), work / _embedded_name(c.name, system.resolve(c)))
        js = work / (path.stem + ".json")
        js.write_text(json.dumps(desc, indent=1))
        cmd = [sys.executable, "-c", "import sys; from fmu_manipulation_toolbox.cli.fmucontainer import fmucontainer; "
               "sys.exit(fmucontainer())", "-container", js.name, "-fmu-directory", str(work)]
        p = subprocess.run(cmd, cwd=work, capture_output=True, text=True, timeout=300)
        built = work / path.name
        if p.returncode != 0 or not built.is_file() or "CRITICAL" in p.stdout + p.stderr:
            raise RuntimeError(f"{system.label}: fmucontainer failed (exit {p.returncode}):\n{p.stdout}{p.stderr}")
        _patch_model_description(built, exposed)
        path.parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(built, path)
        if keep_json:
            shutil.copyfile(js, path.with_suffix(".json"))
    return path


def _patch_model_description(fmu: Path, values: dict[str, str]) -> None:
    """Write start values of exposed container parameters into the container's
    modelDescription, and keep in ``InitialUnknowns`` only the outputs the
    standard puts there (initial approx/calculated): the toolbox lists every
    output, which ``validate_fmu`` rejects when an embedded output is exact."""
    with zipfile.ZipFile(fmu) as z:
        entries = [(i, z.read(i.filename)) for i in z.infolist()]
    out = []
    for info, data in entries:
        if info.filename == "modelDescription.xml":
            root = ET.fromstring(data)
            svs = list(root.find("ModelVariables"))
            for sv in svs:
                if sv.get("name") in values:
                    sv[0].set("start", values[sv.get("name")])
            init = root.find("ModelStructure/InitialUnknowns")
            if init is not None:
                for u in list(init):
                    sv = svs[int(u.get("index")) - 1]
                    if sv.get("causality") == "output" and sv.get("initial", "calculated") == "exact":
                        init.remove(u)
                if not len(init):
                    root.find("ModelStructure").remove(init)
            data = ET.tostring(root, encoding="UTF-8", xml_declaration=True)
        out.append((info, data))
    with zipfile.ZipFile(fmu, "w", zipfile.ZIP_DEFLATED) as z:
        for info, data in out:
            z.writestr(info, data)


def container_start_values(fmu: str | Path) -> dict[str, str]:
    """Start values a host must set on a container made by :func:`export_container`:
    its String parameters (exposed because the toolbox cannot start them)."""
    with zipfile.ZipFile(fmu) as z:
        root = ET.fromstring(z.read("modelDescription.xml"))
    values = {}
    for sv in root.iter("ScalarVariable"):
        if sv.get("causality") == "parameter" and sv[0].tag == "String" and sv[0].get("start") is not None:
            values[sv.get("name")] = sv[0].get("start")
    return values
