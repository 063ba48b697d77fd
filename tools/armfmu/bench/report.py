"""Merges the benchmark parts in target/bench into results.json and writes docs/performance.md
(the performance page, committed: a run of tools/bench rewrites it) and prints it.

Usage: python -m armfmu.bench.report [--dir target/bench] [--doc docs/performance.md] [--quick]
       python -m armfmu.bench.report --importers-only   # only the block importer-cost, from importers.json
"""

import argparse
import json
import os
import platform
import re
import subprocess
import time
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


def section_per_fmu(fb, cg, mc, targets):
    """Per-FMU ns/step, instructions and allocations (fmu_bench, callgrind, memcheck)."""
    if not fb:
        return []
    lines = ["### Per FMU, h = 50 µs, on the paper's trajectory (`fmu_bench`)", "",
             "Each FMU is loaded through the C ABI (unzip, `dlopen`) and driven alone with the inputs it receives in "
             "the paper's closed loop (OFTC + arm, FIDC + arm; Gauss–Seidel, 10 s, 200,000 steps), checked bit for bit "
             "against the closed loop. One step = `fmi2SetReal` (inputs) + `fmi2DoStep` + `fmi2GetReal` (outputs).", "",
             "| FMU | calls per step | ns per step: median (min–max over runs) | quartiles | target | instructions per "
             "step (callgrind) | set+get alone, ns | heap allocations per step |",
             "|---|---|---|---|---|---|---|---|"]
    calls = {"OftcController": "set 8, step, get 6", "FidcController": "set 10, step, get 2",
             "TwoLinkArm": "set 2, step, get 4"}
    for model in ("OftcController", "FidcController", "TwoLinkArm"):
        r = fb["fmus"].get(model)
        if not r:
            continue
        ns = r["ns_per_step"]
        ir = cg[model]["ir_per_step"] if cg and model in cg else None
        allocs = f"{r['process_allocs_per_step']:g} (process-wide), {r['host_allocs_per_step']:g} (master)"
        measured = fmt_stats(ns, " ns") + (f", {ir:,.0f} instructions" if ir else "")
        targets.append({"what": f"{model} ns/step at 50 µs", "target": f"≤ {TARGETS_NS[model]:g} ns",
                        "measured": measured, "met": ns["median"] <= TARGETS_NS[model]})
        targets.append({"what": f"{model} allocations per step", "target": "0",
                        "measured": f"{r['process_allocs_per_step']:g}",
                        "met": r["process_allocs_per_step"] == 0 and r["host_allocs_per_step"] == 0})
        runs = f", {ns['n']} runs" if ir is not None else ""
        lines.append(f"| {model} | {calls[model]} | **{ns['median']:.1f}** ({ns['min']:.1f}–{ns['max']:.1f}){runs} | "
                     f"{ns['q1']:.1f}–{ns['q3']:.1f} | ≤ {TARGETS_NS[model]:g} | "
                     f"{'n/a' if ir is None else f'{ir:,.0f}'} | {r['setget_ns']['median']:.1f} | {allocs} |")
    lines.append("")
    if not fb.get("fmu_malloc_counting", False):
        lines += ["*Note: the FMUs' own malloc calls were not visible to the counting wrappers in this run.*", ""]
    if mc:
        lines += [f"Allocations cross-checked with Valgrind memcheck: {mc['allocs_short']:,} heap allocations in a run "
                  f"of {mc['short_s']:g} s and {mc['allocs_long']:,} in one of {mc['long_s']:g} s, i.e. "
                  f"{mc['per_extra_step']:.2g} per extra FMU step (everything, FMU libraries included).", ""]
    return lines


