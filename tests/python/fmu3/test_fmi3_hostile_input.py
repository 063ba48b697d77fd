"""Hostile input through the FMI 3.0 C ABI, for every interface of every package: each case must return
fmi3Error with a logged reason naming the function, never crash, and lose nothing.

"Nothing lost": the serialized FMU state right after the rejected call (the instance is then in Error) is
byte-identical to the one taken just before it, and once that state is set again (fmi3SetFMUState, the
spec's way on after fmi3Error) the run continues with bitwise the outputs of a run that never saw the
call.

Cases are injected in Instantiated, in Initialization Mode (after the inputs are set) and mid-run (Step
Mode, Clock Activation Mode, Continuous-Time Mode): NULL pointers, unknown and wrongly typed value
references, wrong nValues for arrays, non-finite and out-of-range values, variables not settable there,
bad experiment times, bad steps, wrong clocks and activations off the tick grid, ME state vectors of the
wrong length, bad FMU-state handles. Instantiation (token, resource path, interface type) has its own
test. Counts: target/fmi-conformance/fmi3_hostile_input.json.
"""

from __future__ import annotations

import ctypes
import functools
import json
import math
import textwrap
from ctypes import byref, c_bool, c_char_p, c_double, c_size_t, create_string_buffer
from dataclasses import dataclass
from pathlib import Path

import pytest

from support.harness import (
    CAM3, CS3, CT3, ERROR, FMI3_CASES, FMI3_IDS, INIT3, INST3, ME3, OK, SE3, STEP3, WARNING, Counter, Instance3, Scenario3,
    bits, describe_exit, first_difference, library3, reach3, restore_last_good, run_python, status_name, uints,
    write_report,
)

HERE = Path(__file__).resolve().parent  # the child interpreter imports this module from here

STEPS, INJECT_AT = 16, 6
RUN = "run"  # Step Mode, Clock Activation Mode or Continuous-Time Mode, after INJECT_AT steps
NAN, INF = math.nan, math.inf
BAD_NUMBERS = [("NaN", NAN), ("+Inf", INF), ("-Inf", -INF)]


@dataclass
class Case:
    label: str
    phase: str
    function: str  # the function the logged reason must name
    action: object  # inst -> status


def _doubles(n, value=0.0):
    return (c_double * max(1, n))(*[value] * n)


def _get(inst, vrs, n):
    return inst("fmi3GetFloat64", uints(vrs), len(vrs), _doubles(n), n)


def _set(inst, vrs, values, n=None):
    n = len(values) if n is None else n
    return inst("fmi3SetFloat64", uints(vrs), len(vrs), (c_double * max(1, len(values)))(*values), n)


def settable(lib, phase):
    """The Float64 variable the "valid variable, one bad thing" cases use in ``phase`` (or None)."""
    pool = lib.inputs + (lib.parameters if phase != RUN else lib.tunable)
    return pool[0] if pool else None


