"""The batched engine against the per-trajectory path, side by side in one run; and its memory per trajectory.

Run:  python benchmarks/batch_engine.py [--samples 32] [--workers 2] [--duration 10] [--chunk-size K] [--repeat R]
                                        [--memory-lanes 10000] [--memory-duration 10] [--memory-output 0.1]
                                        [--buffer-lanes 500] [--skip inprocess campaign blocks buffers memory]

1. In one process: ``--samples`` flights of the paper's closed loop (``scenarios/montecarlo_swing.toml``, random
   swings, masses and disturbances, ``--duration`` s at the 1 ms step) run one at a time by
   :func:`cablequad.run` (today's per-trajectory path) and as the lanes of one
   :func:`cablequad.run_batch` with 1 and 2 threads; the trajectories are compared bit for bit, and the rates
   printed with their ratios.
2. The campaign: the same samples through :func:`cablequad.run_campaign` on ``--workers`` local processes, each
   sample alone (``batch_size = 1``, today's path) and batched (the samples of a task as the lanes of one loop),
   in tasks of ``--chunk-size`` samples (0: the campaign's default, as the CLI), best of ``--repeat`` runs each,
   alternating; the rows are compared (wall time aside) and the throughputs printed with their ratio.
3. Blocks: the compiled structure-of-arrays closed loop alone (one thread) on full blocks of 64 to 256 lanes that
   all complete 2 s, microseconds a lane-step (the block width's cost; best of three).
4. Buffers: a batch's samples buffer (``--buffer-lanes`` lanes of the 10 s loop recorded every 10 ms) allocated
   and filled in a fresh process, as :meth:`~cablequad.simulation.samples.Samples.empty` allocates it (anonymous
   memory maps) and as NumPy's own arrays (``np.full`` and ``np.zeros``, which NumPy advises the kernel to back
   with transparent huge pages), alternately, ``--repeat`` times each (at least 5): the fastest and slowest.
5. Memory: a batch of ``--memory-lanes`` lanes of the same closed loop (``--memory-duration`` s, a sample every
   ``--memory-output`` s) in a fresh process; its peak resident memory (VmHWM) against the interpreter's before
   the batch, per lane, and :func:`cablequad.simulation.lane_nbytes`'s count.

Printed as Markdown tables. Not part of CI (minutes at the default sizes).
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCENARIO = ROOT / "scenarios" / "montecarlo_swing.toml"
FIELDS = ("x", "v", "R", "Omega", "q", "omega", "f", "M", "z", "work", "tension")


def scenarios(count: int, duration: float, seed: int = 1) -> list:
    """The samples among the first ``count`` of the campaign scenario whose controller exists, as scenarios (a
    drawn mass can make the gains' closed loop not Hurwitz: its integral term has no Lyapunov matrix, and the
    sample is an ``error`` row of the campaign)."""
    from cablequad.errors import ScenarioError
    from cablequad.scenario import load_scenario
    from cablequad.simulation import compile_controller
    from cablequad.simulation.kinds import Horizon
    from cablequad.studies.campaigns import draw_samples, parse_montecarlo

    sc = load_scenario(SCENARIO).with_overrides(**{"simulation.duration": duration})
    drawn = draw_samples(parse_montecarlo(sc), sc, count, seed)
    out = []
    for ov in drawn.overrides:
        s = sc.with_overrides(**ov)
        try:
            compile_controller(s.controller, s.params, Horizon(duration=duration, step=s.simulation.step))
        except ScenarioError:
            continue
        out.append(s)
    return out


def in_process(count: int, duration: float) -> list:
    """Rows ``(path, trajectories/s, ratio)`` of the per-trajectory path and the batch with 1 and 2 threads."""
    import cablequad

    scs = scenarios(count, duration)
    count = len(scs)
    sim = scs[0].simulation
    timing = dict(duration=sim.duration, step=sim.step, output_interval=sim.output_interval)
    lanes = ([s.params for s in scs], [s.initial for s in scs], [s.controller for s in scs])
    for threads in (1, 2):  # compiled (or loaded from the cache) before timing
        cablequad.run_batch(*lanes, duration=0.01, threads=threads)
    cablequad.run(scs[0].params, scs[0].initial, scs[0].controller, duration=0.01)
    t0 = time.perf_counter()
    alone = [cablequad.run(s.params, s.initial, s.controller, **timing) for s in scs]
    t_alone = time.perf_counter() - t0
    rows = [("one at a time (`run`)", count / t_alone, 1.0)]
    for threads in (1, 2):
        t0 = time.perf_counter()
        batch = cablequad.run_batch(*lanes, threads=threads, **timing)
        t = time.perf_counter() - t0
        for a, b in zip(alone, batch):
            assert all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True) for f in FIELDS)
        rows.append((f"`run_batch`, {threads} thread{'s' if threads > 1 else ''}", count / t, t_alone / t))
    return rows


def campaign(count: int, duration: float, workers: int, chunk: int | None = None, repeat: int = 1) -> list:
    """Rows ``(path, trajectories/s, ratio)`` of the campaign run each sample alone and batched, in tasks of
    ``chunk`` samples (default: ``count / workers``; 0: the campaign's own default, as the CLI), the best of
    ``repeat`` runs of each, the two paths alternating."""
    from cablequad.scenario import load_scenario
    from cablequad.studies.campaigns import run_campaign

    sc = load_scenario(SCENARIO).with_overrides(**{"simulation.duration": duration})
    chunk = max(1, count // workers) if chunk is None else (chunk or None)
    paths = (("each sample alone (`batch_size = 1`)", 1), ("batched (a task's samples as lanes)", None))
    results: list = [None, None]
    best = [float("inf"), float("inf")]
    for _ in range(repeat):
        for k, (_, size) in enumerate(paths):
            t0 = time.perf_counter()
            results[k] = run_campaign(sc, count, seed=1, workers=workers, chunk_size=chunk, batch_size=size)
            best[k] = min(best[k], time.perf_counter() - t0)
    rows = [(label, count / t, None) for (label, _), t in zip(paths, best)]
    same = [{k: v for k, v in r.items() if k != "wall_time_s"} for r in results[0].rows]
    assert json.dumps(same, default=str) == json.dumps(
        [{k: v for k, v in r.items() if k != "wall_time_s"} for r in results[1].rows], default=str)
    base = rows[0][1]
    return [(label, rate, rate / base) for label, rate, _ in rows]


def block_widths(widths=(64, 128, 192, 256), duration: float = 2.0, repeat: int = 3) -> list:
    """Rows ``(lanes, us a lane-step)``: the compiled SoA closed loop alone (one thread) on full blocks, lanes
    that all complete ``duration`` s (so that no block shrinks), best of ``repeat``."""
    import cablequad
    import cablequad.control._soa_geometric as sg

    scs = scenarios(3 * max(widths), duration)
    sim = scs[0].simulation
    timing = dict(duration=duration, step=sim.step, output_interval=sim.output_interval)
    probe = cablequad.run_batch([s.params for s in scs], [s.initial for s in scs], [s.controller for s in scs],
                                **timing)
    full = [s for s, t in zip(scs, probe) if t.termination.value == "completed"]
    assert len(full) >= max(widths), "too few completing samples: raise the draw"
    spent = [0.0]
    compiled = sg._RUNS[False]

    def timed(*a):
        t0 = time.perf_counter()
        compiled(*a)
        spent[0] += time.perf_counter() - t0

    sg._RUNS[False] = timed
    best: dict = {}
    try:
        for _ in range(repeat):
            for B in widths:
                group, spent[0] = full[:B], 0.0
                cablequad.run_batch([s.params for s in group], [s.initial for s in group],
                                    [s.controller for s in group], threads=1, **timing)
                steps = B * round(duration / sim.step)
                best[B] = min(best.get(B, float("inf")), spent[0] / steps * 1e6)
    finally:
        sg._RUNS[False] = compiled
    return [(B, best[B]) for B in widths]


#: ``(N, n, nz)`` of the buffer table's lanes: the 10 s loop recorded every 10 ms, n = 5, six integral states.
BUFFER_SHAPE = (1001, 5, 6)
_BUFFER_CHILD = """
import sys, time
import numpy as np
from cablequad.simulation.samples import Samples
B, mapped, shape = int(sys.argv[1]), sys.argv[2] == "mapped", [int(a) for a in sys.argv[3:]]
t0 = time.perf_counter()
if mapped:
    buf = Samples.empty(*shape, lanes=(B,))
else:  # the same arrays as NumPy allocates them
    one = Samples.empty(*shape)
    buf = [np.zeros((B, *a.shape)) if not np.isnan(a).any() else np.full((B, *a.shape), np.nan) for a in one]
print(time.perf_counter() - t0)
"""


def buffers(lanes: int, repeat: int) -> list:
    """Rows ``(allocation, fastest s, slowest s)`` of a batch buffer of ``lanes`` lanes, each allocated and filled
    in a fresh process, the two ways alternating (the figures vary with the memory's state: each is a new
    process's first use of that much memory, as in a campaign's worker)."""
    times: dict = {"mapped": [], "numpy": []}
    for _ in range(max(repeat, 5)):
        for how in times:
            out = subprocess.run([sys.executable, "-c", _BUFFER_CHILD, str(lanes), how, *map(str, BUFFER_SHAPE)],
                                 capture_output=True, text=True, check=True)
            times[how].append(float(out.stdout.strip().splitlines()[-1]))
    return [(how, min(t), max(t)) for how, t in times.items()]


def memory_child(lanes: int, duration: float, output: float) -> None:
    """In the child process: run the batch and print its memory figures as JSON."""
    import cablequad
    from cablequad.simulation import lane_nbytes

    scs = scenarios(min(lanes, 64), duration)
    scs = [scs[b % len(scs)] for b in range(lanes)]
    sim = scs[0].simulation
    cablequad.run_batch(scs[0].params, scs[0].initial, scs[0].controller, duration=0.01, threads=2)
    before = _vm("VmRSS")
    t0 = time.perf_counter()
    trajs = cablequad.run_batch([s.params for s in scs], [s.initial for s in scs], [s.controller for s in scs],
                                duration=duration, step=sim.step, output_interval=output, threads=2)
    wall = time.perf_counter() - t0
    from cablequad.model.dynamics.fast import pack_for_run
    from cablequad.simulation import compile_controller
    from cablequad.simulation.kinds import Horizon

    ctrl = compile_controller(scs[0].controller, scs[0].params, Horizon(duration=duration, step=sim.step))
    counted = lane_nbytes(round(duration / output) + 1, scs[0].params.n, ctrl.nz, pack_for_run(scs[0].params, sim.step,
                                                                                  round(duration / sim.step)).size,
                          np.asarray(ctrl.cp).size, ctrl.workspace)
    samples = round(duration / output) + 1  # recorded by a lane that completes; every lane's buffer has them
    print(json.dumps({"lanes": len(trajs), "samples": samples, "peak_mb": _vm("VmHWM") / 1024,
                      "before_mb": before / 1024, "counted_kb": counted / 1024, "wall_s": wall}))


def _vm(key: str) -> float:
    with open("/proc/self/status") as fh:
        return float(next(line.split()[1] for line in fh if line.startswith(key + ":")))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=32)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--duration", type=float, default=10.0, help="each flight (s)")
    ap.add_argument("--memory-lanes", type=int, default=10_000)
    ap.add_argument("--memory-duration", type=float, default=10.0)
    ap.add_argument("--memory-output", type=float, default=0.1, help="sample spacing of the memory batch (s)")
    ap.add_argument("--buffer-lanes", type=int, default=500, help="buffers: lanes of the buffer")
    ap.add_argument("--chunk-size", type=int, default=None,
                    help="campaign: samples a task (default samples / workers; 0: the campaign's default, as the CLI)")
    ap.add_argument("--repeat", type=int, default=1, help="campaign: best of this many runs of each path")
    ap.add_argument("--skip", nargs="*", default=[], choices=["inprocess", "campaign", "blocks", "buffers", "memory"])
    ap.add_argument("--memory-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.memory_child:
        memory_child(args.memory_lanes, args.memory_duration, args.memory_output)
        return 0
    print(f"machine: {os.cpu_count()} CPUs, load {os.getloadavg()[0]:.2f}; the paper's closed loop, n = 5, "
          f"{args.duration:g} s at 1 ms, {args.samples} samples\n")
    if "inprocess" not in args.skip:
        print("| path (one process) | trajectories/s | ratio |\n| --- | --- | --- |")
        for label, rate, ratio in in_process(args.samples, args.duration):
            print(f"| {label} | {rate:.2f} | {ratio:.2f} |")
        print()
    if "campaign" not in args.skip:
        print(f"| campaign path ({args.workers} workers) | trajectories/s | ratio |\n| --- | --- | --- |")
        for label, rate, ratio in campaign(args.samples, args.duration, args.workers, args.chunk_size, args.repeat):
            print(f"| {label} | {rate:.2f} | {ratio:.2f} |")
        print()
    if "blocks" not in args.skip:
        print("| full block (lanes) | SoA closed loop, µs a lane-step |\n| --- | --- |")
        for B, us in block_widths():
            print(f"| {B} | {us:.3f} |")
        print()
    if "buffers" not in args.skip:
        from cablequad.simulation.samples import Samples

        mb = args.buffer_lanes * Samples.nbytes(*BUFFER_SHAPE) / 2 ** 20
        print(f"| samples buffer, {args.buffer_lanes} lanes ({mb:.0f} MB), fresh process | fastest | slowest |\n"
              "| --- | --- | --- |")
        for how, fast, slow in buffers(args.buffer_lanes, args.repeat):
            label = "memory maps (`Samples.empty`)" if how == "mapped" else "NumPy's arrays (huge pages advised)"
            print(f"| {label} | {fast * 1e3:.0f} ms | {slow * 1e3:.0f} ms |")
        print()
    if "memory" not in args.skip:
        out = subprocess.run([sys.executable, __file__, "--memory-child", "--memory-lanes", str(args.memory_lanes),
                              "--memory-duration", str(args.memory_duration), "--memory-output",
                              str(args.memory_output)], capture_output=True, text=True, check=True)
        m = json.loads(out.stdout.strip().splitlines()[-1])
        per_lane = (m["peak_mb"] - m["before_mb"]) * 1024 / m["lanes"]
        print("| batch | samples/lane | peak RSS | growth per lane | lane_nbytes | wall |\n"
              "| --- | --- | --- | --- | --- | --- |")
        print(f"| {m['lanes']} lanes x {args.memory_duration:g} s | {m['samples']} | {m['peak_mb']:.0f} MB | "
              f"{per_lane:.1f} kB | {m['counted_kb']:.1f} kB | {m['wall_s']:.0f} s |")
    return 0


if __name__ == "__main__":
    sys.exit(main())
