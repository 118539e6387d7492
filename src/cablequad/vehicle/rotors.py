"""The rotors of the Sec. 6 quadrotor, with the rest of the vehicle: layout, allocation ``[f; M] = B T``, thrust
limits, motor lag and the actuator kind ``rotor_input``.

Defined in :mod:`cablequad.simulation.rotors` (the simulator and the controllers below this layer use them) and
re-exported here.
"""

from ..simulation.rotors import (
    PAPER_ARM,
    PAPER_C_TF,
    ROTOR_INPUT,
    Rotors,
    RotorsTable,
    allocation_inverse,
    allocation_matrix,
    rotor_input_law,
    rotor_thrusts,
    set_command,
)

__all__ = ["PAPER_ARM", "PAPER_C_TF", "ROTOR_INPUT", "Rotors", "RotorsTable", "allocation_inverse",
           "allocation_matrix", "rotor_input_law", "rotor_thrusts", "set_command"]
