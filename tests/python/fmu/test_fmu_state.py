"""FMU state through the C ABI: fmi2Get/Set/FreeFMUstate and fmi2(De)SerializeFMUstate.

- Round trips continue bitwise identically: in the same instance, in a fresh instance, and in a
  fresh instance in another process (bytes through a file, both directions).
- States taken in every phase (Instantiated, Initialization Mode, stepComplete, Terminated) resume
  in that phase, also in an instance that is elsewhere (Terminated, Error, ...).
- Deserializing truncated, zero-length, extended, random, bit-flipped or another FMU's bytes, and
  bytes with a valid checksum but impossible content, returns fmi2Error with a logged reason,
  leaves the handle slot untouched and the instance's state as it was.
The byte layout used for the targeted corruptions is the one documented in src/fmi/fmu_state.rs.
"""

from __future__ import annotations

import functools
import random
import struct
import textwrap
from ctypes import byref, c_void_p, create_string_buffer
from pathlib import Path

import numpy as np
import pytest

from support.harness import (ERR, ERROR, INIT, INST, MODELS, OK, SC, TERM, Counter, Instance, Scenario, bits,
                            classify, describe_exit, first_difference, library, rechecksum, reach, run_python,
                            write_report)

K = 40  # steps before the snapshot
M = 60  # steps after it
HEADER = 8 + 4 + 8 + 4
HERE = Path(__file__).resolve().parent  # the child interpreter imports this module from here


def scenario(lib):
    return Scenario(lib, h=1e-3, steps=K + M, variant=2, stop=1.0)


def prefix_and_rest(lib):
    """A run: (instance after K steps, the outputs of steps K..K+M in an undisturbed run)."""
    sc = scenario(lib)
    ref = sc.reference()
    inst = Instance(lib, "state")
    sc.initialize(inst)
    sc.run(inst, 0, K)
    return sc, inst, ref[K + 1:]


@pytest.mark.parametrize("model", MODELS)
def test_get_set_free_continues_bitwise(model):
    lib = library(model)
    sc, inst, rest = prefix_and_rest(lib)
    try:
        status, s = inst.get_state()
        assert status == OK and s
        for attempt in range(3):  # the state stays valid after being set
            run = sc.run(inst, K, K + M)
            assert first_difference(run, rest) is None, f"attempt {attempt}: {first_difference(run, rest)}"
            assert inst.set_state(s) == OK
        # overwrite the handle in place with a later state, continue from there
        sc.run(inst, K, K + 10)
        status, s2 = inst.get_state(s)
        assert status == OK and s2 == s, "fmi2GetFMUstate with *state != NULL must reuse it"
        tail = sc.run(inst, K + 10, K + M)
        assert inst.set_state(s) == OK
        assert bits(sc.run(inst, K + 10, K + M)) == bits(tail) == bits(rest[10:])
        status, slot = inst.free_state(s)
        assert status == OK and slot is None
        assert inst.free_state(None) == (OK, None)  # freeing nothing is a no-op
        assert not inst.errors_since(0)
    finally:
        inst.free()


@pytest.mark.parametrize("model", MODELS)
def test_serialize_round_trip_is_exact(model):
    lib = library(model)
    sc, inst, rest = prefix_and_rest(lib)
    try:
        status, s = inst.get_state()
        status, data = inst.serialize(s)
        assert status == OK and len(data) > HEADER + 8
        assert inst.serialize(s)[1] == data, "serializing twice gives different bytes"
        status, s2 = inst.deserialize(data)
        assert status == OK and s2 and s2 != s
        assert inst.serialize(s2)[1] == data, "deserialize -> serialize is not the identity"
        sc.run(inst, K, K + 25)  # move on, then come back through the deserialized copy
        assert inst.set_state(s2) == OK
        assert bits(sc.run(inst, K, K + M)) == bits(rest)
        # deserializing into an existing handle overwrites it
        status, s3 = inst.deserialize(data, s)
        assert status == OK and s3 == s
        for h in (s, s2):
            assert inst.free_state(h)[0] == OK
    finally:
        inst.free()


@pytest.mark.parametrize("model", MODELS)
def test_restore_in_a_fresh_instance(model):
    lib = library(model)
    sc, inst, rest = prefix_and_rest(lib)
    data = inst.snapshot_bytes()
    inst.free()
    with Instance(lib, "fresh") as fresh:  # just instantiated: no setup, nothing
        fresh.restore_bytes(data)
        assert bits(sc.run(fresh, K, K + M)) == bits(rest)
        assert not fresh.errors_since(0)


