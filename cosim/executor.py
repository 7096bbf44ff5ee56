"""The compiled hot loop: ``cosim/executor.c``, built with the host C compiler and
loaded with ctypes, runs the plain fixed-step plan of :mod:`cosim.schemes`.

What it does
------------
:meth:`cosim.schemes.Schemes.executor_plan` lists every operation of one macro
step with its raw C side (the FMI function's address, the instance handle, the
value references and value arrays).  :class:`CompiledPlan` packs that list into
an array of C structs once per run; one :meth:`CompiledPlan.execute` call then
runs macro step after macro step in C: per operation fmi2SetReal /
fmi3SetFloat64 (the inputs gathered from the shared buffer first),
fmi2DoStep / fmi3DoStep, fmi2GetReal / fmi3GetFloat64 (straight into the
buffer), then the NaN test of the buffer, ``k += 1``, ``buf[0] = t0 + k * h``
and the row copied into the rows array.  It returns to Python (an ``EXEC_*``
code) at the end of the requested steps, when the rows array is full, at a
status above fmi2Warning, at an FMI 3.0 terminateSimulation request and at a
NaN; the Python loop (:meth:`cosim.schemes.Schemes._step_compiled`) then does
what the Python plan does at that point, with the same calls and messages, and
resumes.  The same calls in the same order and the same float expressions
(compiled with ``-ffp-contract=off``) give the same rows bit for bit (tested
on every shipped system: ``tests/test_cosim_executor.py``).

Which simulations: those that run the plain loop or its multi-rate form
(components with step multiples; no loop iteration, step rejection, step
control or call timeout), Co-Simulation
components only (a Model Exchange DO is the master's CVode integration), Real
(FMI 3.0 Float64) connections only.  Any other simulation stays on the Python
plan, which remains the reference.

Choosing: ``Simulation(..., executor="auto"|"c"|"python")``, default
``$COSIM_EXECUTOR`` or ``"auto"``: the compiled loop where it applies and
builds, else Python, silently; ``"c"`` refuses (ValueError, the reason named)
a simulation it cannot run, and a machine where it cannot build
(:class:`ExecutorUnavailable`); ``"python"``: never.  :func:`available` and
:func:`why_unavailable` say whether it builds here.

Why ctypes, not cffi
--------------------
No new dependency (ctypes is in the standard library; cffi is not a
dependency of the project, and its API mode would need a build step at install
time); the executor is called once per :meth:`~cosim.master.Simulation.step`
call (one call for a whole run), so the cost of a ctypes call (about a
microsecond) does not matter; and what the C side needs, the FMUs' function
pointers and instance handles, are already ctypes objects of fmpy (their
addresses: :meth:`cosim.component.FmuComponent.address`).  ctypes releases
the GIL during the call; a pythonfmu FMU takes it back itself, as it does
when the Python plan calls it.

The build
---------
Like the native FMUs (:mod:`fmu_support.native_compile`): the host C compiler
(``$CC``, gcc, cc, clang), ``-std=c99 -O2``, fmpy's FMI headers
(``fmpy/c-code``) for the function types.  The library is cached in
``$COSIM_EXECUTOR_CACHE``, else ``$XDG_CACHE_HOME/quadrotor-fmi/executor``
(``~/.cache/...``), under a hash of the source, the headers, the compiler
(path, size, modification time) and the flags; compiled into a temporary file
then moved into place (``os.replace``), so processes that build at the same
time never load a half-written file.  The package may be installed read-only:
only the cache is written, and a cache that cannot be written falls back to a
temporary folder of the process.
"""
from __future__ import annotations

import ctypes
import hashlib
import os
import platform
import subprocess
import sys
import tempfile
import threading
from pathlib import Path

import numpy as np

__all__ = ["MODES", "available", "why_unavailable", "library", "executor_mode", "CompiledPlan",
           "ExecutorUnavailable"]

SOURCE = Path(__file__).with_name("executor.c")
#: the ``executor`` values of :class:`~cosim.master.Simulation`
MODES = ("auto", "c", "python")
ENV = "COSIM_EXECUTOR"
FLAGS = ("-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-fvisibility=hidden", "-ffp-contract=off")

#: operation kinds of the C side (executor.c: OP_*)
OP_DO, OP_GET_REAL, OP_PUT_REAL = 0, 1, 2
#: return codes of cosim_execute (executor.c: EXEC_*)
EXEC_DONE, EXEC_FULL, EXEC_STATUS, EXEC_TERM, EXEC_NAN = range(5)


class ExecutorUnavailable(RuntimeError):
    """``executor="c"`` on a machine where the compiled executor cannot be built or loaded."""


