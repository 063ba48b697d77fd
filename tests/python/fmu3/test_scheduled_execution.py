"""Scheduled Execution through fmpy's ``FMU3ScheduledExecution``, driven by this test's own tick loop:
OftcControllerSE (preset sampled_1ms) and FidcControllerSE (its paper preset) coupled to the FMI 3.0
Co-Simulation arm and trajectory at 1 ms ticks give, at every tick, the same tau (bitwise) as the
Co-Simulation controller stepped at 1 ms in the same loop (``fmi3DoStep(t_k, h_k)`` in place of the
activation, h_k = t_k+1 - t_k on the grid t_k = t0 + k*T, as every master steps it; Gauss-Seidel: the torque
computed at t_k drives the arm over [t_k, t_k+1]).

The tick loop, as a real-time scheduler would run it:
    at t_k = t0 + k*T:  controller inputs <- arm q(t_k), trajectory reference(t_k)
                        fmi3ActivateModelPartition(sample, t_k)  [CS: fmi3DoStep(t_k, h_k)]
                        tau <- controller
                        arm.tau <- tau; arm.doStep(t_k, h_k); trajectory.doStep(t_k, h_k)
Every value reference comes from the modelDescription.xml files, every connection from the .ssd.
"""

import re
import zipfile
from xml.etree import ElementTree

import numpy as np
import pytest
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3ScheduledExecution, FMU3Slave

from armfmu import scenarios
from armfmu.master import (ARM, CONTROLLER, DEFAULT_FMU3_DIR, TRAJECTORY, element_map, find_system,
                           make_plan, run_closed_loop, set_by_element, time_grid)

PERIOD = 1e-3
STOP = 2.0
CASES = {"OftcControllerSE": "sampled_1ms", "FidcControllerSE": "fidc"}


def fmu3(stem):
    path = DEFAULT_FMU3_DIR / f"{stem}.fmu"
    if not path.is_file():
        pytest.fail(f"{path} not found -- build the FMI 3.0 FMUs with tools/package", pytrace=False)
    return str(path)


class Component:
    """One fmpy FMI 3.0 instance with its element-name map and its log."""

    def __init__(self, stem, kind):
        self.path = fmu3(stem)
        self.md = read_model_description(self.path)
        self.elements = element_map(self.md)
        self.log = []
        interface = self.md.scheduledExecution if kind is FMU3ScheduledExecution else self.md.coSimulation
        assert interface is not None, f"{stem} has no {kind.__name__} interface"
        self.fmu = kind(guid=self.md.guid, unzipDirectory=extract(self.path),
                        modelIdentifier=interface.modelIdentifier, instanceName=stem)
        self.fmu.instantiate(logMessage=lambda env, status, cat, msg: self.log.append(msg.decode()))

    def vrs(self, names):
        """The value references of whole arrays named element by element, in order."""
        out = []
        for name in names:
            var, index = self.elements[name]
            if index == 0:
                out.append(var.valueReference)
        return out

    def clock(self) -> dict:
        """The one Clock's attributes, from the XML itself (fmpy 0.3.32 does not read a Clock's
        intervalDecimal)."""
        with zipfile.ZipFile(self.path) as zf:
            root = ElementTree.fromstring(zf.read("modelDescription.xml"))
        clocks = root.findall("ModelVariables/Clock")
        assert len(clocks) == 1, clocks
        return clocks[0].attrib


