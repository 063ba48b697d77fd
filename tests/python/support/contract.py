"""The interface contract of the four FMUs: every variable's name, causality, start value, unit and
variability as the tests expect them in modelDescription.xml (test_model_description checks it)."""

from __future__ import annotations

from support.paper import FC_NOM, FV_NOM, P_NOM


def _vec(name, causality, starts, unit=None, variability=None):
    return [(f"{name}[{i}]", causality, s, unit, variability) for i, s in enumerate(starts, start=1)]


# The interface contract: (name, causality, start (None: no start), unit (None: not
# prescribed), variability (None: not prescribed)).
CONTRACT = {
    "TwoLinkArm": (
        _vec("tau", "input", [0.0, 0.0], "N.m")
        + _vec("q", "output", [None, None], "rad")
        + _vec("qd", "output", [None, None], "rad/s")
        + _vec("p", "parameter", [0.0289, 0.0029, -0.0035, 0.0079], "kg.m2")
        + _vec("fv", "parameter", [0.5279, 0.001])
        + _vec("fc", "parameter", [0.6996, 0.002])
        + _vec("dist_amp", "parameter", [0.2, 0.1], "N.m", "tunable")
        + [("dist_freq", "parameter", 10.0, "rad/s", "tunable")]
        + _vec("q0", "parameter", [0.2, 0.2], "rad")
        + _vec("qd0", "parameter", [0.0, 0.0], "rad/s")
        # start not prescribed exactly: "small" = 0 < start <= the paper's 50 us step
        + [("internal_step", "parameter", "small", "s", None)]
        # the encoder model; the defaults give q_meas = q bit for bit
        + [("encoder_counts", "parameter", 0, None, "fixed")]
        + _vec("noise_std", "parameter", [0.0, 0.0], "rad", "fixed")
        + [("noise_seed", "parameter", 1, None, "fixed")]
        + _vec("q_meas", "output", [None, None], "rad")
    ),
    "OftcController": (
        _vec("q", "input", [0.0, 0.0], "rad")
        + _vec("q_ref", "input", [0.0, 0.0], "rad")
        + _vec("qd_ref", "input", [0.0, 0.0], "rad/s")
        + _vec("qdd_ref", "input", [0.0, 0.0], "rad/s2")
        + _vec("tau", "output", [None, None], "N.m")
        + _vec("q_hat", "output", [None, None], "rad")
        + _vec("qd_hat", "output", [None, None], "rad/s")
        + _vec("Kp", "parameter", [100.0, 100.0], None, "tunable")
        + _vec("Kd", "parameter", [50.0, 50.0], None, "tunable")
        + [("alpha1", "parameter", 0.8, None, "tunable")]
        + [("h1", "parameter", 1.0, None, "tunable"), ("h2", "parameter", 1.0, None, "tunable"),
           ("epsilon", "parameter", 0.01, None, "tunable")]
        + _vec("p_nom", "parameter", P_NOM)
        + _vec("fv_nom", "parameter", FV_NOM)
        + _vec("fc_nom", "parameter", FC_NOM)
        + [("observer_friction", "parameter", False, None, None)]
        # beyond the paper (docs/results.md); the defaults keep the paper's law
        + [("law", "parameter", 0, None, None),
           ("h3", "parameter", 1.0, None, "tunable"),
           ("friction_compensation", "parameter", False, None, None),
           ("model_inertia_scale", "parameter", 1.0, None, None),
           ("qd_hat_max", "parameter", 1e6, "rad/s", "tunable"),
           ("sigma_hat_max", "parameter", 1e9, "rad/s2", "tunable"),
           ("tau_max", "parameter", 1e9, "N.m", "tunable")]
        + _vec("sigma_hat", "output", [None, None], "rad/s2")
        # law 2 (sampled-data output feedback); inactive unless law = 2
        + [("omega_obs", "parameter", 300.0, "rad/s", "tunable"),
           ("omega_c", "parameter", 50.0, "rad/s", "tunable"),
           ("delay_steps", "parameter", -1, None, "fixed"),
           ("adapt", "parameter", 0, None, "fixed"),
           ("adapt_until", "parameter", 1e9, "s", "tunable"),
           ("adapt_memory", "parameter", 2.0, "s", "tunable"),
           ("adapt_filter", "parameter", 20.0, "rad/s", "tunable"),
           ("adapt_dead_zone", "parameter", 0.0, "N.m", "tunable"),
           ("adapt_excitation", "parameter", 0.05, "N.m", "tunable"),
           ("adapt_range", "parameter", 20.0, None, "fixed"),
           ("omega_obs0", "parameter", 100.0, "rad/s", "tunable"),
           ("omega_c0", "parameter", 20.0, "rad/s", "tunable"),
           ("ramp_start", "parameter", 0.0, "s", "tunable"),
           ("ramp_time", "parameter", 0.0, "s", "tunable")]
        + _vec("p_hat", "output", [None] * 4, "kg.m2")
        + _vec("fv_hat", "output", [None, None], "N.m.s/rad")
        + _vec("fc_hat", "output", [None, None], "N.m")
        + [("adapt_disturbance_omega", "parameter", 0.0, "rad/s", "fixed"),
           ("timing_probe", "parameter", 0.05, "N.m", "fixed")]
    ),
    "FidcController": (
        _vec("q", "input", [0.0, 0.0], "rad")
        + _vec("qd", "input", [0.0, 0.0], "rad/s")
        + _vec("q_ref", "input", [0.0, 0.0], "rad")
        + _vec("qd_ref", "input", [0.0, 0.0], "rad/s")
        + _vec("qdd_ref", "input", [0.0, 0.0], "rad/s2")
        + _vec("tau", "output", [None, None], "N.m")
        + _vec("Kp", "parameter", [1000.0, 1000.0])
        + _vec("Kd", "parameter", [500.0, 500.0])
        + [("alpha1", "parameter", 0.7, None, None)]
        + _vec("p_nom", "parameter", P_NOM)
        + _vec("fv_nom", "parameter", FV_NOM)
        + _vec("fc_nom", "parameter", FC_NOM)
    ),
    "TrajectoryGenerator": (
        _vec("q_ref", "output", [None, None], "rad")
        + _vec("qd_ref", "output", [None, None], "rad/s")
        + _vec("qdd_ref", "output", [None, None], "rad/s2")
        + [("shape", "parameter", 0, None, None)]
        + _vec("amplitude", "parameter", [1.0, 1.0], "rad")
        + _vec("frequency", "parameter", [1.0, 1.0], "Hz")
        + _vec("phase", "parameter", [0.0, 0.0], "rad")
        + _vec("offset", "parameter", [0.0, 0.0], "rad")
        + _vec("q_start", "parameter", [0.0, 0.0], "rad")
        + _vec("q_goal", "parameter", [1.0, 1.0], "rad")
        + [("t_start", "parameter", 0.0, "s", None), ("duration", "parameter", 1.0, "s", None)]
    ),
}
