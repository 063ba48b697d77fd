"""Co-simulation master for the robot-arm FMUs (FMI 2.0 Co-Simulation through ``armfmu.fmi``, or the
FMI 3.0 Co-Simulation FMUs of ``target/fmu3`` with ``fmi_version=3``).

Runs the closed loop of a system package ``target/ssp/{OftcArm,FidcArm}.ssp`` (written by
``tools/package``): its components ``trajectory`` (TrajectoryGenerator), ``controller``
(OftcController or FidcController, configured by one of the package's parameter sets, the
presets of ``armfmu.scenarios``) and ``arm`` (TwoLinkArm), coupled as the package's
``SystemStructure.ssd`` connects them, in a fixed-step loop. Gauss–Seidel (default),
controller first, then arm, then trajectory:

    at t_k = t0 + k*h:
        controller inputs  <- arm outputs q(t_k) [, qd(t_k)], trajectory outputs (the reference at t_k)
        controller.doStep(t_k, h)          # samples the inputs, holds tau(t_k) over the step
        arm.tau            <- controller.tau
        arm.doStep(t_k, h)                 # integrates [t_k, t_k+1] with tau held
        trajectory.doStep(t_k, h)          # its outputs become the reference at t_k+1

which is the exact sampled-data loop (zero-order hold, no extra delay); the package connects
the arm's encoder output q_meas to the controller, which ``measured=True`` keeps (by default
the controller reads the true angle q: the same bits with the arm's ideal sensor). ``scheme="jacobi"``
instead feeds the arm the controller output of the previous step (one step of delay), which
is what libcosim's fixed-step algorithm does (tests/python/host/test_libcosim.py). ``times=`` runs
on a given grid of communication points (e.g. libcosim's nanosecond-derived one).

Value references are resolved by name from each FMU's modelDescription.xml. The inner loop
calls the FMUs' raw ``fmi2SetReal``/``fmi2GetReal``/``fmi2DoStep`` function pointers with
addresses into preallocated numpy arrays, so that a 200,000-step run takes a few seconds.

``fmi_version=3`` runs the same loop on the FMI 3.0 FMUs (fmpy's ``FMU3Slave``, raw
``fmi3SetFloat64``/``fmi3GetFloat64``/``fmi3DoStep``), reading the same ``.ssd``: its connector
``x[i]`` is element i of the FMI 3.0 array ``x``, and the parameter sets' ``x[i]`` likewise. Each
exchange must cover whole arrays in element order (the packages' connections do), so one call moves
it; the calls come in the same order as in FMI 2.0, and the recorded arrays are the same bits.

Usage::

    from armfmu.master import run_closed_loop
    from armfmu.metrics import metrics
    r = run_closed_loop("oftc")                # 10 s at 50 us, paper's scenario
    print(metrics(r))
"""

from __future__ import annotations

import collections
import ctypes
import functools
import os
import shutil
import sys
import time
import weakref
import zipfile
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import extract, read_model_description
from fmpy.fmi1 import FMICallException
from fmpy.fmi3 import FMU3Slave
from fmpy.ssp.ssd import read_ssd

from . import scenarios
from .fmi import OK, WARNING, CosimError, Slave, drop_sink, merged_messages, new_sink
from .paths import DEFAULT_FMU_DIR, PLANT, REPO_ROOT, fmu_path, ssp_dir  # noqa: F401  (re-exported)
from .scenarios import paper_reference as reference  # noqa: F401  (the paper's reference, for hosts)

SCHEMES = ("gauss-seidel", "jacobi")
FMI_VERSIONS = (2, 3)
# the FMI 3.0 packages (target/fmu3, written by tools/package); FMU3_DIR in the environment overrides it
DEFAULT_FMU3_DIR = Path(os.environ.get("FMU3_DIR", REPO_ROOT / "target" / "fmu3")).resolve()
# the components of a closed-loop package, by the names tools/host/src/ssp_package.rs gives them
CONTROLLER, ARM, TRAJECTORY = "controller", "arm", "trajectory"
# what a Result records besides the controller's inputs: the arm's true state, the observer's estimates
_ARM_STATE = ["q[1]", "q[2]", "qd[1]", "qd[2]"]
_ESTIMATES = ["q_hat[1]", "q_hat[2]", "qd_hat[1]", "qd_hat[2]"]


@dataclass
class Result:
    """Recorded closed-loop signals. Arrays are indexed by communication point t_k.

    ``q``, ``qd``, ``q_ref``, ``qd_ref``, ``qdd_ref``, ``q_hat``, ``qd_hat``: shape (n+1, 2)
    at t_0..t_n. ``tau``: shape (n, 2), the torque applied to the plant (held) over
    [t_k, t_k+1]; plot it against ``t[:-1]``. ``q_hat``/``qd_hat`` are None for FIDC.
    """

    controller: str
    label: str
    scheme: str
    step: float
    stop: float
    t: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    q_ref: np.ndarray
    qd_ref: np.ndarray
    qdd_ref: np.ndarray
    tau: np.ndarray
    q_hat: np.ndarray | None
    qd_hat: np.ndarray | None
    wall_time: float  # s, whole run (extract, instantiate, initialize, loop, free)
    loop_time: float  # s, the stepping loop alone
    messages: list = field(default_factory=list)
    # the controller's tau output as read after initialization and after each step, shape
    # (n+1, 2) (what an observer of the controller records; equals tau shifted by one step)
    tau_out: np.ndarray | None = None

    @property
    def e(self) -> np.ndarray:
        """Tracking error q - q_ref, shape (n+1, 2)."""
        return self.q - self.q_ref


