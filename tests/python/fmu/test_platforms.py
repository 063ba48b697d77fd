"""The core of the FMI conformance suite on every platform an FMU ships for: linux64 natively,
win64 under wine64, aarch64-linux under qemu-aarch64 (the `cross` fixture starts wine once per
session). The binaries are the ones inside target/fmu/*.fmu (binaries/<platform>/<id>.so|.dll);
the driver is the C harness tests/harness/lifecycle.c, built here once per session for each
platform into target/harness/<platform>/ (gcc, x86_64-w64-mingw32-gcc -static,
aarch64-linux-gnu-gcc; all with -ffp-contract=off).

- harness: each build runs on its platform; the win64 .exe imports only KERNEL32.dll and
  msvcrt.dll (no mingw runtime DLL), the aarch64 one is an AArch64 ELF.
- state-machine cells (harness mode `cells`): every probe of test_state_machine.py in every
  state (instantiated, initializationMode, stepComplete, terminated, error entered from each),
  on a fresh instance each. linux64 is judged against the spec's table (FMI 2.0.5, 4.2.4;
  SPEC_ALLOWED, with the per-variable restrictions of test_state_machine.probes): allowed -> the
  documented status (OK, Discard for the status kinds the FMU cannot provide, Error for the
  functions declared unsupported) and no error logged; not allowed -> fmi2Error with a logged
  reason. win64 and aarch64-linux must give exactly linux64's table (statuses and error counts).
- hostile inputs (harness mode `lifecycle`: NaN input, wrong time, negative step, NULL and
  unknown value references, unsupported functions, calls in the wrong state, each followed by a
  restore from a state taken in Error, status functions, reset and rerun, a second instance,
  failing instantiations): passes on all three, with the same message counts as linux64.
- state transfer (harness modes `save-state` / `restore-state`): inputs computed with +,-,*,/
  only (the same bits everywhere), SAVE_STEPS steps of H, the FMU state serialized to a file on
  linux64, CONTINUE_STEPS more steps. The file restored on linux64, win64 and aarch64-linux into a
  fresh instance (fmi2LastSuccessfulTime bitwise t_N, serializes back to the same bytes) continues
  bit for bit like the saver itself. And saving on win64 / aarch64-linux gives the same state
  bytes and continuation as on linux64 (the N steps before the save are bitwise too). For the four
  FMUs, and OftcController under law 2 (sampled-data law, fmi2SetInteger before initialization).

A missing tool (wine64, qemu-aarch64, a cross compiler) or a missing binary in an .fmu fails,
never skips. Figures: target/fmi-conformance/platforms.json.
"""

from __future__ import annotations

import json
import re
import shutil
import subprocess
import time
import zipfile

import pytest

from support.harness import ERR, ERROR, INIT, INST, MODELS, REPO_ROOT, SC, TERM, library, write_report

HARNESS_SRC = REPO_ROOT / "tests" / "harness" / "lifecycle.c"
BUILD_DIR = REPO_ROOT / "target" / "harness"
PLATFORM_NAMES = ["linux64", "win64", "aarch64-linux"]
CROSS = ["win64", "aarch64-linux"]
# what the harness links: dlopen (and sin, in the lifecycle mode) on Linux; the Windows .exe
# statically (libgcc, the mingw runtime's startup code), so that it needs no mingw DLL under wine
LDFLAGS = {"linux64": ["-ldl", "-lm"], "win64": ["-static"], "aarch64-linux": ["-ldl", "-lm"]}
EXE_SUFFIX = {"linux64": "", "win64": ".exe", "aarch64-linux": ""}
HARNESS_IMPORTS = {"kernel32.dll", "msvcrt.dll"}  # the win64 harness (lower case)

H = 1e-3
LIFECYCLE_STEPS = 200
SAVE_STEPS, CONTINUE_STEPS = 100, 200
STATE_NAMES = {"instantiated": INST, "initializationMode": INIT, "stepComplete": SC, "terminated": TERM}
SECONDS: dict = {}  # what the harness runs took, by mode and platform (for the report)


def timed(key: str):
    class T:
        def __enter__(self):
            self.t0 = time.perf_counter()

        def __exit__(self, *exc):
            SECONDS[key] = round(SECONDS.get(key, 0.0) + time.perf_counter() - self.t0, 3)

    return T()


def need(tool: str) -> str:
    path = shutil.which(tool)
    if path is None:
        pytest.fail(f"{tool} is needed for the cross-platform tests: run tools/system-deps", pytrace=False)
    return path


