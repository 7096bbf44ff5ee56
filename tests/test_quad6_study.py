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
                                        ("LQG-2DOF", "disturbance+noise"), ("LQG-2DOF matlab", "disturbance+noise"),
                                        ("LQG-2DOF matlab_qxu_neg", "disturbance")])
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
    from signals.choices import LQG_READING_CODES
    from signals.numeric import numeric_form

    back = cosim.load_system(tmp_path / "quad6_helix_disturbance_noise_lqg2dof.ssd")
    ref = st.quad6_system("helix", "disturbance+noise", "LQG-2DOF", fmu_dir=fmu_dir.resolve())
    # the files carry the numeric form of the String choices (any host can set them)
    assert back.resolved().components == numeric_form(ref).resolved().components
    assert set(map(str, back.connections)) == set(map(str, ref.connections))
    assert back.step_size == pytest.approx(0.01) and back.stop_time == pytest.approx(st.DURATION)
    assert ref.component("controller").parameters["reading"] == q6.MAIN_READING
    assert back.component("controller").parameters["reading_code"] == LQG_READING_CODES.index(q6.MAIN_READING) + 1


def test_committed_systems_are_what_write_systems_writes(fmu_dir):
    """The shipped systems/quad6_*.ssd are byte for byte what write_systems produces from the
    FMUs (written beside them, so the sources are the same ``../fmus/...``), and nothing else."""
    out = fmu_dir.parent / "systems"
    files = st.write_systems(out, fmu_dir)
    shipped = sorted((st.ROOT / "systems").glob("quad6_*.ssd"))
    assert [p.name for p in shipped] == sorted(p.name for p in files)
    for p in shipped:
        assert p.read_bytes() == (out / p.name).read_bytes(), f"{p.name} is stale: regenerate with write_systems"


def test_study_table_as_data_and_markdown():
    study = st.run_study(via="inprocess", duration=1.0, trajectories=["circle"], cases=["clean"],
                         controllers=["LQR", "LQG-2DOF"])
    assert [r.controller for r in study.rows] == ["LQR", "LQG-2DOF"]
    assert study.row("circle", "clean", "LQR").paper_pct == (3.2, 1.1, 0.8)
    md = study.markdown()
    assert md.count("\n") == 3 and "| circle | clean | LQG-2DOF |" in md


@pytest.fixture(scope="module")
def full_study():
    """The whole study (40 s, every reading), on the cores: equal to the FMU run to 1e-9
    (test_fmu_run_equals_core), about 15 s."""
    return st.run_study(via="inprocess")


def test_headline_claim_main_configuration(full_study):
    """Islam: the 2-DOF LQG keeps every axis under 5 % RMSE with disturbance and noise.

    Main configuration (reading 'state_reference': Kalman filter on u and y, regulator on
    x_hat - x_ref, integral action on r - y; Islam's weights; disturbance 0.01 x [4;4;4;4] in the
    paper's input units, 1 cm noise on x, y, z): reproduced, with little margin: 3.8 % on
    x with disturbance + noise, 4.0 % with the disturbance alone (not a paper's condition
    with a 5 % claim, but it shows the margin)."""
    for traj in st.TRAJECTORIES:
        for case in st.CASES:
            r = full_study.row(traj, case, "LQG-2DOF")
            assert r.crashed is None
            assert max(r.rmse_pct) < 5.0, (traj, case, r.rmse_pct)
        r = full_study.row(traj, "disturbance+noise", "LQG-2DOF")
        assert 3.0 < max(r.rmse_pct) < 4.0, r.rmse_pct
        assert max(full_study.row(traj, "clean", "LQG-2DOF").rmse_pct) < 2.5


def test_matlab_readings_findings(full_study):
    """MATLAB ``lqg(..., '2dof')`` (reference only through the integrators):

    * ``matlab`` (QXU = QI = 1e5 I): stable everywhere, but the integrators alone drag the
      craft round the 20 s circle with a large lag: x, y RMSE > 40 % in every condition (the
      clean case included, so it is not the noise or the disturbance);
    * ``matlab_qxu_neg`` (QXU = 1e-5 I, QI = 1e5 I): tracks (< 5 % on every axis clean and
      with the disturbance), but 1 cm of position noise goes straight into the fast
      integrators and the craft overturns within 2 s; the 1-DOF form under this reading
      tracks below 0.5 % with a control effort 20-80x the main 1-DOF form's ("remarkably high") and
      overturns under noise within 0.5 s.
    """
    for traj in st.TRAJECTORIES:
        for case in st.CASES:
            r = full_study.row(traj, case, "LQG-2DOF matlab")
            assert r.crashed is None
            assert min(r.rmse_pct[:2]) > 40.0, (traj, case, r.rmse_pct)
        for case in ("clean", "disturbance"):
            r = full_study.row(traj, case, "LQG-2DOF matlab_qxu_neg")
            assert r.crashed is None and max(r.rmse_pct) < 5.0, (traj, case, r.rmse_pct)
            r1 = full_study.row(traj, case, "LQG-1DOF matlab_qxu_neg")
            assert r1.crashed is None and max(r1.rmse_pct) < 0.5
            assert r1.effort_weighted_rms > 20 * full_study.row(traj, "clean", "LQG-1DOF").effort_weighted_rms
        for label, t_max in (("LQG-2DOF matlab_qxu_neg", 2.0), ("LQG-1DOF matlab_qxu_neg", 0.5)):
            r = full_study.row(traj, "disturbance+noise", label)
            assert r.crashed is not None and "tilt beyond max_tilt" in r.crashed
            assert r.end_time < t_max