def pointer_and_reference_cases(lib, phase, add):
    out, var = lib.outputs[0], settable(lib, phase)
    unknown = lib.unknown_vr()
    add("GetFloat64(vr=NULL)", "fmi3GetFloat64", lambda i: i("fmi3GetFloat64", None, 1, _doubles(8), out.size))
    add("GetFloat64(values=NULL)", "fmi3GetFloat64",
        lambda i: i("fmi3GetFloat64", uints([out.vr]), 1, None, out.size))
    add("SetFloat64(vr=NULL)", "fmi3SetFloat64", lambda i: i("fmi3SetFloat64", None, 1, _doubles(8), 1))
    add("GetFloat64(unknown)", "fmi3GetFloat64", lambda i: _get(i, [unknown], 1))
    add("GetFloat64(0xFFFFFFFF)", "fmi3GetFloat64", lambda i: _get(i, [0xFFFFFFFF], 1))
    add("GetFloat64([output, unknown])", "fmi3GetFloat64", lambda i: _get(i, [out.vr, unknown], out.size + 1))
    add("SetFloat64(unknown)", "fmi3SetFloat64", lambda i: _set(i, [unknown], [0.0]))
    add("SetFloat64(output)", "fmi3SetFloat64", lambda i: _set(i, [out.vr], [0.0] * out.size))
    add("SetFloat64(time)", "fmi3SetFloat64", lambda i: _set(i, [0], [0.0]))
    for name, pool in (("Int32", lib.integers), ("Boolean", lib.booleans)):
        if pool:
            add(f"GetFloat64({name} variable)", "fmi3GetFloat64", lambda i, v=pool[0]: _get(i, [v.vr], v.size))
    add("GetInt32(Float64 variable)", "fmi3GetInt32", lambda i: i.get("Int32", [out.vr], out.size)[0])
    add("GetBoolean(Float64 variable)", "fmi3GetBoolean", lambda i: i.get("Boolean", [out.vr], out.size)[0])
    if var is not None:
        add("SetFloat64(values=NULL)", "fmi3SetFloat64",
            lambda i: i("fmi3SetFloat64", uints([var.vr]), 1, None, var.size))
        add("SetFloat64([settable, unknown])", "fmi3SetFloat64",
            lambda i: _set(i, [var.vr, unknown], list(var.start or [0.0] * var.size) + [0.0]))
        add("SetFloat64([settable, output])", "fmi3SetFloat64",
            lambda i: _set(i, [var.vr, out.vr], list(var.start or [0.0] * var.size) + [0.0] * out.size))
    if lib.sample_clock is not None:
        add("SetFloat64(clock)", "fmi3SetFloat64", lambda i: _set(i, [lib.sample_clock.vr], [1.0]))
        add("GetFloat64(clock)", "fmi3GetFloat64", lambda i: _get(i, [lib.sample_clock.vr], 1))


def array_length_cases(lib, phase, add):
    """nValues that does not match the arrays' sizes (too few, too many, none)."""
    arrays = [v for v in lib.outputs if v.size > 1][:1]
    for v in arrays:
        for label, n in (("n-1", v.size - 1), ("n+1", v.size + 1), ("0", 0)):
            add(f"GetFloat64({v.name}, nValues={label})", "fmi3GetFloat64", lambda i, v=v, n=n: _get(i, [v.vr], n))
    var = settable(lib, phase)
    if var is not None:
        start = list(var.start or [0.0] * var.size)
        for label, values in (("n-1", start[:-1]), ("n+1", start + [0.0])):
            add(f"SetFloat64({var.name}, nValues={label})", "fmi3SetFloat64",
                lambda i, vals=values: _set(i, [var.vr], vals))


def value_cases(lib, phase, add):
    """Non-finite values, values out of [min, max], a fixed parameter after initialization."""
    var = settable(lib, phase)
    if var is not None:
        for label, x in BAD_NUMBERS:
            add(f"SetFloat64({var.name} = {label})", "fmi3SetFloat64",
                lambda i, x=x: _set(i, [var.vr], [x] + list(var.start or [0.0] * var.size)[1:]))
    bounded = [v for v in (lib.parameters if phase != RUN else lib.tunable) if math.isfinite(v.max)][:2]
    for v in bounded:
        add(f"SetFloat64({v.name} above max)", "fmi3SetFloat64",
            lambda i, v=v: _set(i, [v.vr], [v.max * 2 + 1] * v.size))
    if phase == RUN and lib.fixed:
        v = lib.fixed[0]
        add(f"SetFloat64(fixed {v.name} after initialization)", "fmi3SetFloat64",
            lambda i: _set(i, [v.vr], list(v.start)))


