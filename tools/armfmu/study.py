"""Studies at scale: many closed-loop runs on dask.distributed, results streamed to Parquet.

A *study* is a named list of *tasks*; a task is one closed-loop run (controller preset, its
parameter overrides, plant parameters, communication step, stop time, master scheme, seed).
Its id is a hash of that content, so the same run always has the same id: a study stored
in ``<out>/<name>/part-*.parquet`` can be resumed (``--resume``) without running any task
twice, and a task cannot be stored twice. Tasks run on a dask.distributed cluster: a
``LocalCluster`` (one single-threaded worker process per core by default, ``--workers N``)
or an existing scheduler (``--scheduler tcp://host:8786``). The FMUs, the preset files and,
for the native backend, the ``cosim`` binary and the SSPs are shipped to every worker by a WorkerPlugin
(no shared file system assumed); with ``--scheduler`` the armfmu package is uploaded too.

Backends (``--backend``): ``native`` runs ``target/release/cosim`` (the Rust runner) on the
closed-loop SSP of the preset (``target/ssp``, shipped to the workers too) with the task's
parameters as one ``.ssv``, and takes the metrics the runner computes (``cosim --metrics``: no
trajectory leaves the runner; ``armfmu.results`` reads its manifest); ``fmpy`` runs
``armfmu.master.run_closed_loop`` and ``evaluate``. Both give the same bits, but for
``hf_tau`` (numpy's moving average is a BLAS dot product): tests/python/host/test_study.py.

A run that an FMU ends with fmi2Error is a result (status "diverged", with the FMU's reason
and the time reached), not a lost task. Exceptions (a crashed runner, a lost worker) are
retried by dask (``retries``); a task that still fails is counted as an error, not stored,
and runs again on ``--resume``.

Built-in studies: ``montecarlo`` (N draws of the plant's p, fv, fc within +-30 %, disturbance
amplitude 0..5x, per controller preset, plus each preset on the nominal plant as reference),
``outofsample`` (law 2 as shipped out of sample: per draw of plant, reference, initial angles and
step, ``sampled_1ms`` under both masters beside FIDC at 50 us Gauss-Seidel on the same draw;
its report: the ratio's ECDF per master, the worst draws, ``--results-doc``), ``steps`` (the
communication-step sweep of the main job, both master schemes), ``gains`` (a grid over the OFTC
gains Kp, Kd and epsilon). Or a JSON file ``{"name": ..., "base": {...},
"tasks": [{...}, ...]}`` whose tasks have the keys of ``make_task``.

Usage: tools/study NAME|FILE.json [--n N] [--seed S] [--stop T] [--backend native|fmpy]
                   [--workers N] [--scheduler ADDRESS] [--out DIR] [--resume | --fresh]
                   [--results-doc docs/results.md]
(after a study: the per-preset table, the worst draws, ECDF plots; ``--report-only``.)
"""

from __future__ import annotations

import argparse
import hashlib
import itertools
import json
import math
import os
import shutil
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("MPLBACKEND", "Agg")

import numpy as np  # noqa: E402

from . import results, scenarios, sweep  # noqa: E402
from .fmi import CosimError  # noqa: E402
from .master import SCHEMES, Result, run_closed_loop  # noqa: E402
from .metrics import metrics  # noqa: E402
from .paths import DEFAULT_FMU_DIR, DEFAULT_OUT, FMU_SOURCES, MODELS, PLANT, REPO_ROOT, SHIPPED, fmu_path  # noqa: E402

NATIVE = REPO_ROOT / "target" / "release" / "cosim"  # cargo build --release -p robot_arm_host --bin cosim
BACKENDS = ("native", "fmpy")
PAIRS = ("rms_e_0_10", "rms_e_2_10", "max_abs_e_2_10", "peak_abs_tau", "rms_tau", "rms_obs_qd_err",
         "peak_obs_qd_err_0_01", "hf_tau", "growth", "peak_abs_tau_after_0_1")
TRANSIENT = 0.1  # s: peak_abs_tau_after_0_1 leaves out the start-up before it


# ---- tasks ------------------------------------------------------------------------------------
def _canon(x) -> str:
    return json.dumps(x, separators=(",", ":"), allow_nan=True)


def make_task(preset, step=5e-5, stop=10.0, scheme="gauss-seidel", controller_params=None,
              plant_params=None, seed=None, meta=None, trajectory_params=None) -> dict:
    """One run. ``controller_params``/``plant_params``/``trajectory_params`` (the
    TrajectoryGenerator's): name -> value, set in this order after the preset (``{"Kp": [10, 10]}``
    expands to Kp[1], Kp[2]). ``meta``: descriptive only (draw number, config name; not part of the
    id). The id is a hash of everything else (without trajectory parameters: as before they existed)."""
    scenarios.preset(preset)  # validates the name
    if scheme not in ("gauss-seidel", "jacobi"):
        raise ValueError(f"scheme {scheme!r}")
    content = {"preset": preset, "controller_params": dict(controller_params or {}),
               "plant_params": dict(plant_params or {}), "step": float(step), "stop": float(stop),
               "scheme": scheme, "seed": seed}
    if trajectory_params:
        content["trajectory_params"] = dict(trajectory_params)
    tid = hashlib.sha256(_canon(content).encode()).hexdigest()[:20]
    return {"id": tid, "trajectory_params": {}, **content, "meta": dict(meta or {})}


def unique(tasks):
    """Tasks with duplicate ids dropped (same content = same run), order kept."""
    seen, out = set(), []
    for t in tasks:
        if t["id"] not in seen:
            seen.add(t["id"])
            out.append(t)
    return out


def plant_defaults(fmu_dir=None) -> dict:
    """Start values of TwoLinkArm's parameters (the true plant), from its modelDescription."""
    from fmpy import read_model_description

    md = read_model_description(str(fmu_path(PLANT, fmu_dir)))
    return {v.name: float(v.start) for v in md.modelVariables if v.causality == "parameter" and v.start is not None}


def _pd_ok(p, margin=1e-3):
    return p[0] * p[1] > (1.0 + margin) * (p[2] * p[2] + p[3] * p[3])


def _set_order(p_from, p_to):
    """An order of p[1..4] such that the inertia matrix stays positive definite after every
    single set (the plant checks p1 p2 > p3^2 + p4^2 at each), or None."""
    for perm in itertools.permutations(range(4)):
        cur = list(p_from)
        ok = True
        for i in perm:
            cur[i] = p_to[i]
            if not _pd_ok(cur):
                ok = False
                break
        if ok:
            return [i + 1 for i in perm]
    return None