CHILD = textwrap.dedent("""
    import json, sys
    import numpy as np
    from support.harness import *
    from test_fmu_state import scenario, K, M
    model, mode, path = sys.argv[1], sys.argv[2], sys.argv[3]
    lib = library(model)
    sc = scenario(lib)
    inst = Instance(lib, "child")
    if mode == "continue":          # restore the parent's bytes, run on, save the outputs
        inst.restore_bytes(open(path, "rb").read())
        np.save(path + ".npy", sc.run(inst, K, K + M))
    else:                           # run up to K, save the bytes for the parent
        sc.initialize(inst)
        sc.run(inst, 0, K)
        open(path, "wb").write(inst.snapshot_bytes())
    inst.free()
    print("ok")
""")


@pytest.mark.parametrize("model", MODELS)
def test_restore_in_another_process(model, tmp_path):
    lib = library(model)
    sc, inst, rest = prefix_and_rest(lib)
    try:
        path = tmp_path / "state.bin"
        path.write_bytes(inst.snapshot_bytes())
        p = run_python(CHILD, model, "continue", path, timeout=120, cwd=HERE)
        assert p.returncode == 0, describe_exit(p)
        child_rows = np.load(str(path) + ".npy")
        assert first_difference(child_rows, rest) is None, first_difference(child_rows, rest)
        # and the other way round: bytes made in the child, continued here
        path2 = tmp_path / "from-child.bin"
        p = run_python(CHILD, model, "make", path2, timeout=120, cwd=HERE)
        assert p.returncode == 0, describe_exit(p)
        assert path2.read_bytes() == inst.snapshot_bytes(), "another process serialized the same state differently"
        with Instance(lib, "parent") as other:
            other.restore_bytes(path2.read_bytes())
            assert bits(sc.run(other, K, K + M)) == bits(rest)
    finally:
        inst.free()


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("phase", [INST, INIT, SC, TERM])
def test_states_of_every_phase_resume_there(model, phase):
    """A state taken in a phase, restored into instances that are elsewhere, resumes in that
    phase and the run continues as the undisturbed one."""
    lib = library(model)
    sc = Scenario(lib, h=1e-3, steps=20, variant=3, stop=1.0)
    ref = sc.reference()
    src = Instance(lib, "source")
    assert src.setup(sc.start, sc.stop) == OK
    params = list(sc.params)
    assert src.set_real([lib.vr(n) for n in params], [sc.params[n] for n in params]) == OK
    if phase != INST:
        assert src.enter() == OK
        sc.set_inputs(src, sc.start)
    if phase in (SC, TERM):
        assert src.exit() == OK
        src.time = sc.start
        sc.run(src, 0, 10)
    if phase == TERM:
        assert src.terminate() == OK
    data = src.snapshot_bytes()
    final = src.outputs() if phase == TERM else None
    src.free()

    for target_state in (INST, INIT, SC, TERM, ERR):
        tgt = reach(lib, target_state if target_state != ERR else SC, name="target")
        if target_state == ERR:
            assert tgt.do_step(99.0, 1e-3) == ERROR
        tgt.restore_bytes(data)
        if phase == TERM:
            assert bits(tgt.outputs()) == bits(final)
            assert classify(tgt)[0] == TERM
            tgt.free()
            continue
        if phase == INST:
            assert tgt.enter() == OK, tgt.log[-2:]
            sc.set_inputs(tgt, sc.start)
        if phase in (INST, INIT):
            assert tgt.exit() == OK, tgt.log[-2:]
            rows = np.vstack([[tgt.outputs()], sc.run(tgt, 0, sc.steps)])
            expected = ref
        else:
            rows = sc.run(tgt, 10, sc.steps)
            expected = ref[11:]
        assert first_difference(rows, expected) is None, f"into {target_state}: {first_difference(rows, expected)}"
        tgt.free()


