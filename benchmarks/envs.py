"""Environment steps per second on one core (n = 5, 100 Hz actions), and the returns of a random policy and the
geometric controller, with either action map.

Run:  python benchmarks/envs.py [--steps N] [--repeat K] [--seeds S] [--actions wrench rotors] [--clock cpu]

Rates: ``env.step`` with actions near hover (reset whenever an episode ends, not timed) on
``cablequad/SwingDamping-v0`` and ``cablequad/PayloadTracking-v0`` over the paper's 5-link chain, at the
scenario's integrator step (1 ms: 10 RKMK4 steps an action) and at 2 ms (``step=2e-3``, 5 steps an action);
best of ``--repeat`` after a warm-up, timed by the wall clock or (``--clock cpu``, on a machine shared with other
jobs) by the process's CPU time. Returns (``--seeds 0``: none): the mean and spread over ``--seeds`` seeds of a
random policy and of the scenario's geometric controller (``env.baseline()``,
:class:`cablequad.control.objects.CompiledPolicy` at 100 Hz) through the action map: ``action="wrench"``
(normalised thrust and moments) and ``action="rotors"`` (the four rotor thrusts through the paper's rotor set,
20 ms motor lag). Printed as the Markdown rows of the README's table.
"""

from __future__ import annotations

import argparse
import time

import gymnasium as gym
import numpy as np

import cablequad.envs  # noqa: F401  (registers the ids)

IDS = ("cablequad/SwingDamping-v0", "cablequad/PayloadTracking-v0")
TARGET = 10_000  # env steps/s, issue 12 item 4


def rate(env_id: str, steps: int, repeat: int, clock=time.perf_counter, **options) -> float:
    """Best env steps per second over ``repeat`` runs of ``steps`` random actions.

    Parameters
    ----------
    env_id : str
        A registered id.
    steps : int
        Steps per run.
    repeat : int
        Runs (after one warm-up).
    clock : callable, optional
        The timer (``time.perf_counter``: wall clock; ``time.process_time``: this process's CPU time).
    **options
        Keyword arguments of the environment.

    Returns
    -------
    float
        Steps per second (the time in ``step`` only: a tracking reset draws and checks a reference, ~10 ms).
    """
    env = gym.make(env_id, **options).unwrapped
    actions = np.random.default_rng(0).uniform(-0.01, 0.01, (steps, 4)).astype(np.float32)
    actions += env.a_hover  # near hover: episodes last, so stepping dominates

    def go() -> float:
        env.reset(seed=0)
        spent = 0.0
        for a in actions:
            t0 = clock()
            ends = env.step(a)[2:4]
            spent += clock() - t0
            if any(ends):
                env.reset()
        return spent

    go()
    return steps / min(go() for _ in range(repeat))


def episode_return(env, seed: int, policy: str) -> float:
    """The return of one episode.

    Parameters
    ----------
    env : cablequad.envs.CableEnv
        The environment.
    seed : int
        The episode's seed (the random policy's actions are drawn from it too).
    policy : {"random", "geometric"}
        Uniform random actions, or the geometric controller.

    Returns
    -------
    float
        The sum of the rewards.
    """
    env.reset(seed=seed)
    env.action_space.seed(seed)
    law = env.baseline() if policy == "geometric" else None
    total = 0.0
    while True:
        a = env.action_space.sample() if law is None else env.action_of(*law(env.sim.t, env.sim.state))
        _, reward, terminated, truncated, _ = env.step(a)
        total += reward
        if terminated or truncated:
            return total


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--actions", nargs="+", default=["wrench", "rotors"], choices=("wrench", "rotors"))
    ap.add_argument("--clock", default="wall", choices=("wall", "cpu"))
    args = ap.parse_args()
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    print("| environment | action | obs | steps/s (1 ms step) | steps/s (2 ms step) | random return | "
          "geometric return |")
    print("| --- | --- | --- | --- | --- | --- | --- |")
    for env_id in IDS:
        for action in args.actions:
            r1 = rate(env_id, args.steps, args.repeat, clock, action=action)
            r2 = rate(env_id, args.steps, args.repeat, clock, step=2e-3, action=action)
            env = gym.make(env_id, action=action).unwrapped
            returns = {p: np.array([episode_return(env, s, p) for s in range(args.seeds)])
                       for p in ("random", "geometric")}
            cells = [f"{r.mean():.2f} ± {r.std():.2f}" if r.size else "-" for r in returns.values()]
            print(f"| `{env_id}` | {action} | {env.observation_space.shape[0]} | {r1:,.0f} | {r2:,.0f} | {cells[0]} "
                  f"| {cells[1]} |", flush=True)
    print(f"(target {TARGET:,} steps/s, {args.clock} clock; returns over {args.seeds} seeds, mean ± standard "
          "deviation)")


if __name__ == "__main__":
    main()
