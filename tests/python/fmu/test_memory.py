"""Memory safety of the FMU binaries, driven from C (tests/harness/lifecycle.c, built here with
gcc, dlopen of the .so extracted from each .fmu):

- the whole life cycle under valgrind memcheck (--leak-check=full
  --errors-for-leak-kinds=definite --error-exitcode=1): zero errors, zero bytes definitely lost;
- the same for an importer that never frees its FMU states (fmi2FreeInstance must reclaim them);
- 2000 instantiate/initialize/step/state-round-trip/free cycles: the resident set (VmRSS of
  /proc/self/status, measured in the harness after 200 warm-up cycles) grows by at most 1 MiB.

valgrind: installed by tools/system-deps (run by tools/test); if it is missing the test fails saying how.
Figures: target/fmi-conformance/memory.json.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess

import pytest

from support.harness import MODELS, REPO_ROOT, library, write_report

HARNESS_SRC = REPO_ROOT / "tests" / "harness" / "lifecycle.c"
BUILD_DIR = REPO_ROOT / "target" / "fmi-harness"
VALGRIND_FLAGS = ["--tool=memcheck", "--leak-check=full", "--errors-for-leak-kinds=definite", "--error-exitcode=1"]
VALGRIND_STEPS = 300
CYCLES, WARMUP, CYCLE_STEPS = 2000, 200, 10
RSS_LIMIT_KIB = 1024
VALGRIND_MODES = {"lifecycle": VALGRIND_STEPS, "forget-states": 20}


@pytest.fixture(scope="module")
def harness():
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        pytest.fail("a C compiler (gcc) is needed to build tests/harness/lifecycle.c: run tools/system-deps "
                    "or apt-get install gcc", pytrace=False)
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    exe = BUILD_DIR / "lifecycle"
    p = subprocess.run([gcc, "-std=c11", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HARNESS_SRC),
                        "-ldl", "-lm"], capture_output=True, text=True)
    assert p.returncode == 0, f"building the harness failed:\n{p.stderr}"
    return exe


@pytest.fixture(scope="module")
def valgrind():
    path = shutil.which("valgrind")
    if path is None:
        pytest.fail("valgrind is required for the memory tests and is not installed: run tools/system-deps "
                    "(as root; tools/test runs it) or `apt-get install valgrind` (Debian/Ubuntu), and retry",
                    pytrace=False)
    return path


def harness_args(model):
    lib = library(model)
    # (--inputs may be empty: TrajectoryGenerator has none)
    return [str(lib.so_path), lib.guid, "--inputs", ",".join(str(v.vr) for v in lib.inputs),
            "--outputs", ",".join(str(v.vr) for v in lib.outputs)]


def parse_valgrind(stderr: str) -> tuple[int, int]:
    errors = re.findall(r"ERROR SUMMARY: ([\d,]+) errors", stderr)
    assert errors, f"no valgrind summary in:\n{stderr[-3000:]}"
    lost = re.search(r"definitely lost: ([\d,]+) bytes", stderr)
    if lost is None:
        assert "All heap blocks were freed" in stderr or "no leaks are possible" in stderr, stderr[-3000:]
        lost_bytes = 0
    else:
        lost_bytes = int(lost.group(1).replace(",", ""))
    return int(errors[-1].replace(",", "")), lost_bytes


def run_valgrind(valgrind, harness, model, mode, steps) -> dict:
    """One harness run under valgrind: its figures, and the harness's summary (None if it printed none)."""
    args = harness_args(model)
    cmd = [valgrind, *VALGRIND_FLAGS, str(harness), args[0], args[1], mode, *args[2:], "--steps", str(steps)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    errors, lost = parse_valgrind(p.stderr)
    lines = p.stdout.strip().splitlines()
    return {"valgrind_errors": errors, "definitely_lost_bytes": lost, "exit": p.returncode, "steps": steps,
            "summary": json.loads(lines[-1]) if p.returncode == 0 and lines else None,
            "output": f"{p.stdout[-1000:]}\n{p.stderr[-6000:]}"}


def run_cycles(harness, model) -> dict:
    """CYCLES life cycles in the bare harness: its exit, output and summary (None if it printed none)."""
    args = harness_args(model)
    cmd = [str(harness), args[0], args[1], "cycles", *args[2:], "--cycles", str(CYCLES), "--warmup", str(WARMUP),
           "--steps", str(CYCLE_STEPS)]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600)
    lines = p.stdout.strip().splitlines()
    return {"exit": p.returncode, "summary": json.loads(lines[-1]) if p.returncode == 0 and lines else None,
            "output": f"{p.stdout}\n{p.stderr}"}


