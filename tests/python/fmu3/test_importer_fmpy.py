"""The FMI 3.0 packages under fmpy's own tools: ``validate_fmu`` finds no problem in any of the six,
``simulate_fmu`` runs each Co-Simulation FMU (its outputs are the FMI 2.0 FMU's, bit for bit, under
the same driver) and TwoLinkArm as Model Exchange with CVode, which agrees with the Co-Simulation
arm within 1e-6 rad.

The Model Exchange scenarios: the FMI 2.0 suite's (tests/python/fmu/test_model_exchange.py), 2 s
instead of 10, the arm alone in a free swing (tau = 0, friction and disturbance on, velocity
reversals) and under a constant torque that makes joint 1 stick and break away (the events of the
Coulomb friction), against the Co-Simulation arm stepped at 10 ms (inside a step the arm integrates
at its own internal step, so the reference does not depend on the communication step to rounding);
and the arm under the torque the closed loop applied (sampled_1ms, 1 ms, 0.25 s: a 1 ms staircase
fed as fmpy's input table), against the loop's own angles.
"""

import numpy as np
import pytest
from fmpy import read_model_description, simulate_fmu
from fmpy.validation import validate_fmu

from armfmu.master import DEFAULT_FMU3_DIR, element_map, run_closed_loop, whole_arrays
from armfmu.paths import DEFAULT_FMU_DIR, MODELS

SE_VARIANTS = ["OftcControllerSE", "FidcControllerSE"]
STOP = 2.0
CS_STEP = 1e-2
LOOP_STOP = 0.25  # s: fmpy handles each of the 250 torque steps as an event (about 10 ms each)
CASES = {
    "free swing": {"q0[1]": 0.2, "qd0[1]": 3.0, "qd0[2]": -2.0},
    "stick-slip": {"tau[1]": 0.55, "dist_amp[1]": 0.3, "dist_freq": 3.0},
}


def fmu3(stem) -> str:
    path = DEFAULT_FMU3_DIR / f"{stem}.fmu"
    if not path.is_file():
        pytest.fail(f"{path} not found -- build the FMI 3.0 FMUs with tools/package", pytrace=False)
    return str(path)


def start_values(path, element_values: dict) -> dict:
    """FMI 2.0 element names -> the FMI 3.0 start values fmpy takes (arrays whole)."""
    elements = element_map(read_model_description(path))
    return {var.name: (whole if var.shape else whole[0])
            for var, whole in whole_arrays(elements, element_values).values()}


def columns(result, name, n) -> list:
    """The recorded FMI 3.0 array ``name`` as its n element columns."""
    values = np.asarray(result[name])
    return [values[:, i] for i in range(n)] if values.ndim == 2 else [values]


@pytest.mark.parametrize("stem", MODELS + SE_VARIANTS)
def test_validate_fmu_finds_no_problem(stem):
    assert validate_fmu(fmu3(stem)) == []


# a controller whose inputs all stay 0 computes nothing: it sees a constant angle error
INPUTS = {"OftcController": {"q[1]": 0.3, "q[2]": -0.2}, "FidcController": {"q[1]": 0.3, "q[2]": -0.2}}


@pytest.mark.parametrize("model", MODELS)
def test_simulate_fmu_co_simulation_gives_the_fmi2_outputs(model):
    """fmpy's Co-Simulation driver, 1 s at 1 ms, on the FMI 3.0 and on the FMI 2.0 FMU: every
    output element is the same float64, and the run is not trivial (some output is not 0)."""
    path = fmu3(model)
    md = read_model_description(path)
    outputs = [v for v in md.modelVariables if v.causality == "output"]
    assert outputs, f"{model} has no outputs"
    inputs = INPUTS.get(model, {})
    r3 = simulate_fmu(path, fmi_type="CoSimulation", stop_time=1.0, output_interval=1e-3,
                      start_values=start_values(path, inputs), output=[v.name for v in outputs])
    r2 = simulate_fmu(str(DEFAULT_FMU_DIR / f"{model}.fmu"), fmi_type="CoSimulation", stop_time=1.0,
                      output_interval=1e-3, start_values=inputs)
    assert len(r3) == len(r2) == 1001 and np.array_equal(r3["time"], r2["time"])
    nonzero = False
    for var in outputs:
        n = var.shape[0] if var.shape else 1
        names = [f"{var.name}[{i + 1}]" for i in range(n)] if var.shape else [var.name]
        for name, got in zip(names, columns(r3, var.name, n)):
            assert np.all(np.isfinite(got)), name
            assert got.tobytes() == np.ascontiguousarray(r2[name]).tobytes(), f"{model}.{name}"
            nonzero = nonzero or bool(np.any(got != 0))
    assert nonzero, f"every output of {model} stayed 0 for 1 s"


