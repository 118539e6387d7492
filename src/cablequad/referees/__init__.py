"""Independent referees for the model: other engines built from their own description of the same physics.

Importing this package needs no MuJoCo; the functions that build or run a MuJoCo model import it when called
(install the ``mujoco`` extra: ``pip install cablequad[mujoco]``).
"""

from .mujoco_chain import build_mjcf, make_model, mujoco_to_state, set_inputs, simulate_mujoco, state_to_mujoco

__all__ = ["build_mjcf", "make_model", "mujoco_to_state", "set_inputs", "simulate_mujoco", "state_to_mujoco"]
