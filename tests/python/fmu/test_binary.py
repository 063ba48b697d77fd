"""The shared libraries inside the .fmu files, as each platform's loader sees them, one binary per
platform folder: binaries/linux64/<id>.so (x86-64, glibc 2.17), binaries/win64/<id>.dll
(x86_64-pc-windows-gnu) and binaries/aarch64-linux/<id>.so (glibc 2.17).

- every binary: built for its platform's CPU (ELF machine / PE format), and exports exactly the
  34 FMI 2.0 Co-Simulation functions (44 with Model Exchange for TwoLinkArm) and the 75 FMI 3.0
  functions (the same binary serves target/fmu3), nothing else (the DLL: no export without a name
  either);
- the two Linux ones: no glibc symbol version newer than the README states, and only libc, libm,
  libdl, libpthread, ld-linux (and libgcc_s on x86-64) as NEEDED libraries, so that a build
  machine upgrade cannot silently raise what users' machines need;
- the DLL: imports only Windows system DLLs (an explicit list: no mingw runtime, libgcc or
  winpthread DLL, which a Windows machine does not have);
- and each check rejects a binary built here to break it (an extra export, a newer glibc symbol,
  another library, a non-system DLL), so none of them can pass vacuously.

Tools: binutils (nm, objdump, readelf), aarch64-linux-gnu-{nm,objdump,gcc} (gcc-aarch64-linux-gnu)
and x86_64-w64-mingw32-{objdump,gcc} (gcc-mingw-w64-x86-64), installed by tools/system-deps.
"""

import re
import shutil
import subprocess
import zipfile

import pytest

from armfmu.paths import DEFAULT_FMU_DIR as FMU_DIR
from armfmu.paths import MODELS

FMI2_CS_FUNCTIONS = {
    # 25 common functions
    "fmi2GetTypesPlatform", "fmi2GetVersion", "fmi2SetDebugLogging", "fmi2Instantiate", "fmi2FreeInstance",
    "fmi2SetupExperiment", "fmi2EnterInitializationMode", "fmi2ExitInitializationMode", "fmi2Terminate",
    "fmi2Reset", "fmi2GetReal", "fmi2GetInteger", "fmi2GetBoolean", "fmi2GetString", "fmi2SetReal",
    "fmi2SetInteger", "fmi2SetBoolean", "fmi2SetString", "fmi2GetFMUstate", "fmi2SetFMUstate",
    "fmi2FreeFMUstate", "fmi2SerializedFMUstateSize", "fmi2SerializeFMUstate", "fmi2DeSerializeFMUstate",
    "fmi2GetDirectionalDerivative",
    # 9 co-simulation functions
    "fmi2SetRealInputDerivatives", "fmi2GetRealOutputDerivatives", "fmi2DoStep", "fmi2CancelStep",
    "fmi2GetStatus", "fmi2GetRealStatus", "fmi2GetIntegerStatus", "fmi2GetBooleanStatus", "fmi2GetStringStatus",
}
FMI2_ME_FUNCTIONS = {
    "fmi2EnterEventMode", "fmi2NewDiscreteStates", "fmi2EnterContinuousTimeMode", "fmi2CompletedIntegratorStep",
    "fmi2SetTime", "fmi2SetContinuousStates", "fmi2GetDerivatives", "fmi2GetEventIndicators",
    "fmi2GetContinuousStates", "fmi2GetNominalsOfContinuousStates",
}
# TwoLinkArm has both interfaces (44 functions); the controllers are Co-Simulation only (34).
DUAL_INTERFACE = {"TwoLinkArm"}
PLATFORMS = ["linux64", "win64", "aarch64-linux"]
SUFFIX = {"linux64": ".so", "win64": ".dll", "aarch64-linux": ".so"}
ELF_PLATFORMS = ["linux64", "aarch64-linux"]
# binutils for each platform's object format (Debian's plain binutils reads x86 ELF and PE only)
NM = {"linux64": "nm", "aarch64-linux": "aarch64-linux-gnu-nm"}
OBJDUMP = {"linux64": "objdump", "aarch64-linux": "aarch64-linux-gnu-objdump", "win64": "x86_64-w64-mingw32-objdump"}
CC = {"linux64": "gcc", "aarch64-linux": "aarch64-linux-gnu-gcc", "win64": "x86_64-w64-mingw32-gcc"}
PACKAGE = {"nm": "binutils", "objdump": "binutils", "readelf": "binutils", "gcc": "gcc",
           "aarch64-linux-gnu-nm": "binutils-aarch64-linux-gnu",
           "aarch64-linux-gnu-objdump": "binutils-aarch64-linux-gnu",
           "aarch64-linux-gnu-gcc": "gcc-aarch64-linux-gnu", "x86_64-w64-mingw32-objdump": "binutils-mingw-w64-x86-64",
           "x86_64-w64-mingw32-gcc": "gcc-mingw-w64-x86-64"}
