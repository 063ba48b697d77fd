"""The native master (``cosim``) with FMI 3.0 components: the packaged FMI 3.0 FMUs of target/fmu3 put
into the shipped SSPs with ``--fmu COMPONENT=FILE``.

One binary per model serves FMI 2.0 and FMI 3.0, and the master makes the same calls in the same order
(an FMI 3.0 array moves whole in one call), so an all-FMI 3.0 closed loop records exactly the bytes of the
FMI 2.0 one. The Scheduled Execution controller is activated at its clock's ticks on the communication
grid; its errors (a step that does not divide the interval, an FMU without the component's connectors)
are the master's exit status 1 with the reason.
"""

from __future__ import annotations

import json
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

from armfmu import results
from conftest import REPO_ROOT

FMU3_DIR = Path(os.environ.get("FMU3_DIR", REPO_ROOT / "target" / "fmu3"))
SSP_DIR = REPO_ROOT / "target" / "ssp"
FMU3_FILES = ["TwoLinkArm", "OftcController", "FidcController", "TrajectoryGenerator", "OftcControllerSE",
              "FidcControllerSE"]
STOP = 1.0
TICK = 1e-3  # the sampled controllers' clock interval (modelDescription: intervalDecimal of "sample")
SYSTEMS = {"oftc": "OftcArm.ssp", "fidc": "FidcArm.ssp"}
MODEL = {"oftc": "OftcController", "fidc": "FidcController"}


@pytest.fixture(scope="session")
def fmu3_dir() -> Path:
    missing = [FMU3_DIR / f"{m}.fmu" for m in FMU3_FILES if not (FMU3_DIR / f"{m}.fmu").is_file()]
    if missing:
        pytest.fail("FMI 3.0 FMU(s) not found: " + ", ".join(map(str, missing))
                    + " -- build them first with `tools/package` (run from the repo root)", pytrace=False)
    return FMU3_DIR


def fmi3_components(fmu3_dir, controller, se=False):
    """``--fmu`` options that run every component of the loop as FMI 3.0 (the controller as SE if asked)."""
    ctrl = MODEL[controller] + ("SE" if se else "")
    return ["--fmu", f"controller={fmu3_dir / ctrl}.fmu", "--fmu", f"arm={fmu3_dir}/TwoLinkArm.fmu",
            "--fmu", f"trajectory={fmu3_dir}/TrajectoryGenerator.fmu"]


def run(cosim, tmp_path, name, controller, preset, step, extra=()):
    args = [SSP_DIR / SYSTEMS[controller], "--parameter-set", preset, "--step", repr(step), "--stop", repr(STOP),
            *extra]
    r = results.run(cosim, args, tmp_path / name)
    assert r.manifest["status"] == "ok", r.manifest["failure"]
    return r


def interfaces(r):
    return {c["name"]: (c["fmi_version"], c["interface"]) for c in r.manifest["components"]}


@pytest.mark.parametrize("controller,preset,step", [
    ("oftc", "oftc", 5e-5),
    ("oftc", "sampled_1ms", 5e-5),
    ("oftc", "sampled_1ms", TICK),
    ("fidc", "fidc", 5e-5),
    ("fidc", "fidc", TICK),
])
def test_fmi3_co_simulation_records_the_fmi2_bytes(cosim, fmu3_dir, tmp_path, controller, preset, step):
    fmi2 = run(cosim, tmp_path, "fmi2", controller, preset, step)
    fmi3 = run(cosim, tmp_path, "fmi3", controller, preset, step, fmi3_components(fmu3_dir, controller))
    assert set(interfaces(fmi2).values()) == {("2.0", "CoSimulation")}
    assert set(interfaces(fmi3).values()) == {("3.0", "CoSimulation")}
    assert fmi3.columns == fmi2.columns and fmi3.manifest["order"] == fmi2.manifest["order"]
    assert fmi3.data.shape == fmi2.data.shape == (round(STOP / step) + 1, len(fmi2.columns))
    assert fmi3.data.tobytes() == fmi2.data.tobytes(), "signals.npy of FMI 3.0 and FMI 2.0 differ"


@pytest.mark.parametrize("controller,preset", [("oftc", "sampled_1ms"), ("fidc", "fidc")])
def test_scheduled_execution_records_the_co_simulation_bytes(cosim, fmu3_dir, tmp_path, controller, preset):
    """SE activated at every 1 ms point with the CS arm against the CS controller at h = 1 ms: the same
    bytes (the partition advances to the next tick t0 + (k+1) T, as the CS controller's step h_k on the
    master's grid does)."""
    cs = run(cosim, tmp_path, "cs", controller, preset, TICK)
    se = run(cosim, tmp_path, "se", controller, preset, TICK,
             ["--fmu", f"controller={fmu3_dir / MODEL[controller]}SE.fmu"])
    assert interfaces(se)["controller"] == ("3.0", "ScheduledExecution")
    assert interfaces(se)["arm"] == ("2.0", "CoSimulation")
    assert se.columns == cs.columns and se.data.shape == cs.data.shape
    assert se.data.tobytes() == cs.data.tobytes()
    assert np.ptp(cs["arm.q[1]"]) > 0.1, "the arm hardly moved"


