"""Every controller preset, 1 s at 50 us, Gauss-Seidel and Jacobi: bit for bit the recorded runs.

History: first recorded before the redesign (issue 8) and unchanged through it. Re-recorded once, for
issue 9: the master passes h_k = t_k+1 - t_k (round-off of up to ~2e-12 relative, as OMSimulator does),
and the plant's old substep rule ceil(h/max_substep * (1 - 1e-12)) then took 2 RK4 substeps instead of
1 on 34,608 of the 200,000 steps of a 10 s run; with the 1e-9 slack it takes 1 on every step, as with
exact h. That moved q by at most 6.1e-12 rad (FIDC, 10 s) and nothing else changed.

The runs go through armfmu.master with the presets read from fmu/*/presets/*.ssv. A hash covers
the bytes of t, q, qd, tau, q_hat, qd_hat (the latter two for OFTC only).
"""

import hashlib

import numpy as np
import pytest

from armfmu import master, scenarios

STOP = 1.0
BEFORE = {
    "oftc/gauss-seidel": "569461eb2ee54d27ec6e4e68c53632c8decae509ec3a59fcf29015a8aba93fcd",
    "oftc_friction/gauss-seidel": "b7df6f0c6157961667a8b92f455c0e3509d671728d680f8e411677d8c94107c4",
    "fidc/gauss-seidel": "9d77b5413b0538a02049a0dff16c2d4d30c02b62cddf4210338cbe21a444db8a",
    "oftc_tuned/gauss-seidel": "0bb674edc8ad9da68e0a9e7ce51dad03ee2ab1486ae8c0a0cee7afdd9dfd3c36",
    "oftc_eso/gauss-seidel": "778f600bd401a54cf79a59b32b3a7ca0538c7f07539f96937e9b04248175bd0b",
    "oftc_beyond/gauss-seidel": "7104f8a001448829f0eae2da25fc62106d5e60b5086625fd5051c76772cc2424",
    "oftc/jacobi": "8ee9fb4cd53459b9c7081131d9c6233f03ebadf1ebe65863d44211ece14eeb02",
    "oftc_friction/jacobi": "1586fedbd8b77dc2ca4917316bb765556d03ac955363338fb2c04ab871f07c69",
    "fidc/jacobi": "0e35144f8bba1ab3c3b8ba4893f4ac98b4032b7597ddc3c44c088d5b5d8b13dd",
    "oftc_tuned/jacobi": "2b37788f98d232f6e2aadb3b2e12822892753837925c7467c239cb22b18c3789",
    "oftc_eso/jacobi": "41efcc88d09b3863603c2ee7062b685d97cbedfa73941cf74afee76f94d36fc6",
    "oftc_beyond/jacobi": "c1dd45bfd1347c2150e9803efb10292a56025bb4776821309fd297c5ae8e070f",
}


def run_hash(controller, scheme, fmu_dir, step=5e-5):
    r = master.run_closed_loop(controller, step=step, stop=STOP, scheme=scheme, fmu_dir=fmu_dir)
    h = hashlib.sha256()
    for a in (r.t, r.q, r.qd, r.tau, r.q_hat, r.qd_hat):
        if a is not None:
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


# Presets added after the redesign (issue 10), with no "before": recorded when they were added, at
# the communication step they are tuned for; a later change must not move a bit of them either.
# sampled_1ms re-recorded once, when law 2's start-up was redesigned (the estimate enters the loop
# with the gain ramp) and the preset retuned (issue 10).
LATER = {
    "sampled_1ms/gauss-seidel": (1e-3, "9c1116571f8fa9cae4aa484121e1de20ce560a0d628f4963ce3ee5c4ff988606"),
    "sampled_1ms/jacobi": (1e-3, "8d565f47e89a3f7f2be0614dde5ea38f5196b0662c1f16a9e47487be1cd491a0"),
}


def test_every_preset_is_covered():
    assert not {k.split("/")[0] for k in BEFORE} & {k.split("/")[0] for k in LATER}
    assert {k.split("/")[0] for k in (*BEFORE, *LATER)} == set(scenarios.controller_names())
    assert set(BEFORE) | set(LATER) == {f"{c}/{s}" for c in scenarios.controller_names() for s in master.SCHEMES}


@pytest.mark.parametrize("scheme", master.SCHEMES)
@pytest.mark.parametrize("controller", sorted({k.split("/")[0] for k in BEFORE}))
def test_preset_run_is_bitwise_unchanged(fmu_dir, controller, scheme):
    assert run_hash(controller, scheme, fmu_dir) == BEFORE[f"{controller}/{scheme}"]


@pytest.mark.parametrize("key", sorted(LATER))
def test_later_preset_run_is_bitwise_unchanged(fmu_dir, key):
    controller, scheme = key.split("/")
    step, digest = LATER[key]
    assert run_hash(controller, scheme, fmu_dir, step) == digest