MACHINE = {"linux64": "Advanced Micro Devices X86-64", "aarch64-linux": "AArch64"}  # readelf -h
PE_FORMAT = "pei-x86-64"  # objdump -f of an x86-64 DLL
# The README's "Platform" table: the Linux binaries are built against the glibc 2.17 baseline
# (manylinux2014) by tools/package, so they load on RHEL 7/8, Debian 10+, Ubuntu 18.04+.
MAX_GLIBC = {"linux64": (2, 17), "aarch64-linux": (2, 17)}
ALLOWED_NEEDED = {
    "linux64": {"libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0", "libgcc_s.so.1", "ld-linux-x86-64.so.2"},
    "aarch64-linux": {"libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0", "ld-linux-aarch64.so.1"},
}
# Windows system DLLs a win64 binary may import (compared case-insensitively, as Windows does):
# what the x86_64-pc-windows-gnu std needs with libgcc_eh and winpthread linked statically.
WINDOWS_SYSTEM_DLLS = {"kernel32.dll", "msvcrt.dll", "ntdll.dll", "api-ms-win-core-synch-l1-2-0.dll"}


def tool(name):
    path = shutil.which(name)
    if path is None:
        pytest.fail(f"{name} (Debian package {PACKAGE.get(name, 'binutils')}) is needed: run tools/system-deps "
                    f"or apt-get install {PACKAGE.get(name, 'binutils')}", pytrace=False)
    return path


def output(*cmd) -> str:
    return subprocess.run([tool(cmd[0]), *map(str, cmd[1:])], capture_output=True, text=True, check=True).stdout


def extract(model, platform, out):
    member = f"binaries/{platform}/{model}{SUFFIX[platform]}"
    with zipfile.ZipFile(FMU_DIR / f"{model}.fmu") as z:
        if member not in z.namelist():
            pytest.fail(f"{model}.fmu has no {member} (tools/package builds all three platforms)", pytrace=False)
        z.extract(member, out)
    return out / member


@pytest.fixture(scope="module", params=[(m, p) for m in MODELS for p in PLATFORMS], ids=lambda mp: "-".join(mp))
def binary(request, tmp_path_factory):
    model, platform = request.param
    return model, platform, extract(model, platform, tmp_path_factory.mktemp(f"{model}-{platform}"))


@pytest.fixture(scope="module", params=[(m, p) for m in MODELS for p in ELF_PLATFORMS], ids=lambda mp: "-".join(mp))
def shared_library(request, tmp_path_factory):
    model, platform = request.param
    return platform, extract(model, platform, tmp_path_factory.mktemp(f"{model}-{platform}-elf"))


@pytest.fixture(scope="module", params=MODELS)
def dll(request, tmp_path_factory):
    return extract(request.param, "win64", tmp_path_factory.mktemp(f"{request.param}-win64-pe"))


