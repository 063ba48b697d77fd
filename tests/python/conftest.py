"""Shared fixtures for the Python tests of the FMUs.

Run from the repo root:  .venv/bin/python -m pytest tests/python -q
The FMUs are taken from target/fmu (override with FMU_DIR=...). They are built by
tools/package; when they are missing every test that needs them fails (no silent skips).
"""

from __future__ import annotations

import os
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from armfmu import master  # noqa: E402  (installed editable into .venv by tools/python-env)
from armfmu.paths import DEFAULT_FMU_DIR as FMU_DIR  # noqa: E402,F401  (honours FMU_DIR=...)
from armfmu.paths import MODELS, REPO_ROOT, TOOLS  # noqa: E402,F401

PAPER_STEP = 5e-5  # s, the paper's communication step
PAPER_STOP = 10.0  # s

# Nominal ("estimated") parameters of the paper, used by both controllers.
P_NOM = [0.0268, 0.01528, -0.00025, 0.0041]
FV_NOM = [0.6144, 0.0120]
FC_NOM = [0.8575, 0.0447]


def _vec(name, causality, starts, unit=None, variability=None):
    return [(f"{name}[{i}]", causality, s, unit, variability) for i, s in enumerate(starts, start=1)]


# The interface contract: (name, causality, start (None: no start), unit (None: not
# prescribed), variability (None: not prescribed)).
CONTRACT = {
    "TwoLinkArm": (
        _vec("tau", "input", [0.0, 0.0], "N.m")
        + _vec("q", "output", [None, None], "rad")
        + _vec("qd", "output", [None, None], "rad/s")
        + _vec("p", "parameter", [0.0289, 0.0029, -0.0035, 0.0079], "kg.m2")
        + _vec("fv", "parameter", [0.5279, 0.001])
        + _vec("fc", "parameter", [0.6996, 0.002])
        + _vec("dist_amp", "parameter", [0.2, 0.1], "N.m", "tunable")
        + [("dist_freq", "parameter", 10.0, "rad/s", "tunable")]
        + _vec("q0", "parameter", [0.2, 0.2], "rad")
        + _vec("qd0", "parameter", [0.0, 0.0], "rad/s")
        # start not prescribed exactly: "small" = 0 < start <= the paper's 50 us step
        + [("internal_step", "parameter", "small", "s", None)]
        # issue 10: encoder model; the defaults give q_meas = q bit for bit
        + [("encoder_counts", "parameter", 0, None, "fixed")]
        + _vec("noise_std", "parameter", [0.0, 0.0], "rad", "fixed")
        + [("noise_seed", "parameter", 1, None, "fixed")]
        + _vec("q_meas", "output", [None, None], "rad")
    ),
    "OftcController": (
        _vec("q", "input", [0.0, 0.0], "rad")
        + _vec("q_ref", "input", [0.0, 0.0], "rad")
        + _vec("qd_ref", "input", [0.0, 0.0], "rad/s")
        + _vec("qdd_ref", "input", [0.0, 0.0], "rad/s2")
        + _vec("tau", "output", [None, None], "N.m")
        + _vec("q_hat", "output", [None, None], "rad")
        + _vec("qd_hat", "output", [None, None], "rad/s")
        + _vec("Kp", "parameter", [100.0, 100.0], None, "tunable")
        + _vec("Kd", "parameter", [50.0, 50.0], None, "tunable")
        + [("alpha1", "parameter", 0.8, None, "tunable")]
        + [("h1", "parameter", 1.0, None, "tunable"), ("h2", "parameter", 1.0, None, "tunable"),
           ("epsilon", "parameter", 0.01, None, "tunable")]
        + _vec("p_nom", "parameter", P_NOM)
        + _vec("fv_nom", "parameter", FV_NOM)
        + _vec("fc_nom", "parameter", FC_NOM)
        + [("observer_friction", "parameter", False, None, None)]
        # beyond the paper (docs/results.md); the defaults keep the paper's law
        + [("law", "parameter", 0, None, None),
           ("h3", "parameter", 1.0, None, "tunable"),
           ("friction_compensation", "parameter", False, None, None),
           ("model_inertia_scale", "parameter", 1.0, None, None),
           ("qd_hat_max", "parameter", 1e6, "rad/s", "tunable"),
           ("sigma_hat_max", "parameter", 1e9, "rad/s2", "tunable"),
           ("tau_max", "parameter", 1e9, "N.m", "tunable")]
        + _vec("sigma_hat", "output", [None, None], "rad/s2")
        # issue 10: law 2 (sampled-data output feedback); inactive unless law = 2
        + [("omega_obs", "parameter", 300.0, "rad/s", "tunable"),
           ("omega_c", "parameter", 50.0, "rad/s", "tunable"),
           ("delay_steps", "parameter", 0, None, "fixed"),
           ("adapt", "parameter", 0, None, "fixed"),
           ("adapt_until", "parameter", 1e9, "s", "tunable"),
           ("adapt_memory", "parameter", 2.0, "s", "tunable"),
           ("adapt_filter", "parameter", 20.0, "rad/s", "tunable"),
           ("adapt_dead_zone", "parameter", 0.0, "N.m", "tunable"),
           ("adapt_excitation", "parameter", 0.05, "N.m", "tunable"),
           ("adapt_range", "parameter", 20.0, None, "fixed"),
           ("omega_obs0", "parameter", 100.0, "rad/s", "tunable"),
           ("omega_c0", "parameter", 20.0, "rad/s", "tunable"),
           ("ramp_start", "parameter", 0.0, "s", "tunable"),
           ("ramp_time", "parameter", 0.0, "s", "tunable")]
        + _vec("p_hat", "output", [None] * 4, "kg.m2")
        + _vec("fv_hat", "output", [None, None], "N.m.s/rad")
        + _vec("fc_hat", "output", [None, None], "N.m")
    ),
    "FidcController": (
        _vec("q", "input", [0.0, 0.0], "rad")
        + _vec("qd", "input", [0.0, 0.0], "rad/s")
        + _vec("q_ref", "input", [0.0, 0.0], "rad")
        + _vec("qd_ref", "input", [0.0, 0.0], "rad/s")
        + _vec("qdd_ref", "input", [0.0, 0.0], "rad/s2")
        + _vec("tau", "output", [None, None], "N.m")
        + _vec("Kp", "parameter", [1000.0, 1000.0])
        + _vec("Kd", "parameter", [500.0, 500.0])
        + [("alpha1", "parameter", 0.7, None, None)]
        + _vec("p_nom", "parameter", P_NOM)
        + _vec("fv_nom", "parameter", FV_NOM)
        + _vec("fc_nom", "parameter", FC_NOM)
    ),
    "TrajectoryGenerator": (
        _vec("q_ref", "output", [None, None], "rad")
        + _vec("qd_ref", "output", [None, None], "rad/s")
        + _vec("qdd_ref", "output", [None, None], "rad/s2")
        + [("shape", "parameter", 0, None, None)]
        + _vec("amplitude", "parameter", [1.0, 1.0], "rad")
        + _vec("frequency", "parameter", [1.0, 1.0], "Hz")
        + _vec("phase", "parameter", [0.0, 0.0], "rad")
        + _vec("offset", "parameter", [0.0, 0.0], "rad")
        + _vec("q_start", "parameter", [0.0, 0.0], "rad")
        + _vec("q_goal", "parameter", [1.0, 1.0], "rad")
        + [("t_start", "parameter", 0.0, "s", None), ("duration", "parameter", 1.0, "s", None)]
    ),
}

