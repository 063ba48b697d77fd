"""InitialUnknowns truthfulness, checked numerically in Initialization Mode.

At a generic operating point (or several, for a model whose dependencies depend on a mode
parameter: TrajectoryGenerator's sine and quintic shapes; an effect at any of them counts), each
input and each exact parameter (Real, Integer, Boolean) is perturbed in turn;
an initial unknown (output) may change only if its <InitialUnknowns> entry lists that
variable (no `dependencies` attribute = depends on everything, per FMI 2.0). Dependencies
that must matter physically (e.g. the controller torque on the measured angle) are
required to change the output.
"""

import math

from armfmu import fmi

# operating point in Initialization Mode (generic: no zero errors, nonzero reference)
OPERATING_POINT = {
    "TwoLinkArm": {"q0[1]": 0.3, "q0[2]": -0.4, "qd0[1]": 0.5, "qd0[2]": -0.7,
                   "tau[1]": 0.3, "tau[2]": -0.2},
    "OftcController": {"q[1]": 0.2, "q[2]": 0.25, "q_ref[1]": 0.05, "q_ref[2]": -0.1,
                       "qd_ref[1]": 2 * math.pi, "qd_ref[2]": 3.0,
                       "qdd_ref[1]": 1.0, "qdd_ref[2]": -2.0},
    "FidcController": {"q[1]": 0.2, "q[2]": 0.25, "qd[1]": 0.1, "qd[2]": -0.3,
                       "q_ref[1]": 0.05, "q_ref[2]": -0.1, "qd_ref[1]": 2 * math.pi,
                       "qd_ref[2]": 3.0, "qdd_ref[1]": 1.0, "qdd_ref[2]": -2.0},
}

# TrajectoryGenerator (no inputs): a start time inside the quintic move and away from sin's
# zeros (at t0 = 0 the frequency would not matter), both shapes, non-default parameters.
_TG_SINE = {"amplitude[1]": 0.7, "amplitude[2]": -1.3, "frequency[1]": 0.8, "frequency[2]": 1.7,
            "phase[1]": 0.3, "phase[2]": -0.2, "offset[1]": 0.1, "offset[2]": -0.4,
            "amplitude2[1]": 0.25, "amplitude2[2]": -0.4, "frequency2[1]": 1.3, "frequency2[2]": 0.6,
            "phase2[1]": 0.5, "phase2[2]": -1.1}
_TG_QUINTIC = {"q_start[1]": 0.2, "q_start[2]": -0.3, "q_goal[1]": 1.1, "q_goal[2]": 0.6,
               "t_start": 0.1, "duration": 0.6}
TG_START = 0.37

# the operating points: model -> [(start time, values)]
OPERATING_POINTS = {m: [(0.0, point)] for m, point in OPERATING_POINT.items()}
# with measurement noise on, where noise_seed matters to q_meas
OPERATING_POINTS["TwoLinkArm"] = [(0.0, OPERATING_POINT["TwoLinkArm"]),
                                  (0.0, {**OPERATING_POINT["TwoLinkArm"], "noise_std[1]": 0.01, "noise_std[2]": 0.01})]
OPERATING_POINTS["TrajectoryGenerator"] = [(TG_START, {"shape": 0, **_TG_SINE, **_TG_QUINTIC}),
                                           (TG_START, {"shape": 1, **_TG_SINE, **_TG_QUINTIC})]

# (output, known) pairs that must have an effect at the operating point
MUST_MATTER = {
    "TwoLinkArm": [(f"q[{i}]", f"q0[{i}]") for i in (1, 2)] + [(f"qd[{i}]", f"qd0[{i}]") for i in (1, 2)],
    "OftcController": [(f"tau[{i}]", k) for i in (1, 2)
                       for k in (f"q[{i}]", f"q_ref[{i}]", f"qd_ref[{i}]", f"qdd_ref[{i}]",
                                 f"Kp[{i}]", f"Kd[{i}]", "alpha1")]
                      + [(f"q_hat[{i}]", f"q[{i}]") for i in (1, 2)],
    "FidcController": [(f"tau[{i}]", k) for i in (1, 2)
                       for k in (f"q[{i}]", f"qd[{i}]", f"q_ref[{i}]", f"qd_ref[{i}]",
                                 f"qdd_ref[{i}]", f"Kp[{i}]", f"Kd[{i}]", "alpha1",
                                 f"fv_nom[{i}]", f"fc_nom[{i}]")],
    "TrajectoryGenerator": [(f"{o}[{i}]", k) for i in (1, 2) for o in ("q_ref", "qd_ref", "qdd_ref")
                            for k in ("shape", f"amplitude[{i}]", f"frequency[{i}]", f"phase[{i}]",
                                      f"q_start[{i}]", f"q_goal[{i}]", "t_start", "duration",
                                      f"amplitude2[{i}]", f"frequency2[{i}]", f"phase2[{i}]")]
                           + [(f"q_ref[{i}]", f"offset[{i}]") for i in (1, 2)],
}

