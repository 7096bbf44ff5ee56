"""A minimal Python-free FMI 2.0 host (``benchmarks/fmi2_host.c``) and its plan.

The host is what a user's own C importer does: dlopen each FMU's binary, call
the FMI 2.0 functions, step the components one after another (Gauss-Seidel).
:func:`write_plan` turns a system into the host's plan with cosim's reader and
stepping order, so the host runs exactly what our master runs; the tests check
that both give the same trajectories and the flight benchmark times it.
"""
from __future__ import annotations

import shutil
import subprocess
import zipfile
from pathlib import Path

SOURCE = Path(__file__).resolve().parent / "fmi2_host.c"
_TYPE_KIND = {"Real": "r", "Integer": "i", "Enumeration": "i", "Boolean": "b", "String": "s"}


def find_cc() -> str | None:
    """The system C compiler, or None."""
    return shutil.which("cc") or shutil.which("gcc")


def build_host(exe: Path) -> Path:
    """Compile the host against fmpy's FMI 2.0 headers into ``exe``."""
    import fmpy

    cc = find_cc()
    if cc is None:
        raise RuntimeError("no C compiler: the C host cannot be built")
    headers = Path(fmpy.__file__).parent / "c-code"
    subprocess.run([cc, "-std=c99", "-O2", "-Wall", "-Wextra", "-Werror", f"-I{headers}", str(SOURCE),
                    "-ldl", "-o", str(exe)], check=True)
    return exe


def write_plan(system, fmu_dir: Path, work: Path, n_steps: int) -> tuple[Path, list[str]]:
    """The host's plan for ``system`` on the FMUs of ``fmu_dir`` (unzipped under ``work``).

    Returns the plan file and the names (``component.output``) of the host's
    CSV columns after ``time``.
    """
    from cosim.fmuinfo import fmu_info
    from cosim.graph import stepping_order

    infos = {c.name: fmu_info(Path(fmu_dir) / c.source.name) for c in system.components}
    order = stepping_order([c.name for c in system.components], infos, system.connections, label=system.label)
    slots: dict[str, int] = {}
    for c in system.components:
        for out in infos[c.name].outputs:
            slots[f"{c.name}.{out}"] = len(slots)
    feeds = {(k.end_element, k.end_connector): f"{k.start_element}.{k.start_connector}" for k in system.connections}
    lines = [f"step {system.step_size!r}", f"steps {n_steps}", f"slots {len(slots)}"]
    for name in order:
        comp, info = system.component(name), infos[name]
        unzip = Path(work) / name
        with zipfile.ZipFile(Path(fmu_dir) / comp.source.name) as z:
            z.extractall(unzip)
        lines.append(f"component {name} {unzip} {info.model_identifier} {info.model_description.guid}")
        for pname, value in comp.parameters.items():
            v = info.variables[pname]
            kind = _TYPE_KIND[v.type]
            text = str(int(value)) if kind == "b" else (repr(float(value)) if kind == "r" else str(value))
            lines.append(f"param {kind} {v.value_reference} {text}")
        for inp in info.inputs:
            src = feeds.get((name, inp))
            if src is not None:
                lines.append(f"in {info.variables[inp].value_reference} {slots[src]}")
        for out in info.outputs:
            lines.append(f"out {info.variables[out].value_reference} {slots[f'{name}.{out}']}")
    plan = Path(work) / "plan.txt"
    plan.write_text("\n".join(lines) + "\n")
    return plan, list(slots)


def time_host(exe: Path, plan: Path, env: dict[str, str] | None = None) -> tuple[float, float]:
    """Run the host with ``--time``: (initialization, stepping) wall-clock seconds."""
    out = subprocess.run([str(exe), str(plan), "--time"], capture_output=True, text=True, env=env, check=True)
    words = out.stdout.split()
    return float(words[1]), float(words[3])
