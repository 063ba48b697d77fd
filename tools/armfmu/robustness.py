"""Robustness matrix of the controllers.

preset x {Gauss-Seidel, Jacobi} x step {50 us, 0.2 ms, 1 ms, 2 ms} x plant {the six plant
presets, encoder 2^16, encoder 2^12 + noise 1e-4 rad, point-to-point with a 3 s hold} -> RMS e
over 2-10 s, peak |tau| after 0.1 s, HF tau (``sweep.hf_torque``'s definition), and for law 2
the spread of its estimates over the last 3 s (the hold: 7-10 s).

Each cell runs the closed-loop SSP (``target/ssp/{OftcArm,FidcArm}.ssp``: TrajectoryGenerator,
controller, TwoLinkArm; the controller reads the arm's encoder output ``q_meas``) through the
native runner ``cosim FILE.ssp --out DIR`` (its signals read by column name, ``armfmu.results``);
``cell(..., backend="fmpy")`` runs the same cell in
fmpy (``armfmu.master``), which the tests use. Every preset runs as shipped under both masters (law 2
detects the master's timing itself).

Ratios: ``ratio_to_fidc`` divides by FIDC's own RMS e at 50 us Gauss-Seidel with true velocity in
the same plant scenario (the matrix's own FIDC cell; the nominal one for the encoder and hold
columns); ``ratio_to_ideal`` (encoders) by the same preset/master/step on the ideal sensor;
``ratio_to_nominal`` (hold) by the same preset/master/step on the nominal sine.

    .venv/bin/python -m armfmu.robustness [--presets sampled_1ms,fidc] [--steps 1e-3] [--json out/robustness.json]
"""

from __future__ import annotations

import argparse
import json
import tempfile
from pathlib import Path
from types import SimpleNamespace

import numpy as np

from . import results, scenarios
from .master import SCHEMES, run_closed_loop
from .paths import PLANT, REPO_ROOT, SHIPPED, fmu_path
from .sweep import hf_torque, steady

STEPS = (5e-5, 2e-4, 1e-3, 2e-3)
STOP = 10.0
# The goal's denominators: FIDC's RMS e 2-10 s at 50 us Gauss-Seidel with true
# velocity per plant scenario; the matrix measures them again (test_robustness checks they agree).
FIDC_50US = {
    "nominal": (2.52e-3, 7.04e-3), "disturbance x5": (3.03e-3, 7.22e-3), "friction x2": (1.68e-2, 2.01e-2),
    "inertia x2": (5.66e-3, 1.48e-2), "inertia x0.7": (2.91e-3, 6.01e-3), "inertia x0.5": (3.97e-3, 5.94e-3),
}
SCENARIOS = tuple(FIDC_50US)
ENCODERS = {
    "encoder 2^16": {"encoder_counts": 2**16},
    "encoder 2^12 + noise 1e-4": {"encoder_counts": 2**12, "noise_std[1]": 1e-4, "noise_std[2]": 1e-4, "noise_seed": 7},
}
HOLD = "point-to-point with hold"
PLANTS = SCENARIOS + tuple(ENCODERS) + (HOLD,)
PRESETS = ("oftc", "oftc_friction", "oftc_tuned", "oftc_eso", "oftc_beyond", "sampled_1ms", "fidc")
GOAL_PRESET, GOAL_STEP = "sampled_1ms", 1e-3
ESTIMATES = ["p_hat[1]", "p_hat[2]", "p_hat[3]", "p_hat[4]", "fv_hat[1]", "fv_hat[2]", "fc_hat[1]", "fc_hat[2]"]


def ssp_dir() -> Path:
    return Path(SHIPPED.get("ssp_dir", REPO_ROOT / "target" / "ssp"))


def cosim() -> Path:
    return Path(SHIPPED.get("cosim", REPO_ROOT / "target" / "release" / "cosim"))


