"""TwoLinkArm's event indicators as the FMI 3.0 variable `z` (a local Float64 array that
<ModelStructure><EventIndicator> names, as FMI 3.0 lists event indicators by variable): fmi3GetFloat64(z)
reads what fmi3GetEventIndicators returns, alone or among other value references, in Model Exchange and
in Co-Simulation; setting it is refused with a reason.
"""

from __future__ import annotations

import math

from armfmu.fmi import ERROR, OK
from armfmu.fmi3 import CS, ME, Instance3, library3


def test_z_is_what_get_event_indicators_returns(fmu3_dir):
    lib = library3("TwoLinkArm", fmu3_dir)
    z, q = lib.vr("z"), lib.vr("q")
    assert lib.by_vr[z].size == lib.n_event_indicators == 4
    with Instance3(lib, ME, "me") as inst:
        assert inst.enter() == OK and inst.exit() == OK
        assert inst.update_discrete_states()[0] == OK
        assert inst.enter_continuous_time_mode() == OK
        status, x = inst.continuous_states()
        assert status == OK
        for k in range(1, 6):  # the free swing from q0, states moved by hand: z follows them
            x = [xi + 0.05 * k for xi in x]
            assert inst.set_time(0.01 * k) == OK and inst.set_continuous_states(x) == OK
            status, expected = inst.event_indicators()
            assert status == OK
            assert inst.get_float64([z]) == (OK, expected)
            status, mixed = inst.get_float64([q, z, q])
            assert status == OK and mixed[2:6] == expected and mixed[:2] == mixed[6:] == x[:2]
        mark = inst.mark()
        assert inst.set_float64([z], [1.0] * 4) == ERROR
        assert any(b"cannot be set" in r.message for r in inst.errors_since(mark))


def test_z_is_readable_in_co_simulation(fmu3_dir):
    lib = library3("TwoLinkArm", fmu3_dir)
    with Instance3(lib, CS, "cs") as inst:
        assert inst.enter() == OK and inst.exit() == OK
        assert inst.do_step(0.0, 1e-3) == OK
        status, z = inst.get_float64([lib.vr("z")])
        assert status == OK and len(z) == 4 and all(math.isfinite(v) for v in z)
