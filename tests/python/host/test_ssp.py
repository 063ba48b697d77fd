"""The SSP packages target/ssp/{OftcArm,FidcArm}.ssp (tools/package) in three importers.

Run from the repo root:  .venv/bin/python -m pytest tests/python/host/test_ssp.py -q

- Layout and schema: SystemStructure.ssd and every .ssv validate against the SSP 1.0 XSDs
  that fmpy ships (lxml); fixed zip timestamps.
- libcosim (libcosimpy, its own SSP parser, fixed-step Jacobi) equals our Jacobi loop
  (``run_closed_loop(scheme="jacobi", times=<libcosim's grid>)``) bit for bit. Which samples
  each master feeds: libcosim transfers every connection after all slaves stepped, so at
  step k the controller gets q(t_k) from the arm and the TrajectoryGenerator's output after
  its step k-1, which is the reference at t_k (at t_0: the value of Initialization Mode); the
  arm gets the controller's output of step k-1 (tau(t_k-1); tau(t_0) at k = 0). Our Jacobi
  loop feeds the controller q(t_k) and the reference at t_k computed in Python (the same sine
  to the bit), and the arm the previous output: the same numbers.
- fmpy's ``simulate_ssp`` (Jacobi too, but every connector starts at 0.0 and nothing is
  propagated in Initialization Mode, and time is accumulated with ``time += step``) agrees
  with our Jacobi loop to a stated tolerance: its first step sees q = 0, q_ref = 0 and
  tau = 0, so the observer starts from 0 instead of q0 and the loop is perturbed; the
  difference decays (``FMPY_TOL``: OFTC < 0.1 rad after 0.3 s, < 0.03 rad after 0.9 s;
  FIDC < 5e-4 / 5e-5 rad), it is not round-off.
- The native runner (``cosim FILE.ssp``, Gauss–Seidel, order controller, arm, trajectory)
  equals ``run_closed_loop`` (Gauss–Seidel) bit for bit, and with ``--scheme jacobi`` the
  Jacobi loop.
- Each controller parameter set shipped in the SSP, applied with ``--parameter-set``, gives
  the bits of ``cosim --controller <that preset>`` and of the fmpy master; the plant and
  trajectory presets shipped beside them apply with ``--plant``/``--trajectory``.
- Hostile packages (missing FMU, unknown connector, type mismatch, zip slip, truncated zip)
  give a clear error and exit status 1, never a crash.
"""

from __future__ import annotations

import ctypes
import io
import json
import os
import subprocess
import tempfile
import zipfile

import numpy as np
import pytest
from lxml import etree

from armfmu import master, results, scenarios
from armfmu.child import in_child
from conftest import REPO_ROOT

SSP_DIR = REPO_ROOT / "target" / "ssp"
SYSTEMS = {"oftc": "OftcArm", "fidc": "FidcArm"}
CONTROLLER = {"oftc": "OftcController", "fidc": "FidcController"}
STEP_NS = 50_000
STEPS = 20_000  # 1 s at 50 us
SCHEMA = os.path.join(os.path.dirname(__import__("fmpy").__file__), "ssp", "schema")


def ssp(ctl):
    path = SSP_DIR / f"{SYSTEMS[ctl]}.ssp"
    assert path.is_file(), f"{path} is missing: run tools/package"
    return path


@pytest.fixture(scope="session")
def runner(cosim):
    return cosim


def run_cosim(runner, args, tmp_path, name="run"):
    r = results.run(runner, [*args, "--metrics"], tmp_path / name)
    assert r.status == "ok", r.failure
    return r


def bits_equal(a, b):
    a, b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all(a.view(np.uint64) == b.view(np.uint64)))


