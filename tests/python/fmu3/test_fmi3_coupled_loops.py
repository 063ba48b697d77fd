"""The FMI 3.0 packages give the FMI 2.0 bits: the closed loops (trajectory -> controller -> arm,
Gauss-Seidel, the paper's 50 us step) run once through the FMI 2.0 FMUs of target/fmu (armfmu.fmi) and
once through the FMI 3.0 ones of target/fmu3 (armfmu.fmi3), by the same loop code: every signal of every
step bitwise equal. And Scheduled Execution is Co-Simulation at the ticks: the SE controllers' outputs
after fmi3ActivateModelPartition(sample, t_k) equal the CS controllers' after fmi3DoStep(t_k, T), bit for
bit, with the paper's law and (OftcController) the sampled-data law 2.
"""

from __future__ import annotations

import numpy as np
import pytest

from support.harness import (
    CS3, OK, SE3, Instance, Instance3, Scenario3, first_difference, library, library3,
)

STEPS, H = 1000, 5e-5
# (from block, variable) -> (to block, variable), per loop; variables by their FMI 3.0 (array) names
REFERENCES = [("traj", n, "ctrl", n) for n in ("q_ref", "qd_ref", "qdd_ref")]
LOOPS = {
    "oftc": ("OftcController", REFERENCES + [("arm", "q", "ctrl", "q"), ("ctrl", "tau", "arm", "tau")]),
    "fidc": ("FidcController", REFERENCES + [("arm", "q", "ctrl", "q"), ("arm", "qd", "ctrl", "qd"),
                                             ("ctrl", "tau", "arm", "tau")]),
}


class Block2:
    """An FMI 2.0 instance addressed by FMI 3.0 names (``q`` -> ``q[1]``, ``q[2]``)."""

    def __init__(self, model, fmu_dir):
        self.lib = library(model, str(fmu_dir))
        self.inst = Instance(self.lib, model)

    def vrs(self, name):
        if name in self.lib.by_name:
            return [self.lib.vr(name)]
        return [v.vr for v in self.lib.vars if v.name.startswith(name + "[")]

    def get(self, name):
        status, values = self.inst.get_real(self.vrs(name))
        assert status == OK, self.inst.log[-3:]
        return values

    def set(self, name, values):
        assert self.inst.set_real(self.vrs(name), values) == OK, self.inst.log[-3:]

    def start(self, stop):
        assert self.inst.setup(0.0, stop) == OK and self.inst.enter() == OK, self.inst.log[-3:]

    def initialized(self):
        assert self.inst.exit() == OK, self.inst.log[-3:]

    def step(self, t, h):
        assert self.inst.do_step(t, h) == OK, self.inst.log[-3:]


class Block3(Block2):
    """The FMI 3.0 Co-Simulation instance of the same model."""

    def __init__(self, model, fmu_dir):
        self.lib = library3(model, str(fmu_dir))
        self.inst = Instance3(self.lib, CS3, model)

    def get(self, name):
        status, values = self.inst.get_float64([self.lib.vr(name)])
        assert status == OK, self.inst.log[-3:]
        return values

    def set(self, name, values):
        assert self.inst.set_float64([self.lib.vr(name)], values) == OK, self.inst.log[-3:]

    def start(self, stop):
        assert self.inst.enter(0.0, stop) == OK, self.inst.log[-3:]


def closed_loop(block, controller, connections, fmu_dir):
    """Rows of every connected signal, at t0 and after each step (the same code for both versions)."""
    blocks = {"traj": block("TrajectoryGenerator", fmu_dir), "ctrl": block(controller, fmu_dir),
              "arm": block("TwoLinkArm", fmu_dir)}
    order = ("traj", "ctrl", "arm")  # Gauss-Seidel: each block sees the outputs of the ones before it
    try:
        for b in blocks.values():
            b.start(STEPS * H)
        rows = []
        for k in range(STEPS + 1):
            row = []
            for name in order:
                for src, var, dst, dvar in connections:
                    if dst == name:
                        blocks[dst].set(dvar, blocks[src].get(var))
                if k == 0:
                    blocks[name].initialized()
                else:
                    blocks[name].step((k - 1) * H, H)
            for src, var, _dst, _dvar in connections:
                row += blocks[src].get(var)
            rows.append(row)
        return np.array(rows, dtype=np.float64)
    finally:
        for b in blocks.values():
            b.inst.free()


@pytest.mark.parametrize("loop", sorted(LOOPS))
def test_fmi3_loop_is_bitwise_the_fmi2_loop(loop, fmu_dir, fmu3_dir):
    controller, connections = LOOPS[loop]
    fmi2 = closed_loop(Block2, controller, connections, fmu_dir)
    fmi3 = closed_loop(Block3, controller, connections, fmu3_dir)
    assert fmi2.shape == fmi3.shape == (STEPS + 1, fmi2.shape[1])
    assert np.all(np.isfinite(fmi2)) and np.ptp(fmi2[:, -1]) > 0, "the loop must move"
    assert first_difference(fmi2, fmi3) is None, first_difference(fmi2, fmi3)


def controller_outputs(stem, interface, law, ticks):
    lib = library3(stem)
    sc = Scenario3(lib, interface, steps=ticks)
    with Instance3(lib, interface, "ticks") as inst:
        if law is not None:
            assert inst.set("Int32", [lib.vr("law")], [law]) == OK, inst.log[-3:]
        return sc.full(inst), sc.h


@pytest.mark.parametrize("stem,law", [("OftcController", None), ("OftcController", 2), ("FidcController", None)])
def test_se_outputs_at_each_tick_are_the_cs_outputs(stem, law, fmu3_dir):
    """SE tau (and every other output) at tick k == CS after fmi3DoStep(t_k, t_k+1 - t_k) on the grid
    t_k = k T, with T the clock's interval and the same inputs."""
    se, interval = controller_outputs(stem + "SE", SE3, law, 300)
    cs_lib = library3(stem)
    sc = Scenario3(cs_lib, CS3, steps=300)
    assert sc.h == interval, "the CS runs of the harness step at the SE clock's interval"
    with Instance3(cs_lib, CS3, "steps") as inst:
        if law is not None:
            assert inst.set("Int32", [cs_lib.vr("law")], [law]) == OK
        cs = sc.full(inst)
    assert np.ptp(cs[:, 0]) > 0, "tau must change over the run"
    assert first_difference(se, cs) is None, first_difference(se, cs)
