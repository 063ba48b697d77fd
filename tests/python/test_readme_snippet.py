"""The fmpy snippet of README.md runs as shown (from the repo root) and exits 0."""

import os
import re
import subprocess
import sys

from armfmu.paths import REPO_ROOT

START, END = "<!-- fmpy-snippet:start -->", "<!-- fmpy-snippet:end -->"


def snippet():
    readme = REPO_ROOT / "README.md"
    assert readme.is_file(), "README.md is missing"
    text = readme.read_text(encoding="utf-8")
    assert START in text and END in text, f"README.md has no {START} ... {END} block"
    block = text.split(START, 1)[1].split(END, 1)[0]
    m = re.search(r"```python\n(.*?)```", block, re.DOTALL)
    assert m, "no ```python fence between the snippet markers"
    return m.group(1)


def test_readme_snippet_runs(fmu_dir):
    code = snippet()
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-c", code], cwd=REPO_ROOT, env=env,
                       capture_output=True, text=True, timeout=300)
    assert p.returncode == 0, f"README snippet failed (exit {p.returncode}):\n{p.stdout}\n{p.stderr}"
    assert p.stdout.strip(), "README snippet printed nothing"