class _Op(ctypes.Structure):
    _fields_ = [("kind", ctypes.c_int32), ("fmi3", ctypes.c_int32), ("function", ctypes.c_void_p),
                ("instance", ctypes.c_void_p), ("vr", ctypes.c_void_p), ("n", ctypes.c_size_t),
                ("values", ctypes.c_void_p), ("idx", ctypes.c_void_p), ("multiple", ctypes.c_int64)]


class _Run(ctypes.Structure):
    _fields_ = [("buf", ctypes.c_void_p), ("n_buf", ctypes.c_int64), ("rows", ctypes.c_void_p),
                ("capacity", ctypes.c_int64), ("n_rows", ctypes.c_int64), ("t0", ctypes.c_double),
                ("h", ctypes.c_double), ("k", ctypes.c_int64), ("k_end", ctypes.c_int64), ("op", ctypes.c_int32),
                ("status", ctypes.c_int32), ("stop_after_step", ctypes.c_int32), ("no_set_prior", ctypes.c_int32)]


_lock = threading.Lock()
_loaded: dict[str, object] = {}  # "lib": the CDLL, or "why": the reason it is not available


def executor_mode(value: str | None) -> str:
    """The executor choice: ``value``, else ``$COSIM_EXECUTOR``, else ``"auto"``.

    Raises
    ------
    ValueError
        For a value (or environment value) not in :data:`MODES`.
    """
    where = "executor"
    if value is None:
        value, where = os.environ.get(ENV) or "auto", f"${ENV}"
    if value not in MODES:
        raise ValueError(f"{where} must be one of {MODES}, not {value!r}")
    return value


def _compiler() -> str | None:
    """The host C compiler the native FMUs are built with (imported here, not at start-up)."""
    from fmu_support.native_compile import find_c_compiler

    return find_c_compiler()


def _headers() -> Path:
    import fmpy

    return Path(fmpy.__file__).resolve().parent / "c-code"  # as fmu_support.native_compile.fmi_headers_dir


def _cache_dirs() -> list[Path]:
    env = os.environ.get("COSIM_EXECUTOR_CACHE")
    if env:
        return [Path(env)]
    base = Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
    user = f"-{os.getuid()}" if hasattr(os, "getuid") else ""
    # the user cache, else (read-only home) the temporary folder
    return [base / "quadrotor-fmi" / "executor", Path(tempfile.gettempdir()) / f"quadrotor-fmi{user}" / "executor"]


def _key(cc: str, headers: Path) -> str:
    h = hashlib.sha256()
    real = Path(cc).resolve()
    st = real.stat()
    h.update("\0".join([str(real), str(st.st_size), str(st.st_mtime_ns), *FLAGS, platform.machine(),
                        sys.platform]).encode())
    for f in (SOURCE, headers / "fmi2TypesPlatform.h", headers / "fmi2FunctionTypes.h",
              headers / "fmi3PlatformTypes.h", headers / "fmi3FunctionTypes.h"):
        h.update(f.name.encode() + b"\0" + f.read_bytes() + b"\0")
    return h.hexdigest()[:24]


def _build() -> Path:
    """The cached library (compiled first if needed); raises ExecutorUnavailable saying why."""
    if not SOURCE.is_file():
        raise ExecutorUnavailable(f"the executor's C source {SOURCE} is missing (installed without package data?)")
    cc = _compiler()
    if cc is None:
        raise ExecutorUnavailable("no C compiler ($CC, gcc, cc or clang) found")
    headers = _headers()
    if not (headers / "fmi3FunctionTypes.h").is_file():
        raise ExecutorUnavailable(f"fmpy's FMI headers not found in {headers}")
    suffix = ".dll" if sys.platform == "win32" else ".so"
    name = f"cosim_executor_{_key(cc, headers)}{suffix}"
    problems = []
    for d in _cache_dirs():
        out = d / name
        if out.is_file():
            return out
        try:
            d.mkdir(parents=True, exist_ok=True)
            fd, tmp = tempfile.mkstemp(prefix=".cosim_executor_", suffix=suffix, dir=d)
            os.close(fd)
        except OSError as exc:
            problems.append(f"{d}: {exc}")
            continue
        cmd = [cc, *FLAGS, f"-I{headers}", "-o", tmp, str(SOURCE)]
        try:
            res = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
        except (OSError, subprocess.SubprocessError) as exc:
            os.unlink(tmp)
            raise ExecutorUnavailable(f"cannot run the C compiler ({' '.join(cmd)}): {exc}") from exc
        if res.returncode != 0:
            os.unlink(tmp)
            raise ExecutorUnavailable(f"compiling {SOURCE.name} failed:\n$ {' '.join(cmd)}\n{res.stderr.strip()}")
        os.replace(tmp, out)  # atomic: a concurrent build never loads a half-written file
        return out
    raise ExecutorUnavailable(f"no writable cache folder for the compiled executor ({'; '.join(problems)})")


