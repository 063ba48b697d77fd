"""The communication-step sweep (armfmu.sweep): the classification rule and a short sweep.

The full sweep (7 steps x 5 controllers x 10 s) is part of the main job (tools/run-experiment);
here the rule is checked on synthetic indicators, and a 3 s sweep of the paper's two
controllers at four steps must give the classes the 10 s sweep gives (docs/results.md):
OFTC tracks up to 0.2 ms and diverges at 1 ms; FIDC tracks at 50 us and is unstable from 0.2 ms.
"""

import json

import numpy as np
import pytest

from armfmu import master
from armfmu import sweep

REF = {"rms_e_2_10": [0.01, 0.01], "max_abs_e_2_10": [0.02, 0.02], "hf_tau": [0.05, 0.05], "growth": [1.0, 1.0]}


def ind(**kw):
    d = {k: list(v) for k, v in REF.items()}
    d.update(kw)
    return d


@pytest.mark.parametrize("indicators, expected", [
    (None, "diverged"),
    (ind(max_abs_e_2_10=[1.5, 0.02]), "unstable"),
    (ind(growth=[1.0, 3.0]), "unstable"),
    (ind(hf_tau=[0.05, 2.0]), "limit cycle"),
    (ind(hf_tau=[0.05, 0.9]), "tracks"),          # 18 x the reference but below the 1 N.m floor
    (ind(rms_e_2_10=[0.013, 0.01]), "degraded"),
    (ind(rms_e_2_10=[0.012, 0.012]), "tracks"),
    (REF, "tracks"),
])
def test_classification_rule(indicators, expected):
    assert sweep.classify(indicators, REF) == expected


def test_rule_order_unstable_before_limit_cycle():
    assert sweep.classify(ind(max_abs_e_2_10=[2.0, 2.0], hf_tau=[100.0, 100.0]), REF) == "unstable"


def test_hf_torque_sees_chatter_not_the_tracking_torque():
    h, stop = 5e-5, 4.0
    t = np.arange(int(round(stop / h)) + 1) * h
    smooth = np.stack([3 * np.sin(2 * np.pi * t[:-1]), 2 * np.cos(10 * t[:-1])], axis=1)
    chatter = np.stack([np.zeros(len(t) - 1), 0.5 * np.sign(np.sin(2 * np.pi * 2000 * t[:-1]))], axis=1)
    r = type("R", (), {})()
    r.t, r.step = t, h
    r.tau = smooth
    assert max(sweep.hf_torque(r)) < 0.01
    r.tau = smooth + chatter
    hf = sweep.hf_torque(r)
    assert hf[0] < 0.01 and hf[1] == pytest.approx(0.5, rel=0.02)


@pytest.fixture(scope="module")
def short_sweep(fmu_dir):
    return sweep.run_sweep(["oftc", "fidc"], steps=[1e-5, 5e-5, 2e-4, 1e-3], stop=3.0, fmu_dir=fmu_dir)


def test_short_sweep_classes(short_sweep):
    got = {(r["config"], r["step_s"]): r["class"] for r in short_sweep}
    assert got == {
        ("oftc", 1e-5): "tracks", ("oftc", 5e-5): "tracks", ("oftc", 2e-4): "tracks", ("oftc", 1e-3): "diverged",
        ("fidc", 1e-5): "tracks", ("fidc", 5e-5): "tracks", ("fidc", 2e-4): "unstable", ("fidc", 1e-3): "unstable",
    }, got
    assert sweep.largest_ok_step(short_sweep, "oftc") == 2e-4
    assert sweep.largest_ok_step(short_sweep, "fidc") == 5e-5
    failed = [r for r in short_sweep if r["class"] == "diverged"]
    assert all(r["failed_at_s"] is not None and "fmi2DoStep" in r["error"] for r in failed)


def test_sweep_outputs(short_sweep, tmp_path):
    files = sweep.write(short_sweep, tmp_path)
    assert [f.name for f in files] == ["sweep.json", "sweep.csv", "sweep.png"]
    data = json.loads((tmp_path / "sweep.json").read_text())
    assert "diverged" in data["rule"] and len(data["runs"]) == 8
    assert data["largest_tracking_step_s"] == {"oftc": 2e-4, "fidc": 5e-5}
    assert (tmp_path / "sweep.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    text = sweep.table(short_sweep)
    assert "limit cycle" not in text.splitlines()[0] and "diverged" in text and "unstable" in text
    md = sweep.markdown_table(short_sweep)
    assert md.count("\n") == 3 and "**tracks**" in md


def test_progress_callback_does_not_change_the_run(fmu_dir):
    calls = []
    a = master.run_closed_loop("fidc", step=5e-5, stop=0.2, fmu_dir=fmu_dir)
    b = master.run_closed_loop("fidc", step=5e-5, stop=0.2, fmu_dir=fmu_dir, progress=lambda k, n: calls.append((k, n)))
    np.testing.assert_array_equal(a.q, b.q)
    np.testing.assert_array_equal(a.tau, b.tau)
    assert 90 <= len(calls) <= 101 and calls[-1][0] <= 4000 and all(n == 4000 for _, n in calls)
