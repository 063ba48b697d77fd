"""Co-simulation master for the robot-arm FMUs (FMI 2.0 Co-Simulation, driven through ``armfmu.fmi``).

Couples one controller FMU (OftcController or FidcController, configured by a preset of
``armfmu.scenarios``) with the plant FMU (TwoLinkArm) in a fixed-step loop. Gauss–Seidel
(default), controller first, then plant:

    at t_k = t0 + k*h:
        controller inputs  <- plant outputs q(t_k) [, qd(t_k)] and the reference at t_k
        controller.doStep(t_k, h)          # samples the inputs, holds tau(t_k) over the step
        plant.tau          <- controller.tau
        plant.doStep(t_k, h)               # integrates [t_k, t_k+h] with tau held
        q(t_k+1), qd(t_k+1) <- plant outputs

which is the exact sampled-data loop (zero-order hold, no extra delay). ``scheme="jacobi"``
instead feeds the plant the controller output of the previous step (one step of delay), which
is what libcosim's fixed-step algorithm does (tests/python/test_libcosim.py). ``times=`` runs
on a given grid of communication points (e.g. libcosim's nanosecond-derived one).

Value references are resolved by name from each FMU's modelDescription.xml. The inner loop
calls the FMUs' raw ``fmi2SetReal``/``fmi2GetReal``/``fmi2DoStep`` function pointers with
addresses into preallocated numpy arrays, so that a 200,000-step run takes a few seconds.

Usage::

    from armfmu.master import run_closed_loop
    from armfmu.metrics import metrics
    r = run_closed_loop("oftc")                # 10 s at 50 us, paper's scenario
    print(metrics(r))
"""

from __future__ import annotations

import ctypes
import math
import sys
import time
from dataclasses import dataclass, field

import numpy as np
from fmpy.fmi1 import FMICallException

from . import libm, scenarios
from .fmi import WARNING, CosimError, Slave, merged_messages
from .paths import DEFAULT_FMU_DIR, PLANT, REPO_ROOT, fmu_path  # noqa: F401  (re-exported)

TWO_PI = 2.0 * math.pi
SCHEMES = ("gauss-seidel", "jacobi")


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


