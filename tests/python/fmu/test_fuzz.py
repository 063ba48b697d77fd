"""Property-based fuzzing through the C ABI: tools/fuzz-fmi, seeded and bounded, in a subprocess
(a crash is reported with its signal and the last calls of the trace).

Properties (checked by the fuzzer's oracle, see armfmu.fuzz): no crash; every status is OK,
Warning, Discard or Error; every Error has a logged message; no non-finite output with OK; calls
the spec's table forbids, and arguments invalid on their face, return Error.

A long run: `tools/fuzz-fmi --seconds 300 --seed 42`. Figures: target/fmi-conformance/fuzz.json.
"""

from __future__ import annotations

import json
import sys
import textwrap

import pytest

from support.harness import FMU_DIR, PROTOTYPES, REPO_ROOT, describe_exit, python_env, write_report

SEEDS = [1, 2, 3]
CALLS = 3000
FIGURES = ("calls", "seconds", "instances", "statuses", "calls_by_state", "errors", "errors_with_a_logged_message",
           "violation_count", "slowest_call_s")


def run_fuzzer(*args, timeout=300, trace=None):
    import subprocess

    cmd = [sys.executable, "-m", "support.fuzz", "--fmu-dir", str(FMU_DIR), *map(str, args)]
    if trace is not None:
        cmd += ["--trace", str(trace)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO_ROOT, env=python_env())


@pytest.fixture(scope="module")
def fuzz_run(tmp_path_factory):
    """``fuzz_run(seed)``: the fuzzer's (process, trace file) for that seed, run once per module."""
    runs = {}

    def run(seed):
        if seed not in runs:
            trace = tmp_path_factory.mktemp(f"fuzz-{seed}") / "trace.txt"
            runs[seed] = run_fuzzer("--seed", seed, "--calls", CALLS, trace=trace), trace
        return runs[seed]

    return run


def summary_of(p, trace) -> dict:
    """The fuzzer's JSON summary; fails with the last calls of the trace if it crashed."""
    if p.returncode < 0 or not p.stdout.strip().startswith("{"):
        tail = trace.read_text().splitlines()[-30:] if trace.exists() else []
        pytest.fail(f"the fuzzer crashed or failed: {describe_exit(p)}\nlast calls:\n" + "\n".join(tail))
    return json.loads(p.stdout)


@pytest.mark.parametrize("seed", SEEDS)
def test_random_call_sequences(seed, fuzz_run):
    p, trace = fuzz_run(seed)
    s = summary_of(p, trace)
    assert s["violation_count"] == 0, json.dumps(s["violations"][:5], indent=1)
    assert p.returncode == 0, describe_exit(p)
    assert s["calls"] >= CALLS
    assert set(s["statuses"]) <= {"OK", "Warning", "Discard", "Error"}, s["statuses"]
    # the run reached every state and called every function (else it proves little)
    assert all(s["calls_by_state"].get(st, 0) > 0 for st in
               ("instantiated", "initializationMode", "stepComplete", "terminated", "error")), s["calls_by_state"]
    assert set(s["by_function"]) == set(PROTOTYPES), set(PROTOTYPES) - set(s["by_function"])


BROKEN = textwrap.dedent("""
    import ctypes, json, sys
    from support import fuzz as mod
    how = sys.argv[1]
    f = mod.Fuzzer(5, mod.fh.DEFAULT_FMU_DIR, mod.fh.MODELS)
    for lib in f.libs:
        real = dict(lib.fn)
        if how == "accepts-anything":          # SetReal never refuses (NaN, outputs, wrong state)
            lib.fn["fmi2SetReal"] = lambda c, vr, n, v: 0
        elif how == "nan-output":              # GetReal hands out NaN with OK
            def get(c, vr, n, v, real=real["fmi2GetReal"]):
                st = real(c, vr, n, v)
                if st == 0 and n and v is not None:
                    ctypes.cast(v, ctypes.POINTER(ctypes.c_double))[0] = float("nan")
                return st
            lib.fn["fmi2GetReal"] = get
        elif how == "fatal":                   # DoStep returns fmi2Fatal
            lib.fn["fmi2DoStep"] = lambda c, t, h, x: 4
        elif how == "silent-error":            # Terminate fails without a word
            lib.fn["fmi2Terminate"] = lambda c: 3
    f.run(calls=3000)
    print(json.dumps(sorted({v["what"] for v in f.violations})))
""")


@pytest.mark.parametrize("how,expected", [
    ("accepts-anything", "fmi2SetReal accepted"),
    ("nan-output", "non-finite value with OK"),
    ("fatal", "invalid status"),
    ("silent-error", "without a logged message"),
])
def test_the_oracle_catches_a_broken_fmu(how, expected):
    """The properties can fail: the fuzzer run against deliberately broken function pointers."""
    import subprocess

    p = subprocess.run([sys.executable, "-c", BROKEN, how], capture_output=True, text=True, timeout=300,
                       cwd=REPO_ROOT, env=python_env())
    assert p.returncode == 0, describe_exit(p)
    found = json.loads(p.stdout.strip().splitlines()[-1])
    assert any(expected in w for w in found), f"{how}: the oracle reported {found}"


def test_report_has_every_seed(fuzz_run):
    """target/fmi-conformance/fuzz.json: the figures of each seed's run, written as read back."""
    figures = {seed: {k: summary_of(*fuzz_run(seed))[k] for k in FIGURES} for seed in SEEDS}
    path = write_report("fuzz", figures)
    assert json.loads(path.read_text()) == {str(seed): f for seed, f in figures.items()}
    assert all(f["calls"] >= CALLS for f in figures.values()), figures