def section_maths(maths):
    """Instructions per step of the shipped FMUs (libm) beside the same code on glibc's maths."""
    if not maths:
        return []
    lines = ["### What deterministic maths costs (`tools/bench --maths`)", "",
             "Instructions per `fmi2DoStep` with its set/get (callgrind, the paper's 10 s loops at 50 µs), the shipped "
             "FMUs (`libm`, `src/math.rs`) beside a build of the same code with glibc's maths (feature "
             "`platform-maths`, never shipped), in one run.", "",
             "| FMU | libm (shipped) | glibc's maths | ratio |", "|---|---|---|---|"]
    for model, r in maths.items():
        lines.append(f"| {model} | {r['libm']:,.0f} | {r['glibc']:,.0f} | {r['ratio']:.2f} |")
    return lines + [""]


def section_profile(prof):
    """Where the instructions go, per FMU (callgrind self cost of the unstripped build)."""
    if not prof:
        return []
    lines = ["### Where the instructions go (callgrind, self cost, unstripped copy of the same build)", ""]

    def label(f):
        return "the bench's replay loop" if f["object"] == "fmu_bench" else f"`{f['function']}`"

    for model in ("OftcController", "FidcController", "TwoLinkArm"):
        if model not in prof:
            continue
        p = prof[model]
        parts = ", ".join(f"{label(f)} {f['ir_per_step']:.0f} ({100 * f['share']:.0f} %)"
                          for f in p["top"][:7] if f["ir_per_step"] >= 1)
        # the maths: a system libm object, or the libm crate linked into the FMU
        libm = sum(f["ir_per_step"] for f in p["top"]
                   if f["object"].startswith("libm") or f["function"].startswith("libm::"))
        fmi = sum(f["ir_per_step"] for f in p["top"] if f["function"] in ("fmi2SetReal", "fmi2GetReal"))
        parts += (f". libm (pow, sin, cos) {libm:.0f} = {100 * libm / p['ir_per_step']:.0f} %, "
                  f"the set/get calls {fmi:.0f} = {100 * fmi / p['ir_per_step']:.0f} %")
        lines.append(f"- **{model}** ({p['ir_per_step']:.0f} per step): {parts}")
    return lines + ["", "`fmi2SetReal`/`fmi2GetReal`/`fmi2DoStep` include what is inlined into them (the generic FMI "
                    "layer's checks, the model's step); `pow`, `sincos`, `sin` are the maths library's.", ""]


def section_native(sbs, sc, bw, targets):
    """The native runner's wall time, with and without CSV, and its bitwise agreement with fmpy."""
    if not sbs:
        return section_bitwise(bw, targets)
    n, nf = sbs["wall_s"]["native_oftc"], sbs["wall_s"]["native_fidc"]
    loop = sbs["ns_per_step_loop"]
    lines = ["### The native runner (`cosim`), the paper's 10 s run at 50 µs", "",
             f"- OFTC + arm: wall time {fmt_stats(n, ' s', 4)} over {n['n']} runs (load, unzip, dlopen, instantiate, "
             f"initialize, 200,000 steps, free; metrics computed on the fly), loop "
             f"{fmt_stats(loop['native_oftc'], ' ns/step')}; whole process "
             f"{fmt_stats(sbs['native_process_s']['native_oftc'], ' s', 4)}.",
             f"- FIDC + arm: wall time {fmt_stats(nf, ' s', 4)}, loop {fmt_stats(loop['native_fidc'], ' ns/step')}."]
    targets.append({"what": "native runner, paper run wall time", "target": f"≤ {WALL_TARGET_S} s",
                    "measured": fmt_stats(n, " s", 4), "met": n["median"] <= WALL_TARGET_S})
    if sc and sc.get("native_paper_with_csv"):
        c = sc["native_paper_with_csv"]
        lines.append(f"- With the whole trajectory written as CSV (`--csv`, {c['csv_bytes'] / 1e6:.0f} MB, 200,001 rows, "
                     f"formatted on a writer thread): wall {fmt_stats(c['wall_s'], ' s', 3)}.")
    return lines + section_bitwise(bw, targets)[2:]


