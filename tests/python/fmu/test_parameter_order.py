"""Parameters set one value at a time, in the importer's order (fmpy's ``start_values``,
libcosim's SSP parameter sets and GUI tools all do this): every plant scenario of the
robustness table can be applied in every order, and the cross-parameter check (M(q) positive
definite: p1 p2 > p3^2 + p4^2) runs when the set is complete -- at fmi2ExitInitializationMode --
refusing an inconsistent set there with the reason, while the instance keeps its last good state.
"""

import itertools
import math

import fmpy
import numpy as np
import pytest
from fmpy import read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import FMU2Slave

from armfmu import fmi, scenarios
from armfmu.fmi import ERROR as FMI2_ERROR

MODEL = "TwoLinkArm"


def scenario_sets():
    return {name: s.parameters for name, s in scenarios.plant_scenarios().items() if s.parameters}


@pytest.fixture(scope="module")
def arm(fmu_dir):
    path = fmu_dir / f"{MODEL}.fmu"
    md = read_model_description(path)
    return path, md, fmpy.extract(path), {v.name: v.valueReference for v in md.modelVariables}


@pytest.fixture(scope="module")
def instance(arm):
    path, md, unzipped, vr = arm
    fmu = FMU2Slave(guid=md.guid, unzipDirectory=unzipped, modelIdentifier=MODEL, instanceName="order")
    fmu.instantiate(loggingOn=False)
    yield fmu, vr
    fmu.freeInstance()


def run_with_order(instance, values, order, steps=20, h=5e-5):
    """From a reset instance: each parameter in its own fmi2SetReal in ``order``, initialize, step."""
    fmu, vr = instance
    fmu.reset()
    fmu.setupExperiment(startTime=0.0, stopTime=steps * h)
    for name in order:
        fmu.setReal([vr[name]], [values[name]])
    fmu.enterInitializationMode()
    fmu.exitInitializationMode()
    for k in range(steps):
        fmu.doStep(k * h, h)
    return np.array(fmu.getReal([vr["q[1]"], vr["q[2]"], vr["qd[1]"], vr["qd[2]"]]))


@pytest.mark.parametrize("scenario", sorted(scenario_sets()))
def test_every_order_of_a_scenario_runs_and_gives_the_same_bits(instance, scenario):
    values = scenario_sets()[scenario]
    names = list(values)
    if math.factorial(len(names)) <= 24:  # every order
        orders = list(itertools.permutations(names))
    else:  # the nominal set (11 values): every rotation and its reverse
        orders = [tuple(names[i:] + names[:i]) for i in range(len(names))]
        orders += [tuple(reversed(o)) for o in orders]
    results = {order: run_with_order(instance, values, order) for order in orders}
    first = next(iter(results.values()))
    assert len(results) == len(orders) and len(orders) >= 2
    for order, q in results.items():
        assert q.tobytes() == first.tobytes(), order


@pytest.mark.parametrize("scale", [0.7, 0.5])
def test_simulate_fmu_start_values_with_scaled_inertia(fmu_dir, scale):
    p = [0.0289, 0.0029, -0.0035, 0.0079]
    # p[1] first: the intermediate set (new p1, old p2..p4) is inconsistent for scale 0.5 at q2 = 0
    start = {f"p[{i + 1}]": scale * x for i, x in enumerate(p)}
    result = fmpy.simulate_fmu(fmu_dir / f"{MODEL}.fmu", stop_time=0.1, step_size=5e-5, start_values=start,
                               output=["q[1]", "q[2]"])
    assert np.isfinite(result["q[1]"]).all() and len(result) > 100


def test_inconsistent_set_is_refused_at_initialization_with_the_reason(fmu_dir):
    with fmi.Slave(fmu_dir / f"{MODEL}.fmu") as s:
        fmu, vr = s.fmu, s.vr
        fmu.setupExperiment(startTime=0.0, stopTime=1.0)
        # p3^2 + p4^2 > p1 p2: M(q) is indefinite for some q2; each value alone is in range
        for name, value in {"p[1]": 0.001, "p[2]": 0.001, "p[3]": 0.01, "p[4]": 0.01}.items():
            fmu.setReal([vr[name]], [value])
        fmu.enterInitializationMode()
        with pytest.raises(FMICallException) as refused:
            fmu.exitInitializationMode()
        assert refused.value.status == FMI2_ERROR
        text = " ".join(str(m) for m in s.messages)
        assert "fmi2ExitInitializationMode" in text and "p1 p2 > p3² + p4²" in text, text
        # the instance keeps its last good state: a state taken in Error resumes Initialization
        # Mode, where a consistent p[1] makes the set whole and initialization completes
        state = fmu.getFMUstate()
        fmu.setFMUstate(state)
        fmu.freeFMUstate(state)
        fmu.setReal([vr["p[1]"]], [1.0])
        fmu.exitInitializationMode()
        fmu.doStep(0.0, 5e-5)
