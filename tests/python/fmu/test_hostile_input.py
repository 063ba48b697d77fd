"""Hostile input through the C ABI: each case must return fmi2Error with a logged reason and
never crash, and must lose nothing.

"Nothing lost", for every case: the serialized FMU state taken in Error after the rejected call
is byte-identical to the one taken just before it (and debug reads of all variables are
bitwise unchanged); the run then continues two ways -- from a state taken in Error
(fmi2GetFMUstate -> fmi2SetFMUstate) and from a state taken before the call -- and both give
bitwise the outputs of a run that never saw the call.

Cases are injected in Instantiated (after the parameters are set), in Initialization Mode (after
the inputs are set) and in stepComplete (mid-run). Counts: target/fmi-conformance/hostile_input.json.
Instantiation-time cases (GUID, fmuType, names, callbacks, resource URIs) have their own tests;
the format-string cases run in a subprocess so that a crash is reported, not suffered.
"""

from __future__ import annotations

import ctypes
import functools
import json
import math
import re
import textwrap
from ctypes import byref, c_char_p, c_double, c_size_t, c_void_p, create_string_buffer
from dataclasses import dataclass
from pathlib import Path

import pytest

from support.harness import (ERROR, INIT, INST, MODELS, OK, SC, STATUS_NAMES, Counter, Instance,
                            Scenario, bits, describe_exit, doubles,
                         first_difference, ints, library, make_callbacks, new_sink, run_python, uints,
                         write_report)

H = 1e-3
STEPS = 30
INJECT_AT = 12  # after this many steps (stepComplete cases)
NAN, INF = math.nan, math.inf
BAD_NUMBERS = [("NaN", NAN), ("+Inf", INF), ("-Inf", -INF), ("1e300", 1e300), ("-1e300", -1e300)]

# Cases that need a valid settable Real (an input; for a model without inputs a parameter
# settable in the phase); skipped where there is none (TrajectoryGenerator in stepComplete:
# no inputs, no tunable parameters). Reported per model in hostile_input.json.
NEEDS_SETTABLE = ["SetReal(value=NULL)", "SetReal([input, unknown])", "SetReal([input, output])",
                  "SetReal([input = 0.123, input = NaN])"]
# Cases per model (test_hostile_calls_are_rejected_and_lose_nothing), with the encoder variables
# (TwoLinkArm), law 2's (OftcController: 15 per parameter) and the second tone's (TrajectoryGenerator).
CASE_COUNTS = {"TwoLinkArm": 508, "OftcController": 1071, "FidcController": 601, "TrajectoryGenerator": 474}


@dataclass
class Case:
    label: str
    phase: str
    action: object  # (inst, ctx) -> status
    reason: str  # regex the logged error must match


def scenario(lib):
    # parameters differ from the defaults, the stop time is defined (for the past-stop case)
    return Scenario(lib, h=H, steps=STEPS, variant=1, stop=STEPS * H)


class Ctx:
    """What an action may need: the FMU, the scenario, a valid FMU state of this instance."""

    def __init__(self, lib, sc, inst):
        self.lib, self.sc, self.inst = lib, sc, inst
        self.garbage = create_string_buffer(bytes(range(256)) * 4)  # valid memory, not a state
        self.foreign = None  # an FMU state of another FMU


def cases_for(lib) -> tuple[list[Case], list[str]]:
    """Every hostile case for `lib`, and the labels skipped for want of a settable Real."""
    cs: list[Case] = []
    skipped: list[str] = []

    def add(label, phase, action, reason):
        cs.append(Case(label, phase, action, reason))

    for phase in (INST, INIT, SC):
        # The Real the "valid variable + one bad thing" cases set: an input, or for a model
        # without inputs (TrajectoryGenerator) a parameter settable in this phase (a tunable
        # one in stepComplete); none -> those cases are skipped for this phase (reported).
        settable = lib.inputs + (lib.parameters if phase != SC else lib.tunable)
        inp = settable[0] if settable else None
        if inp is None:
            skipped += [f"{label} in {phase}" for label in NEEDS_SETTABLE]
        null_pointer_cases(lib, phase, inp, add)
        unknown_reference_cases(lib, phase, inp, add)
        value_cases(lib, phase, settable, add)
    sequence_cases(lib, add)
    return cs, skipped