def run_arm(fmi_type, case, **kw):
    path = fmu3("TwoLinkArm")
    calls = []
    r = simulate_fmu(path, fmi_type=fmi_type, start_values=start_values(path, CASES[case]), stop_time=STOP,
                     output=["q", "qd"], fmi_call_logger=calls.append, **kw)
    events = sum(1 for c in calls if c.startswith("fmi3EnterEventMode"))
    return r, events


@pytest.mark.parametrize("case", list(CASES))
def test_model_exchange_cvode_agrees_with_co_simulation(case):
    cs, _ = run_arm("CoSimulation", case, output_interval=CS_STEP)
    me, events = run_arm("ModelExchange", case, solver="CVode", relative_tolerance=1e-11,
                         output_interval=CS_STEP)
    dq = max(np.max(np.abs(np.interp(cs["time"], me["time"], m) - c))
             for m, c in zip(columns(me, "q", 2), columns(cs, "q", 2)))
    swing = max(np.ptp(c) for c in columns(cs, "q", 2))
    print(f"{case}: max |dq| ME (CVode) vs CS = {dq:.2e} rad over {STOP} s, {events} events, swing {swing:.2f} rad")
    assert dq < 1e-6
    assert swing > 0.1, "the arm hardly moved: the comparison would say little"
    if case == "stick-slip":
        assert 1 <= events < 200, events  # stick and break-away events, no chattering


def staircase(t, tau):
    """fmpy's input table of a torque held over each [t_k, t_k+1]: every inner point twice (a
    discontinuity: the value after it from t_k on)."""
    table = np.zeros(2 * len(tau), dtype=[("time", np.float64), ("tau", np.float64, (2,))])
    table["time"] = np.repeat(t, 2)[1:-1]
    table["tau"] = np.repeat(tau, 2, axis=0)
    return table


def test_the_arm_under_the_loops_torque_agrees_with_the_loop():
    """Co-Simulation under fmpy reproduces the loop's angles bit for bit; Model Exchange with
    CVode (an event at every torque step) within 1e-6 rad."""
    loop = run_closed_loop("sampled_1ms", step=1e-3, stop=LOOP_STOP, fmi_version=3)
    path, table = fmu3("TwoLinkArm"), staircase(loop.t, loop.tau)
    cs = simulate_fmu(path, fmi_type="CoSimulation", stop_time=LOOP_STOP, output_interval=1e-3,
                      input=table, output=["q"])
    assert np.asarray(cs["q"]).tobytes() == loop.q.tobytes()
    me = simulate_fmu(path, fmi_type="ModelExchange", solver="CVode", relative_tolerance=1e-11, stop_time=LOOP_STOP,
                      output_interval=1e-3, input=table, output=["q"])
    t = np.asarray(me["time"])
    after = np.searchsorted(t, loop.t, side="right") - 1  # at a torque step, the point after it
    assert np.array_equal(t[after], loop.t)
    dq = np.max(np.abs(np.asarray(me["q"])[after] - loop.q))
    print(f"closed-loop torque: max |dq| ME (CVode) vs the loop = {dq:.2e} rad over {LOOP_STOP} s")
    assert dq < 1e-6 and np.ptp(loop.q[:, 0]) > 0.1