def state_and_logging_cases(lib, phase, add):
    garbage = create_string_buffer(bytes(range(256)) * 4)
    add("SetFMUState(NULL)", "fmi3SetFMUState", lambda i: i("fmi3SetFMUState", None))
    add("SetFMUState(garbage)", "fmi3SetFMUState", lambda i: i("fmi3SetFMUState", ctypes.addressof(garbage)))
    add("GetFMUState(slot=NULL)", "fmi3GetFMUState", lambda i: i("fmi3GetFMUState", None))
    add("SerializedFMUStateSize(garbage)", "fmi3SerializedFMUStateSize",
        lambda i: i("fmi3SerializedFMUStateSize", ctypes.addressof(garbage), byref(c_size_t())))
    add("SetDebugLogging(categories=NULL, n=1)", "fmi3SetDebugLogging",
        lambda i: i("fmi3SetDebugLogging", True, 1, None))
    add("SetDebugLogging(unknown category)", "fmi3SetDebugLogging",
        lambda i: i("fmi3SetDebugLogging", True, 1, (c_char_p * 1)(b"logNothingSuch")))


def experiment_cases(add):
    for label, start, stop in (("start=NaN", NAN, None), ("start=Inf", INF, None), ("stop<start", 1.0, 0.5),
                               ("stop=NaN", 0.0, NAN)):
        add(f"EnterInitializationMode({label})", "fmi3EnterInitializationMode",
            lambda i, a=start, b=stop: i.enter(a, b))


def do_step_cases(lib, sc, add):
    def at(offset, h=None):
        return lambda i: i.do_step(i.time + offset * sc.h, sc.h if h is None else h)

    add("DoStep(h=0)", "fmi3DoStep", at(0, 0.0))
    add("DoStep(h<0)", "fmi3DoStep", at(0, -sc.h))
    add("DoStep(h=NaN)", "fmi3DoStep", at(0, NAN))
    add("DoStep(t=time+h/2)", "fmi3DoStep", at(0.5))
    add("DoStep(t=time-h)", "fmi3DoStep", at(-1))
    add("DoStep(t=NaN)", "fmi3DoStep", lambda i: i.do_step(NAN, sc.h))
    add("DoStep(past stopTime)", "fmi3DoStep", lambda i: i.do_step(i.time, sc.stop))
    for k, name in enumerate(("eventHandlingNeeded", "terminateSimulation", "earlyReturn", "lastSuccessfulTime")):
        def null_flag(i, k=k):
            ptrs = [byref(c_bool()), byref(c_bool()), byref(c_bool()), byref(c_double())]
            ptrs[k] = None
            return i("fmi3DoStep", i.time, sc.h, True, *ptrs)
        add(f"DoStep({name}=NULL)", "fmi3DoStep", null_flag)


def activation_cases(lib, sc, add):
    T = lib.interval
    for label, offset in (("t+T/2", 0.5), ("next tick skipped", 1.0), ("previous tick again", -1.0),
                          ("t+1e-6 T", 1e-6)):
        add(f"ActivateModelPartition({label})", "fmi3ActivateModelPartition",
            lambda i, o=offset: i.activate(i.time + o * T))
    add("ActivateModelPartition(NaN)", "fmi3ActivateModelPartition", lambda i: i.activate(NAN))
    add("ActivateModelPartition(+Inf)", "fmi3ActivateModelPartition", lambda i: i.activate(INF))
    for label, vr in (("unknown clock", lib.unknown_vr()), ("a Float64 variable", lib.outputs[0].vr), ("time", 0)):
        add(f"ActivateModelPartition({label})", "fmi3ActivateModelPartition",
            lambda i, vr=vr: i.activate(i.time, clock_vr=vr))