def tick_loop(stem, preset, stop, off_grid_at=None):
    """The controller ``stem``'s tau after each tick and the arm's q, shapes (n, 2) and (n+1, 2),
    with the tick's controller call ``fmi3ActivateModelPartition(sample, t_k)`` (an SE variant) or
    ``fmi3DoStep(t_k, h_k)`` (the Co-Simulation FMU, on the grid t_k = t0 + k*T);
    ``off_grid_at=k`` also activates the partition half a period after tick k, which must fail,
    and goes on from the FMU state taken before that call."""
    system = find_system(scenarios.preset(preset).model)
    plan = make_plan(system, measured=False)
    scheduled = stem.endswith("SE")
    ctrl = Component(stem, FMU3ScheduledExecution if scheduled else FMU3Slave)
    arm, traj = Component("TwoLinkArm", FMU3Slave), Component("TrajectoryGenerator", FMU3Slave)
    if scheduled:
        sample = ctrl.clock()
        assert (sample["causality"], sample["intervalVariability"]) == ("input", "constant"), sample
        assert float(sample["intervalDecimal"]) == PERIOD, sample
        clock_vr = int(sample["valueReference"])
    set_by_element(ctrl.fmu, ctrl.elements, system.parameter_sets[preset].parameters)
    t = time_grid(PERIOD, stop, 0.0, None)
    for c in (ctrl, arm, traj):
        c.fmu.enterInitializationMode(startTime=t[0], stopTime=t[-1])
    ctrl_in, arm_out, traj_out = ctrl.vrs(plan.ctrl_in), arm.vrs(plan.arm_out), traj.vrs(plan.traj_out)
    tau_out, tau_in = ctrl.vrs(plan.ctrl_out[:len(plan.arm_in)]), arm.vrs(plan.arm_in)
    q = arm.vrs(["q[1]", "q[2]"])

    def sample_inputs():
        inputs = (arm.fmu.getFloat64(arm_out, len(plan.arm_out))[plan.in_col:]
                  + traj.fmu.getFloat64(traj_out, len(plan.traj_out)))
        ctrl.fmu.setFloat64(ctrl_in, inputs)

    sample_inputs()  # the t0 values in Initialization Mode, as the master does
    arm.fmu.setFloat64(tau_in, ctrl.fmu.getFloat64(tau_out, len(plan.arm_in)))
    for c in (ctrl, arm, traj):
        c.fmu.exitInitializationMode()  # an SE controller is now in Clock Activation Mode
    taus, qs = [], [arm.fmu.getFloat64(q, 2)]
    for k, (now, h) in enumerate(zip(t[:-1].tolist(), np.diff(t).tolist())):
        sample_inputs()
        if scheduled:
            ctrl.fmu.activateModelPartition(clock_vr, now)
        else:
            ctrl.fmu.doStep(now, h)
        if k == off_grid_at:  # refused; after fmi3Error an importer restores a state it took
            state = ctrl.fmu.getFMUState()
            with pytest.raises(FMICallException):
                ctrl.fmu.activateModelPartition(clock_vr, now + PERIOD / 2)
            ctrl.fmu.setFMUState(state)
            ctrl.fmu.freeFMUState(state)
        tau = ctrl.fmu.getFloat64(tau_out, len(plan.arm_in))
        arm.fmu.setFloat64(tau_in, tau)
        arm.fmu.doStep(now, h)
        traj.fmu.doStep(now, h)
        taus.append(tau)
        qs.append(arm.fmu.getFloat64(q, 2))
    for c in (ctrl, arm, traj):
        c.fmu.terminate()
        c.fmu.freeInstance()
    return np.array(taus), np.array(qs), ctrl.log


@pytest.fixture(scope="module", params=list(CASES))
def case(request):
    """(SE variant, preset, its run, the Co-Simulation controller's run)."""
    stem = request.param
    preset = CASES[stem]
    return stem, preset, tick_loop(stem, preset, STOP), tick_loop(stem[:-len("SE")], preset, STOP)


def test_tau_at_every_tick_is_the_co_simulation_controllers(case):
    stem, _, (tau, q, _), (cs_tau, cs_q, _) = case
    assert tau.shape == cs_tau.shape == (round(STOP / PERIOD), 2)
    same = np.all(tau.view(np.uint64) == cs_tau.view(np.uint64), axis=1)
    assert same.all(), f"{stem}: first tick that differs: {int(np.argmin(same))} of {len(same)}"
    assert q.tobytes() == cs_q.tobytes()
    assert np.max(np.abs(tau)) > 0.1 and len({tuple(x) for x in tau.tolist()}) > 100, "tau hardly moves"
    assert np.ptp(q[:, 0]) > 0.5, "the arm hardly moved"


def test_the_tick_loop_is_the_masters_loop(case):
    """The fmpy master's Co-Simulation loop at 1 ms steps on the same grid: the SE tick loop's arm
    trajectory is its trajectory, bit for bit."""
    stem, preset, (tau, q, _), _ = case
    r = run_closed_loop(preset, step=PERIOD, stop=STOP, fmi_version=3)
    assert r.q.tobytes() == q.tobytes(), f"{stem}: max |dq| {np.max(np.abs(r.q - q)):.2e} rad"


def test_an_off_grid_activation_is_an_error_with_a_reason(case):
    """Half a period late: fmi3Error, logged with the tick it expected; the run goes on from the
    FMU state taken before it with the same bits as without the wrong call."""
    stem, preset, (tau, q, _), _ = case
    tau2, q2, log = tick_loop(stem, preset, 0.2, off_grid_at=50)
    n = len(tau2)
    assert tau2.tobytes() == tau[:n].tobytes() and q2.tobytes() == q[:n + 1].tobytes()
    reasons = [m for m in log if m.startswith("fmi3ActivateModelPartition")]
    assert len(reasons) == 1 and re.search(r"not the next activation 5\.1\d*e-2", reasons[0]), log