def montecarlo_draw(seed: int, i: int, nominal: dict, spread=0.3, dist_max=5.0):
    """Draw ``i`` of the study with ``seed`` (independent of N: draw i is the same for any N).
    Returns (plant parameters in a safe set order, meta). Redraws until p1 p2 > p3^2 + p4^2
    with a 0.1 % margin, and a set order keeping that true at every step, exists."""
    rng = np.random.default_rng([seed, i])
    p_nom = [nominal[f"p[{k}]"] for k in range(1, 5)]
    for redraw in range(1000):
        f = rng.uniform(1.0 - spread, 1.0 + spread, 8)
        dist = rng.uniform(0.0, dist_max)
        p = [p_nom[k] * f[k] for k in range(4)]
        order = _set_order(p_nom, p) if _pd_ok(p) else None
        if order is not None:
            break
    else:  # pragma: no cover
        raise RuntimeError("no positive definite draw")
    params = {f"p[{k}]": float(p[k - 1]) for k in order}
    params.update({"fv[1]": float(nominal["fv[1]"] * f[4]), "fv[2]": float(nominal["fv[2]"] * f[5]),
                   "fc[1]": float(nominal["fc[1]"] * f[6]), "fc[2]": float(nominal["fc[2]"] * f[7]),
                   "dist_amp[1]": float(nominal["dist_amp[1]"] * dist), "dist_amp[2]": float(nominal["dist_amp[2]"] * dist)})
    return params, {"draw": i, "redraws": redraw, "dist_scale": float(dist)}


def montecarlo(n=1000, seed=1, presets=None, stop=10.0, step=5e-5, fmu_dir=None):
    nominal = plant_defaults(fmu_dir)
    tasks = []
    for c in presets or scenarios.controller_names():
        tasks.append(make_task(c, step, stop, meta={"draw": -1, "preset": c}))  # the reference
        for i in range(n):
            params, meta = montecarlo_draw(seed, i, nominal)
            tasks.append(make_task(c, step, stop, plant_params=params, seed=seed, meta=dict(meta, preset=c)))
    return tasks


def steps_study(stop=10.0, controllers=None):

    return [make_task(c, h, stop, scheme=s, meta={"config": c})
            for s in ("gauss-seidel", "jacobi") for c in (controllers or sweep.CONTROLLERS) for h in sweep.STEPS]


def gains_study(stop=10.0, step=5e-5):
    grid = itertools.product([50.0, 100.0, 200.0], [25.0, 50.0, 100.0], [0.005, 0.01, 0.02])
    return [make_task("oftc", step, stop, controller_params={"Kp": [kp, kp], "Kd": [kd, kd], "epsilon": eps},
                      meta={"Kp": kp, "Kd": kd, "epsilon": eps}) for kp, kd, eps in grid]


# ---- the out-of-sample study of law 2 ----------------------------------------------------------
OOS_PRESET, OOS_BASELINE, OOS_BASELINE_STEP = "sampled_1ms", "fidc", 5e-5
OOS_STEPS_PER_S = (800, 1250)  # the law-2 run's step is 1/k s, k uniform: 0.8-1.25 ms
OOS_AMPLITUDE, OOS_FREQUENCY, OOS_OFFSET = (0.3, 1.0), (0.5, 2.0), 0.5  # rad, Hz, +-rad; per joint
OOS_SECOND_TONE = (0.2, 0.5)  # two-tone: this share of the amplitude goes to the second tone
OOS_Q0 = 1.0  # the arm's initial angles q0[i] (and the quintic's goal) within +-1 rad
OOS_MOVE_START, OOS_MOVE_DURATION = (0.5, 1.5), (2.0, 5.5)  # s: the hold lasts >= 3 s of 10 s
# draw i has the kind OOS_KIND_CYCLE[i % 10]: 40 % sine, 30 % two-tone, 30 % quintic with hold
OOS_KIND_CYCLE = ("sine",) * 4 + ("two-tone",) * 3 + ("quintic with hold",) * 3
# The goal per master: this share of the draws within 1x FIDC, none diverged, torque bounds (N.m).
OOS_GOAL = {"within_1x": 0.99, "peak_tau_after_0_1_max": 50.0, "hf_tau_max": 1.0}
OOS_DIST_BANDS = (0.0, 1.0, 2.5, 5.0)  # the report's bands of the disturbance amplitude (x nominal)


def outofsample_reference(kind, rng, q0) -> dict:
    """The TrajectoryGenerator parameters of one drawn reference of ``kind`` (scenarios.REFERENCE_KINDS);
    the quintic starts where the arm starts (q0) and holds its goal for the last 3 s or more."""
    if kind == "quintic with hold":
        return scenarios.quintic_parameters(q0, rng.uniform(-OOS_Q0, OOS_Q0, 2), rng.uniform(*OOS_MOVE_START),
                                            rng.uniform(*OOS_MOVE_DURATION))
    amplitude, frequency = rng.uniform(*OOS_AMPLITUDE, 2), rng.uniform(*OOS_FREQUENCY, 2)
    phase, offset = rng.uniform(0.0, 2.0 * np.pi, 2), rng.uniform(-OOS_OFFSET, OOS_OFFSET, 2)
    if kind == "sine":
        return scenarios.sine_parameters(amplitude, frequency, phase, offset)
    if kind != "two-tone":
        raise ValueError(f"reference kind {kind!r} (one of {scenarios.REFERENCE_KINDS})")
    share = rng.uniform(*OOS_SECOND_TONE, 2)
    second = (amplitude * share, rng.uniform(*OOS_FREQUENCY, 2), rng.uniform(0.0, 2.0 * np.pi, 2))
    return scenarios.sine_parameters(amplitude * (1.0 - share), frequency, phase, offset, second)


def outofsample_draw(seed: int, i: int, nominal: dict, stop=10.0):
    """Draw ``i`` (independent of N): (plant parameters: ``montecarlo_draw(seed, i)``'s plant and
    the initial angles q0; trajectory parameters; the law-2 step: stop / n nearest to 1/k s, so
    that the runner's grid ends at stop; meta)."""
    plant, meta = montecarlo_draw(seed, i, nominal)
    rng = np.random.default_rng([seed, i, 1])  # a stream of its own beside the plant's
    q0 = rng.uniform(-OOS_Q0, OOS_Q0, 2)
    plant.update({"q0[1]": float(q0[0]), "q0[2]": float(q0[1])})
    kind = OOS_KIND_CYCLE[i % len(OOS_KIND_CYCLE)]
    trajectory = outofsample_reference(kind, rng, q0)
    per_s = int(rng.integers(OOS_STEPS_PER_S[0], OOS_STEPS_PER_S[1] + 1))
    step = stop / max(1, round(stop * per_s))
    return plant, trajectory, step, dict(meta, kind=kind, law_step=step)


def outofsample(n=500, seed=1, stop=10.0, fmu_dir=None, law_params=None):
    """Per draw: FIDC at 50 us Gauss-Seidel (the baseline), and law 2 as shipped at the draw's step
    under both masters, on the same plant, reference and initial state; ``law_params``: controller
    parameters set on the law-2 runs after the preset (``--set``), the baseline unchanged."""
    nominal = plant_defaults(fmu_dir)
    tasks = []
    for i in range(n):
        plant, trajectory, step, meta = outofsample_draw(seed, i, nominal, stop)
        common = {"stop": stop, "plant_params": plant, "trajectory_params": trajectory, "seed": seed}
        tasks.append(make_task(OOS_BASELINE, OOS_BASELINE_STEP, meta=dict(meta, role="baseline"), **common))
        for scheme in SCHEMES:
            tasks.append(make_task(OOS_PRESET, step, scheme=scheme, controller_params=law_params,
                                   meta=dict(meta, role="law 2"), **common))
    return tasks


