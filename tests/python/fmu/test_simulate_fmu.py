"""Each FMU on its own under fmpy.simulate_fmu (fmpy's own co-simulation driver)."""

import numpy as np
import pytest
from fmpy import simulate_fmu


def finite_outputs(result, names):
    bad = [n for n in names if not np.all(np.isfinite(result[n]))]
    assert not bad, f"non-finite outputs: {bad}"


def output_names(md):
    return [v.name for v in md.modelVariables if v.causality == "output"]


def test_simulate_fmu_default_settings(fmu_file, model_description):
    # defaults: DefaultExperiment (0..10 s), output interval = stepSize doubled to <= 1000 steps,
    # inputs at their start values, validate=True
    res = simulate_fmu(str(fmu_file))
    assert res["time"][0] == 0.0
    assert res["time"][-1] == pytest.approx(10.0, abs=1e-9)
    assert len(res) > 100
    finite_outputs(res, output_names(model_description))


def test_simulate_fmu_explicit_interval_and_stop(fmu_file, model_description):
    res = simulate_fmu(str(fmu_file), stop_time=0.5, output_interval=1e-3)
    assert len(res) == 501
    assert res["time"][-1] == pytest.approx(0.5, abs=1e-12)
    np.testing.assert_allclose(np.diff(res["time"]), 1e-3, rtol=1e-9)
    finite_outputs(res, output_names(model_description))


def test_plant_at_rest_stays_at_rest(fmu_dir):
    # tau = 0, no disturbance, q'(0) = 0: no force at all (G = 0, C q' = 0, friction
    # f(0) = fv*0 + fc*sgn(0) = 0), so the arm must not move from q0, to rounding.
    res = simulate_fmu(str(fmu_dir / "TwoLinkArm.fmu"), stop_time=2.0, output_interval=1e-3,
                       start_values={"dist_amp[1]": 0.0, "dist_amp[2]": 0.0,
                                     "q0[1]": 0.2, "q0[2]": -0.7})
    np.testing.assert_allclose(res["q[1]"], 0.2, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["q[2]"], -0.7, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["qd[1]"], 0.0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["qd[2]"], 0.0, rtol=0, atol=1e-12)


def test_plant_moves_under_its_disturbance(fmu_dir):
    # counterpart of the test above (so that one cannot pass with a frozen plant): with
    # tau = 0 the default disturbance [0.2, 0.1] sin(10 t) N.m alone must move the arm;
    # joint 2 (very light, fc2 = 0.002 N.m << 0.1 N.m) visibly, joint 1 (fc1 = 0.6996 N.m
    # > 0.2 N.m) hardly: only the coupling with joint 2 drives it.
    res = simulate_fmu(str(fmu_dir / "TwoLinkArm.fmu"), stop_time=1.0, output_interval=1e-3)
    assert np.max(np.abs(res["q[2]"] - 0.2)) > 0.1
    assert np.max(np.abs(res["qd[2]"])) > 0.5
