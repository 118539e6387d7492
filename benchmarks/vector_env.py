"""Environment steps per second of the vector environments (n = 5, 100 Hz actions, the 1 ms integrator step)
against ``gymnasium.vector.SyncVectorEnv`` of the single environment, in one process, and where the time goes.

Run:  python benchmarks/vector_env.py [--seconds S] [--sizes 1 16 64 256 1024] [--threads 1 2] [--sync 16 64]
      [--actions uniform hover] [--rotors-size 256] [--clock wall|cpu]

Each row steps ``gymnasium.make_vec(id, num_envs=B, vectorization_mode="vector_entry_point", threads=T)`` (or
``"sync"``) with random actions for about ``--seconds`` after a warm-up (autoresets included: NEXT_STEP, the
default): ``uniform`` actions (``action_space.sample()``: most episodes crash within a second) or ``hover`` (the
hover action plus ``U[-0.01, 0.01]`` per entry: episodes run to the time limit, stepping dominates). Rates are
environment steps (B per call) per second; ``x sync`` is the ratio to SyncVectorEnv of the same B, task and
actions measured in the same run (the largest ``--sync`` B for larger vector B). Split of a vector step's time:
``advance`` (the compiled RKMK4 steps of every lane, ``BatchSimulator.step``), ``outcome`` (the compiled
observation/reward/ends call), ``resets`` (autoresets: the episode draws, for tracking the reference's
feasibility check, and the lanes' reset) and ``rest`` (the action map, infos and Python). Printed as Markdown.
"""

from __future__ import annotations

import argparse
import os
import time

import gymnasium as gym
import numpy as np

import cablequad.envs  # noqa: F401  (registers the ids)

IDS = ("cablequad/SwingDamping-v0", "cablequad/PayloadTracking-v0")
TARGET = 50_000  # env steps/s on 2 cores, issue 15 item 4


class Stopwatch:
    """Accumulated time of the calls of wrapped functions, by label; a wrapped call inside another is charged to
    its own label only.

    Parameters
    ----------
    clock : callable
        The timer.
    """

    def __init__(self, clock):
        self.clock, self.spent, self._inner = clock, {}, [0.0]

    def wrap(self, label: str, fn):
        """``fn`` timed into ``spent[label]``.

        Parameters
        ----------
        label : str
            The bucket.
        fn : callable
            The function.

        Returns
        -------
        callable
            The timed function.
        """
        self.spent[label] = 0.0

        def timed(*args, **kwargs):
            t0 = self.clock()
            self._inner.append(0.0)
            try:
                return fn(*args, **kwargs)
            finally:
                took = self.clock() - t0
                self.spent[label] += took - self._inner.pop()
                self._inner[-1] += took

        return timed


def make(env_id: str, B: int, mode: str, action: str, threads: int | None):
    """The vector environment (``mode="vector"``) or SyncVectorEnv (``"sync"``) of ``B`` copies.

    Parameters
    ----------
    env_id : str
        A registered id.
    B : int
        Copies.
    mode : {"vector", "sync"}
        Which vectorisation.
    action : {"wrench", "rotors"}
        The action map.
    threads : int or None
        Threads of the vector environment.

    Returns
    -------
    gymnasium.vector.VectorEnv
        Reset with seed 0.
    """
    if mode == "vector":
        envs = gym.make_vec(env_id, num_envs=B, vectorization_mode="vector_entry_point", action=action,
                            threads=threads)
    else:
        envs = gym.make_vec(env_id, num_envs=B, vectorization_mode="sync", action=action)
    envs.reset(seed=0)
    return envs


def actions_for(envs, kind: str, rng) -> np.ndarray:
    """One batch of random actions.

    Parameters
    ----------
    envs : gymnasium.vector.VectorEnv
        The environments.
    kind : {"uniform", "hover"}
        Uniform on the action space, or about the hover action.
    rng : numpy.random.Generator
        The draws.

    Returns
    -------
    ndarray
        ``(B, 4)`` float32.
    """
    B = envs.num_envs
    if kind == "uniform":
        return rng.uniform(-1.0, 1.0, (B, 4)).astype(np.float32)
    a_hover = envs.envs[0].unwrapped.a_hover  # SyncVectorEnv's copies and the vector env's episode drawers
    return (a_hover + rng.uniform(-0.01, 0.01, (B, 4))).astype(np.float32)


