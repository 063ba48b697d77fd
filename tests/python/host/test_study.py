"""armfmu.study: studies on a dask LocalCluster, results in Parquet parts, faults survived.

One 2-worker LocalCluster (native backend: the FMUs, the presets, the SSPs and target/release/cosim
are shipped to the workers by the study's WorkerPlugin) serves the module. Runs are short (1-2.5 s
of simulated time) so the module takes a few seconds.
"""

from __future__ import annotations

import json
import os
import signal
import threading
import time

import numpy as np
import pytest

from armfmu import study
from conftest import REPO_ROOT

METRIC_COLS = [f"{k}_j{j}" for k in study.PAIRS for j in (1, 2)]
HF_TAU_RTOL = 1e-12




@pytest.fixture(scope="module")
def cluster(cosim, fmu_dir):
    with study.Cluster(workers=2, backend="native", fmu_dir=fmu_dir) as c:
        yield c


def sample_tasks(n=20, stop=1.0):
    """A mix: presets, drawn plants, both schemes, one run that diverges (1 ms, paper's OFTC)."""
    nominal = study.plant_defaults()
    presets = ["oftc", "fidc", "oftc_friction", "oftc_beyond", "oftc_eso", "oftc_tuned"]
    tasks = [study.make_task("oftc", step=1e-3, stop=stop, meta={"why": "diverges"})]
    for i in range(n - 1):
        plant, meta = study.montecarlo_draw(7, i, nominal)
        tasks.append(study.make_task(presets[i % len(presets)], stop=stop, plant_params=plant, seed=7,
                                     scheme="jacobi" if i % 3 == 2 else "gauss-seidel", meta=meta))
    return tasks


def bits(x):
    return None if x is None else np.float64(x).view(np.uint64)


def stored(directory):
    rows = study.load(directory).to_pylist()
    return {r["id"]: r for r in rows}, [r["id"] for r in rows]


def test_task_ids_are_content_hashes_and_draws_are_reproducible():
    a = study.make_task("oftc", plant_params={"p[1]": 0.03}, meta={"x": 1})
    b = study.make_task("oftc", plant_params={"p[1]": 0.03}, meta={"x": 2})  # meta is not content
    c = study.make_task("oftc", plant_params={"p[1]": 0.0300001})
    assert a["id"] == b["id"] != c["id"]
    t1, t2 = study.montecarlo(n=30, seed=3, presets=["oftc"]), study.montecarlo(n=60, seed=3, presets=["oftc"])
    assert [t["id"] for t in t1] == [t["id"] for t in t2[:31]]  # draw i does not depend on N
    assert len({t["id"] for t in t2}) == 61
    nominal = study.plant_defaults()
    for t in t2[1:]:
        pp = t["plant_params"]
        p = [pp[f"p[{k}]"] for k in range(1, 5)]
        assert p[0] * p[1] > p[2] ** 2 + p[3] ** 2
        # each single set in the stored order keeps the inertia matrix positive definite
        cur = [nominal[f"p[{k}]"] for k in range(1, 5)]
        for k in [int(n[2]) for n in pp if n.startswith("p[")]:
            cur[k - 1] = pp[f"p[{k}]"]
            assert cur[0] * cur[1] > cur[2] ** 2 + cur[3] ** 2
        for n in ("p[1]", "fv[1]", "fc[2]"):
            assert 0.7 <= pp[n] / nominal[n] <= 1.3
        assert 0 <= pp["dist_amp[1]"] / nominal["dist_amp[1]"] <= 5


def test_cluster_study_equals_serial_bitwise(cluster, fmu_dir, tmp_path):
    tasks = sample_tasks(20)
    todo, store = study.run_study("sample", tasks, tmp_path / "s", client=cluster.client, progress=False)
    assert len(todo) == 20
    rows, ids = stored(tmp_path / "s")
    assert sorted(ids) == sorted(t["id"] for t in tasks)
    serial = study.run_serial(tasks, "native", fmu_dir=fmu_dir)
    for t in tasks:
        want = study.flat(t, serial[t["id"]])
        got = rows[t["id"]]
        assert got["status"] == want["status"]
        for col in METRIC_COLS + ["failed_at_s"]:
            assert bits(got[col]) == bits(want[col]), (t["preset"], col, got[col], want[col])
        assert got["reason"] == want["reason"]