def from_file(path):
    spec = json.loads(Path(path).read_text())
    base = spec.get("base", {})
    return spec.get("name", Path(path).stem), [make_task(**dict(base, **t)) for t in spec["tasks"]]


def build(name, n=1000, seed=1, stop=10.0, fmu_dir=None, law_params=None):
    if name == "montecarlo":
        return name, montecarlo(n, seed, stop=stop, fmu_dir=fmu_dir)
    if name == "outofsample":
        return name, outofsample(n, seed, stop, fmu_dir, law_params)
    if name == "steps":
        return name, steps_study(stop)
    if name == "gains":
        return name, gains_study(stop)
    if Path(name).suffix == ".json" and Path(name).is_file():
        return from_file(name)
    raise SystemExit(f"study: unknown study {name!r} (montecarlo, outofsample, steps, gains, or a .json file)")


# ---- one task, in a worker --------------------------------------------------------------------


def _paths(fmu_dir=None, cosim=None):
    fmu_dir = fmu_dir or SHIPPED.get("fmu_dir") or DEFAULT_FMU_DIR
    cosim = cosim or SHIPPED.get("cosim") or NATIVE
    return Path(fmu_dir), Path(cosim)


def observer_peak(result, t1=0.1):
    """max |q̇ - q̂̇| over [0, t1] per joint (observer peaking), None for FIDC."""
    if result.qd_hat is None:
        return None
    w = result.t <= t1 + 1e-12
    return np.max(np.abs(result.qd - result.qd_hat)[w], axis=0).tolist()


def evaluate(r: Result) -> dict:
    """The metrics a study stores (armfmu.metrics + observer peak, HF torque, growth)."""
    m = metrics(r)
    m["peak_obs_qd_err_0_01"] = observer_peak(r)
    if r.t[-1] > 2.0 + 2 * sweep.SMOOTH_WINDOW:
        m["hf_tau"] = sweep.hf_torque(r)
        # as sweep.indicators: RMS e of the last quarter of [2, stop] vs the first quarter
        e = r.e[sweep.steady(r.t)]
        k = len(e) // 4
        rms = lambda x: np.sqrt(np.mean(x**2, axis=0))  # noqa: E731
        m["growth"] = (rms(e[-k:]) / np.maximum(rms(e[:k]), 1e-12)).tolist()
    else:
        m["hf_tau"] = m["growth"] = None
    late = sweep.steady(r.t[:-1], TRANSIENT)
    m["peak_abs_tau_after_0_1"] = np.max(np.abs(r.tau[late]), axis=0).tolist() if late.any() else None
    return m


def ssp_dir() -> Path:
    """The closed-loop systems (target/ssp, or the copies shipped to this worker)."""
    return Path(SHIPPED.get("ssp_dir") or REPO_ROOT / "target" / "ssp")


def _task_parameters(task) -> dict:
    """The task's plant, controller and trajectory parameters as ``component.variable`` values, in order."""
    values = {f"arm.{k}": v for k, v in results.expand(task["plant_params"]).items()}
    values.update({f"controller.{k}": v for k, v in results.expand(task["controller_params"]).items()})
    values.update({f"trajectory.{k}": v for k, v in results.expand(task.get("trajectory_params", {})).items()})
    return values


def _types(model, fmu_dir=None) -> dict:
    return results.variable_types(fmu_path(model, fmu_dir))


def run_native(task, fmu_dir=None, cosim=None, signals=False) -> results.CosimResult:
    """The task through the native runner: ``cosim --controller PRESET`` on the shipped SSP,
    the task's parameters as one ``.ssv`` after the preset (merged as the fmpy master merges
    them), the metrics computed by the runner; ``signals``: the trajectory too."""
    fmu_dir, cosim = _paths(fmu_dir, cosim)
    with tempfile.TemporaryDirectory(prefix="armfmu-task-") as tmp:
        args = ["--controller", task["preset"], "--ssp-dir", ssp_dir(), "--step", repr(task["step"]),
                "--stop", repr(task["stop"]), "--scheme", task["scheme"], "--metrics"]
        values = _task_parameters(task)
        if values:
            types = {"arm": _types(PLANT, fmu_dir), "controller": _types(scenarios.preset(task["preset"]).model, fmu_dir),
                     "trajectory": _types(scenarios.REFERENCE, fmu_dir)}
            args += ["--parameter-set", results.write_parameter_set(Path(tmp) / "task.ssv", task["id"], values, types)]
        if not signals:
            args.append("--no-signals")
        return results.run(cosim, args, Path(tmp) / "out")


def native_metrics(task, r: results.CosimResult) -> dict:
    """The runner's metrics with the keys of ``evaluate``, in its order."""
    pre = scenarios.preset(task["preset"])
    m = dict(r.metrics)
    out = {"controller": task["preset"], "label": pre.label, "scheme": task["scheme"], "step_s": task["step"],
           "stop_s": r.manifest["stop"]}
    out.update({k: m[k] for k in ("rms_e_0_10", "rms_e_2_10", "max_abs_e_2_10", "peak_abs_tau", "rms_tau",
                                  "rms_obs_qd_err")})
    out["wall_time_s"] = r.wall_time
    out.update({k: m[k] for k in ("peak_obs_qd_err_0_01", "hf_tau", "growth", "peak_abs_tau_after_0_1")})
    return out


def run_fmpy(task, fmu_dir=None) -> Result:
    fmu_dir, _ = _paths(fmu_dir)
    return run_closed_loop(task["preset"], step=task["step"], stop=task["stop"], fmu_dir=fmu_dir,
                           controller_params=task["controller_params"] or None,
                           plant_params=task["plant_params"] or None, scheme=task["scheme"],
                           trajectory_params=task.get("trajectory_params") or None)


def _diverged(err: CosimError) -> dict:
    return {"status": "diverged", "metrics": None, "model": err.model, "function": err.function,
            "fmi_status": err.status, "failed_at_s": err.time, "error": str(err),
            "reason": "\n".join(err.messages) or str(err), "result": None}


def run_task(task, backend="native", keep_result=False, fmu_dir=None, cosim=None) -> dict:
    """Run one task; returns its outcome: ``{"id", "status": "ok"|"diverged", "metrics"
    (evaluate()'s keys; native: computed by the runner), "model", "function", "fmi_status",
    "failed_at_s", "error" (full text with the FMU's log), "reason" (the FMU's log lines),
    "wall_time_s", "backend", "result" (if kept)}``."""
    t0 = time.perf_counter()
    out = {"id": task["id"], "backend": backend}
    ok = {"model": None, "function": None, "fmi_status": None, "failed_at_s": None, "error": None, "reason": None}
    if backend == "native":
        r = run_native(task, fmu_dir, cosim, signals=keep_result)
        if r.status == "failed":
            out.update(_diverged(r.error()))
        else:
            out.update(ok, status="ok", metrics=native_metrics(task, r),
                       result=r.to_result(task["preset"]) if keep_result else None)
    else:
        try:
            res = run_fmpy(task, fmu_dir)
        except CosimError as err:
            out.update(_diverged(err))
        else:
            out.update(ok, status="ok", metrics=evaluate(res), result=res if keep_result else None)
    out["wall_time_s"] = time.perf_counter() - t0
    return out