def _buf():
    return (c_double * 4)()


NULLP = r"NULL"


def null_pointer_cases(lib, phase, inp, add):
    """NULL arrays and pointers, garbage and foreign FMU states."""
    out = lib.outputs[0]
    buf = _buf
    add("GetReal(vr=NULL)", phase, lambda i, x: i("fmi2GetReal", None, 1, buf()), NULLP if phase != INST else r".")
    add("GetReal(value=NULL)", phase, lambda i, x: i("fmi2GetReal", uints([out.vr]), 1, None), NULLP if phase != INST else r".")
    add("SetReal(vr=NULL)", phase, lambda i, x: i("fmi2SetReal", None, 1, doubles([0.0])), NULLP)
    if inp is not None:
        add("SetReal(value=NULL)", phase, lambda i, x, inp=inp: i("fmi2SetReal", uints([inp.vr]), 1, None), NULLP)
    add("SetReal(both NULL, n=2**40)", phase, lambda i, x: i("fmi2SetReal", None, 1 << 40, None), NULLP)
    add("GetBoolean(vr=NULL)", phase, lambda i, x: i("fmi2GetBoolean", None, 1, ints([0])), NULLP if phase != INST else r".")
    add("SetBoolean(value=NULL)", phase, lambda i, x: i("fmi2SetBoolean", uints([0]), 1, None), NULLP)
    add("GetInteger(vr=NULL)", phase, lambda i, x: i("fmi2GetInteger", None, 1, ints([0])), r".")
    add("SetInteger(value=NULL)", phase, lambda i, x: i("fmi2SetInteger", uints([0]), 1, None), NULLP)
    add("GetString(value=NULL)", phase, lambda i, x: i("fmi2GetString", uints([0]), 1, None), r".")
    add("SetString(vr=NULL)", phase, lambda i, x: i("fmi2SetString", None, 1, (c_char_p * 1)(b"x")), NULLP)
    add("SetDebugLogging(categories=NULL, n=1)", phase, lambda i, x: i("fmi2SetDebugLogging", 1, 1, None), NULLP)
    add("SetDebugLogging(category NULL)", phase,
        lambda i, x: i("fmi2SetDebugLogging", 1, 2, (c_char_p * 2)(b"logEvents", None)), NULLP)
    add("GetFMUstate(NULL)", phase, lambda i, x: i("fmi2GetFMUstate", None), NULLP)
    add("SetFMUstate(NULL)", phase, lambda i, x: i("fmi2SetFMUstate", None), NULLP)
    add("SerializedFMUstateSize(size=NULL)", phase,
        lambda i, x: i("fmi2SerializedFMUstateSize", x.state, None), NULLP)
    add("SerializedFMUstateSize(state=NULL)", phase,
        lambda i, x: i("fmi2SerializedFMUstateSize", None, byref(c_size_t())), NULLP)
    add("SerializeFMUstate(bytes=NULL)", phase,
        lambda i, x: i("fmi2SerializeFMUstate", x.state, None, x.size), NULLP)
    add("SerializeFMUstate(state=NULL)", phase,
        lambda i, x: i("fmi2SerializeFMUstate", None, create_string_buffer(x.size), x.size), NULLP)
    add("SerializeFMUstate(size-1)", phase,
        lambda i, x: i("fmi2SerializeFMUstate", x.state, create_string_buffer(x.size), x.size - 1), r"bytes")
    add("SerializeFMUstate(size+1)", phase,
        lambda i, x: i("fmi2SerializeFMUstate", x.state, create_string_buffer(x.size + 1), x.size + 1), r"bytes")
    add("DeSerializeFMUstate(bytes=NULL)", phase,
        lambda i, x: i("fmi2DeSerializeFMUstate", None, x.size, byref(c_void_p())), NULLP)
    add("DeSerializeFMUstate(state=NULL)", phase,
        lambda i, x: i("fmi2DeSerializeFMUstate", create_string_buffer(x.bytes, x.size), x.size, None), NULLP)
    add("SetFMUstate(garbage pointer)", phase, lambda i, x: i("fmi2SetFMUstate", x.garbage), r"not an FMU state")
    add("FreeFMUstate(garbage pointer)", phase,
        lambda i, x: i("fmi2FreeFMUstate", byref(c_void_p(ctypes.addressof(x.garbage)))), r"not an FMU state")
    add("GetFMUstate(*slot = garbage)", phase,
        lambda i, x: i("fmi2GetFMUstate", byref(c_void_p(ctypes.addressof(x.garbage)))), r"neither NULL nor")
    add("SerializedFMUstateSize(garbage pointer)", phase,
        lambda i, x: i("fmi2SerializedFMUstateSize", x.garbage, byref(c_size_t())), r"not an FMU state")
    add("SetFMUstate(another FMU's state)", phase, lambda i, x: i("fmi2SetFMUstate", x.foreign), r"not an FMU state")
    add("FreeFMUstate(another FMU's state)", phase,
        lambda i, x: i("fmi2FreeFMUstate", byref(c_void_p(x.foreign))), r"not an FMU state")


