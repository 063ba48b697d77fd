"""Scaling of the co-simulation cost (section 5 of tools/bench).

- against the communication step h (10 us ... 1 ms), 10 s runs, both controllers;
- against the run length (1 s ... 100 s) at h = 50 us, OFTC.

Each point runs the native runner (target/release/cosim) as a child process, several times;
reported: loop time per simulated second and per step (median, min, max) and the child's
peak resident memory (ru_maxrss from wait4). The fmpy loop (armfmu.master, also in a child
process) is measured against the run length too, for its memory.

Usage: python -m armfmu.bench.scaling [--reps 3] [--out FILE] [--no-fmpy]
"""

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from armfmu.paths import REPO_ROOT as ROOT
RUNNER = ROOT / "target" / "release" / "cosim"
FMU_DIR = Path(os.environ.get("BENCH_FMU_DIR", ROOT / "target" / "fmu"))
SSP_DIR = Path(os.environ.get("BENCH_SSP_DIR", ROOT / "target" / "ssp"))
PY = sys.executable

STEPS = [1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3]
LENGTHS = [1.0, 3.0, 10.0, 30.0, 100.0]
FMPY_LENGTHS = [1.0, 10.0, 100.0]

FMPY_CHILD = """
import json, sys, time
from armfmu import fmi, master
try:
    r = master.run_closed_loop({ctl!r}, step={h!r}, stop={stop!r}, fmu_dir={fmu_dir!r})
    print(json.dumps({{"status": "ok", "loop_time_s": r.loop_time, "wall_time_s": r.wall_time, "steps": len(r.t) - 1}}))
except fmi.CosimError as e:
    print(json.dumps({{"status": "failed", "failed_at_s": e.time, "error": str(e).splitlines()[0]}}))
"""


def child(cmd, env=None):
    """Runs cmd; returns (stdout, returncode, peak RSS in MiB, elapsed s)."""
    t0 = time.perf_counter()
    p = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, cwd=ROOT, env=env)
    out = p.stdout.read()
    p.stderr.read()
    _, status, ru = os.wait4(p.pid, 0)
    p.returncode = os.waitstatus_to_exitcode(status)
    return out.decode(), p.returncode, ru.ru_maxrss / 1024.0, time.perf_counter() - t0


def timing(result_dir) -> dict:
    """The run's status, times and steps from the runner's manifest."""
    r = json.loads((Path(result_dir) / "result.json").read_text())
    m = {"status": r["status"], "loop_time_s": r["timing"]["loop_s"], "wall_time_s": r["timing"]["wall_s"],
         "steps": r["steps_done"]}
    if r["failure"]:  # a diverged run: where and why, as the fmpy child reports it
        f = r["failure"]
        m.update(failed_at_s=f["time"], error=f"{f['model']}: {f['function']}: {f.get('detail', '')}")
    return m


def native(ctl, h, stop):
    with tempfile.TemporaryDirectory() as d:
        _, rc, rss, elapsed = child([str(RUNNER), "--controller", ctl, "--step", repr(h), "--stop", repr(stop),
                                     "--quiet", "--out", d, "--no-signals", "--ssp-dir", str(SSP_DIR)])
        m = timing(d) if rc in (0, 2) else {}
    m["rss_mib"] = rss
    m["process_s"] = elapsed
    m["status"] = m.get("status", "ok") if rc in (0, 2) else "error"
    return m


def fmpy(ctl, h, stop):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    code = FMPY_CHILD.format(ctl=ctl, h=h, stop=stop, fmu_dir=str(FMU_DIR))
    out, rc, rss, elapsed = child([PY, "-c", code], env=env)
    m = json.loads(out.strip().splitlines()[-1])
    m["rss_mib"] = rss
    m["process_s"] = elapsed
    return m


