"""The closed loops through the FMI 3.0 Co-Simulation FMUs (``run_closed_loop(..., fmi_version=3)``:
fmpy's ``FMU3Slave``, the same .ssd and parameter sets, connector ``x[i]`` = element i of the FMI 3.0
array ``x``) give the same bits as through the FMI 2.0 FMUs.

The paper's configuration (50 us): Gauss-Seidel the whole 10 s against the suite's shared FMI 2.0
runs (conftest's gs_oftc, gs_fidc); Jacobi 2 s (40,000 steps: the observer's peaking and the settling
have happened by then; the whole 10 s would add half a minute for no new code path). sampled_1ms
runs its whole 10 s at 1 ms under both schemes.
"""

import numpy as np
import pytest

from armfmu import fmi, scenarios
from armfmu.master import DEFAULT_FMU3_DIR, SCHEMES, Fmi3Slave, run_closed_loop
from armfmu.paths import MODELS
from support.paper import PAPER_STEP, PAPER_STOP

PAPER_RUN_STOP = 2.0
SIGNALS = ("t", "q", "qd", "q_ref", "qd_ref", "qdd_ref", "tau", "tau_out", "q_hat", "qd_hat")


@pytest.fixture(scope="module")
def fmu3_dir():
    missing = [m for m in MODELS if not (DEFAULT_FMU3_DIR / f"{m}.fmu").is_file()]
    if missing:
        pytest.fail(f"FMI 3.0 FMU(s) {missing} not in {DEFAULT_FMU3_DIR} -- build them with tools/package",
                    pytrace=False)
    return DEFAULT_FMU3_DIR


def assert_same_bits(r2, r3):
    """Every recorded array of the two runs is the same float64 bytes, and the run is not trivial."""
    for name in SIGNALS:
        a, b = getattr(r2, name), getattr(r3, name)
        assert (a is None) == (b is None), name
        if a is not None:
            assert a.shape == b.shape and a.dtype == b.dtype == np.float64, name
            assert a.tobytes() == b.tobytes(), f"{name}: max |d| {np.max(np.abs(a - b)):.3e}"
    assert np.all(np.isfinite(r3.q)) and np.ptp(r3.q[:, 0]) > 0.1 and np.max(np.abs(r3.tau)) > 0.1


@pytest.mark.parametrize("controller", ["oftc", "fidc"])
def test_paper_configuration_gauss_seidel_10s_is_bitwise_the_fmi2_loop(request, fmu3_dir, controller):
    r2 = request.getfixturevalue(f"gs_{controller}")  # 10 s at 50 us, FMI 2.0
    r3 = run_closed_loop(controller, step=PAPER_STEP, stop=PAPER_STOP, fmu_dir=fmu3_dir, fmi_version=3)
    assert len(r3.t) == round(PAPER_STOP / PAPER_STEP) + 1
    assert_same_bits(r2, r3)
    print(f"{controller}/gauss-seidel 10 s: loop {r2.loop_time:.2f} s (FMI 2.0), {r3.loop_time:.2f} s (FMI 3.0)")


@pytest.mark.parametrize("controller", ["oftc", "fidc"])
def test_paper_configuration_jacobi_is_bitwise_the_fmi2_loop(fmu_dir, fmu3_dir, controller):
    kw = dict(step=PAPER_STEP, stop=PAPER_RUN_STOP, scheme="jacobi")
    r2 = run_closed_loop(controller, fmu_dir=fmu_dir, **kw)
    r3 = run_closed_loop(controller, fmu_dir=fmu3_dir, fmi_version=3, **kw)
    assert len(r3.t) == round(PAPER_RUN_STOP / PAPER_STEP) + 1
    assert_same_bits(r2, r3)
    print(f"{controller}/jacobi {PAPER_RUN_STOP} s: loop {r2.loop_time:.2f} s (FMI 2.0), {r3.loop_time:.2f} s (FMI 3.0)")


@pytest.mark.parametrize("scheme", SCHEMES)
def test_sampled_1ms_at_1ms_is_bitwise_the_fmi2_loop(fmu_dir, fmu3_dir, scheme):
    kw = dict(step=1e-3, stop=10.0, scheme=scheme)
    assert_same_bits(run_closed_loop("sampled_1ms", fmu_dir=fmu_dir, **kw),
                     run_closed_loop("sampled_1ms", fmu_dir=fmu3_dir, fmi_version=3, **kw))


def test_encoder_noise_and_point_to_point_reference_are_bitwise_the_fmi2_loop(fmu_dir, fmu3_dir):
    """The encoder's q_meas connection (measured=True), plant and reference parameters set by
    element (noise_std[1..2] become one array): still the same bits."""
    kw = dict(step=1e-3, stop=4.0, scheme="jacobi", measured=True,
              plant_params={"encoder_counts": 2**12, "noise_std[1]": 1e-4, "noise_std[2]": 2e-4, "noise_seed": 7},
              trajectory_params=scenarios.reference("point-to-point with hold"))
    r2 = run_closed_loop("sampled_1ms", fmu_dir=fmu_dir, **kw)
    r3 = run_closed_loop("sampled_1ms", fmu_dir=fmu3_dir, fmi_version=3, **kw)
    assert_same_bits(r2, r3)
    ideal = run_closed_loop("sampled_1ms", fmu_dir=fmu3_dir, fmi_version=3, **dict(kw, measured=False))
    assert not np.array_equal(ideal.tau, r3.tau), "the encoder's noise did not reach the controller"


def test_a_diverging_loop_stops_with_the_fmi2_error(fmu_dir, fmu3_dir):
    """OFTC's paper preset at 1 ms diverges (docs/results.md): the arm stops the run with an error
    and a logged reason, at the same communication point in both versions."""
    errors = {}
    for version, folder in ((2, fmu_dir), (3, fmu3_dir)):
        with pytest.raises(fmi.CosimError) as info:
            run_closed_loop("oftc", step=1e-3, stop=1.0, fmu_dir=folder, fmi_version=version)
        errors[version] = info.value
    e2, e3 = errors[2], errors[3]
    assert (e3.model, e3.function, e3.time) == (e2.model, "fmi3DoStep", e2.time), (e2, e3)
    assert e3.messages and any("diverg" in m or "finite" in m for m in e3.messages), e3.messages
    assert e3.result.q.tobytes() == e2.result.q.tobytes()


def test_an_exchange_must_cover_whole_arrays_in_order(fmu3_dir):
    with Fmi3Slave(fmu3_dir / "TwoLinkArm.fmu") as arm:
        vrs, n = arm.exchange(["q[1]", "q[2]", "qd[1]", "qd[2]"])
        assert list(vrs) == [arm.variables["q[1]"].valueReference, arm.variables["qd[1]"].valueReference]
        assert n == 4 and vrs[0] != vrs[1]
        for bad in (["q[2]", "q[1]"], ["q[1]"], ["q[1]", "q[2]", "qd[1]"]):
            with pytest.raises(ValueError, match="whole"):
                arm.exchange(bad)
