"""Per-call timeout for FMI calls: a watchdog thread that interrupts a call
which has not returned within ``timeout`` seconds.

How it interrupts: the master counts its FMI calls (``Watchdog.mark``);
when the count has not moved for ``timeout`` seconds while a call is in
progress, the watchdog raises :class:`CallTimeout` asynchronously in the
master's thread (``PyThreadState_SetAsyncExc``).  An FMU running Python
code (pythonfmu) receives it at its next bytecode: a :class:`ShellSlave
<fmu_support.shell.ShellSlave>` turns it into fmi2Error (so the instance
can still be freed), a plain pythonfmu FMU into fmi2Fatal.  The master then
reports the call as timed out.

Limitation: a call stuck in native code (a C FMU, or Python blocked in one
long C call) cannot be interrupted from inside the process; the watchdog
then only records the timeout, and the run ends when the call returns.
"""
from __future__ import annotations

import ctypes
import threading
import time

__all__ = ["CallTimeout", "Watchdog"]


class CallTimeout(Exception):
    """Raised inside an FMU call that exceeded the master's per-call timeout."""


class Watchdog:
    """Watch the FMI calls of one master thread.

    Parameters
    ----------
    timeout : float
        Seconds one FMI call may take.

    Attributes
    ----------
    current : list
        ``[instance name, FMI function, time]`` of the call in progress,
        written by the master before every call (cheap list stores).
    fired : tuple or None
        ``(instance name, FMI function, time, seconds)`` once a call timed out.
    """

    def __init__(self, timeout: float):
        if not timeout > 0:
            raise ValueError(f"call timeout must be positive, not {timeout!r}")
        self.timeout = float(timeout)
        self.count = [0]
        self.current: list = [None, None, 0.0]
        self.active = False
        self.fired: tuple | None = None
        self._target = threading.get_ident()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="cosim-watchdog", daemon=True)
        self._thread.start()

    def _run(self) -> None:
        poll = min(0.05, self.timeout / 5)
        last, since = -1, time.monotonic()
        while not self._stop.wait(poll):
            n = self.count[0]
            now = time.monotonic()
            if n != last or not self.active or self.fired is not None:
                last, since = n, now
                continue
            if now - since >= self.timeout:
                name, call, t = self.current
                self.fired = (name, call, t, now - since)
                ctypes.pythonapi.PyThreadState_SetAsyncExc(
                    ctypes.c_ulong(self._target), ctypes.py_object(CallTimeout))

    def clear_pending(self) -> None:
        """Withdraw an asynchronous exception not yet delivered."""
        ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(self._target), None)

    def stop(self) -> None:
        """Stop the thread (joined)."""
        self.active = False
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join()
