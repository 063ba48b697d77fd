"""The FMI 3.0 state machines of Co-Simulation, Model Exchange and Scheduled Execution, complete: every
fmi3 function that takes an instance, in every state an instance of each package can be driven into.

The table is support.fmi_spec's SPEC_ALLOWED3 (written from the FMI 3.0.2 text, not from our Rust code),
and UNSUPPORTED3 the functions of capabilities declared false. For each (function, state), on a fresh
instance brought into that state (support.harness.reach3):
- allowed (and supported) -> OK or Warning, no error logged, and the state afterwards is the one the
  spec's transition gives (checked by the call only that state accepts, harness.in_state3);
- forbidden or unsupported -> fmi3Error, a logged reason naming the function, and nothing lost: the
  same serialized FMU state as before the call; the instance in Error refuses to go on (the spec: "the
  simulation must not be continued") until that FMU state, the last good one, is set again
  (fmi3SetFMUState, as the spec offers), and then it goes on in the state the call found it in.
Tallies: target/fmi-conformance/fmi3_state_machine.json.
"""

from __future__ import annotations

import ctypes
import functools
from ctypes import byref, c_bool, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p, create_string_buffer
from pathlib import Path
from xml.etree import ElementTree

import pytest

from support.harness import (
    AFTER_INIT3, CLASS_FUNCTIONS3, CS3, CT3, ERROR, EVENT3, FMI3_CASES, FMI3_IDS, INIT3, INST3, ME3, OK,
    PROTOTYPES3, REACHABLE3, SE3, SPEC_ALLOWED3, STEP3, STEP3_H, TERM3, UNSUPPORTED3, WARNING, Counter,
    in_state3, library3, reach3, restore_last_good, status_name, uints, write_report,
)

UNUSED_TYPES = ("Float32", "Int8", "UInt8", "Int16", "UInt16", "UInt32", "Int64", "UInt64")


class Probe:
    """One call of ``function`` with arguments that are valid where the spec allows it (``allowed``
    narrows the table for a variable whose rules are finer, e.g. a fixed parameter); ``next_state``
    maps the state before an accepted call to the state after it (None: unchanged)."""

    def __init__(self, label, function, call, next_state=None, allowed=None):
        self.label, self.function, self.call = label, function, call
        self.next_state, self.allowed = next_state, allowed

    def expected_accept(self, interface, state) -> bool:
        if self.function in UNSUPPORTED3[interface] or state not in SPEC_ALLOWED3[interface][self.function]:
            return False
        return self.allowed is None or state in self.allowed

    def __repr__(self):
        return self.label


def _out(ctype, n=8):
    return (ctype * n)()


def _settable(lib, state):
    """Float64 value references and values that may be set in ``state``: parameters at their start
    before initialization ends, afterwards the inputs (or tunable parameters, or none; in
    Continuous-Time Mode only continuous inputs)."""
    if state in (INST3, INIT3):
        chosen = lib.parameters[:1]
    elif state == CT3:
        chosen = [v for v in lib.inputs if v.variability == "continuous"][:1]
    else:
        chosen = lib.inputs[:1] or lib.tunable[:1]
    return [v.vr for v in chosen], [x for v in chosen for x in v.start]


