"""No function of the packages is longer than 80 lines unless it says why.

Every ``def`` of every module of the packages below is parsed with ``ast`` (methods and
nested functions included).  A function longer than :data:`MAX_LINES` lines, counted from
its ``def`` line to its last line, passes only if

* the line above its ``def`` (above its first decorator, if it has any) is a comment
  ``# long: <why>`` - that comment may be the last line of a block of comment lines - or
* it is in :data:`ALLOWED`, the explicit list of known exceptions, each with its reason.

Every entry of :data:`ALLOWED` must still name a long function, so the list shrinks when
the code it excuses is cut.
"""
from __future__ import annotations

import ast
import functools
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

MAX_LINES = 80

#: the packages checked (``systems`` holds no Python today: checked once it does)
PACKAGES = ("controller_fmu", "plant_model", "signals", "sysid", "metrics", "prng", "experiments",
            "masterbench", "benchmarks", "release", "systems", "fmu_support", "cosim")

#: known long functions, ``(file, qualified name) -> why``.  Issue 18 rewrites ``cosim``
#: (another branch): its long functions are listed here instead of cut twice.
ALLOWED: dict[tuple[str, str], str] = {
    ("cosim/cli.py", "main"): "issue 18 rewrites cosim",
    ("cosim/master.py", "Simulation.__init__"): "issue 18 rewrites cosim",
    ("cosim/me.py", "MeComponent.do_step"): "issue 18 rewrites cosim",
    ("cosim/ssp.py", "_build_tree"): "issue 18 rewrites cosim",
    ("cosim/__init__.py", "simulate"): "issue 18: one keyword per master option; the options object comes with the compiled loop",
    ("cosim/schemes.py", "Schemes.step"): "issue 18: the fused fixed-step loop, replaced by the compiled executor",
}


def long_functions(path: Path, max_lines: int = MAX_LINES) -> list[tuple[str, int, int, bool]]:
    """``(qualified name, def line, length, justified)`` of every function of ``path``
    longer than ``max_lines``; ``justified``: a ``# long:`` comment with a reason above it."""
    text = path.read_text()
    lines = text.splitlines()
    out = []

    def justified(node: ast.AST) -> bool:
        i = min([node.lineno] + [d.lineno for d in node.decorator_list]) - 2  # the line above, 0-based
        while i >= 0 and lines[i].strip().startswith("#"):
            c = lines[i].strip()
            if c.startswith("# long:") and c[len("# long:"):].strip():
                return True
            i -= 1
        return False

    def visit(node: ast.AST, prefix: str) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, (ast.FunctionDef, ast.AsyncFunctionDef)):
                name = prefix + child.name
                n = child.end_lineno - child.lineno + 1
                if n > max_lines:
                    out.append((name, child.lineno, n, justified(child)))
                visit(child, name + ".<locals>.")
            elif isinstance(child, ast.ClassDef):
                visit(child, prefix + child.name + ".")
            else:
                visit(child, prefix)

    visit(ast.parse(text, str(path)), "")
    return out


def checked_files() -> list[Path]:
    files = []
    for p in PACKAGES:
        for f in sorted((ROOT / p).rglob("*.py")):
            if "__pycache__" not in f.parts:
                files.append(f)
    return files


@functools.lru_cache(maxsize=None)
def _scan() -> tuple[tuple[str, str, int, int, bool], ...]:
    """``(file, name, line, length, justified)`` of every long function of the checked files."""
    return tuple((f.relative_to(ROOT).as_posix(), *row) for f in checked_files() for row in long_functions(f))


def test_no_unexplained_long_function():
    bad = [f"{rel}:{line} {name} is {n} lines (> {MAX_LINES}): cut it into named steps, "
           f"or say why on the line above its def: '# long: <why>'"
           for rel, name, line, n, ok in _scan() if not ok and (rel, name) not in ALLOWED]
    assert not bad, "\n".join(bad)


def test_every_allowed_entry_is_still_a_long_function():
    found = {(rel, name) for rel, name, *_ in _scan()}
    stale = [f"{k[0]} {k[1]}" for k in ALLOWED if k not in found]
    assert not stale, ("ALLOWED names functions that are no longer over "
                       f"{MAX_LINES} lines (or no longer exist): remove them: {stale}")


def test_the_packages_exist():
    for p in PACKAGES:
        assert (ROOT / p).is_dir(), p
    assert len(checked_files()) > 100


def test_the_checker(tmp_path):
    """Lengths from def to last line, decorators, methods, nested functions, the comment."""
    body = "".join(f"    x{i} = {i}\n" for i in range(79))
    f = tmp_path / "probe.py"
    f.write_text(
        "def exactly_80():\n" + body                       # def + 79 lines = 80: fine
        + "\n\ndef too_long():\n" + body + "    return 0\n"  # 81
        + "\n\n# long: a table written out\n@staticmethod\ndef said_why():\n" + body + "    return 0\n"
        + "\n\n# long:\ndef no_reason():\n" + body + "    return 0\n"
        + "\n\nclass K:\n    # long: one state machine\n    # (the reason may take two lines)\n"
        + "    def method(self):\n" + "".join("    " + ln + "\n" for ln in body.splitlines()) + "        pass\n"
        + "\n\ndef outer():\n    def inner():\n" + "".join("    " + ln + "\n" for ln in body.splitlines())
        + "        pass\n    return inner\n")
    got = {name: (n, ok) for name, _, n, ok in long_functions(f)}
    assert got == {"too_long": (81, False), "said_why": (81, True), "no_reason": (81, False),
                   "K.method": (81, True), "outer": (83, False), "outer.<locals>.inner": (81, False)}
