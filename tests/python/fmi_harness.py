"""Shared helpers for the FMI 2.0 conformance tests (state machine, hostile input, FMU state,
isolation, memory, fuzz): drive the 34 C functions of the packaged FMUs *raw*, through ctypes.

- ``library(model)`` extracts ``<FMU_DIR>/<model>.fmu``, reads its modelDescription.xml and loads
  the binary with fmpy (``fmpy.fmi2.FMU2Slave``, the importer under which the FMUs ship). The
  34 functions are then re-typed with ``void*`` pointer arguments so that a test can pass NULL,
  garbage or exact buffers, and every call returns the bare ``fmi2Status`` (fmpy's own wrappers
  raise on errors, which would hide the status).
- ``Instance(lib, ...)`` is one ``fmi2Component`` with its own log: every message the FMU logs
  for it lands in ``instance.log`` (routed by ``componentEnvironment``, a unique integer per
  instance; the message is formatted by fmpy's native vsnprintf proxy, so the text is exactly
  what a C importer would print).
- ``Scenario`` is a deterministic run (parameters, inputs as functions of time, step size) whose
  outputs are compared *bitwise* (``bits()``) between runs.

No model is special-cased: variables are taken from the model description by causality and
variability. Environment: ``FMU_DIR`` (default ``<repo>/target/fmu``).
"""

from __future__ import annotations

import atexit
import ctypes
import functools
import itertools
import json
import math
import os
import shutil
import struct
import subprocess
import sys
import threading
from ctypes import CFUNCTYPE, byref, c_char_p, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
from fmpy import calloc, extract, free, read_model_description  # noqa: E402
from fmpy.fmi2 import (  # noqa: E402
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)
from fmpy.logging import addLoggerProxy  # noqa: E402

REPO_ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
FMU_DIR = Path(os.environ.get("FMU_DIR", REPO_ROOT / "target" / "fmu")).resolve()
MODELS = ["TwoLinkArm", "OftcController", "FidcController"]
REPORT_DIR = REPO_ROOT / "target" / "fmi-conformance"

OK, WARNING, DISCARD, ERROR, FATAL, PENDING = range(6)
STATUS_NAMES = ["OK", "Warning", "Discard", "Error", "Fatal", "Pending"]
VALID_STATUSES = {OK, WARNING, DISCARD, ERROR}
LOG_CATEGORIES = {b"logEvents", b"logStatusWarning", b"logStatusError", b"logAll"}

# fmi2StatusKind
DO_STEP_STATUS, PENDING_STATUS, LAST_SUCCESSFUL_TIME, TERMINATED_KIND = range(4)

P = c_void_p
# name: (restype, argtypes). Pointers are void* so that NULL/garbage/exact buffers can be passed.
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

# Functions that take no component, or whose first argument is not a component.
CLASS_FUNCTIONS = {"fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2Instantiate"}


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
        label = STATUS_NAMES[self.status] if 0 <= self.status < 6 else str(self.status)
        cat = (self.category or b"").decode("utf-8", "replace")
        return f"[{label}] ({cat}) {self.text}"


_SINKS: dict[int, list] = {}
_ENV_IDS = itertools.count(1)
_UNROUTED: list = []  # messages whose componentEnvironment is not a live Instance's


def _on_log(env, instance_name, status, category, message):
    try:
        sink = _SINKS.get(env or 0)
        if sink is None:
            # not one of ours: an instance of tools/cosim.py (its proxy registration was
            # replaced by ours), routed there, or kept
            cosim = sys.modules.get("cosim")
            if cosim is not None and hasattr(cosim, "_route_log_message"):
                cosim._route_log_message(env, instance_name, status, category, message)
                return
            sink = _UNROUTED
        sink.append(LogRecord(instance_name, int(status), category, message or b""))
    except Exception:  # never raise into C
        pass


# One Python logger for the whole process: fmpy's native proxy (which runs the FMU's printf-style
# message through vsnprintf) keeps a single global pointer to the Python logger of the last
# callbacks struct registered. So every struct registers this same function, and messages are
# routed by componentEnvironment.
_LOGGER = fmi2CallbackLoggerTYPE(_on_log)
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


