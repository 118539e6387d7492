"""``Simulator.step`` calls per second against the batch loop, n = 5 links, dt = 1 ms (one RKMK4 step a call).

Run:  python benchmarks/simulator.py [--calls N] [--repeat K]

Both integrate the paper's 5-link chain (``scenarios/paper_5link_open_loop.toml``) under the same constant
inputs, in this process: the batch :func:`cablequad.run` with ``OpenLoop`` records every step (as the simulator
does), the :class:`cablequad.Simulator` takes one ``step(f, M, 1e-3)`` per step from a Python loop. Printed: the
rates (steps/s, best of ``--repeat`` after a warm-up), their ratio, and whether the simulator meets the issue's
20,000 calls/s.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

import cablequad

SCENARIO = Path(__file__).resolve().parents[1] / "scenarios" / "paper_5link_open_loop.toml"
TARGET = 20_000  # calls/s, issue 12 item 2


def _best(fn, repeat: int) -> float:
    fn()  # warm-up: compiles or loads the Numba cache
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return min(times)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--calls", type=int, default=20_000)
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    scenario = cablequad.load_scenario(SCENARIO)
    params, dt = scenario.params, 1e-3
    f, M = params.hover_thrust, np.array([1e-3, 0.0, 0.0])
    sim = cablequad.Simulator.of(params, scenario.initial, dt)

    def stepping():
        sim.reset()
        for _ in range(args.calls):
            sim.step(f, M, dt)

    def batch():
        cablequad.run(params, scenario.initial, cablequad.OpenLoop(thrust=f, moment=M), duration=args.calls * dt,
                      step=dt)

    rate_sim = args.calls / _best(stepping, args.repeat)
    rate_batch = args.calls / _best(batch, args.repeat)
    print(f"n = {params.n}, dt = {dt:g} s, {args.calls} calls")
    print(f"Simulator.step : {rate_sim:12,.0f} calls/s")
    print(f"batch run      : {rate_batch:12,.0f} steps/s")
    print(f"ratio          : {rate_sim / rate_batch:12.3f} (Simulator / batch)")
    print(f"target {TARGET:,} calls/s: {'met' if rate_sim >= TARGET else 'NOT met'}")


if __name__ == "__main__":
    main()