# --- what each platform's tools say ---------------------------------------------------------------------
def exports(path, platform) -> set[str]:
    if platform == "win64":
        dump = output(OBJDUMP["win64"], "-p", path)
        table = dump.split("[Ordinal/Name Pointer] Table\n", 1)[1].split("\n\n", 1)[0] if (
            "[Ordinal/Name Pointer] Table\n" in dump) else ""
        names = set(re.findall(r"^\s*\[\s*\d+\]\s+(\S+)\s*$", table, re.M))
        addresses = re.search(r"Export Address Table\s+([0-9a-fA-F]+)\n", dump)
        if addresses and int(addresses.group(1), 16) != len(names):  # an export without a name
            names.add(f"<{int(addresses.group(1), 16) - len(names)} exports by ordinal only>")
        return names
    listing = output(NM[platform], "-D", "--defined-only", path)
    return {line.split()[-1] for line in listing.splitlines() if line.split()[1:2] in (["T"], ["W"], ["D"], ["B"])}


def export_problems(exported: set[str], model: str) -> list[str]:
    """Against the FMI 2.0 names listed here (the Model Exchange ones for the arm only) and the 75 of
    fmi3Functions.h as fmpy declares them (every FMI 3.0 binary exports all of them)."""
    from armfmu.fmi3 import PROTOTYPES3

    fmi2 = FMI2_CS_FUNCTIONS | (FMI2_ME_FUNCTIONS if model in DUAL_INTERFACE else set())
    assert len(fmi2) == (44 if model in DUAL_INTERFACE else 34) and len(PROTOTYPES3) == 75
    expected = fmi2 | set(PROTOTYPES3)
    extra, missing = sorted(exported - expected), sorted(expected - exported)
    return ([f"extra exports {extra}"] if extra else []) + ([f"missing exports {missing}"] if missing else [])