# tau(0) computed by hand from the formulas and the initial state (paper notes):
# e = 0.2 rad, estimated/true velocity error -2*pi rad/s, qdd_ref = 0.
TAU0 = {
    "oftc": [228.06702, 228.69372],
    "fidc": [105.50586, 57.445432],
}


def missing_fmus_message(paths):
    return ("FMU(s) not found: " + ", ".join(str(p) for p in paths)
            + " -- build them first with `tools/package` (run from the repo root)")


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    missing = [FMU_DIR / f"{m}.fmu" for m in MODELS if not (FMU_DIR / f"{m}.fmu").is_file()]
    if missing:
        pytest.fail(missing_fmus_message(missing), pytrace=False)
    return FMU_DIR


@pytest.fixture(scope="session", params=MODELS)
def model(request):
    return request.param


@pytest.fixture(scope="session")
def fmu_file(fmu_dir, model) -> Path:
    return fmu_dir / f"{model}.fmu"


@pytest.fixture(scope="session")
def model_description(fmu_file):
    from fmpy import read_model_description

    return read_model_description(str(fmu_file))


# --- the two 10 s co-simulations, shared by all tests that need them ---------------------
@pytest.fixture(scope="session")
def gs_oftc(fmu_dir):
    """OftcController + TwoLinkArm, Gauss-Seidel, 50 us, 10 s (paper's scenario)."""
    return master.run_closed_loop("oftc", step=PAPER_STEP, stop=PAPER_STOP, fmu_dir=fmu_dir)


@pytest.fixture(scope="session")
def gs_fidc(fmu_dir):
    """FidcController + TwoLinkArm, Gauss-Seidel, 50 us, 10 s (paper's scenario)."""
    return master.run_closed_loop("fidc", step=PAPER_STEP, stop=PAPER_STOP, fmu_dir=fmu_dir)


@pytest.fixture(scope="session")
def cross():
    """The module `platforms`, with wine's prefix started once for the session (win64 and
    aarch64-linux binaries run here under wine64 and qemu-aarch64)."""
    import platforms

    missing = platforms.missing_tools()
    if missing:
        pytest.fail(f"missing {', '.join(missing)} to run the win64 and aarch64 binaries: run tools/system-deps")
    platforms.boot_wine()
    yield platforms
    platforms.stop_wine()