def unknown_reference_cases(lib, phase, inp, add):
    """Value references the model does not have, of every type."""
    out = lib.outputs[0]
    unknown = lib.unknown_vr("Real")
    unknown_b = lib.unknown_vr("Boolean")
    buf = _buf
    get_reason = r"unknown Real value reference" if phase != INST else r"illegal call sequence"
    add("GetReal(unknown vr)", phase, lambda i, x: i("fmi2GetReal", uints([unknown]), 1, buf()), get_reason)
    add("GetReal(vr 0xffffffff)", phase, lambda i, x: i("fmi2GetReal", uints([0xFFFFFFFF]), 1, buf()), get_reason)
    add("GetReal([valid, unknown])", phase,
        lambda i, x: i("fmi2GetReal", uints([out.vr, unknown]), 2, buf()), get_reason)
    add("SetReal(unknown vr)", phase, lambda i, x: i("fmi2SetReal", uints([unknown]), 1, doubles([0.0])),
        r"unknown Real value reference")
    if inp is not None:
        add("SetReal([input, unknown])", phase,
            lambda i, x, inp=inp: i("fmi2SetReal", uints([inp.vr, unknown]), 2, doubles([0.123, 0.0])),
            r"unknown Real value reference")
    add("GetBoolean(unknown vr)", phase, lambda i, x: i("fmi2GetBoolean", uints([unknown_b]), 1, ints([0])),
        r"unknown Boolean value reference" if phase != INST else r"illegal call sequence")
    add("SetBoolean(unknown vr)", phase, lambda i, x: i("fmi2SetBoolean", uints([unknown_b]), 1, ints([1])),
        r"unknown Boolean value reference")
    # an Integer value reference the model does not have (vr 0 unless it has Integers, e.g. law)
    unknown_i = lib.unknown_vr("Integer")
    add("GetInteger(vr 0)", phase, lambda i, x: i("fmi2GetInteger", uints([unknown_i]), 1, ints([0])),
        r"Integer|illegal call sequence")
    add("SetInteger(vr 0)", phase, lambda i, x: i("fmi2SetInteger", uints([unknown_i]), 1, ints([0])), r"Integer")
    add("GetString(vr 0)", phase, lambda i, x: i("fmi2GetString", uints([0]), 1, (c_char_p * 1)()),
        r"String|illegal call sequence")
    add("SetString(vr 0)", phase, lambda i, x: i("fmi2SetString", uints([0]), 1, (c_char_p * 1)(b"x")), r"String")


