"""The one FMI 2.0 Co-Simulation layer of the project (ctypes over fmpy's loaded binaries).

Two levels, sharing the loader, the raw function table, the logger and the status names:

- ``Library(model, fmu_dir)`` (cached: ``library(model)``) extracts ``<fmu_dir>/<model>.fmu``,
  reads its modelDescription.xml and loads the binary with fmpy (``fmpy.fmi2.FMU2Slave``); the
  34 functions are re-typed with ``void*`` pointer arguments (``PROTOTYPES``), so that a caller
  can pass NULL, garbage or exact buffers and gets the bare ``fmi2Status`` back (fmpy's wrappers
  raise, which would hide the status). ``Instance(lib, ...)`` is one raw ``fmi2Component`` with
  its own log (``LogRecord`` list). This is what the conformance tests and their fuzzer use (the
  spec's rules they check the FMUs against live with them, in tests/python/support).
- ``Slave(path)`` is one instantiated FMU for a master: fmpy's ``FMU2Slave`` wrappers (raising
  ``FMICallException``) for the set-up calls, name-based ``set``/``get`` (Real, Integer,
  Boolean), a text log, and the raw ``fmi2SetReal``/``fmi2GetReal``/``fmi2DoStep`` pointers
  of the same table for the master's inner loop.

Log messages: fmpy formats the FMU's printf-style messages in a native proxy
(``fmpy.logging.addLoggerProxy``) that keeps ONE global pointer to the Python logger (the last
one registered receives every FMU's messages in the process). So every callbacks struct made
here registers the same Python function, and messages are routed by ``componentEnvironment``
(a unique integer per instance) to that instance's sink.
"""

from __future__ import annotations

import atexit
import collections
import ctypes
import functools
import itertools
import math
import shutil
import weakref
from ctypes import CFUNCTYPE, byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy

from .paths import DEFAULT_FMU_DIR, MODELS, fmu_path  # noqa: F401  (re-exported)

# --- status ------------------------------------------------------------------------------------
OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
# The one spelling of fmi2Status values (fmi2OK, fmi2Warning, ... without the prefix).
STATUS_NAMES = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]

# fmi2StatusKind
DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED_KIND = range(4)


def status_name(status: int) -> str:
    return STATUS_NAMES[status] if 0 <= status < len(STATUS_NAMES) else str(status)


# --- the 34 functions, raw -------------------------------------------------------------------
P = c_void_p
# name: (restype, argtypes). Pointers are void* so that NULL/garbage/exact buffers (or plain
# integer addresses into numpy arrays) can be passed.
PROTOTYPES = {
    "fmi2GetTypesPlatform": (c_char_p, ()),
    "fmi2GetVersion": (c_char_p, ()),
    "fmi2SetDebugLogging": (c_int, (P, c_int, c_size_t, P)),
    "fmi2Instantiate": (P, (P, c_int, P, P, P, c_int, c_int)),
    "fmi2FreeInstance": (None, (P,)),
    "fmi2SetupExperiment": (c_int, (P, c_int, c_double, c_double, c_int, c_double)),
    "fmi2EnterInitializationMode": (c_int, (P,)),
    "fmi2ExitInitializationMode": (c_int, (P,)),
    "fmi2Terminate": (c_int, (P,)),
    "fmi2Reset": (c_int, (P,)),
    "fmi2GetReal": (c_int, (P, P, c_size_t, P)),
    "fmi2GetInteger": (c_int, (P, P, c_size_t, P)),
    "fmi2GetBoolean": (c_int, (P, P, c_size_t, P)),
    "fmi2GetString": (c_int, (P, P, c_size_t, P)),
    "fmi2SetReal": (c_int, (P, P, c_size_t, P)),
    "fmi2SetInteger": (c_int, (P, P, c_size_t, P)),
    "fmi2SetBoolean": (c_int, (P, P, c_size_t, P)),
    "fmi2SetString": (c_int, (P, P, c_size_t, P)),
    "fmi2GetFMUstate": (c_int, (P, P)),
    "fmi2SetFMUstate": (c_int, (P, P)),
    "fmi2FreeFMUstate": (c_int, (P, P)),
    "fmi2SerializedFMUstateSize": (c_int, (P, P, P)),
    "fmi2SerializeFMUstate": (c_int, (P, P, P, c_size_t)),
    "fmi2DeSerializeFMUstate": (c_int, (P, P, c_size_t, P)),
    "fmi2GetDirectionalDerivative": (c_int, (P, P, c_size_t, P, c_size_t, P, P)),
    "fmi2SetRealInputDerivatives": (c_int, (P, P, c_size_t, P, P)),
    "fmi2GetRealOutputDerivatives": (c_int, (P, P, c_size_t, P, P)),
    "fmi2DoStep": (c_int, (P, c_double, c_double, c_int)),
    "fmi2CancelStep": (c_int, (P,)),
    "fmi2GetStatus": (c_int, (P, c_int, P)),
    "fmi2GetRealStatus": (c_int, (P, c_int, P)),
    "fmi2GetIntegerStatus": (c_int, (P, c_int, P)),
    "fmi2GetBooleanStatus": (c_int, (P, c_int, P)),
    "fmi2GetStringStatus": (c_int, (P, c_int, P)),
}
assert len(PROTOTYPES) == 34


