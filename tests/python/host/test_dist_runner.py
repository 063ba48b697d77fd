"""The native runner `cosim` as shipped for each platform (tools/dist: target/dist/linux64/cosim,
target/dist/win64/cosim.exe, target/dist/aarch64-linux/cosim), running the SSP systems
target/ssp/{OftcArm,FidcArm}.ssp (tools/package) with each platform's FMU binaries: linux64 natively,
win64 under wine64, aarch64-linux under qemu-aarch64 (the `cross` fixture starts wine once per session).

- build: tools/dist is called once per session (incremental: about 2 s when up to date), so the suite
  works from a fresh clone;
- the paper's experiment (the SSP's DefaultExperiment, 50 us, Gauss-Seidel), `--out DIR --metrics`
  (result.json + signals.npy, read by column name with armfmu.results): over its first 2 s (40000 steps;
  emulated aarch64 runs the full 10 s in about 20 s) the three platforms write byte-identical signals and
  identical manifests (timings aside); on linux64 the full 10 s trajectory is complete (200001 rows, t = k h exactly, every value finite, q(0) = q0) and tracks (RMS
  and max |q - q_ref| over [2, 10] s within test_closed_loop.py's bounds, the same RMS as the metrics);
- the binaries: cosim.exe is an x86-64 PE without link timestamp (reproducible) that imports Windows
  system DLLs only (no mingw runtime, libgcc or winpthread DLL); the two Linux ones need at most
  GLIBC_2.17 and only libc, libm, libdl, libpthread, ld-linux.

Wine before 8.13 (Debian 12 has 8.0) lacks bcryptprimitives.dll, a Windows 10 system DLL whose
ProcessPrng Rust's std calls for HashMap keys (cosim's zip reader uses them; the FMU DLLs do not).
For such a wine the session's prefix gets a stand-in built here: ProcessPrng over advapi32's
RtlGenRandom (what real Windows provides; it only seeds hash tables, no output depends on it).

A missing tool, binary, SSP or platform binary inside an SSP fails, never skips.
Run: .venv/bin/python -m pytest tests/python/host/test_dist_runner.py -q
"""

from __future__ import annotations

import concurrent.futures
import json
import math
import re
import shutil
import struct
import subprocess
import time
import zipfile

import numpy as np
import pytest

from armfmu import results
from conftest import REPO_ROOT
from support.paper import MAX_BOUND, RMS_BOUND

DIST = REPO_ROOT / "target" / "dist"
SSP_DIR = REPO_ROOT / "target" / "ssp"
PLATFORMS = ["linux64", "win64", "aarch64-linux"]
EXE = {"linux64": "cosim", "win64": "cosim.exe", "aarch64-linux": "cosim"}
LIB_SUFFIX = {"linux64": ".so", "win64": ".dll", "aarch64-linux": ".so"}
SYSTEMS = {"oftc": "OftcArm", "fidc": "FidcArm"}
STEP, STOP = 5e-5, 10.0
ROWS = round(STOP / STEP) + 1
CROSS_STOP = 2.0  # the platforms are compared over the first 2 s; linux64 also runs the whole 10 s
CROSS_ROWS = round(CROSS_STOP / STEP) + 1
Q0 = [0.2, 0.2]
# Windows system DLLs cosim.exe may import (case-insensitive, as Windows compares them): those of
# the FMU DLLs (test_binary.py) and bcryptprimitives.dll (Windows 10+, ProcessPrng: Rust's std)
WINDOWS_SYSTEM_DLLS = {"kernel32.dll", "msvcrt.dll", "ntdll.dll", "api-ms-win-core-synch-l1-2-0.dll",
                       "bcryptprimitives.dll"}
MAX_GLIBC = (2, 17)
ALLOWED_NEEDED = {
    "linux64": {"libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0", "libgcc_s.so.1", "ld-linux-x86-64.so.2"},
    "aarch64-linux": {"libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0", "ld-linux-aarch64.so.1"},
}
OBJDUMP = {"linux64": "objdump", "aarch64-linux": "aarch64-linux-gnu-objdump", "win64": "x86_64-w64-mingw32-objdump"}
ELF_MACHINE = {"linux64": 62, "aarch64-linux": 183}  # e_machine: EM_X86_64, EM_AARCH64
REPORT = REPO_ROOT / "target" / "fmi-conformance" / "dist_runner.json"  # the figures of the session
FIGURES: dict = {}

PRNG_STAND_IN = r"""
#include <windows.h>
#define SystemFunction036 NTAPI SystemFunction036
#include <ntsecapi.h>
#undef SystemFunction036
/* bcryptprimitives.dll!ProcessPrng for wine < 8.13: fills the buffer from RtlGenRandom */
__declspec(dllexport) BOOL WINAPI ProcessPrng(PBYTE data, SIZE_T len) {
    while (len > 0) {
        ULONG n = len > 0x40000000 ? 0x40000000 : (ULONG)len;
        if (!RtlGenRandom(data, n)) return FALSE;
        data += n;
        len -= n;
    }
    return TRUE;
}
"""


