"""Test helpers: a native model (native/models/<Model>.c) compiled with native/common/*.c and a
small accessor into a shared library, driven through ctypes without any FMI layer; and the
pythonfmu shell of the same model instantiated in-process (its Python core), for comparison.

The accessor gives the model a qf_env whose log appends every message (one per line) to a
buffer and whose resource folder the test sets, and exposes ``offsetof(ModelData, <name>)`` for
the fields the test names.
"""
from __future__ import annotations

import ctypes
import importlib.util
from pathlib import Path
from typing import Any, Sequence

ROOT = Path(__file__).resolve().parents[2]
NATIVE = ROOT / "native"

_ACCESSOR = r"""
#include <stdarg.h>
#include <stdio.h>
#include <string.h>
#include "qfmu.h"
#include "%(model)s.h"
#define EXPORT __attribute__((visibility("default")))
static char LOG[1 << 18];
static size_t LOGN;
static void tlog(const qf_env *env, qf_status st, const char *fmt, ...) {
    va_list ap;
    (void)env; (void)st;
    va_start(ap, fmt);
    int n = vsnprintf(LOG + LOGN, sizeof LOG - LOGN - 2, fmt, ap);
    va_end(ap);
    if (n > 0) LOGN += (size_t)n;
    if (LOGN > sizeof LOG - 2) LOGN = sizeof LOG - 2;
    LOG[LOGN++] = '\n';
    LOG[LOGN] = '\0';
}
static qf_env ENV = {"test", NULL, 0.0, tlog, NULL};
EXPORT void t_set_resource_dir(const char *dir) { ENV.resource_dir = dir; }
EXPORT const char *t_log(void) { return LOG; }
EXPORT void t_log_clear(void) { LOGN = 0; LOG[0] = '\0'; }
EXPORT size_t t_size(void) { return QF_DATA_SIZE; }
EXPORT void t_start(void *d) { memset(d, 0, QF_DATA_SIZE); qf_set_start_values(d); }
EXPORT int t_init(void *d, double t0) { ENV.time = t0; return (int)qf_initialize(d, t0, &ENV); }
EXPORT int t_step(void *d, double t, double h) { ENV.time = t; return (int)qf_do_step(d, t, h, &ENV); }
static const size_t OFFSETS[] = {%(offsets)s};
EXPORT size_t t_offset(int i) { return OFFSETS[i]; }
"""


#: field kind -> its C type (``String``: a char array of QF_STRING_MAX)
_CTYPES = {"Real": ctypes.c_double, "Integer": ctypes.c_int, "Boolean": ctypes.c_int, "Long": ctypes.c_long}


class NativeModel:
    """One instance of a native model: fields by name, initialize, step, log.

    ``fields``: ``(name, kind)`` with kind ``Real``, ``Integer``, ``Boolean``, ``String`` (the
    FMI types) or ``Long`` (a C ``long`` internal); a double array is a ``Real`` field read with
    :meth:`doubles`. ``resource_dir``: the qf_env's resource folder (one per library: the
    accessor's env is shared by its instances).
    """

    def __init__(self, lib: ctypes.CDLL, fields: Sequence[tuple[str, str]], resource_dir: Path | None = None) -> None:
        self.lib = lib
        self.types = dict(fields)
        self.offsets = {name: lib.t_offset(i) for i, (name, _) in enumerate(fields)}
        if resource_dir is not None:
            self._resource_dir = ctypes.c_char_p(str(resource_dir).encode())  # kept alive with the instance
            lib.t_set_resource_dir(self._resource_dir)
        self.buf = ctypes.create_string_buffer(lib.t_size())
        lib.t_start(self.buf)

    def set(self, name: str, value: Any) -> None:
        off, kind = self.offsets[name], self.types[name]
        if kind in _CTYPES:
            _CTYPES[kind].from_buffer(self.buf, off).value = float(value) if kind == "Real" else int(value)
        else:
            raw = value.encode("utf-8")
            assert len(raw) < 4096, "String longer than QF_STRING_MAX"
            ctypes.memmove(ctypes.addressof(self.buf) + off, raw + b"\0", len(raw) + 1)

    def get(self, name: str) -> Any:
        off, kind = self.offsets[name], self.types[name]
        if kind in _CTYPES:
            return _CTYPES[kind].from_buffer(self.buf, off).value
        return ctypes.string_at(ctypes.addressof(self.buf) + off).decode("utf-8")

    def doubles(self, name: str, count: int) -> list[float]:
        """The first ``count`` elements of the double array field ``name``."""
        assert self.types[name] == "Real", name
        return list((ctypes.c_double * count).from_buffer(self.buf, self.offsets[name]))

    def initialize(self, t0: float = 0.0) -> int:
        self.lib.t_log_clear()
        return self.lib.t_init(self.buf, ctypes.c_double(t0))

    def step(self, t: float, h: float) -> int:
        return self.lib.t_step(self.buf, ctypes.c_double(t), ctypes.c_double(h))

    def log(self) -> str:
        return self.lib.t_log().decode("utf-8")

    def save(self) -> bytes:
        return self.buf.raw

    def restore(self, raw: bytes) -> None:
        ctypes.memmove(self.buf, raw, len(raw))


def build_native_model(model: str, fields: Sequence[tuple[str, str]], out_dir: Path) -> ctypes.CDLL:
    """Compile native/models/<model>.c + native/common/*.c + the accessor into out_dir/<model>_test.so."""
    from fmu_support.native_build import compile_native_library
    from fmu_support.native_codegen import write_model_generated_sources

    write_model_generated_sources(model, out_dir)  # the generated headers the model includes (e.g. its params)
    acc = out_dir / f"{model}_accessor.c"
    acc.write_text(_ACCESSOR % {"model": model,
                                "offsets": ", ".join(f"offsetof(ModelData, {n})" for n, _ in fields)})
    so = out_dir / f"{model}_test.so"
    compile_native_library([NATIVE / "models" / f"{model}.c", acc, *sorted((NATIVE / "common").glob("*.c"))],
                           so, [NATIVE / "include", NATIVE / "common", NATIVE / "models", out_dir])
    lib = ctypes.CDLL(str(so))
    lib.t_log.restype = ctypes.c_char_p
    lib.t_size.restype = ctypes.c_size_t
    lib.t_offset.restype = ctypes.c_size_t
    lib.t_set_resource_dir.argtypes = [ctypes.c_char_p]
    lib.t_init.argtypes = [ctypes.c_void_p, ctypes.c_double]
    lib.t_step.argtypes = [ctypes.c_void_p, ctypes.c_double, ctypes.c_double]
    return lib


def python_shell(model: str):
    """A new in-process instance of fmu_sources/<model>.py's FMU class (the pythonfmu flavour's code)."""
    spec = importlib.util.spec_from_file_location(f"_shell_{model}", ROOT / "fmu_sources" / f"{model}.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return getattr(mod, model)(instance_name="py")


def shell_log(inst) -> str:
    """The messages an in-process shell logged (the '%%' escape for hosts undone)."""
    return "\n".join(m.msg.replace("%%", "%") for m in inst.log_queue)