def flat(task, outcome, study="") -> dict:
    """One Parquet row."""
    row = {"id": task["id"], "study": study, "preset": task["preset"], "step": task["step"], "stop": task["stop"],
           "scheme": task["scheme"], "seed": task["seed"],
           "controller_params": _canon(task["controller_params"]), "plant_params": _canon(task["plant_params"]),
           "trajectory_params": _canon(task.get("trajectory_params", {})), "meta": _canon(task["meta"]),
           "backend": outcome["backend"], "status": outcome["status"],
           "failed_function": outcome["function"], "failed_at_s": outcome["failed_at_s"],
           "reason": outcome["reason"], "error": outcome["error"]}
    m = outcome["metrics"] or {}
    for k in PAIRS:
        v = m.get(k)
        for j in (0, 1):
            row[f"{k}_j{j + 1}"] = None if v is None or v[j] is None else float(v[j])
    row["wall_time_s"] = outcome["wall_time_s"]
    return row


# ---- shipping files to workers ----------------------------------------------------------------
def _payload(backend, fmu_dir=None, cosim=None) -> dict:
    fmu_dir, cosim = _paths(fmu_dir, cosim)
    files = {f"fmus/{m}.fmu": fmu_path(m, fmu_dir).read_bytes() for m in MODELS}
    for ssv in sorted(FMU_SOURCES.glob("*/presets/*.ssv")):
        files["fmu/" + str(ssv.relative_to(FMU_SOURCES))] = ssv.read_bytes()
    if backend == "native":
        files["bin/cosim"] = cosim.read_bytes()
        for ssp in sorted(ssp_dir().glob("*.ssp")):
            files[f"ssp/{ssp.name}"] = ssp.read_bytes()
    return files


try:
    from distributed.diagnostics.plugin import WorkerPlugin
except ImportError:  # pragma: no cover
    WorkerPlugin = object


class ShipFiles(WorkerPlugin):
    """Writes the FMUs, the presets and the cosim binary into the worker's local directory
    and points armfmu there (re-run on every worker that joins, e.g. one restarted by its
    nanny after a crash)."""

    name = "armfmu-ship"

    def __init__(self, files: dict):
        self.files = files
        h = hashlib.sha256()
        for k in sorted(files):
            h.update(k.encode())
            h.update(files[k])
        self.digest = h.hexdigest()[:12]

    def setup(self, worker):
        root = Path(worker.local_directory) / f"armfmu-{self.digest}"
        for rel, data in self.files.items():
            path = root / rel
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp = path.with_name(path.name + ".tmp")
            tmp.write_bytes(data)
            if rel.startswith("bin/"):
                tmp.chmod(0o755)
            os.replace(tmp, path)
        SHIPPED["fmu_dir"] = root / "fmus"
        if (root / "bin" / "cosim").is_file():
            SHIPPED["cosim"] = root / "bin" / "cosim"
            SHIPPED["ssp_dir"] = root / "ssp"
        scenarios.FMU_SOURCES = root / "fmu"
        scenarios._all.cache_clear()


def _upload_package(client):
    """For a remote cluster: the armfmu package as a zip (client.upload_file)."""
    import zipfile

    pkg = Path(__file__).resolve().parent
    tmp = Path(tempfile.mkdtemp(prefix="armfmu-pkg-")) / "armfmu_pkg.zip"
    with zipfile.ZipFile(tmp, "w") as z:
        for f in pkg.rglob("*.py"):
            z.write(f, "armfmu/" + str(f.relative_to(pkg)))
    client.upload_file(str(tmp))


def _worker_run(task, backend, keep_result):
    return run_task(task, backend, keep_result)


class Cluster:
    """A dask client: a LocalCluster (``workers`` single-threaded processes, default one per
    core) or an existing scheduler (``scheduler``), with the files shipped. A context manager."""

    def __init__(self, workers=None, scheduler=None, backend="native", fmu_dir=None, cosim=None, quiet=True):
        import logging

        from distributed import Client, LocalCluster

        if quiet:
            logging.getLogger("distributed").setLevel(logging.ERROR)
        self.cluster = None
        if scheduler:
            self.client = Client(scheduler)
            _upload_package(self.client)
        else:
            n = workers or os.cpu_count() or 1
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                        dashboard_address=":0", silence_logs=logging.ERROR if quiet else logging.WARNING)
            self.client = Client(self.cluster)
        self.client.register_plugin(ShipFiles(_payload(backend, fmu_dir, cosim)))

    def close(self):
        self.client.close()
        if self.cluster is not None:
            self.cluster.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Bar:
    """Progress bar (tqdm): tasks done (ok / diverged), errors, ETA."""

    def __init__(self, total, initial=0, desc="study", enabled=True):
        self.counts = {"ok": 0, "diverged": 0, "error": 0}
        self.bar = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=total, initial=initial, desc=desc, unit="run", file=sys.stderr,
                            dynamic_ncols=True, mininterval=0.5)

    def update(self, status):
        self.counts[status] += 1
        if self.bar is not None:
            self.bar.update(1)
            self.bar.set_postfix(self.counts, refresh=False)

    def close(self):
        if self.bar is not None:
            self.bar.close()


