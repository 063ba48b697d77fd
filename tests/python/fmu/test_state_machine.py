"""The FMI 2.0 Co-Simulation state machine, complete: every function in every state.

The table is the spec's (FMI 2.0.5, section 4.2.4, "allowed function calls"; the same masks as the
Reference FMUs' fmi2Functions.c, github.com/modelica/Reference-FMUs), restricted to the states a
synchronous FMU can be in: start/end (before fmi2Instantiate: no component), instantiated,
initializationMode, stepComplete, terminated and error (stepInProgress/stepFailed/stepCanceled
never occur, and no call returns fmi2Fatal). Error is entered from each of the four others (by a rejected call).

For each (function, state), on a fresh instance brought into that state:
- allowed  -> the documented status (OK; Discard for status kinds the FMU cannot provide;
  Error with "not supported" for the capabilities declared false), no error logged, and the
  state afterwards is the one the spec's transition gives;
- not allowed -> fmi2Error, a logged reason naming the function, and the instance in Error
  ("illegal calls": counted, target/fmi-conformance/state_machine.json).
The resulting state is determined black-box (support.harness.classify).

Documented leniencies (README "FMI behaviour"): inputs may be set in Instantiated;
fmi2GetReal right after fmi2SetReal (no fmi2DoStep between) returns the current values.
"""

from __future__ import annotations

import functools
import re
from ctypes import byref, c_char_p, c_double, c_int, c_size_t, c_void_p, create_string_buffer

import pytest

from support.harness import (DISCARD, ERR, ERROR, INIT, INST, MODELS, OK, SC, SE, SPEC_ALLOWED, STATUS_NAMES, TERM,
                         UNSUPPORTED, Counter, Instance, LAST_SUCCESSFUL_TIME, TERMINATED_KIND, bits, classify,
                         doubles, ints, library, reach, uints, write_report)

INSTANCE_STATES = [INST, INIT, SC, TERM]
ALL = {SE, INST, INIT, SC, TERM, ERR}
LIVE = {INST, INIT, SC, TERM, ERR}
GETS = {INIT, SC, TERM, ERR}  # Get* in error: "for debugging"
SETS = {INST, INIT, SC}
STATUS_FNS = {SC, TERM}  # + stepInProgress, stepFailed


class Probe:
    """One call of `function` with arguments valid in the allowed states.

    `call(inst)` performs it (after `prepare(inst)`, which must be legal in every state) and
    returns its status. `allowed`: states where the spec allows it; `status`: what an accepted
    call returns; `next`: the state after an accepted call (None: unchanged); `reason`: what
    the log must say when the state forbids it.
    """

    def __init__(self, label, function, call, allowed, status=OK, next_state=None,
                 prepare=None, reason=r"illegal call sequence", leniency=None):
        self.label, self.function, self.call_fn = label, function, call
        self.allowed, self.status, self.next = set(allowed), status, next_state
        self.prepare, self.reason, self.leniency = prepare, reason, leniency

    def __repr__(self):
        return self.label


# FMU-state calls of the probes: `prepare_*` leaves a state (and its bytes) on the instance.
def slot_of(inst):
    return inst.scratch_state


def prepare_state(inst):
    status, inst.scratch_state = inst.get_state()
    assert status == OK


def prepare_bytes(inst):
    prepare_state(inst)
    status, inst.scratch_bytes = inst.serialize(inst.scratch_state)
    assert status == OK


def set_state_call(inst):
    return inst.set_state(inst.scratch_state)


def free_state_call(inst):
    slot = c_void_p(inst.scratch_state)
    status = inst("fmi2FreeFMUstate", byref(slot))
    assert status != OK or slot.value is None, "FreeFMUstate left the handle in place"
    return status


def size_call(inst):
    size = c_size_t()
    return inst("fmi2SerializedFMUstateSize", slot_of(inst), byref(size))


def serialize_call(inst):
    size = len(inst.scratch_bytes)
    b = create_string_buffer(size)
    return inst("fmi2SerializeFMUstate", slot_of(inst), b, size)


def deserialize_call(inst):
    slot = c_void_p()
    data = inst.scratch_bytes
    return inst("fmi2DeSerializeFMUstate", create_string_buffer(data, len(data)), len(data), byref(slot))