# (output, known) pairs that must NOT have an effect (independently of what the XML says)
MUST_NOT_MATTER = {
    "TwoLinkArm": [(f"{o}[{i}]", f"tau[{j}]") for o in ("q", "qd") for i in (1, 2) for j in (1, 2)],
    "OftcController": [],
    "FidcController": [],
    # the joints are independent; the offset shifts q_ref only
    "TrajectoryGenerator": [(f"{o}[{i}]", k.format(j)) for o in ("q_ref", "qd_ref", "qdd_ref") for i in (1, 2)
                            for j in (1, 2) if i != j
                            for k in ("amplitude[{}]", "frequency[{}]", "phase[{}]", "offset[{}]", "q_start[{}]",
                                      "q_goal[{}]", "amplitude2[{}]", "frequency2[{}]", "phase2[{}]")]
                           + [(f"{o}[{i}]", f"offset[{i}]") for o in ("qd_ref", "qdd_ref") for i in (1, 2)],
}


def changed(a, b):
    return abs(a - b) > 1e-12 * (1.0 + abs(a))


def perturbed(v, value):
    if v.type == "Boolean":
        return not value
    if v.type == "Integer":  # another value in [min, max]
        return value + 1 if v.max is None or value + 1 <= int(v.max) else value - 1
    return value * 1.05 if value != 0.0 else 0.01


def test_initial_unknown_dependencies(model, fmu_file, model_description):
    md = model_description
    unknowns = {u.variable.name: u for u in md.initialUnknowns}
    assert unknowns, "no <InitialUnknowns>"
    outputs = [v.name for v in md.modelVariables if v.causality == "output"]
    assert set(outputs) <= set(unknowns), "every output should be an initial unknown"
    knowns = [v for v in md.modelVariables
              if v.type in ("Real", "Integer", "Boolean")
              and (v.causality == "input" or (v.causality == "parameter" and v.initial == "exact"))]
    declared = {name: (None if u.dependencies is None else {d.name for d in u.dependencies})
                for name, u in unknowns.items()}
    # FMI 2.0 (ModelStructure): the dependency indices are "ordered according to magnitude";
    # an index listed twice (or out of order) is a malformed declaration
    index = {id(v): i for i, v in enumerate(md.modelVariables, start=1)}
    unordered = {name: [index[id(d)] for d in u.dependencies] for name, u in unknowns.items()
                 if u.dependencies is not None
                 and any(index[id(a)] >= index[id(b)] for a, b in zip(u.dependencies, u.dependencies[1:]))}
    assert not unordered, f"InitialUnknowns dependencies not strictly increasing (duplicates?): {unordered}"

    effect = {}  # (output, known) -> changed at some operating point?
    for start, point in OPERATING_POINTS[model]:
        with fmi.Slave(fmu_file) as s:
            s.fmu.setupExperiment(startTime=start, stopTime=start + 10.0)
            s.fmu.enterInitializationMode()
            s.set(point)
            base = dict(zip(outputs, s.get(outputs)))
            assert all(math.isfinite(x) for x in base.values()), base
            for v in knowns:
                (x0,) = s.get([v.name])
                s.set({v.name: perturbed(v, x0)})
                y = dict(zip(outputs, s.get(outputs)))
                for o in outputs:
                    effect[(o, v.name)] = effect.get((o, v.name), False) or changed(base[o], y[o])
                s.set({v.name: x0})
                back = dict(zip(outputs, s.get(outputs)))
                assert not any(changed(base[o], back[o]) for o in outputs), \
                    f"outputs did not return to their values after restoring {v.name}"

    # declared but without effect at this generic point (every listed dependency of these
    # models acts generically; a listed one that never matters is a wrong declaration)
    unused = [f"{o} lists {k} but does not react to it"
              for o, deps in declared.items() if deps is not None and o in outputs
              for k in sorted(deps) if not effect.get((o, k), False)]
    assert not unused, "\n".join(unused)

    undeclared = [f"{o} changed when {k} was perturbed, but InitialUnknowns lists {sorted(declared[o])}"
                  for (o, k), c in effect.items() if c and declared[o] is not None and k not in declared[o]]
    assert not undeclared, "\n".join(undeclared)

    dead = [f"{o} does not react to {k}" for o, k in MUST_MATTER[model] if not effect[(o, k)]]
    assert not dead, "\n".join(dead)
    for o, k in MUST_MATTER[model]:
        assert declared[o] is None or k in declared[o], f"{o} depends on {k} but does not declare it"

    spurious = [f"{o} reacts to {k}" for o, k in MUST_NOT_MATTER[model] if effect[(o, k)]]
    assert not spurious, "\n".join(spurious)
