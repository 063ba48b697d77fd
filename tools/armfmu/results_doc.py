"""The generated blocks of docs/results.md, written from the main job's out/*.json.

A block is ``<!-- generated:NAME -->`` ... ``<!-- /generated -->``, on lines of its own (a table)
or inside a sentence (one figure). :func:`update` rewrites every
block from ``RENDERERS[NAME]`` and leaves the prose around the blocks alone, so the tables always
say what the last run of the main job measured. The main job calls it after writing out/.

Usage: python -m armfmu.results_doc [--out out] [--doc docs/results.md] [--check]
(--check: exit 1 and name the blocks that differ from what out/ gives, without writing)
"""

from __future__ import annotations

import argparse
import json
import re
import sys
from pathlib import Path

from .paths import DEFAULT_OUT, REPO_ROOT

DEFAULT_DOC = REPO_ROOT / "docs" / "results.md"
BLOCK = re.compile(r"(<!-- generated:(?P<name>[a-z0-9-]+) -->(?P<newline>\n?))(?P<body>.*?)(<!-- /generated -->)", re.S)
BEYOND = ("oftc_tuned", "oftc_eso", "oftc_beyond")


def pair(values, fmt):
    return " / ".join(fmt.format(v) for v in values) if values not in (None, [None, None]) else "n/a"


def load(out: Path) -> dict:
    """The main job's results in out/: metrics, sweep, verification, and the summary of the last
    ``tools/study outofsample`` (out/study/outofsample; a missing file gives None)."""
    def read(name):
        p = Path(out) / name
        return json.loads(p.read_text()) if p.is_file() else None
    return {"metrics": read("metrics.json"), "sweep": read("sweep.json"), "verification": read("verification.json"),
            "outofsample": read("study/outofsample/summary.json")}


