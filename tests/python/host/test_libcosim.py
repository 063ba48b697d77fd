"""The FMUs in a second, independent FMI 2.0 importer: libcosim (PyPI ``libcosimpy``).

Run from the repo root:  .venv/bin/python -m pytest tests/python/host/test_libcosim.py -q
Needs ``libcosimpy`` in the venv (``.venv/bin/pip install libcosimpy==0.0.6``); without it every
test here fails with that hint (nothing is skipped).

What libcosim does, and how it is mirrored here (libcosim 0.11.2, libcosimpy 0.0.6):

- Time is integer nanoseconds; the FMI calls get ``t_k = (k * 50000) / 1e9`` and
  ``h_k = t_{k+1} - t_k`` (``to_double_time_point`` / ``to_double_duration``), so ``h_k`` is
  5e-5 s give or take a few ulp. (The arm splits a step into ``ceil(h/internal_step)`` RK4
  substeps: with h a few ulp above 5e-5 that is 3 substeps instead of 2, on 14 % of the first
  20,000 steps, 18 % over 10 s.)
- ``CosimExecution.from_step_size`` is libcosim's fixed-step algorithm, which is **Jacobi**:
  at each step every slave gets the inputs transferred at the end of the previous step, all
  slaves step (in a thread pool), then every connection is transferred. No Gauss–Seidel
  ordering exists (the other algorithm, ECCO, is an adaptive-step power-bond scheme). So the
  plant gets the controller output of the previous step: one step of delay (README,
  "Sampling semantics").
- Initialization: parameters' initial values in Instantiated; SetupExperiment (no stop
  time) + EnterInitializationMode; then N = number-of-slaves iterations of (set pending inputs,
  get outputs, transfer connections); then set pending inputs, ExitInitializationMode, get,
  transfer.
- Unconnected inputs (the reference q_ref, qd_ref, qdd_ref) are driven with an *override
  manipulator*: ``slave_real_values`` before each ``execution.step(1)``; libcosim applies it
  when the step starts, so the controller samples q_d(t_k) at t_k. The reference at t_0 (used
  in Initialization Mode, where manipulators do not act) is set as an initial value.
- Outputs are read with a buffered time-series observer (one sample after initialization,
  then one after each step). libcosimpy 0.0.6's ``time_series_real_samples`` drops samples
  (it trims by counting zero step numbers, and step 0 is one), so the samples are fetched
  with libcosimc's ``cosim_observer_slave_get_real_samples`` and its returned count.

The same runs through the project's master (armfmu.master): the loops with
``run_closed_loop(..., scheme="jacobi", times=<libcosim's grid>)``, each FMU alone and the
replay with ``run_alone`` (same initialization, same time grid, same reference values at the
same instants); the libcosim results must be **bitwise** equal to them. Each libcosim run happens in a forked child
process with its stdout/stderr captured: an FMU rejecting a call during libcosim's
initialization makes libcosim call std::terminate (seen with an out-of-range parameter), which
would otherwise kill the whole pytest process; the log (level WARNING) must be empty.
"""

from __future__ import annotations

import ctypes
import importlib.metadata
import importlib.util
import os
import re
import sys
from dataclasses import dataclass, field

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from armfmu import master
from armfmu.child import ChildFailed, in_child
from support.paper import TAU0  # noqa: E402

LIBCOSIMPY_PIN = "0.0.6"
INSTALL_HINT = (
    "libcosimpy is not installed in this Python ({}): run `.venv/bin/pip install "
    f"libcosimpy=={LIBCOSIMPY_PIN}` (tools/requirements.txt should pin libcosimpy=={LIBCOSIMPY_PIN})"
)

STEP_NS = 50_000  # libcosim's base step, integer nanoseconds (= the paper's 50 us)
LOOP_STEPS = 20_000  # 1 s: covers the transient, the observer's convergence and FIDC's burst
ALONE_STEPS = 20_000  # 1 s for each FMU alone
CHILD_TIMEOUT = 120.0  # s, one libcosim run

