"""Every controller preset, 1 s at 50 us (sampled_1ms: 3 s at 1 ms), Gauss-Seidel and Jacobi: bit for bit the recorded runs.

History: first recorded before the first redesign and unchanged through it. Re-recorded once, when
the master began to pass h_k = t_k+1 - t_k (round-off of up to ~2e-12 relative, as OMSimulator does),
and the plant's old substep rule ceil(h/max_substep * (1 - 1e-12)) then took 2 RK4 substeps instead of
1 on 34,608 of the 200,000 steps of a 10 s run; with the 1e-9 slack it takes 1 on every step, as with
exact h. That moved q by at most 6.1e-12 rad (FIDC, 10 s) and nothing else changed. Re-recorded once
more, for deterministic maths: every sin/cos/exp/ln/pow/cbrt from the `libm` crate (src/math.rs) instead
of the platform's C library, so the bits are the same on linux64, win64 and aarch64-linux (the commit
message has the before/after differences).

The runs go through armfmu.master with the presets read from fmu/*/presets/*.ssv. A hash covers
the bytes of t, q, qd, tau, q_hat, qd_hat (the latter two for OFTC only).
"""

import hashlib

import numpy as np
import pytest

from armfmu import master, scenarios

STOP = 1.0
BEFORE = {
    "oftc/gauss-seidel": "d60e0978ff68e97474ca657d7f79278672d8e7d09095ffe6ce43067b7bd26ac6",
    "oftc_friction/gauss-seidel": "c4b005cf20f866cc304be41d6dc864b6ac864e827628773601e3ede7cc41d418",
    "fidc/gauss-seidel": "65b985333af67b05278e5283689f482511fc5a0e6eb252dce8479dc04095c653",
    "oftc_tuned/gauss-seidel": "051de7456b8fe438559fea2587655f6d7e1369d2cae2488d5ec086b4b6bbb006",
    "oftc_eso/gauss-seidel": "009da8b8fc0db0dcc01577b24d303e6f2acf2598c1e1e56d3ee0ca558efae446",
    "oftc_beyond/gauss-seidel": "1a344ab541de7b7b2c697a39793c2307a5a5d1e84483409da670d94c1d01708f",
    "oftc/jacobi": "d426ef8c0e6fc0f9f98458d45d854725b4bf8c264428df7d826ee9678bd76350",
    "oftc_friction/jacobi": "5f22c4bf20fd9a1253b04bfcbda312e432e5b399251b98499c5cf24340aa3f12",
    "fidc/jacobi": "9715837b61d876eecab10b29670148459ac48c56fec75854607ec468fe205aa5",
    "oftc_tuned/jacobi": "734ab284bc867845945f20fd3f69b6261dad5aaa5713cfd3adc897b14e5ad24e",
    "oftc_eso/jacobi": "69a03a282ebdcd714f62a4a60937ef36f5bd748f399248a7944cef894f68d648",
    "oftc_beyond/jacobi": "674edb1a6f87653cb9b2cb791152131007754c5822b862a0b1791d5dc3c2531e",
}


def run_hash(controller, scheme, fmu_dir, step=5e-5, stop=STOP):
    r = master.run_closed_loop(controller, step=step, stop=stop, scheme=scheme, fmu_dir=fmu_dir)
    h = hashlib.sha256()
    for a in (r.t, r.q, r.qd, r.tau, r.q_hat, r.qd_hat):
        if a is not None:
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


# Presets added after the first redesign, with no "before": recorded when they were added, at
# the communication step they are tuned for; a later change must not move a bit of them either.
# sampled_1ms re-recorded when law 2's start-up was redesigned (the estimate enters the loop with
# the gain ramp) and the preset retuned, and when law 2 came to detect the master's timing itself.
# (step, stop, digest): sampled_1ms over 3 s, past its start-up ramp (1.0-1.5 s), where the
# disturbance-rate state and the limit-cycle monitor act (recorded when they were added; the 1 s
# digests were unchanged by them).
LATER = {
    "sampled_1ms/gauss-seidel": (1e-3, 3.0, "edd01f3b1940cb69943e5054690ca1c14f5ef5bc2ecd72f676d7009dcf817367"),
    "sampled_1ms/jacobi": (1e-3, 3.0, "38465d75cd557eb2e203ed59277f24376a3f6c5ff93eaf23bfcd89c99dbd3b0d"),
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
    step, stop, digest = LATER[key]
    assert run_hash(controller, scheme, fmu_dir, step, stop) == digest