def settings(plant: str) -> dict:
    """{"component.name": value} for one cell: the plant's scenario or encoder, or the reference.
    Nothing depends on the master."""
    sets = {}
    if plant in SCENARIOS:
        sets.update({f"arm.{k}": v for k, v in scenarios.plant_scenario(plant).items()})
    elif plant in ENCODERS:
        sets.update({f"arm.{k}": v for k, v in ENCODERS[plant].items()})
    elif plant == HOLD:
        sets.update({f"trajectory.{k}": v for k, v in scenarios.reference(HOLD).items()})
    else:
        raise ValueError(f"unknown plant column {plant!r}")
    return sets


def _ssp(preset: str) -> Path:
    return ssp_dir() / ("OftcArm.ssp" if scenarios.preset(preset).model == "OftcController" else "FidcArm.ssp")


def _types(preset, fmu_dir=None) -> dict:
    """component -> {variable: type} of the closed loop of ``preset``."""
    models = {"arm": PLANT, "trajectory": "TrajectoryGenerator", "controller": scenarios.preset(preset).model}
    return {c: results.variable_types(fmu_path(m, fmu_dir)) for c, m in models.items()}


def run_native(preset, scheme, step, plant, stop=STOP):
    """One cell through ``cosim FILE.ssp --out DIR`` -> (columns dict, None) or (None, reason):
    the preset, then the cell's settings as one ``.ssv``."""
    with tempfile.TemporaryDirectory(prefix="armfmu-cell-") as tmp:
        args = [_ssp(preset), "--parameter-set", preset, "--step", repr(step), "--stop", repr(stop), "--scheme", scheme]
        sets = settings(plant)
        if sets:
            args += ["--parameter-set", results.write_parameter_set(Path(tmp) / "cell.ssv", "cell", sets, _types(preset))]
        r = results.run(cosim(), args, Path(tmp) / "out")
    if r.status == "failed":
        return None, str(r.error()).strip().splitlines()[-1][:240]
    return {c: r[c] for c in r.columns}, None


def run_fmpy(preset, scheme, step, plant, stop=STOP, fmu_dir=None):
    """The same cell in fmpy (``armfmu.master.run_closed_loop``, controller on ``q_meas``)."""
    sets = settings(plant)
    pick = lambda prefix: {k.split(".", 1)[1]: v for k, v in sets.items() if k.startswith(prefix)}  # noqa: E731
    try:
        r = run_closed_loop(preset, step=step, stop=stop, controller_params=pick("controller.") or None,
                            plant_params=pick("arm.") or None, trajectory_params=pick("trajectory.") or None,
                            scheme=scheme, fmu_dir=fmu_dir, measured=scenarios.preset(preset).model == "OftcController")
    except Exception as exc:  # a diverged co-simulation is a result of the matrix
        return None, str(exc).strip().splitlines()[-1][:240]
    tau = np.vstack([r.tau, r.tau[-1:]])
    return {"t": r.t, "arm.q[1]": r.q[:, 0], "arm.q[2]": r.q[:, 1], "trajectory.q_ref[1]": r.q_ref[:, 0],
            "trajectory.q_ref[2]": r.q_ref[:, 1], "controller.tau[1]": tau[:, 0], "controller.tau[2]": tau[:, 1]}, None


def indicators(data, step):
    """RMS e 2-10 s, peak |tau| after 0.1 s, HF tau over 2 s..stop, from the cell's columns."""
    t = data["t"]
    e = np.stack([data[f"arm.q[{i}]"] - data[f"trajectory.q_ref[{i}]"] for i in (1, 2)], axis=1)
    tau = np.stack([data[f"controller.tau[{i}]"] for i in (1, 2)], axis=1)[:-1]  # tau over [t_k, t_k+1]
    out = {"rms_e_2_10": np.sqrt(np.mean(e[steady(t)] ** 2, axis=0)).tolist(),
           "peak_tau_after_0_1": np.max(np.abs(tau[steady(t[:-1], 0.1)]), axis=0).tolist(),
           "hf_tau": hf_torque(SimpleNamespace(t=t, tau=tau, step=step))}
    if all(f"controller.{p}" in data for p in ESTIMATES) and data["controller.p_hat[1]"][0] != 0.0:
        late = t >= t[-1] - 3.0 - 1e-12  # the hold: the last 3 s of the 10 s run
        est = np.stack([data[f"controller.{p}"] for p in ESTIMATES], axis=1)
        out["estimates_end"] = est[-1].tolist()
        out["estimates_spread_last_3s"] = (est[late].max(axis=0) - est[late].min(axis=0)).tolist()
    return out