def raw_functions(slave: FMU2Slave) -> dict:
    """The 34 functions of the binary fmpy loaded for ``slave``, typed by ``PROTOTYPES``."""
    out = {}
    for name, (restype, argtypes) in PROTOTYPES.items():
        address = ctypes.cast(getattr(slave.dll, name), c_void_p).value
        out[name] = CFUNCTYPE(restype, *argtypes)(address)
    return out


# --- logging ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class LogRecord:
    instance_name: bytes | None
    status: int
    category: bytes | None
    message: bytes

    @property
    def text(self) -> str:
        return self.message.decode("utf-8", "replace")

    def __str__(self):
        cat = (self.category or b"").decode("utf-8", "replace")
        return f"[{status_name(self.status)}] ({cat}) {self.text}"


# componentEnvironment -> a list (LogRecords are appended) or a callable(status, category, message)
_SINKS: dict = {}
_ENV_IDS = itertools.count(1)
_MESSAGE_SEQ = itertools.count()
# messages whose componentEnvironment is not a live instance's (e.g. fmpy.simulate_fmu's)
UNROUTED: collections.deque = collections.deque(maxlen=1000)


def deliver_message(env, instance_name, status, category, message):
    """Hands one logged message to the sink of instance environment ``env`` (shared with the FMI 3.0
    layer, whose logger receives formatted messages); never raises into C."""
    try:
        sink = _SINKS.get(env or 0)
        if callable(sink):
            sink(int(status), category, message)
            return
        if sink is None:
            sink = UNROUTED
        sink.append(LogRecord(instance_name, int(status), category, message or b""))
    except Exception:  # never raise into C
        pass


_LOGGER = fmi2CallbackLoggerTYPE(deliver_message)
_ALLOCATE = fmi2CallbackAllocateMemoryTYPE(calloc)
_FREE = fmi2CallbackFreeMemoryTYPE(free)


def make_callbacks(env: int, logger: bool = True, memory: bool = True) -> fmi2CallbackFunctions:
    """An fmi2CallbackFunctions struct whose logger routes to ``_SINKS[env]``."""
    cb = fmi2CallbackFunctions()
    if logger:
        cb.logger = _LOGGER
    if memory:
        cb.allocateMemory = _ALLOCATE
        cb.freeMemory = _FREE
    cb.componentEnvironment = env
    if logger:
        addLoggerProxy(byref(cb))  # replaces cb.logger by the native vsnprintf proxy
    return cb


def new_sink(sink=None) -> tuple[int, list]:
    """A fresh componentEnvironment id and its sink (a new list unless ``sink`` is given)."""
    env = next(_ENV_IDS)
    sink = [] if sink is None else sink
    _SINKS[env] = sink
    return env, sink


def drop_sink(env: int):
    _SINKS.pop(env, None)


