"""The paper's experiment: OFTC + HGO vs FIDC on the 2-joint arm, as FMI co-simulations.

Runs the closed loops (Gauss–Seidel, controller first, communication step 50 us, 10 s):
the paper's "OFTC + HGO (paper)", "OFTC + HGO + observer friction" and "FIDC", then the
beyond-the-paper configurations of OftcController (docs/results.md), and the ablation runs
(what did not work); prints the tables, writes <out>/metrics.json, <out>/metrics.csv and the
figures fig2_tracking.png, fig3_velocity_error.png, fig4_tracking_error.png, fig5_torque.png;
the robustness runs (changed plant); then the communication-step sweep (armfmu.sweep:
sweep.json, sweep.csv, sweep.png) and the comparison with the independent scipy integration
(armfmu.verify: verification.json), and the robustness matrix of every preset over masters, steps
and plants (armfmu.robustness: metrics.json "robustness_matrix", robustness_matrix.png), and a small
out-of-sample study of law 2 (armfmu.study ``outofsample``, ``--outofsample-draws`` draws:
outofsample/report.md, summary.json, ecdf_ratio.png; the full study is ``tools/study outofsample``).
Controllers are the presets of fmu/*_controller/presets, the changed plants the scenarios of
fmu/two_link_arm/presets (armfmu.scenarios).

Usage: python -m armfmu.experiment [--out DIR] [--step H] [--stop T] [--fmu-dir DIR]
                                   [--no-figures] [--no-sweep] [--no-verify] [--no-matrix] [--paper-only]
                                   [--outofsample-draws N]
                                   [--workers N] [--scheduler ADDRESS] [--backend native|fmpy]
Every run (and the six independent integrations of the verification) goes to a dask
LocalCluster of ``--workers`` processes (default 2) through armfmu.study, with the native
runner (target/release/cosim) by default; ``--workers 0`` runs them one after the other here.
(tools/run-experiment builds the FMUs and the venv first, then runs this.)
Exit status: 0 if every run of the paper and beyond-paper tables completed, 2 otherwise
(ablation runs are expected to fail or oscillate and do not count).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path
from types import SimpleNamespace

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

from . import plots, results_doc, scenarios, study, sweep  # noqa: E402
from . import robustness as robustness_matrix  # noqa: E402
from .fmi import CosimError, status_name  # noqa: E402
from .master import SCHEMES, run_closed_loop  # noqa: E402
from .metrics import metrics  # noqa: E402
from .paths import DEFAULT_FMU_DIR, DEFAULT_OUT, MODELS, fmu_path  # noqa: E402

PAPER_RUNS = ["oftc", "oftc_friction", "fidc"]
BEYOND_RUNS = ["oftc_tuned", "oftc_eso", "oftc_beyond"]
RUNS = PAPER_RUNS + BEYOND_RUNS
FIGURE_RUNS = PAPER_RUNS + ["oftc_beyond"]
SWEEP_RUNS = sweep.CONTROLLERS

# Ablation and sensitivity of the beyond-paper configuration (what did not work, and what each
# ingredient brings): key -> (label, base preset, parameter overrides on top of it, what it shows)
ABLATION = {
    "hgo_fast": ("plain HGO tuned, eps 2 ms", "oftc",
                 {"epsilon": 0.002, "h1": 2.0, "h2": 1.0, "observer_friction": True, "friction_compensation": True},
                 "tuning alone: a faster plain HGO falls into a torque limit cycle"),
    "eso_fast_s1": ("ext. HGO eps 2 ms, s 1, Kd 50", "oftc_beyond", dict(model_inertia_scale=1.0, Kd=[50.0, 50.0]),
                    "fast extended HGO with the nominal inertia (s lambda(M^-1 M0) up to 41 > h1 h2/h3 = 9): torque limit cycle "
                    "at the 250 N.m saturation (without tau_max the co-simulation diverges at t = 0.3 s)"),
    "eso_s1": ("ext. HGO eps 2 ms, s 1", "oftc_beyond", dict(model_inertia_scale=1.0),
               "the same with Kd 12.5: large torque limit cycle"),
    "eso_s03": ("ext. HGO eps 2 ms, s 0.3", "oftc_beyond", dict(model_inertia_scale=0.3),
                "inertia scale above the Routh-Hurwitz bound s < 9/41 = 0.22 (Kd 12.5): limit cycle"),
    "eso_s03_h3": ("ext. HGO eps 2 ms, s 0.3, h3 0.5", "oftc_beyond", dict(model_inertia_scale=0.3, h3=0.5),
                   "lowering h3 to relax that bound (h1 h2/h3 = 18) does not widen the window: limit cycle"),
    "eso_kd50_s015": ("ext. HGO eps 2 ms, s 0.15, Kd 50", "oftc_beyond", dict(Kd=[50.0, 50.0], model_inertia_scale=0.15),
                      "paper's Kd with a small scale: loop gain too high for 50 us sampling, limit cycle"),
    "eso_kd50_s03": ("ext. HGO eps 2 ms, s 0.3, Kd 50", "oftc_beyond", dict(Kd=[50.0, 50.0], model_inertia_scale=0.3),
                     "paper's Kd works in a narrow window (s 0.27-0.35) but tracks only up to 50 us and peaks at 228 N.m"),
    "eso_no_f0": ("ext. HGO eps 2 ms, no friction model", "oftc_beyond",
                  dict(observer_friction=False, friction_compensation=False),
                  "without the nominal friction in observer and law: 3x the error (sigma_hat carries the Coulomb steps)"),
    "eso_eps3": ("ext. HGO eps 3 ms", "oftc_beyond", dict(epsilon=0.003), "error grows as eps^2"),
    "eso_eps15": ("ext. HGO eps 1.5 ms", "oftc_beyond", dict(epsilon=0.0015), "error shrinks as eps^2"),
}

# Robustness (the paper's claim): the plant scenarios of fmu/two_link_arm/presets, in this order
ROBUSTNESS_SCENARIOS = ["disturbance x5", "friction x2", "inertia x2", "inertia x0.7", "inertia x0.5"]
ROBUSTNESS_RUNS = ["oftc", "oftc_friction", "fidc", "oftc_beyond"]

# (metric key, header, unit, number format)
COLUMNS = [
    ("rms_e_0_10", "RMS e {0}", "rad", "{:.3e}"),
    ("rms_e_2_10", "RMS e {2}", "rad", "{:.3e}"),
    ("max_abs_e_2_10", "max|e| {2}", "rad", "{:.3e}"),
    ("peak_abs_tau", "peak|tau|", "N.m", "{:.4g}"),
    ("rms_tau", "RMS tau", "N.m", "{:.4g}"),
    ("rms_obs_qd_err", "RMS(qd-qd_hat) {0.5}", "rad/s", "{:.3e}"),
    ("peak_obs_qd_err_0_01", "max|qd-qd_hat| 0-0.1 s", "rad/s", "{:.4g}"),
    ("hf_tau", "HF tau {2}", "N.m", "{:.3g}"),
]


def fmt_time(x):
    return f"{x:g}"


def table(rows, stop):
    """Aligned text table: one row per run, two columns (joint 1, joint 2) per metric."""
    windows = {"{0}": f"0-{fmt_time(stop)} s", "{2}": f"2-{fmt_time(stop)} s",
               "{0.5}": f"0.5-{fmt_time(stop)} s"}
    heads = []
    for _, head, unit, _ in COLUMNS:
        for k, v in windows.items():
            head = head.replace(k, v)
        heads.append(f"{head} [{unit}]")
    label_w = max(len("controller"), *(len(r["label"]) for r in rows))
    cell_w = 10
    group_w = [max(2 * cell_w + 1, len(h)) for h in heads]
    line1 = "controller".ljust(label_w) + " | " + " | ".join(h.center(w) for h, w in zip(heads, group_w)) + " | wall [s]"
    line2 = " " * label_w + " | " + " | ".join(
        ("joint 1".rjust(cell_w) + " " + "joint 2".rjust(cell_w)).rjust(w) for w in group_w) + " |"
    out = [line1, line2, "-" * len(line1)]
    for r in rows:
        if r["status"] != "ok":
            out.append(r["label"].ljust(label_w) + " | " + f"FAILED: {r['error_short']}")
            continue
        cells = []
        for (key, _, _, f), w in zip(COLUMNS, group_w):
            v = r[key]
            if v is None or v == [None, None]:
                s = "n/a".rjust(cell_w) + " " + "n/a".rjust(cell_w)
            else:
                s = " ".join(f.format(x).rjust(cell_w) for x in v)
            cells.append(s.rjust(w))
        out.append(r["label"].ljust(label_w) + " | " + " | ".join(cells) + f" | {r['wall_time_s']:8.2f}")
    return "\n".join(out)


def flat_row(r):
    row = {k: r.get(k) for k in ("controller", "label", "status", "scheme", "step_s", "stop_s")}
    for key, *_ in COLUMNS:
        v = r.get(key)
        for j in (0, 1):
            row[f"{key}_j{j + 1}"] = None if v is None else v[j]
    row["wall_time_s"] = r.get("wall_time_s")
    row["error"] = r.get("error")
    return row


class Progress:
    """Progress bar on stderr for a run that takes more than ``delay`` seconds: nothing is
    shown for shorter runs; on a terminal one line redrawn in place, otherwise a line at
    25 %, 50 %, 75 %. Call it as ``progress(steps_done, n)`` (the master's progress callback)."""

    def __init__(self, label, stream=None, delay=1.0, width=30):
        self.label, self.delay, self.width = label, delay, width
        self.stream = stream if stream is not None else sys.stderr
        self.t0 = time.perf_counter()
        self.tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self.shown = False
        self.quarter = 0

    def __call__(self, k, n):
        elapsed = time.perf_counter() - self.t0
        if elapsed < self.delay:
            return
        frac = k / n if n else 1.0
        if self.tty:
            bar = "#" * int(round(self.width * frac))
            self.stream.write(f"\r  {self.label} [{bar:<{self.width}s}] {100 * frac:3.0f} % {elapsed:5.1f} s")
            self.stream.flush()
            self.shown = True
        elif int(4 * frac) > self.quarter and frac < 1.0:
            self.quarter = int(4 * frac)
            print(f"  {self.label}: {25 * self.quarter} % ({elapsed:.1f} s)", file=self.stream, flush=True)
            self.shown = True

    def close(self):
        if self.shown and self.tty:
            self.stream.write("\r" + " " * (len(self.label) + self.width + 22) + "\r")
            self.stream.flush()


observer_peak = study.observer_peak


def run_rows(configs, args, results, tag):
    """Run each (key, label, controller, params[, plant params]); returns metric rows (failed
    runs included)."""
    rows = []
    for i, (key, label, controller, params, *plant) in enumerate(configs, start=1):
        plant_params = plant[0] if plant else None
        head = f"[{tag} {i}/{len(configs)}] {label}"
        bar = Progress(head)
        t0 = time.perf_counter()
        try:
            r = run_closed_loop(controller, step=args.step, stop=args.stop, fmu_dir=args.fmu_dir,
                                controller_params=params, plant_params=plant_params, progress=bar)
        except CosimError as err:
            bar.close()
            print(f"{head}: FAILED after {time.perf_counter() - t0:.1f} s: {err.model} {err.function} "
                  f"-> {status_name(err.status)} at t = {err.time:.6g} s", file=sys.stderr, flush=True)
            results[key] = None
            short = f"{err.model} {err.function} -> {status_name(err.status)} at t = {err.time:.6g} s"
            rows.append({"controller": key, "label": label, "status": "failed", "scheme": "gauss-seidel",
                         "step_s": args.step, "stop_s": args.stop, "error": str(err),
                         "error_short": short, "failed_at_s": err.time, "parameters": params or {}})
            continue
        bar.close()
        print(f"{head}: done in {r.wall_time:.1f} s", file=sys.stderr, flush=True)
        results[key] = r
        m = metrics(r)
        m["peak_obs_qd_err_0_01"] = observer_peak(r)
        m["hf_tau"] = sweep.hf_torque(r) if r.t[-1] > 2.0 + 2 * sweep.SMOOTH_WINDOW else None
        rows.append(_ok_row(m, key, label, controller, params, plant_params))
    return rows


def rows_from_outcomes(configs, args, results, outcomes, tag):
    """The rows of ``run_rows`` from runs done on the cluster (``outcomes``: task id -> outcome
    of armfmu.study.run_task): the same dicts, in the same order."""
    rows = []
    for i, (key, label, controller, params, *plant) in enumerate(configs, start=1):
        plant_params = plant[0] if plant else None
        head = f"[{tag} {i}/{len(configs)}] {label}"
        o = outcomes[_task(controller, args, params, plant_params)["id"]]
        if o["status"] != "ok":
            short = f"{o['model']} {o['function']} -> {status_name(o['fmi_status'])} at t = {o['failed_at_s']:.6g} s"
            print(f"{head}: FAILED after {o['wall_time_s']:.1f} s: {short}", file=sys.stderr, flush=True)
            results[key] = None
            rows.append({"controller": key, "label": label, "status": "failed", "scheme": "gauss-seidel",
                         "step_s": args.step, "stop_s": args.stop, "error": o["error"],
                         "error_short": short, "failed_at_s": o["failed_at_s"], "parameters": params or {}})
            continue
        results[key] = o["result"]
        m = {k: v for k, v in o["metrics"].items() if k != "growth"}
        rows.append(_ok_row(m, key, label, controller, params, plant_params))
    return rows


def _ok_row(m, key, label, controller, params, plant_params):
    """A successful run's row: its metrics ``m`` and what identifies the run (the same keys in the
    serial and the cluster job)."""
    m = dict(m)
    m.update(controller=key, label=label, status="ok", error=None, preset=controller,
             parameters=dict(scenarios.preset(controller).parameters, **(params or {})))
    if plant_params:
        m["plant_parameters"] = plant_params
    return m


def _task(controller, args, params=None, plant_params=None, step=None, scheme="gauss-seidel"):
    return study.make_task(controller, args.step if step is None else step, args.stop, scheme=scheme,
                           controller_params=params, plant_params=plant_params)


def _sweep_indicators(m):
    keys = ("rms_e_2_10", "max_abs_e_2_10", "peak_abs_tau", "rms_tau", "rms_obs_qd_err", "hf_tau", "growth")
    return {k: m[k] for k in keys}


def robustness_table(nominal_rows, scenario_rows):
    """controller x scenario: RMS e over [2, stop] joint 1/joint 2 (or FAILED)."""
    names = ["nominal"] + list(scenario_rows)
    cols = {"nominal": {r["controller"]: r for r in nominal_rows}}
    cols.update({k: {r["controller"]: r for r in v} for k, v in scenario_rows.items()})
    lw = max(len(scenarios.label(c)) for c in ROBUSTNESS_RUNS)
    cw = 19
    out = ["RMS e 2-end [rad] j1/j2".ljust(lw) + " | " + " | ".join(n.center(cw) for n in names)]
    out.append("-" * len(out[0]))
    for c in ROBUSTNESS_RUNS:
        cells = []
        for n in names:
            r = cols[n].get(c)
            if r is None:
                cells.append("".center(cw))
            elif r["status"] != "ok":
                cells.append(f"FAILED t={r['failed_at_s']:.3g}".center(cw))
            else:
                cells.append(("%.2e/%.2e" % tuple(r["rms_e_2_10"])).center(cw))
        out.append(scenarios.label(c).ljust(lw) + " | " + " | ".join(cells))
    return "\n".join(out)


def ratios(rows, ref="fidc"):
    """RMS e [2, stop] of each run divided by FIDC's, per joint."""
    by = {r["controller"]: r for r in rows if r["status"] == "ok" and r.get("rms_e_2_10") not in (None, [None, None])}
    if ref not in by:
        return {}
    base = by[ref]["rms_e_2_10"]
    return {k: [a / b for a, b in zip(r["rms_e_2_10"], base)] for k, r in by.items()}


def parse_args(argv=None):
    """The job's options; without the native runner the cluster runs fall back to fmpy."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="output directory (default: <repo>/out)")
    ap.add_argument("--step", type=float, default=5e-5, help="communication step [s] (default 5e-5)")
    ap.add_argument("--stop", type=float, default=10.0, help="stop time [s] (default 10)")
    ap.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR), help="folder with the .fmu files")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    ap.add_argument("--results-doc", default=None,
                    help="rewrite the generated blocks of this page from the outputs (tools/run-experiment: docs/results.md)")
    ap.add_argument("--no-sweep", action="store_true", help="skip the communication-step sweep")
    ap.add_argument("--no-verify", action="store_true", help="skip the comparison with the independent integration")
    ap.add_argument("--no-matrix", action="store_true", help="skip the robustness matrix (armfmu.robustness)")
    ap.add_argument("--outofsample-draws", type=int, default=20,
                    help="draws of the out-of-sample study of law 2 (default 20; 0: skip it)")
    ap.add_argument("--paper-only", action="store_true",
                    help="only the paper's three runs (no beyond-paper, ablation, robustness, sweep, verification)")
    ap.add_argument("--workers", type=int, default=2,
                    help="dask LocalCluster worker processes for the runs (default 2; 0: every run in this process)")
    ap.add_argument("--scheduler", default=None, help="address of an existing dask scheduler instead of a LocalCluster")
    ap.add_argument("--backend", choices=study.BACKENDS, default="native",
                    help="native (target/release/cosim) or fmpy; the same bits (default native)")
    args = ap.parse_args(argv)
    if args.scheduler and args.workers == 0:
        args.workers = 1
    if args.workers > 0 and args.backend == "native" and not study.NATIVE.is_file():
        print(f"{study.NATIVE} not built (cargo build --release -p robot_arm_host --bin cosim): fmpy backend", file=sys.stderr)
        args.backend = "fmpy"
    args.sweep = not (args.no_sweep or args.paper_only)
    args.verify = not (args.no_verify or args.paper_only) and args.step == 5e-5
    args.matrix = not (args.no_matrix or args.paper_only)
    args.outofsample = args.outofsample_draws > 0 and not args.paper_only
    return args


def job_configs(args):
    """The runs of the job: the main table's, the ablation's and the robustness table's (per scenario)."""
    runs = PAPER_RUNS if args.paper_only else RUNS
    return SimpleNamespace(
        runs=runs,
        main=[(c, scenarios.label(c), c, None) for c in runs],
        ablation=[(k, lab, c, p) for k, (lab, c, p, _) in ABLATION.items()],
        robust={scen: [(c, scenarios.label(c), c, None, scenarios.plant_scenario(scen)) for c in ROBUSTNESS_RUNS]
                for scen in ROBUSTNESS_SCENARIOS})


def start_cluster(args, cfg):
    """Every run of the job at once on a dask cluster (armfmu.study), with the verification's
    integrations first and the robustness matrix in the workers' idle time. Returns the job
    state: the cluster, the runs' outcomes by task id, the futures of the other two."""
    configs = cfg.main + ([] if args.paper_only else cfg.ablation + [c for v in cfg.robust.values() for c in v])
    tasks = [_task(c, args, p, *pl) for _, _, c, p, *pl in configs]
    if args.sweep:
        tasks += [_task(c, args, step=h, scheme=sch) for c in SWEEP_RUNS for h in sweep.STEPS for sch in SCHEMES]
    keep = [_task(c, args)["id"] for c in FIGURE_RUNS if c in cfg.runs]
    t0 = time.perf_counter()
    cluster = study.Cluster(args.workers, args.scheduler, args.backend, args.fmu_dir)
    vfutures = mfutures = None
    if args.verify:
        from . import verify

        # the independent integrations are the longest tasks: submitted first, high priority
        vfutures = [cluster.client.submit(verify.verify_one, c, kind, stop, step=args.step, pure=False,
                                          priority=10**6, retries=2)
                    for c, kind, stop in verify.units(min(2.0, args.stop), args.stop)]
    if args.matrix:
        mfutures = robustness_matrix.submit(cluster.client, stop=args.stop, priority=-1)
    tasks = study.unique(tasks)
    print(f"{len(tasks)} runs{' + 6 verification integrations' if vfutures else ''} on "
          f"{args.workers} dask workers ({args.backend} backend)", file=sys.stderr, flush=True)
    bar = study.Bar(len(tasks), desc="runs")
    try:
        outcomes = study.execute(cluster.client, tasks, args.backend, keep=keep, bar=bar)
    finally:
        bar.close()
    print(f"runs done in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    return SimpleNamespace(cluster=cluster, outcomes=outcomes, vfutures=vfutures, mfutures=mfutures)


def table_rows(configs, args, results, job, tag):
    """The rows of ``configs``: from the cluster's outcomes, or run here one after the other."""
    if job.outcomes is not None:
        return rows_from_outcomes(configs, args, results, job.outcomes, tag)
    return run_rows(configs, args, results, tag)


def main_table(args, cfg, job, results):
    """The paper's (and beyond-paper) runs: prints their table and the ratios to FIDC."""
    rows = table_rows(cfg.main, args, results, job, "run")
    print(table(rows, args.stop))
    rat = ratios(rows)
    if rat:
        print("RMS e 2-%g s relative to FIDC (joint 1 / joint 2): " % args.stop
              + ", ".join(f"{scenarios.label(k)} {v[0]:.2f}/{v[1]:.2f}" for k, v in rat.items() if k != "fidc"))
    return rows, rat


def ablation_and_robustness(args, cfg, job, rows):
    """The ablation table and the robustness table (the same controllers on changed plants)."""
    ablation_rows = table_rows(cfg.ablation, args, {}, job, "ablation")
    for r in ablation_rows:
        r["why"] = ABLATION[r["controller"]][3]
    print()
    print("Ablation and sensitivity of the beyond-paper configuration (what did not work):")
    print(table(ablation_rows, args.stop))
    robustness = {}
    for i, scen in enumerate(ROBUSTNESS_SCENARIOS, start=1):
        robustness[scen] = table_rows(cfg.robust[scen], args, {}, job, f"robustness {i}/{len(ROBUSTNESS_SCENARIOS)}")
    print()
    print("Robustness: the same controllers (same parameters) on a changed plant")
    print(robustness_table([r for r in rows if r["controller"] in ROBUSTNESS_RUNS], robustness))
    return ablation_rows, robustness


def scenario_description(args):
    """metrics.json's "scenario": what every run of the tables is."""
    return {
        "master": "Gauss-Seidel, controller first, zero-order hold (exact sampled-data loop)",
        "step_s": args.step, "stop_s": args.stop, "steps": int(round(args.stop / args.step)),
        "reference": "q_d = sin(2 pi t) for both joints",
        "windows": {"rms_e_0_10": [0, args.stop], "rms_e_2_10": [2, args.stop],
                    "max_abs_e_2_10": [2, args.stop], "rms_obs_qd_err": [0.5, args.stop],
                    "peak_obs_qd_err_0_01": [0, 0.1], "hf_tau": [2, args.stop]},
        "units": {"rms_e_0_10": "rad", "rms_e_2_10": "rad", "max_abs_e_2_10": "rad",
                  "peak_abs_tau": "N.m", "rms_tau": "N.m", "rms_obs_qd_err": "rad/s",
                  "peak_obs_qd_err_0_01": "rad/s", "hf_tau": "N.m", "wall_time_s": "s"},
        "hf_tau": "RMS of tau minus its 10 ms moving average (torque chatter / limit cycle)",
        "per_joint": "lists are [joint 1, joint 2]",
    }


def write_metrics(out, args, rows, rat, ablation_rows, robustness):
    """<out>/metrics.json and <out>/metrics.csv (one flat row per run of every table)."""
    public = lambda rr: [{k: v for k, v in r.items() if k != "error_short"} for r in rr]  # noqa: E731
    (out / "metrics.json").write_text(json.dumps({
        "scenario": scenario_description(args),
        "runs": public(rows),
        "rms_e_2_10_relative_to_fidc": rat,
        "ablation": public(ablation_rows),
        "robustness": {scen: public(rr) for scen, rr in robustness.items()},
    }, indent=2) + "\n")
    flat = [dict(flat_row(r), table="main") for r in rows] + [dict(flat_row(r), table="ablation") for r in ablation_rows]
    flat += [dict(flat_row(r), table=f"robustness: {scen}") for scen, rr in robustness.items() for r in rr]
    with open(out / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(flat[0]))
        w.writeheader()
        w.writerows(flat)
    return [out / "metrics.json", out / "metrics.csv"]


def sweep_part(args, job, out):
    """The communication-step sweep: its table, and sweep.{json,csv,png}."""
    sweep_rows, sweep_configs = sweep.with_jacobi(SWEEP_RUNS), sweep.jacobi_configs(SWEEP_RUNS)
    print(f"Communication-step sweep: {len(SWEEP_RUNS)} controllers x {len(sweep.STEPS)} steps x 2 master schemes, "
          f"{args.stop:g} s each", file=sys.stderr, flush=True)
    if job.outcomes is not None:
        def looked_up(c, key, params, label, h):
            o = job.outcomes[_task(key, args, params, step=h, scheme=sweep.scheme_of(c))["id"]]
            if o["status"] == "ok":
                return _sweep_indicators(o["metrics"]), None, o["wall_time_s"]
            err = SimpleNamespace(model=o["model"], function=o["function"], status=o["fmi_status"],
                                  time=o["failed_at_s"])
            return None, err, o["wall_time_s"]

        srows = sweep.assemble(sweep_rows, looked_up, stop=args.stop, configs=sweep_configs)
    else:
        srows = sweep.run_sweep(sweep_rows, stop=args.stop, fmu_dir=args.fmu_dir, configs=sweep_configs,
                                progress=lambda lab: Progress("  sweep: " + lab))
    print()
    print("Communication-step sweep (class; RMS e 2-%g s joint 1/2). Rule: %s" % (
        args.stop, " ".join(sweep.classify.__doc__.split())))
    print(sweep.table(srows))
    largest = ((c, sweep.largest_ok_step(srows, c), sweep.largest_ok_step(srows, c + sweep.JACOBI)) for c in SWEEP_RUNS)
    print("largest step at which the controller (and every smaller step) tracks, Gauss-Seidel / Jacobi: "
          + ", ".join(f"{scenarios.label(c)} {sweep.fmt_step(g) if g else 'none'} / {sweep.fmt_step(j) if j else 'none'}"
                      for c, g, j in largest))
    return sweep.write(srows, out, with_figure=not args.no_figures)


def verification_part(args, job, out):
    """The comparison with the independent scipy integration: its table and verification.json."""
    from . import verify

    print("Verification against the independent scipy integration (armfmu.verify) ...", file=sys.stderr, flush=True)
    if job.vfutures is not None:
        vrows = job.cluster.client.gather(job.vfutures)
        for row in vrows:
            print(f"  {row['controller']} {row['loop']}: max rel. metric diff {row['max_rel_metric_diff']:.1e}",
                  file=sys.stderr, flush=True)
    else:
        vrows = verify.verification(args.fmu_dir, step=args.step, sampled_stop=min(2.0, args.stop),
                                    continuous_stop=args.stop,
                                    log=lambda m: print("  " + m, file=sys.stderr, flush=True))
    print()
    print("Verification: FMU co-simulation vs. independent integration (sampled-data loop over "
          f"{min(2.0, args.stop):g} s, continuous loop over {args.stop:g} s; regularised Coulomb sgn, delta 1e-4 rad/s)")
    print(verify.verification_table(vrows))
    (out / "verification.json").write_text(json.dumps(vrows, indent=2) + "\n")
    return [out / "verification.json"]


def matrix_part(args, job, out):
    """The robustness matrix: its goal table, metrics.json's "robustness_matrix", its figure."""
    print(f"Robustness matrix (armfmu.robustness): {len(robustness_matrix.PRESETS)} presets x 2 masters x "
          f"{len(robustness_matrix.STEPS)} steps x {len(robustness_matrix.PLANTS)} plants, native SSP runner ...",
          file=sys.stderr, flush=True)
    t0 = time.perf_counter()
    if job.mfutures is not None:
        mrows = robustness_matrix.gather_rows(job.cluster.client, job.mfutures)
    else:
        mrows = robustness_matrix.matrix(stop=args.stop)
    print(f"  {len(mrows)} cells in {time.perf_counter() - t0:.1f} s", file=sys.stderr, flush=True)
    print()
    print(f"Robustness matrix at {robustness_matrix.GOAL_STEP * 1e3:g} ms: {robustness_matrix.GOAL_PRESET} (angles only) "
          "beside FIDC at 50 us Gauss-Seidel with true velocity; RMS e 2-%g s joint 1/2, ratio to FIDC, "
          "peak |tau| after 0.1 s / HF tau, margin of the goal (> 1 met; what binds)" % args.stop)
    print(robustness_matrix.goal_table(mrows))
    written = json.loads((out / "metrics.json").read_text())
    written["robustness_matrix"] = {
        "cells": mrows,
        "goal": [dict(zip(("scheme", "plant", "met", "margin", "binds"), g)) for g in robustness_matrix.goal(mrows)],
    }
    (out / "metrics.json").write_text(json.dumps(written, indent=2) + "\n")
    return [] if args.no_figures else [robustness_matrix.figure(mrows, out / "robustness_matrix.png")]


def outofsample_part(args, job, out):
    """The out-of-sample study of law 2 on a few draws: out/outofsample/ (report.md, summary.json,
    ecdf_ratio.png), its table printed."""
    tasks = study.outofsample(args.outofsample_draws, stop=args.stop, fmu_dir=args.fmu_dir)
    folder = out / "outofsample"
    print(f"Out of sample: {args.outofsample_draws} draws x (FIDC 50 us + {study.OOS_PRESET} under 2 masters) ...",
          file=sys.stderr, flush=True)
    if job.cluster is not None:
        study.run_study("outofsample", tasks, folder, args.backend, client=job.cluster.client, fresh=True,
                        progress=False)
    else:
        study.run_study_here("outofsample", tasks, folder, args.backend, fmu_dir=args.fmu_dir)
    print()
    print(study.outofsample_report(folder, figure=not args.no_figures))
    written = [folder / "report.md", folder / "summary.json"]
    return written + ([] if args.no_figures else [folder / "ecdf_ratio.png"])


def main(argv=None):
    args = parse_args(argv)
    wall0 = time.perf_counter()
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for model in MODELS:
        if not fmu_path(model, args.fmu_dir).is_file():
            sys.exit(f"missing {fmu_path(model, args.fmu_dir)}: build the FMUs with tools/package")
    print(f"Closed loop, Gauss-Seidel (controller first), step {args.step * 1e6:g} us, "
          f"{args.stop:g} s ({int(round(args.stop / args.step))} steps per run)", file=sys.stderr)
    cfg = job_configs(args)
    job = start_cluster(args, cfg) if args.workers > 0 else SimpleNamespace(
        cluster=None, outcomes=None, vfutures=None, mfutures=None)
    results = {}
    rows, rat = main_table(args, cfg, job, results)
    ablation_rows, robustness = ablation_and_robustness(args, cfg, job, rows) if not args.paper_only else ([], {})
    written = write_metrics(out, args, rows, rat, ablation_rows, robustness)
    if not args.no_figures:
        written += plots.figures(results, out, FIGURE_RUNS)
    if args.sweep:
        written += sweep_part(args, job, out)
    if args.verify:
        written += verification_part(args, job, out)
    if args.matrix:
        written += matrix_part(args, job, out)
    if args.outofsample:
        written += outofsample_part(args, job, out)
    if job.cluster is not None:
        job.cluster.close()
    if args.results_doc:
        changed = results_doc.update(Path(args.results_doc), out)
        print(f"{args.results_doc}: " + (f"rewrote {', '.join(changed)}" if changed else "generated blocks current"),
              file=sys.stderr)
    print(f"wrote {', '.join(str(p) for p in written)} ({time.perf_counter() - wall0:.0f} s)", file=sys.stderr)
    return 0 if all(r["status"] == "ok" for r in rows) else 2


if __name__ == "__main__":
    sys.exit(main())