def test_scheduled_execution_holds_between_ticks(cosim, fmu3_dir, tmp_path):
    """At h = T/4 the SE controller runs at every 4th point: the inputs it holds change only at ticks
    (row k: held over [t_k, t_k+1]), its torque only after them (row k: the outputs at t_k)."""
    se = run(cosim, tmp_path, "se", "oftc", "sampled_1ms", TICK / 4, fmi3_components(fmu3_dir, "oftc", se=True))
    tau = np.stack([se["controller.tau[1]"], se["controller.tau[2]"]], axis=1)
    held_q = np.stack([se["controller.q[1]"], se["controller.q[2]"]], axis=1)
    ticks = range(4, 4 * 50, 4)
    for k in range(1, 4 * 50):
        if k % 4:
            assert (held_q[k] == held_q[k - 1]).all(), f"held input changed at row {k}, not a tick"
        if (k - 1) % 4:
            assert (tau[k] == tau[k - 1]).all(), f"torque changed at row {k}, not after a tick"
    assert all((held_q[k] != held_q[k - 1]).any() for k in ticks), "the held inputs are sampled at every tick"
    assert all((tau[k + 1] != tau[k]).any() for k in ticks), "the torque changes after every tick"


def refused(cosim, tmp_path, args):
    out = tmp_path / "refused"
    proc = subprocess.run([str(cosim), *map(str, args), "--out", str(out), "--quiet"], capture_output=True,
                          text=True)
    return proc.returncode, proc.stderr, out / "result.json"


def test_a_step_that_does_not_divide_the_clock_interval_is_refused(cosim, fmu3_dir, tmp_path):
    code, err, manifest = refused(cosim, tmp_path, [
        SSP_DIR / "OftcArm.ssp", "--step", "4e-4", "--stop", "0.0012",
        "--fmu", f"controller={fmu3_dir}/OftcControllerSE.fmu"])
    assert code == 1, err
    assert "does not divide the interval 0.001 s of OftcController's clock" in err, err
    assert not manifest.exists()


def test_an_fmu_without_the_components_connectors_is_refused(cosim, fmu3_dir, tmp_path):
    code, err, _ = refused(cosim, tmp_path, [
        SSP_DIR / "OftcArm.ssp", "--stop", "0.01", "--fmu", f"controller={fmu3_dir}/FidcController.fmu"])
    assert code == 1, err
    assert 'component "controller": connector' in err and "is not a variable of FidcController (FMI 3.0" in err, err
    code, err, _ = refused(cosim, tmp_path, [
        SSP_DIR / "OftcArm.ssp", "--stop", "0.01", "--fmu", f"plant={fmu3_dir}/TwoLinkArm.fmu"])
    assert code == 1 and 'the system has no component "plant" (components: trajectory, controller, arm)' in err, err
    code, err, _ = refused(cosim, tmp_path, [SSP_DIR / "OftcArm.ssp", "--fmu", "controller"])
    assert code == 1 and "use COMPONENT=FILE.fmu" in err, err


def test_an_fmi3_failure_is_reported_with_the_fmus_log(cosim, fmu3_dir, tmp_path):
    """The paper's OFTC loop diverges at 1 ms (test_native_runner): with FMI 3.0 components the arm's
    fmi3DoStep fails at the same step, after the same rows, with its logged reason; exit status 2."""
    args = [SSP_DIR / "OftcArm.ssp", "--parameter-set", "oftc", "--step", "1e-3", "--stop", "1"]
    fmi2 = results.run(cosim, args, tmp_path / "fmi2")
    fmi3 = results.run(cosim, [*args, *fmi3_components(fmu3_dir, "oftc")], tmp_path / "fmi3")
    assert fmi2.status == fmi3.status == "failed"
    f2, f3 = fmi2.failure, fmi3.failure
    assert (f3["component"], f3["model"], f3["function"], f3["status"]) == ("arm", "TwoLinkArm", "fmi3DoStep", "Error")
    assert f3["time"] == f2["time"] and fmi3.manifest["steps_done"] == fmi2.manifest["steps_done"]
    assert fmi3.data.tobytes() == fmi2.data.tobytes()
    logged = [m["message"] for m in f3["messages"] if m["model"] == "TwoLinkArm" and m["status"] == "Error"]
    assert logged and all(m.startswith("fmi3DoStep") for m in logged), f3["messages"]
    code, err, _ = refused(cosim, tmp_path, [*args, *fmi3_components(fmu3_dir, "oftc")])
    assert code == 2 and "fmi3DoStep returned ERROR" in err, err


def test_help_documents_the_fmu_option(cosim):
    text = subprocess.run([str(cosim), "--help"], capture_output=True, text=True, check=True).stdout
    assert "--fmu COMPONENT=FILE.fmu" in text and "fmi3ActivateModelPartition" in text


def test_manifest_names_each_components_fmu(cosim, fmu3_dir, tmp_path):
    r = run(cosim, tmp_path, "mixed", "oftc", "oftc", 5e-5, ["--fmu", f"arm={fmu3_dir}/TwoLinkArm.fmu"])
    manifest = json.loads((tmp_path / "mixed" / "result.json").read_text())
    fmus = {c["name"]: c["fmu"] for c in manifest["components"]}
    assert fmus["arm"] == f"--fmu arm={fmu3_dir}/TwoLinkArm.fmu"
    assert fmus["controller"] == "resources/OftcController.fmu"
    assert interfaces(r) == {"trajectory": ("2.0", "CoSimulation"), "controller": ("2.0", "CoSimulation"),
                             "arm": ("3.0", "CoSimulation")}