# --- errors --------------------------------------------------------------------------------------
class CosimError(FMICallException):
    """An FMI call failed during a (co-)simulation (an ``FMICallException`` with context).

    Attributes: ``model`` (FMU that failed), ``function`` (FMI function), ``status``,
    ``time`` (communication point reached, s), ``messages`` (the FMUs' logged messages),
    ``result`` (the partial Result up to ``time``, or None).
    """

    def __init__(self, model, function, status, time_reached, messages, result=None):
        text = (
            f"{model}: {function} returned {status_name(status)} at t = {time_reached:.9g} s"
            + ("; FMU log:\n  " + "\n  ".join(messages) if messages else "; the FMU logged nothing")
        )
        Exception.__init__(self, text)
        self.model = model
        self.function = function
        self.status = status
        self.time = time_reached
        self.messages = list(messages)
        self.result = result


# --- one FMU binary, raw -------------------------------------------------------------------------
@dataclass
class Var:
    name: str
    vr: int
    type: str  # "Real" | "Integer" | "Boolean"
    causality: str
    variability: str
    start: float | int | bool | None
    min: float
    max: float


def _start(v):
    if v.start is None:
        return None
    if v.type == "Boolean":
        return v.start in ("true", "1", True)
    if v.type == "Integer":
        return int(v.start)
    return float(v.start)


class Library:
    """One FMU: extracted, described, its binary loaded by fmpy, its 34 functions raw."""

    def __init__(self, model: str, fmu_dir: Path | str | None = None):
        self.model = model
        self.path = fmu_path(model, fmu_dir).resolve()
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path} not found -- build the FMUs with tools/package")
        self.md = read_model_description(str(self.path))
        self.guid = self.md.guid
        self.identifier = self.md.coSimulation.modelIdentifier
        self.unzipdir = extract(str(self.path))
        atexit.register(shutil.rmtree, self.unzipdir, True)
        self.slave = FMU2Slave(guid=self.guid, unzipDirectory=self.unzipdir,
                               modelIdentifier=self.identifier, instanceName=self.identifier)
        self.so_path = Path(self.unzipdir, "binaries", "linux64", f"{self.identifier}.so")
        self.resource_uri = Path(self.unzipdir, "resources").as_uri()
        self.fn = raw_functions(self.slave)
        self.vars: list[Var] = []
        for v in self.md.modelVariables:
            lo = float(v.min) if v.min is not None else -math.inf
            hi = float(v.max) if v.max is not None else math.inf
            self.vars.append(Var(v.name, v.valueReference, v.type, v.causality, v.variability, _start(v), lo, hi))
        self.by_name = {v.name: v for v in self.vars}
        reals = [v for v in self.vars if v.type == "Real"]
        self.inputs = [v for v in reals if v.causality == "input"]
        self.outputs = [v for v in reals if v.causality == "output"]
        self.parameters = [v for v in reals if v.causality == "parameter"]
        self.fixed = [v for v in self.parameters if v.variability == "fixed"]
        self.tunable = [v for v in self.parameters if v.variability == "tunable"]
        self.booleans = [v for v in self.vars if v.type == "Boolean"]
        self.integers = [v for v in self.vars if v.type == "Integer"]
        self.settable_reals = self.inputs + self.parameters
        self.output_vrs = [v.vr for v in self.outputs]
        assert all(v.type in ("Real", "Integer", "Boolean") for v in self.vars), "layer knows Real/Integer/Boolean"

    def vr(self, name: str) -> int:
        return self.by_name[name].vr

    def unknown_vr(self, type_="Real") -> int:
        used = {v.vr for v in self.vars if v.type == type_}
        return max(used, default=-1) + 1

    def __repr__(self):
        return f"Library({self.model})"


@functools.lru_cache(maxsize=None)
def library(model: str, fmu_dir: str | None = None) -> Library:
    return Library(model, fmu_dir)


# --- arrays ----------------------------------------------------------------------------------
def uints(values):
    values = list(values)
    return (c_uint * max(1, len(values)))(*values)


def doubles(values):
    values = list(values)
    return (c_double * max(1, len(values)))(*values)


def ints(values):
    values = list(values)
    return (c_int * max(1, len(values)))(*values)


def bits(values) -> bytes:
    """The exact bytes of a float64 array: equality of bits() is bitwise equality."""
    return np.ascontiguousarray(np.asarray(values, dtype=np.float64)).tobytes()


