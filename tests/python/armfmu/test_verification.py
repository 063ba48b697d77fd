"""The FMU co-simulation against an independent integration of the paper's equations.

armfmu.verify re-types eqs. (22)-(25) from the paper and integrates them with scipy; it
shares no code with the FMUs or with armfmu.master. Two comparisons:

* sampled-data loop (what a Gauss-Seidel co-simulation is: τ held over each 50 us step, the
  observer fed the held q and τ), 2 s, odeint per step. It must agree with the FMUs to the
  accuracy of the two integrators, not just "roughly". Measured (2 s, δ = 1e-4 rad/s):
  |Δq| <= 8e-6 rad, |Δτ| <= 1.4e-3 N.m at the checkpoints, every metric within 2.6e-4
  (relative). The residual comes from the regularised Coulomb friction fc·tanh(q̇/δ) of the
  independent plant versus the FMU's exact stick-slip model (the FMU's RK4 error is ~1e-11 rad).
  Tolerances: |Δq| <= 1e-4 rad, |Δτ| <= 1e-2 N.m + 1e-4 |τ|, metrics <= 1e-3.
  (Between checkpoints FIDC's τ can differ by up to 2·fc0 ≈ 1.7 N.m at isolated instants when
  a joint is stuck: the FMU's stuck joint has q̇ = 0 exactly, so F0's sgn is 0, the regularised
  one has |q̇| ~ 1e-6 rad/s and sgn = ±1. That is why τ is compared at checkpoints.)
* continuous-time loop (no sampling), solve_ivp/LSODA, 10 s, against the 10 s co-simulations.
  Sampling at 50 us acts like a delay of about h/2 = 25 us in a loop whose fastest time
  constants are ~1e-4 s, so ~1 % is the expected difference. Measured: RMS/max tracking
  error and observer error within 0.6 %, RMS τ within 1.1 % (FIDC), peak τ (= τ(0)) exact.
  Tolerances: 2 % on every metric; checkpoints (t >= 0.25 s) |Δq| <= 5e-3 rad,
  |Δτ| <= 0.05 N.m + 2 % |τ|.
* regularisation: δ = 1e-3 vs 1e-5 rad/s changes no metric by more than 1e-3 (measured
  < 1e-4 for the continuous loop), so the regularisation does not change the results.
"""

import numpy as np
import pytest

from armfmu import fmi, master, scenarios
from armfmu.metrics import metrics
from armfmu import verify
from support.paper import PAPER_STEP

H = PAPER_STEP
SHORT = 2.0                 # s, horizon of the sampled-data comparison
CHECKPOINTS = [0.0, 0.05, 0.25, 0.5, 1.0, 1.5, 1.99]   # s (τ is defined on [t_k, t_k+1))
LATE = [t for t in CHECKPOINTS if t >= 0.25]

SAMPLED_TOL = {"q": 1e-4, "tau_abs": 1e-2, "tau_rel": 1e-4, "metric": 1e-3}
CONT_TOL = {"q": 5e-3, "tau_abs": 0.05, "tau_rel": 0.02, "metric": 0.02}
REG_TOL = 1e-3


def idx(ts):
    return [int(round(t / H)) for t in ts]


def assert_metrics_close(m_ref, m_fmu, rtol, what):
    diffs = verify.compare(m_ref, m_fmu)
    assert set(diffs) == {k for k, v in m_fmu.items() if v is not None}, diffs
    bad = {k: v for k, v in diffs.items() if v > rtol}
    assert not bad, f"{what}: metrics differ by more than {rtol:g} (relative): {bad}"


@pytest.fixture(scope="module")
def short_cosim(fmu_dir):
    return {c: master.run_closed_loop(c, step=H, stop=SHORT, fmu_dir=fmu_dir) for c in verify.CONFIGS}


@pytest.fixture(scope="module")
def full_cosim(fmu_dir, gs_oftc, gs_fidc):
    return {"oftc": gs_oftc, "fidc": gs_fidc,
            "oftc_friction": master.run_closed_loop("oftc_friction", step=H, stop=10.0, fmu_dir=fmu_dir)}


@pytest.mark.parametrize("controller", list(verify.CONFIGS))
def test_sampled_data_loop_matches_cosimulation(controller, short_cosim):
    r = short_cosim[controller]
    ind = verify.sampled(controller, stop=SHORT, step=H, delta=1e-4)
    k = idx(CHECKPOINTS)
    np.testing.assert_allclose(ind.q[k], r.q[k], rtol=0, atol=SAMPLED_TOL["q"])
    np.testing.assert_allclose(ind.tau[k], r.tau[k], rtol=SAMPLED_TOL["tau_rel"], atol=SAMPLED_TOL["tau_abs"])
    if r.qd_hat is not None:
        np.testing.assert_allclose(ind.qd_hat[k], r.qd_hat[k], rtol=1e-4, atol=1e-3)
    # steady-state window [1, 2] s on the short horizon
    assert_metrics_close(verify.metrics(ind, ss_start=1.0), verify.metrics(r, ss_start=1.0),
                         SAMPLED_TOL["metric"], f"{controller} sampled")