def get_state_call(inst):
    slot = c_void_p()
    return inst("fmi2GetFMUstate", byref(slot))


def probes(lib):
    """All probes for one FMU (variants where the allowed states depend on the variable)."""
    out_vr = lib.outputs[0].vr
    inp = lib.inputs[0] if lib.inputs else None
    tunable = lib.tunable[0] if lib.tunable else None
    fixed = lib.fixed[0]
    # The unsupported derivative functions are refused whatever the variable; a model without
    # inputs (TrajectoryGenerator) names a fixed parameter as the "known" one.
    in_vr = inp.vr if inp is not None else fixed.vr
    boolean = lib.booleans[0] if lib.booleans else None
    buf = lambda n=4: (c_double * n)()  # noqa: E731
    ibuf = lambda n=4: (c_int * n)()  # noqa: E731

    P = Probe
    ps = [
        P("SetDebugLogging(all)", "fmi2SetDebugLogging", lambda i: i("fmi2SetDebugLogging", 1, 0, None), LIVE),
        P("SetDebugLogging(logEvents)", "fmi2SetDebugLogging",
          lambda i: i("fmi2SetDebugLogging", 1, 1, (c_char_p * 1)(b"logEvents")), LIVE),
        P("SetupExperiment", "fmi2SetupExperiment", lambda i: i.setup(0.0, 1.0), {INST}),
        P("EnterInitializationMode", "fmi2EnterInitializationMode", lambda i: i.enter(), {INST}, next_state=INIT,
          prepare=lambda i: i.state_name != INST or i.setup(0.0, 1.0) == OK),
        P("ExitInitializationMode", "fmi2ExitInitializationMode", lambda i: i.exit(), {INIT}, next_state=SC),
        P("Terminate", "fmi2Terminate", lambda i: i.terminate(), {SC}, next_state=TERM),
        P("Reset", "fmi2Reset", lambda i: i.reset(), LIVE, next_state=INST),
        P("GetReal(output)", "fmi2GetReal", lambda i: i("fmi2GetReal", uints([out_vr]), 1, buf()), GETS),
        P("GetReal(parameter)", "fmi2GetReal", lambda i: i("fmi2GetReal", uints([fixed.vr]), 1, buf()), GETS),
        P("GetReal(empty)", "fmi2GetReal", lambda i: i("fmi2GetReal", uints([]), 0, buf()), GETS),
        P("GetInteger(empty)", "fmi2GetInteger", lambda i: i("fmi2GetInteger", uints([]), 0, ibuf()), GETS),
        P("GetBoolean(empty)", "fmi2GetBoolean", lambda i: i("fmi2GetBoolean", uints([]), 0, ibuf()), GETS),
        P("GetString(empty)", "fmi2GetString", lambda i: i("fmi2GetString", uints([]), 0, (c_char_p * 1)()), GETS),
        P("SetReal(empty)", "fmi2SetReal", lambda i: i("fmi2SetReal", uints([]), 0, doubles([])), SETS),
        P("SetReal(fixed parameter)", "fmi2SetReal",
          lambda i: i("fmi2SetReal", uints([fixed.vr]), 1, doubles([fixed.start])), {INST, INIT},
          reason=r"illegal call sequence|fixed parameter"),
        P("SetInteger(empty)", "fmi2SetInteger", lambda i: i("fmi2SetInteger", uints([]), 0, ints([])), SETS),
        P("SetBoolean(empty)", "fmi2SetBoolean", lambda i: i("fmi2SetBoolean", uints([]), 0, ints([])), SETS),
        P("SetString(empty)", "fmi2SetString", lambda i: i("fmi2SetString", uints([]), 0, (c_char_p * 1)()), SETS),
        P("GetFMUstate", "fmi2GetFMUstate", get_state_call, LIVE),
        P("SetFMUstate", "fmi2SetFMUstate", set_state_call, LIVE, prepare=prepare_state, next_state="good"),
        P("FreeFMUstate", "fmi2FreeFMUstate", free_state_call, LIVE, prepare=prepare_state),
        P("SerializedFMUstateSize", "fmi2SerializedFMUstateSize", size_call, LIVE, prepare=prepare_state),
        P("SerializeFMUstate", "fmi2SerializeFMUstate", serialize_call, LIVE, prepare=prepare_bytes),
        P("DeSerializeFMUstate", "fmi2DeSerializeFMUstate", deserialize_call, LIVE, prepare=prepare_bytes),
        P("GetDirectionalDerivative", "fmi2GetDirectionalDerivative",
          lambda i: i("fmi2GetDirectionalDerivative", uints([out_vr]), 1, uints([in_vr]), 1, doubles([1.0]), buf()),
          GETS, status=ERROR, next_state=ERR),
        P("SetRealInputDerivatives", "fmi2SetRealInputDerivatives",
          lambda i: i("fmi2SetRealInputDerivatives", uints([in_vr]), 1, ints([1]), doubles([0.0])),
          SETS, status=ERROR, next_state=ERR),
        P("GetRealOutputDerivatives", "fmi2GetRealOutputDerivatives",
          lambda i: i("fmi2GetRealOutputDerivatives", uints([out_vr]), 1, ints([1]), buf()),
          {SC, TERM, ERR}, status=ERROR, next_state=ERR),
        P("DoStep", "fmi2DoStep", lambda i: i.do_step(i.time, 1e-3), {SC}, next_state=SC),
        P("CancelStep", "fmi2CancelStep", lambda i: i("fmi2CancelStep"), set()),  # stepInProgress only
        P("GetStatus(DoStepStatus)", "fmi2GetStatus", lambda i: i("fmi2GetStatus", 0, byref(c_int())),
          STATUS_FNS, status=DISCARD),
        P("GetRealStatus(LastSuccessfulTime)", "fmi2GetRealStatus",
          lambda i: i("fmi2GetRealStatus", LAST_SUCCESSFUL_TIME, byref(c_double())), STATUS_FNS),
        P("GetIntegerStatus", "fmi2GetIntegerStatus", lambda i: i("fmi2GetIntegerStatus", 0, byref(c_int())),
          STATUS_FNS, status=DISCARD),
        P("GetBooleanStatus(Terminated)", "fmi2GetBooleanStatus",
          lambda i: i("fmi2GetBooleanStatus", TERMINATED_KIND, byref(c_int())), STATUS_FNS),
        P("GetStringStatus", "fmi2GetStringStatus", lambda i: i("fmi2GetStringStatus", 1, byref(c_char_p())),
          STATUS_FNS, status=DISCARD),
    ]
    if inp is not None:
        ps.append(P("SetReal(input)", "fmi2SetReal",
                    lambda i: i("fmi2SetReal", uints([inp.vr]), 1, doubles([inp.start])), SETS,
                    leniency="inputs may be set in Instantiated"))
    if tunable is not None:
        ps.append(P("SetReal(tunable parameter)", "fmi2SetReal",
                    lambda i: i("fmi2SetReal", uints([tunable.vr]), 1, doubles([tunable.start])), SETS))
    if boolean is not None:
        ps.append(P("GetBoolean(parameter)", "fmi2GetBoolean",
                    lambda i: i("fmi2GetBoolean", uints([boolean.vr]), 1, ibuf()), GETS))
        b_allowed = SETS if boolean.variability == "tunable" else {INST, INIT}
        ps.append(P("SetBoolean(parameter)", "fmi2SetBoolean",
                    lambda i: i("fmi2SetBoolean", uints([boolean.vr]), 1, ints([int(boolean.start)])), b_allowed,
                    reason=r"illegal call sequence|fixed parameter"))
    for p in ps:
        if p.function in UNSUPPORTED:
            p.reason = r"not supported|illegal call sequence"
    return ps


