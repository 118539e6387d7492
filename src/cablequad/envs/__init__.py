"""Gymnasium environments of the quadrotor with a cable-suspended payload (the optional ``gym`` extra).

Importing this package registers

====================================  ==========================================================================
id                                    task
====================================  ==========================================================================
``cablequad/SwingDamping-v0``         :class:`SwingDamping`: the payload released at a random swing angle and
                                      position; bring it to rest below the set point
``cablequad/PayloadTracking-v0``      :class:`PayloadTracking`: the payload follows a random feasible Lissajous
                                      figure (:class:`cablequad.model.paths.Lissajous`)
====================================  ==========================================================================

Both fly a scenario's model (default: the paper's 5-link chain, any ``n`` from a scenario file) on
:class:`cablequad.Simulator`, one action per ``dt`` (default 0.01 s, 100 Hz)::

    import gymnasium as gym
    import cablequad.envs  # noqa: F401  (registers the ids)
    env = gym.make("cablequad/SwingDamping-v0")
    obs, info = env.reset(seed=0)

and each has a vector environment that steps ``B`` copies in one compiled call
(:class:`CableVectorEnv`, :mod:`cablequad.envs.vector`)::

    envs = gym.make_vec("cablequad/SwingDamping-v0", num_envs=256, vectorization_mode="vector_entry_point")
    obs, infos = envs.reset(seed=0)  # copy i seeded with 0 + i, as SyncVectorEnv
"""

from gymnasium.envs.registration import register

from .cable import CableEnv, PayloadTracking, SwingDamping
from .vector import CableVectorEnv, PayloadTrackingVectorEnv, SwingDampingVectorEnv

__all__ = ["CableEnv", "CableVectorEnv", "PayloadTracking", "PayloadTrackingVectorEnv", "SwingDamping",
           "SwingDampingVectorEnv"]

register(id="cablequad/SwingDamping-v0", entry_point="cablequad.envs.cable:SwingDamping",
         vector_entry_point="cablequad.envs.vector:SwingDampingVectorEnv")
register(id="cablequad/PayloadTracking-v0", entry_point="cablequad.envs.cable:PayloadTracking",
         vector_entry_point="cablequad.envs.vector:PayloadTrackingVectorEnv")
