"""The FMI 3.0 layer of the project: ctypes over the binaries fmpy loads (``fmpy.fmi3``), as
``armfmu.fmi`` is over ``fmpy.fmi2``; status names, log records, log routing and the array helpers
are shared with it.

- ``Library3(stem, fmu_dir)`` (cached: ``library3(stem)``) extracts ``<fmu_dir>/<stem>.fmu`` once
  (``target/fmu3`` by default), reads its modelDescription.xml and loads the binary with
  ``fmpy.fmi3.FMU3Slave``; every ``fmi3*`` function of the binary is re-typed from fmpy's own
  signatures with each pointer argument as ``void*`` (``PROTOTYPES3``), so that a caller can pass
  NULL, garbage or exact buffers and gets the bare ``fmi3Status`` back.
- ``Instance3(lib, interface)`` is one raw ``fmi3Instance`` of Co-Simulation, Model Exchange or
  Scheduled Execution with its own log (``LogRecord``s; FMI 3.0 messages carry no instance name),
  typed get/set by value reference with arrays (``get``/``set`` take ``nValues``, default the
  declared sizes), the life-cycle calls of the three interface types and the FMU-state functions.

Log routing: every instance registers the one ``fmi3LogMessageCallback`` of this module with a unique
``instanceEnvironment`` (an integer), which picks the instance's sink (``armfmu.fmi.deliver_message``).
"""

from __future__ import annotations

import atexit
import ctypes
import functools
import inspect
import math
import os
import shutil
import types
import typing
from ctypes import byref, c_bool, c_char_p, c_double, c_int, c_void_p
from dataclasses import dataclass
from pathlib import Path
from xml.etree import ElementTree

from fmpy import extract, read_model_description
from fmpy import fmi3 as fmpy3

from .fmi import (  # noqa: F401  (re-exported: one spelling of statuses and records)
    DISCARD, ERROR, FATAL, OK, PENDING, STATUS_NAMES, WARNING, FmuStateCalls, LogRecord, bits, deliver_message, doubles,
    drop_sink, new_sink, status_name, uints,
)
from .paths import REPO_ROOT

DEFAULT_FMU3_DIR = Path(os.environ.get("FMU3_DIR", REPO_ROOT / "target" / "fmu3"))
# The packages of target/fmu3 (file stems): the four models, then the Scheduled Execution variants of
# the two sampled controllers (same binary and model identifier as their Co-Simulation package).
MODELS3 = ("TwoLinkArm", "OftcController", "FidcController", "TrajectoryGenerator")
SE_MODELS3 = ("OftcControllerSE", "FidcControllerSE")
ALL_FMUS3 = MODELS3 + SE_MODELS3

CS, ME, SE = "CoSimulation", "ModelExchange", "ScheduledExecution"
INSTANTIATE = {CS: "fmi3InstantiateCoSimulation", ME: "fmi3InstantiateModelExchange",
               SE: "fmi3InstantiateScheduledExecution"}

# The C element type of each FMI 3.0 value type (Binary: a pointer per value, with its size).
CTYPES3 = {"Float32": ctypes.c_float, "Float64": c_double, "Int8": ctypes.c_int8, "UInt8": ctypes.c_uint8,
           "Int16": ctypes.c_int16, "UInt16": ctypes.c_uint16, "Int32": ctypes.c_int32, "UInt32": ctypes.c_uint32,
           "Int64": ctypes.c_int64, "UInt64": ctypes.c_uint64, "Boolean": c_bool, "String": c_char_p,
           "Clock": c_bool}


# --- the functions, raw ----------------------------------------------------------------------------
def _c_type(annotation):
    """fmpy's annotation of one argument as the raw type: pointers (and callbacks) become void*."""
    if isinstance(annotation, types.UnionType) or typing.get_origin(annotation) is typing.Union:
        annotation = typing.get_args(annotation)[0]
    if isinstance(annotation, type) and issubclass(annotation, (ctypes._Pointer, ctypes._CFuncPtr)):
        return c_void_p
    return annotation


def _prototypes() -> dict:
    """{name: (restype, argtypes)} of every fmi3 function, from fmpy.fmi3's method signatures."""
    out = {}
    for cls in (fmpy3.FMU3Slave, fmpy3.FMU3Model, fmpy3.FMU3ScheduledExecution):
        for name, method in inspect.getmembers(cls, inspect.isfunction):
            if not name.startswith("fmi3") or name in out:
                continue
            sig = inspect.signature(method)
            args = tuple(_c_type(p.annotation) for p in list(sig.parameters.values())[1:])
            restype = {bytes: c_char_p, int: c_int, inspect.Signature.empty: None}.get(
                sig.return_annotation, sig.return_annotation)
            out[name] = (restype, args)
    return out