ARM = "TwoLinkArm"
MODELS = {"oftc": "OftcController", "fidc": "FidcController"}
REF_INPUTS = ["q_ref[1]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]"]
ARM_OUT = ["q[1]", "q[2]", "qd[1]", "qd[2]"]
CTRL_OUT = {
    "oftc": ["tau[1]", "tau[2]", "q_hat[1]", "q_hat[2]", "qd_hat[1]", "qd_hat[2]"],
    "fidc": ["tau[1]", "tau[2]"],
}
LOG_PROBLEM = re.compile(r"\[(warning|error|fatal)\]|status=(warning|error|discard|fatal)", re.I)


# --- the system description shared by both masters -------------------------------------------
@dataclass
class System:
    """A co-simulation setup, run identically by libcosim and by armfmu.master (``fmpy_loop``, ``fmpy_alone``).

    ``slaves``: instance name -> model (FMU file stem). ``initial``: (instance, variable,
    value), parameters and inputs. ``connections``: (source instance, output, target instance,
    input). ``observe``: instance -> variables recorded at t_0 .. t_n. ``drive``: optional
    (instance, inputs, values of shape (steps, len(inputs))): row k is applied at the start of
    step k (t_k).
    """

    slaves: dict
    steps: int
    initial: list = field(default_factory=list)
    connections: list = field(default_factory=list)
    observe: dict = field(default_factory=dict)
    drive: tuple | None = None


def time_grid(steps):
    """libcosim's communication points and steps, as the FMUs receive them."""
    t = (np.arange(steps + 1, dtype=np.int64) * STEP_NS).astype(np.float64) / 1e9
    return t, np.diff(t)


def reference_rows(steps):
    """Rows [q_ref(2), qd_ref(2), qdd_ref(2)] of q_d = sin(2 pi t) at t_0 .. t_steps."""
    t, _ = time_grid(steps)
    q, qd, qdd = master.reference(t)
    return np.concatenate([q, qd, qdd], axis=1)


def with_reference(system: System, instance: str) -> System:
    """Drive ``instance``'s reference inputs with sin(2 pi t): initial value at t_0 + per step."""
    rows = reference_rows(system.steps)
    system.initial += [(instance, name, float(v)) for name, v in zip(REF_INPUTS, rows[0])]
    system.drive = (instance, REF_INPUTS, rows[:-1])
    return system


def loop_system(ctl: str, steps=LOOP_STEPS) -> System:
    """Controller ``ctl`` + arm: q (and qd for FIDC) -> controller, tau -> arm, reference driven."""
    measured = ["q[1]", "q[2]"] + (["qd[1]", "qd[2]"] if ctl == "fidc" else [])
    system = System(
        slaves={"arm": ARM, "ctrl": MODELS[ctl]},
        steps=steps,
        connections=[("arm", v, "ctrl", v) for v in measured]
        + [("ctrl", v, "arm", v) for v in ("tau[1]", "tau[2]")],
        observe={"arm": ARM_OUT, "ctrl": CTRL_OUT[ctl]},
    )
    return with_reference(system, "ctrl")


