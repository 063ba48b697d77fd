"""The native runner (src/bin/cosim.rs) against the fmpy master (armfmu.master).

Both load the same packaged FMUs and make the same FMI calls in the same order, so the
recorded trajectories and the metrics must be equal to the last bit (no tolerance). 1 s at
the paper's 50 us step (20,000 steps) per case.
"""

from __future__ import annotations

import json
import subprocess

import numpy as np
import pytest

from armfmu import fmi, master
from armfmu import metrics as armfmu_metrics
from conftest import PAPER_STEP, REPO_ROOT

RUNNER = REPO_ROOT / "target" / "release" / "cosim"
STOP = 1.0


@pytest.fixture(scope="session")
def runner():
    """Builds (or confirms up to date) the release `cosim` binary."""
    subprocess.run(["cargo", "build", "--release", "--quiet", "--bin", "cosim"], cwd=REPO_ROOT, check=True)
    assert RUNNER.is_file()
    return RUNNER


def run_native(runner, fmu_dir, tmp_path, controller, step=PAPER_STEP, stop=STOP, sets=(), scheme=None):
    csv_path, metrics_path = tmp_path / f"{controller}.csv", tmp_path / f"{controller}.json"
    cmd = [str(runner), "--controller", controller, "--step", repr(step), "--stop", repr(stop),
           "--fmu-dir", str(fmu_dir), "--csv", str(csv_path), "--metrics", str(metrics_path), "--quiet"]
    for s in sets:
        cmd += ["--set", s]
    if scheme:
        cmd += ["--scheme", scheme]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    data = np.genfromtxt(csv_path, delimiter=",", names=True, deletechars="")
    metrics = json.loads(metrics_path.read_text())
    return proc, data, metrics


def assert_bitwise(a, b, what):
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    assert a.shape == b.shape, f"{what}: shapes {a.shape} vs {b.shape}"
    same = (a.view(np.uint64) == b.view(np.uint64))
    assert same.all(), f"{what}: {np.count_nonzero(~same)} values differ, first at index {np.argmax(~same)}"


def compare(result, data, metrics):
    n = len(result.t) - 1
    assert len(data) == n + 1
    assert_bitwise(data["t"], result.t, "t")
    for j in (1, 2):
        for name, arr in (("q", result.q), ("qd", result.qd), ("q_ref", result.q_ref),
                          ("qd_ref", result.qd_ref), ("qdd_ref", result.qdd_ref)):
            assert_bitwise(data[f"{name}[{j}]"], arr[:, j - 1], f"{name}[{j}]")
        # tau[k] is the torque held over [t_k, t_k+1]; the last row has none
        assert_bitwise(data[f"tau[{j}]"][:n], result.tau[:, j - 1], f"tau[{j}]")
        assert np.isnan(data[f"tau[{j}]"][n])
        if result.q_hat is not None:
            assert_bitwise(data[f"q_hat[{j}]"], result.q_hat[:, j - 1], f"q_hat[{j}]")
            assert_bitwise(data[f"qd_hat[{j}]"], result.qd_hat[:, j - 1], f"qd_hat[{j}]")
    expected = armfmu_metrics.metrics(result)
    for key, value in expected.items():
        if key == "wall_time_s":
            continue
        assert metrics[key] == value, f"metric {key}: native {metrics[key]!r} vs fmpy {value!r}"


@pytest.mark.parametrize("controller", ["oftc", "fidc"])
def test_paper_scenario_bitwise(runner, fmu_dir, tmp_path, controller):
    proc, data, metrics = run_native(runner, fmu_dir, tmp_path, controller)
    assert proc.returncode == 0, proc.stderr
    result = master.run_closed_loop(controller, step=PAPER_STEP, stop=STOP, fmu_dir=fmu_dir)
    compare(result, data, metrics)
    assert metrics["steps"] == len(result.t) - 1


def test_parameters_and_fixed_values_bitwise(runner, fmu_dir, tmp_path):
    """--set reaches the same variables in the same order as the Python master's dicts."""
    sets = ["plant.dist_amp[1]=0.3", "plant.q0[2]=-0.1", "controller.Kp=[120, 110]",
            "controller.epsilon=0.02"]
    proc, data, metrics = run_native(runner, fmu_dir, tmp_path, "oftc_friction", stop=0.5, sets=sets)
    assert proc.returncode == 0, proc.stderr
    result = master.run_closed_loop(
        "oftc_friction", step=PAPER_STEP, stop=0.5, fmu_dir=fmu_dir,
        plant_params={"dist_amp[1]": 0.3, "q0[2]": -0.1},
        controller_params={"Kp": [120, 110], "epsilon": 0.02})
    compare(result, data, metrics)


def test_jacobi_and_other_step_bitwise(runner, fmu_dir, tmp_path):
    proc, data, metrics = run_native(runner, fmu_dir, tmp_path, "oftc", step=2e-5, stop=0.3, scheme="jacobi")
    assert proc.returncode == 0, proc.stderr
    result = master.run_closed_loop("oftc", step=2e-5, stop=0.3, fmu_dir=fmu_dir, scheme="jacobi")
    compare(result, data, metrics)


def test_failure_is_reported_like_fmpy(runner, fmu_dir, tmp_path):
    """At 1 ms the paper's loop diverges: same function, same time, exit status 2."""
    proc, data, metrics = run_native(runner, fmu_dir, tmp_path, "oftc", step=1e-3, stop=1.0)
    assert proc.returncode == 2
    with pytest.raises(fmi.CosimError) as info:
        master.run_closed_loop("oftc", step=1e-3, stop=1.0, fmu_dir=fmu_dir)
    err = info.value
    assert metrics["status"] == "failed"
    assert metrics["function"] == err.function
    assert metrics["failed_at_s"] == err.time
    assert err.model in metrics["error"]
    # the rows up to the failure, as in the partial result
    assert_bitwise(data["q[1]"], err.result.q[:, 0], "q[1] up to the failure")
