"""XML vs binary: every start value in modelDescription.xml is what the binary holds."""

from fmpy.fmi1 import FMICallException

from armfmu import fmi


def starts(md):
    out = {}
    for v in md.modelVariables:
        if v.start is None:
            continue
        if v.type == "Real":
            out[v.name] = float(v.start)
        elif v.type == "Boolean":
            out[v.name] = v.start in ("true", "1")
        elif v.type == "Integer":
            out[v.name] = int(v.start)
    return out


def read_back(slave, names):
    return dict(zip(names, slave.get(names)))


def mismatches(expected, got):
    return [f"{n}: XML start {expected[n]!r}, binary {got[n]!r}"
            for n in expected if got[n] != expected[n]]  # exact: same double / same bool


def test_start_values_in_initialization_mode(fmu_file, model_description):
    expected = starts(model_description)
    assert expected, "no start values at all?"
    with fmi.Slave(fmu_file) as s:
        s.fmu.setupExperiment(startTime=0.0, stopTime=10.0)
        s.fmu.enterInitializationMode()
        got = read_back(s, list(expected))
        bad = mismatches(expected, got)
        assert not bad, "\n".join(bad)
        # every variable without a start value is an output or a state derivative (initial="calculated")
        no_start = [v.name for v in model_description.modelVariables
                    if v.start is None and v.causality not in ("output", "local")]
        assert no_start == []


def test_start_values_right_after_instantiate(fmu_file, model_description):
    # FMI 2.0 does not list fmi2GetReal among the calls allowed in the Instantiated state, so
    # an FMU may refuse it: then with fmi2Error and a logged reason (this repo's FMUs do).
    # If it answers, the answer must be the XML's start value.
    expected = starts(model_description)
    with fmi.Slave(fmu_file) as s:
        try:
            got = read_back(s, list(expected))
        except FMICallException as exc:
            s.status = exc.status
            assert exc.status == 3, f"refused with status {exc.status}, expected fmi2Error"
            assert any("[Error]" in m and "fmi2Get" in m for m in s.messages), list(s.messages)
            return
        bad = mismatches(expected, got)
        assert not bad, "\n".join(bad)