def section_bitwise(bw, targets):
    """The native master's results against the fmpy loop's, bit for bit."""
    if not bw:
        return []
    ok = all(v["bitwise_equal"] and v["metrics_equal"] for v in bw.values())
    targets.append({"what": "native results = fmpy results", "target": "bit-identical",
                    "measured": "bit-identical" if ok else "different", "met": ok})
    return ["### The native runner (`cosim`) against the fmpy loop", "",
            f"- Results against the fmpy loop over the same FMUs, full 10 s runs: "
            f"{'every recorded signal and every metric bit-identical' if ok else 'DIFFERENT'} (OFTC and FIDC).", ""]


def ratio_cell(r, digits):
    return f"{r['median']:.{digits}f}× ({r['min']:.{digits}f}–{r['max']:.{digits}f})"


def section_side_by_side(sbs, fb, res, targets):
    """Ratios formed within one interleaved run: fmpy floor, PythonFMU, native runner."""
    if not sbs:
        return []
    r, ns = sbs["ratios"], sbs["ns_per_step_loop"]
    aa = sbs.get("a_runs", {"ns_per_step_loop": {}, "reps": 0, "stop_s": 0})
    an = aa["ns_per_step_loop"]
    lines = [f"### Side by side, in one run ({sbs['reps']} interleaved repetitions of the 10 s paper run, plus the "
             "alternating pairs of (a))", "", "| comparison | ratio: median (min–max) | per step: median |", "|---|---|---|"]
    for ctl, lab in (("oftc", "OFTC"), ("fidc", "FIDC")):
        k = f"a_fmpy_ours_over_floor_{ctl}"
        per = f"{an[f'a_{ctl}_ours']['median']:.0f} ns vs {an[f'a_{ctl}_floor']['median']:.0f} ns" if an else ""
        lines.append(f"| (a) fmpy loop, our FMUs / the same loop and calls on trivial FMUs (fmpy's floor), {lab}; "
                     f"{aa['reps']} alternating pairs of {aa['stop_s']:g} s runs | **{ratio_cell(r[k], 2)}** | {per} |")
        if k + "_10s" in r:
            lines.append(f"| (a) the same, {lab}, in the 10 s repetitions | {ratio_cell(r[k + '_10s'], 2)} | "
                         f"{ns[f'fmpy_ours_{ctl}']['median']:.0f} ns vs {ns[f'fmpy_trivial_{ctl}']['median']:.0f} ns |")
    lines.append(f"| (b) fmpy loop, PythonFMU OFTC + our arm / our OFTC + our arm | "
                 f"**{ratio_cell(r['b_loop_pythonfmu_over_ours'], 1)}** | "
                 f"{ns['fmpy_pythonfmu_oftc']['median']:.0f} ns vs {ns['fmpy_ours_oftc']['median']:.0f} ns |")
    if fb and "OftcController" in fb["fmus"]:
        ours = fb["fmus"]["OftcController"]["ns_per_step"]["median"]
        py = sbs["controller_ns_in_fmpy_loop"]["pythonfmu_oftc"]
        lines.append(f"| (b) the controller alone: PythonFMU OFTC in the fmpy loop (loop minus the loop with a trivial "
                     f"controller) / our OftcController through the C ABI (`fmu_bench`) | **{py['median'] / ours:.0f}×** "
                     f"({py['min'] / ours:.0f}–{py['max'] / ours:.0f}) | {py['median']:.0f} ns vs {ours:.0f} ns |")
        res["pythonfmu_controller_speedup"] = py["median"] / ours
    for ctl, lab in (("oftc", "fmpy loop / native runner, loop only, OFTC"), ("fidc", "the same, FIDC")):
        lines.append(f"| (c) {lab} | **{ratio_cell(r[f'c_fmpy_over_native_loop_{ctl}'], 1)}** | "
                     f"{ns[f'fmpy_ours_{ctl}']['median']:.0f} ns vs {ns[f'native_{ctl}']['median']:.0f} ns |")
    lines += [f"| (c) fmpy / native, wall time of the whole run, OFTC | **{ratio_cell(r['c_fmpy_over_native_wall_oftc'], 1)}** | "
              f"{sbs['wall_s']['fmpy_ours_oftc']['median']:.3f} s vs {sbs['wall_s']['native_oftc']['median']:.4f} s |", ""]
    for key, label in (("a_fmpy_ours_over_floor_oftc", "fmpy loop / floor, OFTC"),
                       ("a_fmpy_ours_over_floor_fidc", "fmpy loop / floor, FIDC")):
        targets.append({"what": label, "target": f"≤ {FLOOR_TARGET}×", "measured": fmt_stats(r[key], "×", 2),
                        "met": r[key]["median"] <= FLOOR_TARGET})
    return lines


