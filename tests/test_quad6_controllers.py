"""Tests of Islam's 6-DOF LQR / LQG designs (controller_fmu/quad6.py) and the in-process
closed-loop study (experiments/quad6_inprocess.py)."""

import json

import numpy as np
import pytest

from controller_fmu import lqg
from controller_fmu import quad6 as q6
from experiments import quad6_inprocess as q6run
from plant_model import quadrotor6dof as qp
from signals.trajectory import Trajectory

P = qp.QuadrotorParams()


def test_table_readings():
    assert q6.ISLAM_Q_DIAG == (10, 20, 80, 5, 5, 15, 10, 20, 100, 8, 5, 1)
    assert q6.ISLAM_R_DIAG == (1, 0.1, 0.1, 0.1)
    R = q6.input_weight_to_moments(q6.ISLAM_R_DIAG, P)
    np.testing.assert_allclose(np.diag(R), [1.0, 0.1 / P.l ** 2, 0.1 / P.l ** 2, 0.1], rtol=1e-15)


def _sampled_radius(K, Ts=0.01):
    A, B = qp.linearize_hover(P)
    Ad, Bd = lqg.c2d_zoh(A, B, Ts)
    return np.max(np.abs(np.linalg.eigvals(Ad - Bd @ K)))


def test_continuous_table2_lqr_is_too_fast_for_100_hz():
    """Why the discrete design is the default: the CARE gain has poles near -275 rad/s,
    and held at Ts = 0.01 s it is unstable (spectral radius > 1); the DARE gain is stable."""
    Kc = q6.design_quad6_lqr(P, discrete=False).K
    A, B = qp.linearize_hover(P)
    assert np.min(np.linalg.eigvals(A - B @ Kc).real) < -200.0
    assert _sampled_radius(Kc) > 1.0
    assert _sampled_radius(q6.design_quad6_lqr(P).K) < 1.0


def test_lqr_design_json_round_trip():
    d = q6.design_quad6_lqr(P)
    d2 = q6.Quad6LQRDesign.from_dict(json.loads(json.dumps(d.to_dict())))
    np.testing.assert_array_equal(d2.K, d.K)
    np.testing.assert_array_equal(d2.u_ss, P.u_hover)


@pytest.mark.parametrize("dof", [1, 2])
def test_lqg_linear_closed_loop_is_stable(dof):
    """Plant ZOH model + delayed Kalman + LQI gains: spectral radius < 1 (r = 0)."""
    d = q6.design_quad6_lqg(P, dof=dof)
    n, nr = d.nx, d.nr
    Acl = np.zeros((2 * n + nr, 2 * n + nr))
    K = np.hstack([d.Kx, d.Ki])  # u = -Kx xhat - Ki xi
    Acl[:n, n:] = -d.Bd @ K
    Acl[n:2 * n, :n] = d.L @ d.C
    Acl[n:2 * n, n:2 * n] = d.Ad - d.L @ d.C
    Acl[n:2 * n, n:] += -d.Bd @ K
    Acl[:n, :n] = d.Ad
    Acl[2 * n:, :n] = -d.Ts * d.Cr @ d.C
    Acl[2 * n:, 2 * n:] = np.eye(nr)
    assert np.max(np.abs(np.linalg.eigvals(Acl))) < 1.0
    assert d.Kx.shape == (4, 12) and d.Ki.shape == (4, 4) and d.L.shape == (12, 12)


def test_integral_action_on_nonlinear_plant():
    """Constant input disturbance at hover for 20 s: both LQGs remove the x, y, z, psi error
    (< 1e-6), the LQR (no integrator) keeps a steady offset (> 3 mm in x)."""
    case = q6run.islam_cases(P)["disturbance"]
    hover = Trajectory("circle", radius=0.0, z0=1.0)
    final = {}
    for kind in q6run.CONTROLLERS:
        run = q6run.simulate(q6run.make_controller(kind, P), hover, case, 20.0)
        assert run.crashed is None
        final[kind] = np.abs(run.x[-1, list(q6.TRACKED)] - run.ref[-1])
    assert np.all(final["LQG-1DOF"] < 1e-6) and np.all(final["LQG-2DOF"] < 1e-6)
    assert final["LQR"][0] > 3e-3


def test_controller_state_restore_reproduces_run():
    """Saving the controller state mid-run (JSON) and restoring it into a fresh controller
    reproduces the commands exactly (what get/set FMU state needs)."""
    for kind in q6run.CONTROLLERS:
        c1, c2 = q6run.make_controller(kind, P), q6run.make_controller(kind, P)
        tr = Trajectory("helix")
        rng = np.random.default_rng(5)
        ys = qp.hover_state(1.0, 0.0, 1.0) + 0.01 * rng.normal(size=(30, 12))
        for k in range(15):
            c1.step(ys[k], tr.reference(0.01 * k))
        c2.set_state(json.loads(json.dumps(c1.get_state())))
        for k in range(15, 30):
            np.testing.assert_array_equal(c1.step(ys[k], tr.reference(0.01 * k)),
                                          c2.step(ys[k], tr.reference(0.01 * k)))