def value_cases(lib, phase, settable, add):
    """Values set on outputs; non-finite, absurd and out-of-range values; unknown log categories."""
    out = lib.outputs[0]
    inp = settable[0] if settable else None
    last = (lib.inputs or settable or [None])[-1]
    for v in lib.outputs:
        add(f"SetReal(output {v.name})", phase, lambda i, x, v=v: i("fmi2SetReal", uints([v.vr]), 1, doubles([0.5])),
            r"output")
    if inp is not None:
        add("SetReal([input, output])", phase,
            lambda i, x, inp=inp: i("fmi2SetReal", uints([inp.vr, out.vr]), 2, doubles([0.123, 0.5])), r"output")
    # --- non-finite, absurd and out-of-range values --------------------------------------
    for v in settable:
        for label, value in BAD_NUMBERS:
            add(f"SetReal({v.name} = {label})", phase,
                lambda i, x, v=v, value=value: i("fmi2SetReal", uints([v.vr]), 1, doubles([value])),
                r"not finite" if not math.isfinite(value) else r"outside its range")
        above = v.max + max(abs(v.max) * 1e-9, 1e-300)
        below = v.min - max(abs(v.min) * 1e-9, 1e-300)
        add(f"SetReal({v.name} just above max)", phase,
            lambda i, x, v=v, a=above: i("fmi2SetReal", uints([v.vr]), 1, doubles([a])), r"outside its range")
        add(f"SetReal({v.name} just below min)", phase,
            lambda i, x, v=v, b=below: i("fmi2SetReal", uints([v.vr]), 1, doubles([b])), r"outside its range")
    # a good value and a bad one in one call: the good one must not be applied either
    if inp is not None:
        add("SetReal([input = 0.123, input = NaN])", phase,
            lambda i, x, a=inp, b=last: i("fmi2SetReal", uints([a.vr, b.vr]), 2, doubles([0.123, NAN])),
            r"not finite")
    # logging
    for cat in (b"noSuchCategory", b"logevents", b"", b"%s%n%d"):
        add(f"SetDebugLogging({cat!r})", phase, lambda i, x, cat=cat: i("fmi2SetDebugLogging", 1, 1, (c_char_p * 1)(cat)),
            r"unknown log category")



def sequence_cases(lib, add):
    """Fixed parameters after initialization, bad step sizes and times, bad experiment setups."""
    # --- fixed parameters after initialization ----------------------------------------------
    for v in lib.fixed:
        add(f"SetReal(fixed {v.name}) after initialization", SC,
            lambda i, x, v=v: i("fmi2SetReal", uints([v.vr]), 1, doubles([v.start])), r"fixed parameter")
    for v in lib.booleans:
        if v.variability == "fixed":
            add(f"SetBoolean(fixed {v.name}) after initialization", SC,
                lambda i, x, v=v: i("fmi2SetBoolean", uints([v.vr]), 1, ints([1])), r"fixed parameter")
    # --- h and t ----------------------------------------------------------------------------
    for label, h in [("0", 0.0), ("-0.0", -0.0), ("-h", -H), ("-1e300", -1e300), ("NaN", NAN), ("+Inf", INF), ("-Inf", -INF)]:
        add(f"DoStep(h = {label})", SC, lambda i, x, h=h: i.do_step(i.time, h), r"must be > 0|must be finite")
    for label, t in [("NaN", NAN), ("+Inf", INF), ("-Inf", -INF)]:
        add(f"DoStep(t = {label})", SC, lambda i, x, t=t: i.do_step(t, H), r"must be finite")
    for label, dt in [("t + h", H), ("t - h", -H), ("t + 10 tolerances", 1e-5 * H), ("t = 0", None)]:
        add(f"DoStep(t = {label})", SC, lambda i, x, dt=dt: i.do_step(0.0 if dt is None else i.time + dt, H),
            r"does not match the FMU's time")
    add("DoStep(past stopTime)", SC, lambda i, x: i.do_step(i.time, x.sc.stop - i.time + H), r"past stopTime")
    add("DoStep(h = 1e300, past stopTime)", SC, lambda i, x: i.do_step(i.time, 1e300), r"past stopTime")
    # --- SetupExperiment --------------------------------------------------------------------
    for label, start, stop in [("start NaN", NAN, None), ("start +Inf", INF, None), ("start -Inf", -INF, None),
                               ("stop NaN", 0.0, NAN), ("stop +Inf", 0.0, INF), ("stop < start", 1.0, 0.5)]:
        add(f"SetupExperiment({label})", INST, lambda i, x, a=start, b=stop: i.setup(a, b), r"not finite|not a finite")


def fresh_state(inst, ctx):
    status, ctx.state = inst.get_state()
    assert status == OK
    status, ctx.bytes = inst.serialize(ctx.state)
    assert status == OK
    ctx.size = len(ctx.bytes)


def debug_reads(inst, lib):
    status, reals = inst.get_real([v.vr for v in lib.vars if v.type == "Real"])
    status_b, booleans = inst.get_boolean([v.vr for v in lib.booleans])
    return status, status_b, bits(reals), tuple(booleans)