# --- one raw instance ----------------------------------------------------------------------------
class FmuStateCalls:
    """The six FMU-state functions of an instance (callable as ``self(c_name, *args)``), for either FMI
    version: ``STATE_FUNCTIONS`` names them (get, set, free, size, serialize, deserialize)."""

    STATE_FUNCTIONS: tuple = ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate",
                              "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate")

    def get_state(self, handle=None):
        slot = c_void_p(handle)
        status = self(self.STATE_FUNCTIONS[0], byref(slot))
        return status, slot.value

    def set_state(self, handle):
        return self(self.STATE_FUNCTIONS[1], handle)

    def free_state(self, handle):
        slot = c_void_p(handle)
        status = self(self.STATE_FUNCTIONS[2], byref(slot))
        return status, slot.value

    def serialize(self, handle):
        size = c_size_t(0)
        status = self(self.STATE_FUNCTIONS[3], handle, byref(size))
        if status != OK:
            return status, None
        buf = ctypes.create_string_buffer(size.value)
        status = self(self.STATE_FUNCTIONS[4], handle, buf, size.value)
        return status, (buf.raw if status == OK else None)

    def deserialize(self, data: bytes, handle=None):
        slot = c_void_p(handle)
        buf = ctypes.create_string_buffer(data, len(data)) if data else None
        status = self(self.STATE_FUNCTIONS[5], buf, len(data), byref(slot))
        return status, slot.value

    def snapshot_bytes(self) -> bytes:
        """The serialized current FMU state (its handle freed again)."""
        status, handle = self.get_state()
        assert status == OK, f"{self.STATE_FUNCTIONS[0]} -> {status_name(status)}: {self.log[-3:]}"
        try:
            status, data = self.serialize(handle)
            assert status == OK, f"{self.STATE_FUNCTIONS[4]} -> {status_name(status)}"
            return data
        finally:
            self.free_state(handle)

    def restore_bytes(self, data: bytes):
        status, handle = self.deserialize(data)
        assert status == OK, f"{self.STATE_FUNCTIONS[5]} -> {status_name(status)}: {self.log[-3:]}"
        try:
            status = self.set_state(handle)
            assert status == OK, f"{self.STATE_FUNCTIONS[1]} -> {status_name(status)}: {self.log[-3:]}"
        finally:
            self.free_state(handle)


