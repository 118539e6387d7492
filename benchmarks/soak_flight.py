"""Soak test of one long flight: a simulated hour of the full closed loop, with the memory measured and bounded.

Run:  python benchmarks/soak_flight.py [--hours 1] [--scenario scenarios/wind_gusts.toml] [--budget-mb 1500]

The scenario (default: the paper's 5-link chain under the geometric controller with both integral terms, in a
5 m/s wind with Dryden gusts and drag) is flown for ``--hours`` at its own step and output interval. Printed: the
simulated and wall time, the termination, the energy balance residual, the samples kept, the size of the output
buffer (``Samples.nbytes``) and of the gust table, and the process's peak resident memory before and after the run
(``ru_maxrss``). The bound: the run's growth of the peak stays within the buffers it must hold (the output buffer,
the trajectory's derived arrays and the gust table, times ``OVERHEAD``) and within ``--budget-mb``; exit status 1
otherwise. Not part of CI.
"""

from __future__ import annotations

import argparse
import os
import resource
import sys
import time

# Peak memory allowed per byte the run must hold (the samples, their tensions and the gust table): the trajectory
# views the buffer (no copy), the energy report makes a few (N,) temporaries, NumPy's (N, n, 3) intermediates of the
# mass positions add one more copy of the states; 3x covers them.
OVERHEAD = 3.0


def _peak_mb() -> float:
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux


def main(argv=None) -> int:
    root = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..")
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--hours", type=float, default=1.0)
    ap.add_argument("--scenario", default=os.path.join(root, "scenarios", "wind_gusts.toml"))
    ap.add_argument("--budget-mb", type=float, default=1500.0)
    args = ap.parse_args(argv)

    import cablequad
    from cablequad.simulation.io import energy_report
    from cablequad.simulation.samples import Samples

    sc = cablequad.load_scenario(args.scenario)
    short = sc.with_overrides(**{"simulation.duration": 1.0})
    cablequad.simulate(short)  # compiles (and warms) everything first: the peak below is the long run's own
    duration = 3600.0 * args.hours
    sc = sc.with_overrides(**{"simulation.duration": duration})
    sim, n = sc.simulation, sc.params.n
    N = int(round(duration / sim.output_interval)) + 1
    buffer = Samples.nbytes(N, n, 6)  # one row per sample (6 integral states, as the geometric law's)
    gusts = 0 if sc.params.wind.turbulence is None else 3 * 8 * (2 * int(round(duration / sim.step)) + 1)
    before = _peak_mb()
    t0 = time.perf_counter()
    traj = cablequad.simulate(sc)
    wall = time.perf_counter() - t0
    energy = energy_report(traj, sc.params)
    after = _peak_mb()
    allowed = OVERHEAD * (buffer + gusts) / 2 ** 20
    print(f"scenario           {os.path.relpath(args.scenario, root)}, {duration:g} s simulated, n = {n}")
    print(f"termination        {traj.termination.value} {traj.message}")
    print(f"wall time          {wall:.1f} s ({duration / wall:.0f}x real time)")
    print(f"samples            {len(traj)} of {N}")
    print(f"energy residual    {energy['max_energy_balance_error_J']:.2e} J "
          f"({energy['max_energy_balance_error_relative']:.2e} relative)")
    print(f"output buffer      {buffer / 2 ** 20:.0f} MB; gust table {gusts / 2 ** 20:.0f} MB")
    print(f"peak RSS           {before:.0f} MB before, {after:.0f} MB after: growth {after - before:.0f} MB "
          f"(bound {allowed:.0f} MB, budget {args.budget_mb:.0f} MB)")
    ok = (traj.termination.value == "completed" and len(traj) == N and after - before <= allowed
          and after <= args.budget_mb)
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
