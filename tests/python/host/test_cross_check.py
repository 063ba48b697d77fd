"""The FMI cross-check vendor tree (armfmu.cross_check, tools/cross-check) and the reference results
the FMI 3.0 packages embed.

Run from the repo root:  .venv/bin/python -m pytest tests/python/host/test_cross_check.py -q

A reduced tree (the four FMI 2.0 Co-Simulation FMUs, FMPy and libcosim: 8 results) is built once
and checked with fmpy's own validator, ``fmpy.cross_check.validate_vendor_repo.validate_repo``:
no problem, 8 FMU folders (two platforms each), 8 results, all passed, each within 1e-9 of the
reference (the same model code, stepped at times that differ by round-off). A result whose
``_out.csv`` is corrupted is judged ``failed`` by the same rules, and the validator reports it.
The full tree (every importer) is ``tools/cross-check``'s, not a test's: it takes a few minutes.
"""

from __future__ import annotations

import os
import shutil
import signal
import zipfile

import numpy as np
import pytest
from fmpy.cross_check.validate_vendor_repo import validate_repo
from fmpy.util import read_csv, write_csv
from lxml import etree

from armfmu import cross_check, paths
from armfmu.child import ChildFailed, in_child

# fmpy's validator imports a scipy namespace that scipy deprecates
pytestmark = pytest.mark.filterwarnings("ignore:Please import:DeprecationWarning")

CASES = [c for c in cross_check.CASES if c.fmi_version == "2.0" and c.kind == "cs"]
IMPORTERS = ("FMPy", "libcosim")


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    missing = [c.file("_ref.csv") for c in cross_check.CASES if not c.file("_ref.csv").is_file()]
    assert not missing, f"{missing}: run tools/package"
    root = tmp_path_factory.mktemp("cross-check")
    return root, cross_check.build(root, IMPORTERS, CASES)


def test_fmpys_validator_finds_no_problem_in_the_tree(tree):
    root, outcomes = tree
    fmus, results, problems = validate_repo(str(root))
    assert problems == []
    assert (fmus, results) == (2 * len(CASES), len(IMPORTERS) * len(CASES)) == (8, 8)
    assert [o.outcome for o in outcomes] == ["passed"] * 8, [(o.importer, o.case, o.reason) for o in outcomes]
    for o in outcomes:
        # the same model code as the reference's, stepped at times that differ by round-off
        assert o.deviation < 1e-9, (o.importer, o.case, o.deviation)
        assert (o.folder / "passed").is_file() and (o.folder / f"{o.case.model}_out.csv").is_file()
        assert f"{o.importer} {o.version}" in (o.folder / "ReadMe.md").read_text()


def test_the_fmu_folders_hold_the_cross_check_files(tree):
    root, _ = tree
    for case in CASES:
        for platform in ("linux64", "win64"):
            folder = case.fmu_folder(root, platform)
            names = sorted(p.name for p in folder.iterdir())
            inputs = [f"{case.model}_in.csv"] if case.model != "TrajectoryGenerator" else []
            assert names == sorted([f"{case.model}.fmu", f"{case.model}_ref.csv", f"{case.model}_ref.opt",
                                    "ReadMe.md"] + inputs)
            reference = read_csv(folder / f"{case.model}_ref.csv")
            assert reference.dtype.names[0] == "time" and len(reference.dtype.names) <= 11
            assert reference["time"][0] == 0.0 and reference["time"][-1] == 1.0


def test_a_corrupted_result_fails(tree, tmp_path):
    root, outcomes = tree
    passed = next(o for o in outcomes if o.case.model == "TwoLinkArm" and o.importer == "FMPy")
    copy = tmp_path / "repo"
    shutil.copytree(root, copy)
    folder = copy / passed.folder.relative_to(root)
    out = folder / "TwoLinkArm_out.csv"
    result = read_csv(out)
    result["q[1]"] = result["q[1]"] + 0.5 * np.ptp(result["q[1]"])  # outside fmpy's 10 % band
    write_csv(out, result)
    outcome, reason, deviation = cross_check.judge(out, passed.case)
    assert outcome == "failed" and 'variable "q[1]"' in reason and deviation > 0.1, reason
    _, _, problems = validate_repo(str(copy))
    assert len(problems) == 1 and "TwoLinkArm_out.csv" in problems[0], problems


@pytest.mark.parametrize("model", paths.MODELS)
def test_the_fmi3_packages_embed_their_reference(model):
    fmu = cross_check.FMU_DIRS["3.0"] / f"{model}.fmu"
    folder = "extra/org.fmi-standard.fmi-ls-ref/"
    with zipfile.ZipFile(fmu) as z:
        manifest = etree.fromstring(z.read(folder + "fmi-ls-manifest.xml"))
        sources = [r.get("source") for r in manifest.findall("Related")]
        assert sources[0] == f"{model}_out.csv"
        for source in sources:
            assert folder + source in z.namelist()
        reference = cross_check.Case("3.0", "cs", model).file("_ref.csv").read_bytes()
        assert z.read(f"{folder}{model}_out.csv") == reference
    ns = "{http://fmi-standard.org/fmi-ls-manifest}"
    assert manifest.get(ns + "fmi-ls-name") == "org.fmi-standard.fmi-ls-ref"
    assert len(sources) == (1 if model == "TrajectoryGenerator" else 2)


def _crash():
    os.kill(os.getpid(), signal.SIGKILL)  # as a native crash: no Python handler runs


def test_an_importer_that_crashes_or_raises_is_reported_not_fatal():
    with pytest.raises(ChildFailed, match="no result"):
        in_child(_crash, timeout=30)
    with pytest.raises(ChildFailed, match="ZeroDivisionError"):
        in_child(lambda: 1 / 0, timeout=30)
    # a native library writes to the descriptor, not to Python's sys.stdout
    assert in_child(lambda: os.write(1, b"logged\n") and 42, timeout=30) == (42, "logged\n")