def skipped_probes(lib) -> list[str]:
    """The variable-specific probes a model has no variable for (explicit, reported)."""
    return ([] if lib.inputs else ["SetReal(input)"]) + ([] if lib.tunable else ["SetReal(tunable parameter)"]) \
        + ([] if lib.booleans else ["GetBoolean(parameter)", "SetBoolean(parameter)"])


# Probes per model (the variable-specific ones depend on the model's variables): TwoLinkArm and
# FidcController have no Boolean parameter; TrajectoryGenerator has no input, no tunable and no
# Boolean parameter: "SetReal(input)" is skipped for it (SetReal in Instantiated, Initialization
# Mode and stepComplete is still probed by SetReal(empty) and SetReal(fixed parameter)).
PROBE_COUNTS = {"TwoLinkArm": 36, "OftcController": 38, "FidcController": 36, "TrajectoryGenerator": 34}


@pytest.mark.parametrize("model", MODELS)
def test_probe_count_per_model(model):
    lib = library(model)
    labels = [p.label for p in probes(lib)]
    assert len(labels) == len(set(labels)), labels
    skipped = skipped_probes(lib)
    assert not set(skipped) & set(labels)
    print(f"\n{model}: {len(labels)} probes x {len(STATE_CASES)} states; skipped (no such variable): {skipped}")
    assert len(labels) == PROBE_COUNTS[model], labels