def test_diverged_run_is_a_stored_result_with_the_reason(cluster, tmp_path):
    t = study.make_task("oftc", step=1e-3, stop=1.0)
    study.run_study("div", [t], tmp_path / "d", client=cluster.client, progress=False)
    (row,) = study.load(tmp_path / "d").to_pylist()
    assert row["status"] == "diverged" and row["failed_function"] == "fmi2DoStep"
    assert 0 < row["failed_at_s"] < 0.1
    assert "diverged" in row["reason"] and "TwoLinkArm" in row["error"]
    assert row["rms_e_0_10_j1"] is None


def test_native_and_fmpy_backends_same_bits(cosim, fmu_dir):
    nominal = study.plant_defaults()
    plant, _ = study.montecarlo_draw(11, 0, nominal)
    tasks = [study.make_task("oftc", stop=2.5, plant_params=plant),  # > 2.02 s: HF torque and growth too
             study.make_task("fidc", stop=2.5, scheme="jacobi", plant_params=plant),
             study.make_task("oftc_beyond", stop=1.0, controller_params={"epsilon": 0.0025}),
             study.make_task("sampled_1ms", step=1e-3, stop=1.0, trajectory_params=study.outofsample_draw(3, 4, nominal)[1]),
             study.make_task("oftc", step=1e-3, stop=1.0)]
    for t in tasks:
        a, b = study.run_task(t, "native", fmu_dir=fmu_dir), study.run_task(t, "fmpy", fmu_dir=fmu_dir)
        fa, fb = study.flat(t, a), study.flat(t, b)
        assert fa["status"] == fb["status"] and fa["reason"] == fb["reason"] and fa["error"] == fb["error"]
        for col in METRIC_COLS + ["failed_at_s"]:
            if col.startswith("hf_tau") and fb[col] is not None:
                # the runner's moving average sums in index order, numpy's is a BLAS dot product
                assert fa[col] == pytest.approx(fb[col], rel=HF_TAU_RTOL, abs=0), (t["preset"], col)
            else:
                assert bits(fa[col]) == bits(fb[col]), (t["preset"], col, fa[col], fb[col])
        if a["status"] == "ok":
            assert list(a["metrics"]) == list(b["metrics"])  # evaluate()'s keys, in its order
    assert fa["status"] == "diverged"


def test_kept_native_result_is_the_fmpy_trajectory(cosim, fmu_dir):
    t = study.make_task("oftc_friction", stop=0.5, controller_params={"Kp": [120, 110]},
                        plant_params={"dist_amp[1]": 0.3})
    a, b = study.run_task(t, "native", keep_result=True), study.run_task(t, "fmpy", keep_result=True, fmu_dir=fmu_dir)
    for name in ("t", "q", "qd", "q_ref", "tau", "q_hat", "qd_hat"):
        x, y = getattr(a["result"], name), getattr(b["result"], name)
        assert x.shape == y.shape and (x.view(np.uint64) == y.view(np.uint64)).all(), name


def test_killed_worker_study_completes_every_task_once(cluster, tmp_path):
    client = cluster.client
    tasks = sample_tasks(24, stop=5.0)
    pids = client.run(os.getpid)
    victim = sorted(pids.values())[0]
    killed = threading.Event()
    when = {}

    def kill():
        # mid-study by construction, not by a guessed delay: as soon as the first part is stored
        deadline = time.monotonic() + 60
        while not list((tmp_path / "k").glob("part-*.parquet")) and time.monotonic() < deadline:
            time.sleep(0.005)
        os.kill(victim, signal.SIGKILL)
        when["kill"] = time.monotonic()
        killed.set()

    th = threading.Thread(target=kill)
    th.start()
    todo, store = study.run_study("kill", tasks, tmp_path / "k", client=client, progress=False, flush_rows=3)
    end = time.monotonic()
    th.join()
    assert killed.is_set() and when["kill"] < end - 0.2, "the worker was not killed mid-study"
    rows, ids = stored(tmp_path / "k")
    assert len(ids) == len(set(ids)) == 24 and set(ids) == {t["id"] for t in tasks}
    assert sum(r["status"] == "ok" for r in rows.values()) == 23
    client.wait_for_workers(2, timeout=60)
    assert victim not in client.run(os.getpid).values()  # the nanny restarted it


