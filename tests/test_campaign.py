"""Robustness campaigns (experiments.campaign): draws, flights, engine, statistics, command line.

Kept fast: two cheap controllers, a few flights, the simultaneous scenario
stopped at 12 s (one switch, 7 s hold). The main job's campaign section and its columns of the
claims table: tests/test_main_job.py.
"""
import io
import json
import socket
from pathlib import Path

import numpy as np
import pytest

from experiments.campaign import plants, stats
from experiments.campaign.cli import make_campaign
from experiments.campaign.flights import COLUMNS, FlightRunner, flight_metrics, fly
from experiments.campaign.report import read_csv
from experiments.main import main

USER_FIXTURE = Path(__file__).parent / "fmu_fixtures" / "user_controller"
SHORT = ["--scenario", "simultaneous", "--stop-time", "12", "--spread", "0.2", "--seed", "7", "--bootstrap", "200"]


def _campaign(out, fmu_dir, *extra):
    return main(["campaign", "--fmus", str(fmu_dir), "--out", str(out), *SHORT, *extra])


def test_draw_depends_only_on_seed_and_flight():
    a = plants.draw(7, 5, 0.2)
    assert plants.draw(7, 5, 0.2) == a
    for other in (plants.draw(7, 6, 0.2), plants.draw(8, 5, 0.2)):
        assert other.values != a.values and other.seed != a.seed
    # drawing other flights first changes nothing (no hidden generator state)
    [plants.draw(7, k, 0.2) for k in range(20)]
    assert plants.draw(7, 5, 0.2) == a
    nominal = plants.TestbedParams().to_dict()
    for name, v in a.values.items():
        assert abs(v / nominal[name] - 1.0) <= 0.2 + 1e-12
    zero = plants.draw(7, 5, 0.0)
    assert all(zero.values[n] == nominal[n] for n in plants.PARAM_NAMES)
    p = a.fmu_parameters()
    assert p["seed"] == a.seed and p["noise_std"] == a.values["noise_std_deg"]
    assert p["turbulence_rms"] == a.values["turbulence_rms"]
    assert json.loads(p["params_json"])["Jp"] == a.values["Jp"]
    with pytest.raises(ValueError, match="spread"):
        plants.draw(7, 5, 0.95)


@pytest.mark.parametrize("flavour", ["pythonfmu", "fmi3"])
def test_a_flight_is_a_cosim_run_and_instances_are_reused(fmu_dir, flavour):
    """A flight is cosim's run of the system: the same rows as cosim.simulate, before and
    after fmi2Reset / fmi3Reset; every instance is made once per process."""
    import cosim

    fmus = fmu_dir if flavour == "pythonfmu" else fmu_dir / "fmi3"
    camp = make_campaign(["PhysicalLQR", "LQG2"], [], "simultaneous", 3, 0.2, 7, fmus, 12.0)
    with FlightRunner() as runner:
        for job in camp.jobs():
            plant = plants.draw(7, 2, 0.2)
            first = runner.run(job.system, {"plant": plant.fmu_parameters()}).data
            again = runner.run(job.system, {"plant": plant.fmu_parameters()}).data  # after reset
            system = job.system
            system.component("plant").parameters.update(plant.fmu_parameters())
            ref = cosim.simulate(system).data
            assert first.dtype.names == ref.dtype.names
            for name in ref.dtype.names:
                assert np.array_equal(first[name], ref[name]), name
                assert np.array_equal(again[name], ref[name]), name
        assert runner.instantiations == 5  # setpoints, disturbance, plant, two controllers: made once
        assert runner.pool.reuses == 2 * 2 * 4 - 5  # two systems flown twice, four components each


