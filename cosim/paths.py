"""Path resolution of FMU files, remembered per process (:func:`resolved`).

A run resolves the same few FMU paths a few dozen times (the system, its
validation, the model-description cache, the extraction, the pool); each
``Path.resolve`` is an ``lstat`` per path component.
"""
from __future__ import annotations

import os
from pathlib import Path

__all__ = ["resolved"]

#: absolute path as written -> (its resolution, the (device, inode) of the file then)
_RESOLVED: dict[str, tuple[Path, tuple[int, int]]] = {}


def resolved(path: Path) -> Path:
    """``path.resolve()``, remembered per process: a remembered resolution is used
    only while ``path`` and it still name the same file (same device and inode by
    ``os.stat``, two calls instead of an lstat per path component), so a symlink
    moved to another file, or a file removed, resolves afresh."""
    key = str(path)
    hit = _RESOLVED.get(key)
    if hit is not None:
        try:
            st, st_hit = os.stat(key), os.stat(hit[0])
        except OSError:
            st = st_hit = None
        if st is not None and (st.st_dev, st.st_ino) == hit[1] == (st_hit.st_dev, st_hit.st_ino):
            return hit[0]
    out = path.resolve()
    try:
        st = os.stat(out)
    except OSError:  # not (yet) a file: nothing to remember
        return out
    _RESOLVED[key] = (out, (st.st_dev, st.st_ino))
    return out