def run_case(lib, sc, reference, case, foreign_state, restore_from, tally: Counter):
    """Runs the scenario, injects `case`, restores (`error`: state taken in Error; `before`:
    state taken just before the call), finishes; returns a list of problems."""
    problems = []
    inst = Instance(lib, f"hostile-{lib.model}")
    ctx = Ctx(lib, sc, inst)
    ctx.foreign = foreign_state
    rows = []

    def inject():
        fresh_state(inst, ctx)
        # (reads first: in Initialization Mode a read computes the initial outputs)
        before_reads = debug_reads(inst, lib) if case.phase != INST else None
        before_bytes = inst.snapshot_bytes()
        mark = inst.mark()
        status = case.action(inst, ctx)
        logged = inst.errors_since(mark)
        good = [r for r in logged if r.status == ERROR and r.category == b"logStatusError" and re.search(case.reason, r.text)]
        ok = status == ERROR and bool(good)
        tally.add(ok, f"{lib.model}: {case.label} in {case.phase}")
        if not ok:
            problems.append(f"{case.label} in {case.phase}: returned {STATUS_NAMES[status] if 0 <= status < 6 else status}, "
                            f"log {[str(r) for r in logged]} (wanted /{case.reason}/)")
        if before_reads is not None:
            after = debug_reads(inst, lib)
            if after != before_reads:
                problems.append(f"{case.label} in {case.phase}: debug reads in Error differ from before the call")
        after_bytes = inst.snapshot_bytes()
        if after_bytes != before_bytes:
            problems.append(f"{case.label} in {case.phase}: the FMU state in Error differs from before the call")
        if restore_from == "error":
            status, s = inst.get_state()
        else:
            status, s = inst.deserialize(before_bytes)
        assert status == OK
        assert inst.set_state(s) == OK, inst.log[-3:]
        inst.free_state(s)
        inst.free_state(ctx.state)

    try:
        assert inst.setup(sc.start, sc.stop) == OK
        params = list(sc.params)
        assert inst.set_real([lib.vr(n) for n in params], [sc.params[n] for n in params]) == OK
        if case.phase == INST:
            inject()
        assert inst.enter() == OK
        sc.set_inputs(inst, sc.start)
        if case.phase == INIT:
            inject()
        assert inst.exit() == OK, inst.log[-3:]
        inst.time = sc.start
        rows.append(inst.outputs())
        for k in range(sc.steps):
            if case.phase == SC and k == INJECT_AT:
                inject()
            rows.append(sc.step(inst, k))
        diff = first_difference(rows, reference)
        if diff:
            problems.append(f"{case.label} in {case.phase}: the run after restoring ({restore_from}) differs from "
                            f"the undisturbed run: {diff}")
    except AssertionError as e:
        problems.append(f"{case.label} in {case.phase}: {e}")
    finally:
        inst.free()
    return problems


@pytest.fixture(scope="module")
def foreign_states():
    """For each model, a live FMU state of a different FMU (and the instance holding it)."""
    holders, states = [], {}
    for k, model in enumerate(MODELS):
        other = library(MODELS[(k + 1) % len(MODELS)])
        inst = Instance(other, "foreign")
        status, s = inst.get_state()
        assert status == OK
        holders.append(inst)
        states[model] = s
    yield states
    for inst in holders:
        inst.free()


@pytest.fixture(scope="module")
def hostile_run(foreign_states):
    """``hostile_run(model)``: every case of cases_for run and restored, once per module:
    {"cases", "skipped", "problems", "tally"}."""
    runs = {}

    def run(model):
        if model not in runs:
            lib = library(model)
            sc = scenario(lib)
            reference = sc.reference()
            assert bits(reference) == bits(sc.reference()), "the scenario itself is not deterministic"
            cases, skipped = cases_for(lib)
            tally, problems = Counter(), []
            for n, case in enumerate(cases):
                restore_from = "error" if n % 2 == 0 else "before"
                problems += run_case(lib, sc, reference, case, foreign_states[model], restore_from, tally)
            runs[model] = {"cases": len(cases), "skipped": sorted(set(skipped)), "problems": problems, "tally": tally}
        return runs[model]

    return run


@pytest.mark.parametrize("model", MODELS)
def test_hostile_calls_are_rejected_and_lose_nothing(model, hostile_run):
    run = hostile_run(model)
    print(f"\n{model}: {run['cases']} hostile cases; skipped: {run['skipped']}")
    assert run["cases"] == CASE_COUNTS[model], f"{model}: {run['cases']} cases, expected {CASE_COUNTS[model]}"
    problems = run["problems"]
    assert not problems, f"{len(problems)} problems:\n" + "\n".join(problems[:60])


