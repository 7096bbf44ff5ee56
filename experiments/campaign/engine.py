"""The campaign's engine: batches of flights on Dask distributed.

* Default: an embedded :class:`distributed.LocalCluster` with one
  single-threaded worker process per core (or ``workers``); with
  ``scheduler="tcp://host:port"`` an existing cluster (``dask scheduler`` /
  ``dask worker``, dask-jobqueue on Slurm or PBS).
* One task per batch of flights of one controller
  (:func:`experiments.campaign.flights.run_batch`); a worker process keeps its
  FMU instances across the batches it runs.
* A worker lost mid-batch: the scheduler runs the batch again elsewhere (its
  flights depend only on (seed, flight), so the rows are the same). A batch
  that keeps killing workers (``distributed.KilledWorker``, after the
  scheduler's ``allowed-failures``) is split into single flights; a single
  flight that still kills its worker is a failed row.
* The rows are sorted by the caller; which worker ran what never shows.
"""
from __future__ import annotations

import logging
import os
import signal
import threading
from dataclasses import dataclass
from typing import Callable, Iterable

from experiments.campaign.flights import METRICS, FlightJob, run_batch


class EngineError(RuntimeError):
    """The engine cannot start (bad scheduler address, no workers...)."""


@dataclass
class Interrupted(Exception):
    """Ctrl-C during a campaign: ``rows`` are the flights done so far."""

    rows: list

    def __str__(self) -> str:
        return f"interrupted after {len(self.rows)} flights"


def default_workers() -> int:
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:  # not Linux
        return max(1, os.cpu_count() or 1)


def connect(workers: int | None = None, scheduler: str | None = None, connect_timeout: float = 10.0):
    """A ``distributed.Client``: on ``scheduler``, or on a new LocalCluster of ``workers`` processes.

    Raises :class:`EngineError` with a message if the scheduler cannot be reached.
    """
    from distributed import Client, LocalCluster

    if scheduler is not None:
        try:
            return Client(scheduler, timeout=connect_timeout, set_as_default=False)
        except (OSError, TimeoutError, ValueError) as e:
            raise EngineError(f"cannot reach the Dask scheduler at {scheduler} within {connect_timeout:g} s: "
                              f"{str(e).splitlines()[0] if str(e) else type(e).__name__}") from None
    n = workers or default_workers()
    # the worker processes inherit an ignored SIGINT: Ctrl-C (sent to the whole process group) reaches
    # this process only, which cancels the campaign and shuts the cluster down
    old = signal.signal(signal.SIGINT, signal.SIG_IGN) if threading.current_thread() is threading.main_thread() else None
    try:
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0",
                               scheduler_kwargs={"dashboard": False}, silence_logs=logging.ERROR)
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
    return Client(cluster, set_as_default=False)


def close(client) -> None:
    cluster = client.cluster if hasattr(client, "cluster") else None
    try:
        client.close()
    finally:
        if cluster is not None:
            cluster.close()


def batches(flights: Iterable[int], size: int) -> list[list[int]]:
    fl = list(flights)
    return [fl[i:i + size] for i in range(0, len(fl), size)]


def batch_size(n_flights: int, n_workers: int) -> int:
    """Flights per task: at least 4 tasks per worker and controller, at most 25 flights each."""
    return max(1, min(25, n_flights // (4 * max(1, n_workers)) or 1))


def _killed_rows(job: FlightJob, flights: list[int], why: str) -> list[dict]:
    from experiments.campaign.plants import draw

    rows = []
    for k in flights:
        p = draw(job.seed, k, job.spread)
        row = dict(flight=k, controller=job.controller, seed=p.seed, status="failed", reason=why)
        row.update(p.values)
        row.update({m: None for m in METRICS})
        rows.append(row)
    return rows


def run(client, jobs: list[FlightJob], flights: list[int], size: int | None = None,
        on_rows: Callable[[int], None] | None = None) -> list[dict]:
    """Fly ``flights`` for every job on ``client``; returns the rows (unsorted).

    ``on_rows(n)`` is called with the number of rows each finished batch adds.
    Ctrl-C cancels what is left and raises :class:`Interrupted` with the rows done.
    """
    from distributed import as_completed
    from distributed.client import FutureCancelledError

    try:
        from distributed import KilledWorker
    except ImportError:  # older distributed
        from distributed.scheduler import KilledWorker

    n_workers = max(1, len(client.scheduler_info().get("workers", {})))
    size = size or batch_size(len(flights), n_workers)
    rows: list[dict] = []
    futures = {}
    for job in jobs:
        for b in batches(flights, size):
            f = client.submit(run_batch, job, b, pure=False)
            futures[f] = (job, b)
    ac = as_completed(list(futures), loop=client.loop)
    # Ctrl-C: Python raises KeyboardInterrupt wherever the main thread is, and drops it
    # when that is a finalizer (distributed's Future.__del__ runs often here); the flag
    # keeps the request, so it is honoured at the next finished batch at the latest.
    asked: list[bool] = []

    def on_sigint(signum, frame):
        asked.append(True)
        raise KeyboardInterrupt

    main = threading.current_thread() is threading.main_thread()
    old = signal.signal(signal.SIGINT, on_sigint) if main else None
    try:
        for f in ac:
            if asked:
                raise KeyboardInterrupt
            job, b = futures.pop(f)
            try:
                got = f.result()
            except KilledWorker:
                if len(b) > 1:  # find the flight that kills its worker: one task per flight
                    for k in b:
                        g = client.submit(run_batch, job, [k], pure=False)
                        futures[g] = (job, [k])
                        ac.add(g)
                    continue
                got = _killed_rows(job, b, "killed its worker process every time it ran (FMU crash?)")
            except FutureCancelledError:
                continue
            rows.extend(got)
            if on_rows is not None:
                on_rows(len(got))
        if asked:
            raise KeyboardInterrupt
    except KeyboardInterrupt:
        client.cancel(list(futures))
        raise Interrupted(rows) from None
    finally:
        if old is not None:
            signal.signal(signal.SIGINT, old)
    return rows


def worker_rss(client) -> dict[str, int]:
    """Resident set size [bytes] of every worker process."""
    def rss() -> int:
        import psutil

        return int(psutil.Process().memory_info().rss)

    return client.run(rss)
