"""Closed-loop co-simulation of the controllers with the arm (armfmu.master, Gauss–Seidel).

Paper's scenario: communication step 50 us, 10 s, q_d = sin(2 pi t), q(0) = [0.2, 0.2] rad.
The 10 s runs are session fixtures (conftest.py) shared by the tests here.

Measured with the FMUs of this repo (rad, joints 1/2), RMS tracking error over [2, 10] s:
OFTC + HGO (paper) 0.149/0.151, FIDC 0.0025/0.0070. An independent C implementation of the
same equations gave the same numbers to 5 digits. The bounds below leave margin for
numerical details (internal integrator, step), not for a different controller.
"""


import numpy as np
import pytest
from fmpy import simulate_fmu

from armfmu import fmi, master
from armfmu.metrics import metrics
from support.paper import MAX_BOUND, RMS_BOUND, TAU0


def window(r, a, b=None):
    b = r.t[-1] if b is None else b
    return (r.t >= a - 1e-12) & (r.t <= b + 1e-12)


def rms(x):
    return np.sqrt(np.mean(np.square(x), axis=0))


@pytest.fixture(params=["oftc", "fidc"])
def run(request):
    return request.getfixturevalue(f"gs_{request.param}")


def test_run_is_complete_and_finite(run):
    n = int(round(10.0 / 5e-5))
    assert run.t.shape == (n + 1,) and run.t[0] == 0.0 and run.t[-1] == 10.0
    assert run.tau.shape == (n, 2)
    arrays = [run.q, run.qd, run.tau] + ([run.q_hat, run.qd_hat] if run.q_hat is not None else [])
    assert all(np.all(np.isfinite(a)) for a in arrays)
    # the master fed the plant's initial state to the controller: q(0) = q0 of the contract
    np.testing.assert_array_equal(run.q[0], [0.2, 0.2])
    np.testing.assert_array_equal(run.qd[0], [0.0, 0.0])


def test_initial_torque_matches_hand_computation(run):
    # tau(0) is fixed by the formulas and the initial state (hand-computed from eqs. (23), (25) at
    # q(0) = 0.2, q_ref(0) = 0): the controller sampled q(0) and the reference at t = 0.
    np.testing.assert_allclose(run.tau[0], TAU0[run.controller], rtol=1e-6)


def test_bounded(run):
    tt = run.t[:-1]
    # |q| < 2 rad: the reference has amplitude 1 rad and q starts 0.2 rad off; more than
    # twice the amplitude means the loop lost the arm (measured max 1.22 rad, OFTC joint 2).
    assert np.max(np.abs(run.q)) < 2.0
    # |qd| < 100 rad/s: reference speed is 2 pi = 6.3 rad/s; the 228 N.m initial kick on the
    # very light joint 2 gives a short transient of up to 65 rad/s (OFTC), 8 rad/s (FIDC).
    assert np.max(np.abs(run.qd)) < 100.0
    # The largest torque is the initial one, whose value is known (test above): the initial
    # error is the largest the controller sees, anything later above it means trouble
    # (observer peaking, instability).
    assert np.all(np.max(np.abs(run.tau), axis=0) <= np.abs(run.tau[0]) * (1 + 1e-9))
    # After the transient (t >= 0.5 s) the torque needed is M q_dd + C q_d + friction +
    # disturbance, a few N.m (measured max 5.1 N.m); 10 N.m allows for no chattering burst.
    assert np.max(np.abs(run.tau[tt >= 0.5])) < 10.0


def test_tracks(run):
    c = run.controller
    e = run.e
    ss = window(run, 2.0)
    assert np.all(rms(e[ss]) < RMS_BOUND[c]), f"RMS e over [2, 10] s = {rms(e[ss])} rad"
    assert np.all(np.max(np.abs(e[ss]), axis=0) < MAX_BOUND[c])
    np.testing.assert_allclose(e[0], [0.2, 0.2])  # the initial offset it recovered from
    m = metrics(run)
    assert m["rms_e_2_10"] == pytest.approx(rms(e[ss]).tolist())


def test_fidc_tracks_better_than_paper_oftc(gs_oftc, gs_fidc):
    # documents the measured comparison (the paper claims the opposite ranking for
    # robustness); it also guards against the two runs accidentally being the same loop
    ss = window(gs_oftc, 2.0)
    assert np.all(rms(gs_fidc.e[ss]) * 5 < rms(gs_oftc.e[ss]))