# ---- the system package -------------------------------------------------------------------


@dataclass(frozen=True)
class SystemStructure:
    """What the master takes from one ``.ssp``: component name -> model identifier, each
    component's output connectors, the connections (start element, start connector, end
    element, end connector) in file order, and the shipped parameter sets by name."""

    path: Path
    models: dict
    outputs: dict
    connections: tuple
    parameter_sets: dict


def read_system(path) -> SystemStructure:
    """The ``SystemStructure.ssd`` of the package ``path`` and its ``resources/*.ssv`` (the
    package ships the controller's sets, so they are read as the controller model's); read
    once per version of the file."""
    path = Path(path).resolve()
    return _read_system(path, path.stat().st_mtime_ns)


@functools.lru_cache(maxsize=None)
def _read_system(path: Path, mtime_ns: int) -> SystemStructure:
    system = read_ssd(str(path)).system
    models = {e.name: Path(e.source).stem for e in system.elements}
    outputs = {e.name: [k.name for k in e.connectors if k.kind == "output"] for e in system.elements}
    connections = tuple((c.startElement, c.startConnector, c.endElement, c.endConnector)
                        for c in system.connections)
    sets = {}
    with zipfile.ZipFile(path) as zf:
        for entry in zf.namelist():
            if entry.startswith("resources/") and entry.endswith(".ssv"):
                with zf.open(entry) as f:
                    s = scenarios.read_ssv(Path(f"{path}!{entry}"), models[CONTROLLER], source=f)
                sets[s.name] = s
    return SystemStructure(Path(path), models, outputs, connections, sets)


def find_system(model: str, folder=None) -> SystemStructure:
    """The package in ``folder`` (default ``paths.ssp_dir()``) whose controller is ``model``."""
    folder = ssp_dir(folder)
    for path in sorted(folder.glob("*.ssp")):
        system = read_system(path)
        if system.models.get(CONTROLLER) == model:
            return system
    raise FileNotFoundError(f"no SSP in {folder} with a {model} as its controller (build them with tools/package)")


# ---- the plan: where each exchanged value lives --------------------------------------------


@dataclass(frozen=True)
class Plan:
    """The value exchange of one loop as rows of two arrays (one row per communication point).

    ``rec`` row: ``arm_out`` (the arm's outputs, read in one fmi2GetReal) then ``traj_out`` (the
    trajectory's); the controller's inputs ``ctrl_in`` are the contiguous columns from
    ``in_col`` on (arm-fed first, then trajectory-fed), so one fmi2SetReal sets them all.
    ``crec`` row: ``ctrl_out`` (the controller's outputs): first the ones the arm's inputs
    ``arm_in`` take, in that order, then the estimates recorded besides."""

    arm_out: list
    traj_out: list
    ctrl_in: list
    in_col: int
    ctrl_out: list
    arm_in: list

    @property
    def traj_col(self) -> int:
        return len(self.arm_out)

    @property
    def width(self) -> int:
        return len(self.arm_out) + len(self.traj_out)

    def column(self, component: str, name: str) -> int:
        """The ``rec`` column of an arm or trajectory output."""
        if component == ARM:
            return self.arm_out.index(name)
        return self.traj_col + self.traj_out.index(name)


def _true_angle(source: tuple) -> tuple:
    """arm.q_meas[i] -> arm.q[i]: the connection from the arm's state instead of its encoder."""
    element, connector = source
    if element == ARM and connector.startswith("q_meas["):
        return element, "q" + connector[len("q_meas"):]
    return source


def make_plan(system: SystemStructure, measured: bool) -> Plan:
    """The plan of ``system``'s connections; ``measured=False`` feeds the controller the arm's
    true angle ``q`` where the package connects its measurement ``q_meas``."""
    into = {}
    for se, sc, ee, ec in system.connections:
        source = (se, sc) if measured else _true_angle((se, sc))
        into.setdefault(ee, []).append((ec, source))
    sources = {ARM: [], TRAJECTORY: []}
    for ec, (se, sc) in into.get(CONTROLLER, []):
        if se not in sources:
            raise ValueError(f"{system.path}: {CONTROLLER}.{ec} is fed by {se}, not by {ARM} or {TRAJECTORY}")
        sources[se].append((ec, sc))
    arm_fed = [sc for _, sc in sources[ARM]]
    arm_extra = [n for n in _ARM_STATE if n not in arm_fed]
    to_arm = into.get(ARM, [])
    if any(se != CONTROLLER for _, (se, _) in to_arm) or into.get(TRAJECTORY):
        raise ValueError(f"{system.path}: the arm must be fed by the controller alone, the trajectory by nobody")
    ctrl_to_arm = [sc for _, (_, sc) in to_arm]
    estimates = [n for n in _ESTIMATES if n in system.outputs[CONTROLLER]]
    return Plan(arm_out=arm_extra + arm_fed, traj_out=[sc for _, sc in sources[TRAJECTORY]],
                ctrl_in=[ec for ec, _ in sources[ARM] + sources[TRAJECTORY]], in_col=len(arm_extra),
                ctrl_out=ctrl_to_arm + estimates, arm_in=[ec for ec, _ in to_arm])


