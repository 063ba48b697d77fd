"""Merges the benchmark parts in target/bench into results.json, prints the summary table and
writes target/bench/README-performance.md (the README's performance section).

Usage: python -m armfmu.bench.report [--dir target/bench]
"""

import argparse
import json
import os
import platform
import re
import subprocess
import sys
from pathlib import Path

from armfmu.paths import REPO_ROOT as ROOT

TARGETS_NS = {"OftcController": 150.0, "FidcController": 100.0, "TwoLinkArm": 500.0}
WALL_TARGET_S = 0.15
FLOOR_TARGET = 1.3


def load(d, name):
    p = d / name
    return json.loads(p.read_text()) if p.exists() else None


def cmd(args):
    try:
        return subprocess.run(args, capture_output=True, text=True, check=True).stdout.strip()
    except Exception:
        return None


def machine():
    cpu = None
    flags = ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name") and cpu is None:
                cpu = line.split(":", 1)[1].strip()
            if line.startswith("flags") and not flags:
                flags = line
    except OSError:
        pass
    mhz = None
    try:
        m = re.search(r"cpu MHz\s*:\s*([\d.]+)", Path("/proc/cpuinfo").read_text())
        mhz = float(m.group(1)) if m else None
    except OSError:
        pass
    py_versions = {}
    venv_py = ROOT / "target" / "bench" / "venv" / "bin" / "python"
    if venv_py.exists():
        out = cmd([str(venv_py), "-c", "import fmpy, numpy, pythonfmu, sys; print(fmpy.__version__, numpy.__version__, "
                   "pythonfmu.__version__, sys.version.split()[0])"])
        if out:
            f, n, p, v = out.split()
            py_versions = {"fmpy": f, "numpy": n, "pythonfmu": p, "python": v}
    return {
        "nproc": os.cpu_count(),
        "cpu_model": cpu,
        "cpu_mhz": mhz,
        "avx512": "avx512f" in flags,
        "kernel": platform.release(),
        "rustc": cmd(["rustc", "--version"]),
        "valgrind": cmd(["valgrind", "--version"]),
        **py_versions,
    }


def internal_step():
    """Start value of TwoLinkArm's internal_step, from the packaged model description."""
    import zipfile
    try:
        with zipfile.ZipFile(Path(os.environ.get("BENCH_FMU_DIR", ROOT / "target" / "fmu")) / "TwoLinkArm.fmu") as z:
            xml = z.read("modelDescription.xml").decode()
        m = re.search(r'name="internal_step".*?start="([^"]+)"', xml, re.S)
        return float(m.group(1)) if m else None
    except (OSError, KeyError):
        return None


def scaling_fit(sc):
    import math
    import numpy as np
    dt = internal_step()
    if not dt:
        return None
    fits = {}
    for ctl in ("oftc", "fidc"):
        pts = [p for p in sc["native_vs_step"] if p["controller"] == ctl and p["status"] == "ok"]
        if len(pts) < 3:
            continue
        n = np.array([math.ceil(p["step_s"] / dt - 1e-9) for p in pts], dtype=float)
        y = np.array([p["ns_per_step"]["median"] for p in pts])
        A = np.stack([np.ones_like(n), n], axis=1)
        (a, b), *_ = np.linalg.lstsq(A, y, rcond=None)
        fits[ctl] = {"a": float(a), "b": float(b), "max_rel_residual": float(np.max(np.abs(A @ [a, b] - y) / y)),
                     "points": len(pts)}
    return {"internal_step": dt, "fits": fits}