def test_islam_claims_on_our_run(full_study):
    """The three claims as experiments/claims.py reads them, on our run (main configuration):

    * 2-DOF < 5 % with disturbance + noise: supported;
    * the LQR has the largest error under the disturbance: not supported; with the scaled
      disturbance the LQR (stiff Table 2 weights) keeps x, y within 0.1 % of its clean
      RMSE, while the softer LQGs rise by about 1.7 %;
    * effort order (1-DOF highest, 2-DOF least): not supported; the 1-DOF is never the
      highest (the LQR is, with noise), the 2-DOF the least in 2 of 6 cases only.
    """
    c = st.study_claims(full_study)
    assert set(c) == {"2dof_under_5pct", "lqr_worst_with_disturbance", "effort_order"}
    assert c["2dof_under_5pct"]["verdict"] is True
    assert c["lqr_worst_with_disturbance"]["verdict"] is False
    assert c["effort_order"]["verdict"] is False
    assert "1-DOF LQG the largest in 0/6, 2-DOF LQG the smallest in 2/6" in c["effort_order"]["detail"]
    for traj in st.TRAJECTORIES:
        lqr = [full_study.row(traj, k, "LQR") for k in ("clean", "disturbance")]
        assert max(lqr[1].rmse_pct) - max(lqr[0].rmse_pct) < 0.2
        if traj == "circle":  # its z offset (no integrator) does grow: 0.01 -> 0.45 %
            assert lqr[1].rmse_pct[2] > 10 * lqr[0].rmse_pct[2]
        noisy = full_study.row(traj, "disturbance+noise", "LQR").effort_weighted_rms
        assert noisy > 2 * full_study.row(traj, "disturbance+noise", "LQG-2DOF").effort_weighted_rms


def test_report_section_is_json_able_and_deterministic(tmp_path, fmu_dir):
    """report_section through the FMUs (2 s runs to keep the test short): the dict is JSON
    without NaN, the claims have the keys claims.py reads, the figures exist, and a second
    run gives the same bytes."""
    from experiments.report import Section

    outs = []
    for k in range(2):
        out = tmp_path / f"r{k}"
        sec, res = st.report_section(out, fmu_dir=fmu_dir, duration=2.0)
        text = json.dumps(res, sort_keys=True, allow_nan=False)
        outs.append((text, {f: (out / f).read_bytes() for f, _ in sec.figures}))
    assert outs[0] == outs[1]
    assert isinstance(sec, Section) and len(sec.tables) == 3 and len(sec.figures) == 6
    assert len(sec.tables[0].rows) == len(st.TRAJECTORIES) * len(st.CASES) * len(st.CONTROLLERS)
    for key in ("2dof_under_5pct", "lqr_worst_with_disturbance", "effort_order"):
        assert set(res["claims"][key]) == {"verdict", "detail"}
        assert res["claims"][key]["verdict"] in (True, False, None)
    assert res["runs"]["circle"]["clean"]["LQG-2DOF"]["paper_pct"] == {"x": 0.6, "y": 0.7, "z": 0.0}
    with pytest.raises(st.MissingFmuError, match=r"Quad6LQG.fmu not found .*python build_fmus.py"):
        empty = tmp_path / "nofmus"
        empty.mkdir()
        for n in ("Trajectory", "Quadrotor6DOF", "Quad6LQR"):
            (empty / f"{n}.fmu").write_bytes((fmu_dir / f"{n}.fmu").read_bytes())
        st.report_section(tmp_path / "x", fmu_dir=empty)


def test_paper_two_dof_entries_are_all_under_five_percent():
    """The claim as printed: every 2-DOF entry of our reading of Tables 5-6 is < 5 %."""
    two = [v for k, v in st.PAPER.items() if k[2] == "LQG-2DOF"]
    assert len(two) == 6 and max(max(v) for v in two) < 5.0