# --- layout and schema -------------------------------------------------------------------------
@pytest.mark.parametrize("ctl", SYSTEMS)
def test_layout_and_schema(ctl):
    with zipfile.ZipFile(ssp(ctl)) as z:
        names = z.namelist()
        assert names[0] == "SystemStructure.ssd"
        fmus = {"resources/TrajectoryGenerator.fmu", f"resources/{CONTROLLER[ctl]}.fmu", "resources/TwoLinkArm.fmu"}
        assert fmus <= set(names)
        ssvs = [n for n in names if n.endswith(".ssv")]
        assert {n.split("/")[1] for n in ssvs} == {"controller", "arm", "trajectory"}
        assert {z.getinfo(n).date_time for n in names} == {(1980, 1, 1, 0, 0, 0)}
        ssd = etree.fromstring(z.read("SystemStructure.ssd"))
        xsd = etree.XMLSchema(file=os.path.join(SCHEMA, "SystemStructureDescription.xsd"))
        assert xsd.validate(ssd), xsd.error_log
        ssv_xsd = etree.XMLSchema(file=os.path.join(SCHEMA, "SystemStructureParameterValues.xsd"))
        set_names = {}
        for n in ssvs:
            doc = etree.fromstring(z.read(n))
            assert ssv_xsd.validate(doc), (n, ssv_xsd.error_log)
            set_names.setdefault(n.split("/")[1], set()).add(doc.get("name"))
    # the controller's presets, the plant scenarios and the references, all of them
    assert set_names["controller"] == {k for k, p in scenarios.controllers().items() if p.model == CONTROLLER[ctl]}
    assert set_names["arm"] == set(scenarios.plant_scenarios())
    assert set_names["trajectory"] == set(scenarios.references())
    ns = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription"}
    comps = [c.get("name") for c in ssd.findall("ssd:System/ssd:Elements/ssd:Component", ns)]
    assert comps == ["trajectory", "controller", "arm"]
    conns = {(c.get("startElement"), c.get("startConnector"), c.get("endElement"), c.get("endConnector"))
             for c in ssd.findall("ssd:System/ssd:Connections/ssd:Connection", ns)}
    # the angles from the arm's encoder output q_meas (= q bit for bit with the defaults)
    measured = {("arm", f"q_meas[{i}]", "controller", f"q[{i}]") for i in (1, 2)}
    velocities = ["qd[1]", "qd[2]"] if ctl == "fidc" else []
    refs = ["q_ref[1]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]"]
    assert conns == (measured | {("arm", v, "controller", v) for v in velocities}
                     | {("controller", v, "arm", v) for v in ("tau[1]", "tau[2]")}
                     | {("trajectory", v, "controller", v) for v in refs})
    bound = [b.get("source") for b in ssd.findall(".//ssd:Component[@name='controller']/ssd:ParameterBindings/ssd:ParameterBinding", ns)]
    assert bound == ["resources/controller/paper.ssv"]
    exp = ssd.find("ssd:DefaultExperiment", ns)
    assert (float(exp.get("startTime")), float(exp.get("stopTime"))) == (0.0, 10.0)


# --- libcosim ------------------------------------------------------------------------------
def _libcosim_run(ssp_path, steps):
    """The package in libcosim (in the child): the observed signals."""
    from libcosimpy.CosimEnums import CosimVariableType
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy.CosimObserver import CosimObserver
    from libcosimpy._internal import libcosimc

    log_output_level(CosimLogLevel.WARNING)
    lib = libcosimc()
    get_samples = lib.cosim_observer_slave_get_real_samples
    get_samples.restype = ctypes.c_int64
    get_samples.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.c_uint32, ctypes.c_int64,
                            ctypes.c_size_t, ctypes.c_void_p, ctypes.c_void_p, ctypes.c_void_p]
    with tempfile.TemporaryDirectory() as d:
        zipfile.ZipFile(ssp_path).extractall(d)
        ex = CosimExecution.from_ssp_file(d, STEP_NS)
        observed = {"arm": ["q[1]", "q[2]", "qd[1]", "qd[2]"], "controller": ["tau[1]", "tau[2]"]}
        obs = CosimObserver.create_time_series(buffer_size=steps + 1)
        assert ex.add_observer(obs)
        idx, vrs = {}, {}
        for inst, names in observed.items():
            idx[inst] = ex.slave_index_from_instance_name(inst)
            vrs[inst] = {v.name.decode(): v.reference for v in ex.slave_variables(idx[inst])}
            for name in names:
                assert obs.start_time_series(idx[inst], vrs[inst][name], CosimVariableType.REAL)
        assert ex.simulate_until(steps * STEP_NS)
        out = {}
        ptr = ctypes.cast(obs.ptr(), ctypes.c_void_p)
        for inst, names in observed.items():
            for name in names:
                v, s, t = np.zeros(steps + 1), np.zeros(steps + 1, np.int64), np.zeros(steps + 1, np.int64)
                got = get_samples(ptr, idx[inst], vrs[inst][name], 0, steps + 1, v.ctypes.data, s.ctypes.data, t.ctypes.data)
                out[f"{inst}.{name}"] = v[:got].copy()
        del ex
    return out


def run_libcosim(ssp_path, steps):
    out, _ = in_child(_libcosim_run, str(ssp_path), steps, timeout=120)
    return out


def jacobi_loop(ctl, steps):
    t = (np.arange(steps + 1, dtype=np.int64) * STEP_NS).astype(np.float64) / 1e9
    return master.run_closed_loop(ctl, scheme="jacobi", times=t)


