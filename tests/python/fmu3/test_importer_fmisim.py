"""fmi-sim 0.7.0 (crates.io, rust-fmi's simulator) on our FMUs, where it is installed:
``cargo install --locked fmi-sim --version 0.7.0 --root target/fmi-sim`` (about 11 min of CPU, and it
needs libclang-dev for bindgen, so the suite does not build it; without it these tests skip saying so).

fmi-sim cannot load the FMI 3.0 FMUs: its model-description reader (crate fmi-schema 0.8.0) refuses
every attribute it does not list, and its Float64 lists no ``unit`` (nor ``quantity``,
``displayUnit``, ``nominal``), which FMI 3.0 gives every real variable and our FMUs use (rad, N.m,
...): it stops with ``unknown field "unit" in element "FmiFloat64"`` before loading the binary. (Its
recorder also reads one value per value reference, which our arrays would refuse next.) The test
asserts that, and runs what does work, the FMI 2.0 packages of the same binaries: Co-Simulation
equals fmpy's simulate_fmu to rounding (fmi-sim steps by differences of t0 + k*h: measured
3.4e-14), and Model Exchange with its forward Euler converges to the Co-Simulation arm at first
order (6.3e-3 rad at 1 ms, 1.6e-3 rad at 0.25 ms, over 1 s).
"""

import subprocess

import numpy as np
import pytest
from fmpy import simulate_fmu

from armfmu.master import DEFAULT_FMU3_DIR
from armfmu.paths import MODELS, REPO_ROOT

ROOT = REPO_ROOT / "target" / "fmi-sim"
VERSION = "0.7.0"
SE_VARIANTS = ["OftcControllerSE", "FidcControllerSE"]
REFUSAL = 'unknown field "unit" in element "FmiFloat64"'


@pytest.fixture(scope="module")
def fmi_sim():
    exe = ROOT / "bin" / "fmi-sim"
    if not exe.is_file():
        pytest.skip(f"skipped: fmi-sim not installed ({exe}); install it with cargo install --locked fmi-sim "
                    f"--version {VERSION} --root target/fmi-sim (needs libclang-dev)")
    # fmi-sim 0.7.0 prints its version as an error (exit status 1)
    p = subprocess.run([str(exe), "--version"], capture_output=True, text=True)
    assert f"fmi-sim {VERSION}" in p.stdout + p.stderr, p.stdout + p.stderr
    return exe


def run(exe, fmu, out, interface, *options):
    return subprocess.run([str(exe), "--model", str(fmu), "-o", str(out), interface, *options, "-f", "1.0"],
                          capture_output=True, text=True, timeout=300)


def read_csv(path):
    return np.genfromtxt(path, delimiter=",", names=True, deletechars="")


@pytest.mark.parametrize("stem", MODELS + SE_VARIANTS)
def test_fmi_sim_refuses_the_fmi3_model_description(fmi_sim, tmp_path, stem):
    fmu = DEFAULT_FMU3_DIR / f"{stem}.fmu"
    assert fmu.is_file(), f"{fmu} not found -- build the FMI 3.0 FMUs with tools/package"
    p = run(fmi_sim, fmu, tmp_path / "out.csv", "co-simulation", "--output-interval", "0.001")
    assert p.returncode != 0 and REFUSAL in p.stderr, p.stderr[-2000:]


@pytest.mark.parametrize("model", MODELS)
def test_fmi_sim_co_simulation_of_the_fmi2_fmus_is_fmpys(fmi_sim, fmu_dir, tmp_path, model):
    p = run(fmi_sim, fmu_dir / f"{model}.fmu", tmp_path / "out.csv", "co-simulation", "--output-interval", "0.001")
    assert p.returncode == 0, p.stderr[-2000:]
    ours = read_csv(tmp_path / "out.csv")
    ref = simulate_fmu(str(fmu_dir / f"{model}.fmu"), stop_time=1.0, output_interval=1e-3)
    names = [n for n in ours.dtype.names if n != "time"]
    assert names and set(names) <= set(ref.dtype.names), names
    assert len(ours) == len(ref) == 1001 and np.array_equal(ours["time"], ref["time"])
    d = max(np.max(np.abs(ours[n] - ref[n])) for n in names)
    print(f"fmi-sim {VERSION} vs fmpy, {model} (FMI 2.0, 1 s at 1 ms): max |d| {d:.1e}")
    assert d < 1e-12


def test_fmi_sim_model_exchange_euler_converges_to_the_co_simulation_arm(fmi_sim, fmu_dir, tmp_path):
    """fmi-sim's forward Euler steps at the output interval (with one given, its --step changed nothing):
    at 1 ms and 0.25 ms the error to the Co-Simulation arm falls by 4, as a first-order method's."""
    fmu = fmu_dir / "TwoLinkArm.fmu"
    cs = simulate_fmu(str(fmu), stop_time=1.0, output_interval=1e-3)
    errors = []
    for h in ("1e-3", "2.5e-4"):
        out = tmp_path / f"me_{h}.csv"
        p = run(fmi_sim, fmu, out, "model-exchange", "--output-interval", h)
        assert p.returncode == 0, p.stderr[-2000:]
        me = read_csv(out)
        errors.append(max(float(np.max(np.abs(np.interp(cs["time"], me["time"], me[n]) - cs[n])))
                          for n in ("q[1]", "q[2]")))
    print(f"fmi-sim {VERSION} Model Exchange (Euler) vs Co-Simulation, h = 1 ms, 0.25 ms: max |dq| {errors}")
    assert errors[1] < 0.005 and 3 < errors[0] / errors[1] < 5, errors