# --- corrupt bytes ---------------------------------------------------------------------------
def layout(lib, data):
    """Offsets of the documented payload fields: {"state", "flags", "start", "stop", "time",
    "vars": [(var, offset)], "count", "internal": [offsets], "discrete_count", "discrete": [offsets]}
    (format 2: the discrete state -- TwoLinkArm's time and stick/slip modes -- after the internal one)."""
    at = HEADER
    out = {"state": at, "flags": at + 1, "start": at + 2, "stop": at + 10, "time": at + 18}
    at += 26
    out["vars"] = []
    for v in lib.vars:
        if v.causality in ("output", "local"):  # not settable: not in the payload
            continue
        out["vars"].append((v, at))
        at += {"Real": 8, "Integer": 4}.get(v.type, 1)  # Boolean: u8
    out["count"] = at
    (n,) = struct.unpack_from("<I", data, at)
    at += 4
    out["internal"] = [at + 8 * i for i in range(n)]
    at += 8 * n
    out["discrete_count"] = at
    (n,) = struct.unpack_from("<I", data, at)
    at += 4
    out["discrete"] = [at + 8 * i for i in range(n)]
    at += 8 * n
    assert at == len(data) - 8, "the layout of src/fmi/fmu_state.rs changed"
    return out


def patched(data, offset, fmt, value):
    b = bytearray(data)
    struct.pack_into(fmt, b, offset, value)
    return rechecksum(bytes(b))


def expect_rejected(inst, data, what, tally: Counter, reason=None):
    """Deserializes `data`, which must be refused with a logged reason; None if it was, else the problem."""
    mark = inst.mark()
    slot = c_void_p(None)
    buf = create_string_buffer(data, len(data)) if data else create_string_buffer(1)
    status = inst("fmi2DeSerializeFMUstate", buf, len(data), byref(slot))
    logged = [r for r in inst.errors_since(mark) if "fmi2DeSerializeFMUstate" in r.text]
    ok = status == ERROR and bool(logged) and slot.value is None
    if reason is not None:
        ok = ok and any(reason in r.text for r in logged)
    tally.add(ok, f"{inst.lib.model}: {what}")
    if slot.value:
        inst.free_state(slot.value)
    return None if ok else f"{what}: status {status}, slot {slot.value}, log {[str(r) for r in logged]}"