# --- libcosim, in a forked child --------------------------------------------------------------
def _libcosim_run(fmu_dir: str, system: System) -> dict:
    """Run ``system`` in libcosim (called in the child process). Returns plain data."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimManipulator import CosimManipulator
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy.CosimSlave import CosimLocalSlave
    from libcosimpy._internal import get_last_error_message, libcosimc

    lib = libcosimc()

    class Version(ctypes.Structure):
        _fields_ = [("major", ctypes.c_int), ("minor", ctypes.c_int), ("patch", ctypes.c_int)]

    lib.cosim_libcosim_version.restype = Version
    v = lib.cosim_libcosim_version()
    get_samples = lib.cosim_observer_slave_get_real_samples
    get_samples.restype = ctypes.c_int64
    get_samples.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32, ctypes.c_int64,
                            ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]

    log_output_level(CosimLogLevel.WARNING)
    n = system.steps
    ex = CosimExecution.from_step_size(STEP_NS)
    local_slaves, index, vr = {}, {}, {}
    for name, model in system.slaves.items():
        local_slaves[name] = CosimLocalSlave(fmu_path=os.path.join(fmu_dir, f"{model}.fmu"),
                                             instance_name=name)
        index[name] = ex.add_local_slave(local_slaves[name])
        assert index[name] >= 0, f"add_local_slave({model}): {get_last_error_message()}"
        vr[name] = {d.name.decode(): d.reference for d in ex.slave_variables(index[name])}
    for inst, var, value in system.initial:
        assert ex.real_initial_value(index[inst], vr[inst][var], float(value)), \
            f"real_initial_value({inst}.{var}): {get_last_error_message()}"
    for src, out, dst, inp in system.connections:
        rc = ex.connect_real_variables(index[src], vr[src][out], index[dst], vr[dst][inp])
        assert rc == 0, f"connect {src}.{out} -> {dst}.{inp}: {get_last_error_message()}"
    observer = CosimObserver.create_time_series(buffer_size=n + 1)
    assert ex.add_observer(observer)
    for inst, names in system.observe.items():
        for var in names:
            assert observer.start_time_series(index[inst], vr[inst][var], CosimVariableType.REAL)
    manipulator = None
    if system.drive is not None:
        manipulator = CosimManipulator.create_override()
        assert ex.add_manipulator(manipulator)

    if system.drive is None:
        assert ex.simulate_until(n * STEP_NS), f"simulate_until: {get_last_error_message()}"
    else:
        inst, names, rows = system.drive
        d_idx, d_vrs = index[inst], [vr[inst][x] for x in names]
        for k in range(n):
            assert manipulator.slave_real_values(d_idx, d_vrs, rows[k].tolist()), \
                f"slave_real_values at step {k}: {get_last_error_message()}"
            assert ex.step(1), f"step {k} (t = {k * STEP_NS} ns): {get_last_error_message()}"
    current_time = ex.status().current_time

    out, steps_seen, times_seen = {}, {}, {}
    obs_ptr = ctypes.cast(observer.ptr(), ctypes.c_void_p)
    for inst, names in system.observe.items():
        for var in names:
            values = np.zeros(n + 1)
            step_no = np.zeros(n + 1, dtype=np.int64)
            t_ns = np.zeros(n + 1, dtype=np.int64)
            got = get_samples(obs_ptr, index[inst], vr[inst][var], 0, n + 1,
                              values.ctypes.data, step_no.ctypes.data, t_ns.ctypes.data)
            assert got >= 0, f"samples of {inst}.{var}: {get_last_error_message()}"
            out[f"{inst}.{var}"] = values[:got].copy()
            steps_seen[f"{inst}.{var}"] = step_no[:got].copy()
            times_seen[f"{inst}.{var}"] = t_ns[:got].copy()
    # tear down in a defined order (fmi2Terminate / fmi2FreeInstance happen here; their
    # log lines, if any, land in the captured log)
    del ex
    del manipulator, observer
    local_slaves.clear()
    return dict(values=out, step_numbers=steps_seen, time_points=times_seen,
                current_time=current_time,
                libcosim_version=f"{v.major}.{v.minor}.{v.patch}")


def run_libcosim(fmu_dir, system: System) -> dict:
    """Run ``system`` in libcosim in a forked child; fail with the child's log on any problem."""
    where = f"libcosim run of {system.slaves}"
    try:
        result, text = in_child(_libcosim_run, str(fmu_dir), system, timeout=CHILD_TIMEOUT)
    except ChildFailed as exc:
        pytest.fail(f"{where} failed: {exc}", pytrace=False)
    problems = [line for line in text.splitlines() if LOG_PROBLEM.search(line)]
    assert not problems, "libcosim/FMU logged warnings or errors:\n" + "\n".join(problems)
    result["log"] = text
    n = system.steps
    for key, values in result["values"].items():
        assert values.shape == (n + 1,), f"{key}: {values.shape[0]} samples, expected {n + 1}"
        np.testing.assert_array_equal(result["step_numbers"][key], np.arange(n + 1))
        np.testing.assert_array_equal(result["time_points"][key], np.arange(n + 1) * STEP_NS)
    assert result["current_time"] == n * STEP_NS
    return result


