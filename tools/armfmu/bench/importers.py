"""Per-step cost of the OFTC + arm closed loop in each importer that runs here, beside its floor
(``tools/bench --importers``; section 6 of a full ``tools/bench``).

The loop, the same in every importer: the paper's configuration as packaged in
``target/ssp/OftcArm.ssp`` (OFTC preset ``paper`` bound to the controller, the sine reference,
h = 50 us), stepped Jacobi-style (each FMU gets the outputs of the previous step: libcosim, Ecos,
OMSimulator and the container only do that; our two masters are asked for it with their
``jacobi`` scheme). Each importer:

- ``fmpy``: our fmpy master, ``armfmu.master.run_closed_loop``;
- ``libcosim``: libcosimpy's SSP import (``CosimExecution.from_ssp_file``, fixed step);
- ``Ecos``: ecospy's SSP import (``EcosSimulation(ssp_path=...)``);
- ``OMSimulator``: ``oms_importFile`` (OMEdit's loader) of the prebuilt library in
  ``../shared/tools`` (the leg is skipped, with a message, where it is absent);
- ``container``: the loop as one FMU (``armfmu.container``), stepped through fmpy's ``FMU2Slave``
  with its outputs read after each step;
- ``cosim``: our native master, ``target/release/cosim FILE.ssp``.

Its floor: the same importer on the same system with every FMU replaced by the trivial FMU of
tools/bench.d/trivial_fmu (``armfmu.bench.make_fmus``: the real modelDescription.xml, so the same
variables, connections and calls; each call only copies values). Ours − floor is then the FMUs'
own work in that importer, the floor what the importer itself costs per step.

Each run happens in a forked child (libcosim and OMSimulator end the process on some errors; every
run starts from a clean process) that times the stepping alone, after initialization. One
repetition runs every leg on ours and on the floor, the two in alternating order from one
repetition to the next; the ratio ours / floor is formed within a repetition. No result is asserted
on: the machine is noisy.

Usage: python -m armfmu.bench.importers [--reps 15] [--stop 0.5] [--legs fmpy,libcosim,...] [--out FILE]
"""

from __future__ import annotations

import argparse
import ctypes
import importlib.metadata
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from dataclasses import dataclass
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from armfmu import container, master, shared_tools  # noqa: E402
from armfmu.child import ChildFailed, in_child  # noqa: E402
from armfmu.bench import make_fmus  # noqa: E402
from armfmu.paths import REPO_ROOT as ROOT  # noqa: E402

STEP = 5e-5
STEP_NS = 50_000  # libcosim's time is integer nanoseconds
SYSTEM = "OftcArm"
PRESET = "oftc"  # the paper's OFTC, the set OftcArm.ssp binds
BENCH = ROOT / "target" / "bench"
COSIM = ROOT / "target" / "release" / "cosim"
CHILD_TIMEOUT = 600.0  # s, one run


@dataclass(frozen=True)
class Loop:
    """One closed loop in the forms the importers take: the package, its FMUs, its container."""

    ssp: Path
    fmu_dir: Path
    container: Path


@dataclass(frozen=True)
class Run:
    seconds: float  # wall time of the stepping alone
    steps: int
    version: str
    # CPU time of the stepping (every thread of the process) per step: unlike the wall time, not
    # lengthened while other processes hold the cores; None where the run is another process (cosim)
    cpu_ns_per_step: float | None = None


class Stopwatch:
    """Wall and process CPU time between ``start()`` and ``stop(steps)``."""

    def start(self):
        self.wall0, self.cpu0 = time.perf_counter(), time.process_time()

    def stop(self, steps: int, version: str) -> Run:
        wall, cpu = time.perf_counter() - self.wall0, time.process_time() - self.cpu0
        return Run(wall, steps, version, cpu / steps * 1e9)


def dist_version(name: str) -> str:
    return importlib.metadata.version(name)


