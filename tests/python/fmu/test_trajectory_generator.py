"""TrajectoryGenerator's behaviour, through fmpy (its FMU2Slave, simulate_fmu, validate_fmu).

- shape 0 (the default) is the paper's reference ``armfmu.master.reference(t)`` bit for bit (both
  take sin and cos from libm: the FMU from the Rust crate, the host from ``armfmu.libm``): at
  t0 in Initialization Mode and, after each fmi2DoStep(t_k, h_k), at t_k + h_k, on the master's
  1 s grid of 50 us (``t_k = k h`` as ``master.run_closed_loop`` computes it);
- the quintic preset (fmu/trajectory_generator/presets/point_to_point.ssv, applied through
  ``armfmu.scenarios``) starts at q_start with zero velocity and acceleration, ends exactly at
  q_goal with zero velocity and acceleration, and holds there;
- ``fmpy.simulate_fmu`` runs it (defaults and the preset), ``fmpy.validation.validate_fmu`` finds
  nothing to report;
- an FMU state taken in the quintic mode (Integer ``shape`` = 1, fixed parameters set) continues
  bitwise after fmi2SetFMUstate and after serialize/deserialize into a fresh instance (the
  generic round trips of test_fmu_state.py run the default sine only).
"""

from __future__ import annotations

import numpy as np
import pytest
from fmpy import extract, read_model_description, simulate_fmu
from fmpy.fmi2 import FMU2Slave
from fmpy.validation import validate_fmu

from armfmu import libm, master, scenarios

MODEL = "TrajectoryGenerator"
OUTPUTS = ["q_ref[1]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]"]
H = 5e-5
PRESET = "point-to-point with hold"


@pytest.fixture(scope="module")
def tg(fmu_dir):
    path = fmu_dir / f"{MODEL}.fmu"
    md = read_model_description(str(path))
    unzipdir = extract(str(path))
    vrs = {v.name: v.valueReference for v in md.modelVariables}
    types = {v.name: v.type for v in md.modelVariables}
    return path, md, unzipdir, vrs, types


class Generator:
    """One fmpy FMU2Slave of the TrajectoryGenerator."""

    def __init__(self, tg, name="tg"):
        self.path, self.md, unzipdir, self.vrs, self.types = tg
        self.fmu = FMU2Slave(guid=self.md.guid, unzipDirectory=unzipdir,
                             modelIdentifier=self.md.coSimulation.modelIdentifier, instanceName=name)
        self.fmu.instantiate()
        self.out_vrs = [self.vrs[n] for n in OUTPUTS]

    def set(self, params: dict):
        for name, value in params.items():
            if self.types[name] == "Integer":
                self.fmu.setInteger([self.vrs[name]], [int(value)])
            else:
                self.fmu.setReal([self.vrs[name]], [float(value)])

    def start(self, params=None, t0=0.0, stop=None):
        """Parameters set in Instantiated; returns the outputs read in Initialization Mode."""
        self.fmu.setupExperiment(startTime=t0, stopTime=stop)
        self.set(params or {})
        self.fmu.enterInitializationMode()
        y0 = self.outputs()
        self.fmu.exitInitializationMode()
        return y0

    def outputs(self) -> np.ndarray:
        return np.array(self.fmu.getReal(self.out_vrs), dtype=np.float64)

    def run(self, t: np.ndarray) -> np.ndarray:
        """doStep(t_k, t_{k+1} - t_k) for the grid t; rows: the outputs after each step."""
        rows = np.empty((len(t) - 1, len(OUTPUTS)))
        for k in range(len(t) - 1):
            self.fmu.doStep(currentCommunicationPoint=float(t[k]), communicationStepSize=float(t[k + 1] - t[k]))
            rows[k] = self.fmu.getReal(self.out_vrs)
        return rows

    def close(self):
        self.fmu.terminate()
        self.fmu.freeInstance()


def as_rows(q, qd, qdd):
    """master.reference's (q, qd, qdd), each (n, 2), as rows in OUTPUTS order."""
    return np.hstack([q, qd, qdd])


def first_difference(a, b):
    a, b = np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64)
    assert a.shape == b.shape, (a.shape, b.shape)
    diff = np.argwhere(a.view(np.uint64) != b.view(np.uint64))
    if diff.size == 0:
        return None
    i = tuple(diff[0])
    return f"first of {len(diff)} differences at {i}: {a[i]!r} vs {b[i]!r}"


def grid(stop, h=H, start=0.0):
    """The master's grid (master.run_closed_loop): t_k = start + k h, exact stop at the end."""
    n = int(round((stop - start) / h))
    t = start + h * np.arange(n + 1)
    t[-1] = stop
    return t