def cell(preset, scheme, step, plant, stop=STOP, backend="native", fmu_dir=None):
    """One cell -> dict: the indicators and ``ratio_to_fidc`` (against the goal's FIDC numbers;
    ``matrix`` replaces them by its own FIDC cells), or ``failed`` with the reason."""
    data, why = run_native(preset, scheme, step, plant, stop) if backend == "native" else \
        run_fmpy(preset, scheme, step, plant, stop, fmu_dir)
    out = {"preset": preset, "scheme": scheme, "step": step, "plant": plant}
    if data is None:
        return {**out, "failed": why}
    out.update(indicators(data, step))
    fidc = FIDC_50US.get(plant, FIDC_50US["nominal"])
    out["ratio_to_fidc"] = [out["rms_e_2_10"][j] / fidc[j] for j in range(2)]
    return out


def cells(presets=PRESETS, steps=STEPS, schemes=SCHEMES, plants=PLANTS):
    """Every (preset, scheme, step, plant) of the matrix, FIDC at 50 us Gauss-Seidel included."""
    todo = [(p, s, h, pl) for p in presets for s in schemes for h in steps for pl in plants]
    for pl in SCENARIOS:  # the denominators
        if ("fidc", "gauss-seidel", 5e-5, pl) not in todo:
            todo.append(("fidc", "gauss-seidel", 5e-5, pl))
    return todo


def _cell_args(c, stop):
    return cell(*c, stop=stop)


def submit(client, presets=PRESETS, steps=STEPS, schemes=SCHEMES, plants=PLANTS, stop=STOP, priority=0):
    """The cells as dask futures (longest first); ``gather_rows`` collects them."""
    todo = cells(presets, steps, schemes, plants)
    order = sorted(range(len(todo)), key=lambda i: todo[i][2])  # 50 us first
    futures = client.map(_cell_args, [todo[i] for i in order], stop=stop, pure=False, retries=1, priority=priority)
    return order, futures


def gather_rows(client, submitted):
    order, futures = submitted
    rows = [None] * len(order)
    for i, r in zip(order, client.gather(futures)):
        rows[i] = r
    return add_ratios(rows)


def matrix(presets=PRESETS, steps=STEPS, schemes=SCHEMES, plants=PLANTS, client=None, stop=STOP):
    """All cells (on a dask ``client`` if given), with the ratios filled in."""
    if client is not None:
        return gather_rows(client, submit(client, presets, steps, schemes, plants, stop))
    return add_ratios([cell(*c, stop=stop) for c in cells(presets, steps, schemes, plants)])


def add_ratios(rows):
    at = {(r["preset"], r["scheme"], r["step"], r["plant"]): r for r in rows}
    ok = lambda r: r is not None and "failed" not in r  # noqa: E731
    for r in rows:
        if not ok(r):
            continue
        fidc = at.get(("fidc", "gauss-seidel", 5e-5, r["plant"] if r["plant"] in SCENARIOS else "nominal"))
        if ok(fidc):
            r["ratio_to_fidc"] = [r["rms_e_2_10"][j] / fidc["rms_e_2_10"][j] for j in range(2)]
        base = at.get((r["preset"], r["scheme"], r["step"], "nominal"))
        if ok(base) and r["plant"] in ENCODERS:
            r["ratio_to_ideal"] = [r["rms_e_2_10"][j] / base["rms_e_2_10"][j] for j in range(2)]
        if ok(base) and r["plant"] == HOLD:
            r["ratio_to_nominal"] = [r["rms_e_2_10"][j] / base["rms_e_2_10"][j] for j in range(2)]
    return rows