# --- the legs: each runs in a child, steps ``steps`` communication steps of ``loop`` ----------------
def fmpy_leg(loop: Loop, steps: int) -> Run:
    # CPU time from the master's first progress call (1 % of the steps done) to its last (all done)
    marks = []
    r = master.run_closed_loop(PRESET, step=STEP, stop=steps * STEP, fmu_dir=loop.fmu_dir, scheme="jacobi",
                               ssp_dir=loop.ssp.parent, progress=lambda k, n: marks.append((k, time.process_time())))
    (k0, cpu0), (k1, cpu1) = marks[0], marks[-1]
    return Run(r.loop_time, len(r.t) - 1, f"fmpy {dist_version('fmpy')}",
               (cpu1 - cpu0) / (k1 - k0) * 1e9 if k1 > k0 else None)


def libcosim_version() -> str:
    from libcosimpy._internal import libcosimc

    class Version(ctypes.Structure):
        _fields_ = [("major", ctypes.c_int), ("minor", ctypes.c_int), ("patch", ctypes.c_int)]

    fn = libcosimc().cosim_libcosim_version
    fn.restype = Version
    v = fn()
    return f"libcosim {v.major}.{v.minor}.{v.patch} (libcosimpy {dist_version('libcosimpy')})"


def libcosim_leg(loop: Loop, steps: int) -> Run:
    from libcosimpy.CosimExecution import CosimExecution
    from libcosimpy.CosimLogging import CosimLogLevel, log_output_level
    from libcosimpy._internal import get_last_error_message

    log_output_level(CosimLogLevel.WARNING)
    with tempfile.TemporaryDirectory() as d:
        zipfile.ZipFile(loop.ssp).extractall(d)
        ex = CosimExecution.from_ssp_file(d, STEP_NS)
        # the first step initializes the FMUs: not timed
        assert ex.step(1), f"libcosim, first step: {get_last_error_message()}"
        watch = Stopwatch()
        watch.start()
        assert ex.simulate_until((steps + 1) * STEP_NS), f"libcosim: {get_last_error_message()}"
        run = watch.stop(ex.status().current_time // STEP_NS - 1, libcosim_version())
        del ex
    return run


def ecos_leg(loop: Loop, steps: int) -> Run:
    from ecospy import EcosLib, EcosSimulation

    EcosLib.set_log_level("warn")
    with EcosSimulation(step_size=STEP, ssp_path=str(loop.ssp)) as sim:
        assert sim.init(), f"Ecos init: {EcosLib.get_last_error()}"
        watch = Stopwatch()
        watch.start()
        end = sim.step(steps)
        run = watch.stop(round(end / STEP), f"Ecos {EcosLib.version()} (ecospy {dist_version('ecospy')})")
        sim.terminate()
    return run


def omsimulator_leg(loop: Loop, steps: int) -> Run:
    oms = shared_tools.load_omsimulator()
    lib = oms.Capi.obj
    lib.oms_importFile.argtypes = [ctypes.c_char_p, ctypes.POINTER(ctypes.c_char_p)]
    lib.oms_importFile.restype = ctypes.c_int
    with tempfile.TemporaryDirectory() as d:
        os.chdir(d)
        oms.Capi.setTempDirectory(d)
        cref = ctypes.c_char_p()
        status = lib.oms_importFile(str(loop.ssp).encode(), ctypes.byref(cref))
        assert status == oms.capi.Status.ok.value and cref.value, f"oms_importFile: status {status}"
        model = cref.value.decode()
        # no result file: the other importers record nothing either (fmpy's master excepted)
        for name, *args in [("setResultFile", model, ""), ("setStopTime", model, steps * STEP),
                            ("instantiate", model), ("initialize", model)]:
            assert getattr(oms.Capi, name)(*args) == oms.capi.Status.ok, f"Capi.{name}{tuple(args)}"
        documented = shared_tools.documented_version("omsimulator")
        watch = Stopwatch()
        watch.start()
        assert oms.Capi.simulate(model) == oms.capi.Status.ok, "Capi.simulate"
        run = watch.stop(steps, f"{oms.Capi.getVersion()}" + (f", {documented}" if documented else ""))
        oms.Capi.terminate(model)
        oms.Capi.delete(model)
    return run


def container_leg(loop: Loop, steps: int) -> Run:
    from fmpy import extract, read_model_description
    from fmpy.fmi2 import FMU2Slave

    md = read_model_description(str(loop.container))
    outputs = [v.valueReference for v in md.modelVariables if v.causality == "output"]
    with tempfile.TemporaryDirectory() as d:
        extract(str(loop.container), d)
        fmu = FMU2Slave(guid=md.guid, unzipDirectory=d, modelIdentifier=md.coSimulation.modelIdentifier,
                        instanceName="loop")
        fmu.instantiate()
        fmu.setupExperiment(startTime=0.0)
        fmu.enterInitializationMode()
        fmu.exitInitializationMode()
        get_real, do_step = fmu.getReal, fmu.doStep
        watch = Stopwatch()
        watch.start()
        for k in range(steps):
            do_step(k * STEP, STEP)
            get_real(outputs)
        run = watch.stop(steps, f"fmu-manipulation-toolbox {dist_version('fmu-manipulation-toolbox')} in fmpy "
                                f"{dist_version('fmpy')}")
        fmu.terminate()
        fmu.freeInstance()
    return run


def cosim_leg(loop: Loop, steps: int) -> Run:
    with tempfile.TemporaryDirectory() as d:
        subprocess.run([str(COSIM), str(loop.ssp), "--scheme", "jacobi", "--step", repr(STEP),
                        "--stop", repr(steps * STEP), "--quiet", "--out", d, "--no-signals"], check=True)
        manifest = json.loads((Path(d) / "result.json").read_text())
    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, cwd=ROOT)
    return Run(manifest["timing"]["loop_s"], manifest["steps_done"],
               f"this repository's, commit {commit.stdout.strip() or '?'}")


