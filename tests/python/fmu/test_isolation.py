"""Reset and isolation: no hidden state survives fmi2Reset, and instances share nothing.

- fmi2Reset (from every state) then the same run gives bitwise the first run; after Reset the
  start values are back (a default run equals a fresh instance's).
- Two (and more, of different FMUs) instances interleaved call by call in one process, one freed
  mid-run, same instance names: each gives bitwise what it gives alone.
- Eight Python threads, each with its own instance, calling the C functions concurrently
  (ctypes releases the GIL during each call, so the FMUs really run in parallel on the cores):
  bitwise the single-instance results, and each instance's log holds exactly its own messages.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from support.harness import (ERR, ERROR, INIT, INST, MODELS, OK, SC, TERM, Instance, Scenario, bits, first_difference,
                         library, reach, write_report)


@pytest.mark.parametrize("model", MODELS)
def test_reset_then_rerun_is_bitwise_identical(model):
    lib = library(model)
    sc = Scenario(lib, h=1e-3, steps=80, variant=1, stop=1.0)
    with Instance(lib, "reset") as inst:
        first = sc.full(inst)
        assert inst.reset() == OK
        second = sc.full(inst)
        assert first_difference(first, second) is None, first_difference(first, second)
        assert bits(first) == bits(sc.reference())


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("state", [INST, INIT, SC, TERM, ERR])
def test_reset_from_every_state_restores_the_start_values(model, state):
    lib = library(model)
    default = Scenario(lib, h=1e-3, steps=40)          # no parameter set: start values
    changed = Scenario(lib, h=1e-3, steps=40, variant=2)
    expected = default.reference()
    inst = Instance(lib, "reset-from")
    try:
        # leave traces everywhere: other parameters, inputs, time, internal state
        if state != INST:
            changed.initialize(inst)
            changed.run(inst, 0, 15)
            if state == INIT:
                assert inst.reset() == OK
                assert inst.setup(0.0, 1.0) == OK and inst.enter() == OK
            if state == TERM:
                assert inst.terminate() == OK
            if state == ERR:
                assert inst.do_step(123.0, 1e-3) == ERROR
        else:
            params = list(changed.params)
            assert inst.set_real([lib.vr(n) for n in params], [changed.params[n] for n in params]) == OK
        assert inst.reset() == OK
        rows = default.full(inst)
        assert first_difference(rows, expected) is None, f"after Reset in {state}: {first_difference(rows, expected)}"
        # the parameters read back as their start values
        status, values = inst.get_real([v.vr for v in lib.parameters])
        assert status == OK and values == [v.start for v in lib.parameters]
    finally:
        inst.free()


def solo(lib, variant, steps=60, h=1e-3):
    return Scenario(lib, h=h, steps=steps, variant=variant, stop=1.0).reference()


@pytest.mark.parametrize("model", MODELS)
def test_two_instances_interleaved(model):
    lib = library(model)
    a_sc = Scenario(lib, h=1e-3, steps=60, variant=1, stop=1.0)
    b_sc = Scenario(lib, h=1e-3, steps=60, variant=2, stop=1.0)
    ref_a, ref_b = a_sc.reference(), b_sc.reference()
    assert bits(ref_a) != bits(ref_b), "the two variants must differ, or cross-talk would not show"
    # same instance name on purpose: nothing may be keyed on it (Ecos passes the same for both)
    a, b = Instance(lib, "same-name"), Instance(lib, "same-name")
    try:
        rows_a, rows_b = [a_sc.initialize(a)], [b_sc.initialize(b)]
        for k in range(60):
            # interleave within a step: inputs of A, inputs of B, step B, step A, read A, read B
            a_sc.set_inputs(a, a_sc.t(k))
            b_sc.set_inputs(b, b_sc.t(k))
            assert b.do_step(b_sc.t(k), b_sc.h) == OK
            assert a.do_step(a_sc.t(k), a_sc.h) == OK
            rows_a.append(a.outputs())
            rows_b.append(b.outputs())
            if k == 30:  # a state round trip in one must not touch the other
                status, s = a.get_state()
                assert a.set_state(s) == OK and a.free_state(s)[0] == OK
        assert first_difference(rows_a, ref_a) is None, first_difference(rows_a, ref_a)
        assert first_difference(rows_b, ref_b) is None, first_difference(rows_b, ref_b)
    finally:
        a.free()
        b.free()


def test_all_fmus_interleaved_and_one_freed_mid_run():
    libs = [library(m) for m in MODELS]
    scs = [Scenario(lib, h=1e-3, steps=50, variant=v, stop=1.0) for v in (1, 2) for lib in libs]
    refs = [sc.reference() for sc in scs]
    insts = [Instance(sc.lib, f"mix{k}") for k, sc in enumerate(scs)]
    try:
        rows = [[sc.initialize(i)] for sc, i in zip(scs, insts)]
        for k in range(50):
            for j, (sc, inst) in enumerate(zip(scs, insts)):
                if inst.c is None:
                    continue
                rows[j].append(sc.step(inst, k))
            if k == 20:
                insts[0].free()  # the others must not notice
                # and a new instance of the same FMU, created and used while the others run
                with Instance(scs[0].lib, "intruder") as intruder:
                    Scenario(scs[0].lib, steps=5, variant=3).full(intruder)
        for j, (r, ref) in enumerate(zip(rows, refs)):
            want = ref[: len(r)]
            assert first_difference(r, want) is None, f"instance {j} ({scs[j].lib.model}): {first_difference(r, want)}"
    finally:
        for inst in insts:
            inst.free()


THREADS = 8
THREAD_STEPS = 150
# long plant steps: hundreds of RK4 substeps per call (GIL released); the controllers, open loop,
# need short ones (at 20 ms the observer diverges -- and says so with fmi2Error)
THREAD_H = {"TwoLinkArm": 0.1, "OftcController": 1e-3, "FidcController": 1e-3}


def thread_configs():
    out = []
    for k in range(THREADS):
        model = ["TwoLinkArm", "TwoLinkArm", "OftcController", "FidcController"][k % 4]
        out.append((model, 1 + k))
    return out


def thread_run(model, variant, results, k, windows, barrier):
    lib = library(model)
    h = THREAD_H[model]
    sc = Scenario(lib, h=h, steps=THREAD_STEPS, variant=variant, stop=h * THREAD_STEPS)
    inst = Instance(lib, f"thread-{k}")
    try:
        rows = [sc.initialize(inst)]
        barrier.wait()
        t0 = time.perf_counter()
        for step in range(THREAD_STEPS):
            rows.append(sc.step(inst, step))
            if step == THREAD_STEPS // 2:  # a logged, rejected call and a restore, concurrently
                status, s = inst.get_state()
                assert inst.do_step(-1.0, h) == ERROR
                assert inst.set_state(s) == OK
                inst.free_state(s)
        windows[k] = (t0, time.perf_counter())
        results[k] = (np.array(rows), list(inst.log))
    except BaseException as e:  # reported by the main thread
        results[k] = e
    finally:
        inst.free()


def test_eight_threads_each_with_its_own_instance():
    configs = thread_configs()
    # the single-instance results, one after the other
    t0 = time.perf_counter()
    expected = []
    for model, variant in configs:
        lib = library(model)
        h = THREAD_H[model]
        expected.append(Scenario(lib, h=h, steps=THREAD_STEPS, variant=variant, stop=h * THREAD_STEPS).reference())
    sequential = time.perf_counter() - t0
    results, windows = [None] * THREADS, [None] * THREADS
    barrier = threading.Barrier(THREADS)
    threads = [threading.Thread(target=thread_run, args=(m, v, results, k, windows, barrier))
               for k, (m, v) in enumerate(configs)]
    t0, c0 = time.perf_counter(), time.process_time()
    for t in threads:
        t.start()
    for t in threads:
        t.join(timeout=300)
    parallel, cpu = time.perf_counter() - t0, time.process_time() - c0
    problems = []
    for k, (res, want) in enumerate(zip(results, expected)):
        if isinstance(res, BaseException) or res is None:
            problems.append(f"thread {k}: {res!r}")
            continue
        rows, log = res
        diff = first_difference(rows, want)
        if diff:
            problems.append(f"thread {k} ({configs[k][0]}): {diff}")
        names = {r.instance_name for r in log}
        if names != {f"thread-{k}".encode()} or len(log) != 1 or "fmi2DoStep" not in log[0].text:
            problems.append(f"thread {k}: log is not exactly its own one message: {[str(r) for r in log]}")
    assert not problems, problems
    # the loops really ran at the same time: pairwise overlap of the stepping loops, and the
    # process's CPU time over the wall time of the threaded phase (above 1: more than one core
    # busy; reported, not asserted -- other jobs on the machine may take the second core)
    overlap = max(min(a[1], b[1]) - max(a[0], b[0]) for i, a in enumerate(windows) for b in windows[i + 1:])
    write_report("isolation_threads", {"threads": THREADS, "steps": THREAD_STEPS, "sequential_s": round(sequential, 3),
                                       "parallel_s": round(parallel, 3), "max_pairwise_overlap_s": round(overlap, 3),
                                       "cpu_per_wall": round(cpu / parallel, 2)})
    assert overlap > 0, f"no two thread loops overlapped: {windows}"
