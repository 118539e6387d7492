"""Gymnasium vector environments that step all their copies in one compiled call: :class:`CableVectorEnv`.

``gymnasium.make_vec("cablequad/SwingDamping-v0", num_envs=B, vectorization_mode="vector_entry_point", ...)``
(or ``cablequad/PayloadTracking-v0``) returns a :class:`SwingDampingVectorEnv` (:class:`PayloadTrackingVectorEnv`)
of ``B`` copies of the single environment with the same keyword arguments. The ``B`` plants are the lanes of one
:class:`cablequad.simulation.batch.BatchSimulator`: a step maps the actions, advances every lane in one compiled
call (parallel over the lanes) and computes every lane's observation, reward and ends in one more
(:mod:`cablequad.envs._outcomes`, the single environment's own arithmetic). Each lane's episodes are drawn by a
single environment object of the task (its own ``np_random``; the plant, the start and the goals as
:meth:`CableEnv.reset <cablequad.envs.cable.CableEnv.reset>` draws them), so that the vector environment with
``reset(seed=s)`` gives what ``gymnasium.vector.SyncVectorEnv`` of the single environments with seeds ``s + i``
gives for the same actions, bit for bit: observations, rewards, terminations, truncations and the infos ``t``
and ``payload_error`` (``tests/test_envs_vector.py``).
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from ..simulation.batch import BatchSimulator
from .cable import CableEnv, PayloadTracking, SwingDamping, _scenario_of


class CableVectorEnv(VectorEnv):
    """``num_envs`` copies of an environment of :mod:`cablequad.envs.cable`, stepped together.

    Observation, action, reward, termination, truncation and the episode draws (domain randomisation from a
    ``[montecarlo]`` table included) are the single environment's (:class:`~cablequad.envs.cable.CableEnv`),
    batched along a leading axis of ``num_envs``. :meth:`reset` with an int seed ``s`` seeds copy ``i`` with
    ``s + i`` (a list gives one seed per copy, as ``gymnasium.vector.SyncVectorEnv``); ``options={"reset_mask":
    mask}`` resets the copies of a boolean mask only.

    Autoreset (``metadata["autoreset_mode"]``): ``NEXT_STEP`` (Gymnasium's default) resets a copy at the step
    after it terminated or truncated, returning its first observation with reward 0 and its action ignored;
    ``SAME_STEP`` resets it in the step that ended it, the last observation and info in ``infos["final_obs"]``
    and ``infos["final_info"]``; ``DISABLED`` leaves resets to :meth:`reset` with a ``reset_mask``.

    Parameters
    ----------
    task : type
        The environment class: :class:`~cablequad.envs.cable.SwingDamping` or
        :class:`~cablequad.envs.cable.PayloadTracking`.
    num_envs : int, optional
        The number of copies ``B``.
    threads : int, optional
        Threads that share the lanes of a step (default Numba's thread count; 1: the calling thread alone).
    autoreset_mode : gymnasium.vector.AutoresetMode or str, optional
        ``"next_step"`` (default), ``"same_step"`` or ``"disabled"``.
    scenario : str, os.PathLike or cablequad.scenario.Scenario, optional
        The model of every copy (loaded once; default the paper's 5-link chain).
    **options
        The other keyword arguments of ``task`` (``dt``, ``time_limit``, ``action``, ``randomize``, ...).

    Attributes
    ----------
    envs : list of CableEnv
        The copies' environment objects, which draw their episodes (``envs[i].params``, ``envs[i].reference``,
        ``envs[i].np_random``); their own simulators are not stepped.
    sim : cablequad.simulation.batch.BatchSimulator
        The copies' plants, lane ``i`` for copy ``i`` (``sim.state(i)``, ``sim.t``).

    Raises
    ------
    ValueError
        ``num_envs`` below 1, or what ``task`` refuses.
    """

    def __init__(self, task: type[CableEnv], num_envs: int = 1, *, threads: int | None = None,
                 autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP, scenario=None, **options):
        if not isinstance(num_envs, (int, np.integer)) or num_envs < 1:
            raise ValueError(f"num_envs must be an integer >= 1, got {num_envs!r}")
        scenario = _scenario_of(scenario)
        self.envs = [task(scenario, **options) for _ in range(num_envs)]
        first = self._first = self.envs[0]  # the options every copy shares: spaces, maps, reward and ends
        self.num_envs = int(num_envs)
        self.single_observation_space, self.single_action_space = first.observation_space, first.action_space
        self.observation_space = batch_space(first.observation_space, self.num_envs)
        self.action_space = batch_space(first.action_space, self.num_envs)
        self.metadata = {"autoreset_mode": AutoresetMode(autoreset_mode), "render_modes": []}
        self.render_mode = None
        self.sim = BatchSimulator([env.params for env in self.envs], [env.scenario.initial for env in self.envs],
                                  first.sim.h, first.scenario.simulation.on_slack, rotors=first.rotors,
                                  threads=threads)
        self._lengths = np.stack([env.lengths for env in self.envs])
        self._a_hover = np.stack([env.a_hover for env in self.envs])
        self._goals: np.ndarray | None = None  # (B, T, 3, 3), each copy's goal table; allocated at the first reset
        self._k = np.zeros(self.num_envs, dtype=np.int64)
        self._obs = np.zeros((self.num_envs, first._high.size), dtype=np.float32)
        self._autoreset = np.zeros(self.num_envs, dtype=np.bool_)
        self._everyone = np.ones(self.num_envs, dtype=np.bool_)

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None):
        """Start new episodes of every copy (or of those of ``options["reset_mask"]``).

        Parameters
        ----------
        seed : int or list of (int or None), optional
            ``s``: copy ``i`` is seeded with ``s + i``; a list: one seed per copy; None: each copy goes on with
            its own generator (seeded from the OS on first use).
        options : dict, optional
            ``{"reset_mask": mask}``: a boolean array of ``num_envs``, the copies to reset (at least one).

        Returns
        -------
        tuple of (ndarray, dict)
            The observations ``(num_envs, size)`` (the last ones of the copies not reset) and the batched infos
            (``t``, ``payload_error``, when randomising ``sample``; each with its ``_key`` mask).

        Raises
        ------
        ValueError
            A list of seeds of another length, or a reset mask that is not a boolean array of ``num_envs`` with
            a True value.
        """
        B = self.num_envs
        if seed is None or isinstance(seed, (int, np.integer)):
            seeds = [None if seed is None else int(seed) + i for i in range(B)]
        else:
            seeds = list(seed)
            if len(seeds) != B:
                raise ValueError(f"{len(seeds)} seeds for num_envs = {B}")
        mask = (options or {}).get("reset_mask")
        if mask is None:
            lanes = np.arange(B)
        else:
            mask = np.asarray(mask)
            if mask.dtype != np.bool_ or mask.shape != (B,) or not mask.any():
                raise ValueError(f"options['reset_mask'] must be a boolean array of shape ({B},) with a True value")
            lanes = np.flatnonzero(mask)
        infos = self._start(lanes, [seeds[i] for i in lanes], self._obs, {}, np.zeros(B), np.zeros(B))
        self._autoreset[lanes] = False
        return self._obs.copy(), infos

    def step(self, actions):
        """Apply one action to every copy over ``dt``, autoresetting as ``metadata["autoreset_mode"]`` says.

        Parameters
        ----------
        actions : array_like, shape (num_envs, 4)
            One action per copy (the single environment's: clipped to ``[-1, 1]``).

        Returns
        -------
        tuple
            ``(observations, rewards, terminations, truncations, infos)``, each batched along the copies;
            ``infos`` has ``t`` (s) and ``payload_error`` (m) with their masks (and the autoreset's keys).

        Raises
        ------
        RuntimeError
            Before the first :meth:`reset`.
        """
        first, mode = self._first, self.metadata["autoreset_mode"]
        if self._goals is None:
            raise RuntimeError("reset() before step()")
        a = np.clip(np.asarray(actions, dtype=float), -1.0, 1.0)
        restart = np.flatnonzero(self._autoreset) if mode == AutoresetMode.NEXT_STEP else np.zeros(0, np.int64)
        # every running lane is stepped; a lane restarting now is then reset (its step is not used)
        if first.action == "rotors":
            status = self.sim.step_rotors(first._commands(a), first.dt)
        else:
            status = self.sim.step(*first._wrench(a), first.dt)
        self._k += 1
        obs, reward, terminated, truncated, error = first._assess(self.sim.y, self._lengths, self._goals, self._k, a,
                                                                 self._a_hover, status == 0)
        t = self.sim.t
        infos: dict = {"t": t, "_t": self._everyone.copy(), "payload_error": error,
                       "_payload_error": self._everyone.copy()}
        if restart.size:
            infos = self._start(restart, [None] * restart.size, obs, infos, t, error)
            reward[restart] = 0.0
            terminated[restart] = truncated[restart] = False
        ended = np.flatnonzero(terminated | truncated)
        if mode == AutoresetMode.SAME_STEP and ended.size:
            final = np.full(self.num_envs, None, dtype=object)
            for lane in ended:
                final[lane] = obs[lane].copy()
            done = np.zeros(self.num_envs, dtype=np.bool_)
            done[ended] = True
            infos["final_obs"], infos["_final_obs"] = final, done
            infos["final_info"] = {"t": np.where(done, t, 0.0), "_t": done.copy(),
                                   "payload_error": np.where(done, error, 0.0), "_payload_error": done.copy()}
            infos["_final_info"] = done.copy()
            infos = self._start(ended, [None] * ended.size, obs, infos, t, error)
        self._autoreset = terminated | truncated
        self._obs = obs
        return obs.copy(), reward, terminated, truncated, infos

    def _start(self, lanes: np.ndarray, seeds: list, obs: np.ndarray, infos: dict, t: np.ndarray,
               error: np.ndarray) -> dict:
        """Start new episodes on ``lanes`` (each drawn by its copy's environment object with its seed): their
        first observations into ``obs``, their ``t = 0`` and ``payload_error`` into ``t`` and ``error``, and
        ``infos`` with those (masks set) and the drawn samples."""
        states = []
        for lane, seed in zip(map(int, lanes), seeds):
            env = self.envs[lane]
            start, sample = env._begin(seed)
            if sample is not None:
                self.sim.set_params(lane, env.params)
                self._lengths[lane], self._a_hover[lane] = env.lengths, env.a_hover
                infos = self._add_info(infos, {"sample": sample}, lane)
            if self._goals is None:
                self._goals = np.empty((self.num_envs, *env._goals.shape))
            self._goals[lane] = env._goals
            env._goals = self._goals[lane]  # one copy of the table: the lane's row
            states.append(start)
        self.sim.reset(lanes, states)
        self._k[lanes] = 0
        assert self._goals is not None
        a_hover = self._a_hover[lanes]
        first, *_, first_error = self._first._assess(self.sim.y[lanes], self._lengths[lanes], self._goals[lanes],
                                                     self._k[lanes], a_hover.astype(float), a_hover,
                                                     np.ones(lanes.size, dtype=np.bool_))
        obs[lanes], t[lanes], error[lanes] = first, 0.0, first_error
        masks = {"_t": infos.get("_t", np.zeros(self.num_envs, dtype=np.bool_)),
                 "_payload_error": infos.get("_payload_error", np.zeros(self.num_envs, dtype=np.bool_))}
        for mask in masks.values():
            mask[lanes] = True
        return {**infos, "t": t, "payload_error": error, **masks}


class SwingDampingVectorEnv(CableVectorEnv):
    """``cablequad/SwingDamping-v0`` as a vector environment (its ``vector_entry_point``).

    Parameters
    ----------
    num_envs : int, optional
        The number of copies.
    **options
        The keyword arguments of :class:`CableVectorEnv` and of :class:`~cablequad.envs.cable.SwingDamping`.
    """

    def __init__(self, num_envs: int = 1, **options):
        super().__init__(SwingDamping, num_envs, **options)


class PayloadTrackingVectorEnv(CableVectorEnv):
    """``cablequad/PayloadTracking-v0`` as a vector environment (its ``vector_entry_point``).

    Parameters
    ----------
    num_envs : int, optional
        The number of copies.
    **options
        The keyword arguments of :class:`CableVectorEnv` and of :class:`~cablequad.envs.cable.PayloadTracking`.
    """

    def __init__(self, num_envs: int = 1, **options):
        super().__init__(PayloadTracking, num_envs, **options)