def execute(client, tasks, backend="native", keep=(), retries=2, on_done=None, bar=None, stop_after=None):
    """Submit ``tasks`` (key = task id: dask itself cannot run two futures for one id) and call
    ``on_done(task, outcome)`` as they complete; returns {id: outcome} of those that did not
    fail. ``stop_after``: raise KeyboardInterrupt after that many (a simulated Ctrl-C, tests)."""
    from distributed import as_completed

    by_id = {t["id"]: t for t in tasks}
    keep = set(keep)
    # longest runs first (priority = number of steps), so that the tail is short
    futures = [client.submit(_worker_run, t, backend, t["id"] in keep, key=f"armfmu-run-{t['id']}-{backend}",
                             retries=retries, pure=False, priority=int(round(t["stop"] / t["step"])) // 1000)
               for t in tasks]
    out = {}
    done = 0
    try:
        for fut in as_completed(futures):
            tid = fut.key.split("-")[2]
            if fut.status == "error":
                if bar:
                    bar.update("error")
                print(f"study: task {tid} failed: {fut.exception()!r}", file=sys.stderr)
                continue
            o = fut.result()
            out[tid] = o
            fut.release()
            if on_done is not None:
                on_done(by_id[tid], o)
            if bar:
                bar.update(o["status"])
            done += 1
            if stop_after is not None and done >= stop_after:
                raise KeyboardInterrupt
    except BaseException:
        client.cancel(futures)
        raise
    return out


def run_many(tasks, backend="native", workers=2, scheduler=None, keep=(), progress=True, client=None,
             fmu_dir=None):
    """Run tasks on a cluster, results in memory: {id: outcome} (used by the main job)."""
    tasks = unique(tasks)
    bar = Bar(len(tasks), desc="runs", enabled=progress)
    try:
        if client is not None:
            return execute(client, tasks, backend, keep, bar=bar)
        with Cluster(workers, scheduler, backend, fmu_dir) as c:
            return execute(c.client, tasks, backend, keep, bar=bar)
    finally:
        bar.close()


def run_serial(tasks, backend="native", fmu_dir=None):
    return {t["id"]: run_task(t, backend, fmu_dir=fmu_dir) for t in unique(tasks)}


# ---- the store --------------------------------------------------------------------------------
class Store:
    """``<dir>/part-NNNNNN.parquet``, each written atomically (temp file + rename). Rows are
    buffered and flushed every ``flush_rows`` rows or ``flush_s`` seconds. A part that cannot be
    read (truncated, corrupt) is moved aside as ``*.bad`` and its tasks count as not done."""

    def __init__(self, directory, flush_rows=100, flush_s=5.0):
        import pyarrow.parquet as pq

        self.dir = Path(directory)
        self.dir.mkdir(parents=True, exist_ok=True)
        self.flush_rows, self.flush_s = flush_rows, flush_s
        self.buf, self.last = [], time.monotonic()
        self.done, self.bad = set(), []
        seq = -1
        for f in sorted(self.dir.glob("part-*.parquet")):
            seq = max(seq, int(f.stem.split("-")[1]))
            try:
                ids = pq.read_table(f, columns=["id"]).column("id").to_pylist()
            except Exception as exc:  # noqa: BLE001  (truncated or corrupt: redo its tasks)
                print(f"study: {f.name} unreadable ({type(exc).__name__}); its tasks run again", file=sys.stderr)
                f.rename(f.with_suffix(".bad"))
                self.bad.append(f.name)
                continue
            dup = self.done.intersection(ids)
            if dup or len(set(ids)) != len(ids):
                raise RuntimeError(f"{f}: task ids stored twice: {sorted(dup)[:5]}")
            self.done.update(ids)
        for tmp in self.dir.glob(".part-*.tmp"):
            tmp.unlink()  # a write interrupted before its rename
        self.seq = seq + 1

    def add(self, row):
        if row["id"] in self.done:
            return  # cannot happen (done tasks are not submitted); never store twice
        self.done.add(row["id"])
        self.buf.append(row)
        if len(self.buf) >= self.flush_rows or time.monotonic() - self.last >= self.flush_s:
            self.flush()

    def flush(self):
        import pyarrow as pa
        import pyarrow.parquet as pq

        self.last = time.monotonic()
        if not self.buf:
            return
        name = f"part-{self.seq:06d}.parquet"
        tmp = self.dir / f".{name}.tmp"
        pq.write_table(pa.Table.from_pylist(self.buf, schema=SCHEMA), tmp)
        with open(tmp, "rb+") as f:
            os.fsync(f.fileno())
        os.replace(tmp, self.dir / name)
        self.seq += 1
        self.buf = []


def _schema():
    import pyarrow as pa

    fields = [("id", pa.string()), ("study", pa.string()), ("preset", pa.string()), ("step", pa.float64()),
              ("stop", pa.float64()), ("scheme", pa.string()), ("seed", pa.int64()),
              ("controller_params", pa.string()), ("plant_params", pa.string()), ("trajectory_params", pa.string()),
              ("meta", pa.string()),
              ("backend", pa.string()), ("status", pa.string()), ("failed_function", pa.string()),
              ("failed_at_s", pa.float64()), ("reason", pa.string()), ("error", pa.string())]
    fields += [(f"{k}_j{j}", pa.float64()) for k in PAIRS for j in (1, 2)]
    fields.append(("wall_time_s", pa.float64()))
    return pa.schema(fields)


try:
    SCHEMA = _schema()
except ImportError:  # pragma: no cover
    SCHEMA = None


def load(directory):
    """All stored rows of a study as a pyarrow Table (unreadable parts skipped)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    tables = []
    for f in sorted(Path(directory).glob("part-*.parquet")):
        try:
            tables.append(pq.read_table(f))
        except Exception:  # noqa: BLE001
            continue
    return pa.concat_tables(tables) if tables else SCHEMA.empty_table()


def run_study(name, tasks, out_dir, backend="native", workers=None, scheduler=None, resume=False,
              fresh=False, client=None, progress=True, stop_after=None, flush_rows=100, retries=2):
    """Run a study into ``out_dir``; returns (tasks run now, Store)."""
    tasks = unique(tasks)
    out_dir = Path(out_dir)
    if fresh and out_dir.exists():
        shutil.rmtree(out_dir)
    if not resume and any(out_dir.glob("part-*.parquet")):
        raise SystemExit(f"study: {out_dir} holds results; --resume to continue, --fresh to start over")
    store = Store(out_dir, flush_rows=flush_rows)
    (out_dir / "study.json").write_text(json.dumps({"name": name, "backend": backend, "tasks": tasks}) + "\n")
    todo = [t for t in tasks if t["id"] not in store.done]
    bar = Bar(len(tasks), initial=len(tasks) - len(todo), desc=name, enabled=progress)
    on_done = lambda t, o: store.add(flat(t, o, name))  # noqa: E731
    try:
        if todo:
            if client is not None:
                execute(client, todo, backend, on_done=on_done, bar=bar, stop_after=stop_after, retries=retries)
            else:
                with Cluster(workers, scheduler, backend) as c:
                    execute(c.client, todo, backend, on_done=on_done, bar=bar, stop_after=stop_after, retries=retries)
    finally:
        store.flush()  # what completed is kept, also on Ctrl-C
        bar.close()
    return todo, store


def run_study_here(name, tasks, out_dir, backend="native", fmu_dir=None):
    """``run_study`` without a cluster, one task after the other in this process (fresh)."""
    tasks = unique(tasks)
    out_dir = Path(out_dir)
    shutil.rmtree(out_dir, ignore_errors=True)
    store = Store(out_dir)
    (out_dir / "study.json").write_text(json.dumps({"name": name, "backend": backend, "tasks": tasks}) + "\n")
    for t in tasks:
        store.add(flat(t, run_task(t, backend, fmu_dir=fmu_dir), name))
    store.flush()
    return tasks, store


# ---- report -----------------------------------------------------------------------------------
def _nominal_reference(rows):
    """row -> the same preset's run on the nominal plant at the same step and master (draw -1)."""
    ref = {}
    for r in rows:
        meta = json.loads(r["meta"])
        if meta.get("draw") == -1 and r["status"] == "ok":
            ref[(r["preset"], r["step"], r["scheme"])] = r
    return lambda r: ref.get((r["preset"], r["step"], r["scheme"]))


def classify_rows(rows, reference=None):
    """Class of each stored row (the sweep's rule); ``reference``: row -> the row it is judged
    against (default: the preset's nominal-plant run); a failed reference counts as none."""
    reference = reference or _nominal_reference(rows)
    out = []
    for r in rows:
        ind = None
        if r["status"] == "ok" and r["hf_tau_j1"] is not None:
            ind = {k: [r[f"{k}_j1"], r[f"{k}_j2"]] for k in ("rms_e_2_10", "max_abs_e_2_10", "hf_tau", "growth")}
        rr = reference(r)
        rr = rr if rr is not None and rr["status"] == "ok" else None
        rind = None if rr is None else {k: [rr[f"{k}_j1"], rr[f"{k}_j2"]] for k in ("rms_e_2_10", "hf_tau")}
        out.append("diverged" if r["status"] != "ok" else ("n/a" if ind is None else sweep.classify(ind, rind)))
    return out


def report(directory, worst=5, figure=True):
    """Per preset: draws, fraction diverged / unstable / limit cycle, RMS e 2-10 s quantiles;
    the worst draws with their parameters. Markdown, printed and written to report.md; ECDF
    of RMS e per preset to ecdf.png."""
    directory = Path(directory)
    rows = load(directory).to_pylist()
    classes = classify_rows(rows)
    for r, c in zip(rows, classes):
        r["class"] = c
        r["rms"] = None if r["rms_e_2_10_j1"] is None else max(r["rms_e_2_10_j1"], r["rms_e_2_10_j2"])
    presets = list(dict.fromkeys(r["preset"] for r in rows))
    lines = ["| preset | draws | diverged | unstable | limit cycle | degraded | RMS e 2-10 s median | p90 | max | nominal |",
             "|---|---|---|---|---|---|---|---|---|---|"]
    worst_lines = []
    ecdf = {}
    for p in presets:
        rr = [r for r in rows if r["preset"] == p and json.loads(r["meta"]).get("draw", 0) != -1]
        nom = [r for r in rows if r["preset"] == p and json.loads(r["meta"]).get("draw") == -1]
        if not rr:
            continue
        n = len(rr)
        frac = lambda c: f"{100 * sum(r['class'] == c for r in rr) / n:.1f} %"  # noqa: E731
        vals = np.array([r["rms"] for r in rr if r["rms"] is not None])
        ecdf[p] = np.sort(vals)
        q = (lambda x: f"{np.quantile(vals, x):.3g}") if len(vals) else (lambda x: "-")
        nomv = f"{nom[0]['rms']:.3g}" if nom and nom[0]["rms"] is not None else "-"
        lines.append(f"| {scenarios.label(p) if p in scenarios.controllers() else p} | {n} | {frac('diverged')} | "
                     f"{frac('unstable')} | {frac('limit cycle')} | {frac('degraded')} | {q(0.5)} | {q(0.9)} | "
                     f"{(f'{vals.max():.3g}' if len(vals) else '-')} | {nomv} |")
        key = lambda r: (r["class"] != "diverged", -(r["rms"] or 0.0))  # noqa: E731
        for r in sorted(rr, key=key)[:worst]:
            meta = json.loads(r["meta"])
            pp = json.loads(r["plant_params"])
            ps = ", ".join(f"{k}={v:.4g}" for k, v in pp.items() if not k.startswith("dist_amp"))
            if r["status"] != "ok":
                res = f"diverged t={r['failed_at_s']:.3g} s"
            elif r["rms"] is None:
                res = f"{r['class']} (run shorter than 2 s)"
            else:
                res = f"{r['class']}, RMS e {r['rms']:.3g}, HF tau {max(r['hf_tau_j1'] or 0, r['hf_tau_j2'] or 0):.3g}"
            worst_lines.append(f"| {p} | {meta.get('draw')} | {res} | {meta.get('dist_scale', 0):.2f} | {ps} |")
    text = "\n".join(lines)
    if worst_lines:
        text += ("\n\nWorst draws (diverged first, then by RMS e 2-10 s, worse joint):\n\n"
                 "| preset | draw | outcome | dist x | plant parameters |\n|---|---|---|---|---|\n" + "\n".join(worst_lines))
    (directory / "report.md").write_text(text + "\n")
    if figure and ecdf:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(7, 4.5))
        for p, v in ecdf.items():
            if len(v):
                ax.step(v, np.arange(1, len(v) + 1) / len(v), where="post", label=p)
        ax.set_xscale("log")
        ax.set_xlabel("RMS e 2-10 s, worse joint [rad]")
        ax.set_ylabel("fraction of draws (diverged runs: never)")
        ax.grid(alpha=0.3, which="both")
        ax.legend(fontsize=8)
        ax.set_title(f"{directory.name}: ECDF per preset")
        fig.tight_layout()
        fig.savefig(directory / "ecdf.png", dpi=110)
        plt.close(fig)
    return text