def tool(name):
    path = shutil.which(name)
    if path is None:
        pytest.fail(f"{name} is needed: run tools/system-deps", pytrace=False)
    return path


def output(*cmd) -> str:
    return subprocess.run([tool(cmd[0]), *map(str, cmd[1:])], capture_output=True, text=True, check=True).stdout


# --- fixtures ------------------------------------------------------------------------------------------
@pytest.fixture(scope="session")
def dist():
    """Builds (or confirms up to date) target/dist/<platform>/cosim[.exe] with tools/dist."""
    t0 = time.perf_counter()
    proc = subprocess.run([str(REPO_ROOT / "tools" / "dist")], cwd=REPO_ROOT, capture_output=True, text=True, timeout=3600)
    assert proc.returncode == 0, f"tools/dist failed:\n{proc.stdout}\n{proc.stderr}"
    exes = {p: DIST / p / EXE[p] for p in PLATFORMS}
    for p, exe in exes.items():
        assert exe.is_file(), f"tools/dist did not write {exe}"
    FIGURES["tools/dist s"] = round(time.perf_counter() - t0, 1)
    return exes


@pytest.fixture(scope="session")
def systems():
    """target/ssp/*.ssp, each FMU inside with a binary for every platform."""
    paths = {}
    for ctl, name in SYSTEMS.items():
        path = SSP_DIR / f"{name}.ssp"
        if not path.is_file():
            pytest.fail(f"{path} is missing: run tools/package", pytrace=False)
        with zipfile.ZipFile(path) as ssp:
            for member in (n for n in ssp.namelist() if n.endswith(".fmu")):
                model = member.rsplit("/", 1)[-1][:-4]
                with ssp.open(member) as f, zipfile.ZipFile(f) as fmu:
                    names = set(fmu.namelist())
                missing = [p for p in PLATFORMS if f"binaries/{p}/{model}{LIB_SUFFIX[p]}" not in names]
                if missing:
                    pytest.fail(f"{path.name}: {member} has no binary for {', '.join(missing)} (run tools/package)",
                                pytrace=False)
        paths[ctl] = path
    return paths


@pytest.fixture(scope="session")
def windows_10(cross):
    """The session's wine prefix with bcryptprimitives.dll (a stand-in for wine < 8.13, see above)."""
    system32 = cross.WINE_PREFIX / "drive_c" / "windows" / "system32"
    assert system32.is_dir(), f"{system32}: the wine prefix was not created"
    dll = system32 / "bcryptprimitives.dll"
    if not dll.exists():  # wine >= 8.13 places its builtin's stub here at wineboot
        src = cross.WINE_PREFIX / "bcryptprimitives-stand-in.c"
        src.write_text(PRNG_STAND_IN)
        subprocess.run([tool("x86_64-w64-mingw32-gcc"), "-shared", "-O2", "-s", "-o", str(dll), str(src), "-ladvapi32"],
                       check=True, capture_output=True, text=True)
    return cross


@pytest.fixture(scope="session")
def runs(windows_10, dist, systems, tmp_path_factory):
    """Every (system, platform): cosim SYSTEM.ssp --stop 2 --out DIR --metrics --quiet, and on linux64 also
    the full 10 s as (system, "linux64 10 s"). Two at a time (the slow qemu runs first); returns
    {(ctl, platform): (signals bytes, result)}."""
    cross = windows_10
    out = tmp_path_factory.mktemp("dist-runs")

    def one(job):
        ctl, platform, stop = job
        key = platform if stop == CROSS_STOP else f"{platform} {stop:g} s"
        d = out / f"{ctl}-{key.replace(' ', '-')}"
        t0 = time.perf_counter()
        proc = cross.run(platform, dist[platform], cross.host_path(platform, systems[ctl]), "--stop", str(stop),
                         "--out", cross.host_path(platform, d), "--metrics", "--quiet", cwd=out)
        seconds = time.perf_counter() - t0
        assert proc.returncode == 0, f"{platform} cosim {systems[ctl].name}: exit {proc.returncode}\n{proc.stderr}"
        assert (d / "result.json").is_file(), f"{platform} cosim {systems[ctl].name} wrote no result\n{proc.stderr}"
        return (ctl, key), ((d / "signals.npy").read_bytes(), results.load(d)), seconds

    jobs = [(c, p, CROSS_STOP) for p in ["aarch64-linux", "win64", "linux64"] for c in SYSTEMS]
    jobs += [(c, "linux64", STOP) for c in SYSTEMS]
    found = {}
    with concurrent.futures.ThreadPoolExecutor(max_workers=2) as pool:
        for key, result, seconds in pool.map(one, jobs):
            found[key] = result
            FIGURES[f"{SYSTEMS[key[0]]} {key[1]} s"] = round(seconds, 2)
    yield found
    REPORT.parent.mkdir(parents=True, exist_ok=True)
    REPORT.write_text(json.dumps(FIGURES, indent=2) + "\n")


