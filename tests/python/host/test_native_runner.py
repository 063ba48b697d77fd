"""The native runner (``cosim``, tools/host/src/bin/cosim.rs) against the fmpy master (armfmu.master).

Both load the same packaged FMUs and make the same FMI calls in the same order, so the
recorded trajectories and the metrics must be equal to the last bit (no tolerance), except
``hf_tau``: numpy's moving average is a BLAS dot product (its summation order is not numpy's),
so the runner's agrees to ``HF_TAU_RTOL``. The runner's result folder (``--out``) is read by
column name (armfmu.results). 1 s at the paper's 50 us step (20,000 steps) per case.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from armfmu import fmi, master, results, study
from armfmu import metrics as armfmu_metrics
from conftest import PAPER_STEP, REPO_ROOT

STOP = 1.0
HF_TAU_RTOL = 1e-12


@pytest.fixture(scope="session")
def runner(cosim):
    return cosim


def run_native(runner, tmp_path, controller, step=PAPER_STEP, stop=STOP, sets=(), scheme=None, extra=()):
    args = ["--controller", controller, "--step", repr(step), "--stop", repr(stop), "--metrics", *extra]
    for s in sets:
        args += ["--set", s]
    if scheme:
        args += ["--scheme", scheme]
    return results.run(runner, args, tmp_path / controller)


def assert_bitwise(a, b, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} vs {b.shape}"
    same = (a.view(np.uint64) == b.view(np.uint64))
    assert same.all(), f"{what}: {np.count_nonzero(~same)} values differ, first at index {np.argmax(~same)}"


def compare(result, r: results.CosimResult):
    n = len(result.t) - 1
    assert r.manifest["rows"] == n + 1 and r.data.shape == (n + 1, len(r.columns))
    native = r.to_result(result.controller)
    assert_bitwise(native.t, result.t, "t")
    for name in ("q", "qd", "q_ref", "qd_ref", "qdd_ref", "tau", "q_hat", "qd_hat", "tau_out"):
        ours, theirs = getattr(native, name), getattr(result, name)
        assert (ours is None) == (theirs is None), name
        if theirs is not None:
            assert_bitwise(ours, theirs, name)
    assert np.isnan(r["arm.tau[1]"][n])  # the last row has no step
    expected = study.evaluate(result)
    for key, value in r.metrics.items():
        if key == "hf_tau" and value is not None:
            np.testing.assert_allclose(value, expected[key], rtol=HF_TAU_RTOL, atol=0)
        else:
            assert value == expected[key], f"metric {key}: native {value!r} vs fmpy {expected[key]!r}"
    assert set(armfmu_metrics.metrics(result)) - set(r.metrics) == {"controller", "label", "scheme", "step_s",
                                                                      "stop_s", "wall_time_s"}


@pytest.mark.parametrize("controller", ["oftc", "fidc"])
def test_paper_scenario_bitwise(runner, tmp_path, controller):
    r = run_native(runner, tmp_path, controller)
    assert r.status == "ok" and r.failure is None
    result = master.run_closed_loop(controller, step=PAPER_STEP, stop=STOP)
    compare(result, r)
    assert r.manifest["steps_done"] == r.manifest["steps"] == len(result.t) - 1
    comps = {c["name"]: c for c in r.manifest["components"]}
    assert comps["controller"]["parameter_sets"] == [controller] and comps["arm"]["parameter_sets"] == []


def test_metrics_of_a_long_run_match_study_evaluate(runner, tmp_path):
    """Past 2.02 s the runner also reports hf_tau and growth."""
    r = run_native(runner, tmp_path, "oftc", stop=2.5)
    compare(master.run_closed_loop("oftc", step=PAPER_STEP, stop=2.5), r)
    assert r.metrics["hf_tau"] is not None and r.metrics["growth"] is not None


def test_parameters_and_fixed_values_bitwise(runner, tmp_path):
    """--set and a program's .ssv reach the same variables in the same order as the Python master's dicts."""
    sets = ["arm.dist_amp[1]=0.3", "arm.q0[2]=-0.1", "controller.Kp=[120, 110]", "controller.epsilon=0.02"]
    r = run_native(runner, tmp_path, "oftc_friction", stop=0.5, sets=sets)
    assert r.status == "ok"
    result = master.run_closed_loop(
        "oftc_friction", step=PAPER_STEP, stop=0.5,
        plant_params={"dist_amp[1]": 0.3, "q0[2]": -0.1},
        controller_params={"Kp": [120, 110], "epsilon": 0.02})
    compare(result, r)
    types = {"arm": results.variable_types(REPO_ROOT / "target" / "fmu" / "TwoLinkArm.fmu"),
             "controller": results.variable_types(REPO_ROOT / "target" / "fmu" / "OftcController.fmu")}
    ssv = results.write_parameter_set(tmp_path / "p.ssv", "p", {"arm.dist_amp[1]": 0.3, "arm.q0[2]": -0.1,
                                      "controller.Kp[1]": 120, "controller.Kp[2]": 110, "controller.epsilon": 0.02}, types)
    via_file = run_native(runner, tmp_path / "file", "oftc_friction", stop=0.5, extra=["--parameter-set", ssv])
    assert_bitwise(via_file.data, r.data, "the .ssv run")


def test_jacobi_and_other_step_bitwise(runner, tmp_path):
    r = run_native(runner, tmp_path, "oftc", step=2e-5, stop=0.3, scheme="jacobi")
    result = master.run_closed_loop("oftc", step=2e-5, stop=0.3, scheme="jacobi")
    compare(result, r)


def test_failure_is_reported_like_fmpy(runner, tmp_path):
    """At 1 ms the paper's loop diverges: same function, time and log; exit status 2."""
    r = run_native(runner, tmp_path, "oftc", step=1e-3, stop=1.0)
    with pytest.raises(fmi.CosimError) as info:
        master.run_closed_loop("oftc", step=1e-3, stop=1.0)
    err = info.value
    assert r.status == "failed" and r.metrics is None
    f = r.failure
    assert (f["component"], f["model"], f["function"], f["status"]) == ("arm", err.model, err.function, "Error")
    assert f["time"] == err.time
    assert str(r.error()) == str(err) and r.messages() == err.messages
    # the rows up to the failing step, as in the partial result
    assert r.manifest["rows"] == len(err.result.t) == r.manifest["steps_done"] + 1
    assert_bitwise(r["arm.q[1]"], err.result.q[:, 0], "q[1] up to the failure")
    proc = subprocess.run([str(runner), "--controller", "oftc", "--step", "1e-3", "--stop", "1", "--quiet"],
                          capture_output=True, text=True)
    assert proc.returncode == 2 and "fmi2DoStep returned ERROR" in proc.stderr


def test_manifest_without_signals_and_bad_presets(runner, tmp_path):
    r = run_native(runner, tmp_path, "fidc", stop=0.1, extra=["--no-signals"])
    assert r.data is None and r.manifest["data"] is None and r.manifest["rows"] is None
    assert r.metrics["rms_obs_qd_err"] is None and r.columns[0] == "t"
    json.loads((tmp_path / "fidc" / "result.json").read_text())
    for args, text in ((["--controller", "nominal"], "unknown controller preset"),
                       (["--controller", "fidc", "--plant", "oftc"], "unknown arm preset")):
        proc = subprocess.run([str(runner), *args, "--stop", "0.01"], capture_output=True, text=True)
        assert proc.returncode == 1 and text in proc.stderr, proc.stderr
    listed = subprocess.run([str(runner), "--list"], capture_output=True, text=True, check=True).stdout
    assert '--controller "oftc"' in listed and '--plant "friction x2"' in listed and '--trajectory "sine"' in listed
