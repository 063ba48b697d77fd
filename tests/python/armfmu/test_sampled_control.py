"""law = 2 (sampled-data output feedback, preset sampled_1ms) at 1 ms under both masters, and
TwoLinkArm's encoder outputs."""

import numpy as np
import pytest

from armfmu import robustness, scenarios
from armfmu.fmi import Slave
from armfmu.master import run_alone, run_closed_loop
from armfmu.paths import fmu_path


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_sampled_1ms_nominal_beats_fidc_at_50us_in_fmpy(fmu_dir, scheme):
    r = robustness.cell("sampled_1ms", scheme, 1e-3, "nominal", backend="fmpy", fmu_dir=fmu_dir)
    assert "failed" not in r, r
    # measured (docs/results.md): 0.63/0.66 of FIDC's error at 50 us (Gauss-Seidel), 0.58/0.57 (Jacobi),
    # the preset as shipped under both masters
    assert max(r["ratio_to_fidc"]) < 0.95, r
    assert max(r["hf_tau"]) < 0.2 and max(r["peak_tau_after_0_1"]) < 30.0, r


def test_inertia_half_jacobi_tracks_in_fmpy(fmu_dir):
    r = robustness.cell("sampled_1ms", "jacobi", 1e-3, "inertia x0.5", backend="fmpy", fmu_dir=fmu_dir)
    # measured 0.39/0.54 of FIDC's error, HF tau 0.03 N.m, peak 9 N.m
    assert "failed" not in r and max(r["ratio_to_fidc"]) < 0.8 and max(r["hf_tau"]) < 0.2, r
    assert max(r["peak_tau_after_0_1"]) < 30.0, r


@pytest.mark.parametrize("scheme,plant", [("jacobi", "nominal"), ("gauss-seidel", "encoder 2^12 + noise 1e-4"),
                                          ("jacobi", "point-to-point with hold")])
def test_native_ssp_cell_equals_the_fmpy_loop(fmu_dir, cosim, scheme, plant):
    """The matrix runs the SSP in the native runner; the same cell in fmpy gives the same angles."""
    a = robustness.cell("sampled_1ms", scheme, 1e-3, plant)
    b = robustness.cell("sampled_1ms", scheme, 1e-3, plant, backend="fmpy", fmu_dir=fmu_dir)
    assert "failed" not in a and "failed" not in b, (a, b)
    assert a["rms_e_2_10"] == b["rms_e_2_10"], (a, b)


def test_sampled_1ms_goal_at_1ms_both_masters(cosim):
    """sampled_1ms at 1 ms as shipped (nothing set per master): every plant scenario, the 2^16
    encoder and the hold under both masters, against FIDC's own cells at 50 us (the matrix
    measures them again)."""
    rows = robustness.matrix(presets=["sampled_1ms"], steps=[1e-3])
    fidc = {r["plant"]: r for r in rows if r["preset"] == "fidc"}
    for plant, ref in robustness.FIDC_50US.items():
        assert np.allclose(fidc[plant]["rms_e_2_10"], ref, rtol=5e-3), (plant, fidc[plant]["rms_e_2_10"])
    goal = robustness.goal(rows)
    assert len(goal) == 2 * len(robustness.PLANTS)
    missed = [g for g in goal if not g[2]]
    assert not missed, missed
    # the smallest margin measured is 1.03 (2^12 counts + noise, HF tau; no goal of its own);
    # the goal's cells have at least 1.16 (inertia x2 under Gauss-Seidel, its peak tau)
    assert min(g[3] for g in goal if g[1] != "encoder 2^12 + noise 1e-4") > 1.05, goal
    # the hold: the estimates stay in the parameter box and (almost) put over 7-10 s; measured
    # <= 1.8 % of the box under Gauss-Seidel, <= 3.6 % under Jacobi (fv2, fc2: the friction of the
    # light joint) before the disturbance-rate state; with it fv2 moves 5.0 % of its box (0.0024
    # N.m.s/rad) under Gauss-Seidel, <= 2.0 % under Jacobi
    pre = scenarios.preset("sampled_1ms").parameters
    nom = [pre[f"p_nom[{i}]"] for i in (1, 2, 3, 4)] + [pre["fv_nom[1]"], pre["fv_nom[2]"], pre["fc_nom[1]"], pre["fc_nom[2]"]]
    rng = 20.0  # adapt_range's default (src/control/sampled.rs ParameterBox)
    c = (rng * nom[0] * rng * nom[1]) ** 0.5
    lo = [nom[0] / rng, nom[1] / rng, -c, -c, 0, 0, 0, 0]
    hi = [rng * nom[0], rng * nom[1], c, c] + [4 * x for x in nom[4:]]
    for r in (r for r in rows if r["plant"] == robustness.HOLD and r["preset"] == "sampled_1ms"):
        assert all(lo[j] <= x <= hi[j] for j, x in enumerate(r["estimates_end"])), r
        drift = [d / (hi[j] - lo[j]) for j, d in enumerate(r["estimates_spread_last_3s"])]
        print(r["scheme"], "hold drift, share of the box:", [round(x, 4) for x in drift])
        assert max(drift) < 0.06, (r["scheme"], drift)