def new_sink() -> tuple[int, list]:
    env = next(_ENV_IDS)
    sink: list = []
    _SINKS[env] = sink
    return env, sink


# --- one FMU binary --------------------------------------------------------------------------
@dataclass
class Var:
    name: str
    vr: int
    type: str  # "Real" | "Boolean"
    causality: str
    variability: str
    start: float | bool | None
    min: float
    max: float


class Library:
    """One FMU: extracted, described, its binary loaded by fmpy, its 34 functions raw."""

    def __init__(self, model: str, fmu_dir: Path | str = FMU_DIR):
        self.model = model
        self.path = Path(fmu_dir, f"{model}.fmu").resolve()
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
        self.fn = {}
        for name, (restype, argtypes) in PROTOTYPES.items():
            address = ctypes.cast(getattr(self.slave.dll, name), c_void_p).value
            self.fn[name] = CFUNCTYPE(restype, *argtypes)(address)
        self.vars: list[Var] = []
        for v in self.md.modelVariables:
            lo = float(v.min) if v.min is not None else -math.inf
            hi = float(v.max) if v.max is not None else math.inf
            start = None
            if v.start is not None:
                start = (v.start in ("true", "1", True)) if v.type == "Boolean" else float(v.start)
            self.vars.append(Var(v.name, v.valueReference, v.type, v.causality,
                                 v.variability, start, lo, hi))
        self.by_name = {v.name: v for v in self.vars}
        reals = [v for v in self.vars if v.type == "Real"]
        self.inputs = [v for v in reals if v.causality == "input"]
        self.outputs = [v for v in reals if v.causality == "output"]
        self.parameters = [v for v in reals if v.causality == "parameter"]
        self.fixed = [v for v in self.parameters if v.variability == "fixed"]
        self.tunable = [v for v in self.parameters if v.variability == "tunable"]
        self.booleans = [v for v in self.vars if v.type == "Boolean"]
        self.settable_reals = self.inputs + self.parameters
        self.output_vrs = [v.vr for v in self.outputs]
        assert all(v.type in ("Real", "Boolean") for v in self.vars), "harness knows Real/Boolean"

    def vr(self, name: str) -> int:
        return self.by_name[name].vr

    def unknown_vr(self, type_="Real") -> int:
        used = {v.vr for v in self.vars if v.type == type_}
        return max(used, default=-1) + 1

    def __repr__(self):
        return f"Library({self.model})"


@functools.lru_cache(maxsize=None)
def library(model: str, fmu_dir: str | None = None) -> Library:
    return Library(model, fmu_dir or FMU_DIR)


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


