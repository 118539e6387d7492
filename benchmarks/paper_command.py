"""Time of the paper reproduction (``cablequad paper``), stage by stage, in this process.

Run:  python benchmarks/paper_command.py [--out DIR]

Prints the wall time of each stage (two 10 s simulations, figures, snapshots, animation, viewer) after a warm-up
run that loads (or compiles) the Numba cache, and the ratio of simulated to wall time of the simulations.
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from cablequad.scenario import load_scenario
from cablequad.simulation.loop import simulate
from cablequad.studies.paper import CASES, SNAPSHOT_TIMES, paper_scenario_path


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    from cablequad.viz import animation, plots, snapshots, viewer

    out = Path(args.out or tempfile.mkdtemp(prefix="cablequad-paper-"))
    base = load_scenario(paper_scenario_path())
    simulate(base.with_overrides(**{"simulation.duration": 0.1}))  # warm-up: compiled code loaded
    rows, trajs = [], {}
    for name, integral in CASES.items():
        t0 = time.perf_counter()
        trajs[name] = simulate(base.with_overrides(**{"controller.integral": integral}))
        rows.append((f"simulate {name}", time.perf_counter() - t0))
    stages = [
        ("figures (2 x six panels)", lambda: [plots.paper_figure(trajs[c], out / c) for c in CASES]),
        ("snapshots", lambda: snapshots.snapshot_figure(trajs["with_integral"], SNAPSHOT_TIMES, out / "snap")),
        ("animation (gif + mp4)", lambda: animation.animate(trajs["with_integral"], out / "animation")),
        ("viewer", lambda: viewer.write_viewer(trajs, out / "viewer.html")),
    ]
    for label, fn in stages:
        t0 = time.perf_counter()
        fn()
        rows.append((label, time.perf_counter() - t0))
    print(f"{'stage':<32} {'wall s':>8}")
    for label, dt in rows:
        print(f"{label:<32} {dt:>8.2f}")
    total = sum(dt for _, dt in rows)
    sim = sum(dt for label, dt in rows if label.startswith("simulate"))
    print(f"{'total':<32} {total:>8.2f}")
    print(f"simulated / wall time of the closed-loop runs: {2 * base.simulation.duration / sim:.1f}x real time")


if __name__ == "__main__":
    main()