def point(fn, ctl, h, stop, reps):
    runs = [fn(ctl, h, stop) for _ in range(reps)]
    ok = [r for r in runs if r["status"] == "ok"]
    res = {"controller": ctl, "step_s": h, "stop_s": stop, "reps": reps,
           "rss_mib": statistics.median(r["rss_mib"] for r in runs)}
    if len(ok) < len(runs):
        f = next(r for r in runs if r["status"] != "ok")
        res.update(status="failed", failed_at_s=f.get("failed_at_s"), error=f.get("error", "")[:300])
        return res
    per_sim_s = sorted(r["loop_time_s"] / stop for r in ok)
    per_step = sorted(r["loop_time_s"] / r["steps"] * 1e9 for r in ok)
    res.update(status="ok", steps=ok[0]["steps"],
               loop_s_per_sim_s={"median": statistics.median(per_sim_s), "min": per_sim_s[0], "max": per_sim_s[-1]},
               ns_per_step={"median": statistics.median(per_step), "min": per_step[0], "max": per_step[-1]},
               wall_s=statistics.median(r["wall_time_s"] for r in ok))
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--out", default=str(ROOT / "target" / "bench" / "scaling.json"))
    ap.add_argument("--no-fmpy", action="store_true")
    a = ap.parse_args()
    out = {"native_vs_step": [], "native_vs_length": [], "fmpy_vs_length": []}
    for h in STEPS:
        for ctl in ("oftc", "fidc"):
            p = point(native, ctl, h, 10.0, a.reps)
            out["native_vs_step"].append(p)
            print(f"  h = {h * 1e6:6.0f} us {ctl:5s}: " + (
                f"{p['loop_s_per_sim_s']['median'] * 1e3:7.2f} ms per simulated s, {p['ns_per_step']['median']:7.1f} ns/step"
                if p["status"] == "ok" else f"FAILED at t = {p['failed_at_s']} s") + f", RSS {p['rss_mib']:.1f} MiB",
                file=sys.stderr)
    for stop in LENGTHS:
        p = point(native, "oftc", 5e-5, stop, a.reps)
        out["native_vs_length"].append(p)
        print(f"  native {stop:5g} s: {p['loop_s_per_sim_s']['median'] * 1e3:7.2f} ms per simulated s, "
              f"RSS {p['rss_mib']:.1f} MiB", file=sys.stderr)
    # the paper run with the full trajectory written as CSV (streamed while stepping)
    csv_path = ROOT / "target" / "bench" / "paper_oftc.csv"
    csv_runs = []
    for _ in range(max(a.reps, 3)):
        with tempfile.TemporaryDirectory() as d:
            _, rc, rss, elapsed = child([str(RUNNER), "--quiet", "--csv", str(csv_path), "--out", d, "--no-signals",
                                         "--ssp-dir", str(SSP_DIR)])
            m = timing(d)
        csv_runs.append({"wall_s": m["wall_time_s"], "loop_s": m["loop_time_s"], "process_s": elapsed, "rss_mib": rss})
    out["native_paper_with_csv"] = {
        k: {"median": statistics.median(r[k] for r in csv_runs), "min": min(r[k] for r in csv_runs),
            "max": max(r[k] for r in csv_runs)} for k in ("wall_s", "loop_s", "process_s", "rss_mib")}
    out["native_paper_with_csv"]["csv_bytes"] = csv_path.stat().st_size
    print(f"  native paper run with --csv: wall {out['native_paper_with_csv']['wall_s']['median']:.3f} s "
          f"({csv_path.stat().st_size / 1e6:.0f} MB)", file=sys.stderr)
    if not a.no_fmpy:
        for stop in FMPY_LENGTHS:
            p = point(fmpy, "oftc", 5e-5, stop, 1)
            out["fmpy_vs_length"].append(p)
            print(f"  fmpy   {stop:5g} s: {p['loop_s_per_sim_s']['median'] * 1e3:7.2f} ms per simulated s, "
                  f"RSS {p['rss_mib']:.1f} MiB", file=sys.stderr)
    Path(a.out).write_text(json.dumps(out, indent=1) + "\n")


if __name__ == "__main__":
    main()