# --- the harness, once per platform --------------------------------------------------------------
@pytest.fixture(scope="session")
def harness(cross):
    """{platform: executable}: tests/harness/lifecycle.c built for each platform."""
    out = {}
    with timed("build harness"):
        for platform in PLATFORM_NAMES:
            directory = BUILD_DIR / platform
            directory.mkdir(parents=True, exist_ok=True)
            exe = directory / f"lifecycle{EXE_SUFFIX[platform]}"
            cmd = [need(cross.CC[platform]), *cross.CFLAGS, "-Wall", "-Wextra", "-Werror", "-o", str(exe),
                   str(HARNESS_SRC), *LDFLAGS[platform]]
            p = subprocess.run(cmd, capture_output=True, text=True)
            assert p.returncode == 0, f"building the {platform} harness failed:\n{' '.join(cmd)}\n{p.stderr}"
            out[platform] = exe
    return out


def pe_imports(path) -> set[str]:
    dump = subprocess.run([need("x86_64-w64-mingw32-objdump"), "-p", str(path)], capture_output=True, text=True,
                          check=True).stdout
    return set(re.findall(r"DLL Name: (\S+)", dump))


@pytest.mark.parametrize("platform", PLATFORM_NAMES)
def test_harness_is_built_for_its_platform(harness, platform):
    exe = harness[platform]
    if platform == "win64":
        imports = pe_imports(exe)
        assert imports and {d.lower() for d in imports} <= HARNESS_IMPORTS, (
            f"the win64 harness imports {sorted(imports)}: more than {sorted(HARNESS_IMPORTS)} (link it -static)")
    else:
        header = subprocess.run([need("readelf"), "-h", str(exe)], capture_output=True, text=True, check=True).stdout
        machine = re.search(r"Machine:\s+(.+)", header).group(1)
        assert machine == {"linux64": "Advanced Micro Devices X86-64", "aarch64-linux": "AArch64"}[platform], machine


# --- the binaries from the .fmu files ------------------------------------------------------------
@pytest.fixture(scope="session")
def binaries(fmu_dir, cross, tmp_path_factory):
    """{(model, platform): path} of binaries/<platform>/<id><suffix> extracted from each .fmu."""
    root = tmp_path_factory.mktemp("binaries")
    out, missing = {}, []
    for model in MODELS:
        with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as z:
            names = set(z.namelist())
            for platform in PLATFORM_NAMES:
                member = f"binaries/{platform}/{model}{cross.PLATFORMS[platform][1]}"
                if member not in names:
                    missing.append(f"{model}.fmu: {member}")
                    continue
                z.extract(member, root / model)
                out[model, platform] = root / model / member
    if missing:
        pytest.fail("binaries missing from the FMUs (tools/package builds all three platforms):\n"
                    + "\n".join(missing), pytrace=False)
    return out


def vrs(variables) -> str:
    return ",".join(str(v.vr) for v in variables) or "none"


def model_args(model) -> list[str]:
    """--inputs/--outputs and the variables the cells mode probes, from the model description."""
    lib = library(model)
    args = ["--inputs", vrs(lib.inputs), "--outputs", vrs(lib.outputs), "--fixed", str(lib.fixed[0].vr)]
    if lib.tunable:
        args += ["--tunable", str(lib.tunable[0].vr)]
    if lib.booleans:
        args += ["--boolean", str(lib.booleans[0].vr)]
    return args


def run_harness(cross, harness, binaries, model, platform, mode, *extra, files=()):
    """Runs the harness on `platform`; returns its JSON line (asserting exit 0). `files`: paths
    passed as (option, path) pairs, translated for the platform (Z:\\ under wine)."""
    lib = library(model)
    path_args = [a for option, path in files for a in (option, cross.host_path(platform, path))]
    args = [cross.host_path(platform, binaries[model, platform]), lib.guid, mode, *model_args(model), *extra,
            *path_args]
    with timed(f"{mode} {platform}"):
        p = cross.run(platform, harness[platform], *args, timeout=300)
    assert p.returncode == 0, (f"{model} on {platform}, mode {mode}: exit {p.returncode}\n"
                               f"{' '.join(cross.command(platform, harness[platform], *args))}\n"
                               f"stdout:\n{p.stdout[-2000:]}\nstderr:\n{p.stderr[-4000:]}")
    lines = [line for line in p.stdout.splitlines() if line.startswith("{")]
    assert lines, f"{model} on {platform}: no JSON line in\n{p.stdout[-2000:]}"
    return json.loads(lines[-1])


