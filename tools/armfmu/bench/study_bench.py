"""Benchmark of armfmu.study (a measurement, not a test): throughput, per-task overhead, memory.

1. Throughput: the same M Monte Carlo tasks (OFTC preset, drawn plants, 10 s at 50 us; native
   backend) run (a) by the bare runner in series (``cosim`` with the task's parameters, no
   output), (b) by ``run_task`` in series in this process (the runner computing the metrics
   into its manifest, read back: the cost of one task), (c) on a LocalCluster with 1 worker and (d) with 2 workers. Repeated R times;
   medians. Overhead per task = wall(1 worker)/M - cost of a task in series.
2. Memory: a 1000-task study (short tasks, 1 s, to keep the benchmark short) on 2 workers,
   streamed to Parquet; RSS of each worker process sampled every 0.5 s.
3. Extrapolation (a model, stated as such) of a 100,000-draw study on a 64-core cluster.

Usage: python -m armfmu.bench.study_bench [--m 12] [--repeat 3] [--memory-tasks 1000] [--json FILE]
(or tools/study --bench)
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from .. import results, study


def bare_runner(tasks):
    """The runner alone: the same system and parameters as the task, no metrics, no output."""
    t0 = time.perf_counter()
    with tempfile.TemporaryDirectory() as tmp:
        for t in tasks:
            cmd = [str(study.NATIVE), "--controller", t["preset"], "--ssp-dir", str(study.ssp_dir()),
                   "--step", repr(t["step"]), "--stop", repr(t["stop"]), "--quiet"]
            values = study._task_parameters(t)
            if values:
                types = {"arm": study._types(study.PLANT), "controller": study._types(study.scenarios.preset(t["preset"]).model)}
                cmd += ["--parameter-set", str(results.write_parameter_set(Path(tmp) / "t.ssv", t["id"], values, types))]
            subprocess.run(cmd, check=False)
    return time.perf_counter() - t0


def serial_tasks(tasks):
    t0 = time.perf_counter()
    for t in tasks:
        study.run_task(t, "native")
    return time.perf_counter() - t0


def on_cluster(tasks, workers):
    with study.Cluster(workers=workers, backend="native") as c:
        # warm-up (imports, plugin) not timed
        study.execute(c.client, [study.make_task("oftc", stop=0.1)], "native")
        t0 = time.perf_counter()
        study.execute(c.client, tasks, "native")
        return time.perf_counter() - t0


def _noop(i):
    return i


def noop_overhead(n=2000, repeat=3):
    """dask's own cost per task (no-op tasks, 1 worker, collected with as_completed as
    study.execute does): robust to a loaded machine, unlike differences of run times."""
    from distributed import as_completed

    with study.Cluster(workers=1, backend="fmpy") as c:
        c.client.submit(_noop, -1).result()
        res = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            for f in as_completed([c.client.submit(_noop, i, pure=False) for i in range(n)]):
                f.result()
            res.append((time.perf_counter() - t0) / n)
    return statistics.median(res)


def memory(n_tasks, stop=1.0, workers=2):
    import psutil

    tasks = study.montecarlo(n=n_tasks - 1, seed=99, presets=["oftc"], stop=stop)
    samples = {}
    with study.Cluster(workers=workers, backend="native") as c, tempfile.TemporaryDirectory() as tmp:
        pids = c.client.run(os.getpid)
        procs = {addr: psutil.Process(pid) for addr, pid in pids.items()}
        done = threading.Event()

        def sample():
            while not done.is_set():
                for addr, p in procs.items():
                    try:
                        samples.setdefault(addr, []).append((time.monotonic(), p.memory_info().rss / 2**20))
                    except psutil.Error:
                        pass
                time.sleep(0.5)

        th = threading.Thread(target=sample, daemon=True)
        th.start()
        t0 = time.perf_counter()
        study.run_study("mem", tasks, Path(tmp) / "mem", client=c.client, progress=False)
        wall = time.perf_counter() - t0
        done.set()
        th.join()
    out = {}
    for addr, s in samples.items():
        rss = [x for _, x in s]
        k = max(len(rss) // 10, 1)
        out[addr] = {"first_10pct_median_MiB": statistics.median(rss[:k]), "last_10pct_median_MiB": statistics.median(rss[-k:]),
                     "max_MiB": max(rss), "samples": len(rss)}
    return {"tasks": len(tasks), "stop_s": stop, "wall_s": wall, "per_worker": out}


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--m", type=int, default=12, help="tasks per throughput measurement")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--memory-tasks", type=int, default=1000)
    ap.add_argument("--json", default=None)
    ap.add_argument("--noop-only", action="store_true", help="only dask's per-task cost (no-op tasks)")
    args = ap.parse_args(argv)
    noop = noop_overhead()
    print(json.dumps({"dask_noop_task_ms": 1e3 * noop}), flush=True)
    if args.noop_only:
        return 0
    tasks = study.montecarlo(n=args.m, seed=5, presets=["oftc"])[1:]
    res = {"m": args.m, "bare": [], "serial": [], "w1": [], "w2": []}
    for r in range(args.repeat):
        res["bare"].append(bare_runner(tasks))
        res["serial"].append(serial_tasks(tasks))
        res["w1"].append(on_cluster(tasks, 1))
        res["w2"].append(on_cluster(tasks, 2))
        print(f"repeat {r + 1}: " + ", ".join(f"{k} {res[k][-1]:.2f} s" for k in ("bare", "serial", "w1", "w2")),
              file=sys.stderr, flush=True)
    med = {k: statistics.median(res[k]) for k in ("bare", "serial", "w1", "w2")}
    m = args.m
    cost = med["serial"] / m
    overhead = med["w1"] / m - cost
    summary = {
        "runs_per_s": {"bare_runner_serial": m / med["bare"], "task_serial": m / med["serial"],
                       "1_worker": m / med["w1"], "2_workers": m / med["w2"]},
        "speedup_2_vs_1": med["w1"] / med["w2"],
        "task_cost_s": cost, "bare_runner_s": med["bare"] / m,
        "dask_overhead_per_task_s": overhead, "dask_overhead_pct_of_task": 100 * overhead / cost,
        "task_vs_bare_runner": med["serial"] / med["bare"],
        "dask_noop_task_ms": 1e3 * noop, "dask_noop_pct_of_task": 100 * noop / cost,
        "cluster_1w_vs_bare_runner": med["w1"] / med["bare"],
    }
    print(json.dumps(summary, indent=2))
    mem = memory(args.memory_tasks) if args.memory_tasks else None
    if mem:
        print(json.dumps(mem, indent=2))
    # extrapolation (a model): N tasks on C cores; compute N*cost/C, the scheduler handles one
    # task in ~s_sched (dask's docs: about 1 ms of scheduler time per task; measured here with
    # no-op tasks, which includes client and comm) and runs concurrently with compute
    n, cores = 100_000, 64
    s_sched = max(noop, 1e-3)
    compute = n * cost / cores
    sched = n * s_sched
    ext = {"tasks": n, "cores": cores, "task_cost_s": cost, "compute_s": compute, "scheduler_s": sched,
           "estimate_s": max(compute, sched) + 30.0,
           "model": "max(N*cost/cores, N*scheduler time per task) + 30 s start-up; scheduler is one process"}
    print(json.dumps({"extrapolation": ext}, indent=2))
    if args.json:
        Path(args.json).write_text(json.dumps({"raw": res, "summary": summary, "memory": mem, "extrapolation": ext}, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
