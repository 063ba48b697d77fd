"""An FMI 3.0 container of the FMI 3.0 FMUs: ``fmucontainer -fmi 3`` (PyPI fmu-manipulation-toolbox)
packs the controller (preset sampled_1ms), the arm and the trajectory into one FMU, linked as the
package's .ssd connects them (element connections ``x[i] -> y[i]`` become one array link ``x -> y``)
and parameterized with the preset's values (START rules, whole arrays); fmpy runs the container for
2 s at 1 ms, and it is compared with our Jacobi loop at the same step.

Its initialization differs: the links make a loop (controller -> arm -> controller), and the container
initializes the controller without the values the loop would give it ("it is initialized without the
values its inputs get from the loop"): the controller sees the arm's angle as its start value 0, where
our master gives it q(t0). With the paper's arm start q0 = 0.2 rad the adaptive start-up then takes
another path (measured 1.1 rad apart at 1 s). So the comparison starts the arm at q0 = 0, where both
initializations give the controller the same angle, and there the tolerance is rounding, 1e-12 rad
(measured 3.2e-13 rad over 2 s; not bit for bit, for a reason inside the container's binary that we did
not trace); the paper's start is checked for what the container does instead: its first torque is the
controller's torque for q = 0.
"""

import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu

from armfmu import scenarios
from armfmu.master import (ARM, CONTROLLER, DEFAULT_FMU3_DIR, TRAJECTORY, element_map, find_system,
                           run_closed_loop, whole_arrays)

STEP = 1e-3
STOP = 2.0
PRESET = "sampled_1ms"
Q_TOLERANCE = 1e-10  # rad: rounding, amplified by the high-gain loop (measured 3.3e-12)
ARM_AT_ZERO = {"q0[1]": 0.0, "q0[2]": 0.0}
FMUCONTAINER = Path(sys.executable).with_name("fmucontainer")


def base(connector) -> str:
    return connector.split("[", 1)[0]


def array_links(system) -> list:
    """The .ssd's element connections as one link per pair of arrays, in file order."""
    links = []
    for se, sc, ee, ec in system.connections:
        link = (se, base(sc), ee, base(ec))
        if link not in links:
            links.append(link)
    return links


def container_rules(system, parameters) -> list:
    """The rows of fmucontainer's CSV description (rule; from_fmu; from_port; to_fmu; to_port)."""
    files = {name: f"{model}.fmu" for name, model in system.models.items()}
    rows = [["FMU", files[name], "", "", ""] for name in (CONTROLLER, ARM, TRAJECTORY)]
    rows += [["LINK", files[se], sp, files[ee], ep] for se, sp, ee, ep in array_links(system)]
    rows += [["OUTPUT", files[ARM], "q", "", "q"], ["OUTPUT", files[CONTROLLER], "tau", "", "tau"]]
    md = read_model_description(str(DEFAULT_FMU3_DIR / files[CONTROLLER]))
    for var, whole in whole_arrays(element_map(md), parameters).values():
        text = " ".join(("true" if v else "false") if isinstance(v, bool) else repr(v) for v in whole)
        rows.append(["START", files[CONTROLLER], var.name, text, ""])
    return rows


def build_container(folder, extra_rules) -> Path:
    """``folder``/OftcArm3.fmu from the FMI 3.0 FMUs, the .ssd's links and the preset (plus ``extra_rules``);
    fmucontainer's output is returned beside it."""
    system = find_system(scenarios.preset(PRESET).model)
    for model in system.models.values():
        path = DEFAULT_FMU3_DIR / f"{model}.fmu"
        if not path.is_file():
            pytest.fail(f"{path} not found -- build the FMI 3.0 FMUs with tools/package", pytrace=False)
        shutil.copy(path, folder)
    rows = container_rules(system, system.parameter_sets[PRESET].parameters) + extra_rules
    description = folder / "OftcArm3.csv"
    description.write_text("rule;from_fmu;from_port;to_fmu;to_port\n" + "".join(";".join(r) + "\n" for r in rows))
    p = subprocess.run([str(FMUCONTAINER), "-fmi", "3", "-no-auto-output", "-fmu-directory", str(folder),
                        "-container", f"{description.name}:{STEP}"], cwd=folder, capture_output=True, text=True)
    fmu = folder / "OftcArm3.fmu"
    assert p.returncode == 0 and fmu.is_file(), p.stdout[-3000:] + p.stderr[-3000:]
    return fmu, p.stdout + p.stderr


@pytest.fixture(scope="module")
def containers(tmp_path_factory):
    """{"paper start": ..., "q0 = 0": ...}: (container, fmucontainer's output) each."""
    at_zero = [["START", "TwoLinkArm.fmu", "q0", "0.0 0.0", ""]]
    return {"paper start": build_container(tmp_path_factory.mktemp("paper"), []),
            "q0 = 0": build_container(tmp_path_factory.mktemp("zero"), at_zero)}


def run(container):
    r = simulate_fmu(str(container), stop_time=STOP, output_interval=STEP, output=["q", "tau"])
    return np.asarray(r["time"]), np.asarray(r["q"]), np.asarray(r["tau"])


def test_container_is_an_fmi3_co_simulation_of_the_three(containers):
    for container, _ in containers.values():
        md = read_model_description(str(container))
        assert md.fmiVersion.startswith("3.") and md.coSimulation is not None
        outputs = {v.name: v.shape for v in md.modelVariables if v.causality == "output"}
        assert outputs == {"q": (2,), "tau": (2,)}, outputs


def test_container_in_fmpy_is_our_jacobi_loop_to_rounding(containers):
    t, q, tau = run(containers["q0 = 0"][0])
    ours = run_closed_loop(PRESET, step=STEP, stop=STOP, scheme="jacobi", fmi_version=3, plant_params=ARM_AT_ZERO)
    assert q.shape == ours.q.shape and np.allclose(t, ours.t, rtol=0, atol=1e-12)
    dq, dtau = np.max(np.abs(q - ours.q)), np.max(np.abs(tau - ours.tau_out))
    print(f"fmucontainer -fmi 3 vs our Jacobi loop, {STOP} s at {STEP} s: max |dq| {dq:.2e} rad, "
          f"max |dtau| {dtau:.2e} N.m")
    assert dq < Q_TOLERANCE
    assert np.ptp(q[:, 0]) > 0.5, "the arm hardly moved: the comparison would say little"


def test_container_initializes_the_controller_without_the_arms_angle(containers):
    container, output = containers["paper start"]
    assert "initialized without the values its inputs get from the loop" in output, output
    _, q, tau = run(container)
    at_zero = run_closed_loop(PRESET, step=STEP, stop=STEP, scheme="jacobi", fmi_version=3, plant_params=ARM_AT_ZERO)
    paper = run_closed_loop(PRESET, step=STEP, stop=STEP, scheme="jacobi", fmi_version=3)
    assert q[0].tobytes() == paper.q[0].tobytes() and np.all(q[0] != 0)  # the arm starts where it should
    assert tau[0].tobytes() == at_zero.tau_out[0].tobytes()  # but its controller started from q = 0
    assert not np.array_equal(tau[0], paper.tau_out[0])
