"""The machinery of the importer benchmark (``armfmu.bench.importers``, ``tools/bench --importers``), not
its timings: the floor's package is ours with the trivial FMUs swapped in, every importer leg steps
both loops a few steps and says how long that took, and the report writes its block into a page.

Run from the repo root:  .venv/bin/python -m pytest tests/python/host/test_importer_bench.py -q
The OMSimulator leg is skipped with "skipped: tool not present" where ../shared/tools lacks it.
"""

from __future__ import annotations

import subprocess
import zipfile

import pytest

from armfmu import paths
from armfmu.bench import importers, report
from conftest import REPO_ROOT

STEPS = 20


@pytest.fixture(scope="session")
def trivial_lib():
    """The trivial FMU's library, built as tools/bench builds it."""
    subprocess.run(["cargo", "build", "--release", "--quiet", "--manifest-path",
                    "tools/bench.d/trivial_fmu/Cargo.toml", "--target-dir", "target/bench/cargo"],
                   cwd=REPO_ROOT, check=True)
    return REPO_ROOT / "target" / "bench" / "cargo" / "release" / "libtrivial_fmu.so"


@pytest.fixture(scope="module")
def loops(tmp_path_factory, fmu_dir, trivial_lib):
    return importers.prepare(paths.ssp_dir(), fmu_dir, trivial_lib, tmp_path_factory.mktemp("importers"))


def test_the_floor_package_is_ours_with_the_trivial_fmus(loops, trivial_lib):
    with zipfile.ZipFile(loops["ours"].ssp) as ours, zipfile.ZipFile(loops["floor"].ssp) as floor:
        assert ours.namelist() == floor.namelist()
        fmus = [n for n in ours.namelist() if n.startswith("resources/") and n.endswith(".fmu")]
        assert len(fmus) == 3
        for name in ours.namelist():
            if name not in fmus:
                assert ours.read(name) == floor.read(name), name
        for name in fmus:
            with zipfile.ZipFile(ours.open(name)) as a, zipfile.ZipFile(floor.open(name)) as b:
                assert a.read("modelDescription.xml") == b.read("modelDescription.xml"), name
                model = name.split("/")[-1].removesuffix(".fmu")
                assert b.read(f"binaries/linux64/{model}.so") == trivial_lib.read_bytes(), name


@pytest.mark.parametrize("leg", importers.LEGS)
def test_each_leg_steps_our_loop_and_its_floor(leg, loops, cosim):
    why = importers.absent(leg)
    if why:
        pytest.skip(why)
    for which in ("ours", "floor"):
        run = importers.run_leg(leg, loops[which], STEPS)
        assert run.steps == STEPS and run.seconds > 0, (which, run)
        assert run.version, (which, run)
        # the native master is another process: wall time only
        assert (run.cpu_ns_per_step is None) if leg == "cosim" else (run.cpu_ns_per_step > 0), (which, run)


def test_a_failing_run_raises_with_the_childs_log(loops, tmp_path):
    broken = importers.Loop(tmp_path / "missing.ssp", loops["ours"].fmu_dir, tmp_path / "missing.fmu")
    with pytest.raises(RuntimeError, match="libcosim on .*missing.ssp"):
        importers.run_leg("libcosim", broken, STEPS)


def test_measure_pairs_the_runs_and_the_report_writes_one_block(loops, cosim, tmp_path):
    legs = importers.measure(loops, ["cosim", "Ecos"], reps=2, steps=STEPS, progress=lambda _: None)
    r = legs["cosim"]
    assert r["ns_per_step"]["ours"]["n"] == r["ns_per_step"]["floor"]["n"] == r["ratio"]["n"] == 2
    assert r["ns_per_step"]["floor"]["median"] > 0 and r["steps"] == STEPS and r["cpu"] is None
    assert legs["Ecos"]["cpu"]["ratio"]["n"] == 2 and legs["Ecos"]["cpu"]["ns_per_step"]["floor"]["median"] > 0
    imp = {"system": importers.SYSTEM, "step_s": importers.STEP, "scheme": "jacobi", "stop_s": STEPS * importers.STEP,
           "steps": STEPS, "reps": 2, "legs": legs, "skipped": {"OMSimulator": "skipped: tool not present"},
           "date": "today", "nproc": 2, "loadavg": [0.0, 0.0, 0.0], "wall_s": 1.0}
    section = report.section_importers(imp)
    page = tmp_path / "performance.md"
    page.write_text("# Performance\n")
    report.write_block(page, report.IMPORTER_BLOCK, section)
    report.write_block(page, report.IMPORTER_BLOCK, section)  # the second time it replaces the block
    text = page.read_text()
    assert text.count(f"<!-- generated:{report.IMPORTER_BLOCK} -->") == 1
    assert text.count(report.IMPORTER_HEADING) == 1
    row = next(line for line in text.splitlines() if line.startswith("| cosim |"))
    assert r["version"] in row and "| – | – |" in row and "OMSimulator: skipped: tool not present" in text
    ecos = next(line for line in text.splitlines() if line.startswith("| Ecos |"))
    assert f"{legs['Ecos']['cpu']['ns_per_step']['ours']['median']:.0f} / " in ecos
