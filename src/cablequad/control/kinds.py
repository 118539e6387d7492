"""Integer codes of the controller kinds in compiled code (one per law in :mod:`cablequad.control.compiled`)."""

OPEN_LOOP = 0
GEOMETRIC = 1
LINEAR_SIMPLIFIED = 2
GEOMETRIC_PID = 3
ROTOR_INPUT = 4  # the plant driven by produced rotor thrusts (cablequad.vehicle.rotors)

STATUS_OK = 0

# Controller diagnostics recorded with every sample (name, width); NaN where a law has no such quantity.
DIAG_LAYOUT = (("Psi", 1), ("e_R", 3), ("e_Omega", 3), ("Omega_c", 3), ("dOmega_c", 3), ("A", 3))
DIAG_SIZE = sum(w for _, w in DIAG_LAYOUT)