def reference(t):
    """Reference of the paper: q_d = sin(2 pi t) for both joints, and its derivatives, with the
    bits of the TrajectoryGenerator FMU (sin and cos of the FMUs' libm, armfmu.libm)."""
    t = np.asarray(t, dtype=float)
    s, c = libm.sin_cos(TWO_PI * t)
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
    times=None,
    reference=None,
    measured: bool = False,
) -> Result:
    """Co-simulate the controller preset ``controller`` (``scenarios.controller_names()``:
    "oftc", "oftc_friction", "fidc", ...) with TwoLinkArm.

    ``step``: communication step h (s); ``stop``: stop time (s). The preset's parameters
    (fmu/*/presets/<...>.ssv, Real, Integer and Boolean, in file order) are set first, then
    ``controller_params``; ``plant_params`` (e.g. ``scenarios.plant_scenario("friction x2")``)
    are set on the plant. Both by name (``{"Kp": [10, 10]}`` expands to Kp[1], Kp[2]).
    ``scheme``: "gauss-seidel" (default, exact sampled-data loop) or "jacobi" (the plant
    gets the controller output of the previous step). ``times``: optional array of the
    communication points t_0 < ... < t_n to use instead of ``start + k*step`` (``start`` and
    ``stop`` are then its ends, h_k = t_k+1 - t_k; e.g. libcosim's integer-nanosecond grid).
    ``progress``: True prints progress to stderr; a callable is called as
    ``progress(steps_done, n)`` about 100 times per run.
    ``reference``: optional callable ``reference(t) -> (q, qd, qdd)`` (arrays of shape
    (len(t), 2)) instead of the paper's sine (the default, bit for bit).
    ``measured``: True feeds the controller TwoLinkArm's ``q_meas`` (encoder and noise)
    instead of ``q``; the recorded ``q`` stays the true angle.
    Raises ``CosimError`` (with the FMUs' log and the time reached) if an FMI call fails.
    """
    preset = scenarios.preset(controller)
    if scheme not in SCHEMES:
        raise ValueError("scheme must be 'gauss-seidel' or 'jacobi'")
    if times is not None:
        t = np.array(times, dtype=np.float64)
        if t.ndim != 1 or len(t) < 2 or not np.all(np.diff(t) > 0):
            raise ValueError("times must be an increasing 1-d array of at least 2 points")
        start, stop = float(t[0]), float(t[-1])
        n = len(t) - 1
    else:
        if not step > 0 or not stop > start:
            raise ValueError("need step > 0 and stop > start")
        n = int(round((stop - start) / step))
        if n < 1 or abs(start + n * step - stop) > 1e-9 * max(1.0, abs(stop)):
            raise ValueError(f"stop - start = {stop - start} is not a multiple of step = {step}")
        # time grid, computed up front (t_k = start + k*h; exact stop at the end)
        t = start + step * np.arange(n + 1)
        t[-1] = stop
    model = preset.model
    label = preset.label

    wall0 = time.perf_counter()
    plant = ctrl = None
    now = start
    k = -1
    q_ref, qd_ref, qdd_ref = (globals()["reference"] if reference is None else reference)(t)
    is_oftc = model == "OftcController"
    # [qd1, qd2, q1, q2, q_ref(2), qd_ref(2), qdd_ref(2)]; measured: [qd1, qd2, q1, q2, q_meas1,
    # q_meas2, q_ref(2), ...] and OFTC reads its 8 inputs from column 4 on
    if measured and not is_oftc:
        raise ValueError("measured=True needs the angles-only controller (OftcController)")
    rc = 6 if measured else 4
    rec = np.zeros((n + 1, rc + 6))
    rec[:, rc:rc + 2], rec[:, rc + 2:rc + 4], rec[:, rc + 4:rc + 6] = q_ref, qd_ref, qdd_ref
    c_out_names = _OFTC_OUT if is_oftc else _FIDC_OUT
    n_cout = len(c_out_names)
    # crec[0] = controller outputs after initialization [tau(t0), hat(t0)];
    # crec[k+1] = outputs after doStep(t_k): [tau(t_k) (held over the step), hat(t_k+1)]
    crec = np.zeros((n + 1, n_cout))

    def partial_result(upto):
        """Result with the samples up to communication point index ``upto``."""
        m = max(upto, 0)
        return _make_result(controller, scheme, step, stop, t[: m + 1], rec[: m + 1],
                            crec[: m + 1], is_oftc, time.perf_counter() - wall0, 0.0, [], rc)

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
        params = dict(preset.parameters)
        params.update(ctrl.expand(controller_params or {}))
        guarded(ctrl, ctrl.set, params)
        for s in (plant, ctrl):
            guarded(s, s.fmu.enterInitializationMode)

        # initial plant outputs -> controller inputs (+ reference at t0); tau(t0) -> plant
        rec_base = rec.ctypes.data
        crec_base = crec.ctypes.data
        row_bytes, crow_bytes = rec.strides[0], crec.strides[0]
        p_out_vr = plant.vr_array(_PLANT_OUT + (["q_meas[1]", "q_meas[2]"] if measured else []))
        n_pout = len(p_out_vr)
        p_tau_vr = plant.vr_array(_TAU)
        c_in_names = _OFTC_IN if is_oftc else _FIDC_IN
        c_in_vr = ctrl.vr_array(c_in_names)

        c_out_vr = ctrl.vr_array(c_out_names)
        n_cin = len(c_in_names)
        in_off = (4 if measured else 2 if is_oftc else 0) * rec.strides[1]

        def check(slave, fname, status, t_now):
            if status > WARNING:
                slave.status = status
                raise CosimError(slave.model, fname, status, t_now, messages(), None)

        check(plant, "fmi2GetReal", plant.get_real_raw(plant.component, ctypes.addressof(p_out_vr), n_pout, rec_base), start)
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
            st = p_get(p_comp, p_out_p, n_pout, oa)
            if st > 1:
                check(plant, "fmi2GetReal", st, now)
            if k % report_every == report_every - 1:
                if progress_cb is not None:
                    progress_cb(k + 1, n)
                    continue
                print(f"  {label}: t = {now + h:6.3f} s ({100 * (k + 1) / n:3.0f} %)",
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
                       time.perf_counter() - wall0, loop_time, msgs, rc)
    if scheme == "jacobi":
        # the torque applied over [t_k, t_k+1] was the controller's previous output
        res.tau = crec[:n, 0:2].copy()
    return res


def _make_result(controller, scheme, step, stop, t, rec, crec, is_oftc, wall, loop, msgs, rc=4):
    m = len(t) - 1
    return Result(
        controller=controller,
        label=scenarios.label(controller),
        scheme=scheme,
        step=step,
        stop=stop,
        t=t.copy(),
        q=rec[:, 2:4].copy(),
        qd=rec[:, 0:2].copy(),
        q_ref=rec[:, rc:rc + 2].copy(),
        qd_ref=rec[:, rc + 2:rc + 4].copy(),
        qdd_ref=rec[:, rc + 4:rc + 6].copy(),
        tau=crec[1 : m + 1, 0:2].copy(),
        q_hat=crec[:, 2:4].copy() if is_oftc else None,
        qd_hat=crec[:, 4:6].copy() if is_oftc else None,
        wall_time=wall,
        loop_time=loop,
        messages=list(msgs),
        tau_out=crec[:, 0:2].copy(),
    )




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