def time_grid(step: float, stop: float, start: float, times) -> np.ndarray:
    """The communication points: ``times`` checked, or t_k = start + k*step with stop exactly at the end."""
    if times is not None:
        t = np.array(times, dtype=np.float64)
        if t.ndim != 1 or len(t) < 2 or not np.all(np.diff(t) > 0):
            raise ValueError("times must be an increasing 1-d array of at least 2 points")
        return t
    if not step > 0 or not stop > start:
        raise ValueError("need step > 0 and stop > start")
    n = int(round((stop - start) / step))
    if n < 1 or abs(start + n * step - stop) > 1e-9 * max(1.0, abs(stop)):
        raise ValueError(f"stop - start = {stop - start} is not a multiple of step = {step}")
    t = start + step * np.arange(n + 1)
    t[-1] = stop
    return t


def run_closed_loop(
    controller: str,
    step: float = 5e-5,
    stop: float = 10.0,
    fmu_dir=None,
    controller_params: dict | None = None,
    plant_params: dict | None = None,
    progress=False,
    scheme: str = "gauss-seidel",
    start: float = 0.0,
    times=None,
    trajectory_params: dict | None = None,
    measured: bool = False,
    ssp_dir=None,
    fmi_version: int = 2,
) -> Result:
    """Co-simulate the controller preset ``controller`` (``scenarios.controller_names()``:
    "oftc", "oftc_friction", "fidc", ...) in its closed-loop SSP (``find_system``).

    ``step``: communication step h (s); ``stop``: stop time (s). The controller gets the
    package's parameter set named ``controller`` (in place of the set the package binds, as
    ``cosim FILE.ssp --parameter-set`` does; Real, Integer and Boolean, in file order), then
    ``controller_params``; ``plant_params`` (e.g. ``scenarios.plant_scenario("friction x2")``)
    are set on the arm, ``trajectory_params`` (e.g. ``scenarios.reference("point-to-point with
    hold")``; default: the FMU's sine) on the trajectory. All by name (``{"Kp": [10, 10]}``
    expands to Kp[1], Kp[2]).
    ``scheme``: "gauss-seidel" (default, exact sampled-data loop) or "jacobi" (the arm
    gets the controller output of the previous step). ``times``: optional array of the
    communication points t_0 < ... < t_n to use instead of ``start + k*step`` (``start`` and
    ``stop`` are then its ends, h_k = t_k+1 - t_k; e.g. libcosim's integer-nanosecond grid).
    ``progress``: True prints progress to stderr; a callable is called as
    ``progress(steps_done, n)`` about 100 times per run.
    ``measured``: True feeds the controller what the package connects, the arm's ``q_meas``
    (encoder and noise); False (default) its true angle ``q`` instead (the same bits with the
    arm's ideal sensor, the default). The recorded ``q`` is the true angle either way.
    ``ssp_dir``: the folder of the packages (default ``paths.ssp_dir()``); the FMUs are
    loaded from ``fmu_dir`` (default ``paths.DEFAULT_FMU_DIR``).
    ``fmi_version``: 2 (default) or 3, the FMI 3.0 Co-Simulation FMUs of the same models (default
    ``fmu_dir``: ``DEFAULT_FMU3_DIR``), coupled as the same package says.
    Raises ``CosimError`` (with the FMUs' log and the time reached) if an FMI call fails.
    """
    preset = scenarios.preset(controller)
    if scheme not in SCHEMES:
        raise ValueError("scheme must be 'gauss-seidel' or 'jacobi'")
    if fmi_version not in FMI_VERSIONS:
        raise ValueError(f"fmi_version must be one of {FMI_VERSIONS}, not {fmi_version!r}")
    if fmi_version == 3 and fmu_dir is None:
        fmu_dir = DEFAULT_FMU3_DIR
    t = time_grid(step, stop, start, times)
    system = find_system(preset.model, ssp_dir)
    if controller not in system.parameter_sets:
        raise ValueError(f"{system.path} has no parameter set {controller!r}")
    params = {ARM: ({}, plant_params), CONTROLLER: (system.parameter_sets[controller].parameters, controller_params),
              TRAJECTORY: ({}, trajectory_params)}
    loop_type = _Loop3 if fmi_version == 3 else _Loop
    loop = loop_type(controller, scheme, step, t, make_plan(system, measured), system.models)
    try:
        loop.open(fmu_dir, params)
        loop.initialize()
        loop.run(progress)
    except CosimError as err:
        err.result = loop.result()  # the samples t_0..t_k are complete
        err.messages = loop.messages()
        loop.close()
        raise
    except BaseException:
        loop.close()
        raise
    msgs = loop.messages()
    loop.close()
    return loop.result(msgs)


