"""Property-based fuzzing of the FMI 3.0 packages through the C ABI: `tools/fuzz-fmi --fmi-version 3`,
seeded and bounded, in a subprocess (a crash is reported with its signal and the last calls of the trace).

Properties (the oracle of support.fuzz3): no crash; every status OK, Warning, Discard or Error; every
Error has a logged message; no non-finite value with OK; calls the FMI 3.0 table forbids, functions of
capabilities declared false and arguments invalid on their face return Error; a rejected call changes
nothing. A long run: `tools/fuzz-fmi --fmi-version 3 --seconds 300 --seed 42`.
Figures: target/fmi-conformance/fmi3_fuzz.json.
"""

from __future__ import annotations

import json
import subprocess
import sys
import textwrap

import pytest

from support.harness import (
    CAM3, CT3, ERR3, EVENT3, INIT3, INST3, REPO_ROOT, STEP3, TERM3, describe_exit, python_env, write_report,
)

SEEDS = [1, 2]
CALLS = 6000
FIGURES = ("calls", "seconds", "instances", "statuses", "calls_by_state", "errors", "errors_with_a_logged_message",
           "rejections_checked_unchanged", "violation_count")
# functions every run must have called (else it proves little): the life cycle of the three interface types
CORE = {"fmi3InstantiateCoSimulation", "fmi3InstantiateModelExchange", "fmi3InstantiateScheduledExecution",
        "fmi3EnterInitializationMode", "fmi3ExitInitializationMode", "fmi3DoStep", "fmi3ActivateModelPartition",
        "fmi3SetTime", "fmi3SetContinuousStates", "fmi3CompletedIntegratorStep", "fmi3UpdateDiscreteStates",
        "fmi3GetFloat64", "fmi3SetFloat64", "fmi3GetFMUState", "fmi3SetFMUState", "fmi3SerializeFMUState",
        "fmi3DeserializeFMUState", "fmi3Terminate", "fmi3Reset", "fmi3FreeInstance"}


def run_fuzzer(fmu3_dir, *args, trace=None, timeout=300):
    cmd = [sys.executable, "-m", "support.fuzz", "--fmi-version", "3", "--fmu-dir", str(fmu3_dir), *map(str, args)]
    if trace is not None:
        cmd += ["--trace", str(trace)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO_ROOT, env=python_env())


@pytest.fixture(scope="module")
def fuzz_run(tmp_path_factory, fmu3_dir):
    """``fuzz_run(seed)``: the fuzzer's (process, trace file) for that seed, run once per module."""
    runs = {}

    def run(seed):
        if seed not in runs:
            trace = tmp_path_factory.mktemp(f"fuzz3-{seed}") / "trace.txt"
            runs[seed] = run_fuzzer(fmu3_dir, "--seed", seed, "--calls", CALLS, trace=trace), trace
        return runs[seed]

    return run


def summary_of(p, trace) -> dict:
    if p.returncode < 0 or not p.stdout.strip().startswith("{"):
        tail = trace.read_text().splitlines()[-30:] if trace.exists() else []
        pytest.fail(f"the fuzzer crashed or failed: {describe_exit(p)}\nlast calls:\n" + "\n".join(tail))
    return json.loads(p.stdout)


@pytest.mark.parametrize("seed", SEEDS)
def test_random_fmi3_call_sequences(seed, fuzz_run):
    p, trace = fuzz_run(seed)
    s = summary_of(p, trace)
    assert s["violation_count"] == 0, json.dumps(s["violations"][:5], indent=1)
    assert p.returncode == 0, describe_exit(p)
    assert s["calls"] >= CALLS and set(s["statuses"]) <= {"OK", "Warning", "Discard", "Error"}, s["statuses"]
    reached = {st for st, n in s["calls_by_state"].items() if n}
    assert {INST3, INIT3, STEP3, EVENT3, CT3, CAM3, TERM3, ERR3} <= reached, s["calls_by_state"]
    assert CORE <= set(s["by_function"]), CORE - set(s["by_function"])
    assert s["rejections_checked_unchanged"] > 0


BROKEN = textwrap.dedent("""
    import ctypes, json, sys
    from support import fuzz3 as mod
    how, fmu_dir = sys.argv[1], sys.argv[2]
    f = mod.Fuzzer3(5, fmu_dir, mod.f3.ALL_FMUS3)
    for lib in f.libs:
        real = dict(lib.fn)
        if how == "accepts-anything":          # SetFloat64 never refuses (NaN, outputs, wrong state)
            lib.fn["fmi3SetFloat64"] = lambda c, vr, nvr, v, n: 0
        elif how == "nan-output":              # GetFloat64 hands out NaN with OK
            def get(c, vr, nvr, v, n, real=real["fmi3GetFloat64"]):
                st = real(c, vr, nvr, v, n)
                if st == 0 and n and v is not None:
                    ctypes.cast(v, ctypes.POINTER(ctypes.c_double))[0] = float("nan")
                return st
            lib.fn["fmi3GetFloat64"] = get
        elif how == "fatal":                   # DoStep returns fmi3Fatal
            lib.fn["fmi3DoStep"] = lambda *args: 4
        elif how == "silent-error":            # Terminate fails without a word
            lib.fn["fmi3Terminate"] = lambda c: 3
    f.run(calls=2500)
    print(json.dumps(sorted({v["what"] for v in f.violations})))
""")


@pytest.mark.parametrize("how,expected", [
    ("accepts-anything", "fmi3SetFloat64 accepted"),
    ("nan-output", "non-finite value with OK"),
    ("fatal", "invalid status"),
    ("silent-error", "without a logged message"),
])
def test_the_oracle_catches_a_broken_fmu(how, expected, fmu3_dir):
    """The properties can fail: the fuzzer run against deliberately broken function pointers."""
    p = subprocess.run([sys.executable, "-c", BROKEN, how, str(fmu3_dir)], capture_output=True, text=True,
                       timeout=300, cwd=REPO_ROOT, env=python_env())
    assert p.returncode == 0, describe_exit(p)
    found = json.loads(p.stdout.strip().splitlines()[-1])
    assert any(expected in w for w in found), f"{how}: the oracle reported {found}"


def test_report_has_every_seed(fuzz_run):
    """target/fmi-conformance/fmi3_fuzz.json: the figures of each seed's run, written as read back."""
    figures = {seed: {k: summary_of(*fuzz_run(seed))[k] for k in FIGURES} for seed in SEEDS}
    path = write_report("fmi3_fuzz", figures)
    assert json.loads(path.read_text()) == {str(seed): f for seed, f in figures.items()}