LEGS = {"fmpy": fmpy_leg, "libcosim": libcosim_leg, "Ecos": ecos_leg, "OMSimulator": omsimulator_leg,
        "container": container_leg, "cosim": cosim_leg}


def absent(leg: str) -> str | None:
    """Why ``leg`` cannot run here, or None."""
    if leg == "OMSimulator" and not shared_tools.omsimulator_present():
        return f"skipped: tool not present ({shared_tools.OMS_DIR})"
    if leg == "cosim" and not COSIM.is_file():
        return f"skipped: {COSIM} not built (cargo build --release --bin cosim)"
    return None


# --- running a leg in a child -----------------------------------------------------------------------
def run_leg(leg: str, loop: Loop, steps: int) -> Run:
    """One run of ``leg`` in a forked child (``armfmu.child``); raises RuntimeError with the child's
    log on failure."""
    try:
        run, _ = in_child(LEGS[leg], loop, steps, timeout=CHILD_TIMEOUT)
    except ChildFailed as failure:
        raise RuntimeError(f"{leg} on {loop.ssp}: {failure}") from None
    return run


# --- the two loops ----------------------------------------------------------------------------------
def prepare(ssp_dir: Path, fmu_dir: Path, trivial_lib: Path, out: Path) -> dict:
    """{"ours": Loop, "floor": Loop}: the packaged loop, and the same with trivial FMUs, each also as
    a container FMU (written under ``out``)."""
    # absolute: some legs change the working directory
    ssp, fmu_dir, out = (ssp_dir / f"{SYSTEM}.ssp").resolve(), fmu_dir.resolve(), out.resolve()
    trivial_dir = out / "fmu_trivial"
    make_fmus.trivial(fmu_dir, trivial_lib, trivial_dir)
    trivial_ssp = make_fmus.trivial_ssp(ssp, trivial_dir, out / "ssp_trivial")
    return {
        "ours": Loop(ssp, fmu_dir, container.build(ssp, out / "container")),
        "floor": Loop(trivial_ssp, trivial_dir, container.build(trivial_ssp, out / "container_trivial")),
    }


def summary(values):
    v = sorted(values)
    return {"median": statistics.median(v), "min": v[0], "max": v[-1], "n": len(v)}


