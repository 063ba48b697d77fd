"""The SSP packages target/ssp/{OftcArm,FidcArm}.ssp in OMSimulator, OpenModelica's FMI/SSP engine.

Run from the repo root:  .venv/bin/python -m pytest tests/python/host/test_omsimulator.py -q

OMSimulator is not on PyPI in a usable form: the tests take the prebuilt one of
``../shared/tools/omsimulator`` (from the repo root; ``SHARED_TOOLS=DIR`` names another folder
holding ``omsimulator/``) and skip with "skipped: tool not present" where it is absent, as in a
fresh clone. It needs the system's libxerces-c (``tools/system-deps``) and numpy + lxml (the venv).

- The system's OMSimulator annotation (what its ``oms_importFile``, OMEdit's loader, needs to
  know the system type) validates against the ``oms.xsd`` shipped beside the library, at the
  FMUs' default step.
- ``oms_importFile`` (the C API OMEdit calls; its Python ``Capi`` wraps the library without
  this function, so it is called through ``Capi.obj``) imports each package with its binding,
  simulates 2 s with its master ``oms-ma`` at the annotation's step, and tracks as our Jacobi loop
  (``run_closed_loop(..., scheme="jacobi")``): RMS tracking error per joint over the 2 s within
  ``RMS_REL_TOL``. ``oms-ma`` is Jacobi-like but passes accumulated time (``t += h``), not
  ``k * h``: OFTC does not see the 1e-11 s difference, FIDC's finite-time law turns it into
  ~1e-4 rad, hence its wider bound.
- The Python SSP API (``OMSimulator.SSP``) runs the same packages with a shipped parameter set
  put in: OFTC with the controller's ``paper.ssv`` binding swapped for ``tuned.ssv``, FIDC with
  the arm's ``friction_x2.ssv`` added; compared likewise with the Jacobi loop of that preset.

Each run happens in a forked child with its output captured (the library logs to stdout, and
some of its errors end the process); its log must hold no error.
"""

from __future__ import annotations

import csv
import functools
import os
import tempfile
import zipfile

import numpy as np
import pytest
from lxml import etree

from armfmu import master, scenarios, shared_tools
from armfmu.child import in_child
from conftest import REPO_ROOT

OMS_DIR = shared_tools.OMS_DIR
OMS_XSD = OMS_DIR / "OMSimulator" / "schema" / "oms.xsd"
NS = {"ssd": "http://ssp-standard.org/SSP1/SystemStructureDescription",
      "ssc": "http://ssp-standard.org/SSP1/SystemStructureCommon",
      "oms": "https://raw.githubusercontent.com/OpenModelica/OMSimulator/master/schema/oms.xsd"}
SYSTEMS = {"oftc": "OftcArm", "fidc": "FidcArm"}
STEP = 5e-5
STOP = 2.0
# relative difference of the RMS tracking error per joint, OMSimulator vs our Jacobi loop
RMS_REL_TOL = {"oftc": 1e-3, "fidc": 0.02}
SIGNALS = ["arm.q[1]", "arm.q[2]", "trajectory.q_ref[1]", "trajectory.q_ref[2]",
           "controller.tau[1]", "controller.tau[2]"]
SIGNAL_REGEX = r".*\.(arm\.q|trajectory\.q_ref|controller\.tau)\[[12]\]"
CHILD_TIMEOUT = 120.0  # s, one OMSimulator run
# (component, resource to replace or None, resource put in; the preset and plant of our loop)
SWAPS = {
    "oftc": ("controller", "resources/controller/paper.ssv", "resources/controller/tuned.ssv",
             "oftc_tuned", None),
    "fidc": ("arm", None, "resources/arm/friction_x2.ssv", "fidc", "friction x2"),
}

pytestmark = pytest.mark.skipif(not shared_tools.omsimulator_present(),
                                reason=f"skipped: tool not present ({OMS_DIR})")


def ssp(ctl):
    path = REPO_ROOT / "target" / "ssp" / f"{SYSTEMS[ctl]}.ssp"
    assert path.is_file(), f"{path} is missing: run tools/package"
    return path


# --- the annotation ----------------------------------------------------------------------------
@pytest.mark.parametrize("ctl", SYSTEMS)
def test_the_annotation_validates_against_oms_xsd(ctl):
    with zipfile.ZipFile(ssp(ctl)) as z:
        ssd = etree.fromstring(z.read("SystemStructure.ssd"))
        arm = zipfile.ZipFile(z.open("resources/TwoLinkArm.fmu"))
        fmu_step = float(etree.fromstring(arm.read("modelDescription.xml")).find("DefaultExperiment").get("stepSize"))
    annotations = ssd.findall("ssd:System/ssd:Annotations/ssc:Annotation[@type='org.openmodelica']", NS)
    assert len(annotations) == 1
    infos = annotations[0].findall("oms:Annotations/oms:SimulationInformation", NS)
    assert len(infos) == 1
    xsd = etree.XMLSchema(file=str(OMS_XSD))
    assert xsd.validate(infos[0]), xsd.error_log
    master_ = infos[0].find("oms:FixedStepMaster", NS)
    assert master_.get("description") == "oms-ma" and float(master_.get("stepSize")) == fmu_step == STEP


