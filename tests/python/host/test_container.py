"""The closed loops as one FMU (tools/container, armfmu.container: fmu-manipulation-toolbox) in fmpy.

Run from the repo root:  .venv/bin/python -m pytest tests/python/host/test_container.py -q

Each container is built from target/ssp/<name>.ssp into a temporary folder, as tools/container
builds target/container/. It is an FMI 2.0 Co-Simulation FMU embedding the three FMUs; its
outputs are the arm's angles, the references and tau (``armfmu.container.OUTPUTS``).

fmpy's ``simulate_fmu`` runs it 2 s at the FMUs' step and it tracks as our Jacobi loop
(``run_closed_loop(..., scheme="jacobi")``, which the container's scheduler resembles: every
embedded FMU steps on the values of the previous step): RMS tracking error per joint over
1-2 s within ``RMS_REL_TOL``. Not to the bit: the toolbox initializes the loop without the values
its inputs get from the loop (it warns so), so the controller's first torque differs and the
paper OFTC's slow start-up carries the difference for a while; FIDC converges in a few steps. The
embedded FMUs get accumulated time (``t += h``), not ``k * h``: the references agree to 1e-9 rad.
"""

from __future__ import annotations

import zipfile

import numpy as np
import pytest
from lxml import etree

from armfmu import container, master
from conftest import REPO_ROOT

SYSTEMS = {"oftc": "OftcArm", "fidc": "FidcArm"}
STEP = 5e-5
STOP = 2.0
WINDOW = (1.0, 2.0)  # s, the RMS window: after the start-up
RMS_REL_TOL = 0.05  # relative difference of the RMS tracking error per joint, container vs Jacobi loop


@pytest.fixture(scope="module")
def containers(tmp_path_factory):
    out = tmp_path_factory.mktemp("container")
    ssp_dir = REPO_ROOT / "target" / "ssp"
    missing = [n for n in SYSTEMS.values() if not (ssp_dir / f"{n}.ssp").is_file()]
    assert not missing, f"{missing} missing in {ssp_dir}: run tools/package"
    return {ctl: container.build(ssp_dir / f"{name}.ssp", out) for ctl, name in SYSTEMS.items()}


@pytest.mark.parametrize("ctl", SYSTEMS)
def test_the_container_exposes_the_loop_signals(containers, ctl):
    with zipfile.ZipFile(containers[ctl]) as z:
        md = etree.fromstring(z.read("modelDescription.xml"))
        names = z.namelist()
    outputs = [v.get("name") for v in md.iter("ScalarVariable") if v.get("causality") == "output"]
    assert outputs == [container.output_name(c, v) for c, v in container.OUTPUTS]
    assert md.get("fmiVersion") == "2.0" and md.find("CoSimulation") is not None
    assert float(md.find("DefaultExperiment").get("stepSize")) == STEP
    # the three FMUs inside, with their Linux binaries
    embedded = {n.split("/")[1] for n in names if n.startswith("resources/") and n.endswith(".so")
                and "/binaries/linux64/" in n}
    assert len(embedded) == 3
    assert f"binaries/linux64/{SYSTEMS[ctl]}.so" in names


def rms(e, t):
    w = (t >= WINDOW[0]) & (t <= WINDOW[1])
    return np.sqrt(np.mean(e[w] ** 2, axis=0))


@pytest.mark.parametrize("ctl", SYSTEMS)
def test_the_container_in_fmpy_tracks_as_our_jacobi_loop(containers, ctl):
    from fmpy import simulate_fmu

    names = [container.output_name(c, v) for c, v in container.OUTPUTS]
    res = simulate_fmu(str(containers[ctl]), stop_time=STOP, step_size=STEP, output_interval=STEP, output=names)
    loop = master.run_closed_loop(ctl, scheme="jacobi", step=STEP, stop=STOP)
    assert len(res) == len(loop.t) and np.allclose(res["time"], loop.t, rtol=0, atol=1e-9 * STEP)
    q = np.stack([res["arm.q[1]"], res["arm.q[2]"]], axis=1)
    q_ref = np.stack([res["trajectory.q_ref[1]"], res["trajectory.q_ref[2]"]], axis=1)
    # the same reference up to the round-off of the container's accumulated time (t += h)
    assert np.abs(q_ref - loop.q_ref).max() < 1e-9
    ours, theirs = rms(loop.e, loop.t), rms(q - q_ref, res["time"])
    rel = np.abs(theirs - ours) / ours
    tau0 = np.array([res["controller.tau[1]"][0], res["controller.tau[2]"][0]])
    print(f"container {SYSTEMS[ctl]} in fmpy: RMS e over {WINDOW[0]:g}-{WINDOW[1]:g} s {theirs} vs Jacobi loop "
          f"{ours}, relative difference {rel}; max |dq| {np.abs(q - loop.q).max():.2e} rad; "
          f"tau(0) {tau0} vs {loop.tau_out[0]}")
    assert np.all(rel <= RMS_REL_TOL), rel