def goal(rows, preset=GOAL_PRESET, step=GOAL_STEP):
    """The goal per cell of ``preset`` at ``step``: (scheme, plant, met, margin, what binds).
    margin = limit / value of the tightest criterion (> 1 met)."""
    out = []
    for r in rows:
        if r["preset"] != preset or r["step"] != step:
            continue
        if "failed" in r:
            out.append((r["scheme"], r["plant"], False, 0.0, "diverged: " + r["failed"][:80]))
            continue
        crit = [(1.0 / max(r["hf_tau"]), "HF tau <= 1 N.m"), (50.0 / max(r["peak_tau_after_0_1"]), "peak tau <= 50 N.m")]
        if r["plant"] in SCENARIOS:
            crit.append((1.0 / max(r["ratio_to_fidc"]), "RMS e <= FIDC's"))
        elif r["plant"] == "encoder 2^16":
            crit.append((1.2 / max(r["ratio_to_ideal"]), "RMS e <= 1.2x ideal sensor"))
        elif r["plant"] == HOLD:
            crit.append((2.0 / max(r["ratio_to_nominal"]), "RMS e <= 2x nominal"))
        else:  # 2^12 + noise: no goal stated beyond no limit cycle and the torque bound
            pass
        margin, binds = min(crit)
        out.append((r["scheme"], r["plant"], margin > 1.0, margin, binds))
    return out


def format_row(r):
    head = f"{r['preset']:13s} {r['scheme']:12s} {r['step'] * 1e3:5.2f} ms {r['plant']:26s}"
    if "failed" in r:
        return head + " FAILED " + r["failed"][:70]
    e, pk, hf, q = r["rms_e_2_10"], r["peak_tau_after_0_1"], r["hf_tau"], r["ratio_to_fidc"]
    extra = ""
    for key, name in (("ratio_to_ideal", "x ideal"), ("ratio_to_nominal", "x nominal")):
        if key in r:
            extra += f" ({r[key][0]:.2f}/{r[key][1]:.2f} {name})"
    return head + (f" e {e[0]:.2e}/{e[1]:.2e} (x FIDC {q[0]:.2f}/{q[1]:.2f}){extra} peak {pk[0]:.1f}/{pk[1]:.1f}"
                   f" HF {hf[0]:.3f}/{hf[1]:.3f}")


def goal_table(rows):
    """Markdown: sampled_1ms at 1 ms beside FIDC at 50 us Gauss-Seidel, per plant and master."""
    at = {(r["preset"], r["scheme"], r["step"], r["plant"]): r for r in rows}
    marks = {(s, p): (m, mg, b) for s, p, m, mg, b in goal(rows)}
    lines = ["| plant | FIDC 50 us GS: RMS e (rad) | " + " | ".join(
        f"{GOAL_PRESET} 1 ms {s}: RMS e, x FIDC, peak/HF tau (N.m), margin" for s in SCHEMES) + " |",
        "|---|---|" + "---|" * len(SCHEMES)]
    for pl in PLANTS:
        f = at.get(("fidc", "gauss-seidel", 5e-5, pl if pl in SCENARIOS else "nominal"))
        fcol = f"{f['rms_e_2_10'][0]:.2e}/{f['rms_e_2_10'][1]:.2e}" if f and "failed" not in f else "-"
        cols = []
        for s in SCHEMES:
            r = at.get((GOAL_PRESET, s, GOAL_STEP, pl))
            if r is None:
                cols.append("-")
                continue
            m = marks.get((s, pl))
            if "failed" in r:
                cols.append("diverged ✗")
                continue
            q = r["ratio_to_fidc"]
            cols.append(f"{r['rms_e_2_10'][0]:.2e}/{r['rms_e_2_10'][1]:.2e}, {q[0]:.2f}/{q[1]:.2f}, "
                        f"{max(r['peak_tau_after_0_1']):.0f}/{max(r['hf_tau']):.2f}, "
                        f"{m[1]:.2f}{'' if m[0] else ' ✗ ' + m[2]}")
        lines.append(f"| {pl} | {fcol} | " + " | ".join(cols) + " |")
    return "\n".join(lines)