def step_cells(pts):
    """The two controllers' cells of one row of the step-scaling table."""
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
    return cells


def section_scaling(sc, res):
    """Cost against the communication step (with the substep fit) and against the run length."""
    if not sc:
        return []
    lines = ["### Scaling (native runner, each point a separate process)", "",
             "Cost per simulated second against the communication step (10 s runs):", "",
             "| h | OFTC + arm: ms per simulated s | ns per step | FIDC + arm: ms per simulated s | ns per step | peak RSS |",
             "|---|---|---|---|---|---|"]
    by_h = {}
    for p in sc["native_vs_step"]:
        by_h.setdefault(p["step_s"], {})[p["controller"]] = p
    for h, pts in sorted(by_h.items()):
        rss = max(p["rss_mib"] for p in pts.values())
        lines.append(f"| {h * 1e6:g} µs | " + " | ".join(step_cells(pts)) + f" | {rss:.1f} MiB |")
    lines.append("")
    fit = scaling_fit(sc)
    if fit:
        res["scaling_fit"] = fit
        lines += ["Per step, the cost is a constant part (the FMI calls, the controller) plus the plant's internal RK4 "
                  f"substeps, n = ceil(h / internal_step) with internal_step = {fit['internal_step'] * 1e6:g} µs: "
                  "a least-squares fit ns/step = a + b·n gives " + "; ".join(
                      f"{c.upper()}: a = {v['a']:.0f} ns, b = {v['b']:.0f} ns per substep (largest residual "
                      f"{v['max_rel_residual'] * 100:.0f} %)" for c, v in fit["fits"].items()) + ".", ""]
    lines += ["Against the run length (OFTC + arm, h = 50 µs):", "",
              "| run length | native: ms per simulated s | native peak RSS | fmpy loop: ms per simulated s | fmpy peak RSS |",
              "|---|---|---|---|---|"]
    fm = {p["stop_s"]: p for p in sc.get("fmpy_vs_length", [])}
    for p in sc["native_vs_length"]:
        s, f = p["loop_s_per_sim_s"], fm.get(p["stop_s"])
        fcell = f"{f['loop_s_per_sim_s']['median'] * 1e3:.1f} | {f['rss_mib']:.0f} MiB" if f and f["status"] == "ok" else " | "
        lines.append(f"| {p['stop_s']:g} s | {s['median'] * 1e3:.2f} ({s['min'] * 1e3:.2f}–{s['max'] * 1e3:.2f}) | "
                     f"{p['rss_mib']:.1f} MiB | {fcell} |")
    return lines + ["", "The native runner streams (its memory does not depend on the run length); the fmpy loop records "
                    "every step in arrays, so its memory grows linearly.", ""]


