"""All performance targets in one table, each measured in this process (ratios against a reference run here).

Run:  python benchmarks/run.py [--quick]

Rows (targets of the performance issue):
1. steps/s against MuJoCo's RK4 on the same chain (free body, ball joints, point masses), open loop, h = 1e-3,
   n = 5 and n = 50 (targets: >= 1x and >= 10x);
2. cost per step from n = 20 to n = 200 (target: grows <= 13x; the fitted exponent is printed);
3. the paper's 10 s example under the full geometric controller: simulated / wall time (target >= 500x) and the
   first-call compilation in a fresh process with an empty cache, and with the cache (target <= 10 s); the tracking
   closed loop of the same chain on scenarios/track_figure8.toml (target >= 100x, the loop alone; also with the
   feed-forward table, and as a ratio to the set-point loop);
4. peak memory of a 10-minute flight at 1 kHz with output every 10 ms (target < 200 MB), in a fresh process;
5. Monte Carlo throughput: 10 s closed-loop trajectories of the paper's example (scenarios/montecarlo_swing.toml:
   random swing angle, payload mass and disturbance) per minute on all local cores (target >= 2000 on 2 cores),
   wall time of the whole campaign including the worker processes' start;
6. ``cablequad paper`` in a fresh process with an empty cache, and again with it warm (target <= 20 s on 2 cores;
   benchmarks/cold_start.py).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import textwrap
import time

import numpy as np

sys.path.insert(0, os.path.dirname(__file__))
from cold_start import TARGET_S, measure  # noqa: E402
from steps_per_second import chain, ours, theirs  # noqa: E402


def _fresh_process(code: str, cache_dir: str) -> float:
    env = {**os.environ, "CABLEQUAD_CACHE_DIR": cache_dir}
    t0 = time.perf_counter()
    subprocess.run([sys.executable, "-c", code], check=True, env=env, capture_output=True)
    return time.perf_counter() - t0


# Peak resident memory of the measuring process itself, in MB. Linux's VmHWM belongs to the process image, so it
# starts afresh at exec; getrusage's ru_maxrss would carry over the parent's size from the fork.
_PEAK_RSS = textwrap.dedent("""
    import resource
    try:
        with open("/proc/self/status") as fh:
            print(next(int(line.split()[1]) for line in fh if line.startswith("VmHWM:")) / 1024.0)
    except OSError:  # not Linux
        print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0)
    """)


def _floor_rss() -> float:
    """Peak RSS (MB) of a process with NumPy and Numba (which imports SciPy) that loads one cached compiled
    function, as the flight loads its loop from the cache: the floor under the flight's figure."""
    with tempfile.TemporaryDirectory() as tmp:
        with open(os.path.join(tmp, "floor_probe.py"), "w") as fh:
            fh.write("from numba import njit\n\n@njit(cache=True)\ndef f(x):\n    return x + 1.0\n")
        probe = f"import floor_probe; floor_probe.f(1.0)\n{_PEAK_RSS}"
        env = {**os.environ, "PYTHONPATH": tmp, "NUMBA_CACHE_DIR": tmp}
        for _ in range(2):  # the first run compiles and caches
            out = subprocess.run([sys.executable, "-c", probe], check=True, capture_output=True, text=True, env=env)
    return float(out.stdout.strip())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="fewer steps and repeats")
    args = ap.parse_args(argv)
    steps, repeat = (5000, 2) if args.quick else (20000, 3)
    rows = []

    for n, target in ((5, 1.0), (50, 10.0)):
        p, s0 = chain(n)
        a, b = ours(p, s0, steps, 1e-3, repeat), theirs(p, s0, steps, 1e-3, repeat)
        ratio = a / b if b else float("nan")
        rows.append((f"steps/s vs MuJoCo, n = {n}", f"{a:,.0f} vs {b:,.0f}" if b else f"{a:,.0f}",
                     f"{ratio:.1f}x", f">= {target:g}x", ratio >= target))

    ns = np.array([20, 50, 100, 200])
    cost = np.array([1.0 / ours(*chain(int(n)), max(2000, steps // 4), 1e-3, repeat) for n in ns])
    growth = cost[-1] / cost[0]
    expo = np.polyfit(np.log(ns), np.log(cost), 1)[0]
    rows.append(("cost/step growth n = 20 -> 200", f"exponent {expo:.2f}", f"{growth:.1f}x", "<= 13x",
                 growth <= 13))

    from cablequad import load_scenario, simulate
    from cablequad.studies.paper import paper_scenario_path

    sc = load_scenario(paper_scenario_path())
    simulate(sc)
    t0 = time.perf_counter()
    for _ in range(repeat):
        simulate(sc)
    rt = sc.simulation.duration / ((time.perf_counter() - t0) / repeat)
    rows.append(("paper example, geometric controller", "10 s simulated", f"{rt:.0f}x real time", ">= 500x",
                 rt >= 500))
    # Tracking: the paper's chain on the shipped figure-8 (feed-forward from the flat map, h = 1 ms), 10 s. The loop
    # alone (the trajectory's wall time) against the target; with the feed-forward table built before it.
    track = load_scenario(os.path.join(os.path.dirname(__file__), "..", "scenarios", "track_figure8.toml"))
    track = track.with_overrides(**{"simulation.duration": 10.0})
    simulate(track)
    loops, totals = [], []
    from cablequad.control import tracking

    for _ in range(repeat):
        tracking._LAST_TABLE.clear()  # build the table each time (a load-then-run reuses the load's)
        t0 = time.perf_counter()
        tr = simulate(track)
        totals.append(time.perf_counter() - t0)
        loops.append(tr.wall_time)
    rt_loop = track.simulation.duration / (sum(loops) / repeat)
    rt_total = track.simulation.duration / (sum(totals) / repeat)
    rows.append(("tracking figure-8, paper chain, geometric + feed-forward", "10 s, loop only",
                 f"{rt_loop:.0f}x real time", ">= 100x", rt_loop >= 100))
    rows.append(("  the same with the feed-forward table built", f"{rt_loop / rt:.2f}x the set-point loop",
                 f"{rt_total:.0f}x real time", "", None))
    code = textwrap.dedent(f"""
        from cablequad import load_scenario, simulate
        sc = load_scenario({str(paper_scenario_path())!r}).with_overrides(**{{"simulation.duration": 0.01}})
        simulate(sc)""")
    with tempfile.TemporaryDirectory() as cache:
        cold = _fresh_process(code, cache)
        warm = _fresh_process(code, cache)
    rows.append(("first call, fresh process, empty cache", "import + compile + 0.01 s run", f"{cold:.1f} s",
                 "<= 10 s", cold <= 10))
    rows.append(("first call, fresh process, cached", "import + load + 0.01 s run", f"{warm:.1f} s", "", None))

    code = textwrap.dedent(f"""
        from cablequad import load_scenario, simulate
        sc = load_scenario({str(paper_scenario_path())!r}).with_overrides(
            **{{"simulation.duration": 600.0, "simulation.output_interval": 0.01}})
        tr = simulate(sc)
        """) + _PEAK_RSS
    # Warm the compiled-code cache in one process first: compilation's own memory is not the flight's.
    subprocess.run([sys.executable, "-c", code.replace("600.0", "0.01")], check=True, capture_output=True)
    out = subprocess.run([sys.executable, "-c", code], check=True, capture_output=True, text=True)
    mem = float(out.stdout.strip().splitlines()[-1])
    rows.append(("10 min at 1 kHz, output 10 ms", "peak RSS of the process", f"{mem:.0f} MB", "< 200 MB",
                 mem < 200))
    rows.append(("  floor: numpy + numba, one cached function", "peak RSS of the process", f"{_floor_rss():.0f} MB",
                 "", None))

    from cablequad.studies.campaigns import run_campaign

    mc = load_scenario(os.path.join(os.path.dirname(__file__), "..", "scenarios", "montecarlo_swing.toml"))
    workers = os.cpu_count() or 1
    res = run_campaign(mc, 200 if args.quick else 600, 0, workers=workers)
    per_min = res.summary["trajectories_per_minute"]
    rows.append((f"Monte Carlo, {workers} local workers", f"{res.summary['samples_finished']} samples of 10 s",
                 f"{per_min:.0f} per minute", ">= 2000", per_min >= 2000))

    paper = measure(warm_runs=1)
    rows.append(("cablequad paper, fresh process, empty cache", f"import {paper['import_s']:.1f} s",
                 f"{paper['cold_s']:.1f} s", f"<= {TARGET_S:g} s", paper["cold_s"] <= TARGET_S))
    rows.append(("cablequad paper, fresh process, cached", "", f"{paper['warm_s'][0]:.1f} s", "", None))

    w = [max(len(str(r[i])) for r in rows) for i in range(4)]
    print(f"{'measure':<{w[0]}}  {'detail':<{w[1]}}  {'value':>{w[2]}}  {'target':<{w[3]}}  met")
    for r in rows:
        met = "" if r[4] is None else "yes" if r[4] else "NO"
        print(f"{r[0]:<{w[0]}}  {r[1]:<{w[1]}}  {r[2]:>{w[2]}}  {r[3]:<{w[3]}}  {met}")


if __name__ == "__main__":
    main()