PROTOTYPES3 = _prototypes()
assert len(PROTOTYPES3) == 75, len(PROTOTYPES3)


def raw_functions3(dll) -> dict:
    """The fmi3 functions of a loaded binary, typed by ``PROTOTYPES3``."""
    out = {}
    for name, (restype, argtypes) in PROTOTYPES3.items():
        address = ctypes.cast(getattr(dll, name), c_void_p).value
        out[name] = ctypes.CFUNCTYPE(restype, *argtypes)(address)
    return out


# --- logging ---------------------------------------------------------------------------------------
def _on_message(env, status, category, message):
    deliver_message(env, None, status, category, message)


LOG_MESSAGE = fmpy3.fmi3LogMessageCallback(_on_message)


def _noop(*_args):
    pass


# Scheduled Execution's clockUpdate, lockPreemption and unlockPreemption (our FMUs never call them:
# their clock is an input clock; they are passed because the spec's importer must provide them).
CLOCK_UPDATE = fmpy3.fmi3ClockUpdateCallback(_noop)
LOCK_PREEMPTION = fmpy3.fmi3LockPreemptionCallback(_noop)
UNLOCK_PREEMPTION = fmpy3.fmi3UnlockPreemptionCallback(_noop)


# --- one package ---------------------------------------------------------------------------------
@dataclass(frozen=True)
class Var3:
    name: str
    vr: int
    type: str  # "Float64" | "Int32" | "Boolean" | "Clock" (and "Float64" for the independent time)
    causality: str
    variability: str
    size: int  # number of elements (1 for a scalar)
    start: tuple | None  # one value per element
    min: float
    max: float
    clocks: tuple = ()


def _parse_start(v, size):
    if v.start is None:
        return None
    words = str(v.start).split()
    if v.type == "Boolean":
        values = tuple(w in ("true", "1") for w in words)
    elif v.type.startswith(("Int", "UInt")):
        values = tuple(int(w) for w in words)
    else:
        values = tuple(float(w) for w in words)
    return values * size if len(values) == 1 and size > 1 else values


def _var3(v) -> Var3:
    size = math.prod(v.shape) if v.shape else 1
    lo = float(v.min) if v.min is not None else -math.inf
    hi = float(v.max) if v.max is not None else math.inf
    clocks = tuple(c if isinstance(c, int) else c.valueReference for c in (v.clocks or ()))
    return Var3(v.name, v.valueReference, v.type, v.causality, v.variability, size, _parse_start(v, size), lo, hi,
                clocks)


def fmu3_path(stem: str, fmu_dir=None) -> Path:
    return Path(fmu_dir if fmu_dir is not None else DEFAULT_FMU3_DIR) / f"{stem}.fmu"