def rate(envs, kind: str, seconds: float, clock, watch: Stopwatch | None = None) -> tuple[float, int]:
    """Environment steps per second of ``envs`` over about ``seconds``.

    Parameters
    ----------
    envs : gymnasium.vector.VectorEnv
        Reset environments.
    kind : {"uniform", "hover"}
        The actions (:func:`actions_for`).
    seconds : float
        About how long to step (after 3 warm-up steps).
    clock : callable
        The timer.
    watch : Stopwatch, optional
        Reset to zero before the timed steps.

    Returns
    -------
    tuple of (float, int)
        Steps per second, and the episodes that ended.
    """
    rng = np.random.default_rng(0)
    batches = [actions_for(envs, kind, rng) for _ in range(64)]
    for a in batches[:3]:
        envs.step(a)
    if watch is not None:
        watch.spent = dict.fromkeys(watch.spent, 0.0)
    calls, ended, t0 = 0, 0, clock()
    while clock() - t0 < seconds:
        _, _, terminated, truncated, _ = envs.step(batches[calls % len(batches)])
        ended += int(np.sum(terminated | truncated))
        calls += 1
    spent = clock() - t0
    if watch is not None:
        watch.spent["total"] = spent
    return calls * envs.num_envs / spent, ended


def instrument(envs, clock) -> Stopwatch:
    """Time the parts of a vector environment's step (module docstring).

    Parameters
    ----------
    envs : cablequad.envs.CableVectorEnv
        The environment (its methods are wrapped in place).
    clock : callable
        The timer.

    Returns
    -------
    Stopwatch
        Buckets ``advance``, ``outcome``, ``resets``.
    """
    watch = Stopwatch(clock)
    env = envs.unwrapped
    env.sim.step = watch.wrap("advance", env.sim.step)
    env.sim.step_rotors = watch.wrap("advance", env.sim.step_rotors)
    env._first._assess = watch.wrap("outcome", env._first._assess)
    env._start = watch.wrap("resets", env._start)
    return watch


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=2.0)
    ap.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 64, 256, 1024])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--sync", type=int, nargs="+", default=[16, 64])
    ap.add_argument("--actions", nargs="+", default=["uniform", "hover"], choices=("uniform", "hover"))
    ap.add_argument("--rotors-size", type=int, default=256)
    ap.add_argument("--clock", default="wall", choices=("wall", "cpu"))
    args = ap.parse_args()
    clock = time.perf_counter if args.clock == "wall" else time.process_time
    print(f"load average {os.getloadavg()[0]:.2f} on {os.cpu_count()} cores; {args.clock} clock")
    print("| environment | actions | action map | vectorisation | B | threads | env steps/s | x sync | "
          "advance | outcome | resets | rest | episodes ended |")
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for env_id in IDS:
        for kind in args.actions:
            sync_rates = {}
            for B in args.sync:
                envs = make(env_id, B, "sync", "wrench", None)
                sync_rates[B], ended = rate(envs, kind, args.seconds, clock)
                print(f"| `{env_id}` | {kind} | wrench | sync | {B} | 1 | {sync_rates[B]:,.0f} | 1 | | | | | "
                      f"{ended} |", flush=True)
            runs = [(B, th, "wrench") for B in args.sizes for th in args.threads if th == 1 or B > 1]
            runs += [(args.rotors_size, max(args.threads), "rotors")]
            for B, threads, action in runs:
                envs = make(env_id, B, "vector", action, threads)
                watch = instrument(envs, clock)
                r, ended = rate(envs, kind, args.seconds, clock, watch)
                s = watch.spent
                parts = [s["advance"], s["outcome"], s["resets"]]
                parts.append(s["total"] - sum(parts))
                shares = " | ".join(f"{100 * p / s['total']:.0f} %" for p in parts)
                ref = sync_rates.get(B) or (sync_rates[max(sync_rates)] if sync_rates else None)
                ratio = f"{r / ref:.1f}" if ref and action == "wrench" else "-"
                print(f"| `{env_id}` | {kind} | {action} | vector | {B} | {threads} | {r:,.0f} | {ratio} | {shares} | "
                      f"{ended} |", flush=True)
                envs.close()
    print(f"(target {TARGET:,} env steps/s on 2 cores; n = 5, dt = 0.01 s, 1 ms RKMK4 step)")


if __name__ == "__main__":
    main()