# --- state-machine cells ---------------------------------------------------------------------------
_CELLS: dict = {}


@pytest.fixture(scope="session")
def cells(cross, harness, binaries):
    def get(model, platform):
        if (model, platform) not in _CELLS:
            _CELLS[model, platform] = run_harness(cross, harness, binaries, model, platform, "cells")
        return _CELLS[model, platform]

    return get


def expected_cell(probe, state: str) -> tuple[int, bool]:
    """(status, whether an error is logged) the spec's table gives `probe` in `state`."""
    if state in probe.allowed:
        return probe.status, probe.status == ERROR  # an unsupported function says why
    return ERROR, True


def compare_cells(result: dict, model) -> tuple[dict, list[str]]:
    """The harness's cells against the spec's table: (allowed/refused counts, problems)."""
    from test_state_machine import probes  # the probes and their allowed states (SPEC_ALLOWED)

    python_probes = {p.label: p for p in probes(library(model))}
    assert result["probes"] == {label: p.function for label, p in python_probes.items()}, (
        "the harness's probes differ from test_state_machine.probes")
    expected_states = list(STATE_NAMES) + [f"error-from-{s}" for s in STATE_NAMES]
    assert list(result["cells"]) == expected_states
    problems, counts = [], {"allowed": 0, "refused": 0}
    for state_key, row in result["cells"].items():
        state = ERR if state_key.startswith("error-from-") else STATE_NAMES[state_key]
        for label, (status, errors_logged) in row.items():
            probe = python_probes[label]
            want_status, want_logged = expected_cell(probe, state)
            counts["allowed" if state in probe.allowed else "refused"] += 1
            if status != want_status or bool(errors_logged) != want_logged:
                problems.append(f"{label} in {state_key}: status {status}, {errors_logged} errors logged; "
                                f"expected status {want_status}, {'an' if want_logged else 'no'} error logged")
    return counts, problems


@pytest.mark.parametrize("model", MODELS)
def test_cells_follow_the_spec_table_on_linux64(cells, model):
    counts, problems = compare_cells(cells(model, "linux64"), model)
    assert counts["allowed"] and counts["refused"]
    assert not problems, "\n".join(problems)


@pytest.mark.parametrize("platform", CROSS)
@pytest.mark.parametrize("model", MODELS)
def test_cells_identical_to_linux64(cells, model, platform):
    reference, result = cells(model, "linux64"), cells(model, platform)
    assert result["probes"] == reference["probes"]
    differences = [f"{state} {label}: {platform} {result['cells'][state].get(label)}, linux64 {value}"
                   for state, row in reference["cells"].items() for label, value in row.items()
                   if result["cells"][state].get(label) != value]
    assert not differences, "\n".join(differences)
    assert result["cells"] == reference["cells"]


# --- hostile inputs ----------------------------------------------------------------------------------
_LIFECYCLE: dict = {}


@pytest.fixture(scope="session")
def lifecycle(cross, harness, binaries):
    def get(model, platform):
        if (model, platform) not in _LIFECYCLE:
            _LIFECYCLE[model, platform] = run_harness(cross, harness, binaries, model, platform, "lifecycle",
                                                      "--steps", str(LIFECYCLE_STEPS))
        return _LIFECYCLE[model, platform]

    return get


@pytest.mark.parametrize("platform", PLATFORM_NAMES)
@pytest.mark.parametrize("model", MODELS)
def test_hostile_inputs_lifecycle(lifecycle, model, platform):
    s = lifecycle(model, platform)
    lib = library(model)
    assert s["error_messages"] > 0, "the rejected calls of the life cycle logged nothing"
    assert s["inputs"] == len(lib.inputs)
    assert s["skipped_cases"] == (0 if lib.inputs else 1), s  # NaN input: only without inputs
    ref = lifecycle(model, "linux64")
    assert (s["messages"], s["error_messages"]) == (ref["messages"], ref["error_messages"]), (
        f"{platform} logged {s['messages']} messages ({s['error_messages']} errors), "
        f"linux64 {ref['messages']} ({ref['error_messages']})")


# --- state transfer across platforms --------------------------------------------------------------
# (id, model, extra harness options)
TRANSFERS = [(m, m, ()) for m in MODELS] + [("OftcController-law2", "OftcController", ("law", 2))]


