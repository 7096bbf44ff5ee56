"""The 6-DOF FMUs and Islam's tracking study: FMU == core, state, crash, systems, headline claim."""
import json

import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.validation import validate_fmu

import cosim
from controller_fmu import quad6 as q6
from experiments import quad6_study as st
from plant_model import quadrotor6dof as qp
from signals.trajectory import Trajectory, TrajectoryError

QUAD6_FMUS = ("Quadrotor6DOF", "Quad6LQR", "Quad6LQG", "Trajectory")


def test_trajectory_core():
    c, h = Trajectory("circle", radius=2.0, period=8.0, z0=1.5), Trajectory("helix", climb_rate=0.2)
    assert c.reference(2.0) == pytest.approx([0.0, 2.0, 1.5, 0.0], abs=1e-15)
    assert h.reference(10.0) == pytest.approx([-1.0, 0.0, 3.0, 0.0], abs=1e-12)
    assert h.scales(40.0) == pytest.approx([1.0, 1.0, 9.0])
    with pytest.raises(TrajectoryError, match=r"kind must be one of .*'spiral'; period must be > 0"):
        Trajectory("spiral", period=0.0)


@pytest.mark.parametrize("name", QUAD6_FMUS)
def test_model_descriptions(fmu_dir, name):
    path = str(fmu_dir / f"{name}.fmu")
    assert validate_fmu(path) == []
    md = read_model_description(path)
    assert md.coSimulation.canGetAndSetFMUstate and md.description
    assert all(o.dependencies == [] for o in md.outputs)  # no feedthrough anywhere
    for v in md.modelVariables:
        assert v.description
        if v.type == "Real" and v.causality in ("input", "output"):
            assert v.unit, f"{name}.{v.name} has no unit"


def test_names_connect_by_name(fmu_dir):
    s = st.quad6_system("helix", "disturbance+noise", "LQG-2DOF", fmu_dir=fmu_dir)
    by_name = cosim.connect_by_name(s.components)
    assert {str(c) for c in by_name} == {str(c) for c in s.connections}
    assert len(s.connections) == 4 + 12 + 4


@pytest.mark.parametrize("label,case", [("LQR", "disturbance+noise"), ("LQG-1DOF", "disturbance+noise"),
                                        ("LQG-2DOF", "disturbance+noise"), ("LQG-2DOF qxu_neg", "disturbance")])
def test_fmu_run_equals_core(fmu_dir, label, case):
    """2 s of the helix: FMUs through cosim == in-process core to 1e-9."""
    fmu = st.run_fmu("helix", case, label, fmu_dir=fmu_dir, duration=2.0)
    core = st.run_inprocess("helix", case, label, duration=2.0)
    assert fmu.crashed is None and core.crashed is None
    assert np.max(np.abs(fmu.x - core.x)) < 1e-9
    assert np.max(np.abs(fmu.u - core.u)) < 1e-9
    assert np.max(np.abs(fmu.ref - core.ref)) < 1e-12


def _components(fmu_dir):
    return st.quad6_system("circle", "disturbance+noise", "LQG-1DOF", fmu_dir=fmu_dir, duration=1.0)


def _open(fmu_dir, name, instance, params):
    from fmpy import extract
    from fmpy.fmi2 import FMU2Slave

    path = str(fmu_dir / f"{name}.fmu")
    md = read_model_description(path)
    vr = {v.name: v.valueReference for v in md.modelVariables}
    f = FMU2Slave(guid=md.guid, unzipDirectory=extract(path), modelIdentifier=md.coSimulation.modelIdentifier,
                  instanceName=instance)
    f.instantiate()
    f.setupExperiment(startTime=0.0)
    f.enterInitializationMode()
    for k, v in params.items():
        if isinstance(v, str):
            f.setString([vr[k]], [v])
        elif isinstance(v, bool):
            f.setBoolean([vr[k]], [v])
        elif isinstance(v, int):
            f.setInteger([vr[k]], [v])
        else:
            f.setReal([vr[k]], [float(v)])
    f.exitInitializationMode()
    return f, vr


def test_fmu_state_save_restore_reproduces_the_run(fmu_dir):
    """Hand-stepped loop; full FMU state of all three saved at 0.5 s, 0.3 s run, restored, rerun:
    bit-identical (noise RNG, estimator, integrators, sample clock, reference memory)."""
    s = _components(fmu_dir)
    (tr, vt), (pl, vp), (ct, vc) = (_open(fmu_dir, c.source.stem, c.name, c.parameters) for c in s.components)
    U = [vp[f"U{i}"] for i in range(1, 5)]
    Uc = [vc[f"U{i}"] for i in range(1, 5)]
    Y = [vp[n + "_meas"] for n in qp.STATE_NAMES]
    X = [vp[n] for n in qp.STATE_NAMES]

    def run(k0, n):
        rows = []
        for k in range(k0, k0 + n):
            t = 0.01 * k
            tr.doStep(t, 0.01)
            r = tr.getReal([vt[m] for m in q6.REF_NAMES])
            pl.setReal(U, ct.getReal(Uc))
            pl.doStep(t, 0.01)
            ct.setReal([vc[m + "_meas"] for m in qp.STATE_NAMES] + [vc[m] for m in q6.REF_NAMES],
                       pl.getReal(Y) + r)
            ct.doStep(t, 0.01)
            rows.append(pl.getReal(X) + pl.getReal(Y) + ct.getReal(Uc))
        return rows

    try:
        run(0, 50)
        saved = [f.getFMUstate() for f in (tr, pl, ct)]
        first = run(50, 30)
        for f, st_ in zip((tr, pl, ct), saved):
            f.setFMUstate(st_)
        again = run(50, 30)
        assert again == first
        assert np.std(np.asarray(first)[:, 12]) > 0  # noisy measurements really were redrawn
    finally:
        for f in (tr, pl, ct):
            f.terminate()
            f.freeInstance()