# Every function of the 34 has a probe, or is covered by a dedicated test below.
def test_every_function_is_probed():
    from support.harness import PROTOTYPES

    probed = {p.function for p in probes(library(MODELS[0]))}
    dedicated = {"fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2Instantiate", "fmi2FreeInstance"}
    assert set(PROTOTYPES) == probed | dedicated, set(PROTOTYPES) - probed - dedicated


@pytest.mark.parametrize("model", MODELS)
def test_probes_agree_with_the_spec_table(model):
    """Each function's probes together allow exactly the states of the spec's table (shared
    with the fuzzer), a variable-specific probe never more."""
    by_function = {}
    for p in probes(library(model)):
        assert p.allowed <= SPEC_ALLOWED[p.function], p
        by_function.setdefault(p.function, set()).update(p.allowed)
    for function, allowed in by_function.items():
        assert allowed == SPEC_ALLOWED[function], function


# A rejected call that is illegal in each state, to enter Error from it.
TO_ERROR = {INST: lambda i: i.do_step(0.0, 1e-3), INIT: lambda i: i.do_step(0.0, 1e-3),
            SC: lambda i: i.enter(), TERM: lambda i: i.do_step(i.time, 1e-3)}

STATE_CASES = [(s, None) for s in INSTANCE_STATES] + [(ERR, s) for s in INSTANCE_STATES]


def enter_state(lib, state, origin):
    if state != ERR:
        inst = reach(lib, state)
        inst.state_name, inst.good = state, state
        return inst
    inst = reach(lib, origin)
    mark = inst.mark()
    assert TO_ERROR[origin](inst) == ERROR
    assert inst.errors_since(mark), "entering Error logged nothing"
    inst.state_name, inst.good = ERR, origin
    return inst


def check_probe(inst, probe, state, origin, counts) -> list[str]:
    """Calls `probe` on `inst` (in `state`): the problems found, the cell tallied in `counts`."""
    problems = []
    if probe.prepare is not None:
        assert probe.prepare(inst) is not False, f"{probe}: preparation failed"
    mark = inst.mark()
    status = probe.call_fn(inst)
    logged = inst.errors_since(mark)
    where = f"{probe} in {state}" + (f" (from {origin})" if origin else "")
    if state in probe.allowed:
        expected = probe.status
        ok = status == expected
        if expected != ERROR and logged:
            ok = False
            problems.append(f"{where}: accepted but logged errors: {[str(r) for r in logged]}")
        if expected == ERROR and not any(re.search(probe.reason, r.text) for r in logged):
            ok = False
            problems.append(f"{where}: unsupported function logged no reason: {[str(r) for r in logged]}")
        if status != expected:
            problems.append(f"{where}: returned {STATUS_NAMES[status]}, expected {STATUS_NAMES[expected]}: "
                            f"{[str(r) for r in logged]}")
        counts["legal"].add(ok, where)
        want = probe.next or state
        if want == "good":
            want = inst.good
        if status == ERROR:
            want = ERR
    else:
        reasons = [r for r in logged if r.status == ERROR and r.category == b"logStatusError"
                   and probe.function in r.text and re.search(probe.reason, r.text)]
        ok = status == ERROR and bool(reasons)
        if not ok:
            problems.append(f"{where}: not allowed by the spec, returned {STATUS_NAMES[status]}, "
                            f"log {[str(r) for r in logged]}")
        counts["illegal"].add(ok, where)
        want = ERR
    got, good = classify(inst)
    if got != want:
        problems.append(f"{where}: state afterwards is {got}, expected {want}")
    if got == ERR and good != inst.good:
        problems.append(f"{where}: Error now resumes in {good}, expected {inst.good} (last good state lost)")
    return problems


