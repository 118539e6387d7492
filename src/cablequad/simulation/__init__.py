"""Simulation: the Lie-group integrator, the loop, trajectories and their files, and the registry of input laws.

The registry's ``kinds()`` stays in :mod:`cablequad.simulation.kinds` (exporting it here would hide that module).
"""

from .batch import BatchSimulator, lane_nbytes, run_batch
from .io import read_npz, write_trajectory
from .kinds import (
    CompiledController,
    KindRecord,
    compile_controller,
    config_classes,
    kind_by_code,
    kind_by_name,
    kind_of_config,
    register_kind,
)
from .loop import run, simulate, simulate_open_loop, steps_for
from .trajectory import TerminationReason, Trajectory

__all__ = ["BatchSimulator", "CompiledController", "KindRecord", "TerminationReason", "Trajectory",
           "compile_controller", "config_classes", "kind_by_code", "kind_by_name", "kind_of_config", "lane_nbytes",
           "read_npz", "register_kind", "run", "run_batch", "simulate", "simulate_open_loop", "steps_for",
           "write_trajectory"]