# --- the runs ------------------------------------------------------------------------------------------
@pytest.mark.parametrize("ctl", list(SYSTEMS))
def test_platforms_write_identical_bits(runs, ctl):
    ref, a = runs[(ctl, "linux64")]
    full = runs[(ctl, f"linux64 {STOP:g} s")][1].data  # the 2 s run is the start of the 10 s one
    assert np.array_equal(full[: CROSS_ROWS - 1].view("<u8"), a.data[:-1].view("<u8"))
    for platform in ("win64", "aarch64-linux"):
        raw, b = runs[(ctl, platform)]
        if raw != ref:
            assert a.data.shape == b.data.shape, f"{platform}: {b.data.shape} rows x columns, linux64 {a.data.shape}"
            row, col = np.argwhere(a.data.view("<u8") != b.data.view("<u8"))[0]
            pytest.fail(f"{SYSTEMS[ctl]}: {platform} differs from linux64 first at t = {a.data[row, 0]!r}, "
                        f"{a.columns[col]}: {b.data[row, col]!r} vs {a.data[row, col]!r}", pytrace=False)


@pytest.mark.parametrize("ctl", list(SYSTEMS))
def test_platforms_give_identical_manifests(runs, ctl):
    def numbers(r):
        return {k: v for k, v in r.manifest.items() if k != "timing"}

    ref = numbers(runs[(ctl, "linux64")][1])
    assert ref["steps_done"] == CROSS_ROWS - 1 and ref["status"] == "ok"
    assert ref["components"][1]["parameter_sets"] == [ctl]
    for platform in ("win64", "aarch64-linux"):
        assert numbers(runs[(ctl, platform)][1]) == ref, platform


@pytest.mark.parametrize("ctl", list(SYSTEMS))
def test_trajectory_is_complete_and_tracks(runs, ctl):
    r = runs[(ctl, f"linux64 {STOP:g} s")][1]
    a = r.data
    assert a.shape[0] == ROWS, f"{a.shape[0]} rows, expected {ROWS} (t = 0 and 200000 steps)"
    assert r.columns[0] == "t"
    np.testing.assert_array_equal(r["t"], np.arange(ROWS) * STEP)  # t = k h exactly, ends at 10.0
    assert np.isfinite(a[:-1]).all()  # the last row's inputs are NaN: no step follows
    q, q_ref = r.pair("arm.q"), r.pair("trajectory.q_ref")
    np.testing.assert_array_equal(q[0], Q0)
    e = q - q_ref
    ss = r["t"] >= 2.0 - 1e-12
    rms = np.sqrt(np.mean(np.square(e[ss]), axis=0))
    assert np.all(rms < RMS_BOUND[ctl]), f"RMS e over [2, 10] s = {rms} rad"
    assert np.all(np.max(np.abs(e[ss]), axis=0) < MAX_BOUND[ctl])
    assert r.metrics["rms_e_2_10"] == pytest.approx(rms.tolist(), rel=1e-12)
    assert all(math.isfinite(x) for x in r.metrics["rms_tau"])


# --- the binaries --------------------------------------------------------------------------------------
def test_win64_exe_imports_only_windows_system_dlls(dist):
    exe = dist["win64"]
    data = exe.read_bytes()
    pe = struct.unpack_from("<I", data, 0x3C)[0]
    assert data[:2] == b"MZ" and data[pe:pe + 4] == b"PE\0\0"
    machine, _, timestamp = struct.unpack_from("<HHI", data, pe + 4)
    assert machine == 0x8664, f"machine {machine:#x}, not x86-64"
    assert timestamp == 0, "the PE header has a link timestamp: two builds would differ (tools/package.d/mingw-gcc)"
    dump = output(OBJDUMP["win64"], "-p", exe)
    imports = {n.lower() for n in re.findall(r"DLL Name: (\S+)", dump)}
    assert "kernel32.dll" in imports, dump[:2000]  # the parse found the import table
    assert imports <= WINDOWS_SYSTEM_DLLS, f"non-system DLLs: {sorted(imports - WINDOWS_SYSTEM_DLLS)}"
    FIGURES["win64 imports"] = sorted(imports)


@pytest.mark.parametrize("platform", ["linux64", "aarch64-linux"])
def test_linux_runner_needs_glibc_2_17_at_most(dist, platform):
    exe = dist[platform]
    data = exe.read_bytes()
    assert data[:4] == b"\x7fELF" and struct.unpack_from("<H", data, 18)[0] == ELF_MACHINE[platform], platform
    versions = {tuple(map(int, v.split("."))) for v in re.findall(r"GLIBC_(\d+(?:\.\d+)+)", output(OBJDUMP[platform], "-T", exe))}
    assert versions, "no GLIBC symbol versions found (objdump -T parse?)"
    assert max(versions) <= MAX_GLIBC, f"needs GLIBC_{'.'.join(map(str, max(versions)))}"
    needed = set(re.findall(r"NEEDED\s+(\S+)", output(OBJDUMP[platform], "-p", exe)))
    assert needed and needed <= ALLOWED_NEEDED[platform], f"other libraries: {sorted(needed - ALLOWED_NEEDED[platform])}"
    FIGURES[f"{platform} max GLIBC"] = ".".join(map(str, max(versions)))
