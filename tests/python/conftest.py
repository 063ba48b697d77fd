"""Shared fixtures of the Python tests (tests/python: fmu/ the FMUs' conformance, fmu3/ that of the FMI 3.0
packages, host/ the native tools and other importers, armfmu/ the Python package; support/ what only the
tests need).

Run from the repo root:  .venv/bin/python -m pytest tests/python -q
The FMUs are taken from target/fmu (override with FMU_DIR=...), the FMI 3.0 ones from target/fmu3
(FMU3_DIR=...). They are built by tools/package; when they are missing every test that needs them fails
(no silent skips).
"""

from __future__ import annotations

import os
import subprocess
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import pytest  # noqa: E402

from armfmu import master  # noqa: E402  (installed editable into .venv by tools/python-env)
from armfmu.paths import DEFAULT_FMU_DIR as FMU_DIR  # noqa: E402  (honours FMU_DIR=...)
from armfmu.paths import MODELS, REPO_ROOT, TOOLS  # noqa: E402,F401
from support.paper import PAPER_STEP, PAPER_STOP, TAU0  # noqa: E402,F401  (some tests import them from here)


def missing_fmus_message(paths):
    return ("FMU(s) not found: " + ", ".join(str(p) for p in paths)
            + " -- build them first with `tools/package` (run from the repo root)")


@pytest.fixture(scope="session")
def fmu_dir() -> Path:
    missing = [FMU_DIR / f"{m}.fmu" for m in MODELS if not (FMU_DIR / f"{m}.fmu").is_file()]
    if missing:
        pytest.fail(missing_fmus_message(missing), pytrace=False)
    return FMU_DIR


@pytest.fixture(scope="session")
def fmu3_dir() -> Path:
    """target/fmu3 (override with FMU3_DIR=...): the FMI 3.0 packages, built by tools/package."""
    from armfmu.fmi3 import ALL_FMUS3, DEFAULT_FMU3_DIR

    missing = [DEFAULT_FMU3_DIR / f"{m}.fmu" for m in ALL_FMUS3 if not (DEFAULT_FMU3_DIR / f"{m}.fmu").is_file()]
    if missing:
        pytest.fail(missing_fmus_message(missing), pytrace=False)
    return DEFAULT_FMU3_DIR


@pytest.fixture(scope="session")
def cosim() -> Path:
    """The release native master, built (or found up to date) once per session: every test that
    runs it asks for this fixture, so it passes alone and in any order."""
    subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "robot_arm_host", "--bin", "cosim"],
                   cwd=REPO_ROOT, check=True)
    path = REPO_ROOT / "target" / "release" / "cosim"
    assert path.is_file(), path
    return path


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
    from support import platforms

    missing = platforms.missing_tools()
    if missing:
        pytest.fail(f"missing {', '.join(missing)} to run the win64 and aarch64 binaries: run tools/system-deps")
    platforms.boot_wine()
    yield platforms
    platforms.stop_wine()
