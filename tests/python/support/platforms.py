"""Running the other platforms' binaries on this x86-64 Linux machine: win64 under wine64,
aarch64-linux under qemu-aarch64 (Debian's wine64 and qemu-user, installed by tools/system-deps),
linux64 natively. One wine prefix for the whole test session (its first start takes ~20 s),
under target/wine-prefix; the wineserver stays up until the session ends.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import tempfile
from pathlib import Path

from armfmu.paths import REPO_ROOT

# FMI 2.0 platform folder -> (Rust target triple, shared-library suffix)
PLATFORMS = {
    "linux64": ("x86_64-unknown-linux-gnu", ".so"),
    "win64": ("x86_64-pc-windows-gnu", ".dll"),
    "aarch64-linux": ("aarch64-unknown-linux-gnu", ".so"),
}
# C compiler per platform; -ffp-contract=off: gcc would fuse a*b+c into FMA on aarch64.
CC = {"linux64": "gcc", "win64": "x86_64-w64-mingw32-gcc", "aarch64-linux": "aarch64-linux-gnu-gcc"}
CFLAGS = ["-O2", "-std=c11", "-ffp-contract=off"]

WINE = Path("/usr/lib/wine/wine64")  # Debian's wine64 package installs it here, not on PATH
QEMU = "qemu-aarch64"
QEMU_SYSROOT = "/usr/aarch64-linux-gnu"
WINE_PREFIX = REPO_ROOT / "target" / "wine-prefix"


def missing_tools() -> list[str]:
    """What this machine lacks to run all three platforms (empty when everything is there)."""
    need = [WINE.name if not WINE.exists() else None, QEMU if not shutil.which(QEMU) else None]
    need += [cc for cc in CC.values() if not shutil.which(cc)]
    return [n for n in need if n]


def wine_env() -> dict[str, str]:
    return {**os.environ, "WINEPREFIX": str(WINE_PREFIX), "WINEDEBUG": "-all", "WINEDLLOVERRIDES": "mscoree,mshtml="}


def boot_wine() -> None:
    """Creates (first time) and starts the session's wine prefix, and keeps its server running."""
    WINE_PREFIX.parent.mkdir(parents=True, exist_ok=True)
    # no pipes: processes wine starts on the way (winedevice.exe, ...) inherit them and can outlive
    # wineboot, so reading a pipe to its end would wait for them (forever under a persistent server)
    subprocess.run([str(WINE), "wineboot", "--init"], env=wine_env(), check=True, stdout=subprocess.DEVNULL,
                   stderr=subprocess.DEVNULL, timeout=300)
    subprocess.Popen([str(WINE.parent / "wineserver"), "-p"], env=wine_env(),
                     stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)


def stop_wine() -> None:
    subprocess.run([str(WINE.parent / "wineserver"), "-k"], env=wine_env(), capture_output=True, timeout=60)


def host_path(platform: str, path: Path | str) -> str:
    """A path of this machine as a program of `platform` sees it (wine maps / to Z:)."""
    path = str(Path(path).resolve())
    return "Z:" + path.replace("/", "\\") if platform == "win64" else path


def command(platform: str, exe: Path | str, *args: str) -> list[str]:
    """The command line that runs a `platform` executable here."""
    if platform == "win64":
        return [str(WINE), str(exe), *args]
    if platform == "aarch64-linux":
        return [QEMU, "-L", QEMU_SYSROOT, str(exe), *args]
    return [str(exe), *args]


def run(platform: str, exe: Path | str, *args: str, timeout: float = 600, **kwargs) -> subprocess.CompletedProcess:
    """Runs it to its end; stdout and stderr as text (CRLF read as LF, as text pipes would)."""
    if platform != "win64":
        return subprocess.run(command(platform, exe, *args), capture_output=True, text=True, timeout=timeout, **kwargs)
    # Under wine, captured through files, not pipes: a wine process may start wine's system
    # processes (winedevice.exe, ...), which inherit its standard handles and stay up with the
    # session's wineserver, so a pipe would never reach end-of-file.
    with tempfile.TemporaryFile() as out, tempfile.TemporaryFile() as err:
        p = subprocess.run(command(platform, exe, *args), env=wine_env(), stdout=out, stderr=err, timeout=timeout,
                           **kwargs)
        texts = []
        for f in (out, err):
            f.seek(0)
            texts.append(f.read().decode("utf-8", "replace").replace("\r\n", "\n"))
    return subprocess.CompletedProcess(p.args, p.returncode, *texts)