def byte_corruptions(data: bytes, rng: random.Random):
    """(bytes, what, reason) for bytes broken as bytes: truncated, extended, random, bit-flipped."""
    for n in range(len(data)):
        yield data[:n], f"truncated to {n} bytes", None
    yield data + b"\0", "one byte appended", None
    # random bytes: of every plausible length, and of exactly the right length
    for n in list(range(1, 64)) + [len(data)] * 100 + [rng.randrange(1, 4096) for _ in range(50)]:
        yield bytes(rng.getrandbits(8) for _ in range(n)), f"{n} random bytes", None
    # random bytes behind a valid header, right length
    for _ in range(50):
        yield data[:HEADER] + bytes(rng.getrandbits(8) for _ in range(len(data) - HEADER)), "random payload", None
    for i in range(len(data) * 8):
        b = bytearray(data)
        b[i // 8] ^= 1 << (i % 8)
        yield bytes(b), f"bit {i} flipped", None


def foreign_bytes(model):
    """(bytes, what, reason) for the states of the other FMUs."""
    for other_model in MODELS:
        if other_model == model:
            continue
        other = library(other_model)
        with Instance(other, "other") as o:
            Scenario(other, steps=3).full(o)
            yield o.snapshot_bytes(), f"{other_model}'s bytes", "another FMU"


def content_corruptions(lib, data: bytes):
    """(bytes, what, reason) for a valid checksum over impossible content (see rechecksum)."""
    lay = layout(lib, data)
    for code in (4, 5, 255):
        yield patched(data, lay["state"], "<B", code), f"FMI state {code}", None
    # 0x08 marks a Model Exchange instance's state: refused by a Co-Simulation instance too
    for flag in (0x08, 0x10):
        yield patched(data, lay["flags"], "<B", flag), f"flag {flag:#04x}", None
    for field in ("start", "stop", "time"):
        for x in (float("nan"), float("inf")):
            yield patched(data, lay[field], "<d", x), f"{field} = {x}", None
    for v, at in lay["vars"]:
        if v.type == "Boolean":
            yield patched(data, at, "<B", 2), f"{v.name} = 2", None
        elif v.type == "Integer":  # i32, outside [min, max] (none for a full-range i32, e.g. noise_seed)
            for x in (x for x in (int(v.max) + 1, int(v.min) - 1) if -2**31 <= x < 2**31):
                yield patched(data, at, "<i", x), f"{v.name} = {x}", None
        else:
            for x in (float("nan"), float("inf"), -float("inf"), 1e300, v.max + abs(v.max) + 1, v.min - abs(v.min) - 1):
                yield patched(data, at, "<d", x), f"{v.name} = {x}", None
    for n in (0, len(lay["internal"]) + 1, 2**32 - 1):
        yield patched(data, lay["count"], "<I", n), f"internal count {n}", None
    for k, at in enumerate(lay["internal"]):
        for x in (float("nan"), float("inf")):
            yield patched(data, at, "<d", x), f"internal[{k}] = {x}", None
    for n in (len(lay["discrete"]) + 1, 2**32 - 1):
        yield patched(data, lay["discrete_count"], "<I", n), f"discrete count {n}", None
    for k, at in enumerate(lay["discrete"]):
        # TwoLinkArm: [0] is the Model Exchange time (any finite time), [1], [2] mode codes
        for x in (float("nan"), float("inf")) + ((1e300, 0.5) if k > 0 else ()):
            yield patched(data, at, "<d", x), f"discrete[{k}] = {x}", None


def assert_valid_edits_accepted(inst, lib, data: bytes):
    """Positive controls: the recomputed checksum is right, and a valid edit is accepted."""
    status, s = inst.deserialize(rechecksum(data))
    assert status == OK, "rechecksum() of valid bytes was refused: the corruptions prove nothing"
    inst.free_state(s)
    # (an input; a model without inputs, TrajectoryGenerator: its first Real parameter that
    # admits the value)
    lay = layout(lib, data)
    v, at = next((v, at) for v, at in lay["vars"] if v.causality == "input") if lib.inputs else \
        next((v, at) for v, at in lay["vars"] if v.type == "Real" and v.min <= 0.125 <= v.max)
    status, s = inst.deserialize(patched(data, at, "<d", 0.125))
    assert status == OK
    assert inst.set_state(s) == OK and inst.get_real([v.vr])[1] == [0.125]
    inst.free_state(s)


@functools.lru_cache(maxsize=None)
def corrupt_deserializations(model) -> tuple[Counter, list[str]]:
    """Every corruption of a state of `model` deserialized (and NULL with 0 bytes): the tally and
    the corruptions that were accepted. The instance then continues as if nothing had happened."""
    lib = library(model)
    sc, inst, rest = prefix_and_rest(lib)
    tally, problems = Counter(), []
    try:
        data = inst.snapshot_bytes()
        cases = [byte_corruptions(data, random.Random(20240601)), foreign_bytes(model), content_corruptions(lib, data)]
        for bad, what, reason in (case for group in cases for case in group):
            problems.append(expect_rejected(inst, bad, what, tally, reason))
        mark = inst.mark()
        slot = c_void_p()
        status = inst("fmi2DeSerializeFMUstate", None, 0, byref(slot))
        tally.add(status == ERROR and slot.value is None and bool(inst.errors_since(mark)), "NULL, 0 bytes")
        assert_valid_edits_accepted(inst, lib, data)
        inst.restore_bytes(data)
        assert bits(sc.run(inst, K, K + M)) == bits(rest)
    finally:
        inst.free()
    return tally, [p for p in problems if p]


@pytest.mark.parametrize("model", MODELS)
def test_corrupt_bytes_are_refused(model):
    tally, accepted = corrupt_deserializations(model)
    problems = accepted + tally.failures
    assert not problems, f"{len(accepted)} accepted:\n" + "\n".join(problems[:40])


@pytest.mark.parametrize("model", MODELS)
def test_rejected_deserialization_keeps_the_instance(model):
    """After a refused deserialization the instance is in Error, its last good state intact."""
    lib = library(model)
    sc, inst, rest = prefix_and_rest(lib)
    try:
        before = inst.snapshot_bytes()
        assert expect_rejected(inst, before[:-1], "truncated by one", Counter()) is None
        assert inst.snapshot_bytes() == before, "a refused deserialization changed the instance's state"
        status, s = inst.get_state()  # taken in Error
        assert inst.set_state(s) == OK
        inst.free_state(s)
        assert bits(sc.run(inst, K, K + M)) == bits(rest)
    finally:
        inst.free()


def test_report_counts_every_corruption():
    """target/fmi-conformance/fmu_state.json: the corrupt deserializations tried, per model."""
    tallies = {model: corrupt_deserializations(model)[0] for model in MODELS}
    total = Counter()
    for tally in tallies.values():
        total.merge(tally)
    write_report("fmu_state", {"corrupt_deserializations": {
        "tried": total.tried, "rejected": total.rejected, "failures": total.failures[:20],
        "per_model": {model: tally.tried for model, tally in tallies.items()}}})
    assert all(tally.tried > 8 * HEADER for tally in tallies.values()), {m: t.tried for m, t in tallies.items()}
    assert total.rejected == total.tried, total.failures[:20]
