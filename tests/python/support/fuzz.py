"""Fuzzes the packaged FMUs through their C ABI: random sequences of FMI 2.0 calls with random
arguments, on several live instances of all three FMUs at once, checked by an oracle.

Usage (from anywhere; tools/fuzz-fmi sets up the venv and runs ``python -m support.fuzz`` with
tests/python on the module path; the FMUs are those in target/fmu, built by tools/package):

    tools/fuzz-fmi                          # 5000 calls, seed 1
    tools/fuzz-fmi --seed 7 --calls 20000
    tools/fuzz-fmi --seconds 300            # a long run: as many calls as fit in 5 minutes
    tools/fuzz-fmi --seconds 300 --trace /tmp/fuzz.trace   # every call logged before it is made

Prints a JSON summary (calls, statuses, per-function counts, violations) and exits 1 if the
oracle found a violation; a crash shows as a signal (run it in a subprocess, as
tests/python/fmu/test_fuzz.py does; --trace tells the last call).

Calls go through fmpy's loaded library (armfmu.fmi, raw), mostly valid and in the
right state, with NULLs, garbage handles, wrong states, unknown value references, non-finite,
absurd and out-of-range values, wrong times, corrupt serialized states mixed in. Checked after
every call:
- no crash; every status is OK, Warning, Discard or Error;
- every Error of a live instance has a logged message (unless the importer switched the
  logStatusError category off with fmi2SetDebugLogging, which the fuzzer tracks);
- no non-finite value with OK (fmi2GetReal, fmi2GetRealStatus);
- a call the spec's state table forbids in the tracked state returns Error, and an argument
  that is invalid on its face (NULL array with n > 0, unknown value reference, output or fixed
  parameter set, non-finite or out-of-range value, h <= 0, t off the FMU's time, a step past
  stopTime, a corrupt or foreign FMU state) returns Error; fmi2Instantiate succeeds exactly
  when its arguments are valid;
- the log records are well formed (status, declared category, UTF-8).
Not fuzzed: pointers to unmapped memory or arrays shorter than n (undefined behaviour by the
C contract, not testable), and in-range parameter extremes that make one fmi2DoStep take minutes
(a 1e-8 s internal step, or epsilon = 1e-6 with h1 = 1e6): such steps are slow, not wrong, and
are kept out so that the run stays bounded (parameters are drawn around their start values;
a step longer than 2 s is only tried when a stop time rejects it).
"""

from __future__ import annotations

import argparse
import collections
import ctypes
import json
import math
import os
import random
import struct
import sys
import time
from pathlib import Path
from ctypes import byref, c_char_p, c_double, c_int, c_size_t, c_void_p, create_string_buffer

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

from armfmu import fmi as fh  # noqa: E402
from armfmu.fmi import ERROR, OK  # noqa: E402
from support.fmi_spec import (  # noqa: E402
    CLASS_FUNCTIONS, ERR, INIT, INST, LOG_CATEGORIES, SC, SPEC_ALLOWED, TERM, UNSUPPORTED, VALID_STATUSES,
)

NAN, INF = math.nan, math.inf
MAX_LIVE = 5
MAX_HANDLES = 6
ERROR_BIT_CATEGORIES = {b"logStatusError", b"logAll"}


class Tracked:
    """A live instance and what the oracle knows about it."""

    def __init__(self, lib, inst, logging_on):
        self.lib, self.inst = lib, inst
        self.state, self.good = INST, INST
        self.start, self.stop, self.has_setup = 0.0, None, False
        self.time = 0.0
        self.handles: list[dict] = []  # {"ptr", "meta"}
        self.error_logging = True

    def meta(self):
        return {"state": self.good if self.state == ERR else self.state, "time": self.time, "start": self.start,
                "stop": self.stop, "has_setup": self.has_setup}

    def restore_meta(self, meta):
        self.state = self.good = meta["state"]
        self.time, self.start, self.stop, self.has_setup = meta["time"], meta["start"], meta["stop"], meta["has_setup"]