@pytest.mark.parametrize("model", MODELS)
def test_a_step_within_the_tolerance_is_accepted(model):
    """The documented tolerance (1e-6 h) is a leniency, not a hole: inside it the step is taken."""
    lib = library(model)
    sc = scenario(lib)
    with Instance(lib, "tolerance") as inst:
        sc.initialize(inst)
        assert inst.do_step(inst.time + 1e-7 * H, H) == OK, inst.log[-2:]
        assert inst.do_step(H * (1 - 1e-8), H) == OK, inst.log[-2:]  # last-bit rounding of t
        assert not inst.errors_since(0)


@functools.lru_cache(maxsize=None)
def foreign_and_garbage_calls(model) -> Counter:
    """Calls on a component of another FMU and on non-FMU memory (as expected = fmi2Error),
    checking that the real owner of the component is unaffected."""
    lib = library(model)
    other = library(MODELS[(MODELS.index(model) + 1) % len(MODELS)])
    sc = Scenario(other, h=H, steps=5)
    tally = Counter()
    with Instance(other, "owner") as owner:
        sc.initialize(owner)
        before = owner.snapshot_bytes()
        garbage = create_string_buffer(b"\xa5" * 4096)
        for component, what in ((owner.c, "another FMU's component"), (ctypes.addressof(garbage), "garbage")):
            for fname, args in [("fmi2DoStep", (0.0, H, 1)), ("fmi2GetReal", (uints([0]), 1, doubles([0]))),
                                ("fmi2SetReal", (uints([0]), 1, doubles([0]))), ("fmi2Reset", ()),
                                ("fmi2Terminate", ()), ("fmi2GetFMUstate", (byref(c_void_p()),)),
                                ("fmi2SetDebugLogging", (1, 0, None)), ("fmi2GetRealStatus", (2, byref(c_double())))]:
                status = lib.fn[fname](component, *args)
                tally.add(status == ERROR, f"{model}: {fname}({what}) -> {status}")
            lib.fn["fmi2FreeInstance"](component)  # refused silently: not ours
        assert owner.snapshot_bytes() == before
        assert not owner.errors_since(0)
        assert owner.step(H) == OK
    return tally


@pytest.mark.parametrize("model", MODELS)
def test_foreign_and_garbage_components(model):
    """A component of another FMU, or a pointer to non-FMU memory: fmi2Error, no crash, and the
    real owner of the component is unaffected."""
    tally = foreign_and_garbage_calls(model)
    assert tally.tried == 16 and not tally.failures, tally.failures


# --- instantiation ---------------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def instantiation_rejections(model) -> Counter:
    """fmi2Instantiate with each bad argument: a tally (as expected = NULL and a logged reason)."""
    lib = library(model)
    other_guid = library(MODELS[(MODELS.index(model) + 1) % len(MODELS)]).guid
    cases = [
        ("wrong GUID", dict(guid="{00000000-0000-0000-0000-000000000000}"), r"wrong GUID"),
        ("another FMU's GUID", dict(guid=other_guid), r"wrong GUID"),
        ("GUID in upper case", dict(guid=lib.guid.upper()), r"wrong GUID"),
        ("GUID without braces", dict(guid=lib.guid.strip("{}")), r"wrong GUID"),
        ("empty GUID", dict(guid=""), r"wrong GUID"),
        ("NULL GUID", dict(guid=False), r"fmuGUID is NULL"),
    ] + ([] if model == "TwoLinkArm" else [  # TwoLinkArm also offers Model Exchange
        ("fmi2ModelExchange", dict(fmu_type=0), r"fmi2ModelExchange"),
    ]) + [
        ("fmuType 2", dict(fmu_type=2), r"unknown fmuType"),
        ("fmuType -1", dict(fmu_type=-1), r"unknown fmuType"),
        ("fmuType INT_MAX", dict(fmu_type=2**31 - 1), r"unknown fmuType"),
        ("NULL instance name", dict(name=None), r"instanceName is NULL or empty"),
        ("empty instance name", dict(name=""), r"instanceName is NULL or empty"),
        ("blank instance name", dict(name=" \t "), r"instanceName is NULL or empty"),
    ]
    tally = Counter()
    for label, kw, reason in cases:
        if kw.get("guid") is False:
            kw = dict(kw, guid=None)
            inst = _instantiate_raw(lib, guid=None)
        else:
            name = kw.pop("name", "inst")
            inst = Instance(lib, name, must_succeed=False, **kw)
        logged = [r for r in inst.log if r.status == ERROR and re.search(reason, r.text)]
        ok = not inst.c and bool(logged)
        tally.add(ok, f"{model}: {label}: component {inst.c}, log {[str(r) for r in inst.log]}")
        inst.free()
    return tally