# --- the same runs with the project's master ------------------------------------------------------
def fmpy_loop(fmu_dir, ctl: str, steps=LOOP_STEPS) -> dict:
    """The loop of ``loop_system(ctl)`` run by armfmu.master: Jacobi, on libcosim's time grid.

    libcosim's fixed-step algorithm is the master's ``scheme="jacobi"`` (the controller gets
    q(t_k) [and qd(t_k)], the arm the controller output of the previous step, tau(t0) from
    Initialization Mode at t_0); ``times=`` passes libcosim's t_k and h_k; the observed samples
    are the outputs after initialization and after each step (``Result.tau_out`` for tau).
    The preset ("oftc"/"fidc") sets the paper's parameters, which are the FMUs' start values
    that libcosim keeps.
    """
    t, _ = time_grid(steps)
    r = master.run_closed_loop(ctl, fmu_dir=fmu_dir, scheme="jacobi", times=t)
    cols = {"q": r.q, "qd": r.qd, "tau": r.tau_out, "q_hat": r.q_hat, "qd_hat": r.qd_hat}
    out = {}
    for inst, names in loop_system(ctl, steps).observe.items():
        for name in names:
            base, j = name[:-3], int(name[-2]) - 1
            out[f"{inst}.{name}"] = cols[base][:, j]
    return out


def fmpy_alone(fmu_dir, system: System) -> dict:
    """A one-FMU ``system`` (no connections) run by armfmu.master.run_alone: parameters in
    Instantiated, inputs in Initialization Mode, the drive before each step, libcosim's grid."""
    from fmpy import read_model_description

    (inst, model), = system.slaves.items()
    assert not system.connections
    causality = {v.name: v.causality for v in read_model_description(str(fmu_dir / f"{model}.fmu")).modelVariables}
    params = {var: v for i, var, v in system.initial if causality[var] != "input"}
    inputs = {var: v for i, var, v in system.initial if causality[var] == "input"}
    drive = (system.drive[1], system.drive[2]) if system.drive is not None else None
    t, _ = time_grid(system.steps)
    rec = master.run_alone(model, t, fmu_dir=fmu_dir, params=params, inputs=inputs, drive=drive,
                           observe=system.observe[inst])
    return {f"{inst}.{name}": values for name, values in rec.items()}


def assert_bitwise(lc: dict, fm: dict):
    """Every observed variable equal to the last bit; the message gives max |difference|."""
    assert set(lc) == set(fm)
    diffs = {k: float(np.max(np.abs(lc[k] - fm[k]))) for k in lc}
    bad = {k: d for k, d in diffs.items() if not np.array_equal(lc[k], fm[k])}
    assert not bad, f"libcosim and armfmu.master (Jacobi) differ: max |diff| per variable {bad}"


def stack(values: dict, inst, names):
    return np.stack([values[f"{inst}.{n}"] for n in names], axis=1)


# --- fixtures ---------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def libcosim_available():
    if importlib.util.find_spec("libcosimpy") is None:
        pytest.fail(INSTALL_HINT.format(sys.executable), pytrace=False)
    return importlib.metadata.version("libcosimpy")


@pytest.fixture(scope="module")
def loops(fmu_dir, libcosim_available):
    """The two closed loops, 1 s at 50 us, in libcosim and in armfmu.master's Jacobi scheme."""
    out = {}
    for ctl in MODELS:
        system = loop_system(ctl)
        lc = run_libcosim(fmu_dir, system)
        out[ctl] = dict(system=system, lc=lc, fmpy=fmpy_loop(fmu_dir, ctl))
    return out


# --- each FMU alone ---------------------------------------------------------------------------
def test_libcosim_version(fmu_dir, libcosim_available):
    # The pin the numbers in this file were measured with; a different version may still
    # work, but then the docstring's description of libcosim should be re-checked.
    assert libcosim_available == LIBCOSIMPY_PIN
    r = run_libcosim(fmu_dir, System(slaves={"arm": ARM}, steps=1, observe={"arm": ["q[1]"]}))
    assert r["libcosim_version"] == "0.11.2"