@pytest.mark.parametrize("controller", list(verify.CONFIGS))
def test_continuous_loop_matches_cosimulation_metrics(controller, full_cosim):
    r = full_cosim[controller]
    ind = verify.continuous(controller, stop=10.0, step=H, delta=1e-4)
    k = idx(LATE)
    np.testing.assert_allclose(ind.q[k], r.q[k], rtol=0, atol=CONT_TOL["q"])
    np.testing.assert_allclose(ind.tau[k], r.tau[k], rtol=CONT_TOL["tau_rel"], atol=CONT_TOL["tau_abs"])
    np.testing.assert_allclose(ind.tau[0], r.tau[0], rtol=1e-9)  # τ(0): same formula, same state
    # the table's metrics, with its windows: [0, 10], [2, 10] and [0.5, 10] s
    m_fmu = verify.metrics(r)
    assert_metrics_close(verify.metrics(ind), m_fmu, CONT_TOL["metric"], f"{controller} continuous")
    # and the independent metric code agrees with armfmu.metrics on the same run
    m_c = metrics(r)
    for key, v in m_fmu.items():
        if v is not None:
            np.testing.assert_allclose(v, m_c[key], rtol=1e-12)


@pytest.mark.parametrize("controller", ["oftc_friction", "fidc"])
def test_regularisation_does_not_change_metrics(controller):
    a = verify.metrics(verify.continuous(controller, stop=SHORT, step=H, delta=1e-3), ss_start=1.0)
    b = verify.metrics(verify.continuous(controller, stop=SHORT, step=H, delta=1e-5), ss_start=1.0)
    assert max(verify.compare(a, b).values()) < REG_TOL


def test_independent_torque_at_t0_is_the_hand_computed_value():
    from support.paper import TAU0

    for c, law in (("oftc", "oftc"), ("fidc", "fidc")):
        cfg = verify._cfg(c, None)
        v = (0.0, 0.0)
        np.testing.assert_allclose(verify.torque(cfg, 0.0, 0.2, 0.2, *v), TAU0[law], rtol=1e-6)


# --- beyond the paper: OftcController's new parameters keep the paper's law by default -------
# sha256 of the outputs [tau, q_hat, qd_hat] of OftcController driven alone (prescribed q(t),
# 10,000 steps of 50 us), recorded with the FMU built BEFORE the beyond-paper parameters were
# added (commit 6f530d4), re-recorded once when the maths moved to the `libm` crate (src/math.rs).
# The defaults must reproduce them bit for bit.
BASELINE_SHA256 = {
    "default": "fd8f7b9d9843e79e84a2095ab930a4a500e4c90ccdd6e4044a2ba122334dc17c",
    "observer_friction": "42a8e9f342ec3cc0ceee6a02c34709fec9ef85287055762400da790705dbd2ee",
}


def drive_controller(fmu_dir, params, n=10000, h=5e-5, outputs=None):
    import math

    outputs = outputs or ["tau[1]", "tau[2]", "q_hat[1]", "q_hat[2]", "qd_hat[1]", "qd_hat[2]"]
    s = fmi.Slave(fmi.fmu_path("OftcController", fmu_dir))
    try:
        s.fmu.setupExperiment(startTime=0.0, stopTime=n * h)
        s.set(params)
        s.fmu.enterInitializationMode()
        ins = s.vrs(["q[1]", "q[2]", "q_ref[1]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]"])
        outs = s.vrs(outputs)
        w = 2 * math.pi

        def u(t):
            q = [0.2 + 0.8 * math.sin(w * t) + 0.05 * math.sin(37 * t), 0.2 + 0.9 * math.sin(w * t) - 0.03 * math.cos(53 * t)]
            return q + [math.sin(w * t)] * 2 + [w * math.cos(w * t)] * 2 + [-w * w * math.sin(w * t)] * 2

        s.fmu.setReal(ins, u(0.0))
        s.fmu.exitInitializationMode()
        rec = [s.fmu.getReal(outs)]
        for k in range(n):
            s.fmu.setReal(ins, u(k * h))
            s.fmu.doStep(k * h, h)
            rec.append(s.fmu.getReal(outs))
        return np.array(rec)
    finally:
        s.close()


@pytest.mark.parametrize("name, params", [("default", {}), ("observer_friction", {"observer_friction": True})])
def test_default_parameters_are_bitwise_the_paper_law(fmu_dir, name, params):
    import hashlib

    a = drive_controller(fmu_dir, params)
    assert hashlib.sha256(a.tobytes()).hexdigest() == BASELINE_SHA256[name]


def test_sigma_hat_is_zero_unless_extended(fmu_dir):
    names = ["sigma_hat[1]", "sigma_hat[2]"]
    assert not drive_controller(fmu_dir, {}, n=200, outputs=names).any()
    assert np.all(np.abs(drive_controller(fmu_dir, scenarios.preset("oftc_eso").parameters, n=2000, outputs=names)[-1]) > 0)


def test_beyond_paper_output_feedback_reaches_the_goal(fmu_dir, gs_fidc):
    """Angles only (OftcController has no velocity input), 50 us, 10 s: steady-state RMS
    tracking error within 2x of FIDC's on both joints (measured: 0.45x / 0.15x), no torque
    chatter, the observer error an order of magnitude below the paper's HGO."""
    r = master.run_closed_loop("oftc_beyond", step=H, stop=10.0, fmu_dir=fmu_dir)
    m, f = metrics(r), metrics(gs_fidc)
    ratio = [a / b for a, b in zip(m["rms_e_2_10"], f["rms_e_2_10"])]
    assert max(ratio) < 2.0, ratio
    assert max(ratio) < 0.75, ratio  # regression margin on the measured 0.45
    assert max(m["peak_abs_tau"]) <= 250.0 + 1e-9  # tau_max
    assert max(m["rms_obs_qd_err"]) < 0.05  # paper's HGO: ~1 rad/s
    from armfmu import sweep
    assert max(sweep.hf_torque(r)) < 1.0