class Instance(FmuStateCalls):
    """One fmi2Component. ``inst(fname, *args)`` calls the raw C function with the component
    as first argument and returns its status; typed helpers below. ``inst.log`` holds the
    LogRecords the FMU logged for this instance; ``inst.mark()``/``inst.since(mark)`` slice it."""

    def __init__(self, lib: Library, name: str | bytes | None = "inst", *, guid=None, fmu_type=1,
                 resource="default", logging_on=False, visible=False, callbacks=None,
                 logger=True, memory=True, must_succeed=True):
        self.lib, self.fn = lib, lib.fn
        self.env, self.log = new_sink()
        self.cb = callbacks if callbacks is not None else make_callbacks(self.env, logger, memory)
        if isinstance(name, str):
            name = name.encode()
        if guid is None:
            guid = lib.guid
        if isinstance(guid, str):
            guid = guid.encode()
        if resource == "default":
            resource = lib.resource_uri
        if isinstance(resource, str):
            resource = resource.encode()
        self.name = name
        cb_arg = byref(self.cb) if self.cb is not False else None
        self.c = self.fn["fmi2Instantiate"](name, fmu_type, guid, resource, cb_arg,
                                            int(visible), int(logging_on))
        if must_succeed and not self.c:
            raise RuntimeError(f"{lib.model}: fmi2Instantiate returned NULL; log: "
                               + "; ".join(map(str, self.log)))
        self.time = 0.0

    # -- raw ------------------------------------------------------------------------------
    def __call__(self, fname: str, *args):
        return self.fn[fname](self.c, *args)

    def mark(self) -> int:
        return len(self.log)

    def since(self, mark: int) -> list[LogRecord]:
        return self.log[mark:]

    def errors_since(self, mark: int) -> list[LogRecord]:
        return [r for r in self.log[mark:] if r.status >= ERROR]

    def free(self):
        if self.c:
            self.fn["fmi2FreeInstance"](self.c)
            self.c = None
        drop_sink(self.env)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()

    # -- typed helpers ----------------------------------------------------------------------
    def setup(self, start=0.0, stop=None, tolerance=None):
        return self("fmi2SetupExperiment", int(tolerance is not None), tolerance or 0.0,
                    float(start), int(stop is not None), float(stop if stop is not None else 0.0))

    def enter(self):
        return self("fmi2EnterInitializationMode")

    def exit(self):
        return self("fmi2ExitInitializationMode")

    def terminate(self):
        return self("fmi2Terminate")

    def reset(self):
        return self("fmi2Reset")

    def do_step(self, t, h, no_set_prior=1):
        return self("fmi2DoStep", float(t), float(h), int(no_set_prior))

    def step(self, h):
        """DoStep at the tracked time; advances it on success."""
        status = self.do_step(self.time, h)
        if status <= WARNING:
            self.time = self.time + h
        return status

    def get_real(self, vrs):
        vrs = list(vrs)
        out = (c_double * max(1, len(vrs)))()
        status = self("fmi2GetReal", uints(vrs), len(vrs), out)
        return status, list(out)[: len(vrs)]

    def set_real(self, vrs, values):
        vrs, values = list(vrs), list(values)
        return self("fmi2SetReal", uints(vrs), len(vrs), doubles(values))

    def get_integer(self, vrs):
        vrs = list(vrs)
        out = (c_int * max(1, len(vrs)))()
        status = self("fmi2GetInteger", uints(vrs), len(vrs), out)
        return status, list(out)[: len(vrs)]

    def set_integer(self, vrs, values):
        vrs, values = list(vrs), [int(v) for v in values]
        return self("fmi2SetInteger", uints(vrs), len(vrs), ints(values))

    def get_boolean(self, vrs):
        vrs = list(vrs)
        out = (c_int * max(1, len(vrs)))()
        status = self("fmi2GetBoolean", uints(vrs), len(vrs), out)
        return status, list(out)[: len(vrs)]

    def set_boolean(self, vrs, values):
        vrs, values = list(vrs), [int(v) for v in values]
        return self("fmi2SetBoolean", uints(vrs), len(vrs), ints(values))

    def outputs(self):
        status, values = self.get_real(self.lib.output_vrs)
        if status != OK:
            raise AssertionError(f"{self.lib.model}: fmi2GetReal(outputs) -> {status_name(status)}; "
                                 + "; ".join(map(str, self.log[-5:])))
        return values



# --- one instance for a master -------------------------------------------------------------------
def merged_messages(*slaves):
    """The log messages of several Slaves, in the order they were logged."""
    pairs = [p for s in slaves if s is not None for p in s.ordered_messages()]
    return [text for _, text in sorted(pairs)]


