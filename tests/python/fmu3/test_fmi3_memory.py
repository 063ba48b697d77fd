"""Memory safety of the FMI 3.0 binaries under valgrind memcheck, driven from C (tests/harness/fmi3_loop.c,
built here with gcc; dlopen of the .so extracted from each package): a Co-Simulation loop of every model
and a Scheduled Execution tick loop of both SE packages, each with FMU-state round trips, rejected calls,
terminate/reset/rerun, an FMU state left for fmi3FreeInstance, a refused instantiation and unloading:
zero errors, zero bytes definitely lost (--leak-check=full --errors-for-leak-kinds=definite
--error-exitcode=1). valgrind: installed by tools/system-deps. Figures:
target/fmi-conformance/fmi3_memory.json.
"""

from __future__ import annotations

import functools
import json
import re
import shutil
import subprocess

import pytest

from support.harness import CS3, MODELS3, REPO_ROOT, SE3, SE_MODELS3, library3, write_report

HARNESS_SRC = REPO_ROOT / "tests" / "harness" / "fmi3_loop.c"
BUILD_DIR = REPO_ROOT / "target" / "fmi-harness"
VALGRIND_FLAGS = ["--tool=memcheck", "--leak-check=full", "--errors-for-leak-kinds=definite", "--error-exitcode=1"]
STEPS = 120
RUNS = [(m, CS3) for m in MODELS3] + [(m, SE3) for m in SE_MODELS3]


@pytest.fixture(scope="module")
def harness():
    gcc = shutil.which("gcc") or shutil.which("cc")
    if gcc is None:
        pytest.fail("a C compiler (gcc) is needed to build tests/harness/fmi3_loop.c: run tools/system-deps",
                    pytrace=False)
    BUILD_DIR.mkdir(parents=True, exist_ok=True)
    exe = BUILD_DIR / "fmi3_loop"
    p = subprocess.run([gcc, "-std=c11", "-O1", "-g", "-Wall", "-Wextra", "-Werror", "-o", str(exe), str(HARNESS_SRC),
                        "-ldl", "-lm"], capture_output=True, text=True)
    assert p.returncode == 0, f"building the harness failed:\n{p.stderr}"
    return exe


@pytest.fixture(scope="module")
def valgrind():
    path = shutil.which("valgrind")
    if path is None:
        pytest.fail("valgrind is required for the memory tests and is not installed: run tools/system-deps "
                    "or `apt-get install valgrind`", pytrace=False)
    return path


def harness_args(stem, interface):
    lib = library3(stem)
    listing = lambda vs: ",".join(f"{v.vr}:{v.size}" for v in vs) or "none"  # noqa: E731
    args = [str(lib.so_path), lib.token, "se" if interface == SE3 else "cs", "--inputs", listing(lib.inputs),
            "--outputs", listing(lib.outputs), "--steps", str(STEPS), "--resources", lib.resource_path]
    if interface == SE3:
        args += ["--clock", str(lib.sample_clock.vr), "--interval", repr(lib.interval)]
    return args


def parse_valgrind(stderr: str) -> tuple[int, int]:
    errors = re.findall(r"ERROR SUMMARY: ([\d,]+) errors", stderr)
    assert errors, f"no valgrind summary in:\n{stderr[-3000:]}"
    lost = re.search(r"definitely lost: ([\d,]+) bytes", stderr)
    if lost is None:
        assert "All heap blocks were freed" in stderr or "no leaks are possible" in stderr, stderr[-3000:]
        return int(errors[-1].replace(",", "")), 0
    return int(errors[-1].replace(",", "")), int(lost.group(1).replace(",", ""))


@functools.lru_cache(maxsize=None)
def valgrind_run(valgrind, harness, stem, interface) -> dict:
    p = subprocess.run([valgrind, *VALGRIND_FLAGS, str(harness), *harness_args(stem, interface)],
                       capture_output=True, text=True, timeout=600)
    errors, lost = parse_valgrind(p.stderr)
    lines = p.stdout.strip().splitlines()
    return {"valgrind_errors": errors, "definitely_lost_bytes": lost, "exit": p.returncode,
            "summary": json.loads(lines[-1]) if lines and lines[-1].startswith("{") else None,
            "output": f"{p.stdout[-1000:]}\n{p.stderr[-6000:]}"}


@pytest.mark.parametrize("stem,interface", RUNS, ids=[f"{m}-{i}" for m, i in RUNS])
def test_loop_under_valgrind(stem, interface, valgrind, harness, fmu3_dir):
    run = valgrind_run(valgrind, harness, stem, interface)
    assert run["exit"] == 0 and run["valgrind_errors"] == 0 and run["definitely_lost_bytes"] == 0, (
        f"{stem} {interface}: exit {run['exit']}, {run['valgrind_errors']} valgrind errors, "
        f"{run['definitely_lost_bytes']} bytes definitely lost\n{run['output']}")
    summary = run["summary"]
    assert summary["steps"] == STEPS and summary["checks_failed"] == 0, summary
    # every rejected call logged its reason (at least one message of status Error each)
    assert summary["error_messages"] >= summary["rejected"] > 0, summary


def test_report_has_every_run(valgrind, harness, fmu3_dir):
    figures = {}
    for stem, interface in RUNS:
        run = valgrind_run(valgrind, harness, stem, interface)
        figures[f"{stem}/{interface}"] = {k: run[k] for k in ("valgrind_errors", "definitely_lost_bytes", "exit")}
        figures[f"{stem}/{interface}"].update(run["summary"] or {})
    path = write_report("fmi3_memory", figures)
    assert len(json.loads(path.read_text())) == len(RUNS)
