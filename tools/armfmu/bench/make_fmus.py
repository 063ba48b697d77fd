"""Builds the comparison FMUs of the benchmark (run by tools/bench, from the repo root).

- target/bench/fmu_trivial/{TwoLinkArm,OftcController,FidcController,TrajectoryGenerator}.fmu: fmpy's floor.
  Each holds the modelDescription.xml of our real FMU (same names, value references, GUID)
  and, as binaries/linux64/<id>.so, the trivial library of tools/bench.d/trivial_fmu (its
  calls only copy values), so the fmpy master makes exactly the same calls as with ours.
- target/bench/ssp_trivial/{OftcArm,FidcArm}.ssp: the packages of target/ssp with every FMU under
  resources/ replaced by its trivial one (the same .ssd, connections and parameter sets): the floor
  of the importers that take an SSP (armfmu.bench.importers).
- target/bench/fmu_pythonfmu/OftcController.fmu: the OFTC + observer of
  tools/bench.d/pythonfmu_oftc/OftcController.py built with `pythonfmu build` (offline),
  next to copies of our TwoLinkArm.fmu and TrajectoryGenerator.fmu, so armfmu.master runs PythonFMU-OFTC + our plant.

Usage: python -m armfmu.bench.make_fmus [--fmu-dir target/fmu] [--ssp-dir target/ssp] [--trivial-lib PATH]
"""

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

from armfmu.paths import REPO_ROOT as ROOT
MODELS = ["TwoLinkArm", "OftcController", "FidcController", "TrajectoryGenerator"]


def trivial(fmu_dir: Path, lib: Path, out: Path):
    out.mkdir(parents=True, exist_ok=True)
    for model in MODELS:
        with zipfile.ZipFile(fmu_dir / f"{model}.fmu") as z:
            xml = z.read("modelDescription.xml")
        with zipfile.ZipFile(out / f"{model}.fmu", "w", zipfile.ZIP_DEFLATED) as z:
            z.writestr("modelDescription.xml", xml)
            z.write(lib, f"binaries/linux64/{model}.so")
    return [out / f"{m}.fmu" for m in MODELS]


def trivial_ssp(ssp: Path, trivial_dir: Path, out: Path) -> Path:
    """``out/<ssp name>``: ``ssp`` with each ``resources/<model>.fmu`` taken from ``trivial_dir``."""
    out.mkdir(parents=True, exist_ok=True)
    target = out / ssp.name
    with zipfile.ZipFile(ssp) as src, zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as dst:
        for info in src.infolist():
            name = Path(info.filename)
            if name.parent == Path("resources") and name.suffix == ".fmu":
                dst.write(trivial_dir / name.name, info.filename)
            else:
                dst.writestr(info, src.read(info))
    return target


def pythonfmu(fmu_dir: Path, out: Path):
    out.mkdir(parents=True, exist_ok=True)
    src = ROOT / "tools" / "bench.d" / "pythonfmu_oftc" / "OftcController.py"
    with tempfile.TemporaryDirectory() as tmp:
        exe = Path(sys.executable).with_name("pythonfmu")
        subprocess.run([str(exe), "build", "-f", str(src), "-d", tmp], check=True,
                       stdout=subprocess.DEVNULL, cwd=tmp)
        shutil.copy(Path(tmp) / "OftcController.fmu", out / "OftcController.fmu")
    for model in ("TwoLinkArm", "TrajectoryGenerator"):  # the rest of the closed-loop system: ours
        shutil.copy(fmu_dir / f"{model}.fmu", out / f"{model}.fmu")
    return [out / "OftcController.fmu", out / "TwoLinkArm.fmu", out / "TrajectoryGenerator.fmu"]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--fmu-dir", default=os.environ.get("BENCH_FMU_DIR", str(ROOT / "target" / "fmu")))
    ap.add_argument("--ssp-dir", default=os.environ.get("BENCH_SSP_DIR", str(ROOT / "target" / "ssp")))
    ap.add_argument("--trivial-lib", default=str(ROOT / "target" / "bench" / "cargo" / "release" / "libtrivial_fmu.so"))
    ap.add_argument("--out", default=str(ROOT / "target" / "bench"))
    a = ap.parse_args()
    out = Path(a.out)
    made = trivial(Path(a.fmu_dir), Path(a.trivial_lib), out / "fmu_trivial")
    made += [trivial_ssp(Path(a.ssp_dir) / f"{s}.ssp", out / "fmu_trivial", out / "ssp_trivial")
             for s in ("OftcArm", "FidcArm")]
    made += pythonfmu(Path(a.fmu_dir), out / "fmu_pythonfmu")
    print("wrote " + ", ".join(str(p.relative_to(ROOT)) if p.is_relative_to(ROOT) else str(p) for p in made),
          file=sys.stderr)


if __name__ == "__main__":
    main()
