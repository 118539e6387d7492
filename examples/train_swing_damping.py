"""Train PPO (stable-baselines3) on ``cablequad/SwingDamping-v0`` and compare it with the geometric controller.

Not part of the test suite: it needs the ``rl`` extra (``pip install "cablequad[gym,rl]"``, which brings PyTorch).

    python examples/train_swing_damping.py --timesteps 300000 --scenario examples/swing_damping_1link.toml

Trains PPO with an MLP policy (two layers of 64) on the environment built from ``--scenario`` (default the
one-link pendulum of the experiment's vehicle, a quick plant to learn; any scenario works) with observation and
reward normalisation (``VecNormalize``), for ``--timesteps`` environment steps, on one CPU thread. Then evaluates
the deterministic policy, the scenario's geometric controller (``env.baseline()`` through ``env.action_of``) and
uniform random actions on the episodes of seeds ``0 .. seeds - 1`` (the same episodes for the three), and prints
the mean return and its standard deviation of each, the training steps and the wall time, as a Markdown table.
The trained policy and the normaliser's statistics are saved under ``--out``.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import cablequad.envs  # noqa: F401  (registers the ids)

ENV_ID = "cablequad/SwingDamping-v0"


def make_env(scenario: str, action: str):
    """One environment of the task.

    Parameters
    ----------
    scenario : str
        Scenario file of the plant.
    action : {"wrench", "rotors"}
        The action map (normalised thrust and moments, or the four rotor thrusts).

    Returns
    -------
    gymnasium.Env
        ``cablequad/SwingDamping-v0`` with its time limit and checks.
    """
    return gym.make(ENV_ID, scenario=scenario, action=action)


def evaluate(env, seeds: int, act) -> np.ndarray:
    """Returns of the episodes of seeds ``0 .. seeds - 1`` under ``act``.

    Parameters
    ----------
    env : cablequad.envs.CableEnv
        The unwrapped environment.
    seeds : int
        Number of episodes.
    act : callable
        ``act(env, obs) -> action``.

    Returns
    -------
    ndarray, shape (seeds,)
        The sum of each episode's rewards.
    """
    out = np.empty(seeds)
    for seed in range(seeds):
        obs, _ = env.reset(seed=seed)
        env.action_space.seed(seed)
        env.law = env.baseline()
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(act(env, obs))
            total += reward
            done = terminated or truncated
        out[seed] = total
    return out


def geometric(env, obs):
    """The scenario's geometric controller (``env.law``, made by :func:`evaluate`) as an action."""
    return env.action_of(*env.law(env.sim.t, env.sim.state))


def random_actions(env, obs):
    """Uniform random actions (seeded by :func:`evaluate`)."""
    return env.action_space.sample()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default=str(Path(__file__).with_name("swing_damping_1link.toml")))
    ap.add_argument("--action", default="wrench", choices=("wrench", "rotors"))
    ap.add_argument("--timesteps", type=int, default=300_000)
    ap.add_argument("--envs", type=int, default=4, help="environments per rollout (DummyVecEnv)")
    ap.add_argument("--seeds", type=int, default=100)
    ap.add_argument("--seed", type=int, default=0, help="seed of the training")
    ap.add_argument("--out", default="results/ppo_swing_damping")
    args = ap.parse_args()

    import torch
    from stable_baselines3 import PPO
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import VecNormalize

    torch.set_num_threads(1)
    venv = VecNormalize(make_vec_env(lambda: make_env(args.scenario, args.action), n_envs=args.envs, seed=args.seed),
                        norm_obs=True, norm_reward=True, gamma=0.99)
    model = PPO("MlpPolicy", venv, n_steps=1024, batch_size=256, gamma=0.99, gae_lambda=0.95, learning_rate=3e-4,
                ent_coef=0.0, seed=args.seed, device="cpu", verbose=0)
    t0 = time.perf_counter()
    model.learn(total_timesteps=args.timesteps)
    wall = time.perf_counter() - t0
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    model.save(out / "ppo")
    venv.save(str(out / "vecnormalize.pkl"))
    venv.training = False

    def ppo(env, obs):
        action, _ = model.predict(venv.normalize_obs(obs), deterministic=True)
        return action

    env = make_env(args.scenario, args.action).unwrapped
    print(f"PPO, {args.timesteps:,} steps ({args.envs} envs), {wall / 60:.1f} min wall on one thread; "
          f"{args.scenario}, action = {args.action!r}; returns over {args.seeds} seeds (mean ± std)")
    print("| policy | return |")
    print("| --- | --- |")
    for name, act in (("PPO", ppo), ("geometric", geometric), ("random", random_actions)):
        r = evaluate(env, args.seeds, act)
        print(f"| {name} | {r.mean():.2f} ± {r.std():.2f} |", flush=True)


if __name__ == "__main__":
    main()
