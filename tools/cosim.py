"""Co-simulation master for the robot-arm FMUs (FMI 2.0 Co-Simulation, driven with fmpy).

Couples one controller FMU (OftcController or FidcController) with the plant FMU
(TwoLinkArm) in a fixed-step Gauss–Seidel loop, controller first, then plant:

    at t_k = t0 + k*h:
        controller inputs  <- plant outputs q(t_k) [, qd(t_k)] and the reference at t_k
        controller.doStep(t_k, h)          # samples the inputs, holds tau(t_k) over the step
        plant.tau          <- controller.tau
        plant.doStep(t_k, h)               # integrates [t_k, t_k+h] with tau held
        q(t_k+1), qd(t_k+1) <- plant outputs

which is the exact sampled-data loop (zero-order hold, no extra delay). ``scheme="jacobi"``
instead feeds the plant the controller output of the previous step (one step of delay).

Value references are resolved by name from each FMU's modelDescription.xml. The inner loop
calls the FMUs' raw ``fmi2SetReal``/``fmi2GetReal``/``fmi2DoStep`` function pointers with
addresses into preallocated numpy arrays, so that a 200,000-step run takes a few seconds.

Usage::

    from cosim import run_closed_loop, metrics
    r = run_closed_loop("oftc")                # 10 s at 50 us, paper's scenario
    print(metrics(r))
"""

from __future__ import annotations

import collections
import ctypes
import itertools
import math
import shutil
import sys
import time
import weakref
from ctypes import CFUNCTYPE, byref, c_double, c_int, c_size_t, c_uint, c_void_p
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from fmpy import calloc, extract, free, read_model_description
from fmpy.fmi1 import FMICallException, printLogMessage
from fmpy.fmi2 import (
    FMU2Slave,
    fmi2CallbackAllocateMemoryTYPE,
    fmi2CallbackFreeMemoryTYPE,
    fmi2CallbackFunctions,
    fmi2CallbackLoggerTYPE,
)

REPO_ROOT = Path(__file__).resolve().parents[1]
DEFAULT_FMU_DIR = REPO_ROOT / "target" / "fmu"

PLANT = "TwoLinkArm"
CONTROLLERS = {
    # name: (model, fixed parameter overrides)
    "oftc": ("OftcController", {}),
    "oftc_friction": ("OftcController", {"observer_friction": True}),
    "fidc": ("FidcController", {}),
    # beyond the paper (issue 5; docs/results.md): OftcController's extra parameters
    # tuning only: faster, critically damped HGO (h1 = 2, h2 = 1), nominal friction in the
    # observer and in the control law
    "oftc_tuned": ("OftcController", {"epsilon": 0.005, "h1": 2.0, "h2": 1.0,
                                      "observer_friction": True, "friction_compensation": True}),
    # structural: Khalil's extended HGO (σ̂ cancelled in τ), paper's ε, (s + 1)^3 gains
    "oftc_eso": ("OftcController", {"law": 1, "h1": 3.0, "h2": 3.0, "h3": 1.0}),
    # extended HGO, fast (ε = 2 ms), the model's inertia scaled by 0.175 (the observer's
    # Routh-Hurwitz condition s·λ(M⁻¹M0) < h1·h2/h3 and the 50 us sampling bound the usable
    # scale; docs/results.md), Kd = 12.5,
    # nominal friction in observer and law, |τ| <= 250 N.m
    "oftc_beyond": ("OftcController", {"law": 1, "h1": 3.0, "h2": 3.0, "h3": 1.0,
                                       "epsilon": 0.002, "model_inertia_scale": 0.175,
                                       "Kd": [12.5, 12.5], "observer_friction": True,
                                       "friction_compensation": True, "tau_max": 250.0}),
}
LABELS = {
    "oftc": "OFTC + HGO (paper)",
    "oftc_friction": "OFTC + HGO + observer friction",
    "fidc": "FIDC",
    "oftc_tuned": "OFTC + HGO tuned (eps 5 ms, F0)",
    "oftc_eso": "OFTC + extended HGO (eps 10 ms)",
    "oftc_beyond": "OFTC + extended HGO (eps 2 ms, s 0.175, Kd 12.5, F0)",
}

