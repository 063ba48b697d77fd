"""Static checks of the three FMUs: fmpy's validator and the interface contract."""

from fmpy import read_model_description
from fmpy.validation import validate_fmu

from support.contract import CONTRACT
from support.paper import PAPER_STEP


def unit_of(v):
    if v.unit is not None:
        return v.unit
    return v.declaredType.unit if v.declaredType is not None else None


def parse_start(v):
    if v.start is None:
        return None
    if v.type == "Boolean":
        return v.start in ("true", "1")
    if v.type == "Integer":
        return int(v.start)
    return float(v.start)


def test_validate_fmu_reports_no_problem(fmu_file):
    # fmpy's full static validation: XSD, variable names, causality/variability/initial,
    # units, model structure
    assert validate_fmu(str(fmu_file)) == []


def test_contract_variables(model, model_description):
    variables = {v.name: v for v in model_description.modelVariables}
    problems = []
    for name, causality, start, unit, variability in CONTRACT[model]:
        v = variables.get(name)
        if v is None:
            problems.append(f"{name}: missing")
            continue
        if v.causality != causality:
            problems.append(f"{name}: causality {v.causality!r}, contract {causality!r}")
        if variability is not None and v.variability != variability:
            problems.append(f"{name}: variability {v.variability!r}, contract {variability!r}")
        if unit is not None and unit_of(v) != unit:
            problems.append(f"{name}: unit {unit_of(v)!r}, contract {unit!r}")
        got = parse_start(v)
        if start is None:
            if got is not None:
                problems.append(f"{name}: has start {v.start!r}, contract: none (calculated)")
        elif start == "small":
            if got is None or not 0.0 < got <= PAPER_STEP:
                problems.append(f"{name}: start {v.start!r} must be in (0, {PAPER_STEP}]")
        elif isinstance(start, bool):
            if v.type != "Boolean" or got is not start:
                problems.append(f"{name}: {v.type} start {v.start!r}, contract Boolean {start}")
        elif isinstance(start, int):
            if v.type != "Integer" or got != start:
                problems.append(f"{name}: {v.type} start {v.start!r}, contract Integer {start}")
        elif v.type != "Real" or got != start:
            problems.append(f"{name}: {v.type} start {v.start!r}, contract Real {start!r}")
    assert not problems, f"{model} does not match the interface contract:\n  " + "\n  ".join(problems)


def test_no_unexpected_inputs_or_outputs(model, model_description):
    # inputs and outputs are exactly those of the contract (a master couples them by name)
    declared = {(n, c) for n, c, *_ in CONTRACT[model] if c in ("input", "output")}
    actual = {(v.name, v.causality) for v in model_description.modelVariables
              if v.causality in ("input", "output")}
    assert actual == declared


# The plant is also Model Exchange (one binary, both interfaces); the controllers and the
# trajectory generator are Co-Simulation only.
MODEL_EXCHANGE = {"TwoLinkArm"}


def test_capabilities_and_default_experiment(model, model_description):
    cs = model_description.coSimulation
    assert cs is not None
    assert (model_description.modelExchange is not None) == (model in MODEL_EXCHANGE)
    assert cs.canHandleVariableCommunicationStepSize is True
    assert cs.canNotUseMemoryManagementFunctions is True
    de = model_description.defaultExperiment
    assert de is not None
    assert float(de.startTime) == 0.0
    assert float(de.stopTime) == 10.0
    assert float(de.stepSize) == PAPER_STEP


def test_outputs_have_no_direct_feedthrough(model_description):
    # Outputs after fmi2DoStep are state-derived (the controllers output the torque they held
    # over the step): no output depends directly on an input at the same communication point.
    # An output that is a continuous state of the Model Exchange interface (the arm's q, qd)
    # lists that state as its one dependency (a known of ME, not an input).
    assert model_description.outputs, "no <Outputs> declared"
    states = {d.variable.derivative.name for d in (model_description.derivatives or [])}
    for u in model_description.outputs:
        deps = None if u.dependencies is None else [d.name for d in u.dependencies]
        expected = [u.variable.name] if u.variable.name in states else []
        assert deps == expected, f"{u.variable.name}: Outputs dependencies = {deps}, expected {expected}"
        assert not [d for d in u.dependencies if d.causality == "input"], f"{u.variable.name} feeds through an input"


def test_structured_names_and_identifier(model, fmu_file):
    md = read_model_description(str(fmu_file))
    assert md.coSimulation.modelIdentifier == model
    assert md.variableNamingConvention == "structured"
