"""Process-wide routing of FMU log messages to per-instance sinks.

fmpy's ``addLoggerProxy`` (which formats the printf-style message in C)
keeps ONE Python logger for the whole process: the last one registered. A
logger per instance would therefore receive every instance's messages, and a
garbage-collected one leaves the proxy pointing at freed memory (a crash at
the next message). So every callback structure shares one module-level
logger, and messages are routed by the structure's ``componentEnvironment``,
a key unique per instance.
"""
from __future__ import annotations

import ctypes
import itertools
from typing import Callable

from fmpy.fmi2 import (calloc, fmi2CallbackAllocateMemoryTYPE, fmi2CallbackFreeMemoryTYPE,
                       fmi2CallbackFunctions, fmi2CallbackLoggerTYPE, free)

Sink = Callable[[int, str, str, str], None]  # (status, instance name, category, message)

_SINKS: dict[int, Sink] = {}
_KEYS = itertools.count(1)


def _dispatch(env, instance_name, status, category, message) -> None:
    sink = _SINKS.get(int(env or 0))
    if sink is None:
        return
    dec = (lambda b: b.decode("utf-8", "replace") if b else "")
    sink(int(status), dec(instance_name), dec(category), dec(message))


_LOGGER = fmi2CallbackLoggerTYPE(_dispatch)  # module-level: never collected


def make_callbacks(sink: Sink) -> tuple[fmi2CallbackFunctions, int]:
    """Callback structure for one instance whose messages go to ``sink``.

    Returns the structure (keep it alive as long as the instance) and the
    key to pass to :func:`release` when the instance is freed.
    """
    key = next(_KEYS)
    cb = fmi2CallbackFunctions()
    cb.logger = _LOGGER
    cb.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
    cb.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
    cb.componentEnvironment = ctypes.c_void_p(key)
    _SINKS[key] = sink
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(ctypes.byref(cb))  # formats the message; always the same Python logger
    except (ImportError, OSError, AttributeError):
        pass  # messages then arrive unformatted, still routed
    return cb, key


def release(key: int) -> None:
    """Stop routing messages of the instance registered under ``key``."""
    _SINKS.pop(key, None)
