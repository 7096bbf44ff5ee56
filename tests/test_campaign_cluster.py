"""A campaign on an existing Dask cluster (``dask scheduler`` + two ``dask worker`` on 127.0.0.1).

One worker is killed with SIGKILL mid-campaign: the campaign still ends,
with every flight exactly once and the same flights.csv as an undisturbed
run. Ctrl-C (SIGINT) stops a campaign cleanly and says how many flights were
done. Every process is started and stopped here; every wait is bounded.
"""
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from experiments.campaign.report import read_csv

ROOT = Path(__file__).resolve().parent.parent
#: dask's command line (dask and distributed are dependencies of the project: no skip)
DASK = [sys.executable, "-m", "dask"]
FLIGHTS = 8  # per controller: the kill and the Ctrl-C come after 2-3 flights, well before the end
ARGS = ["--controllers", "PhysicalLQR,LQG2", "--scenario", "simultaneous", "--stop-time", "12", "--flights", str(FLIGHTS),
        "--spread", "0.2", "--seed", "11", "--batch", "1", "--bootstrap", "200"]


def _wait_for(pred, timeout, what):
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if pred():
            return
        time.sleep(0.1)
    raise AssertionError(f"timed out after {timeout} s waiting for {what}")


@pytest.fixture
def cluster(tmp_path):
    """A scheduler and two single-threaded workers without nannies (a killed worker stays dead)."""
    sched_file = tmp_path / "scheduler.json"
    procs = []
    logs = []

    def start(*args, name):
        log = open(tmp_path / f"{name}.log", "w")
        logs.append(log)
        p = subprocess.Popen([*DASK, *args], cwd=ROOT, stdout=log, stderr=subprocess.STDOUT,
                             start_new_session=True)
        procs.append(p)
        return p

    try:
        start("scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard", "--scheduler-file",
              str(sched_file), name="scheduler")
        _wait_for(sched_file.is_file, 60, "the scheduler file")
        import json

        _wait_for(lambda: "address" in json.loads(sched_file.read_text() or "{}"), 10, "the scheduler address")
        addr = json.loads(sched_file.read_text())["address"]
        workers = [start("worker", addr, "--nthreads", "1", "--no-nanny", "--no-dashboard", "--host", "127.0.0.1",
                         name=f"worker{i}") for i in range(2)]
        from distributed import Client

        with Client(addr, timeout=30) as c:
            c.wait_for_workers(2, timeout=60)
        yield addr, workers
    finally:
        # workers first, while the scheduler still answers their goodbye (stopped after the
        # scheduler, a worker retries the lost connection until its timeout: 20 s per worker)
        _stop(procs[1:])
        _stop(procs[:1])
        for log in logs:
            log.close()


def _stop(procs, timeout=10.0):
    """SIGTERM, then SIGKILL whatever is still running after ``timeout`` seconds in all."""
    for p in procs:
        if p.poll() is None:
            p.terminate()
    deadline = time.monotonic() + timeout
    for p in procs:
        try:
            p.wait(timeout=max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(timeout=10)


def _campaign(fmu_dir, out, scheduler, extra=()):
    return subprocess.Popen([sys.executable, "-m", "experiments", "campaign", "--fmus", str(fmu_dir),
                             "--out", str(out), "--scheduler", scheduler, *ARGS, *extra], cwd=ROOT,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            preexec_fn=_default_sigint)


def _default_sigint():
    # a test run started in the background of a shell ignores SIGINT, and children inherit that
    signal.signal(signal.SIGINT, signal.SIG_DFL)


def _progress_then(proc, at_least: int, action):
    """Read the campaign's progress lines (stderr, not a TTY) and run ``action`` once ``at_least`` flights are done."""
    lines = []
    done = False
    for line in proc.stderr:
        lines.append(line)
        if not done and line.startswith("campaign: ") and f"/{2 * FLIGHTS} flights" in line:
            n = int(line.split()[1].split("/")[0])
            if n >= at_least:
                action()
                done = True
    return "".join(lines), done


def test_a_worker_killed_mid_campaign_loses_nothing(fmu_dir, tmp_path, cluster):
    addr, workers = cluster
    calm, hit = tmp_path / "calm", tmp_path / "hit"
    p = _campaign(fmu_dir, calm, addr)
    out, _ = p.communicate(timeout=300)
    assert p.returncode == 0, out + p.stderr.read() if p.stderr else out
    victim = workers[0]
    p = _campaign(fmu_dir, hit, addr)
    try:
        err, killed = _progress_then(p, 3, lambda: os.kill(victim.pid, signal.SIGKILL))
        p.wait(timeout=300)
    finally:
        if p.poll() is None:
            p.kill()
    assert killed, f"the campaign ended before the kill:\n{err}"
    assert victim.wait(timeout=10) == -signal.SIGKILL
    assert p.returncode == 0, err
    rows = read_csv(hit / "flights.csv")
    keys = [(r["controller"], r["flight"]) for r in rows]
    assert len(keys) == len(set(keys)) == 2 * FLIGHTS  # every flight exactly once
    assert (hit / "flights.csv").read_bytes() == (calm / "flights.csv").read_bytes()


def test_ctrl_c_stops_cleanly_and_says_how_many_flights_were_done(fmu_dir, tmp_path, cluster):
    addr, _ = cluster
    out = tmp_path / "c"
    p = _campaign(fmu_dir, out, addr)
    try:
        err, sent = _progress_then(p, 2, lambda: p.send_signal(signal.SIGINT))
        p.wait(timeout=120)
    finally:
        if p.poll() is None:
            p.kill()
    if not sent:
        pytest.skip("the campaign finished before Ctrl-C could be sent")
    assert p.returncode == 130, err
    assert "interrupted (Ctrl-C) after" in err and f"of {2 * FLIGHTS} flights" in err
    n = int(err.split("interrupted (Ctrl-C) after ")[1].split()[0])
    partial = read_csv(out / "flights.partial.csv")
    assert len(partial) == n >= 2
    assert not (out / "flights.csv").exists()


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the dropped interrupt
def test_ctrl_c_dropped_in_a_finalizer_still_stops_the_campaign(monkeypatch):
    """Python drops a KeyboardInterrupt raised in a finalizer ('Exception ignored in
    Future.__del__'); the engine keeps the request and stops at the next batch.
    Fake client and futures: the third batch's result() triggers SIGINT from a __del__."""
    import distributed

    from experiments.campaign import engine

    class Dropper:
        def __del__(self):
            signal.raise_signal(signal.SIGINT)  # the handler's KeyboardInterrupt is dropped here

    class FakeFuture:
        def __init__(self, i):
            self.i = i

        def result(self):
            if self.i == 2:
                Dropper()  # created and finalized at once
            return [{"flight": self.i}]

    class FakeClient:
        loop = None
        cancelled: list = []

        def scheduler_info(self):
            return {"workers": {"w": {}}}

        def submit(self, fn, job, batch, pure=False):
            return FakeFuture(batch[0])

        def cancel(self, futures):
            self.cancelled.extend(futures)

    class FakeAsCompleted:
        def __init__(self, futures, loop=None):
            self.futures = list(futures)

        def __iter__(self):
            return iter(self.futures)

    monkeypatch.setattr(distributed, "as_completed", FakeAsCompleted)
    with pytest.raises(engine.Interrupted) as exc:
        engine.run(FakeClient(), [object()], list(range(6)), size=1)
    assert [r["flight"] for r in exc.value.rows] == [0, 1, 2]  # the batch in hand is kept
    assert len(FakeClient.cancelled) == 3
    assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # handler restored