def figure(rows, path):
    """Heat map per master: preset x (step, plant), colour log10 of RMS e / FIDC's (worse joint),
    black = diverged; the sampled_1ms row at 1 ms outlined."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    presets = [p for p in PRESETS if any(r["preset"] == p for r in rows)]
    steps = sorted({r["step"] for r in rows})
    at = {(r["preset"], r["scheme"], r["step"], r["plant"]): r for r in rows}
    fig, axes = plt.subplots(len(SCHEMES), 1, figsize=(16, 3.2 * len(SCHEMES) + 1), constrained_layout=True)
    for ax, s in zip(np.atleast_1d(axes), SCHEMES):
        z = np.full((len(presets), len(steps) * len(PLANTS)), np.nan)
        dead = np.zeros_like(z, dtype=bool)
        for i, p in enumerate(presets):
            for j, (h, pl) in enumerate((h, pl) for h in steps for pl in PLANTS):
                r = at.get((p, s, h, pl))
                if r is None:
                    continue
                if "failed" in r:
                    dead[i, j] = True
                else:
                    z[i, j] = np.log10(max(r["ratio_to_fidc"]))
        im = ax.imshow(np.where(dead, np.nan, z), aspect="auto", cmap="RdYlGn_r", vmin=-1.5, vmax=1.5)
        ax.imshow(np.where(dead, 1.0, np.nan), aspect="auto", cmap="gray_r", vmin=0, vmax=1)
        ax.set_yticks(range(len(presets)), presets)
        ax.set_xticks(range(len(steps) * len(PLANTS)), [pl for _ in steps for pl in PLANTS], rotation=90, fontsize=7)
        for k, h in enumerate(steps):
            ax.axvline(k * len(PLANTS) - 0.5, color="k", lw=1.5)
            ax.text(k * len(PLANTS) + len(PLANTS) / 2 - 0.5, -0.7, f"step {h * 1e3:g} ms", ha="center", fontsize=9)
        if GOAL_PRESET in presets and GOAL_STEP in steps:
            i, k = presets.index(GOAL_PRESET), steps.index(GOAL_STEP)
            ax.add_patch(plt.Rectangle((k * len(PLANTS) - 0.5, i - 0.5), len(PLANTS), 1, fill=False, lw=2.5, ec="b"))
        ax.set_title(f"{s}: log10(RMS e 2-10 s / FIDC's at 50 us Gauss-Seidel, same plant), worse joint; black = diverged",
                     fontsize=10, pad=14)
        fig.colorbar(im, ax=ax, shrink=0.8)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default=",".join(PRESETS))
    ap.add_argument("--steps", default=",".join(str(s) for s in STEPS))
    ap.add_argument("--schemes", default=",".join(SCHEMES))
    ap.add_argument("--workers", type=int, default=2, help="dask LocalCluster workers (0: serial)")
    ap.add_argument("--json", default=None)
    ap.add_argument("--figure", default=None)
    a = ap.parse_args(argv)
    args = (a.presets.split(","), [float(s) for s in a.steps.split(",")], a.schemes.split(","))
    if a.workers > 0:
        from dask.distributed import Client, LocalCluster

        with LocalCluster(n_workers=a.workers, threads_per_worker=1, processes=True) as lc, Client(lc) as client:
            rows = matrix(*args, client=client)
    else:
        rows = matrix(*args)
    for r in rows:
        print(format_row(r))
    print(goal_table(rows))
    if a.json:
        Path(a.json).write_text(json.dumps(rows, indent=1) + "\n")
    if a.figure:
        figure(rows, a.figure)


if __name__ == "__main__":
    main()