@pytest.mark.parametrize("ctl", SYSTEMS)
def test_libcosim_runs_the_ssp_as_our_jacobi_loop_bitwise(ctl):
    lc = run_libcosim(ssp(ctl), STEPS)
    r = jacobi_loop(ctl, STEPS)
    ours = {"arm.q[1]": r.q[:, 0], "arm.q[2]": r.q[:, 1], "arm.qd[1]": r.qd[:, 0], "arm.qd[2]": r.qd[:, 1],
            "controller.tau[1]": r.tau_out[:, 0], "controller.tau[2]": r.tau_out[:, 1]}
    diff = {k: float(np.max(np.abs(lc[k] - v))) for k, v in ours.items()}
    print(f"libcosim {SYSTEMS[ctl]} vs Jacobi loop: max |diff| {diff}")
    assert all(bits_equal(lc[k], v) for k, v in ours.items()), diff


# --- fmpy ------------------------------------------------------------------------------------
# max |q_fmpy - q_jacobi| (rad) over t >= 0.3 s and over t >= 0.9 s: the zero start of fmpy's
# connectors is a perturbation that decays with the loop (OFTC: the observer starts from
# q_hat = 0 instead of q0 = 0.2 rad and OFTC's tracking converges slowly; FIDC: one step of
# tau = 0); it is not round-off, so the bound is a decay, not bits.
FMPY_TOL = {"oftc": (0.1, 0.03), "fidc": (5e-4, 5e-5)}


@pytest.mark.parametrize("ctl", SYSTEMS)
def test_fmpy_simulate_ssp_agrees_with_our_jacobi_loop(ctl):
    from fmpy.ssp.simulation import simulate_ssp
    from fmpy.ssp.ssd import read_ssv

    path = ssp(ctl)
    # fmpy ignores the .ssd's bindings and matches names as component.variable
    pset = read_ssv(str(path), resource="resources/controller/paper.ssv")
    for p in pset.parameters:
        p.name = "controller." + p.name
    h, n = 5e-5, STEPS
    res = simulate_ssp(str(path), stop_time=n * h, step_size=h, parameter_set=pset)
    assert len(res) in (n, n + 1)  # accumulated time: one extra step when the sum falls short
    r = master.run_closed_loop(ctl, scheme="jacobi", step=h, stop=n * h)
    # fmpy's row j holds the outputs after the step from its time[j], i.e. at t_{j+1}
    q = np.stack([res["arm.q[1]"][:n], res["arm.q[2]"][:n]], axis=1)
    dq = np.abs(q - r.q[1:]).max(axis=1)
    t = r.t[1:]
    d03, d09 = dq[t >= 0.3].max(), dq[t >= 0.9].max()
    print(f"fmpy {SYSTEMS[ctl]} vs Jacobi loop: max |dq| all {dq.max():.3e}, t>=0.3 s {d03:.3e}, t>=0.9 s {d09:.3e}")
    assert d03 < FMPY_TOL[ctl][0] and d09 < FMPY_TOL[ctl][1]


# --- the native runner ---------------------------------------------------------------------
@pytest.mark.parametrize("ctl", SYSTEMS)
@pytest.mark.parametrize("scheme", ["gauss-seidel", "jacobi"])
def test_native_runner_on_the_ssp_equals_run_closed_loop_bitwise(runner, tmp_path, ctl, scheme):
    data = run_cosim(runner, [ssp(ctl), "--stop", 1.0, "--scheme", scheme], tmp_path)
    r = master.run_closed_loop(ctl, stop=1.0, scheme=scheme)
    pairs = {"arm.q[1]": r.q[:, 0], "arm.q[2]": r.q[:, 1], "arm.qd[1]": r.qd[:, 0], "arm.qd[2]": r.qd[:, 1],
             "controller.tau[1]": r.tau_out[:, 0], "controller.tau[2]": r.tau_out[:, 1],
             "trajectory.q_ref[1]": r.q_ref[:, 0], "trajectory.qdd_ref[2]": r.qdd_ref[:, 1],
             "arm.tau[1]": np.append(r.tau[:, 0], np.nan)}
    assert bits_equal(data["t"], r.t)
    for k, v in pairs.items():
        assert bits_equal(data[k], v), (k, float(np.nanmax(np.abs(data[k] - v))))
    comps = {c["name"]: c["parameter_sets"] for c in data.manifest["components"]}
    assert comps["controller"] == [ctl] and data.manifest["scheme"] == scheme


def metric_values(r):
    return {k: v for k, v in r.metrics.items() if k.startswith(("rms_", "max_", "peak_"))}