def test_short_study_key_properties():
    """4 s of the full 2 x 3 x 3 study, main reading and MATLAB reading (Islam's claims are
    checked on the long run, tests/test_quad6_study.py).

    * every run survives;
    * MATLAB 2-DOF (reference only through the integrators): far smaller roll/pitch peak
      than the 1-DOF form, and it lags the moving circle more;
    * state-reference 2-DOF (main): the velocity feedforward steps at the second sample and
      acts through Kx directly, so its roll moment peak is the larger one (the 1-DOF form
      filters the step through the estimator);
    * measurement noise raises the LQR's thrust effort far more than the LQG's (Kalman filter).
    """
    res = q6run.run_study(duration=4.0)
    mat = q6run.run_study(duration=4.0, controllers=("LQG-1DOF", "LQG-2DOF"), reading="matlab")
    assert len(res.runs) == 18 and len(mat.runs) == 12
    assert len(res.table().splitlines()) == 19
    for key, run in list(res.runs.items()) + list(mat.runs.items()):
        assert run.crashed is None, key
        assert np.all(np.isfinite(run.rmse_pct)), key
    for tr in ("circle", "helix"):
        for case in ("clean", "disturbance", "disturbance+noise"):
            one, two = mat.runs[(tr, case, "LQG-1DOF")], mat.runs[(tr, case, "LQG-2DOF")]
            assert two.effort_peak[1] < 0.5 * one.effort_peak[1]
            assert two.rmse_pct[0] > one.rmse_pct[0]
            np.testing.assert_array_equal(one.u, res.runs[(tr, case, "LQG-1DOF")].u)  # same 1-DOF
            assert res.runs[(tr, case, "LQG-2DOF")].effort_peak[1] > 2.0 * one.effort_peak[1]
        lqr_noise = res.runs[(tr, "disturbance+noise", "LQR")].effort_rms[0] - \
            res.runs[(tr, "disturbance", "LQR")].effort_rms[0]
        lqg_noise = res.runs[(tr, "disturbance+noise", "LQG-2DOF")].effort_rms[0] - \
            res.runs[(tr, "disturbance", "LQG-2DOF")].effort_rms[0]
        assert lqr_noise > 3 * lqg_noise


def test_readings_share_gains_and_differ_in_the_reference_path():
    """The three readings: 'state_reference' and 'matlab' have identical gains (only where r
    enters differs); 'matlab_qxu_neg' other gains.  The 1-DOF design drops the reference key."""
    d = {k: q6.design_quad6_lqg(P, dof=2, **q6.reading_options(k, 2)) for k in q6.LQG_READINGS}
    assert q6.MAIN_READING == "state_reference"
    assert d["state_reference"].reference == "state" and d["matlab"].reference == "integrator"
    for name in ("Kx", "Ki", "L"):
        np.testing.assert_array_equal(getattr(d["state_reference"], name), getattr(d["matlab"], name))
    assert not np.allclose(d["matlab_qxu_neg"].Ki, d["matlab"].Ki)
    assert q6.reading_options("state_reference", 1)["reference"] == "integrator"
    with pytest.raises(ValueError, match="unknown LQG reading 'equal'"):
        q6.reading_options("equal", 2)


def test_state_reference_law_on_the_core():
    """2-DOF, reference='state': u = u_op - Kx (xhat - C^+ (r - y_op)) - Ki xi, the estimator
    update identical to MATLAB's (it sees u and y only); 'integrator' ignores r in u."""
    A = np.array([[0.0, 1.0], [0.0, 0.0]])
    B = np.array([[0.0], [1.0]])
    C = np.eye(2)
    kw = dict(QXU=np.eye(3), QWV=np.eye(4), QI=np.eye(1), Ts=0.1, dof=2, tracked=[0])
    ds = lqg.design_lqg(A, B, C, None, reference="state", **kw)
    dm = lqg.design_lqg(A, B, C, None, **kw)
    np.testing.assert_array_equal(ds.Kx, dm.Kx)
    cs, cm = lqg.LQGController(ds), lqg.LQGController(dm)
    y, r = np.array([0.2, 0.0]), np.array([1.0, 0.5])  # full-length reference: position and rate
    us, um = cs.step(y, r), cm.step(y, r)
    np.testing.assert_allclose(us, -ds.Kx @ (np.zeros(2) - r), rtol=1e-15)
    np.testing.assert_array_equal(um, [0.0])
    np.testing.assert_allclose(cs.xi, cm.xi, rtol=0, atol=0)  # same integrator: Ts (r0 - y0)
    # the estimator sees u and y only: its update is MATLAB's, with this sample's u
    np.testing.assert_allclose(cs.xhat, ds.Ad @ np.zeros(2) + ds.Bd @ us + ds.L @ y, rtol=1e-14)
    d2 = lqg.LQGDesign.from_dict(json.loads(ds.to_json()))
    assert d2.reference == "state"
    old = ds.to_dict()
    del old["reference"]  # designs written before the option load as MATLAB's
    assert lqg.LQGDesign.from_dict(old).reference == "integrator"
    with pytest.raises(lqg.LQGDesignError, match="reference='state' is a 2-DOF structure"):
        lqg.design_lqg(A, B, C, None, reference="state", **{**kw, "dof": 1})
    with pytest.raises(lqg.LQGDesignError, match="reference must be one of"):
        lqg.design_lqg(A, B, C, None, reference="feedforward", **kw)


def test_unknown_controller_kind():
    with pytest.raises(ValueError, match="unknown controller kind 'PID'"):
        q6run.make_controller("PID")
