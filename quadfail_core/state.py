"""The paper's 12-state vector (eq. 2): names and indices. Body axes FRD, world axes NED."""

STATE_NAMES = ("U", "V", "W", "P", "Q", "R", "phi", "theta", "psi", "Xn", "Yn", "Zn")
N_STATES = len(STATE_NAMES)
N_ROTORS = 4

U, V, W, P, Q, R, PHI, THETA, PSI, XN, YN, ZN = range(N_STATES)
INDEX = {name: i for i, name in enumerate(STATE_NAMES)}

# Units as a user reads them, for tables and plots.
UNITS = {"U": "m/s", "V": "m/s", "W": "m/s", "P": "rad/s", "Q": "rad/s", "R": "rad/s",
         "phi": "rad", "theta": "rad", "psi": "rad", "Xn": "m", "Yn": "m", "Zn": "m"}


def altitude(zn):
    """Altitude above the ground [m]: NED z points down and the ground is Zn = 0."""
    return -zn