def test_interrupt_and_resume_runs_each_task_once(cluster, tmp_path):
    tasks = sample_tasks(12)
    d = tmp_path / "r"
    with pytest.raises(KeyboardInterrupt):
        study.run_study("resume", tasks, d, client=cluster.client, progress=False, stop_after=5, flush_rows=2)
    _, ids = stored(d)
    assert len(ids) == 5
    with pytest.raises(SystemExit):  # results present: --resume or --fresh, nothing silently redone
        study.run_study("resume", tasks, d, client=cluster.client, progress=False)
    todo, _ = study.run_study("resume", tasks, d, client=cluster.client, progress=False, resume=True)
    assert {t["id"] for t in todo} == {t["id"] for t in tasks} - set(ids)  # none twice, none lost
    _, ids2 = stored(d)
    assert len(ids2) == len(set(ids2)) == 12
    todo, _ = study.run_study("resume", tasks, d, client=cluster.client, progress=False, resume=True)
    assert todo == []


def test_truncated_part_is_detected_and_its_tasks_redone(cluster, tmp_path):
    tasks = sample_tasks(8)
    d = tmp_path / "t"
    study.run_study("trunc", tasks, d, client=cluster.client, progress=False, flush_rows=3)
    parts = sorted(d.glob("part-*.parquet"))
    assert len(parts) >= 2
    import pyarrow.parquet as pq

    lost = set(pq.read_table(parts[0]).column("id").to_pylist())
    data = parts[0].read_bytes()
    parts[0].write_bytes(data[: len(data) // 2])  # a crash mid-write without the temp+rename
    todo, _ = study.run_study("trunc", tasks, d, client=cluster.client, progress=False, resume=True)
    assert {t["id"] for t in todo} == lost
    assert (d / (parts[0].stem + ".bad")).is_file()
    _, ids = stored(d)
    assert len(ids) == len(set(ids)) == 8


def test_report_table_and_figure(cluster, tmp_path):
    tasks = study.montecarlo(n=3, seed=1, presets=["oftc", "fidc"], stop=2.5)
    study.run_study("montecarlo", tasks, tmp_path / "m", client=cluster.client, progress=False)
    text = study.report(tmp_path / "m")
    assert "| OFTC + HGO (paper) | 3 |" in text and "| FIDC | 3 |" in text and "Worst draws" in text
    assert (tmp_path / "m" / "report.md").read_text().strip() == text.strip()
    assert (tmp_path / "m" / "ecdf.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    json.loads((tmp_path / "m" / "study.json").read_text())


def test_outofsample_draws_cover_the_stated_ranges_and_are_reproducible():
    nominal = study.plant_defaults()
    t10, t20 = study.outofsample(n=10, seed=5), study.outofsample(n=20, seed=5)
    assert [t["id"] for t in t10] == [t["id"] for t in t20[:30]]  # draw i does not depend on N
    assert len({t["id"] for t in t20}) == 60
    kinds = [t["meta"]["kind"] for t in t10 if t["meta"]["role"] == "baseline"]
    assert kinds == ["sine"] * 4 + ["two-tone"] * 3 + ["quintic with hold"] * 3
    for t in t20:
        plant, traj, step, meta = study.outofsample_draw(5, t["meta"]["draw"], nominal)
        assert t["plant_params"] == plant and t["trajectory_params"] == traj
        mc_plant, _ = study.montecarlo_draw(5, meta["draw"], nominal)
        assert {k: v for k, v in plant.items() if not k.startswith("q0")} == mc_plant
        assert all(abs(plant[f"q0[{j}]"]) <= 1.0 for j in (1, 2))
        if t["preset"] == "fidc":
            assert (t["step"], t["scheme"]) == (5e-5, "gauss-seidel")
            continue
        assert t["preset"] == "sampled_1ms" and t["step"] == step and 0.8e-3 <= step <= 1.25e-3
        assert round(10.0 / step) * step == pytest.approx(10.0, abs=1e-12)  # the runner's grid ends at stop
        j1 = {k[:-3]: v for k, v in traj.items() if k.endswith("[1]")}
        if meta["kind"] == "quintic with hold":
            assert traj["shape"] == 1 and j1["q_start"] == plant["q0[1]"] and abs(j1["q_goal"]) <= 1.0
            assert 0.5 <= traj["t_start"] and traj["t_start"] + traj["duration"] <= 7.0  # a hold of >= 3 s
            continue
        total = j1["amplitude"] + j1.get("amplitude2", 0.0)
        assert traj["shape"] == 0 and 0.3 <= total <= 1.0 and abs(j1["offset"]) <= 0.5 and 0.5 <= j1["frequency"] <= 2.0
        assert ("amplitude2" in j1) == (meta["kind"] == "two-tone")
        if "amplitude2" in j1:
            assert 0.2 <= j1["amplitude2"] / total <= 0.5 and 0.5 <= j1["frequency2"] <= 2.0


def test_outofsample_set_changes_the_law_2_runs_only():
    plain, changed = study.outofsample(n=3, seed=5), study.outofsample(n=3, seed=5, law_params={"omega_rate": 392.2})
    for a, b in zip(plain, changed):
        if a["preset"] == "fidc":
            assert a == b  # the baseline, stored under the same id, is not rerun
        else:
            assert b["controller_params"] == {"omega_rate": 392.2} and a["controller_params"] == {}
            assert a["id"] != b["id"] and {**a, "id": 0, "controller_params": {}} == {**b, "id": 0, "controller_params": {}}
    assert study._assignment("delay_steps=1") == ("delay_steps", 1)
    assert study._assignment("omega_rate=392.2") == ("omega_rate", 392.2)
    with pytest.raises(SystemExit):
        study.main(["outofsample", "--n", "1", "--set", "omega_rate=1", "--results-doc", "docs/results.md"])


def test_outofsample_study_runs_and_reports(cluster, tmp_path):
    # two draws (two-tone and quintic), 3 s: the metrics' window is [2 s, stop] as in every study
    tasks = [t for t in study.outofsample(n=8, seed=2, stop=3.0) if t["meta"]["draw"] in (4, 7)]
    assert len(tasks) == 6
    study.run_study("outofsample", tasks, tmp_path / "o", client=cluster.client, progress=False)
    text = study.outofsample_report(tmp_path / "o")
    summary = json.loads((tmp_path / "o" / "summary.json").read_text())
    assert summary["draws"] == 2 and summary["kinds"] == {"sine": 0, "two-tone": 1, "quintic with hold": 1}
    rows = {(json.loads(r["meta"])["draw"], r["preset"], r["scheme"]): r for r in study.load(tmp_path / "o").to_pylist()}
    for scheme in ("gauss-seidel", "jacobi"):
        m = summary["masters"][scheme]
        assert m["draws"] == 2 and m["diverged"] + m["rated"] >= 2 and len(m["ecdf"]) == m["rated"]
        for w in summary["worst"][scheme]:
            law, fidc = rows[(w["draw"], "sampled_1ms", scheme)], rows[(w["draw"], "fidc", "gauss-seidel")]
            assert w["ratio"] == [law[f"rms_e_2_10_j{j}"] / fidc[f"rms_e_2_10_j{j}"] for j in (1, 2)]
        peaks = [max(r["peak_abs_tau_after_0_1_j1"], r["peak_abs_tau_after_0_1_j2"]) for k, r in rows.items()
                 if k[1:] == ("sampled_1ms", scheme)]
        assert m["peak_tau_after_0_1_max"] == max(peaks)
    gs = summary["masters"]["gauss-seidel"]
    assert f"| gauss-seidel | 2 | {gs['within_1x']} of {gs['rated']} (" in text
    assert f"gauss-seidel {'met' if not study.outofsample_goal(gs) else 'missed'}" in text
    bad = dict(gs, within_1x=0, rated=2, diverged=1, hf_tau_max=1.5, peak_tau_after_0_1_max=9.0)
    assert study.outofsample_goal(bad) == ["within 1× on < 99 %", "a run diverged", "HF τ > 1 N·m"]
    assert "Worst draws" in text and "quintic with hold" in text
    assert "tools/study outofsample --n 2 --seed 2 --stop 3" in text
    assert (tmp_path / "o" / "report.md").read_text().strip() == text.strip()
    assert (tmp_path / "o" / "ecdf_ratio.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from armfmu import results_doc

    page, _ = results_doc.render("<!-- generated:outofsample -->\n<!-- /generated -->\n", {"outofsample": summary})
    assert "`tools/study outofsample --n 2 --seed 2 --stop 3`" in page and "| jacobi | 2 |" in page
