"""Robustness matrix of the sampled-data output-feedback law (issue 10).

preset x {Gauss-Seidel, Jacobi} x step {50 us, 0.2 ms, 1 ms, 2 ms} x plant {the six plant
presets, encoder 2^16, encoder 2^12 + noise 1e-4 rad} -> RMS e over 2-10 s, peak |tau| after
0.1 s, HF tau (``sweep.hf_torque``); plus the point-to-point reference with a 3 s hold
(TrajectoryGenerator preset ``point-to-point with hold``) with the estimates recorded.

Under Jacobi the law's ``delay_steps`` is set to 1 (the preset's own value under
Gauss-Seidel). The encoder scenarios feed the controller TwoLinkArm's ``q_meas``.

    .venv/bin/python -m armfmu.robustness [--presets sampled_1ms] [--steps 1e-3] [--json out/robustness.json]
"""

from __future__ import annotations

import argparse
import json
import math

import numpy as np

from . import scenarios
from .master import SCHEMES, run_alone, run_closed_loop
from .metrics import metrics
from .sweep import hf_torque

STEPS = (5e-5, 2e-4, 1e-3, 2e-3)
# FIDC's own RMS e 2-10 s at 50 us Gauss-Seidel with measured velocity (docs/results.md)
FIDC_50US = {
    "nominal": (2.52e-3, 7.04e-3), "disturbance x5": (3.03e-3, 7.22e-3), "friction x2": (1.68e-2, 2.01e-2),
    "inertia x2": (5.66e-3, 1.48e-2), "inertia x0.7": (2.91e-3, 6.01e-3), "inertia x0.5": (3.97e-3, 5.94e-3),
}
ENCODERS = {
    "encoder 2^16": {"encoder_counts": 2**16},
    "encoder 2^12 + noise 1e-4": {"encoder_counts": 2**12, "noise_std[1]": 1e-4, "noise_std[2]": 1e-4, "noise_seed": 7},
}
PLANTS = list(FIDC_50US) + list(ENCODERS)


def plant_params(plant: str) -> tuple[dict, bool]:
    """(TwoLinkArm parameters, whether the controller gets q_meas)."""
    if plant in ENCODERS:
        return dict(ENCODERS[plant]), True
    return scenarios.plant_scenario(plant), False


def law_params(preset: str, scheme: str) -> dict:
    pre = scenarios.preset(preset)
    if pre.parameters.get("law") == 2 and scheme == "jacobi":
        return {"delay_steps": 1}
    return {}


def cell(preset, scheme, step, plant, stop=10.0, fmu_dir=None, reference=None, controller_params=None):
    """One run -> dict of metrics (or the failure)."""
    pp, measured = plant_params(plant)
    cp = law_params(preset, scheme)
    cp.update(controller_params or {})
    try:
        r = run_closed_loop(preset, step=step, stop=stop, controller_params=cp, plant_params=pp, scheme=scheme,
                            fmu_dir=fmu_dir, reference=reference, measured=measured)
    except Exception as exc:  # a diverged co-simulation is a result of the matrix
        return {"preset": preset, "scheme": scheme, "step": step, "plant": plant, "failed": str(exc).splitlines()[0][:200]}
    m = metrics(r)
    late = r.t[:-1] >= 0.1
    out = {"preset": preset, "scheme": scheme, "step": step, "plant": plant,
           "rms_e_2_10": m["rms_e_2_10"], "peak_tau_after_0_1": np.max(np.abs(r.tau[late]), axis=0).tolist(),
           "hf_tau": hf_torque(r)}
    fidc = FIDC_50US.get(plant, FIDC_50US["nominal"])
    out["ratio_to_fidc"] = [out["rms_e_2_10"][j] / fidc[j] for j in range(2)]
    return out


def point_to_point(step, fmu_dir=None):
    """The TrajectoryGenerator's point-to-point reference on the grid of ``step`` (0..10 s), as
    a callable for ``run_closed_loop(reference=...)``."""
    n = int(round(10.0 / step))
    grid = step * np.arange(n + 1)
    names = ["q_ref[1]", "q_ref[2]", "qd_ref[1]", "qd_ref[2]", "qdd_ref[1]", "qdd_ref[2]"]
    rec = run_alone("TrajectoryGenerator", grid, fmu_dir=fmu_dir, params=scenarios.reference("point-to-point with hold"),
                    observe=names)
    table = [np.stack([rec[names[2 * i]], rec[names[2 * i + 1]]], axis=1) for i in range(3)]

    def ref(t):
        k = np.rint(np.asarray(t) / step).astype(int)
        return table[0][k], table[1][k], table[2][k]

    return ref


def hold_run(preset, scheme, step=1e-3, fmu_dir=None):
    """Point-to-point with hold: tracking, and the estimates' drift over the hold (7-10 s)."""

    ref = point_to_point(step, fmu_dir)
    res = cell(preset, scheme, step, "nominal", reference=ref, fmu_dir=fmu_dir)
    res["plant"] = "nominal, point-to-point with hold"
    return res


def matrix(presets=("sampled_1ms",), steps=STEPS, schemes=SCHEMES, plants=PLANTS, fmu_dir=None, progress=True):
    rows = []
    for preset in presets:
        for scheme in schemes:
            for step in steps:
                for plant in plants:
                    rows.append(cell(preset, scheme, step, plant, fmu_dir=fmu_dir))
                    if progress:
                        print(format_row(rows[-1]), flush=True)
            rows.append(hold_run(preset, scheme, fmu_dir=fmu_dir))
            if progress:
                print(format_row(rows[-1]), flush=True)
    return rows


def format_row(r):
    head = f"{r['preset']:12s} {r['scheme']:12s} {r['step'] * 1e3:5.2f} ms {r['plant']:36s}"
    if "failed" in r:
        return head + " FAILED " + r["failed"][:60]
    e, pk, hf, q = r["rms_e_2_10"], r["peak_tau_after_0_1"], r["hf_tau"], r["ratio_to_fidc"]
    return head + (f" e {e[0]:.2e}/{e[1]:.2e} (x FIDC {q[0]:.2f}/{q[1]:.2f}) peak {pk[0]:.1f}/{pk[1]:.1f}"
                   f" HF {hf[0]:.3f}/{hf[1]:.3f}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--presets", default="sampled_1ms")
    ap.add_argument("--steps", default=",".join(str(s) for s in STEPS))
    ap.add_argument("--schemes", default=",".join(SCHEMES))
    ap.add_argument("--json", default=None)
    a = ap.parse_args(argv)
    rows = matrix(a.presets.split(","), [float(s) for s in a.steps.split(",")], a.schemes.split(","))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(rows, f, indent=1)


if __name__ == "__main__":
    main()