# ---- the out-of-sample report -----------------------------------------------------------------
def _worse(r, key):
    a, b = r[f"{key}_j1"], r[f"{key}_j2"]
    return None if a is None or b is None else max(a, b)


def outofsample_runs(rows):
    """The law-2 rows of an out-of-sample study, each with its draw's baseline: ``ratio`` per
    joint (law-2 RMS e 2-10 s / FIDC's on the same draw; inf if law 2 diverged, None if FIDC
    did), ``worst`` (the worse joint's ratio), ``class`` (the sweep's rule against the baseline)."""
    meta = [json.loads(r["meta"]) for r in rows]
    base = {m["draw"]: r for r, m in zip(rows, meta) if m.get("role") == "baseline"}
    classes = classify_rows(rows, reference=lambda r: base.get(json.loads(r["meta"])["draw"]))
    out = []
    for r, m, c in zip(rows, meta, classes):
        if m.get("role") != "law 2":
            continue
        b = base.get(m["draw"])
        if b is None or b["status"] != "ok":
            ratio = None
        elif r["status"] != "ok":
            ratio = [math.inf, math.inf]
        else:
            ratio = [r[f"rms_e_2_10_j{j}"] / b[f"rms_e_2_10_j{j}"] for j in (1, 2)]
        out.append(dict(r, meta=m, baseline=b, ratio=ratio, worst=None if ratio is None else max(ratio), **{"class": c}))
    return out


def _master_summary(runs):
    """The figures of one master's law-2 runs (``outofsample_runs``)."""
    rated = [r for r in runs if r["worst"] is not None]
    worst = np.array([r["worst"] for r in rated])
    count = lambda c: sum(r["class"] == c for r in runs)  # noqa: E731
    peak = [_worse(r, "peak_abs_tau_after_0_1") for r in runs if r["status"] == "ok"]
    hf = [_worse(r, "hf_tau") for r in runs if r["status"] == "ok"]
    # a sample value (inverted CDF): a diverged run's inf stays inf, never inf - inf
    q = lambda x: float(np.quantile(worst, x, method="inverted_cdf")) if len(worst) else None  # noqa: E731
    def group(keep):
        k = [r["worst"] for r in rated if keep(r["meta"])]
        return {"draws": len(k), "within_1x": sum(x <= 1.0 for x in k), "max_ratio": max(k) if k else None}

    by_kind = {kind: group(lambda m, kind=kind: m["kind"] == kind) for kind in scenarios.REFERENCE_KINDS}
    last = OOS_DIST_BANDS[-1]  # the last band includes its end
    in_band = lambda x, a, b: a <= x < b or x == b == last  # noqa: E731
    by_dist = {f"dist {a:g}-{b:g}×": group(lambda m, a=a, b=b: in_band(m["dist_scale"], a, b))
               for a, b in zip(OOS_DIST_BANDS, OOS_DIST_BANDS[1:])}
    return {"by_disturbance": by_dist, "draws": len(runs), "rated": len(rated), "within_1x": int(np.sum(worst <= 1.0)),
            "ratio_median": q(0.5), "ratio_p90": q(0.9), "ratio_p99": q(0.99), "ratio_max": q(1.0),
            "diverged": count("diverged"), "unstable": count("unstable"), "limit_cycle": count("limit cycle"),
            "peak_tau_after_0_1_max": max((x for x in peak if x is not None), default=None),
            "hf_tau_max": max((x for x in hf if x is not None), default=None), "by_kind": by_kind,
            "hf_tau_over_goal": sum(x is not None and x > OOS_GOAL["hf_tau_max"] for x in hf),
            "peak_tau_over_goal": sum(x is not None and x > OOS_GOAL["peak_tau_after_0_1_max"] for x in peak),
            "ecdf": sorted(float(x) for x in worst)}