def metrics_table(data):
    """The main table: the paper's runs and the beyond-paper configurations at 50 us over 10 s."""
    lines = ["| configuration | RMS e 2–10 s [rad] | max abs e 2–10 s [rad] | RMS e 0–10 s [rad] | peak abs τ [N·m] | "
             "RMS τ [N·m] | RMS(q̇−q̂̇) 0.5–10 s [rad/s] | max abs(q̇−q̂̇) 0–0.1 s [rad/s] | HF τ [N·m] |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in data["metrics"]["runs"]:
        label = f"*beyond:* {r['label']}" if r["controller"] in BEYOND else r["label"]
        if r["status"] != "ok":
            lines.append(f"| {label} | failed: {r.get('error', '')} |" + " |" * 7)
            continue
        lines.append(f"| {label} | {pair(r['rms_e_2_10'], '{:.2e}')} | {pair(r['max_abs_e_2_10'], '{:.2e}')} | "
                     f"{pair(r['rms_e_0_10'], '{:.3g}')} | {pair(r['peak_abs_tau'], '{:.4g}')} | "
                     f"{pair(r['rms_tau'], '{:.3g}')} | {pair(r['rms_obs_qd_err'], '{:.2e}')} | "
                     f"{pair(r['peak_obs_qd_err_0_01'], '{:.3g}')} | {pair(r['hf_tau'], '{:.2g}')} |")
    return "\n".join(lines)


def relative_to_fidc(data):
    m = data["metrics"]
    labels = {r["controller"]: r["label"] for r in m["runs"]}
    lines = ["| configuration | RMS e 2–10 s relative to FIDC |", "|---|---|"]
    lines += [f"| {labels.get(k, k)} | {pair(v, '{:.2g}')} |" for k, v in m["rms_e_2_10_relative_to_fidc"].items()
              if k != "fidc"]
    return "\n".join(lines)


def robustness_table(data):
    """RMS e 2-10 s of the same controllers on the changed plants."""
    m = data["metrics"]
    scenarios = list(m["robustness"])
    nominal = {r["controller"]: r for r in m["runs"]}
    lines = ["| controller | nominal | " + " | ".join(s.replace(" x", " ×") for s in scenarios) + " |",
             "|---|---|" + "---|" * len(scenarios)]
    for row in m["robustness"][scenarios[0]]:
        c = row["controller"]
        cells = [pair(nominal[c]["rms_e_2_10"], "{:.2e}") if c in nominal else "-"]
        for s in scenarios:
            r = next(x for x in m["robustness"][s] if x["controller"] == c)
            cells.append(pair(r["rms_e_2_10"], "{:.2e}") if r["status"] == "ok" else "failed")
        lines.append(f"| {row['label']} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def ablation_table(data):
    lines = ["| run (ε 2 ms unless stated; otherwise as the chosen configuration) | RMS e 2–10 s [rad] | peak abs τ [N·m] | "
             "HF τ [N·m] | RMS(q̇−q̂̇) [rad/s] | what it shows |", "|---|---|---|---|---|---|"]
    for r in data["metrics"]["ablation"]:
        if r["status"] != "ok":
            lines.append(f"| {r['label']} | failed: {r.get('error', '')} | | | | {r.get('why', '')} |")
            continue
        lines.append(f"| {r['label']} | {pair(r['rms_e_2_10'], '{:.2e}')} | {pair(r['peak_abs_tau'], '{:.4g}')} | "
                     f"{pair(r['hf_tau'], '{:.2g}')} | {pair(r['rms_obs_qd_err'], '{:.2g}')} | {r.get('why', '')} |")
    return "\n".join(lines)


def verification_table(data):
    """FMU co-simulation against the independent scipy integration (armfmu.verify)."""
    lines = ["| controller | loop, horizon | max abs Δq at checkpoints [rad] | max abs Δτ at checkpoints [N·m] | "
             "worst relative metric difference |", "|---|---|---|---|---|"]
    for v in data["verification"]:
        worst = max(v["rel_metric_diff"], key=v["rel_metric_diff"].get)
        lines.append(f"| {v['controller']} | {v['loop']}, {v['stop_s']:g} s | {v['max_abs_dq_rad']:.1e} | "
                     f"{v['max_abs_dtau_Nm']:.1e} | {v['max_rel_metric_diff']:.1e} ({worst}) |")
    return "\n".join(lines)


def sweep_table(data):
    from . import sweep

    return sweep.markdown_table(data["sweep"]["runs"])


def largest_step(data):
    """The largest step at which each controller, and every smaller step, still tracks."""
    from . import sweep

    largest = data["sweep"]["largest_tracking_step_s"]
    labels = {r["config"]: r["label"] for r in data["sweep"]["runs"]}
    lines = ["| controller | Gauss–Seidel | Jacobi |", "|---|---|---|"]
    for key in (k for k in largest if not k.endswith(sweep.JACOBI)):
        gs, jac = largest[key], largest.get(key + sweep.JACOBI)
        lines.append(f"| {labels.get(key, key)} | **{sweep.fmt_step(gs) if gs else 'none'}** | "
                     f"**{sweep.fmt_step(jac) if jac else 'none'}** |")
    return "\n".join(lines)


def goal_table(data):
    from . import robustness

    return robustness.goal_table(data["metrics"]["robustness_matrix"]["cells"])


def outofsample_table(data):
    from . import study

    return study.outofsample_markdown(data["outofsample"])


def run_figure(controller, key, fmt, relative=False):
    """An inline renderer: one run's per-joint figure (or its ratio to FIDC's RMS e)."""
    def render(data):
        m = data["metrics"]
        if relative:
            return pair(m["rms_e_2_10_relative_to_fidc"][controller], fmt)
        return pair(next(r for r in m["runs"] if r["controller"] == controller)[key], fmt)
    return render


RENDERERS = {
    "paper-oftc-rms": run_figure("oftc", "rms_e_2_10", "{:.3g}"),
    "paper-oftc-vs-fidc": run_figure("oftc", None, "{:.0f}×", relative=True),
    "fidc-rms": run_figure("fidc", "rms_e_2_10", "{:.2g}"),
    "beyond-vs-fidc": run_figure("oftc_beyond", None, "{:.2f}×", relative=True),
    "metrics": metrics_table,
    "relative-to-fidc": relative_to_fidc,
    "verification": verification_table,
    "sweep": sweep_table,
    "largest-step": largest_step,
    "robustness": robustness_table,
    "ablation": ablation_table,
    "goal-1ms": goal_table,
    "outofsample": outofsample_table,
}


def render(text: str, data: dict) -> tuple[str, list[str]]:
    """`text` with every generated block rewritten; and the names of the blocks whose data is missing."""
    missing = []

    def block(m):
        name = m.group("name")
        if name not in RENDERERS:
            raise KeyError(f"no renderer for the generated block {name!r} (known: {', '.join(RENDERERS)})")
        try:
            body = RENDERERS[name](data).rstrip("\n") + m.group("newline")
        except (TypeError, KeyError):  # that part of the main job did not run: keep the block as it is
            missing.append(name)
            return m.group(0)
        return m.group(1) + body + m.group(5)

    return BLOCK.sub(block, text), missing


def update(doc: Path = DEFAULT_DOC, out: Path = DEFAULT_OUT, check: bool = False) -> list[str]:
    """Rewrites the generated blocks of `doc` from `out`; returns the names of the blocks that changed
    (with `check`, only compares)."""
    text = Path(doc).read_text(encoding="utf-8")
    new, missing = render(text, load(Path(out)))
    if missing:
        print(f"{Path(doc).name}: kept {', '.join(missing)} (not in {out})", file=sys.stderr)
    old_blocks = {m.group("name"): m.group(0) for m in BLOCK.finditer(text)}
    changed = [m.group("name") for m in BLOCK.finditer(new) if old_blocks.get(m.group("name")) != m.group(0)]
    if changed and not check:
        Path(doc).write_text(new, encoding="utf-8")
    return changed


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=str(DEFAULT_OUT), help="the main job's output folder (default: <repo>/out)")
    ap.add_argument("--doc", default=str(DEFAULT_DOC), help="the page to rewrite (default: docs/results.md)")
    ap.add_argument("--check", action="store_true", help="only compare; exit 1 if a block is stale")
    a = ap.parse_args(argv)
    changed = update(Path(a.doc), Path(a.out), check=a.check)
    print(f"{Path(a.doc).name}: {'stale' if a.check else 'rewrote'} {', '.join(changed)}" if changed
          else f"{Path(a.doc).name}: generated blocks current")
    return 1 if (a.check and changed) else 0


if __name__ == "__main__":
    sys.exit(main())
