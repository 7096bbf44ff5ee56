"""The packages import only down the layer order of docs/design.md section 1.

Every import of every package module is parsed (module-level and inside
functions, absolute and relative), so an import hidden in a function cannot
point up the layers; the build script ``build_fmus.py`` sits on top with the
benchmarks. Also: no two modules of the project import each other, and the FMU
shells of ``fmu_sources/`` are exactly the FMUs ``build_fmus.py`` builds.
"""
from __future__ import annotations

import ast
import re
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _layer_order() -> list[str]:
    """The package column of the table in docs/design.md section 1, in order."""
    text = (ROOT / "docs" / "design.md").read_text()
    section = text.split("\n## 1.", 1)[1].split("\n## 2.", 1)[0]
    return re.findall(r"^\| `(\w+)` \|", section, flags=re.M)


LAYERS = _layer_order()
RANK = {p: i for i, p in enumerate(LAYERS)}
RANK["build_fmus"] = RANK["benchmarks"]  # the build script: top layer, beside the benchmarks


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def imports_of(path: Path, name: str | None = None) -> list[tuple[int, str]]:
    """``(line, absolute module)`` of every import in ``path`` (relative ones resolved)."""
    name = name or _module_name(path)
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    out = []
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out += [(node.lineno, a.name) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[:len(package) - node.level + 1]
                mod = ".".join(base + ([node.module] if node.module else []))
            else:
                mod = node.module or ""
            out.append((node.lineno, mod))
            # ``from pkg import module`` imports pkg.module too
            out += [(node.lineno, f"{mod}.{a.name}") for a in node.names if a.name != "*"]
    return out


def package_files() -> list[Path]:
    return sorted(f for p in LAYERS for f in (ROOT / p).rglob("*.py") if "__pycache__" not in f.parts)


def test_the_layer_table_names_every_package():
    assert LAYERS == ["prng", "plant_model", "signals", "metrics", "sysid", "controller_fmu", "fmu_support",
                      "cosim", "experiments", "masterbench", "benchmarks", "release"]
    for p in LAYERS:
        assert (ROOT / p / "__init__.py").is_file(), p


def test_no_import_points_up_the_layers():
    bad: dict[tuple[str, int], str] = {}
    for f in package_files():
        rel = f.relative_to(ROOT)
        for line, mod in imports_of(f):
            top = mod.split(".")[0]
            if top in RANK and RANK[top] > RANK[rel.parts[0]]:
                bad.setdefault((str(rel), line), f"{rel}:{line} imports {mod} "
                                                 f"({top} is above {rel.parts[0]} in docs/design.md section 1)")
    assert not bad, "\n".join(bad[k] for k in sorted(bad))


def test_no_two_modules_import_each_other():
    files = {_module_name(f): f for f in package_files()}
    deps = {m: {mod for _, mod in imports_of(f) if mod in files and mod != m} for m, f in files.items()}
    # a module importing its own package's __init__ (or the reverse) is how packages re-export: not a cycle
    cycles = sorted({tuple(sorted((a, b))) for a, ds in deps.items() for b in ds
                     if a in deps.get(b, ()) and not (a.startswith(b + ".") or b.startswith(a + "."))})
    assert not cycles, f"modules importing each other: {cycles}"


def test_the_checker_sees_imports_hidden_in_functions(tmp_path):
    f = tmp_path / "probe.py"
    f.write_text("def f():\n    from cosim import simulate\n    from . import arx\n    import experiments.main\n")
    found = imports_of(f, "sysid.probe")
    assert (2, "cosim") in found and (3, "sysid.arx") in found and (4, "experiments.main") in found


def test_fmu_sources_are_the_fmus_build_fmus_builds():
    import build_fmus

    assert sorted(p.stem for p in (ROOT / "fmu_sources").glob("*.py")) == sorted(s.name for s in build_fmus.FMUS)