def _pairs(params, names, fmt="{:.2f}", scale=None):
    """``name a/b`` per name of a per-joint parameter, optionally as a factor of ``scale``'s."""
    def one(name):
        keys = sorted(k for k in params if k.split("[")[0] == name)
        return "/".join(fmt.format(params[k] / (scale[k] if scale else 1.0)) for k in keys)
    return ", ".join(f"{n} {one(n)}" for n in names if any(k.split("[")[0] == n for k in params))


def _draw_description(r, nominal):
    """A worst draw's parameters, short: kind, step, q0, the reference (per joint a/b), the plant
    (factors of the nominal plant's)."""
    pp, tp, m = json.loads(r["plant_params"]), json.loads(r["trajectory_params"]), r["meta"]
    if tp.get("shape") == 1:
        ref = f"{_pairs(tp, ['q_goal'])} rad, move {tp['t_start']:.2f}-{tp['t_start'] + tp['duration']:.2f} s"
    else:
        ref = _pairs(tp, ["amplitude", "frequency", "phase", "offset", "amplitude2", "frequency2", "phase2"])
    plant = "× nominal: " + _pairs(pp, ["p", "fv", "fc"], "{:.2f}", nominal)
    b = r["baseline"]
    return {"draw": m["draw"], "scheme": r["scheme"], "kind": m["kind"], "step_ms": 1e3 * r["step"],
            "ratio": r["ratio"], "rms_e": _worse(r, "rms_e_2_10"),
            "rms_e_fidc": None if b is None else _worse(b, "rms_e_2_10"), "class": r["class"],
            "failed_at_s": r["failed_at_s"], "dist_scale": m["dist_scale"],
            "q0": [pp["q0[1]"], pp["q0[2]"]], "reference": ref, "plant": plant}


def _timing(directory):
    """The last run's elapsed time (timing.json, written by ``main``), or None."""
    path = Path(directory) / "timing.json"
    return json.loads(path.read_text()) if path.is_file() else None


def outofsample_summary(directory, worst=5, fmu_dir=None):
    """The study's figures per master (``_master_summary``), the worst draws, the baseline's failures."""
    rows = load(directory).to_pylist()
    nominal = plant_defaults(fmu_dir)
    runs = outofsample_runs(rows)
    meta = [json.loads(r["meta"]) for r in rows]
    base = [r for r, m in zip(rows, meta) if m.get("role") == "baseline"]
    summary = {"draws": len(base), "stop_s": rows[0]["stop"] if rows else None, "seed": rows[0]["seed"] if rows else None,
               "kinds": {k: sum(m.get("kind") == k for m in meta if m.get("role") == "baseline")
                         for k in scenarios.REFERENCE_KINDS},
               "baseline_failed": sum(r["status"] != "ok" for r in base), "masters": {}, "worst": {},
               "timing": _timing(directory)}
    key = lambda r: math.inf if r["worst"] is None else -r["worst"]  # noqa: E731  (no baseline: last)
    for scheme in SCHEMES:
        mr = [r for r in runs if r["scheme"] == scheme]
        summary["masters"][scheme] = _master_summary(mr)
        summary["worst"][scheme] = [_draw_description(r, nominal) for r in sorted(mr, key=key)[:worst]]
    return summary


def _fmt(x, spec="{:.2f}"):
    return "-" if x is None else ("∞" if x == math.inf else spec.format(x))


def outofsample_goal(m) -> list:
    """The goal's criteria one master's figures (``_master_summary``) miss (empty: met)."""
    missed = []
    if m["within_1x"] < OOS_GOAL["within_1x"] * m["rated"] or not m["rated"]:
        missed.append(f"within 1× on < {100 * OOS_GOAL['within_1x']:g} %")
    if m["diverged"]:
        missed.append("a run diverged")
    for key, what in (("peak_tau_after_0_1_max", "peak abs τ after 0.1 s"), ("hf_tau_max", "HF τ")):
        if m[key] is None or m[key] > OOS_GOAL[key]:
            missed.append(f"{what} > {OOS_GOAL[key]:g} N·m")
    return missed


def outofsample_table(summary, timing=True) -> str:
    """Markdown: the draws (and, with ``timing``, the study's time); per master the fraction within
    1x FIDC, the ratio's quantiles, failures, torque maxima; per reference kind; the worst draws."""
    kinds = ", ".join(f"{k} {v}" for k, v in summary["kinds"].items())
    tm = summary.get("timing") if timing else None
    took = "" if not tm else f"; {tm['tasks']} runs in {tm['elapsed_s']:.0f} s on {tm['workers']} workers"
    failed = summary["baseline_failed"]
    base = (f"the FIDC baseline failed on {failed} draw{'s' if failed > 1 else ''} (no ratio there)" if failed
            else "FIDC completed every draw")
    lines = [f"{summary['draws']} draws (references: {kinds}; {base}{took}).", "",
             "| master | draws | within 1× FIDC | ratio median / p90 / p99 / max | diverged | unstable | limit cycle | "
             f"peak abs τ after 0.1 s: max [N·m], runs > {OOS_GOAL['peak_tau_after_0_1_max']:g} | "
             f"HF τ: max [N·m], runs > {OOS_GOAL['hf_tau_max']:g} |",
             "|---|---|---|---|---|---|---|---|---|"]
    for scheme, m in summary["masters"].items():
        frac = f"{m['within_1x']} of {m['rated']} ({100 * m['within_1x'] / max(m['rated'], 1):.1f} %)"
        quant = " / ".join(_fmt(m[k]) for k in ("ratio_median", "ratio_p90", "ratio_p99", "ratio_max"))
        lines.append(f"| {scheme} | {m['draws']} | {frac} | {quant} | {m['diverged']} | {m['unstable']} | "
                     f"{m['limit_cycle']} | {_fmt(m['peak_tau_after_0_1_max'], '{:.1f}')}, {m['peak_tau_over_goal']} | "
                     f"{_fmt(m['hf_tau_max'], '{:.3f}')}, {m['hf_tau_over_goal']} |")
    goal = [f"{scheme} " + ("met" if not miss else "missed (" + ", ".join(miss) + ")")
            for scheme, miss in ((s, outofsample_goal(m)) for s, m in summary["masters"].items())]
    lines += ["", f"Goal (≥ {100 * OOS_GOAL['within_1x']:g} % of the draws within 1× FIDC, none diverged, peak abs τ "
              f"after 0.1 s ≤ {OOS_GOAL['peak_tau_after_0_1_max']:g} N·m, HF τ ≤ {OOS_GOAL['hf_tau_max']:g} N·m): "
              + "; ".join(goal) + "."]
    groups = [("by_kind", k) for k in summary["kinds"]]
    groups += [("by_disturbance", k) for k in next(iter(summary["masters"].values()))["by_disturbance"]]
    lines += ["", "Within 1× FIDC / draws, max ratio, per reference kind and disturbance amplitude:", "",
              "| master | " + " | ".join(k for _, k in groups) + " |", "|---|" + "---|" * len(groups)]
    for scheme, m in summary["masters"].items():
        cells = [f"{b['within_1x']}/{b['draws']}, {_fmt(b['max_ratio'])}" for b in (m[g][k] for g, k in groups)]
        lines.append(f"| {scheme} | " + " | ".join(cells) + " |")
    lines += ["", "Worst draws (ratio = law-2 RMS e 2–10 s / FIDC's on the same draw, joint 1 / joint 2):", "",
              "| master | draw | kind | step [ms] | ratio | RMS e law 2, FIDC (worse joint) [rad] | class | dist × | "
              "q0 [rad] | reference (joint 1/2) | plant |", "|---|---|---|---|---|---|---|---|---|---|---|"]
    for scheme, ws in summary["worst"].items():
        for w in ws:
            ratio = "-" if w["ratio"] is None else " / ".join(_fmt(x) for x in w["ratio"])
            rms = f"{_fmt(w['rms_e'], '{:.2e}')}, {_fmt(w['rms_e_fidc'], '{:.2e}')}"
            lines.append(f"| {scheme} | {w['draw']} | {w['kind']} | {w['step_ms']:.3f} | {ratio} | {rms} | {w['class']} | "
                         f"{w['dist_scale']:.2f} | {w['q0'][0]:.2f}, {w['q0'][1]:.2f} | {w['reference']} | {w['plant']} |")
    return "\n".join(lines)