def section_study(st):
    """Study throughput on dask (tools/study --bench --json target/bench/study.json), if measured."""
    if not st:
        return []
    s = st["summary"]
    rps = s["runs_per_s"]
    return ["### Studies on dask (`tools/study --bench`)", "",
            f"{st['raw']['m']} OFTC 10 s runs per measurement, medians of {len(st['raw']['bare'])} repeats:", "",
            "| | figure |", "|---|---|",
            f"| bare native runner, serial | {s['bare_runner_s']:.3f} s per run ({rps['bare_runner_serial']:.1f} runs/s) |",
            f"| one study task, serial | {s['task_cost_s']:.3f} s ({rps['task_serial']:.1f} runs/s): "
            f"**{s['task_vs_bare_runner']:.2f} × the bare runner** |",
            f"| LocalCluster, 1 worker / 2 workers | {rps['1_worker']:.2f} / {rps['2_workers']:.2f} runs/s: "
            f"2 workers = {s['speedup_2_vs_1']:.2f} × 1 |", ""]


IMPORTER_BLOCK = "importer-cost"
IMPORTER_HEADING = "### The importers, each against its floor"


def importer_rows(legs):
    """One table row per importer leg of importers.json: wall-time and CPU-time figures."""
    rows = []
    for leg, r in legs.items():
        wall, cpu = r["ns_per_step"], r["cpu"]
        basis = cpu or r  # the split into importer and FMUs: on CPU time where measured
        # the floor's share of a step, from the paired ratio: above half when ours / floor < 2
        own, share = basis["fmus_ns_per_step"], 100 / basis["ratio"]["median"]
        part = "the importer (floor)" if share >= 50 else "the FMUs' work"
        cpu_cells = (f"{cpu['ns_per_step']['ours']['median']:.0f} / {cpu['ns_per_step']['floor']['median']:.0f} "
                     f"| **{ratio_cell(cpu['ratio'], 2)}**") if cpu else "– | –"
        rows.append(f"| {leg} | {r['version']} | {wall['ours']['median']:.0f} / {wall['floor']['median']:.0f} "
                    f"| {ratio_cell(r['ratio'], 2)} | {cpu_cells} | {fmt_stats(own, digits=0)}{'' if cpu else ' (wall)'} "
                    f"| {part}, {share:.0f} % |")
    return rows


# how each importer drives the FMI calls of a step (what its floor is made of)
IMPORTER_CALLS = {
    "fmpy": "a Python loop, one ctypes call per FMI function",
    "libcosim": "C++, the FMUs stepped in a thread pool, every connection transferred after the step",
    "Ecos": "C++, one call steps all",
    "OMSimulator": "C++ (oms-ma), one call simulates the whole run",
    "container": "a Python loop calling the container's doStep + getReal (10 outputs); inside, its compiled "
                 "scheduler, one thread (the toolbox's default)",
    "cosim": "Rust, one process runs the whole loop",
}


def importer_reading(legs):
    """What the table says about where a step's time goes: the importer's floor against the FMUs' work."""
    native = legs.get("cosim")
    lines = ["How each importer makes a step's calls: " + "; ".join(
        f"{leg}: {IMPORTER_CALLS[leg]}" for leg in legs if leg in IMPORTER_CALLS) + "."]
    if native:
        own = (native["cpu"] or native)["fmus_ns_per_step"]
        lines += ["", f"Ours − floor is what our FMUs' work costs in each importer; in the native master, which adds "
                  f"least around the calls, it is {fmt_stats(own, ' ns', 0)}. The larger part column says which "
                  "dominates a step (the median ratio; CPU time where measured): the importer's own per-step cost "
                  "(its floor) or the FMUs' work. "
                  "Where the min–max of a ratio spans 1, the machine's noise exceeds the FMUs' share in that importer."]
    return lines