def test_flights_csv_identical_with_1_and_2_workers_and_replay_equals_the_row(fmu_dir, tmp_path, capsys):
    one, two = tmp_path / "one", tmp_path / "two"
    ctrls = ["--controllers", "PhysicalLQR,LQG2", "--flights", "3"]
    assert _campaign(one, fmu_dir, *ctrls, "--workers", "1") == 0
    assert _campaign(two, fmu_dir, *ctrls, "--workers", "2", "--batch", "1") == 0
    assert (one / "flights.csv").read_bytes() == (two / "flights.csv").read_bytes()
    assert (one / "summary.json").read_bytes() == (two / "summary.json").read_bytes()
    rows = read_csv(one / "flights.csv")
    assert [(r["controller"], r["flight"]) for r in rows] == [(c, k) for c in ("PhysicalLQR", "LQG2") for k in range(3)]
    assert list(rows[0]) == COLUMNS
    assert all(r["status"] == "ok" and r["ss_std_pitch"] is not None for r in rows)
    assert sum(r["transient_roll"] is not None for r in rows) >= 4  # a 7 s hold: most settle
    for name in ("index.html", "summary.json", "distributions.png", "transient_cdf.png", "success_vs_parameters.png"):
        assert (one / name).is_file()
    summ = json.loads((one / "summary.json").read_text())
    s = summ["controllers"]["PhysicalLQR"]
    assert s["n"] == 3 and s["failed"] == 0 and s["success_rate"]["fraction"] == 1.0
    m = s["metrics"]["ss_std_pitch"]
    assert m["ci95"][0] <= m["median"] <= m["ci95"][1]
    [lqg] = [c for c in summ["claims"] if c["key"] == "lqg-noise"]
    assert lqg["status"] == "evaluated" and 0.0 <= lqg["fraction"] <= 1.0
    # one flight alone, in a fresh process state, gives its rows again
    capsys.readouterr()
    assert main(["campaign-replay", str(one), "1"]) == 0
    replay = json.loads(capsys.readouterr().out)
    assert replay == [r for r in rows if r["flight"] == 1]
    # and the same plant in the campaign and alone: flight 1's draw
    assert rows[1]["seed"] == plants.draw(7, 1, 0.2).seed


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("args, message", [
    (["--controllers", "NoSuchLQR"], "unknown controller 'NoSuchLQR'"),
    (["--scenario", "loops"], "unknown scenario 'loops'"),
    (["--flights", "0"], "--flights must be positive"),
    (["--flights", "-3"], "--flights must be positive"),
    (["--spread", "0.95"], "--spread must lie in [0, 0.9]"),
    (["--spread", "-0.1"], "--spread must lie in [0, 0.9]"),
    (["--workers", "0"], "--workers must be at least 1"),
    (["--controller", "nofmu"], "expected KEY=PATH.fmu"),
    (["--scheduler", "localhost:8786"], "expected an address like tcp://HOST:PORT"),
])
def test_bad_arguments_are_refused_before_anything_runs(fmu_dir, tmp_path, capsys, args, message):
    out = tmp_path / "out"
    argv = ["campaign", "--fmus", str(fmu_dir), "--out", str(out), "--flights", "2"] + args
    assert main(argv) == 2
    assert message in capsys.readouterr().err
    assert not out.exists()


def test_unreachable_scheduler_is_refused(fmu_dir, tmp_path, capsys):
    out = tmp_path / "out"
    addr = f"tcp://127.0.0.1:{_free_port()}"  # nobody listens there
    assert main(["campaign", "--fmus", str(fmu_dir), "--out", str(out), "--flights", "2",
                 "--scheduler", addr, "--connect-timeout", "1"]) == 2
    err = capsys.readouterr().err
    assert f"cannot reach the Dask scheduler at {addr}" in err
    assert not out.exists()


def test_missing_fmus_are_refused(tmp_path, capsys):
    assert main(["campaign", "--fmus", str(tmp_path), "--out", str(tmp_path / "o"), "--controllers", "PhysicalLQR"]) == 2
    assert "missing" in capsys.readouterr().err


