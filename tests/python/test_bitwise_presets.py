"""Every controller preset, 1 s at 50 us, Gauss-Seidel and Jacobi: bit for bit what the FMUs and
the master gave before the Python redesign (issue 8).

The hashes were recorded with the pre-redesign master (tools/cosim.py at commit 17c3009, presets
as Python dicts, ``extended_observer`` instead of ``law``) over the FMUs of that commit; here the
same runs go through armfmu.master with the presets read from fmu/*/presets/*.ssv. A hash covers
the bytes of t, q, qd, tau, q_hat, qd_hat (the latter two for OFTC only).
"""

import hashlib

import numpy as np
import pytest

from armfmu import master, scenarios

STOP = 1.0
BEFORE = {
    "oftc/gauss-seidel": "043859a865dafada8ce5f84f337aa452f2b04757f5f213343af4d8e9a1a86fc2",
    "oftc_friction/gauss-seidel": "7b18abc74ef110e121c325a63cbe1480b08c0b4484235a7a7e9d4b3a4452219e",
    "fidc/gauss-seidel": "add4d82ad4ed2e48a7dd9d9c06fb7609300e093c8ecb1825e9a94fd77ca2537d",
    "oftc_tuned/gauss-seidel": "879629bad3e9c1379b75d8c92b71945e615db3a9cbd5edc901f2e8aac19e6a8d",
    "oftc_eso/gauss-seidel": "bf8ba63413d6cecb60513d3026c67186b2eec6835c8a5d2f29b5491f6d50e85e",
    "oftc_beyond/gauss-seidel": "ae3e8ec1fef6218658b8fb92fb4767c9f72c367431e11eef5e63e3414a339406",
    "oftc/jacobi": "991195794bcd401fa46ad5151b13d5b0138b96019c2870ed6136fedcef5da7fe",
    "oftc_friction/jacobi": "2aa550b9879e7de1cb991db79381e8618b0ca51c27156a4c70486fc89c9ed982",
    "fidc/jacobi": "890730a53c0f8017529298c75da27c8c24a73a4a8e0c3cd3936640d347b07e22",
    "oftc_tuned/jacobi": "1f70e948337ac2b48bc2034f94d6c8cee3c9b58914d41f73b77c453255cbc04a",
    "oftc_eso/jacobi": "010c54d4b54e5dcdbadf4c07a0ccd7afeadb3a0d800a145a8a93dea249083cf4",
    "oftc_beyond/jacobi": "97529a9ef9507c7ec1a22a2d5e60de47ee74505a2a948a94b8384daa31e57feb",
}


def run_hash(controller, scheme, fmu_dir):
    r = master.run_closed_loop(controller, step=5e-5, stop=STOP, scheme=scheme, fmu_dir=fmu_dir)
    h = hashlib.sha256()
    for a in (r.t, r.q, r.qd, r.tau, r.q_hat, r.qd_hat):
        if a is not None:
            h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()


# presets added after the redesign, with no "before" to compare with (covered by their own tests)
NEWER = {"sampled_1ms"}  # tests/python/test_sampled_control.py


def test_every_preset_is_covered():
    assert {k.split("/")[0] for k in BEFORE} == set(scenarios.controller_names()) - NEWER


@pytest.mark.parametrize("scheme", master.SCHEMES)
@pytest.mark.parametrize("controller", sorted({k.split("/")[0] for k in BEFORE}))
def test_preset_run_is_bitwise_unchanged(fmu_dir, controller, scheme):
    assert run_hash(controller, scheme, fmu_dir) == BEFORE[f"{controller}/{scheme}"]
