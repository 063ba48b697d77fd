"""The main job (armfmu.experiment, run by tools/run-experiment) end to end on a short horizon (the full 10 s run is the README's)."""

import csv
import json
import subprocess
import sys

from armfmu.paths import REPO_ROOT

FIGURES = ["fig2_tracking.png", "fig3_velocity_error.png", "fig4_tracking_error.png", "fig5_torque.png"]


def test_experiment_writes_table_metrics_and_figures(fmu_dir, cosim, tmp_path):
    # the sweep has its own test (test_sweep.py)
    p = subprocess.run([sys.executable, "-m", "armfmu.experiment", "--stop", "2.5", "--no-sweep", "--no-verify",
                        "--outofsample-draws", "2", "--out", str(tmp_path), "--fmu-dir", str(fmu_dir)],
                       capture_output=True, text=True, timeout=300, cwd=REPO_ROOT)
    assert p.returncode == 0, p.stderr
    # the first block is the main table; then the ablation and robustness tables follow
    blocks = p.stdout.strip().split("\n\n")
    assert len(blocks) >= 3 and "Robustness" in p.stdout and "Ablation" in p.stdout
    lines = blocks[0].splitlines()
    assert "[rad]" in lines[0] and "[N.m]" in lines[0] and "[rad/s]" in lines[0]  # units
    rows = [l for l in lines if l.startswith(("OFTC", "FIDC"))]
    assert [r.split("|")[0].strip() for r in rows] == [
        "OFTC + HGO (paper)", "OFTC + HGO + observer friction", "FIDC",
        # beyond the paper (docs/results.md)
        "OFTC + HGO tuned (eps 5 ms, F0)", "OFTC + extended HGO (eps 10 ms)",
        "OFTC + extended HGO (eps 2 ms, s 0.175, Kd 12.5, F0)"]
    # aligned: the column separators sit at the same positions in the header and every row
    bars = lambda line: [i for i, ch in enumerate(line) if ch == "|"]
    assert all(bars(r) == bars(lines[1]) for r in rows), "\n".join(lines)
    seps = lambda line: [i for i in range(len(line) - 2) if line[i:i + 3] == " | "]
    assert seps(lines[0])[: len(seps(lines[1]))] == seps(lines[1])

    data = json.loads((tmp_path / "metrics.json").read_text())
    assert [r["controller"] for r in data["runs"]] == ["oftc", "oftc_friction", "fidc", "oftc_tuned",
                                                       "oftc_eso", "oftc_beyond"]
    assert len(data["ablation"]) >= 3 and "rms_e_2_10_relative_to_fidc" in data
    assert all(r["status"] == "ok" for r in data["runs"])
    assert data["runs"][2]["rms_obs_qd_err"] is None
    assert data["runs"][0]["peak_abs_tau"][0] > 200  # tau(0) = 228 N.m
    with open(tmp_path / "metrics.csv") as f:
        table = list(csv.DictReader(f))
    n_robust = sum(len(v) for v in data["robustness"].values())
    assert len(table) == len(data["runs"]) + len(data["ablation"]) + n_robust
    assert [r["table"] for r in table[:len(data["runs"])]] == ["main"] * len(data["runs"])
    assert float(table[2]["rms_e_2_10_j1"]) < 0.02
    # the robustness matrix: every preset x master x step x plant, the goal's 18 cells at 1 ms, its figure
    cells = data["robustness_matrix"]["cells"]
    assert len(cells) == 7 * 2 * 4 * 9 and len({(c["preset"], c["scheme"], c["step"], c["plant"]) for c in cells}) == len(cells)
    assert len(data["robustness_matrix"]["goal"]) == 18
    assert all("failed" in c for c in cells if c["preset"] == "oftc" and c["step"] == 1e-3)  # the paper's law at 1 ms
    assert not any("failed" in c for c in cells if c["preset"] == "sampled_1ms")
    assert (tmp_path / "robustness_matrix.png").stat().st_size > 20_000
    # the out-of-sample study's few draws (its own test: test_study.py)
    oos = json.loads((tmp_path / "outofsample" / "summary.json").read_text())
    assert oos["draws"] == 2 and set(oos["masters"]) == {"gauss-seidel", "jacobi"}
    assert "tools/study outofsample --n 2 --stop 2.5" in (tmp_path / "outofsample" / "report.md").read_text()
    for name in FIGURES:
        png = tmp_path / name
        assert png.is_file() and png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
        assert png.stat().st_size > 20_000