def test_failing_flights_are_rows_with_a_reason(fmu_dir, tmp_path):
    """An FMU error and a stop contact are failed rows; the runner goes on, and later flights are unchanged."""
    from pythonfmu.builder import FmuBuilder

    broken = Path(FmuBuilder.build_FMU(USER_FIXTURE / "UserBroken.py", dest=tmp_path))
    camp = make_campaign(["PhysicalLQR", "LQG1"], [f"UserBroken={broken}"], "simultaneous", 2, 0.2, 7,
                         fmu_dir, 12.0)
    jobs = {j.controller: j for j in camp.jobs()}
    with FlightRunner() as runner:
        bad = fly(runner, jobs["UserBroken"], 0)
        assert bad["status"] == "failed"
        # stops at 2 s, with the FMU's own message
        assert bad["reason"].startswith("controller: fmi2DoStep returned fmi2Discard at t = 2 s: [Error] ")
        assert bad["reason"].endswith("UserBroken: broken at t=2.0")
        assert bad["transient_pitch"] is None and bad["Jp"] == plants.draw(7, 0, 0.2).values["Jp"]
        stop = fly(runner, jobs["LQG1"], 0)  # the 1-DOF LQG overshoots into a stop on this step (nominal too)
        assert stop["status"] == "failed" and stop["reason"].startswith("hit a mechanical stop at t = ")
        assert stop["stop_contact"] == 1 and stop["ss_std_pitch"] is not None  # it ran to its end
        after = fly(runner, jobs["PhysicalLQR"], 1)
        again = fly(runner, jobs["UserBroken"], 1)
        assert again["status"] == "failed" and "fmi2DoStep" in again["reason"]
        # setpoints, disturbance, plant and three controllers, the broken one made anew after its failure
        assert runner.instantiations == 7
    with FlightRunner() as fresh:
        assert fly(fresh, jobs["PhysicalLQR"], 1) == after


def test_a_controller_that_asks_to_end_is_a_result_in_cosim_and_in_a_flight(fmu_dir, tmp_path):
    """UserEnds asks to end the simulation at t = 2 s (fmi2Discard, fmi2Terminated true):
    cosim.simulate ends the run there with Result.termination; the flight is the same
    run: status ok, the metrics of its rows up to t = 2 s, the termination as reason."""
    from pythonfmu.builder import FmuBuilder

    import cosim

    ends = Path(FmuBuilder.build_FMU(USER_FIXTURE / "UserEnds.py", dest=tmp_path))
    camp = make_campaign(["PhysicalLQR"], [f"UserEnds={ends}"], "simultaneous", 2, 0.2, 7, fmu_dir, 12.0)
    job = {j.controller: j for j in camp.jobs()}["UserEnds"]
    plant = plants.draw(7, 0, 0.2)
    system = job.system
    system.component("plant").parameters.update(plant.fmu_parameters())
    ref = cosim.simulate(system)
    assert ref.termination is not None and ref.termination.component == "controller"
    assert ref.termination.time == pytest.approx(2.0) and ref.time[-1] == pytest.approx(2.0)
    with FlightRunner() as runner:
        row = fly(runner, job, 0)
        assert fly(runner, job, 0) == row  # again, on the same (reset) instances
        assert runner.instantiations == 4
    assert row["status"] == "ok"
    assert row["reason"] == ref.termination.message
    assert row["reason"].startswith("component 'controller' asked to end the simulation at t = 2 (fmi2DoStep "
                                    "returned fmi2Discard and fmi2GetBooleanStatus(fmi2Terminated) is true)")
    expected = flight_metrics(ref.data, job.pulses)
    assert {k: row[k] for k in expected} == expected
    # 2 s of flight: no setpoint step has come (the first is at 5 s), so no step metric; the
    # effort of the rows there is (UserEnds holds Vb = 5 V from its first step)
    assert row["transient_pitch"] is None and row["ss_std_pitch"] is None
    assert row["max_abs_u"] == 5.0 and row["effort"] > 0 and row["stop_contact"] == 0