@pytest.mark.parametrize("ctl", SYSTEMS)
def test_each_parameter_set_reproduces_its_configuration(runner, tmp_path, ctl):
    """--parameter-set on the .ssp and cosim --controller (the same sets) against the fmpy master."""
    keys = [k for k, p in scenarios.controllers().items() if p.model == CONTROLLER[ctl]]
    for key in keys:
        via_ssp = run_cosim(runner, [ssp(ctl), "--stop", 0.25, "--parameter-set", key], tmp_path, "ssp")
        preset = run_cosim(runner, ["--controller", key, "--stop", 0.25], tmp_path, "preset")
        fmpy = master.run_closed_loop(key, stop=0.25, measured=ctl == "oftc")
        assert [c["parameter_sets"] for c in via_ssp.manifest["components"]][1] == [key]
        assert bits_equal(via_ssp.data, preset.data), key
        assert bits_equal(via_ssp["arm.q[1]"], fmpy.q[:, 0]) and bits_equal(via_ssp["arm.qd[2]"], fmpy.qd[:, 1]), key


def test_plant_and_trajectory_presets_and_set_overrides(runner, tmp_path):
    a = run_cosim(runner, [ssp("oftc"), "--stop", 0.1, "--set", "controller.Kp=[120, 110]"], tmp_path, "a")
    b = run_cosim(runner, ["--controller", "oftc", "--stop", 0.1, "--set", "controller.Kp=[120, 110]"], tmp_path, "b")
    assert metric_values(a) == metric_values(b)
    plant = run_cosim(runner, ["--controller", "fidc", "--plant", "friction x2", "--stop", 0.2], tmp_path, "p")
    r = master.run_closed_loop("fidc", stop=0.2, plant_params=scenarios.plant_scenario("friction x2"))
    assert bits_equal(plant["arm.q[1]"], r.q[:, 0])
    nominal = run_cosim(runner, ["--controller", "fidc", "--plant", "nominal", "--stop", 0.2], tmp_path, "n")
    default = run_cosim(runner, ["--controller", "fidc", "--stop", 0.2], tmp_path, "d")
    assert bits_equal(nominal.data, default.data)  # nominal = the FMU's start values
    hold = run_cosim(runner, ["--controller", "fidc", "--trajectory", "point-to-point with hold", "--stop", 0.2],
                     tmp_path, "h")
    assert not bits_equal(hold["trajectory.q_ref[1]"], default["trajectory.q_ref[1]"])
    proc = subprocess.run([str(runner), str(ssp("oftc")), "--parameter-set", "nope"], capture_output=True, text=True)
    assert proc.returncode == 1 and "no such parameter set" in proc.stderr


# --- hostile packages --------------------------------------------------------------------------
def rewrite(src, dst, drop=(), edit=None, extra=()):
    with zipfile.ZipFile(src) as zin, zipfile.ZipFile(dst, "w") as zout:
        for info in zin.infolist():
            if info.filename in drop:
                continue
            data = zin.read(info.filename)
            if edit and info.filename == "SystemStructure.ssd":
                data = edit(data.decode()).encode()
            zout.writestr(info, data)
        for name, data in extra:
            zout.writestr(name, data)


HOSTILE = {
    "missing FMU": (dict(drop=("resources/TwoLinkArm.fmu",)), "resources/TwoLinkArm.fmu is not in the SSP"),
    "unknown connector": (dict(edit=lambda s: s.replace('endConnector="tau[2]"', 'endConnector="torque[2]"')),
                          'no connector "torque[2]"'),
    "type mismatch": (dict(edit=lambda s: s.replace('<ssd:Connector name="q_ref[1]" kind="input">\n            <ssc:Real/>',
                                                    '<ssd:Connector name="q_ref[1]" kind="input">\n            <ssc:Integer/>', 1)),
                      "declares it Real"),
    "zip slip": (dict(extra=(("../evil.txt", b"x"),)), "zip slip"),
}


@pytest.mark.parametrize("case", [*HOSTILE, "truncated zip"])
def test_hostile_ssp_is_a_clear_error(runner, tmp_path, case):
    bad = tmp_path / "bad.ssp"
    if case == "truncated zip":
        data = ssp("oftc").read_bytes()
        bad.write_bytes(data[: len(data) // 2])
        expect = "truncated"
    else:
        kwargs, expect = HOSTILE[case]
        rewrite(ssp("oftc"), bad, **kwargs)
    proc = subprocess.run([str(runner), str(bad), "--stop", "0.01"], capture_output=True, text=True, timeout=60)
    assert proc.returncode == 1, (proc.returncode, proc.stderr)
    assert expect in proc.stderr, proc.stderr
    assert "panicked" not in proc.stderr
    assert not (tmp_path.parent / "evil.txt").exists()
