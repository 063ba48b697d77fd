"""law = 2 (sampled-data output feedback, preset sampled_1ms) at 1 ms under both masters, and
TwoLinkArm's encoder outputs (issue 10)."""

import numpy as np
import pytest

from armfmu import robustness
from armfmu.fmi import Slave
from armfmu.master import run_alone, run_closed_loop
from armfmu.paths import fmu_path


@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_sampled_1ms_nominal_beats_fidc_at_50us(fmu_dir, scheme):
    r = robustness.cell("sampled_1ms", scheme, 1e-3, "nominal", fmu_dir=fmu_dir)
    assert "failed" not in r, r
    # measured 0.42/0.28 (Gauss-Seidel), 0.49/0.33 (Jacobi) of FIDC's error at 50 us
    assert max(r["ratio_to_fidc"]) < 0.7, r
    assert max(r["hf_tau"]) < 0.5 and max(r["peak_tau_after_0_1"]) < 30.0, r


@pytest.mark.xfail(strict=True, reason="measured: inertia x0.5 under Jacobi falls into a torque limit cycle "
                   "(5x / 12x FIDC, HF tau 8 N.m) with sampled_1ms; not reached (report of issue 10)")
def test_inertia_half_jacobi_tracks(fmu_dir):
    r = robustness.cell("sampled_1ms", "jacobi", 1e-3, "inertia x0.5", fmu_dir=fmu_dir)
    assert "failed" not in r and max(r["ratio_to_fidc"]) < 2.0 and max(r["hf_tau"]) < 1.0, r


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