@functools.lru_cache(maxsize=None)
def cells_in_state(model, state, origin) -> tuple[list[str], dict]:
    """Every probe of `model` on a fresh instance in `state` (entered from `origin` for Error):
    (problems, {"legal": Counter, "illegal": Counter}). Once per session: the report reuses it."""
    lib = library(model)
    problems, counts = [], {"legal": Counter(), "illegal": Counter()}
    for probe in probes(lib):
        inst = enter_state(lib, state, origin)
        try:
            problems += check_probe(inst, probe, state, origin, counts)
        finally:
            inst.free()
    return problems, counts


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("state,origin", STATE_CASES, ids=[s if o is None else f"error-from-{o}" for s, o in STATE_CASES])
def test_every_function_in_state(model, state, origin):
    problems, _ = cells_in_state(model, state, origin)
    assert not problems, "\n".join(problems)


# Arguments for each function called with a NULL component: otherwise plausible ones.
NULL_ARGS = {
    "fmi2SetDebugLogging": (1, 0, None),
    "fmi2SetupExperiment": (0, 0.0, 0.0, 1, 1.0),
    "fmi2GetReal": (uints([0]), 1, doubles([0])), "fmi2SetReal": (uints([0]), 1, doubles([0])),
    "fmi2GetInteger": (uints([0]), 1, ints([0])), "fmi2SetInteger": (uints([0]), 1, ints([0])),
    "fmi2GetBoolean": (uints([0]), 1, ints([0])), "fmi2SetBoolean": (uints([0]), 1, ints([0])),
    "fmi2GetString": (uints([0]), 1, (c_char_p * 1)()), "fmi2SetString": (uints([0]), 1, (c_char_p * 1)(b"x")),
    "fmi2DoStep": (0.0, 1e-3, 1), "fmi2GetStatus": (0, byref(c_int())),
    "fmi2GetRealStatus": (2, byref(c_double())), "fmi2GetIntegerStatus": (0, byref(c_int())),
    "fmi2GetBooleanStatus": (3, byref(c_int())), "fmi2GetStringStatus": (0, byref(c_char_p())),
    "fmi2GetFMUstate": (byref(c_void_p()),), "fmi2SetFMUstate": (None,),
    "fmi2FreeFMUstate": (byref(c_void_p()),), "fmi2SerializedFMUstateSize": (None, byref(c_size_t())),
    "fmi2SerializeFMUstate": (None, None, 0), "fmi2DeSerializeFMUstate": (None, 0, byref(c_void_p())),
    "fmi2GetDirectionalDerivative": (None, 0, None, 0, None, None),
    "fmi2SetRealInputDerivatives": (None, 0, None, None), "fmi2GetRealOutputDerivatives": (None, 0, None, None),
}


@functools.lru_cache(maxsize=None)
def null_component_calls(model) -> Counter:
    """Every function that takes a component, called with NULL: a tally (as expected = fmi2Error)."""
    fn = library(model).fn
    counter = Counter()
    for name in fn:
        if name in ("fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2Instantiate", "fmi2FreeInstance"):
            continue
        status = fn[name](None, *NULL_ARGS.get(name, ()))
        counter.add(status == ERROR, f"{name}(NULL, ...) returned {status}")
    return counter