def test_observer_converges(gs_oftc):
    # HGO with eps = 0.01: estimates settle within ~0.1 s. q_hat tracks q closely (measured
    # max |q - q_hat| over [0.5, 10] s: 0.016 rad); the velocity estimate is biased by the
    # unmodelled friction and disturbance of the paper's observer (RMS ~1 rad/s, max 1.6).
    r = gs_oftc
    w = window(r, 0.5)
    assert np.max(np.abs(r.q - r.q_hat)[w]) < 0.05
    assert np.all(rms((r.qd - r.qd_hat)[w]) < 1.5)
    assert np.max(np.abs(r.qd - r.qd_hat)[w]) < 3.0
    # at t = 0 the observer starts at the measured angle with zero velocity
    np.testing.assert_array_equal(r.q_hat[0], r.q[0])
    np.testing.assert_array_equal(r.qd_hat[0], [0.0, 0.0])


def test_zero_torque_does_not_meet_the_tracking_bound(fmu_dir):
    # Negative control for the bounds above: the arm under tau = 0 (plus the disturbance)
    # sampled on [2, 10] s, against the same reference.
    res = simulate_fmu(str(fmu_dir / "TwoLinkArm.fmu"), stop_time=10.0, output_interval=1e-3)
    t = res["time"]
    w = t >= 2.0
    e = np.stack([res["q[1]"] - np.sin(2 * np.pi * t), res["q[2]"] - np.sin(2 * np.pi * t)], axis=1)
    assert np.all(rms(e[w]) > 3 * max(RMS_BOUND.values()))


def test_zero_gains_oftc_does_not_track(fmu_dir):
    # Negative control through the same master: OFTC with Kp = Kd = 0 keeps only its
    # feed-forward M0 q_dd + C0 q_d, which with the model mismatch and friction must fail the
    # tracking bound (measured RMS e over [2, 4] s: 0.89 / 6.2 rad).
    r = master.run_closed_loop("oftc", stop=4.0, fmu_dir=fmu_dir,
                              controller_params={"Kp": [0, 0], "Kd": [0, 0]})
    assert np.all(rms(r.e[window(r, 2.0)]) > RMS_BOUND["oftc"])


def test_zero_gains_fidc_does_not_track(fmu_dir):
    # FIDC with Kp = Kd = 0 (feed-forward and friction compensation only) runs away: either
    # the FMUs stop it with an error (the plant refuses |tau| > 1e6 N.m) or it completes
    # with an error far above the bound.
    try:
        r = master.run_closed_loop("fidc", stop=4.0, fmu_dir=fmu_dir,
                                  controller_params={"Kp": [0, 0], "Kd": [0, 0]})
    except fmi.CosimError as err:
        assert err.messages, "the FMU gave no reason"
        assert np.max(np.abs(err.result.e[-1])) > 10 * RMS_BOUND["fidc"]
    else:
        assert np.any(rms(r.e[window(r, 2.0)]) > 10 * RMS_BOUND["fidc"])


def test_observer_friction_variant(fmu_dir, gs_oftc):
    # The observer with nominal friction estimates the velocity much better, and the loop
    # tracks better (measured RMS e over [2, 10] s: 0.018 / 0.078 rad vs 0.149 / 0.151).
    r = master.run_closed_loop("oftc_friction", fmu_dir=fmu_dir)
    w_obs, ss = window(r, 0.5), window(r, 2.0)
    assert np.all(rms((r.qd - r.qd_hat)[w_obs]) < 0.7 * rms((gs_oftc.qd - gs_oftc.qd_hat)[w_obs]))
    assert np.all(rms(r.e[ss]) < 0.7 * rms(gs_oftc.e[ss]))
    np.testing.assert_allclose(r.tau[0], TAU0["oftc"], rtol=1e-6)  # same tau(0): p2_hat(0) = 0


@pytest.mark.parametrize("controller", ["oftc", "fidc"])
def test_jacobi_differs_from_gauss_seidel(fmu_dir, controller):
    # Jacobi master: both FMUs step with the other's previous outputs, so the plant gets the
    # torque one step late. Step 0 is the same (tau(t0) from Initialization Mode), then the
    # runs separate measurably (measured max |dq| over 1 s: 0.012 / 0.022 rad OFTC).
    gs = master.run_closed_loop(controller, stop=1.0, fmu_dir=fmu_dir)
    ja = master.run_closed_loop(controller, stop=1.0, fmu_dir=fmu_dir, scheme="jacobi")
    np.testing.assert_array_equal(ja.tau[0], gs.tau[0])
    np.testing.assert_array_equal(ja.q[1], gs.q[1])
    np.testing.assert_array_equal(ja.tau[1], gs.tau[0])  # the delayed torque
    assert np.all(ja.q[2] != gs.q[2])
    assert np.max(np.abs(ja.q - gs.q)) > 1e-3
    assert np.max(np.abs(ja.tau - gs.tau)) > 1.0