def model_exchange_cases(lib, add):
    nx, nz = lib.n_states, lib.n_event_indicators
    for label, n in (("n-1", nx - 1), ("n+1", nx + 1), ("0", 0)):
        add(f"SetContinuousStates(n={label})", "fmi3SetContinuousStates",
            lambda i, n=n: i("fmi3SetContinuousStates", _doubles(max(n, nx)), n))
        add(f"GetContinuousStateDerivatives(n={label})", "fmi3GetContinuousStateDerivatives",
            lambda i, n=n: i("fmi3GetContinuousStateDerivatives", _doubles(max(n, nx)), n))
        add(f"GetEventIndicators(n={label})", "fmi3GetEventIndicators",
            lambda i, n=n: i("fmi3GetEventIndicators", _doubles(max(n, nz)), n))
    add("SetContinuousStates(NULL)", "fmi3SetContinuousStates", lambda i: i("fmi3SetContinuousStates", None, nx))
    add("GetContinuousStates(NULL)", "fmi3GetContinuousStates", lambda i: i("fmi3GetContinuousStates", None, nx))
    add("SetContinuousStates(NaN)", "fmi3SetContinuousStates",
        lambda i: i("fmi3SetContinuousStates", _doubles(nx, NAN), nx))
    add("SetTime(NaN)", "fmi3SetTime", lambda i: i.set_time(NAN))
    add("CompletedIntegratorStep(enterEventMode=NULL)", "fmi3CompletedIntegratorStep",
        lambda i: i("fmi3CompletedIntegratorStep", True, None, byref(c_bool())))
    der = lib.md.derivatives[0].variable
    unknown, known = der.valueReference, der.derivative.valueReference
    nk = lib.by_vr[known].size
    add("GetDirectionalDerivative(unknown vr)", "fmi3GetDirectionalDerivative",
        lambda i: i("fmi3GetDirectionalDerivative", uints([lib.unknown_vr()]), 1, uints([known]), 1,
                    _doubles(nk, 1.0), nk, _doubles(8), 1))
    add("GetDirectionalDerivative(nSeed wrong)", "fmi3GetDirectionalDerivative",
        lambda i: i("fmi3GetDirectionalDerivative", uints([unknown]), 1, uints([known]), 1,
                    _doubles(nk + 1, 1.0), nk + 1, _doubles(8), lib.by_vr[unknown].size))
    add("GetAdjointDerivative(seed=NULL)", "fmi3GetAdjointDerivative",
        lambda i: i("fmi3GetAdjointDerivative", uints([unknown]), 1, uints([known]), 1, None,
                    lib.by_vr[unknown].size, _doubles(8), nk))


def scenario(lib, interface):
    return Scenario3(lib, interface, steps=STEPS, stop=STEPS * (lib.interval or 1e-3))


@functools.lru_cache(maxsize=None)
def cases_for(stem, interface) -> tuple:
    lib = library3(stem)
    sc = scenario(lib, interface)
    cases = []
    for phase in (INST3, INIT3, RUN):
        def add(label, function, action, phase=phase):
            cases.append(Case(label, phase, function, action))
        pointer_and_reference_cases(lib, phase, add)
        array_length_cases(lib, phase, add)
        value_cases(lib, phase, add)
        state_and_logging_cases(lib, phase, add)
        if phase == INST3:
            experiment_cases(add)
        elif phase == RUN:
            {CS3: do_step_cases, SE3: activation_cases}.get(interface, lambda lib, sc, add: None)(lib, sc, add)
            if interface == ME3:
                model_exchange_cases(lib, add)
    return tuple(cases)


def run_case(lib, sc, reference, case, tally: Counter) -> list[str]:
    """The scenario with ``case`` injected in its phase; the problems found (none: as expected)."""
    problems = []
    inst = Instance3(lib, sc.interface, f"hostile-{lib.model}")

    def inject():
        # (in Initialization Mode after the inputs are set: a refused read must not compute the outputs either)
        before = inst.snapshot_bytes()
        mark = inst.mark()
        status = case.action(inst)
        logged = inst.errors_since(mark)
        named = [r for r in logged if case.function in r.text]
        ok = status == ERROR and bool(named)
        tally.add(ok, f"{lib.model} {sc.interface}: {case.label} in {case.phase}")
        if not ok:
            problems.append(f"{case.label} in {case.phase}: returned {status_name(status)}, "
                            f"log {[str(r) for r in logged]} (wanted an error naming {case.function})")
        if inst.snapshot_bytes() != before:
            problems.append(f"{case.label} in {case.phase}: the FMU state after the call differs from before it")
        restore_last_good(inst)  # out of Error, as the spec offers: the state taken there resumes

    try:
        if case.phase == INST3:
            inject()
        assert inst.enter(0.0, sc.stop) == OK, inst.log[-3:]
        sc.set_inputs(inst, 0.0)
        if case.phase == INIT3:
            inject()
        rows = [sc.initialize_rest(inst)]
        for k in range(sc.steps):
            if case.phase == RUN and k == INJECT_AT:
                inject()
            rows.append(sc.step(inst, k))
        diff = first_difference(rows, reference)
        if diff:
            problems.append(f"{case.label} in {case.phase}: the run after the call differs from the undisturbed "
                            f"run: {diff}")
    except AssertionError as e:
        problems.append(f"{case.label} in {case.phase}: {e}")
    finally:
        inst.free()
    return problems