class Fuzzer:
    def __init__(self, seed, fmu_dir, models, trace=None):
        self.rng = random.Random(seed)
        self.seed = seed
        self.libs = [fh.library(m, str(fmu_dir)) for m in models]
        self.live: list[Tracked] = []
        self.blobs: list[tuple] = []  # (lib, bytes, meta)
        self.garbage = create_string_buffer(bytes(range(256)) * 8)
        self.calls = 0
        self.by_function = collections.Counter()
        self.statuses = collections.Counter()
        self.violations: list[dict] = []
        self.recent = collections.deque(maxlen=40)
        self.trace = open(trace, "w", buffering=1) if trace else None
        self.instances_made = 0
        self.slowest = (0.0, "")
        self.errors = 0
        self.errors_logged = 0
        self.in_state = collections.Counter()  # calls on an instance, by the state it was in
        self.entered_error = collections.Counter()

    # -- bookkeeping ---------------------------------------------------------------------
    def violation(self, what, **details):
        if len(self.violations) < 200:
            self.violations.append({"call": self.calls, "what": what, **details, "recent": list(self.recent)[-12:]})

    def call(self, tr, fname, fn, args, describe, component=None):
        """Calls fn(component, *args); checks status validity, logging and log records."""
        self.calls += 1
        self.by_function[fname] += 1
        line = f"{self.calls} {tr.lib.model if tr else '-'} {fname}({describe})"
        self.recent.append(line)
        if self.trace:
            self.trace.write(line + "\n")
        mark = tr.inst.mark() if tr else 0
        t0 = time.perf_counter()
        status = fn(component, *args) if component is not False else fn(*args)
        dt = time.perf_counter() - t0
        if dt > self.slowest[0]:
            self.slowest = (dt, line)
        if fname not in ("fmi2Instantiate", "fmi2FreeInstance", "fmi2GetTypesPlatform", "fmi2GetVersion"):
            self.statuses[fh.STATUS_NAMES[status] if 0 <= status < 6 else str(status)] += 1
            if status not in VALID_STATUSES:
                self.violation("invalid status", function=fname, status=status)
            if status == ERROR:
                self.errors += 1
        if tr is not None:
            new = tr.inst.since(mark)
            self.check_records(tr, new)
            if fname not in ("fmi2Instantiate", "fmi2FreeInstance") and status == ERROR:
                logged = [r for r in new if r.status == ERROR]
                if logged:
                    self.errors_logged += 1
                elif tr.error_logging:
                    self.violation("fmi2Error without a logged message", function=fname)
        if self.trace:
            self.trace.write(f"  -> {status}\n")
        return status

    def check_records(self, tr, records):
        for r in records:
            if not 0 <= r.status <= 5 or r.category not in LOG_CATEGORIES:
                self.violation("malformed log record", record=str(r))
            try:
                r.message.decode("utf-8")
            except UnicodeDecodeError:
                self.violation("log message is not UTF-8", record=repr(r.message))

    def must_be_error(self, status, fname, why):
        if status != ERROR:
            self.violation(f"{fname} accepted {why}", status=status)

    def after(self, tr, fname, status, next_state=None, illegal_reason=None):
        """Oracle for the state table and the tracked state."""
        if tr.state not in SPEC_ALLOWED[fname] or fname in UNSUPPORTED:
            self.must_be_error(status, fname, f"a call the table forbids in {tr.state}"
                               if fname not in UNSUPPORTED else "an unsupported call")
        elif illegal_reason is not None:
            self.must_be_error(status, fname, illegal_reason)
        if status == ERROR:
            if tr.state != ERR:
                self.entered_error[f"{fname} in {tr.state}"] += 1
                tr.good = tr.state
            tr.state = ERR
        elif next_state is not None:
            tr.state = next_state

    # -- argument pools ------------------------------------------------------------------
    def pick(self, options, weights=None):
        return self.rng.choices(options, weights=weights)[0] if weights else self.rng.choice(options)

    def real_value(self, var):
        r = self.rng.random()
        if r < 0.06:
            return self.pick([NAN, INF, -INF, 1e300, -1e300, 5e-324, -0.0])
        if r < 0.1 and math.isfinite(var.max):
            return self.pick([var.max * 2 + 1, var.min * 2 - 1, var.max + abs(var.max) * 1e-6 + 1e-9])
        if var.causality == "input":
            return self.rng.uniform(-1, 1) * self.pick([0.1, 1.0, 10.0])
        if var.causality == "parameter" and var.start is not None:
            value = var.start * self.rng.uniform(0.5, 2.0)
            return min(max(value, var.min), var.max)
        return self.rng.uniform(-1, 1)

    def vr_choice(self, tr, type_="Real", setting=False):
        lib = tr.lib
        pool = [v for v in lib.vars if v.type == type_]
        if setting and type_ == "Real" and self.rng.random() < 0.85:
            pool = lib.inputs * 4 + lib.tunable + (lib.fixed if tr.state != SC else [])
        if not pool or self.rng.random() < 0.08:
            return self.pick([lib.unknown_vr(type_), lib.unknown_vr(type_) + 1000, 0xFFFFFFFF]), None
        v = self.pick(pool)
        return v.vr, v

    def tracked(self):
        return self.pick(self.live) if self.live else None

    # -- actions -------------------------------------------------------------------------
    def act_instantiate(self):
        lib = self.pick(self.libs)
        if len(self.live) >= MAX_LIVE:
            self.act_free(self.pick(self.live))
        r = self.rng.random
        name = self.pick([b"fuzz", b"fuzz", b"fuzz %s %n %d", "ünïcödé".encode(), b"x" * 2000, b"", b"  ", None,
                          b"\xff\xfe"], [6, 2, 2, 1, 1, 1, 1, 1, 1])
        fmu_type = self.pick([1, 0, 2, -1], [12, 1, 1, 1])
        guid = self.pick([lib.guid.encode(), b"{wrong}", self.pick(self.libs).guid.encode(), None], [12, 1, 2, 1])
        resource = self.pick([lib.resource_uri.encode(), lib.resource_uri.encode() + b"/", b"file:////tmp/x/resources",
                              b"file:/tmp/x", None, b"http://example.com/r", b"not a uri", b"file:///a%2"])
        kind = self.pick(["full", "no-memory", "no-logger", "null"], [12, 2, 1, 1])
        env, sink = fh.new_sink()
        cb = None if kind == "null" else fh.make_callbacks(env, logger=kind != "no-logger", memory=kind != "no-memory")
        logging_on = int(r() < 0.3)
        inst = fh.Instance.__new__(fh.Instance)
        inst.lib, inst.fn, inst.env, inst.log, inst.cb, inst.name, inst.time = lib, lib.fn, env, sink, cb, name, 0.0
        probe = Tracked(lib, inst, logging_on)
        args = (name, fmu_type, guid, resource, byref(cb) if cb is not None else None, int(r() < 0.5), logging_on)
        c = self.call(probe, "fmi2Instantiate", lib.fn["fmi2Instantiate"], args,
                      f"name={name!r:.30}, type={fmu_type}, guid_ok={guid == lib.guid.encode()}, cb={kind}",
                      component=False)
        valid_name = name is not None and name.strip() != b""
        try:
            (name or b"").decode("utf-8")
        except UnicodeDecodeError:
            valid_name = False
        # fmi2CoSimulation (1) always; fmi2ModelExchange (0) where the FMU declares it (TwoLinkArm)
        type_ok = fmu_type == 1 or (fmu_type == 0 and lib.md.modelExchange is not None)
        should = kind in ("full", "no-memory") and valid_name and type_ok and guid == lib.guid.encode()
        if bool(c) != should:
            self.violation("fmi2Instantiate " + ("accepted invalid arguments" if c else "refused valid arguments"),
                           name=repr(name), fmu_type=fmu_type, guid_ok=guid == lib.guid.encode(), callbacks=kind)
        if not c and kind in ("full", "no-memory") and not [x for x in sink if x.status == ERROR]:
            self.violation("fmi2Instantiate returned NULL without a logged reason", name=repr(name))
        if c and fmu_type == 0:
            # a Model Exchange instance: the Co-Simulation state model below does not apply to it
            # (tests/python/fmu/test_model_exchange.py covers it); free it at once
            self.call(None, "fmi2FreeInstance", lib.fn["fmi2FreeInstance"], (c,), "ME instance", component=False)
            self.instances_made += 1
            fh.drop_sink(env)
        elif c:
            inst.c = c
            self.instances_made += 1
            self.live.append(probe)
        else:
            fh.drop_sink(env)

    def act_free(self, tr=None):
        tr = tr or self.tracked()
        if tr is None or self.rng.random() < 0.05:
            lib = self.pick(self.libs)
            self.call(None, "fmi2FreeInstance", lib.fn["fmi2FreeInstance"], (), "NULL", component=None)
            return
        self.call(tr, "fmi2FreeInstance", tr.lib.fn["fmi2FreeInstance"], (), "", component=tr.inst.c)
        tr.inst.c = None
        fh.drop_sink(tr.inst.env)
        self.live.remove(tr)
        # its FMU states went with it (fmi2FreeInstance frees them): forget them everywhere
        freed = {h["ptr"] for h in tr.handles}
        for other in self.live:
            other.handles = [h for h in other.handles if h["ptr"] not in freed]

    def simple(self, tr, fname, args=(), describe="", next_state=None, illegal=None):
        self.in_state[tr.state] += 1
        status = self.call(tr, fname, tr.lib.fn[fname], args, describe, component=tr.inst.c)
        self.after(tr, fname, status, next_state, illegal)
        return status

    def act_setup(self, tr, valid=False):
        if valid or self.rng.random() < 0.85:
            start, stop = self.pick([0.0, 0.0, 0.0, 1.5, -1.0]), self.pick([None, "rel", "rel", "rel"])
        else:
            start = self.pick([0.0, NAN, INF, -INF, 1e300])
            stop = self.pick([None, start, start - 1.0 if math.isfinite(start) else 0.0, NAN, INF])
        if stop == "rel":
            stop = start + self.rng.uniform(0.01, 2.0)
        bad = not math.isfinite(start) or (stop is not None and not (math.isfinite(stop) and stop >= start))
        st = self.simple(tr, "fmi2SetupExperiment",
                         (int(self.rng.random() < 0.5), 1e-6, start, int(stop is not None), stop if stop is not None else 0.0),
                         f"start={start}, stop={stop}", illegal="a non-finite or inconsistent experiment" if bad else None)
        if st == OK:
            tr.start, tr.stop, tr.has_setup = start, stop, True

    def act_enter(self, tr):
        self.simple(tr, "fmi2EnterInitializationMode", next_state=INIT,
                    illegal=None if tr.has_setup else "EnterInitializationMode without SetupExperiment")

    def act_exit(self, tr):
        if self.simple(tr, "fmi2ExitInitializationMode", next_state=SC) == OK:
            tr.time = tr.start

    def act_terminate(self, tr):
        self.simple(tr, "fmi2Terminate", next_state=TERM)

    def act_reset(self, tr):
        if self.simple(tr, "fmi2Reset", next_state=INST) == OK:
            tr.has_setup, tr.stop, tr.start, tr.time = False, None, 0.0, 0.0

    def act_step(self, tr):
        if self.rng.random() < 0.85:
            h = self.pick([1e-3, 1e-3, 5e-5, 2e-3, 1e-2, 0.05, 1e-300, 5e-324])
        else:
            h = self.pick([0.0, -1e-3, -0.0, NAN, INF, -INF, 1e300, 1.5])
        if tr.stop is None and math.isfinite(h) and h > 0.1:
            h = 0.1  # see the module docs: unbounded steps are slow, not wrong
        t = tr.time if self.rng.random() < 0.9 else self.pick(
            [tr.time + 1e-3, tr.time - 1e-3, NAN, INF, -INF, 0.0, 1e300, tr.time + 1e-4 * max(abs(h), 1e-3)])
        illegal = None
        if not (math.isfinite(t) and math.isfinite(h)) or h <= 0:
            illegal = "a non-finite t/h or h <= 0"
        elif abs(t - tr.time) > 1e-5 * h + 1e-12 * max(1.0, abs(t)):
            illegal = "a communication point off the FMU's time"
        elif tr.stop is not None and t + h > tr.stop + 1e-5 * h + 1e-12 * max(1.0, abs(t)):
            illegal = "a step past stopTime"
        if tr.stop is not None and math.isfinite(h) and h > 2.0 and illegal is None:
            h = 2.0
        st = self.simple(tr, "fmi2DoStep", (t, h, int(self.rng.random() < 0.5)), f"t={t!r}, h={h!r}",
                         next_state=SC, illegal=illegal)
        if st == OK:
            tr.time = t + h

    def arrays(self, n, ctype, fill=None):
        """(pointer argument, buffer): NULL sometimes, else a buffer of at least n elements."""
        if n > 0 and self.rng.random() < 0.06:
            return None, None
        buf = (ctype * max(n, 1))()
        if fill is not None:
            for i, v in enumerate(fill):
                buf[i] = v
        return buf, buf

    def act_get_real(self, tr):
        n = self.pick([0, 1, 1, 2, 4, 7])
        picks = [self.vr_choice(tr) for _ in range(n)]
        vrs, vbuf = self.arrays(n, ctypes.c_uint, [p[0] for p in picks])
        vals, out = self.arrays(n, c_double)
        unknown = any(v is None for _, v in picks)
        illegal = "a NULL array" if n and (vrs is None or vals is None) else ("an unknown value reference" if unknown else None)
        st = self.simple(tr, "fmi2GetReal", (vrs, n, vals), f"vrs={[p[0] for p in picks]}", illegal=illegal)
        if st == OK and out is not None and not all(math.isfinite(out[i]) for i in range(n)):
            self.violation("fmi2GetReal returned a non-finite value with OK", values=[out[i] for i in range(n)])

    def act_set_real(self, tr):
        n = self.pick([0, 1, 1, 1, 2, 3])
        picks = [self.vr_choice(tr, setting=True) for _ in range(n)]
        values = [self.real_value(v) if v is not None else 0.0 for _, v in picks]
        vrs, _ = self.arrays(n, ctypes.c_uint, [p[0] for p in picks])
        vals, _ = self.arrays(n, c_double, values)
        illegal = None
        for (vr, v), x in zip(picks, values):
            if v is None:
                illegal = "an unknown value reference"
            elif v.causality == "output":
                illegal = "a value for an output"
            elif not math.isfinite(x) or not v.min <= x <= v.max:
                illegal = "a non-finite or out-of-range value"
            elif tr.state == SC and v.causality == "parameter" and v.variability == "fixed":
                illegal = "a fixed parameter after initialization"
        if n and (vrs is None or vals is None):
            illegal = "a NULL array"
        self.simple(tr, "fmi2SetReal", (vrs, n, vals), f"{[(p[0], x) for p, x in zip(picks, values)]}", illegal=illegal)

    def act_boolean(self, tr):
        setting = self.rng.random() < 0.5
        n = self.pick([0, 1, 1, 2])
        picks = [self.vr_choice(tr, "Boolean") for _ in range(n)]
        vrs, _ = self.arrays(n, ctypes.c_uint, [p[0] for p in picks])
        vals, _ = self.arrays(n, c_int, [self.pick([0, 1, 1, 2, -1]) for _ in range(n)])
        illegal = "a NULL array" if n and (vrs is None or vals is None) else None
        if any(v is None for _, v in picks):
            illegal = "an unknown value reference"
        if setting and tr.state == SC and any(v is not None and v.variability == "fixed" for _, v in picks):
            illegal = illegal or "a fixed parameter after initialization"
        fname = "fmi2SetBoolean" if setting else "fmi2GetBoolean"
        self.simple(tr, fname, (vrs, n, vals), f"vrs={[p[0] for p in picks]}", illegal=illegal)

    def act_integer_string(self, tr):
        fname = self.pick(["fmi2GetInteger", "fmi2SetInteger", "fmi2GetString", "fmi2SetString"])
        n = self.pick([0, 0, 1, 2])
        chosen = [self.rng.randrange(0, 5) for _ in range(n)]
        vrs, _ = self.arrays(n, ctypes.c_uint, chosen)
        if "String" in fname:
            vals = (c_char_p * max(n, 1))(*([b"s", None][: n] if n else []))
        else:
            vals = (c_int * max(n, 1))()  # zeros
        if n and self.rng.random() < 0.1:
            vals = None
        illegal = "a value reference of a type the FMU has none of" if n else None
        if "Integer" in fname and n:
            # the Integer parameters (law, encoder_counts, noise_seed, ...) are real targets
            ints = {v.vr: v for v in tr.lib.vars if v.type == "Integer"}
            picks = [ints.get(vr) for vr in chosen]
            if vrs is None or vals is None:
                illegal = "a NULL array"
            elif any(v is None for v in picks):
                illegal = "an unknown Integer value reference"
            elif fname == "fmi2SetInteger" and any(v.causality == "output" for v in picks):
                illegal = "a value for an output"
            elif fname == "fmi2SetInteger" and any(not v.min <= 0 <= v.max for v in picks):
                illegal = "an out-of-range value"
            elif fname == "fmi2SetInteger" and tr.state == SC and any(v.variability == "fixed" for v in picks):
                illegal = "a fixed parameter after initialization"
            else:
                illegal = None
        self.simple(tr, fname, (vrs, n, vals), f"n={n}", illegal=illegal)

    def handle_choice(self, tr):
        """(pointer, kind, meta): own handle, another instance's of the same FMU, NULL, garbage,
        another FMU's."""
        same = [(h, o) for o in self.live if o.lib is tr.lib for h in o.handles]
        foreign = [h for o in self.live if o.lib is not tr.lib for h in o.handles]
        r = self.rng.random()
        if tr.handles and r < 0.75:
            h = self.pick(tr.handles)
            return h["ptr"], "own", h["meta"]
        if same and r < 0.85:
            h, _ = self.pick(same)
            return h["ptr"], "same-fmu", h["meta"]
        if foreign and r < 0.9:
            return self.pick(foreign)["ptr"], "foreign", None
        if r < 0.95:
            return ctypes.addressof(self.garbage), "garbage", None
        return None, "null", None

    def act_get_state(self, tr):
        r = self.rng.random()
        if r < 0.02:
            self.simple(tr, "fmi2GetFMUstate", (None,), "NULL slot", illegal="a NULL slot")
            return
        if r < 0.12 and tr.handles:
            h = self.pick(tr.handles)
            slot = c_void_p(h["ptr"])
            if self.simple(tr, "fmi2GetFMUstate", (byref(slot),), "into own handle") == OK:
                h["meta"] = tr.meta_before
            return
        if r < 0.14:
            slot = c_void_p(ctypes.addressof(self.garbage))
            self.simple(tr, "fmi2GetFMUstate", (byref(slot),), "into garbage", illegal="a garbage handle")
            return
        if len(tr.handles) >= MAX_HANDLES:
            self.act_free_state(tr, tr.handles[0])
        meta = tr.meta()
        slot = c_void_p()
        if self.simple(tr, "fmi2GetFMUstate", (byref(slot),), "new") == OK:
            tr.handles.append({"ptr": slot.value, "meta": meta})

    def act_set_state(self, tr):
        ptr, kind, meta = self.handle_choice(tr)
        illegal = None if kind in ("own", "same-fmu") else f"a {kind} FMU state"
        st = self.simple(tr, "fmi2SetFMUstate", (ptr,), kind, illegal=illegal)
        if st == OK and meta is not None:
            tr.restore_meta(meta)

    def act_free_state(self, tr, handle=None):
        if handle is None:
            r = self.rng.random()
            if r < 0.1:
                self.simple(tr, "fmi2FreeFMUstate", (None,), "NULL slot")
                return
            if r < 0.2:
                self.simple(tr, "fmi2FreeFMUstate", (byref(c_void_p()),), "*slot NULL")
                return
            if r < 0.3 or not tr.handles:
                slot = c_void_p(ctypes.addressof(self.garbage))
                self.simple(tr, "fmi2FreeFMUstate", (byref(slot),), "garbage", illegal="a garbage handle")
                return
            handle = self.pick(tr.handles)
        slot = c_void_p(handle["ptr"])
        st = self.simple(tr, "fmi2FreeFMUstate", (byref(slot),), "own")
        if st == OK:
            tr.handles.remove(handle)
            if slot.value is not None:
                self.violation("fmi2FreeFMUstate did not clear the slot")
        elif tr.state != ERR or st != ERROR:
            pass

    def act_serialize(self, tr):
        ptr, kind, meta = self.handle_choice(tr)
        size = c_size_t(0)
        null_size = self.rng.random() < 0.03
        st = self.simple(tr, "fmi2SerializedFMUstateSize", (ptr, None if null_size else byref(size)), kind,
                         illegal=None if kind in ("own", "same-fmu") and not null_size else "a bad handle or NULL size")
        if st != OK:
            return
        n = size.value
        wrong = self.pick([0] * 12 + [1, -1])
        buf = create_string_buffer(max(n + 1, 1))
        use_null = self.rng.random() < 0.03
        st = self.simple(tr, "fmi2SerializeFMUstate", (ptr, None if use_null else buf, max(n + wrong, 0)), f"{kind}, size {n + wrong}",
                         illegal="a wrong size or NULL buffer" if wrong or use_null else None)
        if st == OK and len(self.blobs) < 50:
            self.blobs.append((tr.lib, buf.raw[:n], meta))

    def act_deserialize(self, tr):
        mine = [b for b in self.blobs if b[0] is tr.lib]
        theirs = [b for b in self.blobs if b[0] is not tr.lib]
        r = self.rng.random()
        meta, illegal = None, None
        if mine and r < 0.7:
            _, data, meta = self.pick(mine)
            kind = "valid"
        elif mine and r < 0.85:
            _, data, _ = self.pick(mine)
            how = self.pick(["truncate", "flip", "extend", "zero"])
            if how == "truncate":
                data = data[: self.rng.randrange(0, len(data))]
            elif how == "flip":
                b = bytearray(data)
                i = self.rng.randrange(len(b) * 8)
                b[i // 8] ^= 1 << (i % 8)
                data = bytes(b)
            elif how == "extend":
                data = data + bytes([self.rng.randrange(256)])
            else:
                data = b""
            kind, illegal = how, f"{how}d bytes"
        elif theirs and r < 0.92:
            data, kind, illegal = self.pick(theirs)[1], "foreign", "another FMU's bytes"
        else:
            data = bytes(self.rng.getrandbits(8) for _ in range(self.rng.randrange(0, 400)))
            kind, illegal = "random", "random bytes"
        slot_kind = self.pick(["new", "new", "new", "new", "own", "own", "null"][: 7 if self.rng.random() < 0.3 else 6])
        if slot_kind == "own" and tr.handles:
            h = self.pick(tr.handles)
            slot = c_void_p(h["ptr"])
        else:
            h, slot = None, c_void_p()
        buf = create_string_buffer(data, len(data)) if data else (None if self.rng.random() < 0.5 else create_string_buffer(1))
        st = self.simple(tr, "fmi2DeSerializeFMUstate", (buf, len(data), None if slot_kind == "null" else byref(slot)),
                         f"{kind} ({len(data)} bytes) into {slot_kind}",
                         illegal=illegal or ("a NULL slot" if slot_kind == "null" else None))
        if st == OK:
            if h is not None:
                h["meta"] = meta
            elif len(tr.handles) < MAX_HANDLES:
                tr.handles.append({"ptr": slot.value, "meta": meta})
            else:  # keep the pool bounded
                self.call(tr, "fmi2FreeFMUstate", tr.lib.fn["fmi2FreeFMUstate"], (byref(slot),), "overflow",
                          component=tr.inst.c)

    def act_unsupported(self, tr):
        fname = self.pick(sorted(UNSUPPORTED))
        d = (c_double * 4)()
        vr = (ctypes.c_uint * 4)()
        o = (c_int * 4)(1, 1, 1, 1)
        args = {"fmi2GetDirectionalDerivative": (vr, 1, vr, 1, d, d), "fmi2SetRealInputDerivatives": (vr, 1, o, d),
                "fmi2GetRealOutputDerivatives": (vr, 1, o, d), "fmi2CancelStep": ()}[fname]
        self.simple(tr, fname, args, "")

    def act_status(self, tr):
        fname = self.pick(["fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus",
                           "fmi2GetStringStatus"])
        kind = self.pick([0, 1, 2, 3, 3, 2, 99, -1])
        ctype = {"fmi2GetRealStatus": c_double, "fmi2GetStringStatus": c_char_p}.get(fname, c_int)
        value = ctype()
        null = self.rng.random() < 0.05
        st = self.simple(tr, fname, (kind, None if null else byref(value)), f"kind={kind}", illegal="a NULL value" if null else None)
        if st == OK and fname == "fmi2GetRealStatus" and not math.isfinite(value.value):
            self.violation("fmi2GetRealStatus returned a non-finite time with OK", value=value.value)
        if st == OK and fname not in ("fmi2GetRealStatus", "fmi2GetBooleanStatus"):
            self.violation(f"{fname} returned OK for a status this FMU cannot provide", kind=kind)

    def act_debug_logging(self, tr):
        on = int(self.rng.random() < 0.7)
        n = self.pick([0, 0, 1, 2, 3])
        names = [self.pick([b"logEvents", b"logStatusWarning", b"logStatusError", b"logAll", b"nope", b"%n%s", None])
                 for _ in range(n)]
        arr = (c_char_p * max(n, 1))(*names) if self.rng.random() > 0.05 else None
        bad = n and (arr is None or any(x is None or x not in LOG_CATEGORIES for x in names))
        st = self.simple(tr, "fmi2SetDebugLogging", (on, n, arr), f"on={on}, {names}",
                         illegal="a NULL or unknown category" if bad else None)
        if st == OK and (n == 0 or any(x in ERROR_BIT_CATEGORIES for x in names)):
            tr.error_logging = bool(on)

    def act_null_component(self):
        lib = self.pick(self.libs)
        fname = self.pick([f for f in fh.PROTOTYPES if f not in CLASS_FUNCTIONS and f != "fmi2FreeInstance"])
        nargs = len(fh.PROTOTYPES[fname][1]) - 1
        argtypes = fh.PROTOTYPES[fname][1][1:]
        args = tuple(0.0 if t is c_double else 0 if t in (c_int, c_size_t) else None for t in argtypes)
        assert len(args) == nargs
        component = self.pick([None, ctypes.addressof(self.garbage)])
        st = self.call(None, fname, lib.fn[fname], args, "NULL/garbage component", component=component)
        self.must_be_error(st, fname, "a NULL or garbage component")

    def act_class(self):
        lib = self.pick(self.libs)
        if self.call(None, "fmi2GetVersion", lib.fn["fmi2GetVersion"], (), "", component=False) != b"2.0":
            self.violation("fmi2GetVersion is not 2.0")
        if self.call(None, "fmi2GetTypesPlatform", lib.fn["fmi2GetTypesPlatform"], (), "", component=False) != b"default":
            self.violation("fmi2GetTypesPlatform is not default")

    def act_drive(self, tr):
        """Pushes an instance along the happy path (so that deep states are reached often)."""
        if tr.state == INST:
            if not tr.has_setup:
                self.act_setup(tr, valid=True)
            else:
                self.act_enter(tr)
        elif tr.state == INIT:
            self.act_exit(tr)
        elif tr.state == SC and self.rng.random() < 0.1:
            self.act_terminate(tr)
        elif tr.state == SC:
            inputs = [v for v in tr.lib.inputs]
            vrs = (ctypes.c_uint * len(inputs))(*[v.vr for v in inputs])
            vals = (c_double * len(inputs))(*[self.rng.uniform(-0.5, 0.5) for _ in inputs])
            self.simple(tr, "fmi2SetReal", (vrs, len(inputs), vals), "inputs")
            if tr.state == SC:
                self.act_step(tr)
        elif tr.state == ERR:
            if tr.handles and self.rng.random() < 0.5:
                self.act_set_state(tr)
            else:
                self.act_reset(tr)
        elif self.rng.random() < 0.3:  # terminated
            self.act_reset(tr)
        else:
            self.pick([self.act_get_real, self.act_status, self.act_get_state, self.act_serialize])(tr)

    ACTIONS = [  # (weight, method, the FMI function whose table row it follows, or None)
        (2, "act_instantiate", None), (1, "act_free", None), (3, "act_setup", "fmi2SetupExperiment"),
        (3, "act_enter", "fmi2EnterInitializationMode"), (3, "act_exit", "fmi2ExitInitializationMode"),
        (2, "act_terminate", "fmi2Terminate"), (1, "act_reset", "fmi2Reset"), (10, "act_step", "fmi2DoStep"),
        (8, "act_get_real", "fmi2GetReal"), (8, "act_set_real", "fmi2SetReal"), (2, "act_boolean", "fmi2SetBoolean"),
        (2, "act_integer_string", "fmi2SetInteger"), (4, "act_get_state", "fmi2GetFMUstate"),
        (3, "act_set_state", "fmi2SetFMUstate"), (2, "act_free_state", "fmi2FreeFMUstate"),
        (3, "act_serialize", "fmi2SerializeFMUstate"), (4, "act_deserialize", "fmi2DeSerializeFMUstate"),
        (1, "act_unsupported", None), (3, "act_status", "fmi2GetRealStatus"),
        (1, "act_debug_logging", "fmi2SetDebugLogging"), (0.5, "act_null_component", None), (0.5, "act_class", None),
    ]
    ILLEGAL_WEIGHT = 0.08  # relative weight of an action the table forbids in the current state

    def step(self):
        tr = self.tracked()
        if tr is None:
            self.act_instantiate()
            return
        tr.meta_before = tr.meta()
        if self.rng.random() < 0.3:
            self.act_drive(tr)
            return
        weights = [w * (1.0 if f is None or tr.state in SPEC_ALLOWED[f] else self.ILLEGAL_WEIGHT)
                   for w, _, f in self.ACTIONS]
        _, name, f = self.rng.choices(self.ACTIONS, weights=weights)[0]
        if name in ("act_instantiate", "act_null_component", "act_class"):
            getattr(self, name)()
        else:
            getattr(self, name)(tr)

    def run(self, calls=None, seconds=None):
        t0 = time.perf_counter()
        while True:
            if calls is not None and self.calls >= calls:
                break
            if seconds is not None and time.perf_counter() - t0 >= seconds:
                break
            self.step()
        for tr in list(self.live):
            self.act_free(tr)
        return time.perf_counter() - t0

    def summary(self, elapsed):
        return {
            "seed": self.seed, "calls": self.calls, "seconds": round(elapsed, 2),
            "calls_per_second": round(self.calls / elapsed) if elapsed else None,
            "instances": self.instances_made, "errors": self.errors, "errors_with_a_logged_message": self.errors_logged,
            "statuses": dict(self.statuses), "calls_by_state": dict(self.in_state),
            "entered_error_by": dict(self.entered_error.most_common(12)), "by_function": dict(sorted(self.by_function.items())),
            "slowest_call_s": round(self.slowest[0], 4), "slowest_call": self.slowest[1],
            "violation_count": len(self.violations), "violations": self.violations[:20],
        }


def main(argv=None):
    version = argparse.ArgumentParser(add_help=False)
    version.add_argument("--fmi-version", choices=("2", "3"), default="2",
                         help="2: the FMI 2.0 FMUs of target/fmu (this module); 3: the FMI 3.0 packages (support.fuzz3)")
    known, rest = version.parse_known_args(argv)
    if known.fmi_version == "3":
        from support import fuzz3

        return fuzz3.main(rest)
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], parents=[version])
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--calls", type=int, default=None, help="number of calls (default 5000 unless --seconds)")
    ap.add_argument("--seconds", type=float, default=None, help="run for this long instead")
    ap.add_argument("--fmu-dir", default=str(fh.DEFAULT_FMU_DIR))
    ap.add_argument("--models", nargs="+", default=fh.MODELS)
    ap.add_argument("--trace", default=None, help="write every call to this file before making it")
    args = ap.parse_args(argv)
    if args.calls is None and args.seconds is None:
        args.calls = 5000
    fuzzer = Fuzzer(args.seed, Path(args.fmu_dir), args.models, args.trace)
    elapsed = fuzzer.run(args.calls, args.seconds)
    print(json.dumps(fuzzer.summary(elapsed), indent=1))
    return 1 if fuzzer.violations else 0


if __name__ == "__main__":
    sys.exit(main())