STATUS_LABELS = ["OK", "WARNING", "DISCARD", "ERROR", "FATAL", "PENDING"]
FMI2_OK, FMI2_WARNING, FMI2_DISCARD, FMI2_ERROR, FMI2_FATAL = range(5)

TWO_PI = 2.0 * math.pi


def fmu_path(model: str, fmu_dir=None) -> Path:
    """Path of ``<fmu_dir>/<model>.fmu`` (default fmu_dir: <repo>/target/fmu)."""
    return Path(fmu_dir if fmu_dir is not None else DEFAULT_FMU_DIR) / f"{model}.fmu"


# Raw C prototypes with void* arguments, so that plain integer addresses (into numpy
# buffers) can be passed without creating ctypes pointer objects in the inner loop.
_SetGetRealT = CFUNCTYPE(c_int, c_void_p, c_void_p, c_size_t, c_void_p)
_DoStepT = CFUNCTYPE(c_int, c_void_p, c_double, c_double, c_int)


def _raw(slave: FMU2Slave, name: str, proto):
    """Re-type the FMU2Slave's loaded C function ``name`` with ``proto``."""
    address = ctypes.cast(slave._functions[name], c_void_p).value
    return proto(address)


# --- FMU log messages -----------------------------------------------------------------------
# fmpy formats the FMU's printf-style messages in a native proxy (fmpy.logging.addLoggerProxy)
# that keeps ONE global pointer to the Python logger: the last one registered receives the
# messages of every FMU in the process. So a single module-level logger is registered and
# routes each message to its Slave by the instance name the FMU passes back; messages of
# other instances (e.g. fmpy.simulate_fmu's) are printed the way fmpy prints them.
_ROUTES: dict = {}
_INSTANCE_IDS = itertools.count(1)
_MESSAGE_SEQ = itertools.count()


def _route_log_message(env, instance_name, status, category, message):
    try:
        name = instance_name.decode("utf-8", "replace") if instance_name else ""
        ref = _ROUTES.get(name)
        slave = ref() if ref is not None else None
        if slave is not None:
            slave._log(status, category, message)
        else:
            printLogMessage(env, instance_name, status, category, message)
    except Exception:  # never let an exception escape into C
        pass


_LOGGER = fmi2CallbackLoggerTYPE(_route_log_message)


def _install_logger_proxy(callbacks):
    try:
        from fmpy.logging import addLoggerProxy

        addLoggerProxy(byref(callbacks))
    except Exception:  # pragma: no cover - the proxy ships with fmpy's wheels
        pass


def merged_messages(*slaves):
    """The log messages of several Slaves, in the order they were logged."""
    pairs = [p for s in slaves if s is not None for p in s.ordered_messages()]
    return [text for _, text in sorted(pairs)]


class CosimError(FMICallException):
    """An FMI call failed during a (co-)simulation (an ``FMICallException`` with context).

    Attributes: ``model`` (FMU that failed), ``function`` (FMI function), ``status``,
    ``time`` (communication point reached, s), ``messages`` (the FMUs' logged messages),
    ``result`` (the partial Result up to ``time``, or None).
    """

    def __init__(self, model, function, status, time_reached, messages, result=None):
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
        text = (
            f"{model}: {function} returned {label} at t = {time_reached:.9g} s"
            + ("; FMU log:\n  " + "\n  ".join(messages) if messages else "; the FMU logged nothing")
        )
        Exception.__init__(self, text)
        self.model = model
        self.function = function
        self.status = status
        self.time = time_reached
        self.messages = list(messages)
        self.result = result