def _typed_probes(lib):
    """Get/Set of the three types the FMUs use, and of every other type (refused: no such variable)."""
    P = Probe
    fixed = lib.fixed[0]
    out = [
        P("GetFloat64(parameter)", "fmi3GetFloat64", lambda i: i.get_float64([lib.parameters[0].vr])[0]),
        P("GetFloat64(empty)", "fmi3GetFloat64", lambda i: i("fmi3GetFloat64", uints([]), 0, _out(c_double), 0)),
        P("SetFloat64", "fmi3SetFloat64", lambda i: i.set_float64(*_settable(lib, i.state))),
        P("SetFloat64(fixed parameter)", "fmi3SetFloat64", lambda i: i.set_float64([fixed.vr], fixed.start),
          allowed={INST3, INIT3}),
    ]
    for type_, pool in (("Int32", lib.integers), ("Boolean", lib.booleans)):
        vrs = [v.vr for v in pool[:1]]
        out.append(P(f"Get{type_}", f"fmi3Get{type_}", lambda i, t=type_, vrs=vrs: i.get(t, vrs)[0]))
        if pool:  # the FMUs' Integer and Boolean variables are all fixed parameters
            start = list(pool[0].start)
            out.append(P(f"Set{type_}(fixed parameter)", f"fmi3Set{type_}",
                         lambda i, t=type_, vrs=vrs, s=start: i.set(t, vrs, s), allowed={INST3, INIT3}))
        else:
            out.append(P(f"Set{type_}(empty)", f"fmi3Set{type_}", lambda i, t=type_: i.set(t, [], [])))
    a_float = lib.parameters[0].vr
    for type_ in UNUSED_TYPES:
        out.append(P(f"Get{type_}(Float64 variable)", f"fmi3Get{type_}", lambda i, t=type_: i.get(t, [a_float], 1)[0]))
        out.append(P(f"Set{type_}(Float64 variable)", f"fmi3Set{type_}", lambda i, t=type_: i.set(t, [a_float], [0])))
    out += [
        P("GetString(Float64 variable)", "fmi3GetString",
          lambda i: i("fmi3GetString", uints([a_float]), 1, _out(c_char_p), 1)),
        P("SetString(Float64 variable)", "fmi3SetString",
          lambda i: i("fmi3SetString", uints([a_float]), 1, (c_char_p * 1)(b"x"), 1)),
        P("GetBinary(Float64 variable)", "fmi3GetBinary",
          lambda i: i("fmi3GetBinary", uints([a_float]), 1, _out(c_size_t), _out(c_void_p), 1)),
        P("SetBinary(Float64 variable)", "fmi3SetBinary",
          lambda i: i("fmi3SetBinary", uints([a_float]), 1, (c_size_t * 1)(1), (c_void_p * 1)(
              ctypes.addressof(create_string_buffer(1))), 1)),
    ]
    return out


def _state_probes():
    """The six FMU-state functions; each prepares its own handle or bytes (allowed in every state)."""
    P = Probe

    def with_state(f):
        def call(i):
            status, handle = i.get_state()
            assert status == OK, i.log[-3:]
            i.scratch = handle
            return f(i, handle)
        return call

    def serialize(i, h):
        size = c_size_t()
        assert i("fmi3SerializedFMUStateSize", h, byref(size)) == OK
        return i("fmi3SerializeFMUState", h, create_string_buffer(size.value), size.value)

    def deserialize(i, h):
        data = i.serialize(h)[1]
        slot = c_void_p()
        status = i("fmi3DeserializeFMUState", create_string_buffer(data, len(data)), len(data), byref(slot))
        i.extra_handle = slot.value
        return status

    return [
        P("GetFMUState", "fmi3GetFMUState", with_state(lambda i, h: OK)),
        P("SetFMUState(own)", "fmi3SetFMUState", with_state(lambda i, h: i.set_state(h))),
        P("FreeFMUState", "fmi3FreeFMUState", with_state(lambda i, h: i.free_state(h)[0])),
        P("SerializedFMUStateSize", "fmi3SerializedFMUStateSize",
          with_state(lambda i, h: i("fmi3SerializedFMUStateSize", h, byref(c_size_t())))),
        P("SerializeFMUState", "fmi3SerializeFMUState", with_state(serialize)),
        P("DeserializeFMUState", "fmi3DeserializeFMUState", with_state(deserialize)),
    ]