def section_importers(imp):
    """The per-step cost of the OFTC loop in each importer beside its floor (armfmu.bench.importers)."""
    if not imp:
        return []
    load = ", ".join(f"{x:.1f}" for x in imp["loadavg"])
    lines = [
        f"<!-- generated:{IMPORTER_BLOCK} -->",
        "Command: `tools/bench --importers` (`python -m armfmu.bench.importers`). The paper's OFTC loop as packaged "
        f"(`target/ssp/{imp['system']}.ssp`: OftcController with its bound preset `paper.ssv`, TwoLinkArm, the sine "
        f"reference; h = {imp['step_s'] * 1e6:g} µs), stepped {imp['scheme'].capitalize()}-style, {imp['stop_s']:g} s = "
        f"{imp['steps']:,} communication steps per run, in each importer; its floor: the same importer, package and "
        "calls with every FMU replaced by the trivial FMU (`tools/bench.d/trivial_fmu`: the real modelDescription.xml, "
        f"calls that only copy values). {imp['reps']} repetitions, ours and the floor interleaved (alternating "
        "order), each run in a fresh process that times the stepping alone (after initialization), in wall time and "
        "in the process's CPU time (all its threads; not lengthened while other processes hold the cores, so "
        "steadier on a loaded machine; the native master runs as another process: wall time only); ns per "
        "communication step, medians; ratios median (min–max); the ratio and ours − floor (the FMUs' own work in "
        f"that importer) formed within each repetition. Measured {imp['date']} on {imp['nproc']} cores, load average {load} at the "
        f"end; the measurement took {imp['wall_s']:.0f} s.",
        "",
        "Some legs alone, once `tools/bench --importers` has built the trivial FMU and its venv: "
        "`target/bench/venv/bin/python -m armfmu.bench.importers --legs libcosim,Ecos --reps 5 --stop 0.5 "
        "--out target/bench/importers.json`, then `target/bench/venv/bin/python -m armfmu.bench.report "
        "--importers-only` (this block).",
        "",
        "| importer | version | wall ns/step, ours / floor | ratio ours / floor, wall | CPU ns/step, ours / floor "
        "| ratio ours / floor, CPU | ours − floor, ns/step (CPU) | larger part of a step (floor / ours) |",
        "|---|---|---|---|---|---|---|---|",
        *importer_rows(imp["legs"]),
        "",
        *importer_reading(imp["legs"]),
    ]
    if imp["skipped"]:
        lines += ["", "Not run here:", ""] + [f"- {leg}: {why}" for leg, why in imp["skipped"].items()]
    return [IMPORTER_HEADING, ""] + lines + [f"<!-- /generated:{IMPORTER_BLOCK} -->", ""]


def write_block(page: Path, name: str, section: list):
    """Replace the generated block ``name`` of ``page`` by the one in ``section`` (its heading, the
    markers and what is between them), or append the whole section where the page has none."""
    text = page.read_text()
    start, end = f"<!-- generated:{name} -->", f"<!-- /generated:{name} -->"
    block = "\n".join(section[section.index(start):section.index(end) + 1])
    pattern = re.compile(re.escape(start) + ".*?" + re.escape(end), re.S)
    if pattern.search(text):
        text = pattern.sub(lambda _: block, text)
    else:
        text = text.rstrip("\n") + "\n\n" + "\n".join(section).rstrip("\n") + "\n"
    page.write_text(text)


def section_targets(targets, prof):
    lines = ["### Targets", "", "| target | required | measured | met |", "|---|---|---|---|"]
    lines += [f"| {t['what']} | {t['target']} | {t['measured']} | {'yes' if t['met'] else '**no**'} |" for t in targets]
    lines.append("")
    if any(not t["met"] for t in targets) and prof:
        lines += ["Where a per-step target is missed, the profile above says why: a controller step is a few hundred "
                  "instructions of arithmetic proper (four `pow` for the sig terms, one or two `sincos` for M0(q), the "
                  "RK4 of the observer) plus the generic FMI layer's per-value work in `fmi2SetReal`/`fmi2GetReal` "
                  "(lookup, state and causality checks, range checks, an indirect setter call per value).", ""]
    return lines