def glibc_versions(path, platform) -> set[tuple[int, ...]]:
    dump = output(OBJDUMP[platform], "-T", path)
    return {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_(\d+(?:\.\d+)+)", dump)}


def needed(path, platform) -> set[str]:
    return set(re.findall(r"NEEDED\s+(\S+)", output(OBJDUMP[platform], "-p", path)))


def elf_problems(path, platform) -> list[str]:
    problems = []
    versions = glibc_versions(path, platform)
    if not versions:
        problems.append("no glibc symbol versions found")
    elif max(versions) > MAX_GLIBC[platform]:
        newer = sorted(".".join(map(str, v)) for v in versions if v > MAX_GLIBC[platform])
        problems.append(f"needs glibc {newer} > documented {'.'.join(map(str, MAX_GLIBC[platform]))}")
    libs = needed(path, platform)
    if not libs or not libs <= ALLOWED_NEEDED[platform]:
        problems.append(f"NEEDED {sorted(libs)}: not within {sorted(ALLOWED_NEEDED[platform])}")
    return problems


def dll_imports(path) -> set[str]:
    return set(re.findall(r"DLL Name: (\S+)", output(OBJDUMP["win64"], "-p", path)))


def dll_problems(path) -> list[str]:
    imports = dll_imports(path)
    others = sorted(d for d in imports if d.lower() not in WINDOWS_SYSTEM_DLLS)
    if not imports:
        return ["no imports found (objdump -p listed no DLL Name)"]
    return [f"imports non-system DLLs {others} (allowed: {sorted(WINDOWS_SYSTEM_DLLS)})"] if others else []


def machine(path, platform) -> str:
    if platform == "win64":
        return re.search(r"file format (\S+)", output(OBJDUMP["win64"], "-f", path)).group(1)
    return re.search(r"Machine:\s+(.+)", output("readelf", "-h", path)).group(1).strip()


# --- the FMUs' binaries --------------------------------------------------------------------------------
def test_function_tables():
    assert len(FMI2_CS_FUNCTIONS) == 34 and len(FMI2_ME_FUNCTIONS) == 10 and not FMI2_CS_FUNCTIONS & FMI2_ME_FUNCTIONS


def test_built_for_the_platforms_cpu(binary):
    model, platform, path = binary
    assert machine(path, platform) == (PE_FORMAT if platform == "win64" else MACHINE[platform])


def test_exports_exactly_the_fmi2_and_fmi3_functions(binary):
    model, platform, path = binary
    problems = export_problems(exports(path, platform), model)
    assert not problems, f"{platform}/{path.name}: {problems}"


def test_needs_no_newer_glibc_than_documented(shared_library):
    platform, path = shared_library
    problems = elf_problems(path, platform)
    print(f"\n{platform}/{path.name}: glibc {max(glibc_versions(path, platform), default=None)}, "
          f"NEEDED {sorted(needed(path, platform))}")
    assert not problems, f"{platform}/{path.name}: {problems}"


def test_dll_imports_only_windows_system_dlls(dll):
    print(f"\nwin64/{dll.name} imports {sorted(dll_imports(dll))}")
    problems = dll_problems(dll)
    assert not problems, f"win64/{dll.name}: {problems}"


def pe_link_timestamp(path) -> int:
    """The COFF header's TimeDateStamp (0: the linker wrote no link time)."""
    import struct
    from pathlib import Path

    data = Path(path).read_bytes()
    pe = struct.unpack_from("<I", data, 0x3C)[0]
    assert data[pe:pe + 4] == b"PE\0\0", f"{path}: no PE signature"
    return struct.unpack_from("<I", data, pe + 8)[0]


def test_dll_has_no_link_timestamp(dll):
    """Two builds give the same bytes: no link time in the header (tools/package.d/mingw-gcc)."""
    assert pe_link_timestamp(dll) == 0, f"win64/{dll.name}: link timestamp {pe_link_timestamp(dll):#x}"


# --- the checks themselves can fail -------------------------------------------------------------------
BAD_SOURCE = r"""
#include <stddef.h>
#ifdef _WIN32
__declspec(dllimport) int __stdcall MessageBoxA(void *, const char *, const char *, unsigned);
__declspec(dllexport) int fmi2DoStep(void) { return MessageBoxA(NULL, "x", "y", 0); }
__declspec(dllexport) int fmi2Extra(void) { return 1; }
#else
#include <sys/random.h>
extern int other_library_function(void);
int fmi2DoStep(void) { char b[4]; return (int)getrandom(b, sizeof b, 0) + other_library_function(); }
int fmi2Extra(void) { return 1; }
#endif
"""


@pytest.mark.parametrize("platform", PLATFORMS)
def test_checks_reject_a_broken_binary(platform, tmp_path):
    """A library built here to break every rule: an extra export and 33 missing; on Linux
    getrandom (GLIBC_2.25) and a NEEDED library outside the list; on Windows USER32.dll."""
    src = tmp_path / "bad.c"
    src.write_text(BAD_SOURCE)
    cc = tool(CC[platform])
    lib = tmp_path / f"bad{SUFFIX[platform]}"
    if platform == "win64":
        cmd = [cc, "-shared", "-o", lib, src, "-luser32"]
    else:
        other = tmp_path / "libother.so"
        (tmp_path / "other.c").write_text("int other_library_function(void) { return 0; }\n")
        subprocess.run([cc, "-shared", "-fPIC", "-o", other, tmp_path / "other.c"], check=True, capture_output=True)
        cmd = [cc, "-shared", "-fPIC", "-o", lib, src, f"-L{tmp_path}", "-lother"]
    p = subprocess.run(list(map(str, cmd)), capture_output=True, text=True)
    assert p.returncode == 0, p.stderr
    problems = export_problems(exports(lib, platform), "OftcController")
    assert any("fmi2Extra" in x for x in problems) and any("missing" in x for x in problems), problems
    if platform == "win64":
        problems = dll_problems(lib)
        assert len(problems) == 1 and "USER32.dll" in problems[0], problems
        assert {"kernel32.dll", "user32.dll"} <= {d.lower() for d in dll_imports(lib)}
        assert pe_link_timestamp(lib) != 0  # plain mingw gcc writes the link time
    else:
        problems = elf_problems(lib, platform)
        assert any("2.25" in x for x in problems) and any("libother.so" in x for x in problems), problems
    assert machine(lib, platform) == (PE_FORMAT if platform == "win64" else MACHINE[platform])