class Library3:
    """One FMI 3.0 package: extracted, described, its binary loaded by fmpy, its functions raw."""

    def __init__(self, stem: str, fmu_dir: Path | str | None = None):
        self.model = stem
        self.path = fmu3_path(stem, fmu_dir).resolve()
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path} not found -- build the FMI 3.0 FMUs with tools/package")
        self.md = read_model_description(str(self.path))
        self.token = self.md.guid  # fmpy reads instantiationToken into guid
        self.interfaces = tuple(i for i, attr in ((CS, "coSimulation"), (ME, "modelExchange"),
                                                  (SE, "scheduledExecution")) if getattr(self.md, attr) is not None)
        self.identifier = {CS: self.md.coSimulation, ME: self.md.modelExchange,
                           SE: self.md.scheduledExecution}[self.interfaces[0]].modelIdentifier
        self.unzipdir = extract(str(self.path))
        atexit.register(shutil.rmtree, self.unzipdir, True)
        self.loader = fmpy3.FMU3Slave(guid=self.token, unzipDirectory=self.unzipdir,
                                      modelIdentifier=self.identifier, instanceName=self.identifier)
        self.so_path = Path(self.unzipdir, "binaries", "x86_64-linux", f"{self.identifier}.so")
        self.resource_path = os.path.join(self.unzipdir, "resources") + os.sep
        self.fn = raw_functions3(self.loader.dll)
        self.vars = [_var3(v) for v in self.md.modelVariables]
        self.by_name = {v.name: v for v in self.vars}
        self.by_vr = {v.vr: v for v in self.vars}
        self._classify()

    def _classify(self):
        vs = self.vars
        self.clocks = [v for v in vs if v.type == "Clock"]
        floats = [v for v in vs if v.type == "Float64" and v.causality != "independent"]
        self.inputs = [v for v in floats if v.causality == "input"]
        self.outputs = [v for v in floats if v.causality == "output"]
        self.parameters = [v for v in floats if v.causality == "parameter"]
        self.tunable = [v for v in self.parameters if v.variability == "tunable"]
        self.fixed = [v for v in self.parameters if v.variability == "fixed"]
        self.integers = [v for v in vs if v.type == "Int32"]
        self.booleans = [v for v in vs if v.type == "Boolean"]
        self.output_vrs = [v.vr for v in self.outputs]
        self.n_outputs = sum(v.size for v in self.outputs)
        self.n_inputs = sum(v.size for v in self.inputs)
        known = {"Float64", "Int32", "Boolean", "Clock"}
        assert all(v.type in known for v in vs), f"the layer knows {known}"
        se = self.md.scheduledExecution
        self.sample_clock = self.clocks[0] if se is not None and self.clocks else None
        self.interval = self._clock_interval(self.sample_clock.vr) if self.sample_clock else None
        self.n_states = self.md.numberOfContinuousStates if self.md.modelExchange else 0
        self.n_event_indicators = self.md.numberOfEventIndicators if self.md.modelExchange else 0

    def _clock_interval(self, vr: int) -> float | None:
        """A clock's intervalDecimal, read from the XML (fmpy 0.3.32 does not read it); None: not given."""
        root = ElementTree.parse(Path(self.unzipdir, "modelDescription.xml")).getroot()
        for clock in root.iter("Clock"):
            if int(clock.get("valueReference")) == vr and clock.get("intervalDecimal") is not None:
                return float(clock.get("intervalDecimal"))
        return None

    def vr(self, name: str) -> int:
        return self.by_name[name].vr

    def size(self, vrs) -> int:
        """The number of values of these value references (sum of their sizes)."""
        return sum(self.by_vr[vr].size for vr in vrs)

    def unknown_vr(self) -> int:
        return max(self.by_vr) + 1

    def __repr__(self):
        return f"Library3({self.model})"


@functools.lru_cache(maxsize=None)
def library3(stem: str, fmu_dir: str | None = None) -> Library3:
    return Library3(stem, fmu_dir)


def values_array(type_: str, values):
    values = list(values)
    ctype = CTYPES3[type_]
    if type_ == "String":
        values = [v.encode() if isinstance(v, str) else v for v in values]
    return (ctype * max(1, len(values)))(*values)