def _life_cycle_probes(interface):
    P = Probe
    return [
        P("SetDebugLogging(all)", "fmi3SetDebugLogging", lambda i: i("fmi3SetDebugLogging", True, 0, None)),
        P("SetDebugLogging(logEvents)", "fmi3SetDebugLogging",
          lambda i: i("fmi3SetDebugLogging", True, 1, (c_char_p * 1)(b"logEvents"))),
        P("EnterInitializationMode", "fmi3EnterInitializationMode", lambda i: i.enter(0.0, 1.0),
          next_state=lambda s: INIT3),
        P("ExitInitializationMode", "fmi3ExitInitializationMode", lambda i: i.exit(),
          next_state=lambda s: AFTER_INIT3[interface]),
        P("Terminate", "fmi3Terminate", lambda i: i.terminate(), next_state=lambda s: TERM3),
        P("Reset", "fmi3Reset", lambda i: i.reset(), next_state=lambda s: INST3),
        P("EnterEventMode", "fmi3EnterEventMode", lambda i: i.enter_event_mode(), next_state=lambda s: EVENT3),
        P("EnterConfigurationMode", "fmi3EnterConfigurationMode", lambda i: i("fmi3EnterConfigurationMode")),
        P("ExitConfigurationMode", "fmi3ExitConfigurationMode", lambda i: i("fmi3ExitConfigurationMode")),
        P("EvaluateDiscreteStates", "fmi3EvaluateDiscreteStates", lambda i: i("fmi3EvaluateDiscreteStates")),
        P("UpdateDiscreteStates", "fmi3UpdateDiscreteStates", lambda i: i.update_discrete_states()[0]),
        P("EnterContinuousTimeMode", "fmi3EnterContinuousTimeMode", lambda i: i.enter_continuous_time_mode(),
          next_state=lambda s: CT3),
        P("EnterStepMode", "fmi3EnterStepMode", lambda i: i("fmi3EnterStepMode"), next_state=lambda s: STEP3),
    ]


def _step_probes(lib):
    P = Probe
    clock = lib.sample_clock.vr if lib.sample_clock else lib.parameters[0].vr  # no clock: a Float64 variable

    def do_step(i):
        status = i.do_step(i.time, STEP3_H)
        i.time += STEP3_H if status == OK else 0.0
        return status

    def activate(i):
        status = i.activate(i.time, clock_vr=clock)
        i.time += lib.interval if status == OK else 0.0
        return status

    q = (c_int * 1)()
    return [
        P("DoStep", "fmi3DoStep", do_step),
        P("ActivateModelPartition", "fmi3ActivateModelPartition", activate),
        P("GetOutputDerivatives(order 1)", "fmi3GetOutputDerivatives",
          lambda i: i("fmi3GetOutputDerivatives", uints(lib.output_vrs[:1]), 1, (c_int * 1)(1), _out(c_double),
                      lib.size(lib.output_vrs[:1]))),
        P("GetClock", "fmi3GetClock", lambda i: i("fmi3GetClock", uints([clock]), 1, _out(c_bool))),
        P("SetClock", "fmi3SetClock", lambda i: i("fmi3SetClock", uints([clock]), 1, (c_bool * 1)(True))),
        P("GetIntervalDecimal", "fmi3GetIntervalDecimal",
          lambda i: i("fmi3GetIntervalDecimal", uints([clock]), 1, _out(c_double), q)),
        P("GetIntervalFraction", "fmi3GetIntervalFraction",
          lambda i: i("fmi3GetIntervalFraction", uints([clock]), 1, _out(ctypes.c_uint64), _out(ctypes.c_uint64), q)),
        P("GetShiftDecimal", "fmi3GetShiftDecimal",
          lambda i: i("fmi3GetShiftDecimal", uints([clock]), 1, _out(c_double))),
        P("GetShiftFraction", "fmi3GetShiftFraction",
          lambda i: i("fmi3GetShiftFraction", uints([clock]), 1, _out(ctypes.c_uint64), _out(ctypes.c_uint64))),
        P("SetIntervalDecimal", "fmi3SetIntervalDecimal",
          lambda i: i("fmi3SetIntervalDecimal", uints([clock]), 1, (c_double * 1)(lib.interval or 1e-3))),
        P("SetIntervalFraction", "fmi3SetIntervalFraction",
          lambda i: i("fmi3SetIntervalFraction", uints([clock]), 1, (ctypes.c_uint64 * 1)(1),
                      (ctypes.c_uint64 * 1)(1000))),
        P("SetShiftDecimal", "fmi3SetShiftDecimal",
          lambda i: i("fmi3SetShiftDecimal", uints([clock]), 1, (c_double * 1)())),
        P("SetShiftFraction", "fmi3SetShiftFraction",
          lambda i: i("fmi3SetShiftFraction", uints([clock]), 1, (ctypes.c_uint64 * 1)(), (ctypes.c_uint64 * 1)(1))),
    ]


