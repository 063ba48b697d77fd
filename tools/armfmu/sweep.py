"""Communication-step sweep: how large may the co-simulation step be for each controller?

Runs each controller with TwoLinkArm (Gauss–Seidel, controller first, 10 s) at the steps
10 us, 20 us, 50 us, 0.1 ms, 0.2 ms, 0.5 ms, 1 ms and classifies every run by the rule of
``classify`` (stated in its docstring and in docs/results.md). Writes sweep.json, sweep.csv
and sweep.png into the output folder and prints the table.

Usage: python -m armfmu.sweep [--out DIR] [--stop T] [--controllers oftc,fidc,...]
(armfmu.experiment runs it as part of the main job.)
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

import numpy as np  # noqa: E402

from . import scenarios  # noqa: E402
from .fmi import CosimError, status_name  # noqa: E402
from .master import run_closed_loop  # noqa: E402
from .metrics import metrics  # noqa: E402
from .paths import DEFAULT_FMU_DIR, DEFAULT_OUT  # noqa: E402

STEPS = [1e-5, 2e-5, 5e-5, 1e-4, 2e-4, 5e-4, 1e-3]
CLASSES = ["tracks", "degraded", "limit cycle", "unstable", "diverged"]

# Thresholds of the classification rule (see classify)
LOST_E = 1.0            # rad: max |e| over the steady window beyond this = not following at all
DEGRADED_RATIO = 1.25   # RMS e over the steady window vs the 10 us run of the same controller
CHATTER_RATIO = 10.0    # high-frequency torque RMS vs the 10 us run of the same controller
CHATTER_MIN = 1.0       # N.m: ... and at least this large (absolute floor)
SMOOTH_WINDOW = 0.01    # s: moving-average window that defines "high frequency"


def steady(t, t0=2.0):
    return t >= t0 - 1e-9


def hf_torque(result, t0=2.0):
    """RMS over [t0, stop] of τ minus its 10 ms moving average (N.m, per joint): the part of
    the torque that is not the smooth 1 Hz tracking torque."""
    tau = result.tau
    tt = result.t[:-1]
    n = max(int(round(SMOOTH_WINDOW / result.step)), 1)
    kernel = np.ones(n) / n
    smooth = np.stack([np.convolve(tau[:, j], kernel, mode="same") for j in range(2)], axis=1)
    w = steady(tt, t0) & (tt <= tt[-1] - SMOOTH_WINDOW)  # away from the convolution's edges
    return np.sqrt(np.mean((tau - smooth)[w] ** 2, axis=0)).tolist()


def indicators(result):
    """Raw numbers the rule looks at."""
    m = metrics(result)
    e = result.e[steady(result.t)]
    n = len(e)
    # growth: RMS e of the last 2 s vs the 2 s after the transient ([2, 4] s)
    first, last = e[: n // 4], e[-(n // 4):]
    rms = lambda x: np.sqrt(np.mean(x**2, axis=0))
    return {
        "rms_e_2_10": m["rms_e_2_10"],
        "max_abs_e_2_10": m["max_abs_e_2_10"],
        "peak_abs_tau": m["peak_abs_tau"],
        "rms_tau": m["rms_tau"],
        "rms_obs_qd_err": m["rms_obs_qd_err"],
        "hf_tau": hf_torque(result),
        "growth": (rms(last) / np.maximum(rms(first), 1e-12)).tolist(),
    }


def classify(ind, ref):
    """The rule, applied in this order (ref = the same controller's indicators at 10 us):

    1. diverged    - the co-simulation aborted: an FMU returned fmi2Error (its state became
                     non-finite or left the physical bounds |q| <= 1e4 rad, |q̇| <= 1e5 rad/s).
    2. unstable    - completed, but max|e| over [2, 10] s > 1 rad (the arm does not follow the
                     ±1 rad reference at all) or the error grows (RMS e over the last 2 s
                     > 2 x RMS e over [2, 4] s).
    3. limit cycle - bounded, but the torque carries a sustained high-frequency oscillation:
                     RMS of τ minus its 10 ms moving average over [2, 10] s exceeds 10 x the
                     10 us value and 1 N.m (either joint).
    4. degraded    - RMS e over [2, 10] s > 1.25 x the 10 us value (either joint).
    5. tracks      - otherwise: the step does not change the tracking by more than 25 %.
    """
    if ind is None:
        return "diverged"
    if max(ind["max_abs_e_2_10"]) > LOST_E or max(ind["growth"]) > 2.0:
        return "unstable"
    if ref is not None and any(h > max(CHATTER_RATIO * r, CHATTER_MIN) for h, r in zip(ind["hf_tau"], ref["hf_tau"])):
        return "limit cycle"
    if ref is not None and any(e > DEGRADED_RATIO * r for e, r in zip(ind["rms_e_2_10"], ref["rms_e_2_10"])):
        return "degraded"
    return "tracks"


JACOBI = "/jacobi"  # suffix of a row name: the same controller under a Jacobi master


def scheme_of(config):
    """The master scheme of a sweep row name: ``"fidc"`` -> Gauss-Seidel, ``"fidc/jacobi"`` -> Jacobi."""
    return "jacobi" if config.endswith(JACOBI) else "gauss-seidel"


def with_jacobi(controllers):
    """The row names of a sweep under both master schemes: each controller, then its Jacobi twin."""
    return [c for base in controllers for c in (base, base + JACOBI)]


def jacobi_configs(controllers):
    """``configs`` for ``assemble``/``run_sweep``: the Jacobi rows run the base preset."""
    return {base + JACOBI: (base, None, scenarios.label(base) + " (Jacobi)") for base in controllers}


def run_sweep(controllers, steps=STEPS, stop=10.0, fmu_dir=None, progress=None, configs=None):
    """Run every (controller, step) serially here; returns a list of row dicts. ``configs`` maps a
    row name to (controller preset, controller_params, label); default: the controllers as they
    are; a row name ending in "/jacobi" runs under a Jacobi master (``with_jacobi``). (The main job
    runs the same runs on a dask cluster: armfmu.study, then ``assemble``.)"""

    def run(c, key, params, label, h):
        cb = progress(f"{label}, step {h * 1e6:g} us") if progress else None
        try:
            r = run_closed_loop(key, step=h, stop=stop, fmu_dir=fmu_dir, scheme=scheme_of(c),
                                controller_params=params, progress=cb or False)
            return indicators(r), None
        except CosimError as err:
            return None, err
        finally:
            if cb is not None:
                cb.close()

    return assemble(controllers, run, steps, stop, configs)


def error_text(err):
    """The row's ``error``: ``<model> <function> -> <status> at t = <t> s``."""
    return f"{err.model} {err.function} -> {status_name(err.status)} at t = {err.time:.6g} s"


def assemble(controllers, run, steps=STEPS, stop=10.0, configs=None):
    """The sweep's rows from ``run(config, preset, params, label, step)`` -> (indicators, None)
    or (None, error with .model .function .status .time) [, wall time]; classified against the smallest
    step. ``run`` may run the co-simulation or look up one already run elsewhere."""
    configs = configs or {}
    rows = []
    for c in controllers:
        key, params, label = configs[c] if c in configs else (c, None, scenarios.label(c))
        ref = None
        for h in sorted(steps):
            w0 = time.perf_counter()
            row = {"config": c, "controller": key, "label": label, "scheme": scheme_of(c), "step_s": h, "stop_s": stop}
            res = run(c, key, params, label, h)
            ind, err = res[0], res[1]
            wall = res[2] if len(res) > 2 else None  # the run's own wall time, if run elsewhere
            if ind is not None:
                row.update(ind)
                row["failed_at_s"] = None
                row["error"] = None
            else:
                row["failed_at_s"] = err.time
                row["error"] = error_text(err)
            if ref is None and ind is not None and h == min(steps):
                ref = ind
            row["class"] = classify(ind, ref)
            row["wall_time_s"] = wall if wall is not None else time.perf_counter() - w0
            rows.append(row)
    return rows


def largest_ok_step(rows, config, ok=("tracks",)):
    """Largest step such that it and every smaller step are in ``ok``."""
    best = None
    for r in sorted((r for r in rows if r["config"] == config), key=lambda r: r["step_s"]):
        if r["class"] not in ok:
            break
        best = r["step_s"]
    return best


def fmt_step(h):
    return f"{h * 1e6:g} us" if h < 1e-4 else f"{h * 1e3:g} ms"


def table(rows):
    """Text table: one line per controller, one column per step (class and RMS e joint 1/2)."""
    steps = sorted({r["step_s"] for r in rows})
    configs = list(dict.fromkeys(r["config"] for r in rows))
    labels = {r["config"]: r["label"] for r in rows}
    lw = max(len("controller \\ step"), *(len(labels[c]) for c in configs))
    cw = 19
    out = ["controller \\ step".ljust(lw) + " | " + " | ".join(fmt_step(h).center(cw) for h in steps)]
    out.append("-" * len(out[0]))
    for c in configs:
        by = {r["step_s"]: r for r in rows if r["config"] == c}
        cls = [by[h]["class"].center(cw) if h in by else "".center(cw) for h in steps]
        out.append(labels[c].ljust(lw) + " | " + " | ".join(cls))
        cells = []
        for h in steps:
            r = by.get(h)
            if r is None or r.get("rms_e_2_10") is None:
                cells.append(("t_fail=%.3g s" % r["failed_at_s"] if r and r.get("failed_at_s") is not None else "").center(cw))
            else:
                cells.append(("%.2e/%.2e" % tuple(r["rms_e_2_10"])).center(cw))
        out.append("  RMS e 2-10 s [rad]".ljust(lw) + " | " + " | ".join(cells))
    return "\n".join(out)


def markdown_table(rows):
    steps = sorted({r["step_s"] for r in rows})
    configs = list(dict.fromkeys(r["config"] for r in rows))
    labels = {r["config"]: r["label"] for r in rows}
    out = ["| controller | " + " | ".join(fmt_step(h) for h in steps) + " |",
           "|---|" + "---|" * len(steps)]
    for c in configs:
        by = {r["step_s"]: r for r in rows if r["config"] == c}
        cells = []
        for h in steps:
            r = by[h]
            if r.get("rms_e_2_10") is None:
                cells.append(f"**{r['class']}** (t = {r['failed_at_s']:.3g} s)")
            else:
                cells.append(f"**{r['class']}** {r['rms_e_2_10'][0]:.2g}/{r['rms_e_2_10'][1]:.2g}")
        out.append(f"| {labels[c]} | " + " | ".join(cells) + " |")
    return "\n".join(out)


def figure(rows, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    configs = list(dict.fromkeys(r["config"] for r in rows))
    markers = {"tracks": "o", "degraded": "s", "limit cycle": "^", "unstable": "X", "diverged": "x"}
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.6))
    bases = list(dict.fromkeys(c.removesuffix(JACOBI) for c in configs))
    for c in configs:
        rr = sorted((r for r in rows if r["config"] == c), key=lambda r: r["step_s"])
        color = f"C{bases.index(c.removesuffix(JACOBI))}"  # a controller's Jacobi row: same colour, dashed
        style = "--" if scheme_of(c) == "jacobi" else "-"
        for ax, key, j in ((axes[0], "rms_e_2_10", None), (axes[1], "hf_tau", None), (axes[2], "peak_abs_tau", None)):
            xs = [r["step_s"] for r in rr if r.get(key) is not None]
            ys = [max(r[key]) for r in rr if r.get(key) is not None]
            ax.plot(xs, ys, style, color=color, lw=1, label=rr[0]["label"] if ax is axes[0] else None)
            for r in rr:
                if r.get(key) is not None:
                    ax.plot(r["step_s"], max(r[key]), markers[r["class"]], color=color, ms=8, mfc="none" if r["class"] != "tracks" else color)
            for r in rr:
                if r.get(key) is None:  # diverged: mark at the top
                    ax.plot(r["step_s"], 1.0, "x", color=color, ms=10, transform=ax.get_xaxis_transform())
    titles = ["RMS tracking error 2-10 s (worse joint) [rad]", "high-frequency torque (τ − 10 ms mean) [N·m]",
              "peak |τ| [N·m]"]
    for ax, ti in zip(axes, titles):
        ax.set_xscale("log")
        ax.set_yscale("log")
        ax.set_xlabel("communication step [s]")
        ax.set_title(ti, fontsize=10)
        ax.grid(alpha=0.3, which="both")
    handles = [plt.Line2D([], [], ls="none", marker=m, color="k", mfc="none" if k != "tracks" else "k", label=k)
               for k, m in markers.items()]
    l1 = axes[0].legend(fontsize=8, loc="upper left")
    axes[0].add_artist(l1)
    axes[2].legend(handles=handles, fontsize=8, loc="upper left", title="class (x at top: diverged)")
    fig.suptitle("Communication-step sweep (Gauss-Seidel, 10 s)")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    return path