class Slave:
    """One instantiated FMI 2 co-simulation FMU, with name-based access and a log.

    ``Slave(path)`` extracts the FMU, reads its model description, loads the binary
    (``fmpy.fmi2.FMU2Slave``) and instantiates it with a logger that records every message
    the FMU logs into ``self.messages``. Use ``close()`` (or a ``with`` block) to free it.
    """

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
        self.status = FMI2_OK
        # unique instance name: the FMU passes it back with each log message, which is how
        # messages are routed to their instance (see _route_log_message)
        self.instance_name = f"{instance_name or self.model}_{next(_INSTANCE_IDS)}"
        self._unzipdir = extract(str(self.path))
        self.fmu = None
        try:
            self.fmu = FMU2Slave(
                guid=self.md.guid,
                unzipDirectory=self._unzipdir,
                modelIdentifier=self.model,
                instanceName=self.instance_name,
            )
            self._callbacks = fmi2CallbackFunctions()
            self._callbacks.logger = _LOGGER
            self._callbacks.allocateMemory = fmi2CallbackAllocateMemoryTYPE(calloc)
            self._callbacks.freeMemory = fmi2CallbackFreeMemoryTYPE(free)
            _install_logger_proxy(self._callbacks)
            _ROUTES[self.instance_name] = weakref.ref(self)
            self.fmu.instantiate(callbacks=self._callbacks, loggingOn=logging_on)
        except BaseException:
            self.fmu = None
            _ROUTES.pop(self.instance_name, None)
            shutil.rmtree(self._unzipdir, ignore_errors=True)
            raise
        self.set_real_raw = _raw(self.fmu, "fmi2SetReal", _SetGetRealT)
        self.get_real_raw = _raw(self.fmu, "fmi2GetReal", _SetGetRealT)
        self.do_step_raw = _raw(self.fmu, "fmi2DoStep", _DoStepT)
        self.component = self.fmu.component

    # -- logging -------------------------------------------------------------------------
    def _log(self, status, category, message):
        label = STATUS_LABELS[status] if 0 <= status < len(STATUS_LABELS) else str(status)
        cat = category.decode("utf-8", "replace") if category else ""
        msg = message.decode("utf-8", "replace") if message else ""
        self.messages.append(f"[{label}] {self.model}" + (f" ({cat})" if cat else "") + f": {msg}")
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
        out = {}
        for name, value in (values or {}).items():
            if name not in self.vr and isinstance(value, (list, tuple, np.ndarray)):
                for i, v in enumerate(value, start=1):
                    out[f"{name}[{i}]"] = v
            else:
                out[name] = value
        return out

    def set(self, values: dict):
        """Set variables by name (Real or Boolean, per the model description)."""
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
        """Read variables by name; returns a list (float for Real, bool for Boolean)."""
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
            if self.status < FMI2_FATAL:  # no call is allowed after fmi2Fatal
                try:
                    if self.status <= FMI2_WARNING:
                        self.fmu.terminate()
                except FMICallException:
                    pass
                try:
                    self.fmu.freeInstance()  # also dlclose()s the library
                except FMICallException:
                    pass
            self.fmu = None
        _ROUTES.pop(self.instance_name, None)
        shutil.rmtree(self._unzipdir, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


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

    @property
    def e(self) -> np.ndarray:
        """Tracking error q - q_ref, shape (n+1, 2)."""
        return self.q - self.q_ref


def reference(t):
    """Reference of the paper: q_d = sin(2 pi t) for both joints, and its derivatives."""
    t = np.asarray(t, dtype=float)
    s, c = np.sin(TWO_PI * t), np.cos(TWO_PI * t)
    q = np.stack([s, s], axis=-1)
    qd = np.stack([TWO_PI * c, TWO_PI * c], axis=-1)
    qdd = np.stack([-TWO_PI**2 * s, -TWO_PI**2 * s], axis=-1)
    return q, qd, qdd


# Column layout of the per-step state/reference record (one row per t_k). The plant writes
# [qd1, qd2, q1, q2] into columns 0..3; OFTC reads its 8 inputs [q, q_ref, qd_ref, qdd_ref]
# from columns 2..9, FIDC its 10 inputs [qd, q, q_ref, qd_ref, qdd_ref] from columns 0..9.
_PLANT_OUT = ["qd[1]", "qd[2]", "q[1]", "q[2]"]
_REF_IN = ["q_ref[1]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]"]
_OFTC_IN = ["q[1]", "q[2]"] + _REF_IN
_FIDC_IN = ["qd[1]", "qd[2]", "q[1]", "q[2]"] + _REF_IN
_OFTC_OUT = ["tau[1]", "tau[2]", "q_hat[1]", "q_hat[2]", "qd_hat[1]", "qd_hat[2]"]
_FIDC_OUT = ["tau[1]", "tau[2]"]
_TAU = ["tau[1]", "tau[2]"]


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
) -> Result:
    """Co-simulate ``controller`` ("oftc", "oftc_friction" or "fidc") with TwoLinkArm.

    ``step``: communication step h (s); ``stop``: stop time (s). ``controller_params`` /
    ``plant_params``: start values by name (``{"Kp": [10, 10]}`` expands to Kp[1], Kp[2]).
    ``scheme``: "gauss-seidel" (default, exact sampled-data loop) or "jacobi" (the plant
    gets the controller output of the previous step). ``progress``: True prints progress to
    stderr; a callable is called as ``progress(steps_done, n)`` about 100 times per run.
    Raises ``CosimError`` (with the FMUs' log and the time reached) if an FMI call fails.
    """
    if controller not in CONTROLLERS:
        raise ValueError(f"controller must be one of {sorted(CONTROLLERS)}, not {controller!r}")
    if scheme not in ("gauss-seidel", "jacobi"):
        raise ValueError("scheme must be 'gauss-seidel' or 'jacobi'")
    if not step > 0 or not stop > start:
        raise ValueError("need step > 0 and stop > start")
    model, fixed = CONTROLLERS[controller]
    params = dict(fixed)
    params.update(controller_params or {})
    n = int(round((stop - start) / step))
    if n < 1 or abs(start + n * step - stop) > 1e-9 * max(1.0, abs(stop)):
        raise ValueError(f"stop - start = {stop - start} is not a multiple of step = {step}")

    wall0 = time.perf_counter()
    plant = ctrl = None
    now = start
    k = -1
    # time grid and reference, computed up front (t_k = start + k*h; exact stop at the end)
    t = start + step * np.arange(n + 1)
    t[-1] = stop
    q_ref, qd_ref, qdd_ref = reference(t)
    is_oftc = model == "OftcController"
    rec = np.zeros((n + 1, 10))  # [qd1, qd2, q1, q2, q_ref(2), qd_ref(2), qdd_ref(2)]
    rec[:, 4:6], rec[:, 6:8], rec[:, 8:10] = q_ref, qd_ref, qdd_ref
    c_out_names = _OFTC_OUT if is_oftc else _FIDC_OUT
    n_cout = len(c_out_names)
    # crec[0] = controller outputs after initialization [tau(t0), hat(t0)];
    # crec[k+1] = outputs after doStep(t_k): [tau(t_k) (held over the step), hat(t_k+1)]
    crec = np.zeros((n + 1, n_cout))

    def partial_result(upto):
        """Result with the samples up to communication point index ``upto``."""
        m = max(upto, 0)
        return _make_result(controller, scheme, step, stop, t[: m + 1], rec[: m + 1],
                            crec[: m + 1], is_oftc, time.perf_counter() - wall0, 0.0, [])

    def messages():
        return merged_messages(ctrl, plant)

    def guarded(slave, func, *args, **kwargs):
        """Call an fmpy wrapper; turn its FMICallException into a CosimError."""
        try:
            return func(*args, **kwargs)
        except FMICallException as exc:
            slave.status = exc.status
            raise CosimError(slave.model, exc.function, exc.status, now, messages()) from exc

    try:
        plant = Slave(fmu_path(PLANT, fmu_dir))
        ctrl = Slave(fmu_path(model, fmu_dir))
        for s in (plant, ctrl):
            guarded(s, s.fmu.setupExperiment, startTime=start, stopTime=stop)
        guarded(plant, plant.set, plant_params or {})
        guarded(ctrl, ctrl.set, params)
        for s in (plant, ctrl):
            guarded(s, s.fmu.enterInitializationMode)

        # initial plant outputs -> controller inputs (+ reference at t0); tau(t0) -> plant
        rec_base = rec.ctypes.data
        crec_base = crec.ctypes.data
        row_bytes, crow_bytes = rec.strides[0], crec.strides[0]
        p_out_vr = plant.vr_array(_PLANT_OUT)
        p_tau_vr = plant.vr_array(_TAU)
        c_in_names = _OFTC_IN if is_oftc else _FIDC_IN
        c_in_vr = ctrl.vr_array(c_in_names)
        c_out_vr = ctrl.vr_array(c_out_names)
        n_cin = len(c_in_names)
        in_off = (2 if is_oftc else 0) * rec.strides[1]

        def check(slave, fname, status, t_now):
            if status > FMI2_WARNING:
                slave.status = status
                raise CosimError(slave.model, fname, status, t_now, messages(), None)

        check(plant, "fmi2GetReal", plant.get_real_raw(plant.component, ctypes.addressof(p_out_vr), 4, rec_base), start)
        check(ctrl, "fmi2SetReal", ctrl.set_real_raw(ctrl.component, ctypes.addressof(c_in_vr), n_cin, rec_base + in_off), start)
        check(ctrl, "fmi2GetReal", ctrl.get_real_raw(ctrl.component, ctypes.addressof(c_out_vr), n_cout, crec_base), start)
        check(plant, "fmi2SetReal", plant.set_real_raw(plant.component, ctypes.addressof(p_tau_vr), 2, crec_base), start)
        for s in (ctrl, plant):
            guarded(s, s.fmu.exitInitializationMode)

        # ---- the stepping loop ---------------------------------------------------------
        c_comp, p_comp = ctrl.component, plant.component
        c_set, c_get, c_step = ctrl.set_real_raw, ctrl.get_real_raw, ctrl.do_step_raw
        p_set, p_get, p_step = plant.set_real_raw, plant.get_real_raw, plant.do_step_raw
        c_in_p, c_out_p = ctypes.addressof(c_in_vr), ctypes.addressof(c_out_vr)
        p_tau_p, p_out_p = ctypes.addressof(p_tau_vr), ctypes.addressof(p_out_vr)
        times = t.tolist()
        steps = np.diff(t).tolist()
        in_addrs = range(rec_base + in_off, rec_base + in_off + n * row_bytes, row_bytes)
        out_addrs = range(rec_base + row_bytes, rec_base + (n + 1) * row_bytes, row_bytes)
        cout_addrs = range(crec_base + crow_bytes, crec_base + (n + 1) * crow_bytes, crow_bytes)
        # Gauss-Seidel: the plant takes tau(t_k) just computed (crec[k+1]);
        # Jacobi: the plant takes the controller's previous output (crec[k]).
        shift = 0 if scheme == "gauss-seidel" else crow_bytes
        tau_addrs = range(crec_base + crow_bytes - shift, crec_base + (n + 1) * crow_bytes - shift, crow_bytes)
        # progress: False (silent), True (a line to stderr every 10 %), or a callable
        # progress(steps_done, n) called about 100 times (not part of the FMI call sequence)
        progress_cb = progress if callable(progress) else None
        if progress_cb is not None:
            report_every = max(n // 100, 1)
        else:
            report_every = max(n // 10, 1) if progress else n + 1
        loop0 = time.perf_counter()
        for k, now, h, ia, oa, ca, ta in zip(range(n), times, steps, in_addrs, out_addrs, cout_addrs, tau_addrs):
            st = c_set(c_comp, c_in_p, n_cin, ia)
            if st > 1:
                check(ctrl, "fmi2SetReal", st, now)
            st = c_step(c_comp, now, h, 1)
            if st > 1:
                check(ctrl, "fmi2DoStep", st, now)
            st = c_get(c_comp, c_out_p, n_cout, ca)
            if st > 1:
                check(ctrl, "fmi2GetReal", st, now)
            st = p_set(p_comp, p_tau_p, 2, ta)
            if st > 1:
                check(plant, "fmi2SetReal", st, now)
            st = p_step(p_comp, now, h, 1)
            if st > 1:
                check(plant, "fmi2DoStep", st, now)
            st = p_get(p_comp, p_out_p, 4, oa)
            if st > 1:
                check(plant, "fmi2GetReal", st, now)
            if k % report_every == report_every - 1:
                if progress_cb is not None:
                    progress_cb(k + 1, n)
                    continue
                print(f"  {LABELS[controller]}: t = {now + h:6.3f} s ({100 * (k + 1) / n:3.0f} %)",
                      file=sys.stderr, flush=True)
        loop_time = time.perf_counter() - loop0
        k = n
        now = stop
    except CosimError as err:
        err.result = partial_result(k)  # samples t_0..t_k are complete
        err.messages = messages()
        for s in (ctrl, plant):
            if s is not None:
                s.close()
        raise
    except BaseException:
        for s in (ctrl, plant):
            if s is not None:
                s.close()
        raise

    msgs = messages()
    for s in (ctrl, plant):
        s.close()
    res = _make_result(controller, scheme, step, stop, t, rec, crec, is_oftc,
                       time.perf_counter() - wall0, loop_time, msgs)
    if scheme == "jacobi":
        # the torque applied over [t_k, t_k+1] was the controller's previous output
        res.tau = crec[:n, 0:2].copy()
    return res


def _make_result(controller, scheme, step, stop, t, rec, crec, is_oftc, wall, loop, msgs):
    m = len(t) - 1
    return Result(
        controller=controller,
        label=LABELS[controller],
        scheme=scheme,
        step=step,
        stop=stop,
        t=t.copy(),
        q=rec[:, 2:4].copy(),
        qd=rec[:, 0:2].copy(),
        q_ref=rec[:, 4:6].copy(),
        qd_ref=rec[:, 6:8].copy(),
        qdd_ref=rec[:, 8:10].copy(),
        tau=crec[1 : m + 1, 0:2].copy(),
        q_hat=crec[:, 2:4].copy() if is_oftc else None,
        qd_hat=crec[:, 4:6].copy() if is_oftc else None,
        wall_time=wall,
        loop_time=loop,
        messages=list(msgs),
    )


def _window(t, a, b):
    tol = 1e-9 * max(1.0, abs(b))
    return (t >= a - tol) & (t <= b + tol)


def _rms(x, axis=0):
    return np.sqrt(np.mean(np.square(x), axis=axis))


def metrics(result: Result) -> dict:
    """Scalar metrics of a closed-loop run (lists are per joint [joint 1, joint 2]).

    rms_e_0_10 / rms_e_2_10: RMS of e = q - q_ref (rad) over [0, stop] / [2, stop];
    max_abs_e_2_10: max |e| over [2, stop] (rad); peak_abs_tau / rms_tau: over the held
    torques (N.m); rms_obs_qd_err: RMS of qd - qd_hat over [0.5, stop] (rad/s), None for
    FIDC; wall_time_s: wall-clock time of the run (s). The window names assume stop = 10 s.
    """
    r = result
    t, e = r.t, r.e
    stop = r.t[-1]
    w_all, w_ss = _window(t, 0.0, stop), _window(t, 2.0, stop)
    out = {
        "controller": r.controller,
        "label": r.label,
        "scheme": r.scheme,
        "step_s": r.step,
        "stop_s": float(stop),
        "rms_e_0_10": _rms(e[w_all]).tolist(),
        "rms_e_2_10": _rms(e[w_ss]).tolist() if w_ss.any() else [None, None],
        "max_abs_e_2_10": np.max(np.abs(e[w_ss]), axis=0).tolist() if w_ss.any() else [None, None],
        "peak_abs_tau": np.max(np.abs(r.tau), axis=0).tolist(),
        "rms_tau": _rms(r.tau).tolist(),
        "rms_obs_qd_err": None,
        "wall_time_s": r.wall_time,
    }
    if r.qd_hat is not None:
        w_obs = _window(t, 0.5, stop)
        out["rms_obs_qd_err"] = _rms((r.qd - r.qd_hat)[w_obs]).tolist() if w_obs.any() else [None, None]
    return out


if __name__ == "__main__":  # quick manual check: python tools/cosim.py [controller] [step] [stop]
    import json

    ctl = sys.argv[1] if len(sys.argv) > 1 else "oftc"
    h = float(sys.argv[2]) if len(sys.argv) > 2 else 5e-5
    tf = float(sys.argv[3]) if len(sys.argv) > 3 else 10.0
    print(json.dumps(metrics(run_closed_loop(ctl, step=h, stop=tf, progress=True)), indent=2))
