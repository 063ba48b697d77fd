"""Side-by-side timings, interleaved in one run (section 4 of tools/bench).

(a) the fmpy co-simulation loop (armfmu.master) over our FMUs against fmpy's floor: the
    same loop and the same FMI calls on the trivial FMUs of target/bench/fmu_trivial. The two
    differ by a few hundred ns per step on top of ~3.5 us, less than the machine's noise over
    a 10 s run, so (a) alternates shorter runs (--stop-a, default 2 s = 40,000 steps) many
    times (--reps-a), pairing each run of ours with the floor run right after it;
(b) the OFTC + observer as a PythonFMU (target/bench/fmu_pythonfmu) against ours, both with
    our TwoLinkArm under the same fmpy loop; the controller's own cost in that loop is the
    loop time minus that of the same loop with a trivial controller (target/bench/fmu_trivialctrl);
(c) the native runner (target/release/cosim, a subprocess) against the fmpy loop.

Each repetition runs every case once, in turn, so slow phases of the machine hit all cases
alike; ratios are formed within a repetition, then their median and range are reported.

Usage: python -m armfmu.bench.side_by_side [--reps 5] [--stop 10] [--reps-a 21] [--stop-a 2] [--out FILE]
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
import zipfile
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from armfmu import master  # noqa: E402
from armfmu.fmi import CosimError  # noqa: E402,F401
from armfmu.metrics import metrics  # noqa: E402,F401
from armfmu.paths import REPO_ROOT as ROOT  # noqa: E402

BENCH = ROOT / "target" / "bench"
RUNNER = ROOT / "target" / "release" / "cosim"
FMU_DIR = Path(os.environ.get("BENCH_FMU_DIR", ROOT / "target" / "fmu"))
SSP_DIR = Path(os.environ.get("BENCH_SSP_DIR", ROOT / "target" / "ssp"))


def trivial_controller_dir():
    """Our TwoLinkArm and TrajectoryGenerator + the trivial OftcController/FidcController."""
    d = BENCH / "fmu_trivialctrl"
    d.mkdir(parents=True, exist_ok=True)
    for m in ("TwoLinkArm", "TrajectoryGenerator"):
        shutil.copy(FMU_DIR / f"{m}.fmu", d / f"{m}.fmu")
    for m in ("OftcController", "FidcController"):
        shutil.copy(BENCH / "fmu_trivial" / f"{m}.fmu", d / f"{m}.fmu")
    return d


def fmpy_run(controller, stop, fmu_dir):
    r = master.run_closed_loop(controller, step=5e-5, stop=stop, fmu_dir=fmu_dir)
    return {"loop_s": r.loop_time, "wall_s": r.wall_time, "steps": len(r.t) - 1}


def native_run(controller, stop):
    with tempfile.TemporaryDirectory() as d:
        t0 = time.perf_counter()
        subprocess.run([str(RUNNER), "--controller", controller, "--stop", repr(stop), "--quiet",
                        "--out", d, "--no-signals", "--ssp-dir", str(SSP_DIR)], check=True, cwd=ROOT)
        process = time.perf_counter() - t0
        m = json.loads((Path(d) / "result.json").read_text())
    return {"loop_s": m["timing"]["loop_s"], "wall_s": m["timing"]["wall_s"], "process_s": process,
            "steps": m["steps_done"]}


def summary(values):
    v = sorted(values)
    return {"median": statistics.median(v), "min": v[0], "max": v[-1], "n": len(v)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=5)
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--reps-a", type=int, default=21)
    ap.add_argument("--stop-a", type=float, default=2.0)
    ap.add_argument("--out", default=str(BENCH / "side_by_side.json"))
    a = ap.parse_args()
    triv_ctrl = trivial_controller_dir()
    cases = {
        "fmpy_ours_oftc": lambda: fmpy_run("oftc", a.stop, FMU_DIR),
        "fmpy_trivial_oftc": lambda: fmpy_run("oftc", a.stop, BENCH / "fmu_trivial"),
        "fmpy_ours_fidc": lambda: fmpy_run("fidc", a.stop, FMU_DIR),
        "fmpy_trivial_fidc": lambda: fmpy_run("fidc", a.stop, BENCH / "fmu_trivial"),
        "fmpy_pythonfmu_oftc": lambda: fmpy_run("oftc", a.stop, BENCH / "fmu_pythonfmu"),
        "fmpy_trivialctrl_oftc": lambda: fmpy_run("oftc", a.stop, triv_ctrl),
        "native_oftc": lambda: native_run("oftc", a.stop),
        "native_fidc": lambda: native_run("fidc", a.stop),
    }
    pairs = {
        "a_oftc_ours": lambda: fmpy_run("oftc", a.stop_a, FMU_DIR),
        "a_oftc_floor": lambda: fmpy_run("oftc", a.stop_a, BENCH / "fmu_trivial"),
        "a_fidc_ours": lambda: fmpy_run("fidc", a.stop_a, FMU_DIR),
        "a_fidc_floor": lambda: fmpy_run("fidc", a.stop_a, BENCH / "fmu_trivial"),
    }
    runs = {k: [] for k in cases}
    cases["fmpy_ours_oftc"]()  # warm-up (page cache, imports)
    runs_a = {k: [] for k in pairs}
    for rep in range(a.reps_a):
        for name, fn in pairs.items():
            runs_a[name].append(fn())
    print(f"  side by side: (a) {a.reps_a} alternating pairs of {a.stop_a:g} s runs done", file=sys.stderr, flush=True)
    for rep in range(a.reps):
        for name, fn in cases.items():
            runs[name].append(fn())
        print(f"  side by side: repetition {rep + 1}/{a.reps} done", file=sys.stderr, flush=True)

    def per_rep(f):
        return [f(i) for i in range(a.reps)]

    L = lambda name, i: runs[name][i]["loop_s"]  # noqa: E731
    steps = runs["fmpy_ours_oftc"][0]["steps"]
    La = lambda name, i: runs_a[name][i]["loop_s"]  # noqa: E731
    ratios = {
        "a_fmpy_ours_over_floor_oftc": summary([La("a_oftc_ours", i) / La("a_oftc_floor", i) for i in range(a.reps_a)]),
        "a_fmpy_ours_over_floor_fidc": summary([La("a_fidc_ours", i) / La("a_fidc_floor", i) for i in range(a.reps_a)]),
        "a_fmpy_ours_over_floor_oftc_10s": summary(per_rep(lambda i: L("fmpy_ours_oftc", i) / L("fmpy_trivial_oftc", i))),
        "a_fmpy_ours_over_floor_fidc_10s": summary(per_rep(lambda i: L("fmpy_ours_fidc", i) / L("fmpy_trivial_fidc", i))),
        "b_loop_pythonfmu_over_ours": summary(per_rep(lambda i: L("fmpy_pythonfmu_oftc", i) / L("fmpy_ours_oftc", i))),
        "c_fmpy_over_native_loop_oftc": summary(per_rep(lambda i: L("fmpy_ours_oftc", i) / L("native_oftc", i))),
        "c_fmpy_over_native_loop_fidc": summary(per_rep(lambda i: L("fmpy_ours_fidc", i) / L("native_fidc", i))),
        "c_fmpy_over_native_wall_oftc": summary(per_rep(
            lambda i: runs["fmpy_ours_oftc"][i]["wall_s"] / runs["native_oftc"][i]["wall_s"])),
        "c_fmpy_over_native_wall_fidc": summary(per_rep(
            lambda i: runs["fmpy_ours_fidc"][i]["wall_s"] / runs["native_fidc"][i]["wall_s"])),
    }
    out = {
        "stop_s": a.stop, "step_s": 5e-5, "steps": steps, "reps": a.reps,
        "ns_per_step_loop": {k: summary([r["loop_s"] / r["steps"] * 1e9 for r in v]) for k, v in runs.items()},
        "a_runs": {"stop_s": a.stop_a, "reps": a.reps_a,
                   "ns_per_step_loop": {k: summary([r["loop_s"] / r["steps"] * 1e9 for r in v]) for k, v in runs_a.items()}},
        "wall_s": {k: summary([r["wall_s"] for r in v]) for k, v in runs.items()},
        "native_process_s": {k: summary([r["process_s"] for r in v]) for k, v in runs.items() if k.startswith("native")},
        "controller_ns_in_fmpy_loop": {
            "ours_oftc": summary(per_rep(lambda i: (L("fmpy_ours_oftc", i) - L("fmpy_trivialctrl_oftc", i)) / steps * 1e9)),
            "pythonfmu_oftc": summary(per_rep(
                lambda i: (L("fmpy_pythonfmu_oftc", i) - L("fmpy_trivialctrl_oftc", i)) / steps * 1e9)),
        },
        "ratios": ratios,
        "runs": runs,
    }
    Path(a.out).write_text(json.dumps(out, indent=1) + "\n")
    for k, v in ratios.items():
        print(f"  {k:36s} median {v['median']:.3f}  (min {v['min']:.3f}, max {v['max']:.3f})", file=sys.stderr)


if __name__ == "__main__":
    main()