def transfer_args(model, integer) -> list[str]:
    args = ["--steps", str(SAVE_STEPS), "--continue", str(CONTINUE_STEPS), "--h", repr(H)]
    if integer:
        name, value = integer
        var = library(model).by_name[name]
        assert var.type == "Integer", var
        args += ["--int", f"{var.vr}={value}"]
    return args


_SAVED: dict = {}


@pytest.fixture(scope="session")
def saved(cross, harness, binaries, tmp_path_factory):
    """save(case id, platform) -> (state bytes, continuation rows, JSON line) of a save there."""
    root = tmp_path_factory.mktemp("states")

    def save(case, platform):
        if (case, platform) not in _SAVED:
            _, model, integer = next(t for t in TRANSFERS if t[0] == case)
            state, out = root / f"{case}-{platform}.state", root / f"{case}-{platform}.save.txt"
            s = run_harness(cross, harness, binaries, model, platform, "save-state", *transfer_args(model, integer),
                            files=[("--state", state), ("--out", out)])
            rows = out.read_text().splitlines()
            assert len(rows) == CONTINUE_STEPS + 1 and all(rows), f"{out}: {len(rows)} rows"
            _SAVED[case, platform] = (state.read_bytes(), rows, s, state)
        return _SAVED[case, platform]

    return save


def first_row_difference(a: list[str], b: list[str]) -> str:
    for k, (x, y) in enumerate(zip(a, b)):
        if x != y:
            return f"row {k} (0 = at the save): {x} vs {y}"
    return f"{len(a)} vs {len(b)} rows"


@pytest.mark.parametrize("platform", PLATFORM_NAMES)
@pytest.mark.parametrize("case", [t[0] for t in TRANSFERS])
def test_state_saved_on_linux64_continues_bitwise(cross, harness, binaries, saved, tmp_path, case, platform):
    state_bytes, reference, saver, state_file = saved(case, "linux64")
    _, model, integer = next(t for t in TRANSFERS if t[0] == case)
    out = tmp_path / "restore.txt"
    s = run_harness(cross, harness, binaries, model, platform, "restore-state", *transfer_args(model, integer),
                    files=[("--state", state_file), ("--out", out)])
    assert s["state_bytes"] == len(state_bytes) and s["t_saved"] == saver["t_saved"], s
    assert s["reserialized_identical"] is True, "the restored state serializes to other bytes"
    rows = out.read_text().splitlines()
    assert rows == reference, f"{case} restored on {platform}: {first_row_difference(rows, reference)}"


@pytest.mark.parametrize("platform", CROSS)
@pytest.mark.parametrize("case", [t[0] for t in TRANSFERS])
def test_state_saved_elsewhere_is_linux64s(saved, case, platform):
    """The whole run before the save is bitwise too: the same state bytes and continuation."""
    ref_bytes, ref_rows, _, _ = saved(case, "linux64")
    got_bytes, got_rows, _, _ = saved(case, platform)
    assert got_rows == ref_rows, f"{case} saved on {platform}: {first_row_difference(got_rows, ref_rows)}"
    offset = next((i for i, (a, b) in enumerate(zip(got_bytes, ref_bytes)) if a != b),
                  min(len(got_bytes), len(ref_bytes)))
    assert got_bytes == ref_bytes, f"{case}: state bytes saved on {platform} differ from linux64's at offset {offset}"


def test_report_has_every_model_and_platform(cells, saved):
    """target/fmi-conformance/platforms.json: the cells per model, the saved states per platform, and
    what the harness runs took."""
    figures = {"cells": {model: compare_cells(cells(model, "linux64"), model)[0] for model in MODELS},
               "saved_states": {f"{case}/{platform}": {"state_bytes": len(saved(case, platform)[0]),
                                                        "rows": len(saved(case, platform)[1])}
                                for case, _, _ in TRANSFERS for platform in PLATFORM_NAMES}}
    figures["seconds"] = dict(SECONDS)
    write_report("platforms", figures)
    sizes = {case: {figures["saved_states"][f"{case}/{p}"]["state_bytes"] for p in PLATFORM_NAMES}
             for case, _, _ in TRANSFERS}
    assert all(len(s) == 1 for s in sizes.values()), f"state sizes differ between platforms: {sizes}"
    assert {"cells linux64", "save-state win64", "save-state aarch64-linux"} <= set(SECONDS), SECONDS