class _Loop:
    """One run of a plan: the three instances and the two record arrays (``Plan``)."""

    def __init__(self, controller, scheme, step, t, plan, models):
        self.controller, self.scheme, self.step, self.t, self.plan = controller, scheme, step, t, plan
        self.models = models
        self.rec = np.zeros((len(t), plan.width))
        self.crec = np.zeros((len(t), len(plan.ctrl_out)))
        self.slaves = {}
        self.now, self.k = float(t[0]), -1  # time and index reached
        self.loop_time = 0.0
        self.wall0 = time.perf_counter()

    def messages(self):
        return merged_messages(*self.slaves.values())

    def close(self):
        for s in self.slaves.values():
            s.close()

    def guarded(self, slave, func, *args, **kwargs):
        """Call an fmpy wrapper; turn its FMICallException into a CosimError."""
        try:
            return func(*args, **kwargs)
        except FMICallException as exc:
            slave.status = exc.status
            raise CosimError(slave.model, exc.function, exc.status, self.now, self.messages()) from exc

    def check(self, slave, fname, status):
        """A raw call's status: above fmi2Warning it is a CosimError at the time reached."""
        if status > WARNING:
            slave.status = status
            raise CosimError(slave.model, fname, status, self.now, self.messages(), None)

    def open(self, fmu_dir, params):
        """Instantiate the arm, the controller and the trajectory; set up and parameterize them."""
        for name in (ARM, CONTROLLER, TRAJECTORY):
            self.slaves[name] = Slave(fmu_path(self.models[name], fmu_dir))
        start, stop = float(self.t[0]), float(self.t[-1])
        for s in self.slaves.values():
            self.guarded(s, s.fmu.setupExperiment, startTime=start, stopTime=stop)
        for name, (base, overrides) in params.items():
            s = self.slaves[name]
            values = dict(base)
            values.update(s.expand(overrides or {}))
            self.guarded(s, s.set, values)
        for s in self.slaves.values():
            self.guarded(s, s.fmu.enterInitializationMode)

    def _vrs(self):
        """The value-reference arrays of the five exchanges, by (component, direction)."""
        p, s = self.plan, self.slaves
        exchanged = {ARM: p.arm_out + p.arm_in, TRAJECTORY: p.traj_out, CONTROLLER: p.ctrl_in + p.ctrl_out}
        for name, names in exchanged.items():
            other = [n for n in names if s[name].variables[n].type != "Real"]
            if other:
                raise TypeError(f"{s[name].model}: {other} are not Real (the loop exchanges Reals only)")
        return {(ARM, "out"): s[ARM].vr_array(p.arm_out), (TRAJECTORY, "out"): s[TRAJECTORY].vr_array(p.traj_out),
                (CONTROLLER, "in"): s[CONTROLLER].vr_array(p.ctrl_in),
                (CONTROLLER, "out"): s[CONTROLLER].vr_array(p.ctrl_out), (ARM, "in"): s[ARM].vr_array(p.arm_in)}

    def initialize(self):
        """Initialization Mode: the arm's and trajectory's outputs at t_0 -> controller inputs;
        the controller's outputs at t_0 -> the arm; then exit."""
        p, (arm, ctrl, traj) = self.plan, (self.slaves[n] for n in (ARM, CONTROLLER, TRAJECTORY))
        self.vr = self._vrs()
        addr = lambda key: ctypes.addressof(self.vr[key])  # noqa: E731
        rec0, crec0 = self.rec.ctypes.data, self.crec.ctypes.data
        col = self.rec.strides[1]
        self.check(traj, "fmi2GetReal", traj.get_real_raw(traj.component, addr((TRAJECTORY, "out")),
                                                          len(p.traj_out), rec0 + p.traj_col * col))
        self.check(arm, "fmi2GetReal", arm.get_real_raw(arm.component, addr((ARM, "out")), len(p.arm_out), rec0))
        self.check(ctrl, "fmi2SetReal", ctrl.set_real_raw(ctrl.component, addr((CONTROLLER, "in")),
                                                          len(p.ctrl_in), rec0 + p.in_col * col))
        self.check(ctrl, "fmi2GetReal", ctrl.get_real_raw(ctrl.component, addr((CONTROLLER, "out")),
                                                          len(p.ctrl_out), crec0))
        self.check(arm, "fmi2SetReal", arm.set_real_raw(arm.component, addr((ARM, "in")), len(p.arm_in), crec0))
        for s in (ctrl, arm, traj):
            self.guarded(s, s.fmu.exitInitializationMode)
        self.k = 0

    def _addresses(self):
        """Per step k, the addresses the raw calls read or write: the controller's inputs (rec
        row k), its outputs (crec row k+1), the torque the arm takes, the arm's and the
        trajectory's outputs (rec row k+1)."""
        n, rec, crec, p = len(self.t) - 1, self.rec, self.crec, self.plan

        def rows(array, first, column=0):
            address, stride = array.ctypes.data + column * array.strides[1], array.strides[0]
            return range(address + first * stride, address + (first + n) * stride, stride)

        # Gauss-Seidel: the arm takes tau(t_k) just computed (crec[k+1]); Jacobi: the
        # controller's previous output (crec[k])
        tau_row = 1 if self.scheme == "gauss-seidel" else 0
        return rows(rec, 0, p.in_col), rows(crec, 1), rows(crec, tau_row), rows(rec, 1), rows(rec, 1, p.traj_col)

    def run(self, progress):
        """The stepping loop over t_0..t_n-1 on the raw function pointers."""
        n, p = len(self.t) - 1, self.plan
        arm, ctrl, traj = (self.slaves[x] for x in (ARM, CONTROLLER, TRAJECTORY))
        c_comp, a_comp, t_comp = ctrl.component, arm.component, traj.component
        c_set, c_get, c_step = ctrl.set_real_raw, ctrl.get_real_raw, ctrl.do_step_raw
        a_set, a_get, a_step = arm.set_real_raw, arm.get_real_raw, arm.do_step_raw
        t_get, t_step = traj.get_real_raw, traj.do_step_raw
        c_in, c_out = ctypes.addressof(self.vr[CONTROLLER, "in"]), ctypes.addressof(self.vr[CONTROLLER, "out"])
        a_in, a_out = ctypes.addressof(self.vr[ARM, "in"]), ctypes.addressof(self.vr[ARM, "out"])
        t_out = ctypes.addressof(self.vr[TRAJECTORY, "out"])
        n_cin, n_cout = len(p.ctrl_in), len(p.ctrl_out)
        n_ain, n_aout, n_tout = len(p.arm_in), len(p.arm_out), len(p.traj_out)
        report_every, report = _reporter(progress, n, scenarios.label(self.controller))
        loop0 = time.perf_counter()
        for k, now, h, ia, ca, ta, oa, ra in zip(range(n), self.t.tolist(), np.diff(self.t).tolist(),
                                                  *self._addresses()):
            self.now = now
            st = c_set(c_comp, c_in, n_cin, ia)
            if st > 1:
                self.check(ctrl, "fmi2SetReal", st)
            st = c_step(c_comp, now, h, 1)
            if st > 1:
                self.check(ctrl, "fmi2DoStep", st)
            st = c_get(c_comp, c_out, n_cout, ca)
            if st > 1:
                self.check(ctrl, "fmi2GetReal", st)
            st = a_set(a_comp, a_in, n_ain, ta)
            if st > 1:
                self.check(arm, "fmi2SetReal", st)
            st = a_step(a_comp, now, h, 1)
            if st > 1:
                self.check(arm, "fmi2DoStep", st)
            st = a_get(a_comp, a_out, n_aout, oa)
            if st > 1:
                self.check(arm, "fmi2GetReal", st)
            st = t_step(t_comp, now, h, 1)
            if st > 1:
                self.check(traj, "fmi2DoStep", st)
            st = t_get(t_comp, t_out, n_tout, ra)
            if st > 1:
                self.check(traj, "fmi2GetReal", st)
            self.k = k + 1
            if k % report_every == report_every - 1:
                report(k + 1, n, now + h)
        self.loop_time = time.perf_counter() - loop0
        self.now = float(self.t[-1])

    def result(self, messages=()) -> Result:
        """The Result of the samples t_0..t_k reached (all of them after a complete run)."""
        m, p, rec, crec = max(self.k, 0), self.plan, self.rec, self.crec
        # C-contiguous copies: numpy's reductions (the metrics) sum in an order that depends on the layout
        pair = lambda component, name: np.ascontiguousarray(  # noqa: E731
            rec[: m + 1, [p.column(component, f"{name}[{i}]") for i in (1, 2)]])
        cpair = lambda name: np.ascontiguousarray(crec[: m + 1, [p.ctrl_out.index(f"{name}[{i}]") for i in (1, 2)]])  # noqa: E731
        estimated = all(x in p.ctrl_out for x in _ESTIMATES)
        tau_out = cpair("tau")
        # the torque applied over [t_k, t_k+1]: tau(t_k) (Gauss-Seidel) or the output before it (Jacobi)
        tau = np.ascontiguousarray(tau_out[1:] if self.scheme == "gauss-seidel" else tau_out[:-1])
        complete = m == len(self.t) - 1
        return Result(
            controller=self.controller, label=scenarios.label(self.controller), scheme=self.scheme,
            step=self.step, stop=float(self.t[-1]), t=self.t[: m + 1].copy(),
            q=pair(ARM, "q"), qd=pair(ARM, "qd"), q_ref=pair(TRAJECTORY, "q_ref"),
            qd_ref=pair(TRAJECTORY, "qd_ref"), qdd_ref=pair(TRAJECTORY, "qdd_ref"), tau=tau,
            q_hat=cpair("q_hat") if estimated else None, qd_hat=cpair("qd_hat") if estimated else None,
            wall_time=time.perf_counter() - self.wall0, loop_time=self.loop_time if complete else 0.0,
            messages=list(messages), tau_out=tau_out)


