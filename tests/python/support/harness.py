"""Test-only helpers for the FMI 2.0 conformance tests (state machine, hostile input, FMU state,
isolation, memory, fuzz), on top of the project's one FMI layer ``armfmu.fmi``.

``armfmu.fmi`` provides ``library(model)`` (the FMU's 34 C functions raw, through ctypes, as
loaded by fmpy), ``Instance`` (one ``fmi2Component`` with its own log), the status names and the
prototypes; ``support.fmi_spec`` the spec's rules (the state table, the valid statuses). Both are
re-exported here so the tests import one name space. What only the tests need stays here:

- ``Scenario`` is a deterministic run (parameters, inputs as functions of time, step size) whose
  outputs are compared *bitwise* (``bits()``) between runs; ``parameter_variant``;
- ``reach``/``classify`` (black-box FMI state of an instance), ``first_difference``;
- subprocess helpers (``run_python``), reports (``write_report``), ``Counter``, ``rechecksum``.

No model is special-cased: variables are taken from the model description by causality and
variability. Environment: ``FMU_DIR`` (default ``<repo>/target/fmu``).
"""

from __future__ import annotations

import functools
import json
import math
import os
import struct
import subprocess
import sys
import threading
from ctypes import byref, c_double
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from armfmu.fmi import (  # noqa: E402,F401  (re-exported for the tests)
    DISCARD, DO_STEP_STATUS, ERROR, FATAL, LAST_SUCCESSFUL_TIME, OK, PENDING, PENDING_STATUS, PROTOTYPES,
    STATUS_NAMES, TERMINATED_KIND, WARNING, Instance, Library, LogRecord, Var, bits, doubles, ints, library,
    make_callbacks, new_sink, uints,
)
from armfmu.paths import DEFAULT_FMU_DIR as FMU_DIR  # noqa: E402
from armfmu.paths import MODELS, REPO_ROOT  # noqa: E402,F401
from support.fmi_spec import (  # noqa: E402,F401  (re-exported for the tests)
    CLASS_FUNCTIONS, ERR, INIT, INST, LOG_CATEGORIES, SC, SE, SPEC_ALLOWED, TERM, UNSUPPORTED, VALID_STATUSES,
)

TESTS_DIR = Path(__file__).resolve().parents[1]  # tests/python: where ``support`` is imported from
REPORT_DIR = REPO_ROOT / "target" / "fmi-conformance"