@pytest.mark.parametrize("model", MODELS)
def test_instantiate_rejects_with_a_logged_reason(model):
    tally = instantiation_rejections(model)
    assert tally.tried >= 12 and not tally.failures, tally.failures


def _instantiate_raw(lib, guid):
    """Instance with a NULL GUID (Instance() substitutes the real one for None)."""
    inst = Instance.__new__(Instance)
    inst.lib, inst.fn = lib, lib.fn
    inst.env, inst.log = new_sink()
    inst.cb = make_callbacks(inst.env)
    inst.c = lib.fn["fmi2Instantiate"](b"inst", 1, guid, lib.resource_uri.encode(), byref(inst.cb), 0, 0)
    inst.time = 0.0
    return inst


@pytest.mark.parametrize("model", MODELS)
def test_instantiate_without_callbacks_or_logger_returns_null(model):
    """No callbacks struct, or one without a logger: NULL (nobody to tell why), no crash.
    Missing allocate/free callbacks are fine (fmusim passes NULL; we never use them)."""
    lib = library(model)
    guid, uri = lib.guid.encode(), lib.resource_uri.encode()
    assert not lib.fn["fmi2Instantiate"](b"x", 1, guid, uri, None, 0, 0)
    env, sink = new_sink()
    no_logger = make_callbacks(env, logger=False)
    assert not lib.fn["fmi2Instantiate"](b"x", 1, guid, uri, byref(no_logger), 0, 0)
    with Instance(lib, "no-memory-callbacks", memory=False) as inst:
        assert inst.c and Scenario(lib, steps=3).full(inst).shape[0] == 4
    with Instance(lib, "no-resources", resource=None) as inst:  # NULL resource location
        assert inst.c and not inst.log


def test_resource_uri_forms_are_all_accepted(tmp_path):
    """Every spelling of a file URI an importer may pass as fmuResourceLocation: instantiated, nothing logged."""
    problems = []
    for model in MODELS:
        lib = library(model)
        d = tmp_path / "my fmu dir" / lib.guid
        d.mkdir(parents=True, exist_ok=True)
        res = (d / "resources")
        res.mkdir(exist_ok=True)
        plain = str(res)
        forms = [
            res.as_uri(),                                   # fmpy: file:///...%20.../resources
            res.as_uri() + "/",                             # trailing slash
            "file://" + plain.replace(" ", "%20"),          # file:///abs (via the leading /)
            "file:/" + plain.replace(" ", "%20").lstrip("/"),  # no authority
            "file://localhost" + plain.replace(" ", "%20"),
            "file:///" + plain.replace(" ", "%20"),         # four slashes
            "file://" + plain,                              # unencoded space
            "FILE://" + plain.replace(" ", "%20"),          # scheme is case-insensitive
            Path(lib.unzipdir, "resources").as_uri(),       # the real unzip dir (no resources folder)
            "file:///C:/x/resources",                       # Windows-style, as written in the spec
            "file:/C:/x/resources",
        ]
        for uri in forms:
            with Instance(lib, "uri", resource=uri, must_succeed=False) as inst:
                ok = bool(inst.c) and not inst.log
                if not ok:
                    problems.append(f"{model}: {uri!r}: component {inst.c}, log {[str(r) for r in inst.log]}")
                if inst.c:
                    assert inst.setup(0.0, 1.0) == OK and inst.enter() == OK and inst.exit() == OK
    assert not problems, problems