# --- (1) the default sine is the paper's reference, bitwise -----------------------------------
@pytest.mark.parametrize("t0", [0.0, 0.3])
def test_default_sine_is_the_papers_reference_bitwise(tg, t0):
    g = Generator(tg)
    try:
        t = grid(t0 + 1.0, start=t0)
        assert len(t) == 20001
        y0 = g.start(t0=t0)
        ref = as_rows(*master.reference(t))
        assert first_difference(y0, ref[0]) is None, f"t0 = {t0} (Initialization Mode): {first_difference(y0, ref[0])}"
        # the scalar evaluation of the reference agrees with the vectorized one the master uses
        assert first_difference(as_rows(*(np.atleast_2d(x) for x in master.reference(t[0]))), ref[:1]) is None
        rows = g.run(t)
        assert first_difference(rows, ref[1:]) is None, f"after doStep: {first_difference(rows, ref[1:])}"
    finally:
        g.close()


@pytest.mark.parametrize("frequency", [1.0, 37.3, 1000.0])
def test_armfmu_libm_is_the_fmus_sine_bitwise(tg, frequency):
    """armfmu.libm (the hosts' reference) against the FMU's own sin/cos (the libm crate), where the
    arguments 2 pi f t reach ~6e3 rad: every branch of the argument reduction, 20,000 points."""
    g = Generator(tg)
    try:
        t = grid(1.0)
        g.start({"frequency[1]": frequency, "frequency[2]": frequency, "phase[2]": 0.25})
        rows = g.run(t)
    finally:
        g.close()
    w = 2.0 * np.pi * frequency
    for j, phase in ((0, 0.0), (1, 0.25)):
        s, c = libm.sin_cos(w * t[1:] + phase)
        assert first_difference(rows[:, j], s) is None, f"sin, joint {j + 1}"
        assert first_difference(rows[:, 2 + j], w * c) is None, f"cos, joint {j + 1}"
    # and numpy's (the C library's) would not have done: the check can fail
    assert first_difference(rows[:, 0], np.sin(w * t[1:])) is not None


def test_the_sine_preset_is_the_default(tg):
    """paper.ssv ("sine") sets the start values: the same outputs as no preset at all."""
    sine = scenarios.reference("sine")
    assert sine["shape"] == 0
    t = grid(0.05)
    runs = []
    for params in ({}, sine):
        g = Generator(tg)
        try:
            runs.append(np.vstack([g.start(params), g.run(t)]))
        finally:
            g.close()
    assert first_difference(*runs) is None


# --- (2) the quintic preset: from q_start at rest to q_goal at rest, then held -----------------
@pytest.fixture(scope="module")
def quintic_run(tg):
    params = scenarios.reference(PRESET)
    md = tg[1]
    stop = md.defaultExperiment.stopTime
    t = grid(float(stop), h=1e-3)
    g = Generator(tg)
    try:
        y0 = g.start(params, stop=float(stop))
        rows = np.vstack([y0, g.run(t)])
    finally:
        g.close()
    return params, t, rows


def test_quintic_preset_starts_at_rest_at_q_start(quintic_run):
    p, t, rows = quintic_run
    assert p["shape"] == 1
    q_start = np.array([p["q_start[1]"], p["q_start[2]"]])
    before = t <= p["t_start"]
    assert before.sum() > 1, "the preset's move starts at the start time: nothing to check before it"
    np.testing.assert_array_equal(rows[before][:, 0:2], np.broadcast_to(q_start, (before.sum(), 2)))
    np.testing.assert_array_equal(rows[before][:, 2:6], 0.0)
    # and it leaves q_start smoothly: |qd| <= 30 |delta| s^2 / D, |qdd| <= 60 |delta| s / D^2
    # (s = (t - t_start)/D) -- velocity and acceleration start from zero
    just_after = (t > p["t_start"]) & (t <= p["t_start"] + 0.01)
    s = ((t[just_after] - p["t_start"]) / p["duration"])[:, None]
    delta = np.abs([p["q_goal[1]"] - p["q_start[1]"], p["q_goal[2]"] - p["q_start[2]"]])
    assert np.all(np.abs(rows[just_after][:, 2:4]) <= 30 * delta * s**2 / p["duration"] * (1 + 1e-9))
    assert np.all(np.abs(rows[just_after][:, 4:6]) <= 60 * delta * s / p["duration"] ** 2 * (1 + 1e-9))