class Slave:
    """One instantiated FMI 2 co-simulation FMU, with name-based access and a log.

    ``Slave(path)`` extracts the FMU, reads its model description, loads the binary
    (``fmpy.fmi2.FMU2Slave``) and instantiates it with a logger that records every message
    the FMU logs into ``self.messages``. Use ``close()`` (or a ``with`` block) to free it.
    ``set_real_raw``/``get_real_raw``/``do_step_raw``: the raw C functions (``PROTOTYPES``).
    """

    _instance_ids = itertools.count(1)

    def __init__(self, path, instance_name=None, logging_on=False, max_messages=2000):
        self.path = Path(path).resolve()
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path} not found (build the FMUs with tools/package)")
        self.md = read_model_description(str(self.path))
        self.model = self.md.coSimulation.modelIdentifier
        self.variables = {v.name: v for v in self.md.modelVariables}
        self.vr = {v.name: v.valueReference for v in self.md.modelVariables}
        self.messages = collections.deque(maxlen=max_messages)
        self._seq = collections.deque(maxlen=max_messages)
        self.status = OK
        self.instance_name = f"{instance_name or self.model}_{next(Slave._instance_ids)}"
        self._unzipdir = extract(str(self.path))
        self.fmu = None
        ref = weakref.ref(self)

        def sink(status, category, message):
            slave = ref()
            if slave is not None:
                slave._log(status, category, message)

        self.env, _ = new_sink(sink)
        try:
            self.fmu = FMU2Slave(
                guid=self.md.guid,
                unzipDirectory=self._unzipdir,
                modelIdentifier=self.model,
                instanceName=self.instance_name,
            )
            self._callbacks = make_callbacks(self.env)
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except BaseException:
            self.fmu = None
            drop_sink(self.env)
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            raise
        fn = raw_functions(self.fmu)
        self.set_real_raw = fn["fmi2SetReal"]
        self.get_real_raw = fn["fmi2GetReal"]
        self.do_step_raw = fn["fmi2DoStep"]
        self.component = self.fmu.component

    # -- logging -------------------------------------------------------------------------
    def _log(self, status, category, message):
        cat = category.decode("utf-8", "replace") if category else ""
        msg = message.decode("utf-8", "replace") if message else ""
        self.messages.append(f"[{status_name(status)}] {self.model}" + (f" ({cat})" if cat else "") + f": {msg}")
        self._seq.append(next(_MESSAGE_SEQ))

    def ordered_messages(self):
        """(sequence number, text) pairs, for merging the logs of several instances."""
        return list(zip(self._seq, self.messages))

    # -- name-based access ---------------------------------------------------------------
    def vrs(self, names):
        missing = [n for n in names if n not in self.vr]
        if missing:
            raise KeyError(f"{self.model}: no variable(s) {missing}")
        return [self.vr[n] for n in names]

    def vr_array(self, names):
        vrs = self.vrs(names)
        return (c_uint * len(vrs))(*vrs)

    def expand(self, values: dict) -> dict:
        """Expand ``{"Kp": [a, b]}`` to ``{"Kp[1]": a, "Kp[2]": b}`` when ``Kp`` is no variable."""
        return expand(values, self.vr)

    def set(self, values: dict):
        """Set variables by name (Real, Integer or Boolean, per the model description)."""
        values = self.expand(values)
        for name, value in values.items():
            if name not in self.variables:
                raise KeyError(f"{self.model}: no variable {name!r}")
            var = self.variables[name]
            if var.type == "Real":
                self.fmu.setReal([var.valueReference], [float(value)])
            elif var.type == "Boolean":
                self.fmu.setBoolean([var.valueReference], [bool(value)])
            elif var.type == "Integer":
                self.fmu.setInteger([var.valueReference], [int(value)])
            else:
                raise TypeError(f"{self.model}: cannot set {var.type} variable {name!r}")

    def get(self, names):
        """Read variables by name; returns a list (float for Real, int for Integer, bool for Boolean)."""
        out = []
        for name in names:
            var = self.variables[name]
            if var.type == "Real":
                out.append(self.fmu.getReal([var.valueReference])[0])
            elif var.type == "Boolean":
                out.append(bool(self.fmu.getBoolean([var.valueReference])[0]))
            elif var.type == "Integer":
                out.append(self.fmu.getInteger([var.valueReference])[0])
            else:
                raise TypeError(f"{self.model}: cannot get {var.type} variable {name!r}")
        return out

    # -- life cycle ----------------------------------------------------------------------
    def close(self):
        if self.fmu is not None:
            if self.status < FATAL:  # no call is allowed after fmi2Fatal
                try:
                    if self.status <= WARNING:
                        self.fmu.terminate()
                except FMICallException:
                    pass
                try:
                    self.fmu.freeInstance()  # also dlclose()s the library
                except FMICallException:
                    pass
            self.fmu = None
        drop_sink(self.env)
        shutil.rmtree(self._unzipdir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def expand(values: dict | None, known) -> dict:
    """``{"Kp": [a, b]}`` -> ``{"Kp[1]": a, "Kp[2]": b}`` for names not in ``known`` (order kept)."""
    out = {}
    for name, value in (values or {}).items():
        if name not in known and isinstance(value, (list, tuple, np.ndarray)):
            for i, v in enumerate(value, start=1):
                out[f"{name}[{i}]"] = v
        else:
            out[name] = value
    return out