def test_arm_alone_at_rest_stays_at_q0(fmu_dir, libcosim_available):
    system = System(slaves={"arm": ARM}, steps=ALONE_STEPS,
                    initial=[("arm", "dist_amp[1]", 0.0), ("arm", "dist_amp[2]", 0.0)],
                    observe={"arm": ARM_OUT})
    r = run_libcosim(fmu_dir, system)
    v = r["values"]
    # tau = 0 (unconnected input at its start value), no disturbance: exactly at rest
    np.testing.assert_array_equal(stack(v, "arm", ["q[1]", "q[2]"]), 0.2)
    np.testing.assert_array_equal(stack(v, "arm", ["qd[1]", "qd[2]"]), 0.0)


def test_arm_alone_with_default_disturbance(fmu_dir, libcosim_available):
    system = System(slaves={"arm": ARM}, steps=ALONE_STEPS, observe={"arm": ARM_OUT})
    r = run_libcosim(fmu_dir, system)
    v = r["values"]
    q = stack(v, "arm", ["q[1]", "q[2]"])
    assert all(np.all(np.isfinite(x)) for x in v.values())
    np.testing.assert_array_equal(q[0], [0.2, 0.2])
    # joint 2 (Coulomb friction 0.002 N.m < disturbance amplitude 0.1 N.m) moves
    assert np.max(np.abs(q[:, 1] - 0.2)) > 1e-3
    assert_bitwise(v, fmpy_alone(fmu_dir, system))


@pytest.mark.parametrize("ctl", ["oftc", "fidc"])
def test_controller_alone(fmu_dir, libcosim_available, ctl):
    # measured state held at the arm's initial state (q = 0.2, qd = 0), reference sin(2 pi t)
    inputs = ["q[1]", "q[2]"] + (["qd[1]", "qd[2]"] if ctl == "fidc" else [])
    values = {"q[1]": 0.2, "q[2]": 0.2, "qd[1]": 0.0, "qd[2]": 0.0}
    system = with_reference(
        System(slaves={"ctrl": MODELS[ctl]}, steps=ALONE_STEPS,
               initial=[("ctrl", x, values[x]) for x in inputs],
               observe={"ctrl": CTRL_OUT[ctl]}),
        "ctrl")
    r = run_libcosim(fmu_dir, system)
    v = r["values"]
    assert all(np.all(np.isfinite(x)) for x in v.values())
    tau = stack(v, "ctrl", ["tau[1]", "tau[2]"])
    # tau(t0) from Initialization Mode, and the same tau held over the first step
    np.testing.assert_allclose(tau[0], TAU0[ctl], rtol=1e-7)
    np.testing.assert_array_equal(tau[1], tau[0])
    # the reference moves, so the torque does
    assert np.max(np.abs(np.diff(tau, axis=0))) > 0
    assert_bitwise(v, fmpy_alone(fmu_dir, system))


# --- the closed loop --------------------------------------------------------------------------
@pytest.mark.parametrize("ctl", ["oftc", "fidc"])
def test_loop_equals_fmpy_jacobi_master_bitwise(loops, ctl):
    run = loops[ctl]
    v = run["lc"]["values"]
    assert all(np.all(np.isfinite(x)) for x in v.values())
    np.testing.assert_array_equal(stack(v, "arm", ["q[1]", "q[2]"])[0], [0.2, 0.2])
    tau = stack(v, "ctrl", ["tau[1]", "tau[2]"])
    # Initialization propagated the arm's state to the controller: tau(t0) = hand values
    np.testing.assert_allclose(tau[0], TAU0[ctl], rtol=1e-7)
    assert_bitwise(v, run["fmpy"])


