"""The Python modules a pythonfmu FMU carries: its script's import closure,
under a package name of its own.

Build time only.  Every pythonfmu FMU in one process shares ``sys.modules``
(docs/design.md section 5), so two FMUs that bundle a package of the same
name would share the copy of whichever loaded first: with per-FMU bundles
the second FMU would miss its modules, and with FMUs of two releases it
would silently run the other release's code.  So each FMU's project modules
are *vendored* (the technique of pip's ``_vendor``): copied under a private
top-level package ``_qfmu_<hash>`` (hash of the bundled files: the same
modules, byte for byte, get the same name and load once) and their absolute
imports of project packages rewritten to it.  Relative imports, the standard
library, numpy and pythonfmu are left alone.

The closure is static: every ``import`` / ``from ... import`` statement of a
bundled module, at any depth (also inside functions, so a design-time helper
called at run time still finds its modules), that names a project package -
a folder with ``__init__.py`` (or a module file) in one of the source roots.
Imports built from strings (``importlib.import_module``) are not followed.
"""
from __future__ import annotations

import ast
import hashlib
import re
from dataclasses import dataclass
from pathlib import Path
from typing import Iterable, Sequence

__all__ = ["Bundle", "BundleError", "bundle_script", "import_closure"]

#: Top-level names never vendored (pythonfmu ships itself in every FMU).
EXTERNAL = frozenset({"pythonfmu", "numpy", "scipy"})
_PREFIX = "_qfmu_"


class BundleError(ValueError):
    """The script's modules cannot be bundled (the message names module, file and line)."""


@dataclass(frozen=True)
class Bundle:
    """The vendored modules of one FMU.

    ``files`` maps names under ``resources/`` to file contents: the rewritten
    script (``<Script>.py``) and ``<prefix>/<package>/.../<module>.py``.
    ``modules`` are the bundled project modules (dotted names, unprefixed).
    """

    prefix: str
    modules: tuple[str, ...]
    files: dict[str, bytes]


def _locate(name: str, roots: Sequence[Path]) -> Path | None:
    """File of project module ``name`` (``a.b`` -> ``root/a/b.py`` or ``root/a/b/__init__.py``), or None."""
    parts = name.split(".")
    if parts[0] in EXTERNAL:
        return None
    for root in roots:
        base = root.joinpath(*parts)
        for cand in (base / "__init__.py", base.with_suffix(".py")):
            if cand.is_file():
                # a project package must be one from its top: root/a/__init__.py (or root/a.py)
                top = root / parts[0]
                if (top / "__init__.py").is_file() or top.with_suffix(".py").is_file():
                    return cand
    return None


def _is_project(top: str, roots: Sequence[Path]) -> bool:
    return _locate(top, roots) is not None


def _package_of(module: str, path: Path) -> str:
    return module if path.name == "__init__.py" else module.rpartition(".")[0]


def _imports(tree: ast.AST, module: str, path: Path) -> Iterable[tuple[ast.stmt, str, list[str]]]:
    """Per import statement: the node, the absolute module it names, and the names it takes from it."""
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield node, alias.name, []
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                pkg = _package_of(module, path).split(".") if module else [""]
                if not pkg[0]:
                    raise BundleError(f"{path}:{node.lineno}: relative import outside a package "
                                      "(an FMU script imports its modules absolutely)")
                if node.level - 1 > len(pkg) - 1:
                    raise BundleError(f"{path}:{node.lineno}: relative import beyond the top of package "
                                      f"{pkg[0]!r}")
                base = ".".join(pkg[:len(pkg) - (node.level - 1)])
                target = f"{base}.{node.module}" if node.module else base
            else:
                target = node.module
            yield node, target, [a.name for a in node.names]


def import_closure(script: Path, roots: Sequence[Path]) -> dict[str, Path]:
    """Project modules the script imports, directly or through other project
    modules, with their parent packages: ``{dotted name: file}``, sorted."""
    script = Path(script).resolve()
    roots = [Path(r).resolve() for r in roots]
    found: dict[str, Path] = {}
    todo: list[tuple[str, Path]] = [("", script)]  # "" = the script itself (not bundled under the prefix)
    seen_files: set[Path] = set()
    while todo:
        module, path = todo.pop()
        if path in seen_files:
            continue
        seen_files.add(path)
        try:
            tree = ast.parse(path.read_bytes(), filename=str(path))
        except SyntaxError as e:
            raise BundleError(f"{path}:{e.lineno}: cannot parse: {e.msg}") from e
        for node, target, names in _imports(tree, module, path):
            top = target.split(".")[0]
            if not _is_project(top, roots):
                continue
            parts = target.split(".")
            wanted = [".".join(parts[:i]) for i in range(1, len(parts) + 1)]
            if _locate(target, roots) is None:
                raise BundleError(f"{path}:{node.lineno}: imports {target!r}, which is not a module of "
                                  f"project package {top!r} (looked in {', '.join(map(str, roots))})")
            for n in names:  # `from pkg import module` takes a submodule
                if n != "*" and _locate(f"{target}.{n}", roots) is not None:
                    wanted.append(f"{target}.{n}")
            for name in wanted:
                if name not in found:
                    found[name] = _locate(name, roots)
                    todo.append((name, found[name]))
    return dict(sorted(found.items()))


