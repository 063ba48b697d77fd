"""The fmpy snippet of docs/coupling.md runs as shown (from the repo root) and prints the line the
page says it prints."""

import os
import re
import subprocess
import sys

from armfmu.paths import REPO_ROOT

PAGE = REPO_ROOT / "docs" / "coupling.md"
START, END = "<!-- fmpy-snippet:start -->", "<!-- fmpy-snippet:end -->"
OUTPUT = "<!-- fmpy-snippet:output -->"


def page_text():
    assert PAGE.is_file(), f"{PAGE} is missing"
    return PAGE.read_text(encoding="utf-8")


def snippet():
    text = page_text()
    assert START in text and END in text, f"{PAGE.name} has no {START} ... {END} block"
    block = text.split(START, 1)[1].split(END, 1)[0]
    m = re.search(r"```python\n(.*?)```", block, re.DOTALL)
    assert m, "no ```python fence between the snippet markers"
    return m.group(1)


def documented_output():
    m = re.search(re.escape(OUTPUT) + r"`([^`]+)`", page_text())
    assert m, f"{PAGE.name} does not state the snippet's output after {OUTPUT}"
    return m.group(1)


def test_snippet_runs_and_prints_what_the_page_says(fmu_dir):
    code = snippet()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, f"the snippet failed (exit {p.returncode}):\n{p.stdout}\n{p.stderr}"
    assert p.stdout.strip() == documented_output(), f"the snippet printed {p.stdout.strip()!r}"