def test_crash_is_an_fmi2_error_with_a_clear_message(fmu_dir):
    """Thrust cut (disturbance -m g): the craft falls to the floor -> fmi2Error naming z and the time."""
    s = _components(fmu_dir)
    s.component("plant").parameters["dU1"] = -20.0
    s.stop_time = 3.0
    with pytest.raises(cosim.FmuCallError, match=r"(?s)fmi2DoStep failed for component 'plant'.*returned "
                       r"fmi2Error.*quadrotor crash at t = 0\.27 s: below the floor z_floor = 0 m \(z = -") as ei:
        cosim.simulate(s)
    assert ei.value.result is not None and len(ei.value.result) > 10


def test_ssd_files_load_and_match_the_study(tmp_path, fmu_dir):
    """systems/quad6_*.ssd: one per case, read back equal to the system built here."""
    files = st.write_systems(tmp_path, fmu_dir)
    assert len(files) == len(st.TRAJECTORIES) * len(st.CASES) * len(st.CONTROLLERS)
    back = cosim.load_system(tmp_path / "quad6_helix_disturbance_noise_lqg2dof.ssd")
    ref = st.quad6_system("helix", "disturbance+noise", "LQG-2DOF", fmu_dir=fmu_dir.resolve())
    assert back.resolved().components == ref.resolved().components
    assert set(map(str, back.connections)) == set(map(str, ref.connections))
    assert back.step_size == pytest.approx(0.01) and back.stop_time == pytest.approx(st.DURATION)


def test_study_table_as_data_and_markdown():
    study = st.run_study(via="inprocess", duration=1.0, trajectories=["circle"], cases=["clean"],
                         controllers=["LQR", "LQG-2DOF"])
    assert [r.controller for r in study.rows] == ["LQR", "LQG-2DOF"]
    assert study.row("circle", "clean", "LQR").paper_pct == (3.2, 1.1, 0.8)
    md = study.markdown()
    assert md.count("\n") == 3 and "| circle | clean | LQG-2DOF |" in md


@pytest.fixture(scope="module")
def headline_runs():
    """40 s runs of the 2-DOF LQG (both readings of Table 4) in every condition, both trajectories."""
    out = {}
    for traj in st.TRAJECTORIES:
        for case in st.CASES:
            for label in ("LQG-2DOF", "LQG-2DOF qxu_neg"):
                if case == "disturbance" and label == "LQG-2DOF":
                    continue  # between clean and disturbance+noise, not needed
                out[(traj, case, label)] = st.run_inprocess(traj, case, label)
    return out


def test_headline_claim_is_not_reproduced(headline_runs):
    """Islam: the 2-DOF LQG keeps every axis under 5 % RMSE with disturbance and noise.

    Our reading (disturbance 0.01 x [4;4;4;4] in the paper's input units, noise 1 cm
    std on x, y, z; MATLAB 2-DOF semantics: the reference enters only the integrators)
    does not reproduce it under either reading of Table 4:

    * ``equal`` (QXU = QI = 1e5 I): stable everywhere, but the integrators alone drag
      the craft round the 20 s circle with a large lag: x, y RMSE > 40 % in every
      condition (z and the clean case included, so it is not noise or disturbance);
    * ``qxu_neg`` (QXU = 1e-5 I, QI = 1e5 I): the integral loop is fast enough to track
      (< 5 % on every axis clean and with the disturbance), but 1 cm of position noise
      goes straight into the integrators and the craft overturns within 2 s.
    """
    for traj in st.TRAJECTORIES:
        for case in ("clean", "disturbance+noise"):
            r = headline_runs[(traj, case, "LQG-2DOF")]
            assert r.crashed is None
            assert min(r.rmse_pct[:2]) > 40.0, (traj, case, r.rmse_pct)
        for case in ("clean", "disturbance"):
            r = headline_runs[(traj, case, "LQG-2DOF qxu_neg")]
            assert r.crashed is None
            assert np.all(r.rmse_pct < 5.0), (traj, case, r.rmse_pct)
        r = headline_runs[(traj, "disturbance+noise", "LQG-2DOF qxu_neg")]
        assert r.crashed is not None and "tilt beyond max_tilt" in r.crashed
        assert r.time[-1] < 2.0


def test_paper_two_dof_entries_are_all_under_five_percent():
    """The claim as printed: every 2-DOF entry of our reading of Tables 5-6 is < 5 %."""
    two = [v for k, v in st.PAPER.items() if k[2] == "LQG-2DOF"]
    assert len(two) == 6 and max(max(v) for v in two) < 5.0