@pytest.mark.parametrize("model", MODELS)
def test_the_callbacks_struct_is_copied(model):
    """Pointers passed to fmi2Instantiate are valid only during the call (FMI 2.0.5): after it the
    importer may overwrite the struct and the strings; the FMU must keep logging correctly."""
    code = textwrap.dedent("""
        import ctypes, sys
        from ctypes import byref, c_char_p, create_string_buffer
        from support.harness import *
        lib = library(sys.argv[1])
        env, sink = new_sink()
        cb = make_callbacks(env)
        name = create_string_buffer(b"copied-name")
        guid = create_string_buffer(lib.guid.encode())
        c = lib.fn["fmi2Instantiate"](name, 1, guid, lib.resource_uri.encode(), byref(cb), 0, 0)
        assert c
        ctypes.memset(byref(cb), 0, ctypes.sizeof(cb))           # struct gone
        ctypes.memset(name, ord("X"), len(name.raw) - 1)         # name buffer reused
        ctypes.memset(guid, 0, len(guid.raw))
        status = lib.fn["fmi2DoStep"](c, 0.0, 1e-3, 1)           # illegal: logs through the copy
        assert status == 3, status
        assert sink and sink[-1].instance_name == b"copied-name", sink
        assert sink[-1].category == b"logStatusError"
        lib.fn["fmi2FreeInstance"](c)
        print("ok")
    """)
    p = run_python(code, model, timeout=60)
    assert p.returncode == 0 and p.stdout.strip().endswith("ok"), describe_exit(p)


FORMAT_CODE = textwrap.dedent("""
    import json, sys
    from ctypes import c_char_p
    from support.harness import *
    lib = library(sys.argv[1])
    name = "arm %s %n %d %x %p %% %1$s %*d %999999999s"
    out = {}
    with Instance(lib, name) as inst:
        st = inst("fmi2SetDebugLogging", 1, 1, (c_char_p * 1)(b"cat %s%n%d%n%n"))
        out["status_category"] = st
        st = inst.do_step(0.0, 1e-3)
        out["status_step"] = st
        out["log"] = [(r.instance_name.decode(), r.status, r.category.decode(), r.text) for r in inst.log]
    bad = Instance(lib, "x", guid="{%s%n%n%n%s}", must_succeed=False)
    out["guid_component"] = bool(bad.c)
    out["guid_log"] = [r.text for r in bad.log]
    out["name"] = name
    print(json.dumps(out))
""")


@pytest.mark.parametrize("model", MODELS)
def test_format_sequences_are_logged_literally(model):
    """Instance names and user text with printf sequences (%s %n %d ...) reach the logger
    literally: the FMU formats with "%s" + text, never with the text (a subprocess, because
    otherwise %n would write through a garbage pointer)."""
    p = run_python(FORMAT_CODE, model, timeout=60)
    assert p.returncode == 0, describe_exit(p)
    out = json.loads(p.stdout.strip().splitlines()[-1])
    name = out["name"]
    assert out["status_category"] == ERROR and out["status_step"] == ERROR
    assert out["log"], "nothing logged"
    assert all(n == name for n, _, _, _ in out["log"]), out["log"]
    assert any('unknown log category "cat %s%n%d%n%n"' in text for *_, text in out["log"]), out["log"]
    assert not out["guid_component"]
    assert any('wrong GUID "{%s%n%n%n%s}"' in t for t in out["guid_log"]), out["guid_log"]


def test_report_counts_every_case(hostile_run):
    """target/fmi-conformance/hostile_input.json: the hostile calls (the cases, and the foreign and
    garbage components) and the rejected instantiations, per model and in total."""
    calls, instantiation, per_model = Counter(), Counter(), {}
    for model in MODELS:
        run = hostile_run(model)
        calls.merge(run["tally"])
        calls.merge(foreign_and_garbage_calls(model))
        instantiation.merge(instantiation_rejections(model))
        per_model[model] = {"cases": run["cases"], "skipped": run["skipped"]}
    data = {"hostile_calls": {"tried": calls.tried, "rejected": calls.rejected, "failures": calls.failures[:20]},
            "instantiation": {"tried": instantiation.tried, "rejected": instantiation.rejected,
                              "failures": instantiation.failures[:20]},
            "per_model": per_model}
    write_report("hostile_input", data)
    assert calls.tried == sum(CASE_COUNTS.values()) + 16 * len(MODELS), data
    assert not calls.failures and not instantiation.failures, data