def fmt_stats(s, unit="", digits=1):
    return f"{s['median']:.{digits}f}{unit} (min {s['min']:.{digits}f}, max {s['max']:.{digits}f})"


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", default=str(ROOT / "target" / "bench"))
    a = ap.parse_args()
    d = Path(a.dir)
    res = {
        "machine": machine(),
        "fmu_bench": load(d, "fmu_bench.json"),
        "callgrind": load(d, "callgrind.json"),
        "profile": load(d, "profile.json"),
        "memcheck": load(d, "memcheck.json"),
        "bitwise": load(d, "bitwise.json"),
        "side_by_side": load(d, "side_by_side.json"),
        "scaling": load(d, "scaling.json"),
    }
    targets = []
    fb, cg, sbs, sc = res["fmu_bench"], res["callgrind"], res["side_by_side"], res["scaling"]
    lines = []
    P = lines.append

    # ---- per FMU ------------------------------------------------------------------------
    P("### Per FMU, h = 50 µs, on the paper's trajectory (`fmu_bench`)")
    P("")
    P("Each FMU is loaded through the C ABI (unzip, `dlopen`) and driven alone with the inputs it receives in the "
      "paper's closed loop (OFTC + arm, FIDC + arm; Gauss–Seidel, 10 s, 200,000 steps), checked bit for bit "
      "against the closed loop. One step = `fmi2SetReal` (inputs) + `fmi2DoStep` + `fmi2GetReal` (outputs).")
    P("")
    P("| FMU | calls per step | ns per step: median (min–max over runs) | quartiles | target | instructions per step (callgrind) | set+get alone, ns | heap allocations per step |")
    P("|---|---|---|---|---|---|---|---|")
    calls = {"OftcController": "set 8, step, get 6", "FidcController": "set 10, step, get 2",
             "TwoLinkArm": "set 2, step, get 4"}
    if fb:
        for model in ("OftcController", "FidcController", "TwoLinkArm"):
            r = fb["fmus"].get(model)
            if not r:
                continue
            ns = r["ns_per_step"]
            ir = cg[model]["ir_per_step"] if cg and model in cg else None
            allocs = f"{r['process_allocs_per_step']:g} (process-wide), {r['host_allocs_per_step']:g} (master)"
            met = ns["median"] <= TARGETS_NS[model]
            targets.append({"what": f"{model} ns/step at 50 µs", "target": f"≤ {TARGETS_NS[model]:g} ns",
                            "measured": fmt_stats(ns, " ns") + f", {ir:,.0f} instructions" if ir else fmt_stats(ns, " ns"),
                            "met": met})
            targets.append({"what": f"{model} allocations per step", "target": "0",
                            "measured": f"{r['process_allocs_per_step']:g}",
                            "met": r["process_allocs_per_step"] == 0 and r["host_allocs_per_step"] == 0})
            P(f"| {model} | {calls[model]} | **{ns['median']:.1f}** ({ns['min']:.1f}–{ns['max']:.1f}), {ns['n']} runs | "
              f"{ns['q1']:.1f}–{ns['q3']:.1f} | ≤ {TARGETS_NS[model]:g} | {ir:,.0f} | "
              f"{r['setget_ns']['median']:.1f} | {allocs} |" if ir is not None else
              f"| {model} | {calls[model]} | **{ns['median']:.1f}** ({ns['min']:.1f}–{ns['max']:.1f}) | "
              f"{ns['q1']:.1f}–{ns['q3']:.1f} | ≤ {TARGETS_NS[model]:g} | n/a | {r['setget_ns']['median']:.1f} | {allocs} |")
        P("")
        if not fb.get("fmu_malloc_counting", False):
            P("*Note: the FMUs' own malloc calls were not visible to the counting wrappers in this run.*")
            P("")
    mc = res["memcheck"]
    if mc:
        P(f"Allocations cross-checked with Valgrind memcheck: {mc['allocs_short']:,} heap allocations in a run of "
          f"{mc['short_s']:g} s and {mc['allocs_long']:,} in one of {mc['long_s']:g} s, i.e. "
          f"{mc['per_extra_step']:.2g} per extra FMU step (everything, FMU libraries included).")
        P("")

    # ---- profile ------------------------------------------------------------------------
    prof = res["profile"]
    if prof:
        P("### Where the instructions go (callgrind, self cost, unstripped copy of the same build)")
        P("")
        for model in ("OftcController", "FidcController", "TwoLinkArm"):
            if model not in prof:
                continue
            p = prof[model]
            def label(f):
                if f["object"] == "fmu_bench":
                    return "the bench's replay loop"
                return f"`{f['function']}`"
            parts = ", ".join(f"{label(f)} {f['ir_per_step']:.0f} ({100 * f['share']:.0f} %)"
                              for f in p["top"][:7] if f["ir_per_step"] >= 1)
            libm = sum(f["ir_per_step"] for f in p["top"] if f["object"].startswith("libm"))
            fmi = sum(f["ir_per_step"] for f in p["top"] if f["function"] in ("fmi2SetReal", "fmi2GetReal"))
            parts += (f". libm (pow, sin, cos) {libm:.0f} = {100 * libm / p['ir_per_step']:.0f} %, "
                      f"the set/get calls {fmi:.0f} = {100 * fmi / p['ir_per_step']:.0f} %")
            P(f"- **{model}** ({p['ir_per_step']:.0f} per step): {parts}")
        P("")
        P("`fmi2SetReal`/`fmi2GetReal`/`fmi2DoStep` include what is inlined into them (the generic FMI layer's checks, "
          "the model's step); `pow`, `sincos`, `sin` are glibc's libm.")
        P("")

    # ---- native runner ------------------------------------------------------------------------
    if sbs:
        n = sbs["wall_s"]["native_oftc"]
        nf = sbs["wall_s"]["native_fidc"]
        P("### The native runner (`cosim`), the paper's 10 s run at 50 µs")
        P("")
        P(f"- OFTC + arm: wall time {fmt_stats(n, ' s', 4)} over {n['n']} runs (load, unzip, dlopen, instantiate, "
          f"initialize, 200,000 steps, free; metrics computed on the fly), loop {fmt_stats(sbs['ns_per_step_loop']['native_oftc'], ' ns/step')}; "
          f"whole process {fmt_stats(sbs['native_process_s']['native_oftc'], ' s', 4)}.")
        P(f"- FIDC + arm: wall time {fmt_stats(nf, ' s', 4)}, loop {fmt_stats(sbs['ns_per_step_loop']['native_fidc'], ' ns/step')}.")
        targets.append({"what": "native runner, paper run wall time", "target": f"≤ {WALL_TARGET_S} s",
                        "measured": fmt_stats(n, " s", 4), "met": n["median"] <= WALL_TARGET_S})
        if sc and sc.get("native_paper_with_csv"):
            c = sc["native_paper_with_csv"]
            P(f"- With the whole trajectory written as CSV (`--csv`, {c['csv_bytes'] / 1e6:.0f} MB, 200,001 rows, "
              f"formatted on a writer thread): wall {fmt_stats(c['wall_s'], ' s', 3)}. Formatting 3.4 million numbers "
              f"in shortest round-trip form costs more than the co-simulation.")
        bw = res["bitwise"]
        if bw:
            ok = all(v["bitwise_equal"] and v["metrics_equal"] for v in bw.values())
            P(f"- Results against the fmpy loop over the same FMUs, full 10 s runs: "
              f"{'every recorded signal and every metric bit-identical' if ok else 'DIFFERENT'} "
              f"(OFTC and FIDC; `tests/python/test_native_runner.py` checks 1 s runs, parameter sets, Jacobi and a failing run).")
            targets.append({"what": "native results = fmpy results", "target": "bit-identical",
                            "measured": "bit-identical" if ok else "different", "met": ok})
        P("")

    # ---- side by side -------------------------------------------------------------------------
    if sbs:
        r = sbs["ratios"]
        ns = sbs["ns_per_step_loop"]
        P(f"### Side by side, in one run ({sbs['reps']} interleaved repetitions of the 10 s paper run, plus the alternating pairs of (a))")
        P("")
        P("| comparison | ratio: median (min–max) | per step: median |")
        P("|---|---|---|")
        aa = sbs.get("a_runs", {"ns_per_step_loop": {}, "reps": 0, "stop_s": 0})
        an = aa["ns_per_step_loop"]
        for ctl, lab in (("oftc", "OFTC"), ("fidc", "FIDC")):
            k = f"a_fmpy_ours_over_floor_{ctl}"
            per = (f"{an[f'a_{ctl}_ours']['median']:.0f} ns vs {an[f'a_{ctl}_floor']['median']:.0f} ns"
                   if an else "")
            P(f"| (a) fmpy loop, our FMUs / the same loop and calls on trivial FMUs (fmpy's floor), {lab}; "
              f"{aa['reps']} alternating pairs of {aa['stop_s']:g} s runs | **{r[k]['median']:.2f}×** "
              f"({r[k]['min']:.2f}–{r[k]['max']:.2f}) | {per} |")
            k10 = k + "_10s"
            if k10 in r:
                P(f"| (a) the same, {lab}, in the 10 s repetitions | {r[k10]['median']:.2f}× "
                  f"({r[k10]['min']:.2f}–{r[k10]['max']:.2f}) | {ns[f'fmpy_ours_{ctl}']['median']:.0f} ns vs "
                  f"{ns[f'fmpy_trivial_{ctl}']['median']:.0f} ns |")
        cb = sbs["controller_ns_in_fmpy_loop"]
        P(f"| (b) fmpy loop, PythonFMU OFTC + our arm / our OFTC + our arm | "
          f"**{r['b_loop_pythonfmu_over_ours']['median']:.1f}×** ({r['b_loop_pythonfmu_over_ours']['min']:.1f}–{r['b_loop_pythonfmu_over_ours']['max']:.1f}) | "
          f"{ns['fmpy_pythonfmu_oftc']['median']:.0f} ns vs {ns['fmpy_ours_oftc']['median']:.0f} ns |")
        if fb and "OftcController" in fb["fmus"]:
            ours = fb["fmus"]["OftcController"]["ns_per_step"]["median"]
            py = cb["pythonfmu_oftc"]["median"]
            pmin, pmax = cb["pythonfmu_oftc"]["min"], cb["pythonfmu_oftc"]["max"]
            P(f"| (b) the controller alone: PythonFMU OFTC in the fmpy loop (loop minus the loop with a trivial controller) / "
              f"our OftcController through the C ABI (`fmu_bench`) | **{py / ours:.0f}×** ({pmin / ours:.0f}–{pmax / ours:.0f}) | "
              f"{py:.0f} ns vs {ours:.0f} ns |")
            res["pythonfmu_controller_speedup"] = py / ours
        P(f"| (c) fmpy loop / native runner, loop only, OFTC | **{r['c_fmpy_over_native_loop_oftc']['median']:.1f}×** "
          f"({r['c_fmpy_over_native_loop_oftc']['min']:.1f}–{r['c_fmpy_over_native_loop_oftc']['max']:.1f}) | "
          f"{ns['fmpy_ours_oftc']['median']:.0f} ns vs {ns['native_oftc']['median']:.0f} ns |")
        P(f"| (c) the same, FIDC | **{r['c_fmpy_over_native_loop_fidc']['median']:.1f}×** "
          f"({r['c_fmpy_over_native_loop_fidc']['min']:.1f}–{r['c_fmpy_over_native_loop_fidc']['max']:.1f}) | "
          f"{ns['fmpy_ours_fidc']['median']:.0f} ns vs {ns['native_fidc']['median']:.0f} ns |")
        P(f"| (c) fmpy / native, wall time of the whole run, OFTC | **{r['c_fmpy_over_native_wall_oftc']['median']:.1f}×** "
          f"({r['c_fmpy_over_native_wall_oftc']['min']:.1f}–{r['c_fmpy_over_native_wall_oftc']['max']:.1f}) | "
          f"{sbs['wall_s']['fmpy_ours_oftc']['median']:.3f} s vs {sbs['wall_s']['native_oftc']['median']:.4f} s |")
        P("")
        for key, label in (("a_fmpy_ours_over_floor_oftc", "fmpy loop / floor, OFTC"),
                           ("a_fmpy_ours_over_floor_fidc", "fmpy loop / floor, FIDC")):
            targets.append({"what": label, "target": f"≤ {FLOOR_TARGET}×", "measured": fmt_stats(r[key], "×", 2),
                            "met": r[key]["median"] <= FLOOR_TARGET})

    # ---- scaling ---------------------------------------------------------------------------------
    if sc:
        P("### Scaling (native runner, each point a separate process)")
        P("")
        P("Cost per simulated second against the communication step (10 s runs):")
        P("")
        P("| h | OFTC + arm: ms per simulated s | ns per step | FIDC + arm: ms per simulated s | ns per step | peak RSS |")
        P("|---|---|---|---|---|---|")
        by_h = {}
        for p in sc["native_vs_step"]:
            by_h.setdefault(p["step_s"], {})[p["controller"]] = p
        for h, pts in sorted(by_h.items()):
            cells = []
            for ctl in ("oftc", "fidc"):
                p = pts.get(ctl)
                if p is None:
                    cells += ["", ""]
                elif p["status"] != "ok":
                    cells += [f"diverges at t = {p.get('failed_at_s', 0):.3g} s (fmi2Error)", ""]
                else:
                    s = p["loop_s_per_sim_s"]
                    cells += [f"{s['median'] * 1e3:.2f} ({s['min'] * 1e3:.2f}–{s['max'] * 1e3:.2f})",
                              f"{p['ns_per_step']['median']:.0f}"]
            rss = max(p["rss_mib"] for p in pts.values())
            P(f"| {h * 1e6:g} µs | " + " | ".join(cells) + f" | {rss:.1f} MiB |")
        P("")
        fit = scaling_fit(sc)
        if fit:
            res["scaling_fit"] = fit
            P("Per step, the cost is a constant part (the FMI calls, the controller) plus the plant's internal RK4 "
              f"substeps, n = ceil(h / internal_step) with internal_step = {fit['internal_step'] * 1e6:g} µs: "
              "a least-squares fit ns/step = a + b·n gives " + "; ".join(
                  f"{c.upper()}: a = {v['a']:.0f} ns, b = {v['b']:.0f} ns per substep (largest residual {v['max_rel_residual'] * 100:.0f} %)"
                  for c, v in fit["fits"].items()) + ". The cost is linear in the number of steps and substeps; "
              "per simulated second it falls with h towards b / internal_step.")
            P("")
        P("Against the run length (OFTC + arm, h = 50 µs):")
        P("")
        P("| run length | native: ms per simulated s | native peak RSS | fmpy loop: ms per simulated s | fmpy peak RSS |")
        P("|---|---|---|---|---|")
        fm = {p["stop_s"]: p for p in sc.get("fmpy_vs_length", [])}
        for p in sc["native_vs_length"]:
            s = p["loop_s_per_sim_s"]
            f = fm.get(p["stop_s"])
            fcell = (f"{f['loop_s_per_sim_s']['median'] * 1e3:.1f} | {f['rss_mib']:.0f} MiB" if f and f["status"] == "ok"
                     else " | ")
            P(f"| {p['stop_s']:g} s | {s['median'] * 1e3:.2f} ({s['min'] * 1e3:.2f}–{s['max'] * 1e3:.2f}) | "
              f"{p['rss_mib']:.1f} MiB | {fcell} |")
        P("")
        P("The native runner streams: the metrics are accumulated row by row (in numpy's summation order) and the CSV "
          "is written while stepping, so its memory does not depend on the run length. The fmpy loop records every "
          "step in arrays (by design), so its memory grows linearly.")
        P("")

    # ---- targets ------------------------------------------------------------------------------------
    P("### Targets")
    P("")
    P("| target | required | measured | met |")
    P("|---|---|---|---|")
    for t in targets:
        P(f"| {t['what']} | {t['target']} | {t['measured']} | {'yes' if t['met'] else '**no**'} |")
    P("")
    missed = [t for t in targets if not t["met"]]
    if missed and prof:
        P("Where a per-step target is missed, the profile above says why: a controller step is a few hundred "
          "instructions of arithmetic proper (four `pow` for the sig terms, one or two `sincos` for M0(q), the RK4 "
          "of the observer) plus the generic FMI layer's per-value work in `fmi2SetReal`/`fmi2GetReal` (lookup, "
          "state and causality checks, range checks, an indirect setter call per value), which is the largest "
          "single item for both controllers.")
        P("")
    res["targets"] = targets

    m = res["machine"]
    head = [
        "## Performance",
        "",
        f"Measured on {m['nproc']} cores of an `{m['cpu_model']}` (a VM; Linux {m['kernel']}), {m['rustc']}, "
        f"Python {m.get('python', '?')}, fmpy {m.get('fmpy', '?')}, numpy {m.get('numpy', '?')}, "
        f"pythonfmu {m.get('pythonfmu', '?')}, {m['valgrind']}. The machine is shared and noisy: timings are medians "
        "of repeated runs with their range; instruction counts (callgrind) are exact and repeatable; ratios are "
        "formed within one interleaved run.",
        "",
        "Reproduce everything (about 8 minutes; writes `target/bench/results.json` and this section as "
        "`target/bench/README-performance.md`):",
        "",
        "```sh",
        "tools/bench            # --quick: fewer repetitions; --no-profile: skip the symbolized profile build",
        "```",
        "",
        "Single pieces:",
        "",
        "```sh",
        "tools/package && cargo build --release --bin cosim --bin fmu_bench",
        "target/release/cosim --controller oftc --step 5e-5 --stop 10 --csv out.csv --metrics out.json   # native runner",
        "target/release/cosim --controller fidc --set plant.dist_amp[1]=0.3 --set controller.Kp=[900,900]  # any scenario",
        "target/release/fmu_bench --reps 11                     # ns/step and allocations per FMU",
        "valgrind --tool=callgrind --collect-atstart=no --compress-strings=no target/release/fmu_bench --callgrind",
        "```",
        "",
    ]
    text = "\n".join(head + lines) + "\n"
    (d / "README-performance.md").write_text(text)
    (d / "results.json").write_text(json.dumps(res, indent=1) + "\n")
    print(text)


if __name__ == "__main__":
    main()