def test_bootstrap_interval_of_a_known_case():
    rng = np.random.default_rng(3)
    x = rng.normal(10.0, 2.0, size=400)
    lo, hi = stats.bootstrap_ci(x, np.mean, stats.rng_for(1, 1), B=4000)
    half = 1.96 * x.std() / np.sqrt(x.size)  # the normal-theory interval of the mean
    assert lo == pytest.approx(x.mean() - half, abs=0.03) and hi == pytest.approx(x.mean() + half, abs=0.03)
    assert stats.bootstrap_ci([5.0] * 30, np.median) == (5.0, 5.0)
    assert stats.bootstrap_ci([None, float("nan")], np.median) is None
    m = stats.median_ci([1.0, 2.0, 3.0, None, 100.0], stats.rng_for(1, 2))
    assert m["n"] == 4 and m["median"] == 2.5
    # the same generator key gives the same interval
    assert stats.bootstrap_ci(x, np.median, stats.rng_for(4, 1)) == stats.bootstrap_ci(x, np.median, stats.rng_for(4, 1))
    # paired: b = a - 1 exactly -> difference 1 with a zero-width interval
    a = rng.normal(size=50)
    d = stats.paired_difference(a, a - 1.0, stats.rng_for(1, 3))
    assert d["n_pairs"] == 50 and d["mean"] == pytest.approx(1.0)
    assert d["ci95"][0] == pytest.approx(1.0) and d["ci95"][1] == pytest.approx(1.0)


def _row(ctrl, k, ss, status="ok", reason="", stop=0):
    r = {"controller": ctrl, "flight": k, "status": status, "reason": reason, "stop_contact": stop}
    for a in ("pitch", "roll", "yaw"):
        r[f"ss_std_{a}"] = ss
        r[f"overshoot_{a}"] = ss
        r[f"transient_{a}"] = ss
    return r


def test_claim_fraction_counts_failures_against_the_failing_controller():
    rows = [_row("PhysicalLQR", k, 1.0) for k in range(4)]
    rows += [_row("LQG2", 0, 0.5), _row("LQG2", 1, 2.0), _row("LQG2", 2, None, "failed", "controller: boom"),
             _row("LQG2", 3, 0.5)]
    rows[3] = _row("PhysicalLQR", 3, 1.0, "failed", "hit a mechanical stop at t = 1 s", stop=1)
    [c] = [c for c in stats.claims(rows, ["PhysicalLQR", "LQG2"], "simultaneous", 20.0, 1, B=200)
           if c["key"] == "lqg-noise"]
    # holds on flight 0 (smaller), not 1 (larger), not 2 (LQG failed), yes 3 (physical touched a stop)
    assert c["n_plants"] == 4 and c["fraction"] == 0.5
    [d] = c["differences"]
    assert d["n_pairs"] == 3 and d["mean"] == pytest.approx((0.5 - 1.0 + 0.5) / 3)


def test_progress_lines_when_not_a_terminal():
    from experiments.campaign.progress import Progress

    s = io.StringIO()
    p = Progress(50, stream=s, tty=False)
    for _ in range(50):
        p.update()
    lines = s.getvalue().splitlines()
    assert 5 <= len(lines) <= 11 and lines[-1].startswith("campaign: 50/50 flights")
    assert "flights/s" in lines[-1] and "ETA" in lines[-1]
    t = io.StringIO()
    q = Progress(4, stream=t, tty=True)
    for _ in range(4):
        q.update()
    q.close()
    assert "\r[" in t.getvalue() and "100.0 %" in t.getvalue()


def test_settings_name_the_fmus_relative_to_the_repository(tmp_path):
    """campaign.json is the same file on every checkout (the committed report's too)."""
    from experiments.campaign.cli import Campaign
    from experiments.catalog import CONTROLLERS
    from experiments.systems import ROOT

    camp = Campaign(tuple(CONTROLLERS[:1]), "simultaneous", 2, 0.2, 1, ROOT / "fmus" / "native", None)
    s = camp.settings()
    assert s["fmus"] == "fmus/native"
    assert Campaign.from_settings(s).fmus == ROOT / "fmus" / "native"
    outside = Campaign(tuple(CONTROLLERS[:1]), "simultaneous", 2, 0.2, 1, tmp_path, None)
    assert Campaign.from_settings(outside.settings()).fmus == tmp_path
    committed = json.loads((ROOT / "report" / "campaign" / "campaign.json").read_text())
    assert not Path(committed["fmus"]).is_absolute()