def run_all_cases(stem, interface) -> dict:
    lib = library3(stem)
    sc = scenario(lib, interface)
    reference = sc.reference()
    tally = Counter()
    problems = [p for case in cases_for(stem, interface) for p in run_case(lib, sc, reference, case, tally)]
    return {"tried": tally.tried, "rejected": tally.rejected, "problems": problems}


# In a child interpreter: a crash (a NULL pointer followed) is reported with the case list, not suffered.
CHILD = textwrap.dedent("""
    import json, sys
    import test_fmi3_hostile_input as t
    print(json.dumps(t.run_all_cases(sys.argv[1], sys.argv[2])))
""")


@functools.lru_cache(maxsize=None)
def hostile_run(stem, interface):
    p = run_python(CHILD, stem, interface, timeout=300, cwd=HERE)
    assert p.returncode == 0 and p.stdout.strip(), f"{stem} {interface}: the cases crashed: {describe_exit(p)}"
    result = json.loads(p.stdout.strip().splitlines()[-1])
    tally = Counter()
    tally.tried, tally.rejected = result["tried"], result["rejected"]
    return tally, result["problems"]


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_hostile_calls_are_rejected_and_lose_nothing(stem, interface, fmu3_dir):
    tally, problems = hostile_run(stem, interface)
    assert not problems, f"{len(problems)} problems:\n" + "\n".join(problems[:25])
    assert tally.tried == len(cases_for(stem, interface)) and tally.rejected == tally.tried


def instantiate(lib, interface, **kw):
    inst = Instance3(lib, interface, must_succeed=False, **kw)
    return inst, (inst.c is not None and inst.c != 0)


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_instantiate_rejects_with_a_logged_reason(stem, interface, fmu3_dir, tmp_path):
    """A wrong, NULL or another model's token, a NULL or empty name: NULL with a logged reason; the valid
    arguments (also a NULL resource path, which the spec allows) give an instance."""
    lib = library3(stem)
    other = library3(next(s for s, _ in FMI3_CASES if library3(s).token != lib.token))
    bad = {"token {wrong}": {"token": "{wrong}"}, "token NULL": {"token": None}, "token empty": {"token": ""},
           "another model's token": {"token": other.token},
           "name NULL": {"name": None}, "name empty": {"name": ""}}
    problems = []
    for label, kw in bad.items():
        inst, made = instantiate(lib, interface, **kw)
        if made or not [r for r in inst.log if r.status == ERROR]:
            problems.append(f"{label}: {'an instance' if made else 'NULL without a logged reason'}")
        inst.free()
    for label, kw in {"valid": {}, "resource NULL": {"resource": None}}.items():
        inst, made = instantiate(lib, interface, **kw)
        if not made:
            problems.append(f"{label}: NULL ({[str(r) for r in inst.log]})")
        inst.free()
    assert not problems, problems


def refusal_problems(lib, interface, make) -> list[str]:
    """``make(inst)`` must be refused with fmi3Error and a logged reason (NULL for an instantiation)."""
    inst, made = instantiate(lib, interface, **make) if isinstance(make, dict) else (None, None)
    try:
        if inst is not None:
            return [] if not made and [r for r in inst.log if r.status == ERROR] else [f"{make}: accepted"]
        inst = Instance3(lib, interface, "probe")
        mark = inst.mark()
        status = make(inst)
        ok = status == ERROR and bool(inst.errors_since(mark))
        return [] if ok else [f"returned {status_name(status)}: {[str(r) for r in inst.since(mark)]}"]
    finally:
        inst.free()


