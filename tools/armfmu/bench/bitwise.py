"""The native runner's 10 s paper runs against the fmpy loop's, bit for bit (both controllers).

Writes {controller: {"bitwise_equal": bool, "columns": n, "metrics_equal": bool}} as JSON.
Usage: python -m armfmu.bench.bitwise [--stop 10] [--out FILE]
"""

import argparse
import json
import os
import subprocess
import sys
import tempfile
from pathlib import Path

import numpy as np

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
from armfmu import master  # noqa: E402
from armfmu.fmi import CosimError  # noqa: E402,F401
from armfmu.metrics import metrics  # noqa: E402,F401
from armfmu.paths import REPO_ROOT as ROOT  # noqa: E402

FMU_DIR = Path(os.environ.get("BENCH_FMU_DIR", ROOT / "target" / "fmu"))


def same(a, b):
    a, b = np.ascontiguousarray(a, dtype=float), np.ascontiguousarray(b, dtype=float)
    return a.shape == b.shape and bool(np.all(a.view(np.uint64) == b.view(np.uint64)))


def check(controller, stop):
    with tempfile.TemporaryDirectory() as tmp:
        csv, met = Path(tmp) / "r.csv", Path(tmp) / "m.json"
        subprocess.run([str(ROOT / "target" / "release" / "cosim"), "--controller", controller, "--stop", repr(stop),
                        "--csv", str(csv), "--metrics", str(met), "--quiet",
                        "--fmu-dir", str(FMU_DIR)], check=True, cwd=ROOT)
        d = np.genfromtxt(csv, delimiter=",", names=True, deletechars="")
        m = json.loads(met.read_text())
    r = master.run_closed_loop(controller, stop=stop, fmu_dir=FMU_DIR)
    n = len(r.t) - 1
    cols = [("t", r.t)]
    for j in (1, 2):
        cols += [(f"q[{j}]", r.q[:, j - 1]), (f"qd[{j}]", r.qd[:, j - 1]), (f"q_ref[{j}]", r.q_ref[:, j - 1]),
                 (f"qd_ref[{j}]", r.qd_ref[:, j - 1]), (f"qdd_ref[{j}]", r.qdd_ref[:, j - 1])]
        if r.q_hat is not None:
            cols += [(f"q_hat[{j}]", r.q_hat[:, j - 1]), (f"qd_hat[{j}]", r.qd_hat[:, j - 1])]
    ok = all(same(d[name], arr) for name, arr in cols)
    ok &= all(same(d[f"tau[{j}]"][:n], r.tau[:, j - 1]) for j in (1, 2))
    expected = metrics(r)
    metrics_ok = all(m[k] == v for k, v in expected.items() if k != "wall_time_s")
    return {"bitwise_equal": bool(ok), "columns": len(cols) + 2, "rows": n + 1, "metrics_equal": bool(metrics_ok)}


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
