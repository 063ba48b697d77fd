"""Where things are: the repository root, the packaged FMUs, the presets.

The package is installed editable (``tools/python-env`` runs ``pip install -e tools``), so the
repository root is two levels above this file. ``FMU_DIR`` in the environment overrides the
default FMU folder (``<repo>/target/fmu``, written by ``tools/package``), ``SSP_DIR`` the SSP folder
(``<repo>/target/ssp``). ``SHARED_TOOLS`` names the folder of the prebuilt third-party tools
(OMSimulator, the FMU Compliance Checker; default ``<repo>/../shared/tools``), absent in a fresh clone.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from pathlib import Path

REPO_ROOT = Path(__file__).resolve().parents[2]
TOOLS = REPO_ROOT / "tools"
FMU_SOURCES = REPO_ROOT / "fmu"  # fmu/<crate>/presets/*.ssv
DEFAULT_FMU_DIR = Path(os.environ.get("FMU_DIR", REPO_ROOT / "target" / "fmu")).resolve()
DEFAULT_SSP_DIR = Path(os.environ.get("SSP_DIR", REPO_ROOT / "target" / "ssp")).resolve()
DEFAULT_OUT = REPO_ROOT / "out"

PLANT = "TwoLinkArm"
MODELS = ["TwoLinkArm", "OftcController", "FidcController", "TrajectoryGenerator"]


def fmu_path(model: str, fmu_dir=None) -> Path:
    """Path of ``<fmu_dir>/<model>.fmu`` (default fmu_dir: ``DEFAULT_FMU_DIR``)."""
    return Path(fmu_dir if fmu_dir is not None else DEFAULT_FMU_DIR) / f"{model}.fmu"


# On a dask worker of a study (armfmu.study.ShipFiles): where the shipped FMUs ("fmu_dir"), SSPs
# ("ssp_dir") and the native runner ("cosim") were written; empty elsewhere.
SHIPPED: dict = {}


def ssp_dir(folder=None) -> Path:
    """The folder of the closed-loop SSPs: ``folder``, else the shipped one, else ``DEFAULT_SSP_DIR``."""
    return Path(folder if folder is not None else SHIPPED.get("ssp_dir", DEFAULT_SSP_DIR))


# --- the prebuilt third-party tools (absent in a fresh clone: callers skip without them) ---------
SHARED_TOOLS = Path(os.environ.get("SHARED_TOOLS", REPO_ROOT.parent / "shared" / "tools"))
OMSIMULATOR_DIR = SHARED_TOOLS / "omsimulator"
OMSIMULATOR_LIBRARY = OMSIMULATOR_DIR / "OMSimulator" / "libOMSimulator.so"
FMUCHECK = SHARED_TOOLS / "fmuchecker" / "fmuCheck.linux64"


def load_omsimulator():
    """OMSimulator's Python package from ``OMSIMULATOR_DIR`` (not installed in the venv), as the
    module ``OMSimulator``, with its ``capi`` (its Status) loaded too."""
    package = OMSIMULATOR_DIR / "OMSimulator"
    spec = importlib.util.spec_from_file_location("OMSimulator", package / "__init__.py",
                                                  submodule_search_locations=[str(package)])
    oms = importlib.util.module_from_spec(spec)
    sys.modules["OMSimulator"] = oms
    spec.loader.exec_module(oms)
    importlib.import_module("OMSimulator.capi")
    return oms