def outofsample_command(summary) -> str:
    """The command that runs the study the summary is of."""
    extra = "" if summary["seed"] in (None, 1) else f" --seed {summary['seed']}"
    extra += "" if summary["stop_s"] in (None, 10.0) else f" --stop {summary['stop_s']:g}"
    return f"tools/study outofsample --n {summary['draws']}{extra}"


def outofsample_markdown(summary, timing=True) -> str:
    """The command, then ``outofsample_table``: report.md, and without the time (it is the
    machine's) the block of docs/results.md."""
    return f"`{outofsample_command(summary)}`:\n\n" + outofsample_table(summary, timing)


def _ecdf_figure(summary, path):
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for scheme, m in summary["masters"].items():
        v = np.array(m["ecdf"])
        v = v[np.isfinite(v)]  # a diverged run never reaches the curve
        if len(v):
            ax.step(v, np.arange(1, len(v) + 1) / max(m["rated"], 1), where="post", label=f"{OOS_PRESET}, {scheme}")
    ax.axvline(1.0, color="k", lw=0.8, ls="--")
    ax.set_xscale("log")
    ax.set_xlabel(f"RMS e 2-{summary['stop_s']:g} s / FIDC's at 50 us Gauss-Seidel on the same draw (worse joint)")
    ax.set_ylabel("fraction of draws")
    ax.grid(alpha=0.3, which="both")
    ax.legend(fontsize=8)
    ax.set_title(f"out of sample: {summary['draws']} draws, ECDF of the ratio per master")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def outofsample_report(directory, figure=True, results_doc=None):
    """report.md (the table of ``outofsample_table``), summary.json and ecdf_ratio.png in the
    study's folder; with ``results_doc``, that page's ``outofsample`` block rewritten too."""
    directory = Path(directory)
    summary = outofsample_summary(directory)
    text = outofsample_markdown(summary)
    (directory / "report.md").write_text(text + "\n")
    (directory / "summary.json").write_text(json.dumps(summary, indent=1) + "\n")
    if figure:
        _ecdf_figure(summary, directory / "ecdf_ratio.png")
    if results_doc is not None:
        from . import results_doc as doc

        page = Path(results_doc)
        new, _ = doc.render(page.read_text(encoding="utf-8"), {"outofsample": summary})
        page.write_text(new, encoding="utf-8")
    return text


def _assignment(text):
    """NAME=VALUE of --set: an int if VALUE reads as one, else a float."""
    name, sep, value = text.partition("=")
    if not (sep and name):
        raise SystemExit(f"study: --set wants NAME=VALUE, not {text!r}")
    try:
        return name, int(value)
    except ValueError:
        return name, float(value)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("study", nargs="?", default="montecarlo", help="montecarlo, outofsample, steps, gains or FILE.json")
    ap.add_argument("--n", type=int, default=1000, help="draws (Monte Carlo: per preset; default 1000)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--stop", type=float, default=10.0)
    ap.add_argument("--backend", choices=BACKENDS, default="native")
    ap.add_argument("--workers", type=int, default=None, help="LocalCluster worker processes (default: one per core)")
    ap.add_argument("--scheduler", default=None, help="address of an existing dask scheduler (tcp://host:8786)")
    ap.add_argument("--out", default=str(DEFAULT_OUT / "study"))
    ap.add_argument("--resume", action="store_true", help="skip the tasks already stored")
    ap.add_argument("--fresh", action="store_true", help="delete stored results first")
    ap.add_argument("--report-only", action="store_true")
    ap.add_argument("--results-doc", default=None,
                    help="outofsample: rewrite this page's generated block of the study (docs/results.md)")
    ap.add_argument("--set", action="append", default=[], metavar="NAME=VALUE",
                    help="outofsample: a controller parameter of the law-2 runs, after the preset (repeatable)")
    args = ap.parse_args(argv)
    law_params = dict(_assignment(a) for a in args.set)
    if law_params and (args.study != "outofsample" or args.results_doc):
        ap.error("--set applies to outofsample only, and not with --results-doc (the docs show the preset as shipped)")
    name, tasks = build(args.study, args.n, args.seed, args.stop, law_params=law_params or None)
    out = Path(args.out) / name
    if not args.report_only:
        t0 = time.perf_counter()
        try:
            todo, store = run_study(name, tasks, out, args.backend, args.workers, args.scheduler, args.resume, args.fresh)
        except KeyboardInterrupt:
            print(f"\nstudy: interrupted; what completed is stored in {out}; continue with --resume", file=sys.stderr)
            return 130
        elapsed = time.perf_counter() - t0
        print(f"study {name}: {len(tasks)} tasks, {len(todo)} run now in {elapsed:.1f} s, "
              f"{len(store.done)} stored in {out}", file=sys.stderr)
        if len(todo) == len(tasks):  # the whole study in one go: its time is the study's time
            (out / "timing.json").write_text(json.dumps({"elapsed_s": elapsed, "tasks": len(tasks),
                                                         "workers": args.workers or os.cpu_count()}) + "\n")
    print(outofsample_report(out, results_doc=args.results_doc) if name == "outofsample" else report(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
