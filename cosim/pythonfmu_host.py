"""What a Python host of pythonfmu FMUs works around (after every
instantiation, :mod:`cosim.component` calls :func:`dedupe_sys_path` and
:func:`guard_exit`).

1. pythonfmu inserts the FMU's resources folder into ``sys.path`` at every
   fmi2Instantiate (1,000 runs: 1,000 entries, and every import scans them
   all): the duplicates are removed.
2. A clean process exit (Linux).  pythonfmu 0.7 (pythonfmu-export) keeps its interpreter state in a global
``std::shared_ptr`` that is released twice at process exit: by its C++ static
destructor (an exit handler), then by ``finalizePythonInterpreter``, the
library's destructor function run by ``_dl_fini``, which decrements the use
count inside the freed control block.  valgrind shows the invalid access at
every exit of a Python host too; glibc notices it only now and then
(``corrupted double-linked list``, abort after the results were written).

The project's own FMUs carry a status shim that fixes this (see
``fmu_support/status_shim.c``).  For any other pythonfmu FMU the master does
the same from outside: it registers the library's ``finalizePythonInterpreter``
(a local symbol, found in the file's ``.symtab``) as a C exit handler after
the first instantiation, so it runs before the static destructor (handlers
run last-registered first) and resets the pointer while it is still valid;
both later releases then see an empty pointer.  The library is pinned
(``RTLD_NODELETE``, as pythonfmu's GNU unique symbols make it anyway) so the
handler's code stays mapped.  See ``tests/fmu_fixtures/heap_exit/``.
"""
from __future__ import annotations

import ctypes
import struct
import sys
import threading

__all__ = ["dedupe_sys_path", "guard_exit"]

_SYMBOL = b"finalizePythonInterpreter"
_RTLD_LAZY, _RTLD_NOLOAD, _RTLD_NODELETE = 0x1, 0x4, 0x1000
_checked: dict[tuple[int, str], bool] = {}  # (load address, file) of a library -> guarded; read once
_lock = threading.Lock()


class _DlInfo(ctypes.Structure):
    _fields_ = [("dli_fname", ctypes.c_char_p), ("dli_fbase", ctypes.c_void_p),
                ("dli_sname", ctypes.c_char_p), ("dli_saddr", ctypes.c_void_p)]


def local_function(path: str, name: bytes) -> int | None:
    """Offset of function ``name`` in the ``.symtab`` of the ELF64 file ``path`` (None if absent)."""
    try:
        with open(path, "rb") as f:
            data = f.read()
    except OSError:
        return None
    if data[:4] != b"\x7fELF" or data[4] != 2 or data[5] != 1:  # ELF64, little-endian
        return None
    (shoff,) = struct.unpack_from("<Q", data, 0x28)
    shentsize, shnum = struct.unpack_from("<HH", data, 0x3A)
    if not shoff or shentsize != 64 or shoff + shnum * 64 > len(data):
        return None
    sections = [struct.unpack_from("<IIQQQQIIQQ", data, shoff + 64 * i) for i in range(shnum)]
    for _, sh_type, _, _, offset, size, link, _, _, _ in sections:
        if sh_type != 2 or link >= shnum:  # SHT_SYMTAB
            continue
        str_offset, str_size = sections[link][4], sections[link][5]
        strtab = data[str_offset:str_offset + str_size]
        at = strtab.find(b"\0" + name + b"\0")
        if at < 0 or offset + size > len(data):
            continue
        for st_name, st_info, _, st_shndx, st_value, _ in struct.iter_unpack("<IBBHQQ", data[offset:offset + size]):
            if st_name == at + 1 and st_info & 0xF == 2 and st_shndx and st_value:  # STT_FUNC, defined
                return st_value
    return None


def dedupe_sys_path() -> None:
    """Keep the first occurrence of each ``sys.path`` entry."""
    seen: set[str] = set()
    if len(sys.path) != len(set(sys.path)):
        sys.path[:] = [p for p in sys.path if not (p in seen or seen.add(p))]


def guard_exit(function) -> bool:
    """Register the exit fix for the library that holds ``function`` (a ctypes
    function of a loaded FMU, e.g. its ``fmi2GetVersion``); True if that
    library is a plain pythonfmu one and is now guarded (once per library)."""
    if not sys.platform.startswith("linux") or sys.maxsize <= 2**32:
        return False
    libc = ctypes.CDLL(None)
    info = _DlInfo()
    if not libc.dladdr(ctypes.cast(function, ctypes.c_void_p), ctypes.byref(info)) or not info.dli_fbase:
        return False
    base, path = info.dli_fbase, info.dli_fname.decode(errors="surrogateescape")
    with _lock:
        key = (base, path)
        if key not in _checked:
            _checked[key] = _register(libc, base, path)
        return _checked[key]


def _register(libc, base: int, path: str) -> bool:
    offset = local_function(path, _SYMBOL)
    if offset is None:  # not pythonfmu's library (a native FMU, or our shim in front of it)
        return False
    ctypes.CDLL(path, mode=_RTLD_LAZY | _RTLD_NOLOAD | _RTLD_NODELETE)  # keep the code mapped
    # __cxa_atexit(func, arg, dso=NULL): a handler of the program; the extra
    # argument is ignored by the void(void) function (SysV calling convention)
    libc.__cxa_atexit.argtypes = [ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    return libc.__cxa_atexit(base + offset, None, None) == 0
