"""ecospy (PyPI, Ecos 0.7.2) on the closed loop OFTC (preset sampled_1ms) + arm + trajectory, built as an
Ecos simulation structure from the package's .ssd connections and parameter set, 2 s at 1 ms.

Ecos cannot run the FMI 3.0 FMUs: its FMI 3.0 slave (class fmi3_slave of Ecos's fmilibcpp) reads
and writes one value per value reference, so every access to an array
variable (q, tau, the references: all of the loop's signals) passes nValues = 1 for a 2-element
array. Our FMUs refuse each such call with fmi3Error and a logged reason, and Ecos, which does not
check the status, goes on with nothing exchanged. The test asserts exactly that, and runs the same
structure with the FMI 2.0 FMUs (the same binaries), which Ecos couples as our Jacobi loop does:
measured max |dq| 4.2e-12 rad over 2 s, not bit for bit because Ecos accumulates its communication
points (t += h: 0.027000000000000017 where the master has t0 + 27 h = 0.027).
"""

import numpy as np
import pytest
from ecospy import EcosLib, EcosSimulation, EcosSimulationStructure

from armfmu import scenarios
from armfmu.master import DEFAULT_FMU3_DIR, find_system, run_closed_loop
from armfmu.paths import MODELS

PRESET = "sampled_1ms"
STEP = 1e-3
STEPS = 2000
REFUSAL = "fmi3GetFloat64: nValues = 1, but the 1 value references hold 2 values"


def ecos_loop(fmu_dir, name, steps, arm_q):
    """Ecos's run of the preset's loop with the FMUs of ``fmu_dir`` (variable names ``name(x)``
    for the .ssd's element connector ``x``); the arm's angle read through Ecos as ``arm_q``
    names after initialization and after each step."""
    system = find_system(scenarios.preset(PRESET).model)
    with EcosSimulationStructure() as structure:
        for component, model in system.models.items():
            structure.add_model(component, str(fmu_dir / f"{model}.fmu"))
        links = []
        for se, sc, ee, ec in system.connections:
            # the true angle, as the master's default: the same bits with the arm's ideal sensor
            link = (f"{se}::{name(sc.replace('q_meas', 'q'))}", f"{ee}::{name(ec)}")
            if link not in links:
                links.append(link)
                structure.make_real_connection(*link)
        parameters = {f"controller::{k}": v for k, v in system.parameter_sets[PRESET].parameters.items()}
        structure.add_parameter_set(PRESET, parameters)
        with EcosSimulation(structure=structure, step_size=STEP) as sim:
            sim.init(parameter_set=PRESET)
            q = [[sim.get_real(f"arm::{n}") for n in arm_q]]
            for _ in range(steps):
                sim.step()
                q.append([sim.get_real(f"arm::{n}") for n in arm_q])
            sim.terminate()
    return np.array(q)


def test_ecos_couples_the_fmi2_fmus_as_our_jacobi_loop(fmu_dir):
    q = ecos_loop(fmu_dir, lambda x: x, STEPS, ["q[1]", "q[2]"])
    ours = run_closed_loop(PRESET, step=STEP, stop=STEPS * STEP, scheme="jacobi", fmu_dir=fmu_dir)
    dq = np.max(np.abs(q - ours.q))
    print(f"Ecos {EcosLib.version()} (FMI 2.0) vs our Jacobi loop, {STEPS} steps of {STEP} s: max |dq| {dq:.2e} rad")
    assert q.shape == ours.q.shape and dq < 1e-9
    assert np.ptp(q[:, 0]) > 0.5, "the arm hardly moved: the comparison would say little"


def test_ecos_reads_fmi3_arrays_as_scalars_and_our_fmus_refuse_with_a_reason(capfd):
    missing = [m for m in MODELS if not (DEFAULT_FMU3_DIR / f"{m}.fmu").is_file()]
    assert not missing, f"FMI 3.0 FMUs {missing} not in {DEFAULT_FMU3_DIR} -- build them with tools/package"
    EcosLib.set_log_level("debug")  # Ecos passes the FMUs' messages to its log at debug level
    try:
        q = ecos_loop(DEFAULT_FMU3_DIR, lambda x: x.split("[", 1)[0], 5, ["q"])
    finally:
        EcosLib.set_log_level("info")
    log = capfd.readouterr().out
    assert REFUSAL in log, log[-3000:]
    assert "illegal call sequence: not allowed in state Error" in log  # refused, not run on
    # nothing reached Ecos (every read of q was refused); a read that worked would show the arm
    # moving under its disturbance torque
    assert np.all(q == 0.0), q