RUNNING3 = {CS3: STEP3, ME3: CT3, SE3: CAM3}


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_a_resource_path_the_fmu_never_reads_is_accepted(stem, interface, fmu3_dir, tmp_path):
    """The FMUs read no resources: a resourcePath that does not exist or is a file is accepted (as by
    FMI 2.0) with one warning that it is ignored, no error, and the instance runs as with the package's."""
    lib = library3(stem)
    runs = {}
    for label, resource in {"package's": "default", "missing": str(tmp_path / "nowhere") + "/",
                            "a file": str(lib.path)}.items():
        inst = reach3(lib, interface, RUNNING3[interface], resource=resource, logging_on=True)
        try:
            not_ok = [r for r in inst.log if r.status != OK]
            expected = [] if label == "package's" else [WARNING]
            assert [r.status for r in not_ok] == expected, f"resourcePath {label}: {[str(r) for r in not_ok]}"
            assert all("resourcePath" in r.text and "ignored" in r.text for r in not_ok), [str(r) for r in not_ok]
            runs[label] = bits(inst.outputs())
        finally:
            inst.free()
    assert runs["missing"] == runs["a file"] == runs["package's"]


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_a_tolerance_that_is_not_a_positive_number_is_refused(stem, interface, fmu3_dir):
    """toleranceDefined = true with a NaN, infinite, zero or negative tolerance: fmi3Error with a reason,
    nothing changed (the FMU-state check of the hostile cases), and a valid tolerance is accepted."""
    lib = library3(stem)
    problems = []
    for tolerance in (NAN, INF, 0.0, -1.0):
        problems += refusal_problems(lib, interface, lambda i, t=tolerance: i.enter(0.0, None, t))
        inst = Instance3(lib, interface, "tolerance")
        before = inst.snapshot_bytes()
        inst.enter(0.0, None, tolerance)
        if inst.snapshot_bytes() != before:
            problems.append(f"tolerance {tolerance}: the FMU state changed")
        inst.free()
    with Instance3(lib, interface, "tolerance") as inst:
        if inst.enter(0.0, None, 1e-6) != OK:
            problems.append(f"tolerance 1e-6 refused: {[str(r) for r in inst.log]}")
    assert not problems, problems


@pytest.mark.parametrize("stem", sorted({s for s, _ in FMI3_CASES}))
def test_interfaces_a_package_does_not_declare_are_refused(stem, fmu3_dir):
    """fmi3InstantiateModelExchange/ScheduledExecution of a model that has no such interface: NULL with
    a reason (the binary knows its model; Co-Simulation every model has)."""
    lib = library3(stem)
    problems = []
    for interface in (ME3, SE3):
        has = any(library3(s).token == lib.token and i == interface for s, i in FMI3_CASES)
        inst, made = instantiate(lib, interface)
        if made != has or (not made and not [r for r in inst.log if r.status == ERROR]):
            problems.append(f"{interface}: {'made' if made else 'refused'} (declared: {has}); "
                            f"{[str(r) for r in inst.log]}")
        inst.free()
    assert not problems, problems


def test_report_counts_every_case(fmu3_dir):
    """target/fmi-conformance/fmi3_hostile_input.json: cases per interface, per phase, as run."""
    data = {}
    for stem, interface in FMI3_CASES:
        tally, problems = hostile_run(stem, interface)
        phases = {p: sum(c.phase == p for c in cases_for(stem, interface)) for p in (INST3, INIT3, RUN)}
        data[f"{stem}/{interface}"] = {"cases": tally.tried, "rejected_as_expected": tally.rejected,
                                       "by_phase": phases, "problems": problems[:10]}
    write_report("fmi3_hostile_input", data)
    assert all(d["cases"] == d["rejected_as_expected"] == sum(d["by_phase"].values()) for d in data.values()), data