# --- running OMSimulator in a child ------------------------------------------------------------
def _import_file_run(oms, path, result_file):
    """OMEdit's path: oms_importFile, then the model's own system at the annotation's step."""
    import ctypes

    lib = oms.Capi.obj
    lib.oms_importFile.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p)]
    lib.oms_importFile.restype = ctypes.c_int
    cref = ctypes.c_char_p()
    status = lib.oms_importFile(str(path).encode(), ctypes.byref(cref))
    assert status == oms.capi.Status.ok.value and cref.value, f"oms_importFile: status {status}"
    model = cref.value.decode()
    calls = [("setResultFile", model, result_file), ("setStopTime", model, STOP),
             ("removeSignalsFromResults", model, ".*"), ("addSignalsToResults", model, SIGNAL_REGEX),
             ("instantiate", model), ("initialize", model), ("simulate", model), ("terminate", model),
             ("delete", model)]
    for name, *args in calls:
        status = getattr(oms.Capi, name)(*args)
        assert status == oms.capi.Status.ok, f"Capi.{name}{tuple(args)}: {status}"


def _ssp_api_run(oms, path, system, swap, result_file):
    """The Python SSP API, with a shipped parameter set put in (``SWAPS``)."""
    component, old, new = swap
    package = oms.SSP(str(path))
    cref = oms.CRef(system, component)
    if old is None:
        package.addSSVReference(cref, new)
    else:
        package.swapSSVReference(cref, old, new)
    bound = [name for entry in package.listSSVReference(cref) for name in entry]
    assert new in bound and old not in bound, bound
    model = package.instantiate()
    model.setResultFile(result_file)
    model.setStopTime(STOP)
    model.setFixedStepSize(STEP)
    model.removeSignalsFromResults(".*")
    model.addSignalsToResults(SIGNAL_REGEX)
    model.initialize()
    model.simulate()
    model.terminate()
    model.delete()


def _read_result(result_file):
    """OMSimulator's CSV as {component.variable: array}, one row per time (the last one written)."""
    with open(result_file, newline="") as f:
        rows = csv.reader(f)
        head = [h.strip() for h in next(rows)]
        data = np.array([[float(x) for x in row] for row in rows])
    # a row is written before and after each step at the same time: keep the later one
    _, last = np.unique(data[::-1, 0], return_index=True)
    data = data[len(data) - 1 - last]
    out = {"t": data[:, 0]}
    for j, name in enumerate(head[1:], start=1):
        key = next(s for s in SIGNALS if name.endswith("." + s))
        out[key] = data[:, j]
    return out


def _run(kind, path, system, swap):
    """One run in the child: the result and OMSimulator's version."""
    oms = shared_tools.load_omsimulator()
    with tempfile.TemporaryDirectory() as d:
        os.chdir(d)
        oms.Capi.setTempDirectory(d)
        result_file = os.path.join(d, "result.csv")
        if kind == "importFile":
            _import_file_run(oms, path, result_file)
        else:
            _ssp_api_run(oms, path, system, swap, result_file)
        return _read_result(result_file), oms.Capi.getVersion()


def run_omsimulator(kind, path, system, swap=None):
    (result, version), text = in_child(_run, kind, path, system, swap, timeout=CHILD_TIMEOUT)
    errors = [line for line in text.splitlines() if line.lstrip().startswith(("error:", "fatal:"))]
    assert not errors, f"OMSimulator {kind} logged errors:\n{text}"
    return result, version


# --- against our Jacobi loop -------------------------------------------------------------------
@functools.lru_cache(maxsize=None)
def jacobi_loop(preset, plant=None):
    plant_params = scenarios.plant_scenario(plant) if plant else None
    return master.run_closed_loop(preset, scheme="jacobi", step=STEP, stop=STOP, plant_params=plant_params)


def rms_tracking_error(q, q_ref):
    return np.sqrt(np.mean((q - q_ref) ** 2, axis=0))


def compare_with_jacobi_loop(label, ctl, oms_result, version, loop):
    n = len(loop.t)
    assert len(oms_result["t"]) == n and np.allclose(oms_result["t"], loop.t, rtol=0, atol=1e-9 * STEP)
    q = np.stack([oms_result["arm.q[1]"], oms_result["arm.q[2]"]], axis=1)
    q_ref = np.stack([oms_result["trajectory.q_ref[1]"], oms_result["trajectory.q_ref[2]"]], axis=1)
    ours, theirs = rms_tracking_error(loop.q, loop.q_ref), rms_tracking_error(q, q_ref)
    rel = np.abs(theirs - ours) / ours
    dq = np.abs(q - loop.q).max()
    print(f"OMSimulator ({version}) {label} {SYSTEMS[ctl]}: RMS e over 0-{STOP:g} s {theirs} vs Jacobi loop "
          f"{ours}, relative difference {rel}, max |dq| {dq:.2e} rad")
    assert np.all(rel <= RMS_REL_TOL[ctl]), rel
    return theirs


@pytest.mark.parametrize("ctl", SYSTEMS)
def test_import_file_tracks_as_our_jacobi_loop(ctl):
    result, version = run_omsimulator("importFile", ssp(ctl), SYSTEMS[ctl])
    compare_with_jacobi_loop("importFile", ctl, result, version, jacobi_loop(ctl))


@pytest.mark.parametrize("ctl", SYSTEMS)
def test_ssp_api_with_a_swapped_parameter_set_tracks_as_our_jacobi_loop(ctl):
    component, old, new, preset, plant = SWAPS[ctl]
    result, version = run_omsimulator("ssp", ssp(ctl), SYSTEMS[ctl], (component, old, new))
    theirs = compare_with_jacobi_loop(f"SSP API ({new})", ctl, result, version, jacobi_loop(preset, plant))
    # the set is in effect: OMSimulator's run is outside the bound around the loop without it
    default = jacobi_loop(ctl)
    ours_default = rms_tracking_error(default.q, default.q_ref)
    assert np.any(np.abs(theirs - ours_default) / ours_default > RMS_REL_TOL[ctl])