def first_difference(a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    if a.shape != b.shape:
        return f"shapes differ: {a.shape} vs {b.shape}"
    diff = np.argwhere(a.view(np.uint64) != b.view(np.uint64))
    if diff.size == 0:
        return None
    i = tuple(diff[0])
    return f"first difference at {i}: {a[i]!r} vs {b[i]!r} ({len(diff)} differing values)"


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


class Refused(AssertionError):
    """The FMU returned fmi2Error and logged why: parameters it finds inconsistent at
    fmi2ExitInitializationMode, or a diverging open-loop run at fmi2DoStep."""


def _runs(lib: Library, params: dict, variant: int, h: float, steps: int) -> bool:
    """Whether the run completes; only the FMU's refusal says no (any other failure propagates)."""
    try:
        Scenario(lib, h=h, steps=steps, variant=variant, params=params).reference()
        return True
    except Refused:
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
            else:  # refused on its own: keep the default
                assert scratch.set_state(before) == OK
            scratch.free_state(before)
        assert scratch.enter() == OK, scratch.log[-3:]
    # Keep only changes under which the probe runs still succeed: the FMU checks a set as a whole
    # at fmi2ExitInitializationMode (e.g. the inertia matrix), and open-loop controllers can
    # diverge with some combinations -- both correctly refused, but useless as a trajectory.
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
        mark = inst.mark()
        status = inst.exit()
        if status == ERROR and inst.errors_since(mark):
            raise Refused(f"{self.lib.model}: ExitInitializationMode -> Error: {inst.log[-3:]}")
        assert status == OK, inst.log[-3:]
        inst.time = self.start
        return inst.outputs()

    def step(self, inst: Instance, k: int):
        """Step k: inputs at t_k, DoStep(t_k, h), outputs at t_k+1."""
        t = self.t(k)
        self.set_inputs(inst, t)
        mark = inst.mark()
        st = inst.do_step(t, self.h)
        what = f"{self.lib.model}: DoStep({t}, {self.h}) -> {STATUS_NAMES[st]}: {inst.log[-3:]}"
        if st == ERROR and inst.errors_since(mark):
            raise Refused(what)
        assert st == OK, what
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
    """The environment of a child interpreter: the same FMUs, and ``support`` importable."""
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    env["FMU_DIR"] = str(FMU_DIR)
    env["PYTHONPATH"] = os.pathsep.join([str(TESTS_DIR)] + [p for p in [os.environ.get("PYTHONPATH")] if p])
    return env


def run_python(code: str, *args, timeout=120, cwd=TESTS_DIR) -> subprocess.CompletedProcess:
    """Runs `code` in a fresh interpreter (this venv; armfmu is installed in it, ``support`` is
    on its path). ``python -c`` puts its working directory first on the module path: with
    ``cwd`` a test's folder the code can import that test module."""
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

    def merge(self, other: "Counter"):
        """Adds another tally's cases to this one."""
        with self.lock:
            self.tried += other.tried
            self.rejected += other.rejected
            self.failures += other.failures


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


# ==== FMI 3.0 ======================================================================================
# The same kind of helpers over armfmu.fmi3 (``Library3``/``Instance3``): the packages of target/fmu3
# with their interface types, deterministic runs (a step is fmi3DoStep in Co-Simulation, an activation
# of the sample clock in Scheduled Execution), and the black-box state checks of the state table.
from armfmu.fmi3 import (  # noqa: E402,F401  (re-exported for the tests)
    ALL_FMUS3, DEFAULT_FMU3_DIR, MODELS3, PROTOTYPES3, SE_MODELS3, Instance3, Library3, library3, status_name,
)
from support.fmi_spec import (  # noqa: E402,F401  (re-exported for the tests; CS3, ME3, SE3 are the interface types)
    AFTER_INIT3, CAM3, CLASS_FUNCTIONS3, CS3, CT3, ERR3, EVENT3, INIT3, INST3, ME3, REACHABLE3, SE3, SPEC_ALLOWED3,
    STEP3, TERM3, UNSUPPORTED3,
)

# Every FMI 3.0 interface of every package (the contract's files): four CS, TwoLinkArm's ME, two SE.
FMI3_CASES = [(m, CS3) for m in MODELS3] + [("TwoLinkArm", ME3)] + [(m, SE3) for m in SE_MODELS3]
FMI3_IDS = [f"{m}-{i}" for m, i in FMI3_CASES]
STEP3_H = 1e-3  # the Co-Simulation step of the FMI 3.0 runs (the SE models' interval is read from the XML)


def input_values3(lib: Library3, t: float, variant: int = 0):
    """The inputs of ``input_values`` for the elements of the FMI 3.0 input arrays (element k of the
    FMI 3.0 inputs is the k-th FMI 2.0 input), so both versions see the same inputs."""
    out = []
    for k in range(lib.n_inputs):
        amplitude = 0.1 * (1 + 0.25 * ((k + variant) % 4))
        w = 3.0 + 1.7 * k + 0.9 * variant
        out.append(amplitude * math.sin(w * t + 0.5 * k + variant))
    return out


def step_of(lib: Library3, interface: str) -> float:
    return lib.interval if interface == SE3 else STEP3_H


@dataclass
class Scenario3:
    """A deterministic FMI 3.0 run of one package on its own: inputs u(t) set before each step (CS:
    fmi3DoStep(t_k, h); SE: fmi3ActivateModelPartition(sample, t_k) with h the clock's interval; ME:
    explicit Euler steps of h), outputs recorded after initialization and after each step."""

    lib: Library3
    interface: str = CS3
    steps: int = 50
    stop: float | None = None

    @property
    def h(self) -> float:
        return step_of(self.lib, self.interface)

    def t(self, k: int) -> float:
        return k * self.h

    def set_inputs(self, inst: Instance3, t: float):
        if self.lib.inputs:
            st = inst.set_inputs(input_values3(self.lib, t))
            assert st == OK, f"fmi3SetFloat64(inputs) -> {STATUS_NAMES[st]}: {inst.log[-3:]}"

    def initialize(self, inst: Instance3):
        """Instantiated -> Step Mode, Clock Activation Mode or (ME) Continuous-Time Mode at t = 0."""
        assert inst.enter(0.0, self.stop) == OK, inst.log[-3:]
        self.set_inputs(inst, 0.0)
        return self.initialize_rest(inst)

    def initialize_rest(self, inst: Instance3):
        """From Initialization Mode (inputs set) on; returns the outputs at t = 0."""
        assert inst.exit() == OK, inst.log[-3:]
        if self.interface == ME3:
            status, flags = inst.update_discrete_states()
            assert status == OK and not flags[0], (status, flags, inst.log[-3:])
            assert inst.enter_continuous_time_mode() == OK, inst.log[-3:]
        inst.time = 0.0
        return inst.outputs()

    def step(self, inst: Instance3, k: int):
        """Step k from t_k: CS fmi3DoStep(t_k, t_k+1 - t_k) (the grid step a master takes), SE an
        activation at the tick, ME one explicit Euler step of the FMU's derivatives (fmi3SetTime,
        fmi3SetContinuousStates, fmi3CompletedIntegratorStep)."""
        t = self.t(k)
        self.set_inputs(inst, t)
        if self.interface == ME3:
            st = self._euler_step(inst, t)
        else:
            st = inst.activate(t) if self.interface == SE3 else inst.do_step(t, self.t(k + 1) - t)
        assert st == OK, f"{self.lib.model}: step {k} at t = {t} -> {STATUS_NAMES[st]}: {inst.log[-3:]}"
        inst.time = self.t(k + 1)
        return inst.outputs()

    def _euler_step(self, inst: Instance3, t: float) -> int:
        status_x, x = inst.continuous_states()
        status_dx, dx = inst.derivatives()
        assert status_x == OK and status_dx == OK, inst.log[-3:]
        x_next = [xi + self.h * di for xi, di in zip(x, dx)]
        for status in (inst.set_time(t + self.h), inst.set_continuous_states(x_next)):
            if status != OK:
                return status
        status, (enter_event, terminate) = inst.completed_integrator_step()
        assert not terminate, inst.log[-3:]
        return status

    def run(self, inst: Instance3, k0: int = 0, k1: int | None = None):
        k1 = self.steps if k1 is None else k1
        rows = [self.step(inst, k) for k in range(k0, k1)]
        return np.array(rows, dtype=np.float64).reshape(-1, self.lib.n_outputs)

    def full(self, inst: Instance3):
        first = self.initialize(inst)
        return np.vstack([np.array([first]), self.run(inst)])

    def reference(self):
        with Instance3(self.lib, self.interface, "reference") as inst:
            return self.full(inst)


def reach3(lib: Library3, interface: str, state: str, name="probe", stop=1.0, **kw) -> Instance3:
    """A fresh instance driven into ``state`` along the happy path (CS: one step into Step Mode; SE:
    one activation at t = 0 in Clock Activation Mode; ME: Event Mode after initialization, then
    Continuous-Time Mode); ``inst.time`` is the time of the next step or tick."""
    inst = Instance3(lib, interface, name, **kw)
    if state == INST3:
        return inst
    assert inst.enter(0.0, stop) == OK, inst.log[-3:]
    if state == INIT3:
        return inst
    assert inst.exit() == OK, inst.log[-3:]
    if interface == CS3:
        assert inst.step(STEP3_H) == OK, inst.log[-3:]
    elif interface == SE3:
        assert inst.activate(0.0) == OK, inst.log[-3:]
        inst.time = lib.interval
    elif state in (CT3, TERM3):
        assert inst.update_discrete_states()[0] == OK and inst.enter_continuous_time_mode() == OK, inst.log[-3:]
    if state in (STEP3, CAM3, EVENT3, CT3):
        return inst
    assert state == TERM3, state
    assert inst.terminate() == OK, inst.log[-3:]
    return inst


def _probe_parameter(inst: Instance3):
    p = inst.lib.parameters[0]
    return inst.get_float64([p.vr])[0] == OK


def in_state3(inst: Instance3, state: str) -> bool:
    """Whether ``inst`` is in ``state``, by a call only that state accepts (destructive: it moves on)."""
    if state == INST3:
        return inst.enter(0.0, 1.0) == OK
    if state == INIT3:
        return inst.exit() == OK
    if state == STEP3:
        return inst.do_step(inst.time, STEP3_H) == OK
    if state == CAM3:
        return inst.activate(inst.time) == OK
    if state == EVENT3:
        return inst.enter_continuous_time_mode() == OK
    if state == CT3:
        return inst.completed_integrator_step()[0] == OK
    if state == TERM3:  # reads work; nothing that leaves Terminated but fmi3Reset does
        return (_probe_parameter(inst) and inst.terminate() == ERROR and inst.exit() == ERROR
                and inst.enter(0.0, 1.0) == ERROR)
    raise ValueError(state)


def restore_last_good(inst: Instance3):
    """fmi3GetFMUState now (after a rejected call: the last good state) and fmi3SetFMUState of it: the
    way out of Error the spec names, short of fmi3Reset."""
    status, handle = inst.get_state()
    assert status == OK, f"fmi3GetFMUState -> {STATUS_NAMES[status]}: {inst.log[-3:]}"
    try:
        assert inst.set_state(handle) == OK, f"fmi3SetFMUState: {inst.log[-3:]}"
    finally:
        inst.free_state(handle)
