"""The plant's own integration error on the paper's scenario, shown by step halving through
the FMU: the closed loop (FIDC and OFTC at 50 us, 2 s) with TwoLinkArm's internal_step at
its default, halved and quartered. The claim in the docs is < 1e-6 rad in q."""

import numpy as np
import pytest

from armfmu import master
from armfmu.paths import DEFAULT_FMU_DIR as FMU_DIR


@pytest.mark.parametrize("controller", ["fidc", "oftc"])
def test_step_halving_bounds_the_plant_error(controller):
    runs = {
        dt: master.run_closed_loop(controller, step=5e-5, stop=2.0, fmu_dir=FMU_DIR, plant_params={"internal_step": dt})
        for dt in (5e-5, 2.5e-5, 1.25e-5)
    }
    default_error = np.abs(runs[5e-5].q - runs[2.5e-5].q).max()
    halved_error = np.abs(runs[2.5e-5].q - runs[1.25e-5].q).max()
    print(f"{controller}: max |dq| default vs halved {default_error:.2e}, halved vs quartered {halved_error:.2e}")
    # The error estimate of the default (difference to the halved run) is far below 1e-6 rad.
    assert default_error < 1e-6
    # And the halved run is at least as close to the quartered one (convergence, not noise),
    # down to the rounding floor of ~1e-13 rad.
    assert halved_error <= max(default_error, 1e-12)