def test_goal_flags_a_miss():
    """goal() is a check that can fail: a cell worse than FIDC, a limit cycle, a divergence."""
    base = {"preset": "sampled_1ms", "step": 1e-3, "scheme": "jacobi", "peak_tau_after_0_1": [10.0, 5.0]}
    rows = [dict(base, plant="nominal", ratio_to_fidc=[1.3, 0.5], hf_tau=[0.1, 0.1]),
            dict(base, plant="friction x2", ratio_to_fidc=[0.5, 0.5], hf_tau=[2.0, 0.1]),
            dict(base, plant="inertia x2", failed="tau[1] = NaN"),
            dict(base, plant="inertia x0.7", ratio_to_fidc=[0.5, 0.25], hf_tau=[0.1, 0.1])]
    got = {g[1]: g for g in robustness.goal(rows)}
    assert not got["nominal"][2] and got["nominal"][4] == "RMS e <= FIDC's"
    assert not got["friction x2"][2] and got["friction x2"][4] == "HF tau <= 1 N.m"
    assert not got["inertia x2"][2]
    assert got["inertia x0.7"][2] and got["inertia x0.7"][3] == 2.0


def _q_meas(fmu_dir, params, n=200, h=1e-3):
    times = h * np.arange(n + 1)
    rec = run_alone("TwoLinkArm", times, fmu_dir=fmu_dir, params=params,
                    drive=(["tau[1]", "tau[2]"], np.full((n, 2), 0.5)), observe=["q[1]", "q[2]", "q_meas[1]", "q_meas[2]"])
    return rec


def test_q_meas_is_q_bitwise_by_default(fmu_dir):
    rec = _q_meas(fmu_dir, {})
    for i in (1, 2):
        assert rec[f"q_meas[{i}]"].tobytes() == rec[f"q[{i}]"].tobytes()


def test_encoder_noise_is_deterministic_per_seed(fmu_dir):
    enc = {"encoder_counts": 4096, "noise_std[1]": 1e-4, "noise_std[2]": 2e-4}
    a = _q_meas(fmu_dir, {**enc, "noise_seed": 3})
    b = _q_meas(fmu_dir, {**enc, "noise_seed": 3})
    c = _q_meas(fmu_dir, {**enc, "noise_seed": 4})
    assert a["q_meas[1]"].tobytes() == b["q_meas[1]"].tobytes() and a["q_meas[2]"].tobytes() == b["q_meas[2]"].tobytes()
    assert not np.array_equal(a["q_meas[1]"], c["q_meas[1]"])
    err = a["q_meas[1]"] - a["q[1]"]
    assert 0 < np.std(err) < 1e-3
    # quantization alone: multiples of the count
    d = _q_meas(fmu_dir, {"encoder_counts": 4096})
    k = d["q_meas[2]"] / (2 * np.pi / 4096)
    assert np.allclose(k, np.round(k), atol=1e-9, rtol=0)


def test_encoder_continues_identically_after_reset_and_state_restore(fmu_dir):
    enc = {"encoder_counts": 65536, "noise_std[1]": 1e-4, "noise_std[2]": 1e-4, "noise_seed": 11}
    vrs_names = ["q_meas[1]", "q_meas[2]"]

    def run(s, n, t0=0.0):
        out = []
        for k in range(n):
            s.fmu.doStep(currentCommunicationPoint=t0 + k * 1e-3, communicationStepSize=1e-3)
            out.append(s.fmu.getReal(s.vrs(vrs_names)))
        return np.array(out)

    with Slave(fmu_path("TwoLinkArm", fmu_dir)) as s:
        for rep in range(2):  # the second pass after fmi2Reset
            s.set(enc)
            s.fmu.setupExperiment(startTime=0.0)
            s.fmu.enterInitializationMode()
            s.fmu.exitInitializationMode()
            first = run(s, 50)
            state = s.fmu.getFMUstate()
            ser = s.fmu.serializeFMUstate(state)
            after = run(s, 50, 0.05)
            s.fmu.setFMUstate(state)
            again = run(s, 50, 0.05)
            s.fmu.setFMUstate(s.fmu.deSerializeFMUstate(ser))
            third = run(s, 50, 0.05)
            assert after.tobytes() == again.tobytes() == third.tobytes()
            if rep == 0:
                ref = (first, after)
            else:
                assert first.tobytes() == ref[0].tobytes() and after.tobytes() == ref[1].tobytes()
            s.fmu.freeFMUstate(state)
            s.fmu.reset()
