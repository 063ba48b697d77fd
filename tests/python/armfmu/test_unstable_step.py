"""At a 1 ms communication step the sampled-data loops go unstable (docs/results.md, the sweep):
the FMUs must say so cleanly, never crash.

The co-simulations run in a subprocess so that a segfault or abort in an FMU would show up
as a failed test (with its signal) instead of killing pytest. What the FMUs do (measured):
- OFTC + HGO: the plant stops the run with fmi2Error at t ~ 0.009 s, logging that the arm
  integration diverged (joint 2 velocity beyond its 1e5 rad/s limit);
- FIDC: the run completes, bounded (finite, friction-limited) but not tracking at all:
  RMS error over [2, 10] s ~ 64 rad on joint 1 (the arm spins), peak torque ~ 4000 N.m.
"""

import json
import os
import re
import subprocess
import sys
import textwrap

import pytest

from armfmu.paths import REPO_ROOT

SCRIPT = textwrap.dedent("""
    import json, sys
    import numpy as np
    from armfmu import fmi, master
    from armfmu.metrics import metrics
    out = {}
    for c in ("oftc", "fidc"):
        try:
            r = master.run_closed_loop(c, step=1e-3, stop=10.0, fmu_dir=sys.argv[1])
        except fmi.CosimError as e:
            out[c] = {"outcome": "error", "text": str(e), "model": e.model, "function": e.function,
                      "status": e.status, "time": e.time, "messages": e.messages,
                      "finite_until_error": bool(np.all(np.isfinite(e.result.q)))}
        else:
            m = metrics(r)
            out[c] = {"outcome": "completed", "rms_e_2_10": m["rms_e_2_10"],
                      "peak_abs_tau": m["peak_abs_tau"],
                      "finite": bool(np.all(np.isfinite(r.q)) and np.all(np.isfinite(r.tau)))}
    print(json.dumps(out))
""")

REASON = re.compile(r"diverg|non-finite|not finite|nan|inf", re.IGNORECASE)


@pytest.fixture(scope="module")
def outcome(fmu_dir):
    env = dict(os.environ, OPENBLAS_NUM_THREADS="1")
    p = subprocess.run([sys.executable, "-c", SCRIPT, str(fmu_dir)],
                       capture_output=True, text=True, timeout=300, cwd=REPO_ROOT, env=env)
    assert p.returncode == 0, (
        f"co-simulation at 1 ms crashed or failed (exit {p.returncode}"
        + (f", signal {-p.returncode}" if p.returncode < 0 else "") + f"):\n{p.stderr[-3000:]}")
    return json.loads(p.stdout.strip().splitlines()[-1])


def test_oftc_at_1ms_stops_with_a_logged_reason(outcome):
    o = outcome["oftc"]
    assert o["outcome"] == "error", f"expected the FMUs to stop the diverging loop, got {o}"
    assert o["status"] == 3  # fmi2Error, not fmi2Fatal: the instance failed, cleanly
    assert o["function"] == "fmi2DoStep"
    assert 0.0 < o["time"] < 1.0  # it blows up within the first steps (t ~ 0.009 s)
    assert o["finite_until_error"]  # no non-finite value was ever returned with fmi2OK
    assert any(REASON.search(m) for m in o["messages"]), f"no reason in the log: {o['messages']}"
    # the exception's text names the FMU, the call, the time and carries the FMU's log
    assert o["model"] in o["text"] and "fmi2DoStep" in o["text"] and REASON.search(o["text"])


def test_fidc_at_1ms_is_bounded_but_does_not_track(outcome):
    o = outcome["fidc"]
    assert o["outcome"] == "completed", f"the FIDC loop at 1 ms used to complete; now: {o}"
    assert o["finite"]
    # 50x the tracking bound at 50 us (0.02 rad): nothing like tracking
    assert max(o["rms_e_2_10"]) > 1.0
    # and far more torque than the 105 N.m the well-sampled loop ever needs
    assert max(o["peak_abs_tau"]) > 1000.0
