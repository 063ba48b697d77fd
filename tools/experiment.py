"""The paper's experiment: OFTC + HGO vs FIDC on the 2-joint arm, as FMI co-simulations.

Runs three closed loops (Gauss–Seidel, controller first, communication step 50 us, 10 s):
"OFTC + HGO (paper)", "OFTC + HGO + observer friction" and "FIDC"; prints one table row per
controller, writes <out>/metrics.json, <out>/metrics.csv and the figures
fig2_tracking.png, fig3_velocity_error.png, fig4_tracking_error.png, fig5_torque.png.

Usage: python tools/experiment.py [--out DIR] [--step H] [--stop T] [--fmu-dir DIR]
(tools/run-experiment builds the FMUs and the venv first, then runs this.)
Exit status: 0 if every run completed, 2 if some run failed (reported in the table/JSON).
"""

from __future__ import annotations

import argparse
import csv
import json
import os
import sys
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

sys.path.insert(0, str(Path(__file__).resolve().parent))
import cosim  # noqa: E402

RUNS = ["oftc", "oftc_friction", "fidc"]
COLORS = {"oftc": "tab:blue", "oftc_friction": "tab:green", "fidc": "tab:red"}

# (metric key, header, unit, number format)
COLUMNS = [
    ("rms_e_0_10", "RMS e {0}", "rad", "{:.3e}"),
    ("rms_e_2_10", "RMS e {2}", "rad", "{:.3e}"),
    ("max_abs_e_2_10", "max|e| {2}", "rad", "{:.3e}"),
    ("peak_abs_tau", "peak|tau|", "N.m", "{:.4g}"),
    ("rms_tau", "RMS tau", "N.m", "{:.4g}"),
    ("rms_obs_qd_err", "RMS(qd-qd_hat) {0.5}", "rad/s", "{:.3e}"),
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


def figures(results, out: Path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    done = [results[c] for c in RUNS if results.get(c) is not None]
    if not done:
        return []
    files = []
    t_stop = done[0].t[-1]

    def save(fig, name):
        fig.tight_layout()
        path = out / name
        fig.savefig(path, dpi=120)
        plt.close(fig)
        files.append(path)

    # Fig. 2: tracking q vs q_ref
    fig, axes = plt.subplots(2, 1, figsize=(9, 6), sharex=True)
    for j, ax in enumerate(axes):
        ax.plot(done[0].t, done[0].q_ref[:, j], "k--", lw=1.2, label="reference $q_d$")
        for r in done:
            ax.plot(r.t, r.q[:, j], color=COLORS[r.controller], lw=0.9, label=r.label)
        ax.set_ylabel(f"$q_{j + 1}$ [rad]")
        ax.grid(alpha=0.3)
    axes[0].legend(loc="upper right", fontsize=8)
    axes[0].set_title("Joint trajectories (Fig. 2)")
    axes[-1].set_xlabel("t [s]")
    axes[-1].set_xlim(0, t_stop)
    save(fig, "fig2_tracking.png")

    # Fig. 3: observer velocity error, full run and the first 0.1 s
    oftc = [r for r in done if r.qd_hat is not None]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    for j in range(2):
        for row, (t0, t1) in enumerate([(0.0, t_stop), (0.0, min(0.1, t_stop))]):
            ax = axes[row, j]
            for r in oftc:
                w = (r.t >= t0) & (r.t <= t1)
                ax.plot(r.t[w], (r.qd - r.qd_hat)[w, j], color=COLORS[r.controller], lw=0.9, label=r.label)
            ax.set_xlim(t0, t1)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(rf"$\dot q_{j + 1} - \hat{{\dot q}}_{j + 1}$ [rad/s]")
            ax.grid(alpha=0.3)
            ax.set_title(f"joint {j + 1}" + (" (first 0.1 s)" if row else ""))
    if oftc:
        axes[0, 0].legend(fontsize=8)
    fig.suptitle("High-gain observer velocity error (Fig. 3)")
    save(fig, "fig3_velocity_error.png")

    # Fig. 4: tracking error, full run and steady state [2, stop]
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    for j in range(2):
        for row, t0 in enumerate([0.0, min(2.0, t_stop)]):
            ax = axes[row, j]
            for r in done:
                w = r.t >= t0
                ax.plot(r.t[w], r.e[w, j], color=COLORS[r.controller], lw=0.9, label=r.label)
            ax.set_xlim(t0, t_stop)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(f"$e_{j + 1} = q_{j + 1} - q_{{d{j + 1}}}$ [rad]")
            ax.grid(alpha=0.3)
            ax.set_title(f"joint {j + 1}" + (f" ({t0:g} s to end)" if row else ""))
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Tracking error (Fig. 4)")
    save(fig, "fig4_tracking_error.png")

    # Fig. 5: control torque, full run and after the initial transient
    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5))
    for j in range(2):
        for row, t0 in enumerate([0.0, min(0.5, t_stop)]):
            ax = axes[row, j]
            for r in done:
                tt = r.t[:-1]
                w = tt >= t0
                ax.plot(tt[w], r.tau[w, j], color=COLORS[r.controller], lw=0.8, label=r.label)
            ax.set_xlim(t0, t_stop)
            ax.set_xlabel("t [s]")
            ax.set_ylabel(rf"$\tau_{j + 1}$ [N$\cdot$m]")
            ax.grid(alpha=0.3)
            ax.set_title(f"joint {j + 1}" + (f" ({t0:g} s to end)" if row else ""))
    axes[0, 0].legend(fontsize=8)
    fig.suptitle("Control torque (Fig. 5)")
    save(fig, "fig5_torque.png")
    return files


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(cosim.REPO_ROOT / "out"), help="output directory (default: <repo>/out)")
    ap.add_argument("--step", type=float, default=5e-5, help="communication step [s] (default 5e-5)")
    ap.add_argument("--stop", type=float, default=10.0, help="stop time [s] (default 10)")
    ap.add_argument("--fmu-dir", default=str(cosim.DEFAULT_FMU_DIR), help="folder with the .fmu files")
    ap.add_argument("--no-figures", action="store_true", help="skip the PNG figures")
    args = ap.parse_args(argv)

    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    for model in (cosim.PLANT, "OftcController", "FidcController"):
        if not cosim.fmu_path(model, args.fmu_dir).is_file():
            sys.exit(f"missing {cosim.fmu_path(model, args.fmu_dir)}: build the FMUs with tools/package")

    n = int(round(args.stop / args.step))
    print(f"Closed loop, Gauss-Seidel (controller first), step {args.step * 1e6:g} us, "
          f"{args.stop:g} s ({n} steps per run)", file=sys.stderr)
    rows, results = [], {}
    for i, c in enumerate(RUNS, start=1):
        label = cosim.LABELS[c]
        print(f"[{i}/{len(RUNS)}] {label} ...", end="", file=sys.stderr, flush=True)
        t0 = time.perf_counter()
        try:
            r = cosim.run_closed_loop(c, step=args.step, stop=args.stop, fmu_dir=args.fmu_dir)
        except cosim.CosimError as err:
            print(f" FAILED after {time.perf_counter() - t0:.1f} s: {err}", file=sys.stderr)
            results[c] = None
            short = f"{err.model} {err.function} -> {cosim.STATUS_LABELS[err.status]} at t = {err.time:.6g} s"
            rows.append({"controller": c, "label": label, "status": "failed", "scheme": "gauss-seidel",
                         "step_s": args.step, "stop_s": args.stop, "error": str(err),
                         "error_short": short, "failed_at_s": err.time})
            continue
        print(f" done in {r.wall_time:.1f} s", file=sys.stderr, flush=True)
        results[c] = r
        m = cosim.metrics(r)
        m["status"] = "ok"
        m["error"] = None
        rows.append(m)

    print(table(rows, args.stop))

    (out / "metrics.json").write_text(json.dumps({
        "scenario": {
            "master": "Gauss-Seidel, controller first, zero-order hold (exact sampled-data loop)",
            "step_s": args.step, "stop_s": args.stop, "steps": n,
            "reference": "q_d = sin(2 pi t) for both joints",
            "windows": {"rms_e_0_10": [0, args.stop], "rms_e_2_10": [2, args.stop],
                        "max_abs_e_2_10": [2, args.stop], "rms_obs_qd_err": [0.5, args.stop]},
            "units": {"rms_e_0_10": "rad", "rms_e_2_10": "rad", "max_abs_e_2_10": "rad",
                      "peak_abs_tau": "N.m", "rms_tau": "N.m", "rms_obs_qd_err": "rad/s",
                      "wall_time_s": "s"},
            "per_joint": "lists are [joint 1, joint 2]",
        },
        "runs": [{k: v for k, v in r.items() if k != "error_short"} for r in rows],
    }, indent=2) + "\n")
    flat = [flat_row(r) for r in rows]
    with open(out / "metrics.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(flat[0]))
        w.writeheader()
        w.writerows(flat)
    written = [out / "metrics.json", out / "metrics.csv"]
    if not args.no_figures:
        written += figures(results, out)
    print("wrote " + ", ".join(str(p) for p in written), file=sys.stderr)
    return 0 if all(r["status"] == "ok" for r in rows) else 2


if __name__ == "__main__":
    sys.exit(main())