def _derivative_vrs(lib):
    """(unknown, known): a state derivative and its state (ME), or an output and a parameter."""
    if lib.md.modelExchange is not None and lib.md.derivatives:
        der = lib.md.derivatives[0].variable
        return der.valueReference, der.derivative.valueReference
    return lib.output_vrs[0], lib.parameters[0].vr


def _model_exchange_probes(lib):
    P = Probe
    nx = lib.n_states
    unknown, known = _derivative_vrs(lib)
    nu, nk = lib.by_vr[unknown].size, lib.by_vr[known].size

    def set_states(i):
        status, x = i.continuous_states()
        return i.set_continuous_states(x if status == OK else [0.0] * nx)

    return [
        P("SetTime", "fmi3SetTime", lambda i: i.set_time(i.time + 1e-4)),
        P("SetContinuousStates", "fmi3SetContinuousStates", set_states),
        P("GetContinuousStates", "fmi3GetContinuousStates", lambda i: i.continuous_states()[0]),
        P("GetContinuousStateDerivatives", "fmi3GetContinuousStateDerivatives", lambda i: i.derivatives()[0]),
        P("GetEventIndicators", "fmi3GetEventIndicators", lambda i: i.event_indicators()[0]),
        P("GetNominalsOfContinuousStates", "fmi3GetNominalsOfContinuousStates",
          lambda i: i("fmi3GetNominalsOfContinuousStates", _out(c_double), nx)),
        P("GetNumberOfEventIndicators", "fmi3GetNumberOfEventIndicators",
          lambda i: i("fmi3GetNumberOfEventIndicators", byref(c_size_t()))),
        P("GetNumberOfContinuousStates", "fmi3GetNumberOfContinuousStates",
          lambda i: i("fmi3GetNumberOfContinuousStates", byref(c_size_t()))),
        P("CompletedIntegratorStep", "fmi3CompletedIntegratorStep", lambda i: i.completed_integrator_step()[0]),
        P("GetDirectionalDerivative", "fmi3GetDirectionalDerivative",
          lambda i: i("fmi3GetDirectionalDerivative", uints([unknown]), 1, uints([known]), 1,
                      (c_double * nk)(*[1.0] * nk), nk, _out(c_double), nu)),
        P("GetAdjointDerivative", "fmi3GetAdjointDerivative",
          lambda i: i("fmi3GetAdjointDerivative", uints([unknown]), 1, uints([known]), 1,
                      (c_double * nu)(*[1.0] * nu), nu, _out(c_double), nk)),
        P("GetNumberOfVariableDependencies", "fmi3GetNumberOfVariableDependencies",
          lambda i: i("fmi3GetNumberOfVariableDependencies", unknown, byref(c_size_t()))),
        P("GetVariableDependencies", "fmi3GetVariableDependencies",
          lambda i: i("fmi3GetVariableDependencies", unknown, _out(c_size_t), _out(c_uint), _out(c_size_t),
                      _out(c_int), 1)),
    ]


@functools.lru_cache(maxsize=None)
def probes(stem, interface):
    lib = library3(stem)
    return (_life_cycle_probes(interface) + _typed_probes(lib) + _state_probes() + _step_probes(lib)
            + _model_exchange_probes(lib))


