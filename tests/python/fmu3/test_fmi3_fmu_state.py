"""FMU state through the FMI 3.0 C ABI, for every interface of every package: fmi3Get/Set/FreeFMUState
and fmi3(De)SerializeFMUState.

- Round trips continue bitwise identically: serialize, step, deserialize, step again -> the same bits,
  in the same instance and in a fresh one.
- States taken in every phase (Instantiated, Initialization Mode, mid-run, Terminated) resume in that
  phase, restored into an instance that is elsewhere.
- Deserializing truncated, extended, random, bit-flipped or another package's bytes returns fmi3Error
  with a logged reason, leaves the handle slot untouched and the instance as it was (the same serialized
  state; set again, the run continues with the bits of an undisturbed one).
The corruptions do not depend on the byte layout. Counts: target/fmi-conformance/fmi3_fmu_state.json.
"""

from __future__ import annotations

import functools
import random
from ctypes import byref, c_void_p, create_string_buffer

import pytest

from support.harness import (
    ERROR, FMI3_CASES, FMI3_IDS, OK, REACHABLE3, Counter, Instance3, Scenario3,
    first_difference, in_state3, library3, reach3, restore_last_good, write_report,
)

K, M = 20, 30  # steps before the snapshot, steps after it
RANDOM_CASES = 60


def scenario(lib, interface):
    return Scenario3(lib, interface, steps=K + M)


def after_k_steps(lib, interface):
    """(scenario, instance after K steps, the undisturbed outputs after steps K..K+M-1)."""
    sc = scenario(lib, interface)
    reference = sc.reference()
    inst = Instance3(lib, interface, "state")
    sc.initialize(inst)
    sc.run(inst, 0, K)
    return sc, inst, reference[K + 1:]


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_serialize_step_deserialize_step_gives_the_same_bits(stem, interface, fmu3_dir):
    lib = library3(stem)
    sc, inst, expected = after_k_steps(lib, interface)
    try:
        data = inst.snapshot_bytes()
        status, handle = inst.get_state()
        assert status == OK
        first = sc.run(inst, K, K + M)
        inst.restore_bytes(data)
        second = sc.run(inst, K, K + M)
        assert inst.set_state(handle) == OK, inst.log[-3:]
        third = sc.run(inst, K, K + M)
        assert inst.free_state(handle) == (OK, None)
        for label, rows in (("first", first), ("after deserializing", second), ("after fmi3SetFMUState", third)):
            assert first_difference(rows, expected) is None, f"{label}: {first_difference(rows, expected)}"
    finally:
        inst.free()


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_restore_in_a_fresh_instance(stem, interface, fmu3_dir):
    lib = library3(stem)
    sc, inst, expected = after_k_steps(lib, interface)
    data = inst.snapshot_bytes()
    inst.free()
    with Instance3(lib, interface, "fresh") as fresh:
        fresh.restore_bytes(data)
        fresh.time = sc.t(K)
        rows = sc.run(fresh, K, K + M)
    assert first_difference(rows, expected) is None, first_difference(rows, expected)


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_states_of_every_phase_resume_there(stem, interface, fmu3_dir):
    """A state taken in each reachable state, restored into an instance in each other one, resumes there."""
    lib = library3(stem)
    states = REACHABLE3[interface]
    problems = []
    for taken in states:
        src = reach3(lib, interface, taken, "source")
        data, time = src.snapshot_bytes(), src.time
        src.free()
        for target in states:
            tgt = reach3(lib, interface, target, "target")
            tgt.restore_bytes(data)
            tgt.time = time
            if not in_state3(tgt, taken):
                problems.append(f"a state taken in {taken}, restored in {target}: not in {taken}; {tgt.log[-3:]}")
            tgt.free()
    assert not problems, problems


def corruptions(data: bytes, rng: random.Random):
    """(bytes, what): truncated to every length, extended, random of every plausible length and of the
    right one, every single bit flipped."""
    for n in range(len(data)):
        yield data[:n], f"truncated to {n} bytes"
    yield data + b"\0", "one byte appended"
    yield data + data, "twice the bytes"
    for n in list(range(1, 32)) + [len(data)] * RANDOM_CASES:
        yield bytes(rng.getrandbits(8) for _ in range(n)), f"{n} random bytes"
    for i in range(len(data) * 8):
        b = bytearray(data)
        b[i // 8] ^= 1 << (i % 8)
        yield bytes(b), f"bit {i} flipped"


def foreign_bytes(stem, interface):
    """The states of the other models (same interface type where they have it, else Co-Simulation)."""
    own = library3(stem).token
    for other_stem, other_interface in FMI3_CASES:
        other = library3(other_stem)
        if other.token == own or (other_interface != interface and (other_stem, interface) in FMI3_CASES):
            continue
        with Instance3(other, other_interface, "other") as o:
            Scenario3(other, other_interface, steps=3).full(o)
            yield o.snapshot_bytes(), f"{other_stem} {other_interface}'s bytes"


def expect_rejected(inst, data, what, tally: Counter):
    mark = inst.mark()
    slot = c_void_p(None)
    buf = create_string_buffer(data, len(data)) if data else create_string_buffer(1)
    status = inst("fmi3DeserializeFMUState", buf, len(data), byref(slot))
    logged = [r for r in inst.errors_since(mark) if "fmi3DeserializeFMUState" in r.text]
    ok = status == ERROR and bool(logged) and slot.value is None
    tally.add(ok, f"{inst.lib.model}: {what}")
    if slot.value:
        inst.free_state(slot.value)
    return None if ok else f"{what}: status {status}, slot {slot.value}, log {[str(r) for r in logged]}"


@functools.lru_cache(maxsize=None)
def corrupt_deserializations(stem, interface):
    lib = library3(stem)
    sc, inst, expected = after_k_steps(lib, interface)
    tally, problems = Counter(), []
    try:
        data = inst.snapshot_bytes()
        cases = list(corruptions(data, random.Random(7))) + list(foreign_bytes(stem, interface))
        for bad, what in cases:
            problem = expect_rejected(inst, bad, what, tally)
            if problem:
                problems.append(problem)
        if inst.snapshot_bytes() != data:
            problems.append("the instance's state changed over the rejected deserializations")
        restore_last_good(inst)  # out of Error: the state taken there is the one before the first refusal
        diff = first_difference(sc.run(inst, K, K + M), expected)
        if diff:
            problems.append(f"the run after the rejected deserializations differs: {diff}")
    finally:
        inst.free()
    return tally, problems, len(data)


@pytest.mark.parametrize("stem,interface", FMI3_CASES, ids=FMI3_IDS)
def test_corrupt_bytes_are_refused_and_change_nothing(stem, interface, fmu3_dir):
    tally, problems, _size = corrupt_deserializations(stem, interface)
    assert not problems, f"{len(problems)} problems:\n" + "\n".join(problems[:20])
    assert tally.tried > 0 and tally.rejected == tally.tried


def test_report_counts_every_corruption(fmu3_dir):
    """target/fmi-conformance/fmi3_fmu_state.json: corruptions tried and refused, per interface."""
    data = {}
    for stem, interface in FMI3_CASES:
        tally, problems, size = corrupt_deserializations(stem, interface)
        data[f"{stem}/{interface}"] = {"serialized_bytes": size, "corruptions": tally.tried,
                                       "refused": tally.rejected, "problems": problems[:10]}
    write_report("fmi3_fmu_state", data)
    assert all(d["corruptions"] == d["refused"] > 0 for d in data.values()), data

