"""The paper's scenario as the tests use it: the communication step and horizon, the nominal
("estimated") parameters both controllers get, tau(0) computed by hand, and the tracking bounds."""

PAPER_STEP = 5e-5  # s, the paper's communication step
PAPER_STOP = 10.0  # s

# Nominal ("estimated") parameters of the paper, used by both controllers.
P_NOM = [0.0268, 0.01528, -0.00025, 0.0041]
FV_NOM = [0.6144, 0.0120]
FC_NOM = [0.8575, 0.0447]

# tau(0) computed by hand from the formulas and the initial state (paper notes):
# e = 0.2 rad, estimated/true velocity error -2*pi rad/s, qdd_ref = 0.
TAU0 = {
    "oftc": [228.06702, 228.69372],
    "fidc": [105.50586, 57.445432],
}

# Tracking bounds: RMS of e = q - q_ref over [2, 10] s per joint [rad] (measured x ~1.3-3).
# For scale: a controller that outputs zero torque leaves q near 0.2 rad, so RMS e is about
# sqrt(1/2 + 0.2^2) = 0.73 rad (test_closed_loop checks it); these bounds are far below that.
RMS_BOUND = {"oftc": 0.20, "fidc": 0.02}
MAX_BOUND = {"oftc": 0.35, "fidc": 0.03}  # max |e| over [2, 10] s [rad] (measured 0.26, 0.010)
