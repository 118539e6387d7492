"""Steps per second of the compiled RKMK4 loop for n = 1, 5, 20, 50 links (open loop), and MuJoCo's on the same chain.

Run:  python benchmarks/steps_per_second.py [--steps N] [--repeat K]

Both engines integrate the same chain (free body, n ball joints / S^2 links, point masses) with RK4 at the same
step, in this process, one after the other; the ratio column is ours / MuJoCo's. MuJoCo (``pip install
'cablequad[mujoco]'``) is optional: without it only our figures are printed. Timings are the best of ``--repeat``
runs after a warm-up run (which compiles or loads the Numba cache).
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from cablequad.control import OpenLoop
from cablequad.model.params import Params
from cablequad.model.state import State
from cablequad.simulation.loop import run


def chain(n: int):
    """The paper's vehicle with an n-link 1 m cable of 0.5 kg in total, released from a bent shape with spin."""
    p = Params(mass=0.5, inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=np.full(n, 0.5 / n),
               link_lengths=np.full(n, 1.0 / n), force_disturbance=[-0.0125, 0.0125, 0.01],
               moment_disturbance=[0.03, -0.02, 0.01])
    th = np.linspace(0.2, 1.0, n)
    q = np.stack([np.sin(th), np.zeros(n), np.cos(th)], axis=1)
    w = np.cross(np.tile([0.0, 1.0, 0.0], (n, 1)), q)
    w -= np.sum(w * q, 1)[:, None] * q
    return p, State(x=[0, 0, 0], v=[0, 0, 0], R=np.eye(3), Omega=[0.1, 0.2, 0.3], q=q, omega=w)


def ours(p, s0, steps, h, repeat):
    def once():
        t0 = time.perf_counter()
        run(p, s0, OpenLoop(), duration=steps * h, step=h, output_interval=steps * h)
        return time.perf_counter() - t0
    once()
    return steps / min(once() for _ in range(repeat))


def theirs(p, s0, steps, h, repeat):
    try:
        import mujoco

        from cablequad.referees.mujoco_chain import make_model, set_inputs, state_to_mujoco
    except ImportError:
        return None
    model, data = make_model(p, timestep=h)

    def once():
        mujoco.mj_resetData(model, data)
        state_to_mujoco(model, data, s0)
        set_inputs(model, data, p, p.hover_thrust, np.zeros(3))
        t0 = time.perf_counter()
        mujoco.mj_step(model, data, nstep=steps)
        return time.perf_counter() - t0
    once()
    return steps / min(once() for _ in range(repeat))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=20000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--step", type=float, default=1e-3)
    args = ap.parse_args(argv)
    print(f"{'n':>4} {'cablequad steps/s':>18} {'MuJoCo steps/s':>15} {'ratio':>7}")
    rows = []
    for n in (1, 5, 20, 50):
        p, s0 = chain(n)
        a = ours(p, s0, args.steps, args.step, args.repeat)
        b = theirs(p, s0, args.steps, args.step, args.repeat)
        rows.append((n, a, b))
        print(f"{n:>4} {a:>18,.0f} {b:>15,.0f} {a / b:>7.2f}" if b else f"{n:>4} {a:>18,.0f} {'-':>15} {'-':>7}")
    ns = np.array([r[0] for r in rows[1:]], float)
    cost = 1.0 / np.array([r[1] for r in rows[1:]])
    print(f"cablequad cost per step grows as n^{np.polyfit(np.log(ns), np.log(cost), 1)[0]:.2f} (n = 5..50)")
    if all(r[2] for r in rows):
        cost_mj = 1.0 / np.array([r[2] for r in rows[1:]])
        print(f"MuJoCo    cost per step grows as n^{np.polyfit(np.log(ns), np.log(cost_mj), 1)[0]:.2f} (n = 5..50)")


if __name__ == "__main__":
    main()