def _line_offsets(source: bytes) -> list[int]:
    offsets = [0]
    for line in source.splitlines(keepends=True):
        offsets.append(offsets[-1] + len(line))
    return offsets


def _rewrite(source: bytes, path: Path, module: str, prefix: str, roots: Sequence[Path]) -> bytes:
    """``source`` with every absolute import of a project package moved under ``prefix``
    (line numbers unchanged, so tracebacks point at the same lines)."""
    tree = ast.parse(source, filename=str(path))
    lines = _line_offsets(source)
    edits: list[tuple[int, int, bytes]] = []  # (start, end, replacement), byte offsets

    def at(lineno: int, col: int) -> int:
        return lines[lineno - 1] + col  # ast columns are UTF-8 byte offsets

    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and node.level == 0 and _is_project(node.module.split(".")[0], roots):
            start = at(node.lineno, node.col_offset)
            m = re.compile(rb"from\s+" + re.escape(node.module.encode())).match(source, start)
            if m is None:
                raise BundleError(f"{path}:{node.lineno}: cannot rewrite this import (write it as "
                                  f"'from {node.module} import ...' on one line)")
            edits.append((start, m.end(), f"from {prefix}.{node.module}".encode()))
        elif isinstance(node, ast.Import):
            project = [a for a in node.names if _is_project(a.name.split(".")[0], roots)]
            if not project:
                continue
            if len(node.names) == 1 and node.names[0].asname is None and "." not in node.names[0].name:
                # `import pkg` binds pkg: `from <prefix> import pkg` binds the same name
                edits.append((at(node.lineno, node.col_offset), at(node.end_lineno, node.end_col_offset),
                              f"from {prefix} import {node.names[0].name}".encode()))
                continue
            for a in project:
                if a.asname is None:
                    raise BundleError(f"{path}:{node.lineno}: 'import {a.name}' binds the project package "
                                      f"name itself; bundled FMU code writes 'import {a.name} as x' or "
                                      f"'from {a.name.rpartition('.')[0] or a.name} import ...'")
                start = at(a.lineno, a.col_offset)
                edits.append((start, start + len(a.name.encode()), f"{prefix}.{a.name}".encode()))
    out = bytearray(source)
    for start, end, text in sorted(edits, reverse=True):
        out[start:end] = text
    result = bytes(out)
    try:
        compile(result, str(path), "exec", dont_inherit=True)
    except SyntaxError as e:  # a bug of this module, not of the user's code
        raise BundleError(f"{path}:{e.lineno}: the rewritten imports do not compile: {e.msg}") from e
    return result


def bundle_script(script: Path, roots: Sequence[Path]) -> Bundle:
    """Vendor the import closure of ``script`` (see the module docstring).

    Raises
    ------
    BundleError
        If an import names a project package's module that does not exist, a
        relative import leaves its package, or an import cannot be rewritten.
    """
    script = Path(script).resolve()
    roots = [Path(r).resolve() for r in roots]
    closure = import_closure(script, roots)
    digest = hashlib.sha256(b"qfmu-bundle-1\0")
    for name, path in closure.items():
        digest.update(name.encode() + b"\0" + path.read_bytes() + b"\0")
    prefix = _PREFIX + digest.hexdigest()[:12]
    files: dict[str, bytes] = {
        f"{prefix}/__init__.py": (f'"""Project modules vendored into an FMU by fmu_support.bundle '
                                  f'({len(closure)} modules)."""\n').encode(),
    }
    for name, path in closure.items():
        rel = "/".join(name.split(".")) + ("/__init__.py" if path.name == "__init__.py" else ".py")
        files[f"{prefix}/{rel}"] = _rewrite(path.read_bytes(), path, name, prefix, roots)
    files[script.name] = _rewrite(script.read_bytes(), script, "", prefix, roots)
    return Bundle(prefix=prefix, modules=tuple(closure), files=files)
