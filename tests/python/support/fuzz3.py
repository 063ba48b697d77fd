"""Fuzzes the FMI 3.0 packages through their C ABI: random sequences of fmi3 calls with random arguments,
on several live Co-Simulation, Model Exchange and Scheduled Execution instances of all packages at once,
checked by an oracle (the FMI 3.0 counterpart of support.fuzz; tools/fuzz-fmi --fmi-version 3 runs it).

    tools/fuzz-fmi --fmi-version 3                      # 5000 calls, seed 1
    tools/fuzz-fmi --fmi-version 3 --seconds 300 --seed 42 --trace /tmp/fuzz3.trace

Checked after every call:
- no crash; every status is OK, Warning, Discard or Error (fmi3Fatal never);
- every Error of a live instance has a logged message (unless fmi3SetDebugLogging switched it off);
- no non-finite value with OK (fmi3GetFloat64, the ME state vectors, event indicators);
- a call the spec's table (support.fmi_spec SPEC_ALLOWED3) forbids in the tracked state, a function of
  a capability declared false, and an argument invalid on its face (NULL array with n > 0, unknown value
  reference, wrong nValues, output set, non-finite value, h <= 0, t off the FMU's time, an activation
  off the tick grid, corrupt or foreign FMU-state bytes) return Error; an instantiation succeeds exactly
  when its arguments are valid;
- a rejected call changes nothing: on a sample of the rejected calls the serialized FMU state after the
  call equals the one before it; the instance is then in Error (support.fmi_spec ERR3: what Terminated
  allows, and the FMU-state calls) until fmi3SetFMUState or fmi3Reset;
- the log records are well formed (status, declared category, UTF-8).
Not fuzzed: pointers to unmapped memory or arrays shorter than declared (undefined behaviour by the C
contract); parameter values far from their start (slow steps, not wrong ones).
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import json
import math
import sys
import time
from ctypes import byref, c_bool, c_char_p, c_double, c_size_t, c_void_p, create_string_buffer
from pathlib import Path

from armfmu import fmi3 as f3
from armfmu.fmi3 import CS, ERROR, ME, OK, SE
from support.fmi_spec import (
    AFTER_INIT3, CAM3, CLASS_FUNCTIONS3, CT3, ERR3, EVENT3, INIT3, INST3, LOG_CATEGORIES3, SPEC_ALLOWED3, STEP3,
    TERM3, UNSUPPORTED3, VALID_STATUSES,
)

NAN, INF = math.nan, math.inf
MAX_LIVE, MAX_HANDLES = 5, 4
H = 1e-3
CHECK_UNCHANGED = 0.2  # share of calls whose rejection is checked against a snapshot


class Tracked:
    """A live instance and what the oracle knows about it."""

    def __init__(self, lib, interface, inst):
        self.lib, self.interface, self.inst = lib, interface, inst
        self.state = self.good = INST3  # good: the state before Error (an FMU state taken in Error resumes there)
        self.start, self.stop, self.ticks, self.time = 0.0, None, 0, 0.0
        self.handles: list[dict] = []  # {"ptr", "meta": what the oracle knew when it was taken}
        self.error_logging = True

    def meta(self):
        return (self.good if self.state == ERR3 else self.state, self.start, self.stop, self.ticks, self.time)

    def restore_meta(self, meta):
        self.state, self.start, self.stop, self.ticks, self.time = meta
        self.good = self.state

    def next_tick(self):
        return self.start + self.ticks * self.lib.interval


class Fuzzer3:
    def __init__(self, seed, fmu_dir, stems, trace=None):
        import random

        self.rng = random.Random(seed)
        self.seed = seed
        self.libs = [f3.library3(s, str(fmu_dir)) for s in stems]
        # the interfaces each binary serves: those of every package of its model (same token)
        self.served = collections.defaultdict(set)
        for lib in self.libs:
            self.served[lib.token].update(lib.interfaces)
        self.live: list[Tracked] = []
        self.blobs: list[tuple] = []  # (lib, interface, bytes)
        self.buffer = create_string_buffer(1 << 14)  # zeroed scratch memory for any pointer argument
        self.garbage = create_string_buffer(bytes(range(256)) * 8)
        self.calls = 0
        self.by_function = collections.Counter()
        self.statuses = collections.Counter()
        self.in_state = collections.Counter()
        self.violations: list[dict] = []
        self.recent = collections.deque(maxlen=30)
        self.trace = open(trace, "w", buffering=1) if trace else None
        self.instances_made = 0
        self.errors = self.errors_logged = self.unchanged_checks = 0

    # -- bookkeeping ---------------------------------------------------------------------
    def violation(self, what, **details):
        if len(self.violations) < 200:
            self.violations.append({"call": self.calls, "what": what, **details, "recent": list(self.recent)[-10:]})

    def raw(self, tr, fname, args, describe):
        """One call on tracked instance ``tr`` (None: a call without one); checks statuses and logs."""
        self.calls += 1
        self.by_function[fname] += 1
        line = f"{self.calls} {tr.lib.model + ' ' + tr.interface if tr else '-'} {fname}({describe})"
        self.recent.append(line)
        if self.trace:
            self.trace.write(line + "\n")
        fn = (tr.lib if tr else self.libs[0]).fn[fname]
        mark = tr.inst.mark() if tr else 0
        status = fn(tr.inst.c, *args) if tr else fn(*args)
        if self.trace:
            self.trace.write(f"  -> {status}\n")
        if fname in CLASS_FUNCTIONS3 or fname == "fmi3FreeInstance":
            return status
        self.statuses[f3.status_name(status)] += 1
        if status not in VALID_STATUSES:
            self.violation("invalid status", function=fname, status=status)
        if tr is not None:
            new = tr.inst.since(mark)
            self.check_records(new)
            if status == ERROR:
                self.errors += 1
                if any(r.status == ERROR for r in new):
                    self.errors_logged += 1
                elif tr.error_logging:
                    self.violation("fmi3Error without a logged message", function=fname)
        return status

    def check_records(self, records):
        for r in records:
            if not 0 <= r.status <= 5 or r.category not in LOG_CATEGORIES3:
                self.violation("malformed log record", record=str(r))
            try:
                r.message.decode("utf-8")
            except UnicodeDecodeError:
                self.violation("log message is not UTF-8", record=repr(r.message))

    def call(self, tr, fname, args, describe="", next_state=None, illegal=None):
        """A call on ``tr`` held to the table: forbidden or unsupported or ``illegal`` -> Error, and a
        rejected call leaves the state (checked on a sample) and the tracked state as they were."""
        self.in_state[tr.state] += 1
        forbidden = tr.state not in SPEC_ALLOWED3[tr.interface][fname] or fname in UNSUPPORTED3[tr.interface]
        before = tr.inst.snapshot_bytes() if self.rng.random() < CHECK_UNCHANGED else None
        status = self.raw(tr, fname, args, describe)
        if (forbidden or illegal) and status != ERROR:
            why = "a call the table forbids in " + tr.state if forbidden else illegal
            self.violation(f"{fname} accepted {why}", status=status)
        if status == ERROR:
            if before is not None:
                self.unchanged_checks += 1
                if tr.inst.snapshot_bytes() != before:
                    self.violation(f"{fname} was rejected but changed the instance", state=tr.state)
            if tr.state != ERR3:
                tr.good, tr.state = tr.state, ERR3
        elif next_state is not None:
            tr.state = next_state
        return status

    def pick(self, options, weights=None):
        return self.rng.choices(options, weights=weights)[0] if weights else self.rng.choice(options)

    def tracked(self):
        return self.pick(self.live) if self.live else None

    # -- instances -----------------------------------------------------------------------
    def act_instantiate(self):
        lib = self.pick(self.libs)
        if len(self.live) >= MAX_LIVE:
            self.act_free(self.pick(self.live))
        interface = self.pick([CS, ME, SE])
        name = self.pick([b"fuzz", b"fuzz", b"fuzz %s %n", "ünïcödé".encode(), b"", None], [5, 3, 1, 1, 1, 1])
        other = self.pick(self.libs).token.encode()
        token = self.pick([lib.token.encode(), other, b"{wrong}", None], [10, 2, 1, 1])
        resource = self.pick([lib.resource_path, None], [4, 1])
        inst = f3.Instance3(lib, interface, name, token=token, resource=resource, must_succeed=False,
                            logging_on=self.rng.random() < 0.3)
        self.calls += 1
        self.by_function[f3.INSTANTIATE[interface]] += 1
        self.recent.append(f"{self.calls} {lib.model} {f3.INSTANTIATE[interface]}(name={name!r:.20}, token ok="
                           f"{token == lib.token.encode()})")
        should = bool(name) and token == lib.token.encode() and interface in self.served[lib.token]
        if bool(inst.c) != should:
            self.violation(f"{f3.INSTANTIATE[interface]} " + ("accepted invalid" if inst.c else "refused valid")
                           + " arguments", name=repr(name), token_ok=token == lib.token.encode(), interface=interface)
        if not inst.c and not [r for r in inst.log if r.status == ERROR]:
            self.violation("instantiation returned NULL without a logged reason", interface=interface)
        if inst.c:
            self.instances_made += 1
        if inst.c and interface in lib.interfaces:
            self.live.append(Tracked(lib, interface, inst))
        else:  # refused, or of an interface the binary serves but this package does not describe: free it
            inst.free()

    def act_free(self, tr=None):
        tr = tr or self.tracked()
        if tr is None:
            return
        self.raw(tr, "fmi3FreeInstance", (), "")
        tr.inst.c = None
        tr.inst.free()
        self.live.remove(tr)

    # -- life cycle ----------------------------------------------------------------------
    def act_enter(self, tr, valid=False):
        start = self.pick([0.0, 0.0, 1.5]) if valid or self.rng.random() < 0.85 else self.pick([NAN, INF])
        stop = self.pick([None, start + self.rng.uniform(0.05, 1.0)])
        if not valid and self.rng.random() < 0.1:
            stop = self.pick([start - 1.0 if math.isfinite(start) else 0.0, NAN])
        tolerance = self.pick([None, 1e-6] if valid or self.rng.random() < 0.9 else [NAN, 0.0, -1e-3])
        bad = not math.isfinite(start) or (stop is not None and not (math.isfinite(stop) and stop >= start))
        bad = bad or (tolerance is not None and not (math.isfinite(tolerance) and tolerance > 0.0))
        args = (tolerance is not None, tolerance or 0.0, start, stop is not None, stop or 0.0)
        status = self.call(tr, "fmi3EnterInitializationMode", args, f"tolerance={tolerance}, start={start}, "
                           f"stop={stop}", INIT3, "an inconsistent experiment" if bad else None)
        if status == OK:
            tr.start, tr.stop, tr.ticks, tr.time = start, stop, 0, start

    def act_exit(self, tr):
        self.call(tr, "fmi3ExitInitializationMode", (), "", AFTER_INIT3[tr.interface])

    def act_terminate(self, tr):
        self.call(tr, "fmi3Terminate", (), "", TERM3)

    def act_reset(self, tr):
        self.call(tr, "fmi3Reset", (), "", INST3)

    def act_step(self, tr):
        """A Co-Simulation step, a Scheduled Execution activation or a Model Exchange integrator step."""
        if tr.interface == CS:
            self.do_step(tr)
        elif tr.interface == SE:
            self.activate(tr)
        else:
            self.integrator_step(tr)

    def do_step(self, tr):
        t, h = tr.time, self.pick([H, H, 1e-4, 0.02])
        if self.rng.random() < 0.12:
            t, h = self.pick([(t + H / 2, h), (t - H, h), (NAN, h), (t, 0.0), (t, -H), (t, NAN)])
        past_stop = tr.stop is not None and math.isfinite(h) and t + h > tr.stop + 1e-6 * h
        on_time = math.isfinite(t) and abs(t - tr.time) <= 1e-9 * max(1, h)
        bad = not (on_time and math.isfinite(h) and h > 0) or past_stop
        flags = [c_bool(), c_bool(), c_bool()]
        status = self.call(tr, "fmi3DoStep", (t, h, True, *map(byref, flags), byref(c_double())), f"t={t}, h={h}",
                           illegal="a bad step" if bad else None)
        if status == OK and tr.state == STEP3:
            tr.time = t + h

    def activate(self, tr):
        tick = tr.next_tick()
        t, vr = tick, tr.lib.sample_clock.vr if tr.lib.sample_clock else 0
        if self.rng.random() < 0.15:
            t = self.pick([tick + tr.lib.interval / 2, tick + tr.lib.interval, tick - tr.lib.interval, NAN])
        if self.rng.random() < 0.05:
            vr = self.pick([tr.lib.unknown_vr(), tr.lib.outputs[0].vr, 0])
        good_clock = tr.lib.sample_clock is not None and vr == tr.lib.sample_clock.vr
        bad = not good_clock or not (math.isfinite(t) and abs(t - tick) <= 1e-9 * tr.lib.interval)
        status = self.call(tr, "fmi3ActivateModelPartition", (vr, t), f"clock {vr}, t={t} (tick {tick})",
                           illegal="an activation off the tick grid" if bad else None)
        if status == OK and tr.state == CAM3:
            tr.ticks += 1

    def integrator_step(self, tr):
        n = tr.lib.n_states
        x = (c_double * max(n, 1))()
        if self.call(tr, "fmi3GetContinuousStates", (x, n), "") == OK and not all(map(math.isfinite, x[:n])):
            self.violation("fmi3GetContinuousStates returned a non-finite state with OK")
        dx = (c_double * max(n, 1))()
        if self.call(tr, "fmi3GetContinuousStateDerivatives", (dx, n), "") == OK:
            if not all(map(math.isfinite, dx[:n])):
                self.violation("fmi3GetContinuousStateDerivatives returned a non-finite value with OK")
        x_next = (c_double * max(n, 1))(*[a + H * b for a, b in zip(x[:n], dx[:n])])
        bad_n = self.pick([n, n, n, n - 1, n + 1])
        self.call(tr, "fmi3SetTime", (tr.time + H,), f"t={tr.time + H}")
        self.call(tr, "fmi3SetContinuousStates", (x_next if bad_n <= n else self.buffer, bad_n), f"n={bad_n}",
                  illegal="a wrong number of states" if bad_n != n else None)
        if self.call(tr, "fmi3CompletedIntegratorStep", (True, byref(c_bool()), byref(c_bool())), "") == OK:
            tr.time += H

    def act_event(self, tr):
        """Model Exchange's event iteration calls (and Co-Simulation's refusal of them)."""
        fname = self.pick(["fmi3EnterEventMode", "fmi3UpdateDiscreteStates", "fmi3EnterContinuousTimeMode"])
        if fname == "fmi3UpdateDiscreteStates":
            flags = [c_bool() for _ in range(5)]
            self.call(tr, fname, (*map(byref, flags), byref(c_double())))
        else:
            self.call(tr, fname, (), "", EVENT3 if fname == "fmi3EnterEventMode" else CT3)

    # -- values --------------------------------------------------------------------------
    def value_for(self, var):
        r = self.rng.random()
        if r < 0.06:
            return self.pick([NAN, INF, -INF])
        if r < 0.1 and math.isfinite(var.max):
            return var.max * 2 + 1
        if var.causality == "input":
            return self.rng.uniform(-0.5, 0.5)
        return var.start[0] if var.start else 0.0

    def act_get(self, tr):
        lib = tr.lib
        pool = lib.outputs + lib.parameters + lib.inputs
        vars_ = self.rng.sample(pool, min(len(pool), self.rng.randint(1, 3)))
        vrs = [v.vr for v in vars_]
        illegal = None
        if self.rng.random() < 0.1:
            vrs.append(self.pick([lib.unknown_vr(), 0xFFFFFFFF]))
            illegal = "an unknown value reference"
        n = lib.size(v for v in vrs if v in lib.by_vr)
        if self.rng.random() < 0.08:
            n, illegal = n + self.pick([-1, 1]), "a wrong nValues"
        out = (c_double * max(n, 1))()
        status = self.call(tr, "fmi3GetFloat64", (f3.uints(vrs), len(vrs), out, n), f"{len(vrs)} vrs, n={n}",
                           illegal=illegal)
        if status == OK and not all(map(math.isfinite, out[:n])):
            self.violation("fmi3GetFloat64 returned a non-finite value with OK", vrs=vrs)

    def act_set(self, tr):
        lib = tr.lib
        pool = lib.inputs * 3 + lib.tunable + (lib.fixed if tr.state in (INST3, INIT3) else []) + lib.outputs[:1]
        var = self.pick(pool) if pool else self.pick(lib.parameters)
        values = [self.value_for(var) for _ in range(var.size)]
        illegal = None
        if var.causality == "output":
            illegal = "an output set"
        elif not all(map(math.isfinite, values)) or any(not var.min <= x <= var.max for x in values):
            illegal = "a non-finite or out-of-range value"
        elif var.variability == "fixed" and tr.state not in (INST3, INIT3):
            illegal = "a fixed parameter set after initialization"
        n = len(values)
        if self.rng.random() < 0.06:
            n, illegal = n + self.pick([-1, 1]), "a wrong nValues"
        buf = (c_double * (len(values) + 1))(*values)
        self.call(tr, "fmi3SetFloat64", (f3.uints([var.vr]), 1, buf, n), f"{var.name}={values}, n={n}",
                  illegal=illegal)

    def act_int_bool(self, tr):
        type_ = self.pick(["Int32", "Boolean"])
        pool = tr.lib.integers if type_ == "Int32" else tr.lib.booleans
        var = self.pick(pool) if pool else None
        vrs = [var.vr] if var else []
        if self.rng.random() < 0.5:
            out = (f3.CTYPES3[type_] * 4)()
            self.call(tr, f"fmi3Get{type_}", (f3.uints(vrs), len(vrs), out, len(vrs)), f"{vrs}")
            return
        late = var is not None and var.variability == "fixed" and tr.state not in (INST3, INIT3)
        self.call(tr, f"fmi3Set{type_}", (f3.uints(vrs), len(vrs), f3.values_array(type_, var.start if var else []),
                                          len(vrs)), f"{vrs}", illegal="a fixed parameter set late" if late else None)

    # -- FMU states ----------------------------------------------------------------------
    def act_get_state(self, tr):
        if len(tr.handles) >= MAX_HANDLES:
            self.free_handle(tr, tr.handles[0])
        slot = c_void_p()
        if self.rng.random() < 0.03:
            self.call(tr, "fmi3GetFMUState", (None,), "NULL slot", illegal="a NULL slot")
        elif self.call(tr, "fmi3GetFMUState", (byref(slot),), "new") == OK:
            tr.handles.append({"ptr": slot.value, "meta": tr.meta()})

    def free_handle(self, tr, handle):
        slot = c_void_p(handle["ptr"])
        if self.call(tr, "fmi3FreeFMUState", (byref(slot),), "own") == OK:
            tr.handles.remove(handle)
            if slot.value is not None:
                self.violation("fmi3FreeFMUState did not clear the slot")

    def act_set_state(self, tr):
        """Restores one of the instance's own states (the tracking follows it), or a NULL or garbage
        handle, which is refused."""
        if tr.handles and self.rng.random() < 0.85:
            handle = self.pick(tr.handles)
            if self.call(tr, "fmi3SetFMUState", (handle["ptr"],), "own") == OK:
                tr.restore_meta(handle["meta"])
            return
        ptr = self.pick([None, ctypes.addressof(self.garbage)])
        self.call(tr, "fmi3SetFMUState", (ptr,), "NULL" if ptr is None else "garbage", illegal="a bad handle")

    def act_serialize(self, tr):
        slot = c_void_p()
        if self.call(tr, "fmi3GetFMUState", (byref(slot),), "for bytes") != OK:
            return
        size = c_size_t()
        if self.call(tr, "fmi3SerializedFMUStateSize", (slot.value, byref(size)), "") == OK:
            wrong = self.pick([0] * 10 + [-1, 1])
            buf = create_string_buffer(size.value + 1)
            status = self.call(tr, "fmi3SerializeFMUState", (slot.value, buf, size.value + wrong),
                               f"size {size.value + wrong}", illegal="a wrong size" if wrong else None)
            if status == OK and len(self.blobs) < 40:
                self.blobs.append((tr.lib, tr.interface, buf.raw[:size.value]))
        self.call(tr, "fmi3FreeFMUState", (byref(slot),), "")

    def act_deserialize(self, tr):
        mine = [b for b in self.blobs if b[0] is tr.lib and b[1] == tr.interface]
        theirs = [b for b in self.blobs if b[0].token != tr.lib.token]
        r = self.rng.random()
        if mine and r < 0.6:
            data, illegal = self.pick(mine)[2], None
        elif mine and r < 0.85:
            data = bytearray(self.pick(mine)[2])
            how = self.pick(["truncate", "flip", "extend"])
            if how == "truncate":
                data = data[: self.rng.randrange(len(data))]
            elif how == "flip":
                i = self.rng.randrange(len(data) * 8)
                data[i // 8] ^= 1 << (i % 8)
            else:
                data.append(self.rng.randrange(256))
            data, illegal = bytes(data), f"{how}d bytes"
        elif theirs and r < 0.95:
            data, illegal = self.pick(theirs)[2], "another model's bytes"
        else:
            data, illegal = bytes(self.rng.getrandbits(8) for _ in range(self.rng.randrange(1, 300))), "random bytes"
        slot = c_void_p()
        buf = create_string_buffer(data, len(data)) if data else create_string_buffer(1)
        if self.call(tr, "fmi3DeserializeFMUState", (buf, len(data), byref(slot)), f"{len(data)} bytes",
                     illegal=illegal) == OK:
            self.call(tr, "fmi3FreeFMUState", (byref(slot),), "deserialized")

    # -- everything else -----------------------------------------------------------------
    def act_any(self, tr):
        """Any function the table forbids in this state or that is unsupported, with plausible arguments
        (counts of one, zeros, pointers into zeroed scratch memory: value reference 0 is time, a Float64,
        so an unused type's get or set has no valid argument): it must be refused."""
        table = SPEC_ALLOWED3[tr.interface]
        candidates = [f for f in sorted(table) if f != "fmi3FreeInstance"
                      and (tr.state not in table[f] or f in UNSUPPORTED3[tr.interface])]
        fname = self.pick(candidates)
        argtypes = f3.PROTOTYPES3[fname][1][1:]
        args = tuple(0.0 if t is c_double else self.buffer if t in (c_void_p, c_char_p) else 1 for t in argtypes)
        self.call(tr, fname, args, "scratch arguments")

    def act_debug_logging(self, tr):
        on = self.rng.random() < 0.7
        names = [self.pick([b"logEvents", b"logStatusError", b"logAll", b"nope"]) for _ in range(self.pick([0, 1, 2]))]
        arr = (c_char_p * max(1, len(names)))(*names)
        bad = any(x not in LOG_CATEGORIES3 for x in names)
        if self.call(tr, "fmi3SetDebugLogging", (on, len(names), arr if names else None), f"on={on}, {names}",
                     illegal="an unknown category" if bad else None) == OK:
            if not names or any(x in (b"logStatusError", b"logAll") for x in names):
                tr.error_logging = on

    def act_null_instance(self):
        lib = self.pick(self.libs)
        fname = self.pick([f for f in f3.PROTOTYPES3 if f not in CLASS_FUNCTIONS3 and f != "fmi3FreeInstance"])
        argtypes = f3.PROTOTYPES3[fname][1][1:]
        args = tuple(0.0 if t is c_double else None if t in (c_void_p, c_char_p) else 0 for t in argtypes)
        instance = self.pick([None, ctypes.addressof(self.garbage)])
        self.calls += 1
        self.by_function[fname] += 1
        self.recent.append(f"{self.calls} {lib.model} {fname}(NULL/garbage instance)")
        status = lib.fn[fname](instance, *args)
        if status != ERROR:
            self.violation(f"{fname} accepted a NULL or garbage instance", status=status)

    def act_version(self):
        lib = self.pick(self.libs)
        self.calls += 1
        self.by_function["fmi3GetVersion"] += 1
        if lib.fn["fmi3GetVersion"]() != b"3.0":
            self.violation("fmi3GetVersion is not 3.0")

    def act_drive(self, tr):
        """Pushes an instance along the happy path, so that the deep states are reached often."""
        if tr.state == INST3:
            self.act_enter(tr, valid=True)
        elif tr.state == INIT3:
            self.act_exit(tr)
        elif tr.state == EVENT3:
            self.call(tr, "fmi3EnterContinuousTimeMode", (), "", CT3)
        elif tr.state in (STEP3, CAM3, CT3) and self.rng.random() < 0.08:
            self.act_terminate(tr)
        elif tr.state in (STEP3, CAM3, CT3):
            if tr.lib.inputs:
                values = [self.rng.uniform(-0.5, 0.5) for _ in range(tr.lib.n_inputs)]
                self.call(tr, "fmi3SetFloat64", (f3.uints([v.vr for v in tr.lib.inputs]), len(tr.lib.inputs),
                                                 f3.doubles(values), len(values)), "inputs")
            self.act_step(tr)
        elif tr.state == ERR3 and tr.handles and self.rng.random() < 0.6:
            self.act_set_state(tr)
        else:
            self.act_reset(tr)

    ACTIONS = [  # (weight, method)
        (2, "act_instantiate"), (1, "act_free"), (3, "act_enter"), (3, "act_exit"), (2, "act_terminate"),
        (1, "act_reset"), (10, "act_step"), (3, "act_event"), (8, "act_get"), (8, "act_set"), (2, "act_int_bool"),
        (3, "act_get_state"), (3, "act_set_state"), (3, "act_serialize"), (4, "act_deserialize"), (4, "act_any"),
        (1, "act_debug_logging"), (0.5, "act_null_instance"), (0.3, "act_version"),
    ]

    def step(self):
        tr = self.tracked()
        if tr is None:
            self.act_instantiate()
            return
        if self.rng.random() < (0.6 if tr.state == ERR3 else 0.35):  # out of Error soon: the deep states matter
            self.act_drive(tr)
            return
        _, name = self.rng.choices(self.ACTIONS, weights=[w for w, _ in self.ACTIONS])[0]
        if name in ("act_instantiate", "act_null_instance", "act_version"):
            getattr(self, name)()
        else:
            getattr(self, name)(tr)

    def run(self, calls=None, seconds=None):
        t0 = time.perf_counter()
        while (calls is None or self.calls < calls) and (seconds is None or time.perf_counter() - t0 < seconds):
            self.step()
        for tr in list(self.live):
            self.act_free(tr)
        return time.perf_counter() - t0

    def summary(self, elapsed):
        return {
            "fmi_version": "3.0", "seed": self.seed, "calls": self.calls, "seconds": round(elapsed, 2),
            "instances": self.instances_made, "errors": self.errors, "errors_with_a_logged_message": self.errors_logged,
            "rejections_checked_unchanged": self.unchanged_checks, "statuses": dict(self.statuses),
            "calls_by_state": dict(self.in_state), "by_function": dict(sorted(self.by_function.items())),
            "violation_count": len(self.violations), "violations": self.violations[:20],
        }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--calls", type=int, default=None, help="number of calls (default 5000 unless --seconds)")
    ap.add_argument("--seconds", type=float, default=None, help="run for this long instead")
    ap.add_argument("--fmu-dir", default=str(f3.DEFAULT_FMU3_DIR))
    ap.add_argument("--models", nargs="+", default=list(f3.ALL_FMUS3), help="package stems in --fmu-dir")
    ap.add_argument("--trace", default=None, help="write every call to this file before making it")
    args = ap.parse_args(argv)
    if args.calls is None and args.seconds is None:
        args.calls = 5000
    fuzzer = Fuzzer3(args.seed, Path(args.fmu_dir), args.models, args.trace)
    elapsed = fuzzer.run(args.calls, args.seconds)
    print(json.dumps(fuzzer.summary(elapsed), indent=1))
    return 1 if fuzzer.violations else 0


if __name__ == "__main__":
    sys.exit(main())