def measure(loops: dict, legs: list, reps: int, steps: int, progress=print) -> dict:
    """Interleaved repetitions of every leg on both loops: ns per step, ratio ours / floor, ours − floor."""
    runs = {leg: {"ours": [], "floor": []} for leg in legs}
    for leg in legs:  # warm-up (page cache, the libraries' first load), not recorded
        run_leg(leg, loops["ours"], min(steps, 200))
    for rep in range(reps):
        order = ("ours", "floor") if rep % 2 == 0 else ("floor", "ours")
        for leg in legs:
            for which in order:
                runs[leg][which].append(run_leg(leg, loops[which], steps))
        progress(f"  importers: repetition {rep + 1}/{reps} done")
    return {leg: leg_summary(r) for leg, r in runs.items()}


def paired(ours: list, floor: list) -> dict:
    """ns per step of both, and per repetition the ratio ours / floor and ours − floor."""
    return {"ns_per_step": {"ours": summary(ours), "floor": summary(floor)},
            "ratio": summary([a / b for a, b in zip(ours, floor)]),
            "fmus_ns_per_step": summary([a - b for a, b in zip(ours, floor)])}


def leg_summary(r: dict) -> dict:
    """A leg's runs on both loops: wall-time figures, and CPU-time ones where the leg has them."""
    wall = {w: [x.seconds / x.steps * 1e9 for x in r[w]] for w in ("ours", "floor")}
    cpu = {w: [x.cpu_ns_per_step for x in r[w]] for w in ("ours", "floor")}
    has_cpu = all(v is not None for w in cpu for v in cpu[w])
    return {"version": r["ours"][0].version, "steps": r["ours"][0].steps, **paired(wall["ours"], wall["floor"]),
            "cpu": paired(cpu["ours"], cpu["floor"]) if has_cpu else None}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=15)
    ap.add_argument("--stop", type=float, default=0.5, help="simulated seconds per run (h = 50 us)")
    ap.add_argument("--legs", default=",".join(LEGS), help="comma-separated subset of " + ", ".join(LEGS))
    ap.add_argument("--ssp-dir", type=Path, default=Path(os.environ.get("BENCH_SSP_DIR", ROOT / "target" / "ssp")))
    ap.add_argument("--fmu-dir", type=Path, default=Path(os.environ.get("BENCH_FMU_DIR", ROOT / "target" / "fmu")))
    ap.add_argument("--trivial-lib", type=Path, default=BENCH / "cargo" / "release" / "libtrivial_fmu.so")
    ap.add_argument("--out", type=Path, default=BENCH / "importers.json")
    a = ap.parse_args(argv)
    legs, skipped = [], {}
    for leg in a.legs.split(","):
        why = absent(leg)
        if why:
            skipped[leg] = why
            print(f"  importers: {leg} {why}", file=sys.stderr)
        else:
            legs.append(leg)
    t0 = time.perf_counter()
    loops = prepare(a.ssp_dir, a.fmu_dir, a.trivial_lib, a.out.parent)
    steps = round(a.stop / STEP)
    table = measure(loops, legs, a.reps, steps, lambda m: print(m, file=sys.stderr, flush=True))
    out = {"system": SYSTEM, "preset": PRESET, "scheme": "jacobi", "step_s": STEP, "stop_s": a.stop,
           "steps": steps, "reps": a.reps, "legs": table, "skipped": skipped,
           "wall_s": time.perf_counter() - t0, "date": time.strftime("%Y-%m-%d"),
           "nproc": os.cpu_count(), "loadavg": list(os.getloadavg())}
    a.out.write_text(json.dumps(out, indent=1) + "\n")
    for leg, r in table.items():
        n, q = r["ns_per_step"], r["ratio"]
        c = f"  CPU ratio {r['cpu']['ratio']['median']:.2f}" if r["cpu"] else ""
        print(f"  {leg:12s} ours {n['ours']['median']:9.0f} ns  floor {n['floor']['median']:9.0f} ns  "
              f"ratio {q['median']:.2f} ({q['min']:.2f}-{q['max']:.2f}){c}  {r['version']}", file=sys.stderr)


if __name__ == "__main__":
    main()