@pytest.fixture(scope="module")
def valgrind_run(valgrind, harness):
    """``valgrind_run(model, mode)``: run_valgrind's result, once per module."""
    runs = {}

    def run(model, mode):
        if (model, mode) not in runs:
            runs[model, mode] = run_valgrind(valgrind, harness, model, mode, VALGRIND_MODES[mode])
        return runs[model, mode]

    return run


@pytest.fixture(scope="module")
def cycles_run(harness):
    """``cycles_run(model)``: run_cycles' result, once per module."""
    runs = {}

    def run(model):
        if model not in runs:
            runs[model] = run_cycles(harness, model)
        return runs[model]

    return run


def assert_clean(run: dict, model, mode):
    assert run["exit"] == 0 and run["valgrind_errors"] == 0 and run["definitely_lost_bytes"] == 0, (
        f"{model} {mode}: exit {run['exit']}, {run['valgrind_errors']} valgrind errors, "
        f"{run['definitely_lost_bytes']} bytes definitely lost\n{run['output']}")
    assert run["summary"]["mode"] == mode, run["summary"]


@pytest.mark.parametrize("model", MODELS)
def test_lifecycle_under_valgrind(model, valgrind_run):
    run = valgrind_run(model, "lifecycle")
    assert_clean(run, model, "lifecycle")
    summary = run["summary"]
    assert summary["error_messages"] > 0, "the rejected calls of the life cycle logged nothing"
    # the NaN-input case is skipped only for a model without inputs (TrajectoryGenerator)
    lib = library(model)
    assert summary["inputs"] == len(lib.inputs)
    assert summary["skipped_cases"] == (0 if lib.inputs else 1), summary


@pytest.mark.parametrize("model", MODELS)
def test_free_instance_reclaims_forgotten_fmu_states(model, valgrind_run):
    run = valgrind_run(model, "forget-states")
    assert_clean(run, model, "forget-states")


def rss_growth_kib(run: dict) -> int:
    s = run["summary"]
    assert s["rss_warm_kib"] > 0 and s["rss_end_kib"] > 0, s
    return s["rss_end_kib"] - s["rss_warm_kib"]


@pytest.mark.parametrize("model", MODELS)
def test_resident_set_does_not_grow_over_2000_cycles(model, cycles_run):
    run = cycles_run(model)
    assert run["exit"] == 0, f"exit {run['exit']}\n{run['output']}"
    growth = rss_growth_kib(run)
    assert growth <= RSS_LIMIT_KIB, f"VmRSS grew by {growth} KiB over {CYCLES - WARMUP} cycles: {run['summary']}"


def test_report_has_every_run(valgrind_run, cycles_run):
    """target/fmi-conformance/memory.json: every model's valgrind runs and its cycles."""
    figures = {}
    for model in MODELS:
        for mode in VALGRIND_MODES:
            run = valgrind_run(model, mode)
            keys = ("valgrind_errors", "definitely_lost_bytes", "exit", "steps")
            figures[f"{model}/{mode}"] = {k: run[k] for k in keys}
            if mode == "lifecycle" and run["summary"] is not None:
                figures[f"{model}/{mode}"].update({k: run["summary"][k] for k in ("error_messages", "skipped_cases")})
        s = cycles_run(model)["summary"]
        assert s is not None, cycles_run(model)["output"]
        figures[f"{model}/cycles"] = {"cycles": CYCLES, "warmup": WARMUP, "rss_warm_kib": s["rss_warm_kib"],
                                      "rss_end_kib": s["rss_end_kib"], "growth_kib": rss_growth_kib(cycles_run(model))}
    path = write_report("memory", figures)
    assert len(json.loads(path.read_text())) == 3 * len(MODELS)
