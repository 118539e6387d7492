"""Equations of motion of Prop. 1: a dense reference (the paper's rows) and an O(n) production path."""

from .energy import (
    energies,
    external_power,
    kinetic_energy,
    kinetic_energy_inertia_form,
    lagrangian,
    linear_momentum,
    mass_positions,
    mass_velocities,
    potential_energy,
)
from .fast import accelerations, pack_params
from .reference import accelerations_dense, system_matrix

__all__ = [
    "accelerations", "accelerations_dense", "system_matrix", "pack_params",
    "energies", "kinetic_energy", "kinetic_energy_inertia_form", "potential_energy", "lagrangian",
    "linear_momentum", "mass_positions", "mass_velocities", "external_power",
]