def test_quintic_preset_ends_at_rest_at_q_goal_and_holds(quintic_run):
    p, t, rows = quintic_run
    q_goal = np.array([p["q_goal[1]"], p["q_goal[2]"]])
    end = p["t_start"] + p["duration"]
    after = t >= end
    assert t[-1] - end >= 1.0 and after.sum() > 1000, "the preset holds for less than 1 s"
    np.testing.assert_array_equal(rows[after][:, 0:2], np.broadcast_to(q_goal, (after.sum(), 2)))
    np.testing.assert_array_equal(rows[after][:, 2:6], 0.0)
    # in between: monotone from q_start to q_goal, never past it, peak velocity 15/8 delta/D
    moving = (t > p["t_start"]) & (t < end)
    q_start = np.array([p["q_start[1]"], p["q_start[2]"]])
    for i in range(2):
        q = rows[moving][:, i]
        sign = np.sign(q_goal[i] - q_start[i])
        assert np.all(sign * np.diff(q) >= 0), f"q_ref[{i + 1}] is not monotone"
        assert np.all(sign * (q_goal[i] - q) >= 0) and np.all(sign * (q - q_start[i]) >= 0)
        peak = 1.875 * (q_goal[i] - q_start[i]) / p["duration"]
        assert np.max(np.abs(rows[moving][:, 2 + i])) == pytest.approx(abs(peak), rel=1e-6)
    # velocity = d q/dt and acceleration = d qd/dt (central differences on the 1 ms grid)
    dt = np.diff(t)
    fd_qd = (rows[2:, 0:2] - rows[:-2, 0:2]) / (dt[1:] + dt[:-1])[:, None]
    fd_qdd = (rows[2:, 2:4] - rows[:-2, 2:4]) / (dt[1:] + dt[:-1])[:, None]
    inner = moving[1:-1]
    np.testing.assert_allclose(fd_qd[inner], rows[1:-1][inner][:, 2:4], atol=1e-5)
    np.testing.assert_allclose(fd_qdd[inner], rows[1:-1][inner][:, 4:6], atol=1e-4)


# --- (3) fmpy's own driver and validator ----------------------------------------------------
def test_simulate_fmu_runs_the_preset(tg):
    path = tg[0]
    p = scenarios.reference(PRESET)
    res = simulate_fmu(str(path), output_interval=1e-2, start_values=p, output=OUTPUTS)
    assert res["time"][-1] == pytest.approx(10.0, abs=1e-9)
    for name in OUTPUTS:
        assert np.all(np.isfinite(res[name])), name
    last = res[-1]
    assert (last["q_ref[1]"], last["q_ref[2]"]) == (p["q_goal[1]"], p["q_goal[2]"])
    assert all(last[n] == 0.0 for n in OUTPUTS[2:])
    first = res[0]
    assert (first["q_ref[1]"], first["q_ref[2]"]) == (p["q_start[1]"], p["q_start[2]"])


def test_simulate_fmu_default_is_the_sine(tg):
    res = simulate_fmu(str(tg[0]), stop_time=1.0, output_interval=1e-3, output=OUTPUTS)
    q, qd, qdd = master.reference(res["time"])
    np.testing.assert_allclose(res["q_ref[1]"], q[:, 0], rtol=0, atol=1e-12)
    np.testing.assert_allclose(res["qd_ref[2]"], qd[:, 1], rtol=0, atol=1e-10)
    np.testing.assert_allclose(res["qdd_ref[1]"], qdd[:, 0], rtol=0, atol=1e-9)


def test_validate_fmu_finds_nothing(tg):
    assert validate_fmu(str(tg[0])) == []


# --- (4) FMU state in the quintic mode ------------------------------------------------------
def test_fmu_state_round_trip_in_quintic_mode_continues_bitwise(tg):
    p = scenarios.reference(PRESET)
    t = grid(10.0, h=1e-2)
    k = 300  # the snapshot, in the middle of the move (t = 3 s)
    ref = Generator(tg, "reference")
    try:
        ref.start(p, stop=10.0)
        rows = ref.run(t)
    finally:
        ref.close()
    g = Generator(tg, "state")
    try:
        g.start(p, stop=10.0)
        assert first_difference(g.run(t[:k + 1]), rows[:k]) is None
        state = g.fmu.getFMUstate()
        data = g.fmu.serializeFMUstate(state)
        for attempt in range(2):  # the state stays valid after being set
            assert first_difference(g.run(t[k:]), rows[k:]) is None, f"attempt {attempt}"
            g.fmu.setFMUstate(state)
        g.fmu.freeFMUstate(state)
    finally:
        g.close()
    fresh = Generator(tg, "fresh")  # just instantiated: shape, parameters and time from the bytes
    try:
        state = fresh.fmu.deSerializeFMUstate(data)
        fresh.fmu.setFMUstate(state)
        fresh.fmu.freeFMUstate(state)
        assert fresh.fmu.getInteger([fresh.vrs["shape"]]) == [1]
        assert first_difference(fresh.run(t[k:]), rows[k:]) is None
    finally:
        fresh.close()