def test_the_probes_cover_every_function():
    """Every fmi3 function that takes an instance has a probe (fmi3FreeInstance: its own test)."""
    functions = {p.function for p in probes(*FMI3_CASES[0])}
    assert functions == set(PROTOTYPES3) - CLASS_FUNCTIONS3 - {"fmi3FreeInstance"}


def run_cell(stem, interface, state, probe, tally):
    lib = library3(stem)
    inst = reach3(lib, interface, state)
    inst.state = state
    try:
        before = inst.snapshot_bytes()
        mark = inst.mark()
        status = probe.call(inst)
        what = f"{stem} {interface} {state}: {probe.label} -> {status_name(status)}"
        errors = inst.errors_since(mark)
        if probe.expected_accept(interface, state):
            after = probe.next_state(state) if probe.next_state else state
            ok = status in (OK, WARNING) and not errors and in_state3(inst, after)
            tally["legal"].add(ok, f"{what}; errors {[str(e) for e in errors]}; expected accepted, then {after}")
            return
        named = [e for e in errors if probe.function in e.text]
        unchanged = inst.snapshot_bytes() == before
        # in Error the instance refuses to go on (a call of its last state that Error forbids) ...
        halted = state == TERM3 or not in_state3(inst, state)
        # ... until the FMU state taken there, the last good one, is set: then it goes on from there
        restore_last_good(inst)
        resumed = in_state3(inst, state)
        ok = status == ERROR and bool(named) and unchanged and halted and resumed
        tally["illegal"].add(ok, f"{what}; logged {[str(e) for e in errors]}; same FMU state: {unchanged}; "
                                 f"halted in Error: {halted}; resumed in {state}: {resumed}")
    finally:
        inst.free()


@functools.lru_cache(maxsize=None)
def cells(stem, interface):
    tally = {"legal": Counter(), "illegal": Counter()}
    for state in REACHABLE3[interface]:
        for probe in probes(stem, interface):
            run_cell(stem, interface, state, probe, tally)
    return tally


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_every_function_in_every_state(stem, interface, fmu3_dir):
    tally = cells(stem, interface)
    failures = tally["legal"].failures + tally["illegal"].failures
    assert not failures, f"{len(failures)} cells failed:\n" + "\n".join(failures[:25])
    assert tally["legal"].tried and tally["illegal"].tried


@pytest.mark.parametrize("stem", [s for s, i in FMI3_CASES if i == SE3])
def test_fraction_functions_of_a_clock_without_supports_fraction_are_refused(stem, fmu3_dir):
    """The clock declares no supportsFraction: fmi3GetIntervalFraction and fmi3GetShiftFraction on it are
    fmi3Error with the reason, in Initialization Mode (where the Decimal variants are allowed) too."""
    lib = library3(stem)
    declared = [c.get("supportsFraction", "false") for c in
                ElementTree.parse(Path(lib.unzipdir, "modelDescription.xml")).getroot().iter("Clock")]
    assert declared == ["false"], declared
    clock, u64 = uints([lib.sample_clock.vr]), ctypes.c_uint64
    calls = {"fmi3GetIntervalFraction": lambda i: i("fmi3GetIntervalFraction", clock, 1, _out(u64), _out(u64),
                                                    (c_int * 1)()),
             "fmi3GetShiftFraction": lambda i: i("fmi3GetShiftFraction", clock, 1, _out(u64), _out(u64))}
    for function, call in calls.items():
        inst = reach3(lib, SE3, INIT3)
        try:
            mark = inst.mark()
            assert call(inst) == ERROR
            reasons = [r.text for r in inst.errors_since(mark)]
            assert any(function in text and "does not support fractions (supportsFraction is false)" in text
                       for text in reasons), reasons
        finally:
            inst.free()


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_the_package_declares_that_interface(stem, interface, fmu3_dir):
    """The interface types of each package are the contract's (so the cases above are all there are)."""
    lib = library3(stem)
    expected = [i for s, i in FMI3_CASES if s == stem]
    assert list(lib.interfaces) == sorted(expected, key=[CS3, ME3, SE3].index)


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_free_instance_in_every_state(stem, interface, fmu3_dir):
    """fmi3FreeInstance is allowed everywhere (memory: test_fmi3_memory.py under valgrind)."""
    lib = library3(stem)
    for state in REACHABLE3[interface]:
        inst = reach3(lib, interface, state)
        status, handle = inst.get_state()  # an FMU state the importer forgets: freed with the instance
        assert status == OK
        inst.free()
    lib.fn["fmi3FreeInstance"](None)  # "If a NULL pointer is provided ... the call is ignored"