def first_difference(a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        return f"shapes differ: {a.shape} vs {b.shape}"
    diff = np.argwhere(a.view(np.uint64) != b.view(np.uint64))
    if diff.size == 0:
        return None
    i = tuple(diff[0])
    return f"first difference at {i}: {a[i]!r} vs {b[i]!r} ({len(diff)} differing values)"


# --- one instance ----------------------------------------------------------------------------
class Instance:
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
        _SINKS.pop(self.env, None)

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
            raise AssertionError(f"{self.lib.model}: fmi2GetReal(outputs) -> {STATUS_NAMES[status]}; "
                                 + "; ".join(map(str, self.log[-5:])))
        return values

    def get_state(self, handle=None):
        slot = c_void_p(handle)
        status = self("fmi2GetFMUstate", byref(slot))
        return status, slot.value

    def set_state(self, handle):
        return self("fmi2SetFMUstate", handle)

    def free_state(self, handle):
        slot = c_void_p(handle)
        status = self("fmi2FreeFMUstate", byref(slot))
        return status, slot.value

    def serialize(self, handle):
        size = c_size_t(0)
        status = self("fmi2SerializedFMUstateSize", handle, byref(size))
        if status != OK:
            return status, None
        buf = ctypes.create_string_buffer(size.value)
        status = self("fmi2SerializeFMUstate", handle, buf, size.value)
        return status, (buf.raw if status == OK else None)

    def deserialize(self, data: bytes, handle=None):
        slot = c_void_p(handle)
        buf = ctypes.create_string_buffer(data, len(data)) if data else None
        status = self("fmi2DeSerializeFMUstate", buf, len(data), byref(slot))
        return status, slot.value

    def snapshot_bytes(self) -> bytes:
        """Serialized current FMU state (handle freed again)."""
        status, handle = self.get_state()
        assert status == OK, f"fmi2GetFMUstate -> {status}"
        try:
            status, data = self.serialize(handle)
            assert status == OK, f"fmi2SerializeFMUstate -> {status}"
            return data
        finally:
            self.free_state(handle)

    def restore_bytes(self, data: bytes):
        status, handle = self.deserialize(data)
        assert status == OK, f"fmi2DeSerializeFMUstate -> {status}: {self.log[-3:]}"
        try:
            status = self.set_state(handle)
            assert status == OK, f"fmi2SetFMUstate -> {status}"
        finally:
            self.free_state(handle)


# --- deterministic runs ----------------------------------------------------------------------
def input_values(lib: Library, t: float, variant: int = 0):
    """Bounded, smooth, distinct inputs at time t, generic over the model's inputs."""
    out = []
    for k, v in enumerate(lib.inputs):
        amplitude = 0.1 * (1 + 0.25 * ((k + variant) % 4))
        w = 3.0 + 1.7 * k + 0.9 * variant
        out.append(amplitude * math.sin(w * t + 0.5 * k + variant))
    return out


# Runs a parameter variant must survive (plus a long-step one where the defaults survive it).
PROBES = [(1e-3, 200), (0.1, 150)]


def _runs(lib: Library, params: dict, variant: int, h: float, steps: int) -> bool:
    try:
        Scenario(lib, h=h, steps=steps, variant=variant, params=params).reference()
        return True
    except AssertionError:  # the FMU refused (e.g. a diverging open-loop run): fmi2Error
        return False


@functools.lru_cache(maxsize=None)
def _parameter_variant(lib: Library, variant: int) -> tuple:
    out = []
    with Instance(lib, "variant") as scratch:
        assert scratch.setup(0.0, None) == OK
        for k, v in enumerate(lib.parameters):
            factor = 1.0 + 0.05 * (((k + variant) % 5) - 2)
            value = v.start * factor
            if value == v.start or not v.min <= value <= v.max:
                continue
            status, before = scratch.get_state()
            if scratch.set_real([v.vr], [value]) == OK:
                out.append((v.name, value))
            else:  # inconsistent with the others (e.g. inertia matrix): keep the default
                assert scratch.set_state(before) == OK
            scratch.free_state(before)
        assert scratch.enter() == OK, scratch.log[-3:]
    # Keep only changes under which the probe runs still succeed (open-loop controllers can
    # diverge with some parameter combinations -- correctly reported by the FMU, but useless
    # as a deterministic trajectory).
    probes = [(h, n) for h, n in PROBES if _runs(lib, {}, variant, h, n)]
    if all(_runs(lib, dict(out), variant, h, n) for h, n in probes):
        return tuple(out)
    kept: list = []
    for item in out:
        if all(_runs(lib, dict(kept + [item]), variant, h, n) for h, n in probes):
            kept.append(item)
    return tuple(kept)


def parameter_variant(lib: Library, variant: int) -> dict:
    """Non-default, valid parameter values (variant 0: the defaults): parameters scaled by
    factors close to 1, each kept only if the FMU accepts it together with the ones before
    (checked on a scratch instance) and the probe runs (PROBES) still succeed with it."""
    return {} if variant == 0 else dict(_parameter_variant(lib, variant))


@dataclass
class Scenario:
    """A deterministic co-simulation of one FMU on its own: parameters set in Instantiated,
    inputs u(t) set before each step, outputs recorded after initialization and each step."""

    lib: Library
    h: float = 1e-3
    steps: int = 100
    start: float = 0.0
    stop: float | None = None
    variant: int = 0
    params: dict | None = None  # None: parameter_variant(lib, variant); {}: the start values

    def __post_init__(self):
        if self.params is None:
            self.params = parameter_variant(self.lib, self.variant)

    def t(self, k: int) -> float:
        return self.start + k * self.h

    def set_inputs(self, inst: Instance, t: float):
        st = inst.set_real([v.vr for v in self.lib.inputs], input_values(self.lib, t, self.variant))
        assert st == OK, f"SetReal(inputs) -> {STATUS_NAMES[st]}: {inst.log[-3:]}"

    def initialize(self, inst: Instance):
        """Instantiated -> StepComplete at t0; returns the outputs at t0."""
        for st, what in ((inst.setup(self.start, self.stop), "SetupExperiment"),):
            assert st == OK, f"{what} -> {st}"
        if self.params:
            names = list(self.params)
            reals = [n for n in names if self.lib.by_name[n].type == "Real"]
            assert inst.set_real([self.lib.vr(n) for n in reals], [self.params[n] for n in reals]) == OK
        assert inst.enter() == OK, inst.log[-3:]
        self.set_inputs(inst, self.start)
        assert inst.exit() == OK, inst.log[-3:]
        inst.time = self.start
        return inst.outputs()

    def step(self, inst: Instance, k: int):
        """Step k: inputs at t_k, DoStep(t_k, h), outputs at t_k+1."""
        t = self.t(k)
        self.set_inputs(inst, t)
        st = inst.do_step(t, self.h)
        assert st == OK, f"{self.lib.model}: DoStep({t}, {self.h}) -> {STATUS_NAMES[st]}: {inst.log[-3:]}"
        inst.time = t + self.h
        return inst.outputs()

    def run(self, inst: Instance, k0: int = 0, k1: int | None = None):
        """Rows of outputs after steps k0..k1-1 (no initialization)."""
        k1 = self.steps if k1 is None else k1
        return np.array([self.step(inst, k) for k in range(k0, k1)], dtype=np.float64).reshape(-1, len(self.lib.outputs))

    def full(self, inst: Instance):
        """Initialize + all steps: rows t0..t_steps."""
        first = self.initialize(inst)
        rest = self.run(inst)
        return np.vstack([np.array([first]), rest])

    def reference(self):
        """The outputs of an undisturbed run in a fresh instance."""
        with Instance(self.lib, "reference") as inst:
            return self.full(inst)


# --- state machine helpers -------------------------------------------------------------------
INST, INIT, SC, TERM, ERR, SE = "instantiated", "initializationMode", "stepComplete", "terminated", "error", "startEnd"


_LIVE = {INST, INIT, SC, TERM, ERR}
# The spec's table (FMI 2.0.5, 4.2.4), restricted to the states a synchronous FMU can be in: where
# each function that takes a component may be called. (Which variables may be set where is
# finer: see check_settable in src/fmi/instance.rs; the documented leniency lets inputs be set
# in Instantiated.) fmi2CancelStep is only allowed in stepInProgress, which never occurs.
SPEC_ALLOWED = {
    "fmi2SetDebugLogging": _LIVE, "fmi2FreeInstance": _LIVE, "fmi2Reset": _LIVE,
    "fmi2SetupExperiment": {INST}, "fmi2EnterInitializationMode": {INST},
    "fmi2ExitInitializationMode": {INIT}, "fmi2Terminate": {SC},
    **{f"fmi2Get{t}": {INIT, SC, TERM, ERR} for t in ("Real", "Integer", "Boolean", "String")},
    **{f"fmi2Set{t}": {INST, INIT, SC} for t in ("Real", "Integer", "Boolean", "String")},
    **{f: _LIVE for f in ("fmi2GetFMUstate", "fmi2SetFMUstate", "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize",
                          "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate")},
    "fmi2GetDirectionalDerivative": {INIT, SC, TERM, ERR}, "fmi2SetRealInputDerivatives": {INST, INIT, SC},
    "fmi2GetRealOutputDerivatives": {SC, TERM, ERR}, "fmi2DoStep": {SC}, "fmi2CancelStep": set(),
    **{f"fmi2Get{t}Status": {SC, TERM} for t in ("", "Real", "Integer", "Boolean", "String")},
}
# Declared false in modelDescription.xml: fmi2Error (with a reason) wherever they are called.
UNSUPPORTED = {"fmi2GetDirectionalDerivative", "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives",
               "fmi2CancelStep"}


def reach(lib: Library, state: str, name="probe", stop=1.0, h=1e-3, **kw) -> Instance:
    """A fresh instance in `state` (INST, INIT, SC or TERM)."""
    inst = Instance(lib, name, **kw)
    if state == INST:
        return inst
    assert inst.setup(0.0, stop) == OK
    assert inst.enter() == OK
    if state == INIT:
        return inst
    assert inst.exit() == OK
    inst.time = 0.0
    assert inst.step(h) == OK
    if state == SC:
        return inst
    assert inst.terminate() == OK
    if state == TERM:
        return inst
    raise ValueError(state)


# A call accepted only in that state (among INST, INIT, SC, TERM and ERR), tried in order.
def _disc_inst(i):
    return i.setup(0.0, 1.0) == OK


def _disc_init(i):
    return i.exit() == OK


def _disc_sc(i):
    return i.terminate() == OK


def _disc_term(i):
    v = c_double()
    return i("fmi2GetRealStatus", LAST_SUCCESSFUL_TIME, byref(v)) == OK


DISCRIMINATORS = [(INST, _disc_inst), (INIT, _disc_init), (SC, _disc_sc), (TERM, _disc_term)]


def classify(inst: Instance) -> tuple[str, str]:
    """Black-box FMI state of `inst`: (state, good) where state is one of INST, INIT, SC, TERM,
    ERR and good is the state a snapshot taken now resumes in. Destructive for `inst`.

    The snapshot is restored into fresh clones, and the call that only that state accepts tells
    which; then the same call on `inst` itself tells whether it is that state or Error.
    """
    data = inst.snapshot_bytes()
    good = None
    for state, accepted_only_there in DISCRIMINATORS:
        with Instance(inst.lib, "clone") as clone:
            clone.restore_bytes(data)
            if accepted_only_there(clone):
                good = state
                break
    assert good is not None, "a snapshot resumed in no known state"
    accepted = dict(DISCRIMINATORS)[good](inst)
    return (good if accepted else ERR), good


# --- subprocesses ----------------------------------------------------------------------------
def python_env() -> dict:
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1", PYTHONPATH=str(HERE) + os.pathsep + os.environ.get("PYTHONPATH", ""))
    env["FMU_DIR"] = str(FMU_DIR)
    return env


def run_python(code: str, *args, timeout=120, cwd=REPO_ROOT) -> subprocess.CompletedProcess:
    """Runs `code` in a fresh interpreter (this venv) that can import fmi_harness."""
    return subprocess.run([sys.executable, "-c", code, *map(str, args)], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd, env=python_env())


def describe_exit(p: subprocess.CompletedProcess) -> str:
    how = f"exit {p.returncode}" + (f" (signal {-p.returncode})" if p.returncode < 0 else "")
    return f"{how}\nstdout:\n{p.stdout[-3000:]}\nstderr:\n{p.stderr[-3000:]}"


# --- reports ---------------------------------------------------------------------------------
def write_report(name: str, data: dict) -> Path:
    """Writes target/fmi-conformance/<name>.json (counts quoted in reports) and prints it."""
    REPORT_DIR.mkdir(parents=True, exist_ok=True)
    path = REPORT_DIR / f"{name}.json"
    path.write_text(json.dumps(data, indent=2, sort_keys=True) + "\n")
    print(f"\n{name}: " + json.dumps(data, sort_keys=True))
    return path


class Counter:
    """Thread-safe tally of tried/rejected cases, with the first failures kept for messages."""

    def __init__(self):
        self.lock = threading.Lock()
        self.tried = 0
        self.rejected = 0
        self.failures: list[str] = []

    def add(self, ok: bool, what: str):
        with self.lock:
            self.tried += 1
            if ok:
                self.rejected += 1
            else:
                self.failures.append(what)


def fnv1a64(data: bytes) -> int:
    h = 0xCBF29CE484222325
    for b in data:
        h = ((h ^ b) * 0x100000001B3) & 0xFFFFFFFFFFFFFFFF
    return h


def rechecksum(data: bytes) -> bytes:
    """Serialized FMU state with its trailing FNV-1a checksum recomputed (format of
    src/fmi/fmu_state.rs), so that content checks behind the checksum can be exercised."""
    body = data[:-8]
    return body + struct.pack("<Q", fnv1a64(body))
