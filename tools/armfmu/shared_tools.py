"""The third-party tools prebuilt for this machine kind in ``../shared/tools`` (from the repo root;
``SHARED_TOOLS=DIR`` names another folder): OMSimulator and the FMU Compliance Checker, not on PyPI
in a usable form. A fresh clone has no such folder: whoever uses a tool from here asks first whether it is present.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import re
import sys
from pathlib import Path

from armfmu.paths import REPO_ROOT

SHARED_TOOLS = Path(os.environ.get("SHARED_TOOLS", REPO_ROOT.parent / "shared" / "tools"))
OMS_DIR = SHARED_TOOLS / "omsimulator"
OMSIMULATOR_LIBRARY = OMS_DIR / "OMSimulator" / "libOMSimulator.so"
# the FMU Compliance Checker on FMI Library 2.0.3
FMUCHECK = SHARED_TOOLS / "fmuchecker" / "fmuCheck.linux64"


def omsimulator_present() -> bool:
    return OMSIMULATOR_LIBRARY.is_file()


def load_omsimulator():
    """OMSimulator's Python package from ``OMS_DIR`` (not installed in the venv), as the module
    `OMSimulator`, with its `capi` (its Status) loaded too."""
    package = OMS_DIR / "OMSimulator"
    spec = importlib.util.spec_from_file_location("OMSimulator", package / "__init__.py",
                                                  submodule_search_locations=[str(package)])
    oms = importlib.util.module_from_spec(spec)
    sys.modules["OMSimulator"] = oms
    spec.loader.exec_module(oms)
    importlib.import_module("OMSimulator.capi")
    return oms


def documented_version(folder: str) -> str | None:
    """The version the shared folder's README.md table gives for the tool in ``folder`` (its library
    reports none of its own: OMSimulator's getVersion says "unknown"), or None."""
    try:
        text = (SHARED_TOOLS / "README.md").read_text()
    except OSError:
        return None
    row = re.search(rf"^\| `{re.escape(folder)}/[^|]*\|[^|]*\|([^|]+)\|", text, re.M)
    return row.group(1).strip() if row else None