def _reporter(progress, n, label):
    """(every how many steps, the call): False is silent, True a line to stderr every 10 %, a
    callable gets ``progress(steps_done, n)`` about 100 times (not part of the FMI call sequence)."""
    if callable(progress):
        return max(n // 100, 1), lambda k, n, now: progress(k, n)
    if not progress:
        return n + 1, None

    def line(k, n, now):
        print(f"  {label}: t = {now:6.3f} s ({100 * k / n:3.0f} %)", file=sys.stderr, flush=True)

    return max(n // 10, 1), line


# ---- FMI 3.0 ---------------------------------------------------------------------------------
# the raw functions of the inner loop, typed with void* pointers (addresses into numpy arrays)
_P = ctypes.c_void_p
_FMI3_RAW = {
    "fmi3SetFloat64": (ctypes.c_int, (_P, _P, ctypes.c_size_t, _P, ctypes.c_size_t)),
    "fmi3GetFloat64": (ctypes.c_int, (_P, _P, ctypes.c_size_t, _P, ctypes.c_size_t)),
    "fmi3DoStep": (ctypes.c_int, (_P, ctypes.c_double, ctypes.c_double, ctypes.c_bool, _P, _P, _P, _P)),
}
# FMI 3.0 type -> how fmpy's wrappers take a value of it
_FMI3_SETTERS = {"Float64": ("setFloat64", float), "Int32": ("setInt32", int), "Boolean": ("setBoolean", bool)}


def _parse_start(var) -> list:
    """The start value of an FMI 3.0 variable as a list of its elements (arrays: space-separated)."""
    if var.start is None:
        raise TypeError(f"{var.name} has no start value")
    words = var.start.split() if var.shape else [var.start]
    if var.type == "Boolean":
        return [w in ("true", "1") for w in words]
    return [int(w) if var.type == "Int32" else float(w) for w in words]


def element_map(model_description) -> dict:
    """FMI 2.0 element name -> (FMI 3.0 variable, index): ``x[i]`` is element i-1 of array ``x``
    (the .ssd's connectors and the presets name elements so); a scalar keeps its name, index 0."""
    out = {}
    for var in model_description.modelVariables:
        if var.shape:
            if len(var.shape) != 1:
                raise TypeError(f"{var.name}: only 1-d arrays map onto x[i] names")
            for i in range(var.shape[0]):
                out[f"{var.name}[{i + 1}]"] = (var, i)
        else:
            out[var.name] = (var, 0)
    return out


def whole_arrays(elements: dict, values: dict, written=None) -> dict:
    """Element-name ``values`` (``{"Kp[2]": 3.0, "alpha1": 0.5}``) as whole FMI 3.0 variables:
    value reference -> (variable, every element's value), the elements not given taken from
    ``written`` (value reference -> the values set before) or else the start values."""
    arrays = {}
    for name, value in values.items():
        if name not in elements:
            raise KeyError(f"no variable {name!r}")
        var, index = elements[name]
        if var.type not in _FMI3_SETTERS:
            raise TypeError(f"cannot set {var.type} variable {name!r}")
        vr = var.valueReference
        if vr not in arrays:
            arrays[vr] = (var, list((written or {}).get(vr) or _parse_start(var)))
        arrays[vr][1][index] = _FMI3_SETTERS[var.type][1](value)
    return arrays


def set_by_element(fmu, elements: dict, values: dict):
    """Set element-name ``values`` on an fmpy FMI 3.0 instance (any interface), each array whole."""
    for vr, (var, whole) in whole_arrays(elements, values).items():
        getattr(fmu, _FMI3_SETTERS[var.type][0])([vr], whole)


class Fmi3Slave(Slave):
    """One instantiated FMI 3.0 Co-Simulation FMU for the master (fmpy's ``FMU3Slave``), addressed
    by FMI 2.0 element names; arrays are set whole (FMI 3.0 sets every element of an array), from
    the values set before or else the start values. ``set_real_raw``/``get_real_raw``/``do_step_raw``:
    the raw ``fmi3SetFloat64``/``fmi3GetFloat64``/``fmi3DoStep``."""

    def __init__(self, path, instance_name=None, logging_on=False, max_messages=2000):
        self.path = Path(path).resolve()
        if not self.path.is_file():
            raise FileNotFoundError(f"{self.path} not found (build the FMI 3.0 FMUs with tools/package)")
        self.md = read_model_description(str(self.path))
        if not self.md.fmiVersion.startswith("3.") or self.md.coSimulation is None:
            raise ValueError(f"{self.path} is no FMI 3.0 Co-Simulation FMU (fmiVersion {self.md.fmiVersion})")
        self.model = self.md.coSimulation.modelIdentifier
        self.elements = element_map(self.md)
        self.variables = {name: var for name, (var, _) in self.elements.items()}
        self.vr = {name: var.valueReference for name, (var, _) in self.elements.items()}
        self.written = {}  # value reference -> the whole array last set
        self.messages = collections.deque(maxlen=max_messages)
        self._seq = collections.deque(maxlen=max_messages)
        self.status = OK
        self.instance_name = f"{instance_name or self.model}_{next(Slave._instance_ids)}"
        self._unzipdir = extract(str(self.path))
        self.fmu = None
        ref = weakref.ref(self)

        def log_message(env, status, category, message):
            slave = ref()
            if slave is not None:
                slave._log(status, category, message)

        self.env, _ = new_sink()  # FMI 3.0 routes by the callback itself; kept for Slave.close
        try:
            self.fmu = FMU3Slave(guid=self.md.guid, unzipDirectory=self._unzipdir, modelIdentifier=self.model,
                                 instanceName=self.instance_name)
            self.fmu.instantiate(loggingOn=logging_on, logMessage=log_message)
        except BaseException:
            self.fmu = None
            drop_sink(self.env)
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            raise
        raw = {name: ctypes.CFUNCTYPE(restype, *argtypes)(ctypes.cast(getattr(self.fmu.dll, name), _P).value)
               for name, (restype, argtypes) in _FMI3_RAW.items()}
        self.set_real_raw, self.get_real_raw = raw["fmi3SetFloat64"], raw["fmi3GetFloat64"]
        self.do_step_raw = raw["fmi3DoStep"]
        self.component = self.fmu.component

    def exchange(self, names) -> tuple:
        """(value references, number of values) of elements that make whole arrays in element
        order, for one raw get or set of all of them."""
        vrs, k = [], 0
        while k < len(names):
            if names[k] not in self.elements:
                raise KeyError(f"{self.model}: no variable {names[k]!r}")
            var, index = self.elements[names[k]]
            n = int(np.prod(var.shape)) if var.shape else 1
            want = [f"{var.name}[{i + 1}]" for i in range(n)] if var.shape else [var.name]
            if index != 0 or list(names[k:k + n]) != want:
                raise ValueError(f"{self.model}: the exchange {names} does not cover {var.name} whole, in order")
            vrs.append(var.valueReference)
            k += n
        return (ctypes.c_uint * len(vrs))(*vrs), len(names)

    def set(self, values: dict):
        """Set variables by element name (Float64, Int32 or Boolean): each touched array whole."""
        for vr, (var, whole) in whole_arrays(self.elements, self.expand(values), self.written).items():
            getattr(self.fmu, _FMI3_SETTERS[var.type][0])([vr], whole)
            self.written[vr] = whole

    def get(self, names):
        """Read variables by element name; a list (float, int or bool by type)."""
        out = []
        for name in names:
            var, index = self.elements[name]
            n = int(np.prod(var.shape)) if var.shape else 1
            if var.type not in _FMI3_SETTERS:
                raise TypeError(f"{self.model}: cannot get {var.type} variable {name!r}")
            values = getattr(self.fmu, "get" + var.type)([var.valueReference], nValues=n)
            out.append(_FMI3_SETTERS[var.type][1](values[index]))
        return out


class _Loop3(_Loop):
    """The loop of ``_Loop`` on FMI 3.0 instances: the same calls in the same order, each
    exchange one ``fmi3SetFloat64``/``fmi3GetFloat64`` of whole arrays."""

    def open(self, fmu_dir, params):
        """Instantiate, parameterize and enter Initialization Mode (start and stop time given)."""
        for name in (ARM, CONTROLLER, TRAJECTORY):
            self.slaves[name] = Fmi3Slave(fmu_path(self.models[name], fmu_dir))
        for name, (base, overrides) in params.items():
            s = self.slaves[name]
            values = dict(base)
            values.update(s.expand(overrides or {}))
            self.guarded(s, s.set, values)
        start, stop = float(self.t[0]), float(self.t[-1])
        for s in self.slaves.values():
            self.guarded(s, s.fmu.enterInitializationMode, startTime=start, stopTime=stop)

    def _vrs(self):
        """(value references, number of values) of the five exchanges, by (component, direction)."""
        p, s = self.plan, self.slaves
        exchanged = {ARM: p.arm_out + p.arm_in, TRAJECTORY: p.traj_out, CONTROLLER: p.ctrl_in + p.ctrl_out}
        for name, names in exchanged.items():
            other = [n for n in names if s[name].variables[n].type != "Float64"]
            if other:
                raise TypeError(f"{s[name].model}: {other} are not Float64 (the loop exchanges Float64 only)")
        return {(ARM, "out"): s[ARM].exchange(p.arm_out), (TRAJECTORY, "out"): s[TRAJECTORY].exchange(p.traj_out),
                (CONTROLLER, "in"): s[CONTROLLER].exchange(p.ctrl_in),
                (CONTROLLER, "out"): s[CONTROLLER].exchange(p.ctrl_out), (ARM, "in"): s[ARM].exchange(p.arm_in)}

    def _raw(self, slave, fname, key, address):
        """One raw get or set of the exchange ``key`` at ``address``; its status checked."""
        vrs, n = self.vr[key]
        call = slave.get_real_raw if fname == "fmi3GetFloat64" else slave.set_real_raw
        self.check(slave, fname, call(slave.component, ctypes.addressof(vrs), len(vrs), address, n))

    def initialize(self):
        """As ``_Loop.initialize``: t_0's outputs to the controller, its tau to the arm; then exit."""
        p, (arm, ctrl, traj) = self.plan, (self.slaves[n] for n in (ARM, CONTROLLER, TRAJECTORY))
        self.vr = self._vrs()
        rec0, crec0, col = self.rec.ctypes.data, self.crec.ctypes.data, self.rec.strides[1]
        self._raw(traj, "fmi3GetFloat64", (TRAJECTORY, "out"), rec0 + p.traj_col * col)
        self._raw(arm, "fmi3GetFloat64", (ARM, "out"), rec0)
        self._raw(ctrl, "fmi3SetFloat64", (CONTROLLER, "in"), rec0 + p.in_col * col)
        self._raw(ctrl, "fmi3GetFloat64", (CONTROLLER, "out"), crec0)
        self._raw(arm, "fmi3SetFloat64", (ARM, "in"), crec0)
        for s in (ctrl, arm, traj):
            self.guarded(s, s.fmu.exitInitializationMode)
        self.k = 0

    def run(self, progress):
        """The stepping loop over t_0..t_n-1 on the raw FMI 3.0 function pointers."""
        n, vr = len(self.t) - 1, self.vr
        arm, ctrl, traj = (self.slaves[x] for x in (ARM, CONTROLLER, TRAJECTORY))
        c_comp, a_comp, t_comp = ctrl.component, arm.component, traj.component
        c_set, c_get, c_step = ctrl.set_real_raw, ctrl.get_real_raw, ctrl.do_step_raw
        a_set, a_get, a_step = arm.set_real_raw, arm.get_real_raw, arm.do_step_raw
        t_get, t_step = traj.get_real_raw, traj.do_step_raw
        (c_in, n_cin), (c_out, n_cout) = vr[CONTROLLER, "in"], vr[CONTROLLER, "out"]
        (a_in, n_ain), (a_out, n_aout), (t_out, n_tout) = vr[ARM, "in"], vr[ARM, "out"], vr[TRAJECTORY, "out"]
        nv_cin, nv_cout, nv_ain, nv_aout, nv_tout = (len(v) for v in (c_in, c_out, a_in, a_out, t_out))
        c_in, c_out, a_in, a_out, t_out = (ctypes.addressof(v) for v in (c_in, c_out, a_in, a_out, t_out))
        # fmi3DoStep's out-arguments; no event mode and no early return are requested, so only
        # terminateSimulation can ask the master for anything
        handling, terminated, early, last = ctypes.c_bool(), ctypes.c_bool(), ctypes.c_bool(), ctypes.c_double()
        out_args = [ctypes.addressof(x) for x in (handling, terminated, early, last)]
        report_every, report = _reporter(progress, n, scenarios.label(self.controller))
        loop0 = time.perf_counter()
        for k, now, h, ia, ca, ta, oa, ra in zip(range(n), self.t.tolist(), np.diff(self.t).tolist(),
                                                  *self._addresses()):
            self.now = now
            st = c_set(c_comp, c_in, nv_cin, ia, n_cin)
            if st > 1:
                self.check(ctrl, "fmi3SetFloat64", st)
            st = c_step(c_comp, now, h, True, *out_args)
            if st > 1 or terminated.value:
                self._step_failed(ctrl, st)
            st = c_get(c_comp, c_out, nv_cout, ca, n_cout)
            if st > 1:
                self.check(ctrl, "fmi3GetFloat64", st)
            st = a_set(a_comp, a_in, nv_ain, ta, n_ain)
            if st > 1:
                self.check(arm, "fmi3SetFloat64", st)
            st = a_step(a_comp, now, h, True, *out_args)
            if st > 1 or terminated.value:
                self._step_failed(arm, st)
            st = a_get(a_comp, a_out, nv_aout, oa, n_aout)
            if st > 1:
                self.check(arm, "fmi3GetFloat64", st)
            st = t_step(t_comp, now, h, True, *out_args)
            if st > 1 or terminated.value:
                self._step_failed(traj, st)
            st = t_get(t_comp, t_out, nv_tout, ra, n_tout)
            if st > 1:
                self.check(traj, "fmi3GetFloat64", st)
            self.k = k + 1
            if k % report_every == report_every - 1:
                report(k + 1, n, now + h)
        self.loop_time = time.perf_counter() - loop0
        self.now = float(self.t[-1])

    def _step_failed(self, slave, status):
        """fmi3DoStep above fmi3Warning, or an FMU that asked to terminate the simulation."""
        if status > WARNING:
            self.check(slave, "fmi3DoStep", status)
        # status stays at most fmi3Warning, so that close() calls fmi3Terminate as the FMU asked
        raise CosimError(slave.model, "fmi3DoStep (terminateSimulation)", status, self.now, self.messages(), None)


def run_alone(model: str, times, fmu_dir=None, params: dict | None = None, inputs: dict | None = None,
              drive=None, observe=()) -> dict:
    """Drive one FMU on its own over the communication points ``times`` (t_0 < ... < t_n).

    ``params``: set in Instantiated; ``inputs``: set in Initialization Mode (values at t_0);
    ``drive``: optional (input names, rows of shape (n, len(names))): row k is set before
    ``doStep(t_k, t_k+1 - t_k)``. Returns ``{name: array of n+1 values}`` for the ``observe``d
    outputs, read after initialization and after each step. (No coupling: what an importer
    does with one FMU and no connections, e.g. to replay recorded inputs.)
    """
    t = np.asarray(times, dtype=np.float64)
    n = len(t) - 1
    observe = list(observe)
    rec = {name: np.empty(n + 1) for name in observe}
    with Slave(fmu_path(model, fmu_dir)) as s:
        s.set(params or {})
        s.fmu.setupExperiment(startTime=float(t[0]))
        s.fmu.enterInitializationMode()
        s.set(inputs or {})
        s.fmu.exitInitializationMode()
        out_vrs = s.vrs(observe)

        def record(k):
            for name, value in zip(observe, s.fmu.getReal(out_vrs)):
                rec[name][k] = value

        record(0)
        d_vrs = s.vrs(drive[0]) if drive is not None else None
        tl, hl = t.tolist(), np.diff(t).tolist()
        for k in range(n):
            if drive is not None:
                s.fmu.setReal(d_vrs, np.asarray(drive[1][k], dtype=np.float64).tolist())
            s.fmu.doStep(currentCommunicationPoint=tl[k], communicationStepSize=hl[k])
            record(k + 1)
    return rec


def main(argv=None):
    """Quick manual check: python -m armfmu.master [controller] [step] [stop]"""
    import json

    from .metrics import metrics

    argv = sys.argv[1:] if argv is None else argv
    ctl = argv[0] if len(argv) > 0 else "oftc"
    h = float(argv[1]) if len(argv) > 1 else 5e-5
    tf = float(argv[2]) if len(argv) > 2 else 10.0
    print(json.dumps(metrics(run_closed_loop(ctl, step=h, stop=tf, progress=True)), indent=2))


if __name__ == "__main__":
    main()