def write(rows, out: Path, with_figure=True):
    out.mkdir(parents=True, exist_ok=True)
    (out / "sweep.json").write_text(json.dumps({
        "rule": classify.__doc__, "steps_s": sorted({r["step_s"] for r in rows}), "runs": rows,
        "largest_tracking_step_s": {c: largest_ok_step(rows, c) for c in dict.fromkeys(r["config"] for r in rows)},
    }, indent=2) + "\n")
    keys = ["config", "label", "step_s", "class", "failed_at_s"]
    with open(out / "sweep.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(keys + ["rms_e_2_10_j1", "rms_e_2_10_j2", "max_abs_e_2_10_j1", "max_abs_e_2_10_j2",
                           "peak_abs_tau_j1", "peak_abs_tau_j2", "hf_tau_j1", "hf_tau_j2", "wall_time_s"])
        for r in rows:
            vals = []
            for k in ("rms_e_2_10", "max_abs_e_2_10", "peak_abs_tau", "hf_tau"):
                vals += r[k] if r.get(k) is not None else [None, None]
            w.writerow([r.get(k) for k in keys] + vals + [r["wall_time_s"]])
    files = [out / "sweep.json", out / "sweep.csv"]
    if with_figure:
        files.append(figure(rows, out / "sweep.png"))
    return files


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT))
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--controllers", default="oftc,oftc_friction,fidc")
    ap.add_argument("--fmu-dir", default=str(DEFAULT_FMU_DIR))
    args = ap.parse_args(argv)
    rows = run_sweep(args.controllers.split(","), stop=args.stop, fmu_dir=args.fmu_dir)
    print(table(rows))
    files = write(rows, Path(args.out))
    print("wrote " + ", ".join(map(str, files)), file=sys.stderr)
    return 0


if __name__ == "__main__":
    sys.exit(main())
