"""TwoLinkArm.fmu as Model Exchange (fmpy's CVode and explicit Euler) against the same FMU as
Co-Simulation: free swing (tau = 0, friction and disturbance on) and a constant torque that
makes joint 1 stick and break away repeatedly. Events are counted as fmi2EnterEventMode calls."""

import numpy as np
import pytest
from fmpy import simulate_fmu
from fmpy.validation import validate_fmu

from armfmu.paths import DEFAULT_FMU_DIR as FMU_DIR

FMU = str(FMU_DIR / "TwoLinkArm.fmu")
STOP = 10.0
CASES = {
    "free swing": {"q0[1]": 0.2, "qd0[1]": 3.0, "qd0[2]": -2.0},
    "stick-slip": {"tau[1]": 0.55, "dist_amp[1]": 0.3, "dist_freq": 3.0},
}
OUT = ["q[1]", "q[2]", "qd[1]", "qd[2]"]


def me_run(start, solver, **kw):
    calls = []
    logger = lambda msg: calls.append(msg)  # noqa: E731
    r = simulate_fmu(FMU, fmi_type="ModelExchange", solver=solver, start_values=start, stop_time=STOP,
                     output=OUT, fmi_call_logger=logger, **kw)
    events = sum(1 for c in calls if c.startswith("fmi2EnterEventMode"))
    return r, events


# The Co-Simulation reference's communication step. fmpy's Co-Simulation driver steps at the output
# interval (its step_size is for Model Exchange's fixed-step solvers only); inside each 10 ms step
# the arm integrates at its own internal_step, so this run and one stepped at the paper's 50 us
# differ by rounding only (test_co_simulation_reference_does_not_depend_on_its_step).
CS_STEP = 1e-2


@pytest.fixture(scope="module")
def cs_runs():
    return {name: simulate_fmu(FMU, fmi_type="CoSimulation", start_values=s, stop_time=STOP,
                               output_interval=CS_STEP, output=OUT) for name, s in CASES.items()}


@pytest.mark.parametrize("name", list(CASES))
def test_co_simulation_reference_does_not_depend_on_its_step(cs_runs, name):
    """The first second stepped at 50 us lands on the 10 ms reference's points to rounding."""
    fine = simulate_fmu(FMU, fmi_type="CoSimulation", start_values=CASES[name], stop_time=1.0,
                        output_interval=5e-5, output=OUT)
    coarse = cs_runs[name][cs_runs[name]["time"] <= 1.0 + 1e-9]
    at = np.searchsorted(fine["time"], coarse["time"] - 1e-9)
    assert np.max(np.abs(fine["time"][at] - coarse["time"])) < 1e-12
    dq = max(np.max(np.abs(fine[k][at] - coarse[k])) for k in OUT)
    assert dq < 1e-9, f"{name}: max |d(q, qd)| {dq:.2e} between 50 us and 10 ms communication steps"


def test_validate_fmu_is_clean():
    assert validate_fmu(FMU) == []


@pytest.mark.parametrize("name", list(CASES))
def test_cvode_agrees_with_co_simulation(cs_runs, name):
    me, events = me_run(CASES[name], "CVode", relative_tolerance=1e-11, output_interval=CS_STEP)
    cs = cs_runs[name]
    dq = max(np.max(np.abs(np.interp(cs["time"], me["time"], me[k]) - cs[k])) for k in ("q[1]", "q[2]"))
    print(f"{name}: max |dq| ME(CVode) vs CS = {dq:.2e} rad, {events} events")
    assert dq < 1e-6
    # one event per velocity reversal / stick / break-away: a few per disturbance period at most
    assert 1 <= events < 200


@pytest.mark.parametrize("name", list(CASES))
def test_euler_is_close_and_does_not_chatter(cs_runs, name):
    counts, errors = [], []
    for h in (1e-3, 5e-4, 2.5e-4):  # fmpy's Euler steps once per output interval
        me, events = me_run(CASES[name], "Euler", step_size=h, output_interval=h)
        cs = cs_runs[name]
        errors.append(max(np.max(np.abs(me[k] - np.interp(me["time"], cs["time"], cs[k]))) for k in ("q[1]", "q[2]")))
        counts.append(events)
    print(f"{name}: Euler max |dq| {errors}, events {counts}")
    assert max(errors[1:]) < 0.05 and errors[0] > max(errors[1:]), errors  # close, and closer than at 1 ms
    # fmpy's Euler keeps the indicator from before an event's reset, so it reports every real
    # event twice (the second changes nothing); the count is the same at every step size.
    assert max(counts) <= min(counts) + 4, counts  # no chattering: the count does not grow as h shrinks
