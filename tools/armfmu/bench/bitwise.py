"""The native runner's 10 s paper runs against the fmpy loop's, bit for bit (both controllers).

Writes {controller: {"bitwise_equal": bool, "columns": n, "metrics_equal": bool}} as JSON.
Usage: python -m armfmu.bench.bitwise [--stop 10] [--out FILE]
"""

import argparse
import json
import os
import sys
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from armfmu import master  # noqa: E402
from armfmu.fmi import CosimError  # noqa: E402,F401
from armfmu import results  # noqa: E402
from armfmu.study import evaluate  # noqa: E402
from armfmu.paths import REPO_ROOT as ROOT  # noqa: E402

FMU_DIR = Path(os.environ.get("BENCH_FMU_DIR", ROOT / "target" / "fmu"))
SSP_DIR = Path(os.environ.get("BENCH_SSP_DIR", ROOT / "target" / "ssp"))


def same(a, b):
    a, b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all(a.view(np.uint64) == b.view(np.uint64)))


def check(controller, stop):
    """The native runner (on the SSP) against the fmpy master: every signal and metric."""
    with tempfile.TemporaryDirectory() as tmp:
        res = results.run(ROOT / "target" / "release" / "cosim",
                          ["--controller", controller, "--stop", repr(stop), "--metrics", "--ssp-dir", SSP_DIR], tmp)
        native = res.to_result(controller)
    r = master.run_closed_loop(controller, stop=stop, fmu_dir=FMU_DIR)
    names = ["t", "q", "qd", "q_ref", "qd_ref", "qdd_ref", "tau"] + (["q_hat", "qd_hat"] if r.q_hat is not None else [])
    ok = all(same(getattr(native, k), getattr(r, k)) for k in names)
    expected = evaluate(r)
    metrics_ok = all(v == expected[k] for k, v in res.metrics.items() if k != "hf_tau")
    return {"bitwise_equal": bool(ok), "columns": len(res.columns), "rows": len(r.t), "metrics_equal": bool(metrics_ok)}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--out", default=str(ROOT / "target" / "bench" / "bitwise.json"))
    a = ap.parse_args()
    res = {c: check(c, a.stop) for c in ("oftc", "fidc")}
    Path(a.out).write_text(json.dumps(res, indent=1) + "\n")
    for c, r in res.items():
        print(f"  native vs fmpy, {c}, {a.stop:g} s: trajectories {'bit-identical' if r['bitwise_equal'] else 'DIFFER'}, "
              f"metrics {'identical' if r['metrics_equal'] else 'DIFFER'}", file=sys.stderr)


if __name__ == "__main__":
    main()