@pytest.mark.parametrize("ctl", ["oftc", "fidc"])
def test_loop_is_near_the_gauss_seidel_loop(loops, fmu_dir, ctl):
    # The same loop with armfmu.master's default Gauss-Seidel scheme (exact sampled-data
    # loop, no delay). The Jacobi step of delay (50 us) changes the trajectory a little but
    # measurably: max |dq| over 1 s was 0.022 rad (OFTC) / 0.013 rad (FIDC). For scale, the
    # tracking error starts at 0.2 rad. So libcosim's loop is sane, and it is not Gauss-Seidel.
    v = loops[ctl]["lc"]["values"]
    q = stack(v, "arm", ["q[1]", "q[2]"])
    gs = master.run_closed_loop(ctl, step=5e-5, stop=LOOP_STEPS * 5e-5, fmu_dir=fmu_dir)
    dq = np.max(np.abs(gs.q - q))
    assert 1e-3 < dq < 0.05, dq


@pytest.mark.parametrize("ctl", ["oftc", "fidc"])
def test_loop_is_jacobi_one_step_delay(loops, fmu_dir, ctl):
    # Jacobi: over [t_k, t_k+1] the arm holds the controller output transferred at t_k, i.e.
    # the torque the controller computed at t_k-1 (at t_0: the Initialization Mode one), which
    # is the recorded sample k. Replaying the recorded torques into the arm alone (fmpy,
    # same grid) must give libcosim's arm trajectory bit for bit; Gauss-Seidel would need
    # sample k+1 instead.
    v = loops[ctl]["lc"]["values"]
    tau = stack(v, "ctrl", ["tau[1]", "tau[2]"])
    np.testing.assert_array_equal(tau[1], tau[0])  # output after step 0 = tau(t_0), held
    replay = System(slaves={"arm": ARM}, steps=LOOP_STEPS, observe={"arm": ARM_OUT},
                    initial=[("arm", "tau[1]", tau[0, 0]), ("arm", "tau[2]", tau[0, 1])],
                    drive=("arm", ["tau[1]", "tau[2]"], tau[:-1]))
    arm = fmpy_alone(fmu_dir, replay)
    for name in ARM_OUT:
        np.testing.assert_array_equal(arm[f"arm.{name}"], v[f"arm.{name}"], err_msg=name)


def test_oftc_loop_agrees_with_project_master(loops, fmu_dir):
    """libcosim vs armfmu.master on its own grid, both Jacobi, 1 s at 50 us (OFTC + arm).

    Not bitwise: the master's default grid passes t_k = k*5e-5 and h = 5e-5 exactly, libcosim the
    nanosecond-derived values (see the module docstring), so the arm takes 3 instead of 2 RK4
    substeps on some steps and the disturbance/reference see last-bit different times.
    Measured (FMUs of 2026-12-12): max |dq| 1.2e-11 rad, max |dqd| 3.8e-9 rad/s, max |dtau|
    3.5e-9 N.m; with internal_step = 2.6e-5, where the substep count never changes,
    4e-15 rad / 1.1e-12 rad/s / 1.8e-12 N.m, so the substep count is the main cause.
    Tolerances: 1e-9 rad, 1e-6 rad/s, 1e-6 N.m (a real scheme difference, e.g. Gauss-Seidel,
    gives 0.02 rad and 4 N.m).

    FIDC is not compared this way: its Jacobi loop goes through a burst of torque chattering
    around t = 0.2-0.35 s (|dtau| per step up to ~40 N.m; not in Gauss–Seidel), where
    last-bit differences grow ~1e8-fold, so the two time grids end up 1e-4..1e-3 rad apart
    (the burst is where the reference velocity crosses zero at t = 0.25 s). On the
    same time grid it is bitwise equal (test above).
    """
    v = loops["oftc"]["lc"]["values"]
    q = stack(v, "arm", ["q[1]", "q[2]"])
    qd = stack(v, "arm", ["qd[1]", "qd[2]"])
    tau = stack(v, "ctrl", ["tau[1]", "tau[2]"])
    stop = LOOP_STEPS * 5e-5
    jac = master.run_closed_loop("oftc", step=5e-5, stop=stop, fmu_dir=fmu_dir, scheme="jacobi")
    # the master's Jacobi Result.tau is the torque applied over [t_k, t_k+1]: here tau[k]
    assert np.max(np.abs(jac.q - q)) < 1e-9
    assert np.max(np.abs(jac.qd - qd)) < 1e-6
    assert np.max(np.abs(jac.tau - tau[:-1])) < 1e-6