# --- one raw instance ----------------------------------------------------------------------------
class Instance3(FmuStateCalls):
    """One fmi3Instance of ``interface`` (CS, ME or SE). ``inst(fname, *args)`` calls the raw C
    function with the instance first and returns its status; ``inst.log`` holds its LogRecords
    (``mark()``/``since(mark)``/``errors_since(mark)`` slice it); the FMU-state calls are FmuStateCalls'. ``token`` ("default": the package's),
    ``resource`` ("default": the package's resources directory; None: NULL) and ``logger`` (False: a
    NULL logMessage) are passed as given."""

    STATE_FUNCTIONS = ("fmi3GetFMUState", "fmi3SetFMUState", "fmi3FreeFMUState", "fmi3SerializedFMUStateSize",
                       "fmi3SerializeFMUState", "fmi3DeserializeFMUState")

    def __init__(self, lib: Library3, interface: str = CS, name: str | bytes | None = "inst", *,
                 token="default", resource="default", visible=False, logging_on=False, logger=True,
                 event_mode_used=False, early_return_allowed=False, must_succeed=True):
        self.lib, self.fn, self.interface = lib, lib.fn, interface
        self.env, self.log = new_sink()
        self.name = name.encode() if isinstance(name, str) else name
        token = lib.token if token == "default" else token
        token = token.encode() if isinstance(token, str) else token
        resource = lib.resource_path if resource == "default" else resource
        resource = resource.encode() if isinstance(resource, str) else resource
        log = LOG_MESSAGE if logger else None
        head = (self.name, token, resource, bool(visible), bool(logging_on))
        if interface == CS:
            args = head + (bool(event_mode_used), bool(early_return_allowed), None, 0, self.env, log, None)
        elif interface == ME:
            args = head + (self.env, log)
        else:
            args = head + (self.env, log, CLOCK_UPDATE, LOCK_PREEMPTION, UNLOCK_PREEMPTION)
        self.c = self.fn[INSTANTIATE[interface]](*args)
        if must_succeed and not self.c:
            drop_sink(self.env)
            raise RuntimeError(f"{lib.model}: {INSTANTIATE[interface]} returned NULL; log: "
                               + "; ".join(map(str, self.log)))
        self.time = 0.0
        self.last_step = None  # (eventHandlingNeeded, terminateSimulation, earlyReturn, lastSuccessfulTime)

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
            self.fn["fmi3FreeInstance"](self.c)
            self.c = None
        drop_sink(self.env)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.free()

    # -- life cycle -------------------------------------------------------------------------
    def enter(self, start=0.0, stop=None, tolerance=None):
        return self("fmi3EnterInitializationMode", tolerance is not None, tolerance or 0.0, float(start),
                    stop is not None, float(stop if stop is not None else 0.0))

    def exit(self):
        return self("fmi3ExitInitializationMode")

    def terminate(self):
        return self("fmi3Terminate")

    def reset(self):
        return self("fmi3Reset")

    def do_step(self, t, h, no_set_prior=True):
        flags = [c_bool(), c_bool(), c_bool()]
        last = c_double()
        status = self("fmi3DoStep", float(t), float(h), bool(no_set_prior), *map(byref, flags), byref(last))
        self.last_step = (*(f.value for f in flags), last.value)
        return status

    def step(self, h):
        """DoStep at the tracked time; advances it on success."""
        status = self.do_step(self.time, h)
        if status <= WARNING:
            self.time = self.time + h
        return status

    def activate(self, t, clock_vr=None):
        """fmi3ActivateModelPartition of the sample clock (or ``clock_vr``) at ``t``."""
        vr = self.lib.sample_clock.vr if clock_vr is None else clock_vr
        return self("fmi3ActivateModelPartition", vr, float(t))

    # -- Model Exchange -----------------------------------------------------------------------
    def update_discrete_states(self):
        """Status and (discreteStatesNeedUpdate, terminateSimulation, nominalsChanged, valuesChanged,
        nextEventTimeDefined, nextEventTime)."""
        flags = [c_bool() for _ in range(5)]
        t_next = c_double()
        status = self("fmi3UpdateDiscreteStates", *map(byref, flags), byref(t_next))
        return status, (*(f.value for f in flags), t_next.value)

    def enter_continuous_time_mode(self):
        return self("fmi3EnterContinuousTimeMode")

    def enter_event_mode(self):
        return self("fmi3EnterEventMode")

    def set_time(self, t):
        return self("fmi3SetTime", float(t))

    def completed_integrator_step(self, no_set_prior=True):
        enter_event, terminate = c_bool(), c_bool()
        status = self("fmi3CompletedIntegratorStep", bool(no_set_prior), byref(enter_event), byref(terminate))
        return status, (enter_event.value, terminate.value)

    def _doubles_out(self, fname, n):
        out = (c_double * max(1, n))()
        status = self(fname, out, n)
        return status, list(out)[:n]

    def continuous_states(self):
        return self._doubles_out("fmi3GetContinuousStates", self.lib.n_states)

    def derivatives(self):
        return self._doubles_out("fmi3GetContinuousStateDerivatives", self.lib.n_states)

    def event_indicators(self):
        return self._doubles_out("fmi3GetEventIndicators", self.lib.n_event_indicators)

    def set_continuous_states(self, x):
        return self("fmi3SetContinuousStates", doubles(x), len(x))

    # -- typed get/set ----------------------------------------------------------------------
    def get(self, type_: str, vrs, n_values=None):
        """fmi3Get<type_>(vrs, n_values (default: their sizes)) -> (status, values)."""
        vrs = list(vrs)
        n = self.lib.size(v for v in vrs if v in self.lib.by_vr) if n_values is None else n_values
        out = (CTYPES3[type_] * max(1, n))()
        status = self(f"fmi3Get{type_}", uints(vrs), len(vrs), out, n)
        return status, list(out)[:n]

    def set(self, type_: str, vrs, values, n_values=None):
        """fmi3Set<type_>(vrs, values, n_values (default: len(values)))."""
        vrs, values = list(vrs), list(values)
        n = len(values) if n_values is None else n_values
        return self(f"fmi3Set{type_}", uints(vrs), len(vrs), values_array(type_, values), n)

    def get_float64(self, vrs, n_values=None):
        return self.get("Float64", vrs, n_values)

    def set_float64(self, vrs, values, n_values=None):
        return self.set("Float64", vrs, values, n_values)

    def inputs_vrs(self):
        return [v.vr for v in self.lib.inputs]

    def set_inputs(self, values):
        return self.set_float64(self.inputs_vrs(), values)

    def outputs(self):
        status, values = self.get_float64(self.lib.output_vrs)
        if status != OK:
            raise AssertionError(f"{self.lib.model}: fmi3GetFloat64(outputs) -> {status_name(status)}; "
                                 + "; ".join(map(str, self.log[-5:])))
        return values

