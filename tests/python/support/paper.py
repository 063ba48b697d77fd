"""The paper's scenario as the tests use it: the communication step and horizon, the nominal
("estimated") parameters both controllers get, and tau(0) computed by hand."""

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
