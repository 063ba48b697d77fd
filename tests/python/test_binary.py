"""The shared libraries inside the .fmu files, as a loader sees them: exactly the 34 FMI 2.0
Co-Simulation functions exported, nothing else, and no glibc newer than the README states
(so that a build machine upgrade cannot silently raise what users' machines need)."""

import re
import shutil
import subprocess
import zipfile

import pytest

from conftest import FMU_DIR, MODELS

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
# The README's "Platform" line: linux64 binaries built against the glibc 2.17 baseline
# (manylinux2014) by tools/package, so they load on RHEL 7/8, Debian 10+, Ubuntu 18.04+.
MAX_GLIBC = (2, 17)
ALLOWED_NEEDED = {"libc.so.6", "libm.so.6", "libdl.so.2", "libpthread.so.0", "libgcc_s.so.1", "ld-linux-x86-64.so.2"}


def tool(name):
    path = shutil.which(name)
    if path is None:
        pytest.fail(f"{name} (Debian package binutils) is needed: apt-get install binutils", pytrace=False)
    return path


@pytest.fixture(scope="module", params=MODELS)
def shared_library(request, tmp_path_factory):
    model = request.param
    out = tmp_path_factory.mktemp(model)
    with zipfile.ZipFile(FMU_DIR / f"{model}.fmu") as z:
        member = f"binaries/linux64/{model}.so"
        z.extract(member, out)
    return out / member


def test_exports_exactly_the_fmi2_cs_functions(shared_library):
    listing = subprocess.run([tool("nm"), "-D", "--defined-only", str(shared_library)],
                             capture_output=True, text=True, check=True).stdout
    exported = {line.split()[-1] for line in listing.splitlines() if line.split()[1:2] in (["T"], ["W"], ["D"], ["B"])}
    assert len(FMI2_CS_FUNCTIONS) == 34 and len(FMI2_ME_FUNCTIONS) == 10
    expected = FMI2_CS_FUNCTIONS | (FMI2_ME_FUNCTIONS if shared_library.stem in DUAL_INTERFACE else set())
    assert len(expected) == (44 if shared_library.stem in DUAL_INTERFACE else 34)
    assert exported == expected, f"extra {sorted(exported - expected)}, missing {sorted(expected - exported)}"


def test_needs_no_newer_glibc_than_documented(shared_library):
    dump = subprocess.run([tool("objdump"), "-T", str(shared_library)], capture_output=True, text=True, check=True).stdout
    versions = {tuple(int(x) for x in v.split(".")) for v in re.findall(r"GLIBC_(\d+(?:\.\d+)+)", dump)}
    assert versions, "no glibc symbol versions found"
    newest = max(versions)
    assert newest <= MAX_GLIBC, f"{shared_library.name} needs glibc {'.'.join(map(str, newest))} > documented {MAX_GLIBC}"
    needed = subprocess.run([tool("objdump"), "-p", str(shared_library)], capture_output=True, text=True, check=True).stdout
    libs = set(re.findall(r"NEEDED\s+(\S+)", needed))
    assert libs <= ALLOWED_NEEDED, libs
