"""The remembered path resolution of :mod:`cosim.paths` equals ``Path.resolve`` at every call,
also after the file system changed under it (a symlink moved, a file replaced or removed)."""
from __future__ import annotations

import os
from pathlib import Path

from cosim.paths import resolved


def test_resolution_follows_symlink_moves_replacements_and_removals(tmp_path):
    a, b = tmp_path / "a.fmu", tmp_path / "b.fmu"
    a.write_bytes(b"a")
    b.write_bytes(b"b")
    (tmp_path / "dir").mkdir()
    link = tmp_path / "dir" / "link.fmu"
    link.symlink_to(a)
    for _ in range(2):  # the second call is the remembered one
        assert resolved(link) == link.resolve() == a.resolve()
    link.unlink()
    link.symlink_to(b)  # the link moved to another file
    assert resolved(link) == link.resolve() == b.resolve()
    b.unlink()
    b.write_bytes(b"new b")  # the target replaced by a new file (a new inode)
    assert resolved(link) == link.resolve() == b.resolve()
    link.unlink()  # gone: resolved as Path.resolve does (non-strict)
    assert resolved(link) == link.resolve()
    link.write_bytes(b"a plain file now")
    assert resolved(link) == link.resolve() == link


def test_a_relative_path_resolves_against_the_current_folder(tmp_path, monkeypatch):
    for name in ("one", "two"):
        (tmp_path / name).mkdir()
        (tmp_path / name / "m.fmu").write_bytes(name.encode())
    for name in ("one", "two", "one"):
        monkeypatch.chdir(tmp_path / name)
        assert resolved(Path("m.fmu")) == (tmp_path / name / "m.fmu").resolve()
        assert os.path.samefile(resolved(Path("m.fmu")), "m.fmu")