@pytest.mark.parametrize("model", MODELS)
def test_start_end_state(model):
    """Before fmi2Instantiate (no component): the class functions work, every other function
    refuses a NULL component with fmi2Error (there is no logger to tell), nothing crashes."""
    lib = library(model)
    fn = lib.fn
    assert fn["fmi2GetTypesPlatform"]() == b"default"
    assert fn["fmi2GetVersion"]() == b"2.0"
    fn["fmi2FreeInstance"](None)  # must be a no-op
    calls = null_component_calls(model)
    assert calls.tried == len(fn) - 4 and not calls.failures, calls.failures
    # and Instantiate is what leaves start/end
    inst = Instance(lib, "start-end")
    assert inst.c
    inst.free()


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("state", INSTANCE_STATES + [ERR])
def test_free_instance_in_every_state(model, state):
    lib = library(model)
    inst = enter_state(lib, state, SC if state == ERR else None)
    status, handle = inst.get_state()  # an FMU state left for FreeInstance to reclaim
    assert status == OK
    inst.free()  # must not crash; memory is checked under valgrind in test_memory.py


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("state", INSTANCE_STATES + [ERR])
def test_types_platform_and_version_in_every_state(model, state):
    lib = library(model)
    inst = enter_state(lib, state, SC if state == ERR else None)
    try:
        assert lib.fn["fmi2GetTypesPlatform"]() == b"default"
        assert lib.fn["fmi2GetVersion"]() == b"2.0"
        assert classify(inst)[0] == state
    finally:
        inst.free()


@pytest.mark.parametrize("model", MODELS)
def test_leniency_get_right_after_set_returns_current_values(model):
    lib = library(model)
    if not lib.inputs:
        pytest.skip(f"{model} has no inputs (and no tunable parameters): the leniency is about inputs")
    inst = reach(lib, SC)
    try:
        before = inst.outputs()
        assert inst.set_real([v.vr for v in lib.inputs], [0.5] * len(lib.inputs)) == OK
        status, after = inst.get_real(lib.output_vrs)
        assert status == OK and not inst.errors_since(0)
        assert bits(after) == bits(before), "GetReal after SetReal must return the last step's outputs"
        # and the inputs read back as set
        status, inputs = inst.get_real([v.vr for v in lib.inputs])
        assert status == OK and inputs == [0.5] * len(lib.inputs)
    finally:
        inst.free()


@pytest.mark.parametrize("model", MODELS)
def test_leniency_inputs_in_instantiated_are_used(model):
    """An input set in Instantiated (fmpy, Reference FMUs) is the value Initialization sees."""
    lib = library(model)
    if not lib.inputs:
        pytest.skip(f"{model} has no inputs: the leniency is about inputs")
    a, b = Instance(lib, "a"), Instance(lib, "b")
    try:
        vrs = [v.vr for v in lib.inputs]
        values = [0.1 * (k + 1) for k in range(len(vrs))]
        assert a.set_real(vrs, values) == OK          # in Instantiated
        for inst in (a, b):
            assert inst.setup(0.0, 1.0) == OK and inst.enter() == OK
        assert b.set_real(vrs, values) == OK          # in Initialization Mode
        for inst in (a, b):
            assert inst.exit() == OK
        assert bits(a.outputs()) == bits(b.outputs())
        assert a.do_step(0.0, 1e-3) == OK and b.do_step(0.0, 1e-3) == OK
        assert bits(a.outputs()) == bits(b.outputs())
    finally:
        a.free()
        b.free()


def test_report_counts_every_cell():
    """target/fmi-conformance/state_machine.json: the tallies of every (probe, state) cell and of
    the NULL-component calls, per model; every cell of the table was run and behaved."""
    totals = {"legal": Counter(), "illegal": Counter(), "null_component": Counter()}
    per_model = {}
    for model in MODELS:
        labels = [p.label for p in probes(library(model))]
        run = {"legal": 0, "illegal": 0}
        for state, origin in STATE_CASES:
            for kind, counter in cells_in_state(model, state, origin)[1].items():
                totals[kind].merge(counter)
                run[kind] += counter.tried
        totals["null_component"].merge(null_component_calls(model))
        per_model[model] = {"probes": len(labels), "cells": len(labels) * len(STATE_CASES),
                            "skipped": skipped_probes(library(model)), "cells_run": run}
    data = {k: {"tried": c.tried, "as_expected": c.rejected, "failures": c.failures[:20]} for k, c in totals.items()}
    data["per_model"] = per_model
    write_report("state_machine", data)
    assert all(m["cells_run"]["legal"] + m["cells_run"]["illegal"] == m["cells"] for m in per_model.values()), per_model
    assert all(m["cells_run"]["legal"] and m["cells_run"]["illegal"] for m in per_model.values()), per_model
    assert not any(c.failures for c in totals.values()), {k: c.failures[:5] for k, c in totals.items()}