def library():
    """The loaded executor library (built and cached on first use).

    Raises
    ------
    ExecutorUnavailable
        Naming why it cannot be built or loaded here (e.g. no C compiler).
    """
    with _lock:
        if "lib" not in _loaded and "why" not in _loaded:
            try:
                lib = ctypes.CDLL(str(_build()))
                # no argtypes: CompiledPlan passes ready-made arguments (byref, c_int32), the
                # cheapest call for manual stepping (step(1) per call)
                lib.cosim_execute.argtypes = None
                lib.cosim_execute.restype = ctypes.c_int
                _loaded["lib"] = lib
            except ExecutorUnavailable as exc:
                _loaded["why"] = str(exc)
            except OSError as exc:  # the library does not load
                _loaded["why"] = f"the compiled executor does not load: {exc}"
        if "why" in _loaded:
            raise ExecutorUnavailable(_loaded["why"])
        return _loaded["lib"]


def available() -> bool:
    """Whether the compiled executor builds and loads on this machine (built on first call)."""
    try:
        library()
    except ExecutorUnavailable:
        return False
    return True


def why_unavailable() -> str | None:
    """Why the compiled executor is not available here (None when it is)."""
    try:
        library()
    except ExecutorUnavailable as exc:
        return str(exc)
    return None


class CompiledPlan:
    """A plan packed for the C executor, with the run state of one simulation.

    Parameters
    ----------
    ops : list of tuple
        Per operation ``(kind, fmi3, function, handle, vr, n, values, idx[, multiple])``:
        ``kind`` one of ``OP_DO``, ``OP_GET_REAL``, ``OP_PUT_REAL``; ``function``
        and ``handle`` C addresses (int); ``vr`` the ctypes array of value
        references, ``values`` the ctypes value array (GET: over the buffer),
        ``idx`` the buffer slots a PUT gathers (``np.intp``), None elsewhere;
        ``multiple`` the component's step multiple (default 1; multi-rate:
        puts and doStep by ``multiple * h`` when ``k % multiple == 0``, gets
        when ``(k + 1) % multiple == 0``, as :meth:`cosim.schemes.Schemes._attempt`).
    buf : numpy.ndarray
        The shared buffer (float64, contiguous; it stays the same array for the run).
    t0, h : float
        Start time and macro step.
    """

    def __init__(self, ops: list[tuple], buf: np.ndarray, t0: float, h: float):
        self._execute = library().cosim_execute
        if buf.dtype != np.float64 or not buf.flags.c_contiguous:
            raise ValueError("the shared buffer must be a contiguous float64 array")
        self._keep = [buf]  # everything the C side points to stays alive with the plan
        arr = (_Op * max(len(ops), 1))()
        for i, op in enumerate(ops):
            kind, fmi3, function, handle, vr, n, values, idx = op[:8]
            o = arr[i]
            o.kind, o.fmi3, o.function, o.instance, o.n = kind, int(bool(fmi3)), function, handle, n
            o.multiple = op[8] if len(op) > 8 else 1
            if o.multiple < 1:
                raise ValueError(f"operation {i}: step multiple {o.multiple} (must be >= 1)")
            if vr is not None:
                o.vr, o.values = ctypes.addressof(vr), ctypes.addressof(values)
                self._keep += [vr, values]
            if idx is not None:
                idx = np.ascontiguousarray(idx, dtype=np.intp)
                o.idx = idx.ctypes.data
                self._keep.append(idx)
        self.ops = arr
        self.n_ops = len(ops)
        self.run = _Run(buf=buf.ctypes.data, n_buf=len(buf), t0=t0, h=h, no_set_prior=1)
        self._args = (ctypes.byref(arr), ctypes.c_int32(len(ops)), ctypes.byref(self.run))
        self._rows = None  # the rows array the run points to (checked once per array)

    def execute(self, rows: np.ndarray, n_rows: int, k: int, k_end: int, op: int = 0, stop_after_step: bool = False
                ) -> int:
        """Run steps ``k`` (from operation ``op``) to ``k_end`` into ``rows``; an ``EXEC_*`` code
        (``self.run`` holds the new ``k``, ``n_rows``, and the ``op`` and ``status`` that returned)."""
        r = self.run
        if rows is not self._rows:
            if rows.dtype != np.float64 or not rows.flags.c_contiguous or rows.shape[1:] != (r.n_buf,):
                raise ValueError("the rows array must be a contiguous float64 array of (n, buffer length)")
            r.rows, r.capacity = rows.ctypes.data, len(rows)
            self._rows = rows  # kept: the C side points into it
        r.n_rows, r.k, r.k_end, r.op, r.stop_after_step = n_rows, k, k_end, op, stop_after_step
        return self._execute(*self._args)