def header(m, quick):
    """Title, how to reproduce, and the machine and its load while measuring."""
    load = ", ".join(f"{x:.1f}" for x in m["loadavg"]) if m.get("loadavg") else "?"
    return [
        "# Performance",
        "",
        "Written by `tools/bench` (`armfmu.bench.report`); every figure below is from the run described here. "
        "Rerun it to measure your machine:",
        "",
        "```sh",
        "tools/bench            # --quick: fewer repetitions; --no-profile: skip the symbolized profile build",
        "tools/bench --maths    # only what the deterministic maths costs",
        "tools/bench --importers   # only the importers against their floors (fmpy, libcosim, Ecos, OMSimulator, ...)",
        "tools/study --bench --json target/bench/study.json   # study throughput (this page shows it when present)",
        "```",
        "",
        "It writes `target/bench/*.json` (merged into `target/bench/results.json`) and this page. Single pieces:",
        "",
        "```sh",
        "tools/package && cargo build --release --bin cosim --bin fmu_bench",
        "target/release/cosim --controller oftc --stop 10      # the native master on the paper's OFTC loop",
        "target/release/fmu_bench --reps 11                     # ns/step and allocations per FMU",
        "valgrind --tool=callgrind --collect-atstart=no --compress-strings=no target/release/fmu_bench --callgrind",
        "```",
        "",
        f"**This run** ({m['date']}{', `--quick`: fewer repetitions' if quick else ''}): {m['nproc']} cores of an "
        f"`{m['cpu_model']}` (Linux {m['kernel']}), load average {load} at the end, {m['rustc']}, "
        f"Python {m.get('python', '?')}, fmpy {m.get('fmpy', '?')}, numpy {m.get('numpy', '?')}, "
        f"pythonfmu {m.get('pythonfmu', '?')}, {m['valgrind']}. Timings depend on the machine and on what else runs: "
        "they are medians of repeated runs with their range; instruction counts (callgrind) are exact and "
        "repeatable; ratios are formed within one interleaved run.",
        "",
    ]


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--dir", default=str(ROOT / "target" / "bench"))
    ap.add_argument("--doc", default=str(ROOT / "docs" / "performance.md"), help="the page to write")
    ap.add_argument("--quick", action="store_true", help="the run used fewer repetitions (said on the page)")
    ap.add_argument("--importers-only", action="store_true",
                    help=f"only rewrite the block {IMPORTER_BLOCK} of the page from importers.json")
    a = ap.parse_args(argv)
    d = Path(a.dir)
    if a.importers_only:
        section = section_importers(load(d, "importers.json"))
        assert section, f"no importers.json in {d}: run python -m armfmu.bench.importers first"
        write_block(Path(a.doc), IMPORTER_BLOCK, section)
        print("\n".join(section))
        return
    res = {"machine": dict(machine(), loadavg=list(os.getloadavg()), date=time.strftime("%Y-%m-%d")),
           **{k: load(d, f"{k}.json") for k in ("fmu_bench", "callgrind", "profile", "memcheck", "bitwise",
                                                  "side_by_side", "scaling", "maths", "study", "importers")}}
    targets = []
    lines = section_per_fmu(res["fmu_bench"], res["callgrind"], res["memcheck"], targets)
    lines += section_maths(res["maths"]) + section_profile(res["profile"])
    lines += section_native(res["side_by_side"], res["scaling"], res["bitwise"], targets)
    lines += section_side_by_side(res["side_by_side"], res["fmu_bench"], res, targets)
    lines += section_scaling(res["scaling"], res) + section_importers(res["importers"]) + section_study(res["study"])
    lines += section_targets(targets, res["profile"])
    absent = [f"`{k}.json`" for k in ("fmu_bench", "callgrind", "profile", "memcheck", "bitwise", "side_by_side",
                                      "scaling") if res[k] is None]
    if absent:
        lines += [f"Not measured in this run (no {', '.join(absent)} in `{d}`): its sections are left out.", ""]
    res["targets"] = targets
    text = "\n".join(header(res["machine"], a.quick) + lines)
    Path(a.doc).write_text(text)
    (d / "results.json").write_text(json.dumps(res, indent=1) + "\n")
    print(text)


if __name__ == "__main__":
    main()