@pytest.mark.parametrize("stem", sorted({s for s, _ in FMI3_CASES}))
def test_null_and_garbage_instances_are_refused(stem, fmu3_dir):
    """Every function called with a NULL (or garbage) instance returns fmi3Error and does not crash."""
    lib = library3(stem)
    garbage = create_string_buffer(bytes(range(256)) * 4)
    refused = []
    for name, (_restype, argtypes) in sorted(PROTOTYPES3.items()):
        if name in CLASS_FUNCTIONS3 or name == "fmi3FreeInstance":
            continue
        args = tuple(0.0 if t is c_double else None if t in (c_void_p, c_char_p) else 0 for t in argtypes[1:])
        for instance in (None, ctypes.addressof(garbage)):
            status = lib.fn[name](instance, *args)
            if status != ERROR:
                refused.append(f"{name}({'NULL' if instance is None else 'garbage'}) -> {status}")
    assert not refused, refused


def test_get_version_is_3(fmu3_dir):
    for stem in sorted({s for s, _ in FMI3_CASES}):
        assert library3(stem).fn["fmi3GetVersion"]().startswith(b"3.0"), stem


def test_report_counts_every_cell(fmu3_dir):
    """target/fmi-conformance/fmi3_state_machine.json: the tallies of every (package, interface)."""
    data = {}
    for stem, interface in FMI3_CASES:
        tally = cells(stem, interface)
        data[f"{stem}/{interface}"] = {
            kind: {"tried": c.tried, "as_expected": c.rejected, "failures": c.failures[:10]}
            for kind, c in tally.items()}
        data[f"{stem}/{interface}"]["states"] = list(REACHABLE3[interface])
        data[f"{stem}/{interface}"]["probes"] = len(probes(stem, interface))
    write_report("fmi3_state_machine", data)
    for key, d in data.items():
        assert d["legal"]["tried"] + d["illegal"]["tried"] == d["probes"] * len(d["states"]), key


def read_clock(stem):
    """(status, interval, qualifier, status, shift) of the sample clock in Initialization Mode."""
    lib = library3(stem)
    inst = reach3(lib, SE3, INIT3)
    try:
        interval, qualifier, shift = (c_double * 1)(), (c_int * 1)(), (c_double * 1)(-1.0)
        clock = uints([lib.sample_clock.vr])
        st_interval = inst("fmi3GetIntervalDecimal", clock, 1, interval, qualifier)
        st_shift = inst("fmi3GetShiftDecimal", clock, 1, shift)
        return st_interval, interval[0], qualifier[0], st_shift, shift[0]
    finally:
        inst.free()


@pytest.mark.parametrize("stem", [s for s, i in FMI3_CASES if i == SE3])
def test_the_clock_interval_and_shift_are_the_declared_ones(stem, fmu3_dir):
    """A constant clock's interval and shift, read in Initialization Mode, are those of the XML."""
    st_interval, interval, _qualifier, st_shift, shift = read_clock(stem)
    assert (st_interval, st_shift) == (OK, OK)
    assert interval == library3(stem).interval and shift == 0.0


@pytest.mark.parametrize("stem", [s for s, i in FMI3_CASES if i == SE3])
def test_the_first_interval_read_is_qualified_changed(stem, fmu3_dir):
    assert read_clock(stem)[2] == 2  # fmi3IntervalChanged
