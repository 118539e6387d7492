"""Soak test of a Monte Carlo campaign: 10,000 samples with the memory of every process measured and bounded.

Run:  python benchmarks/soak_campaign.py [--samples 10000] [--workers N] [--duration S] [--kill-worker K]
                                         [--budget-mb 400] [--out DIR]

The campaign is scenarios/montecarlo_swing.toml (10 s closed-loop flights of the paper's example; ``--duration``
shortens them for a quick try). While it runs, the resident memory (VmRSS, /proc) of the parent and of each worker
process is sampled after every finished chunk; ``--kill-worker K`` kills one worker with SIGKILL after K samples,
to soak the retry path too. Printed: throughput, the samples that failed, the largest RSS of the parent and of any
worker, and the parent's growth from the first tenth of the campaign to its end (the bound on a leak: the rows it
keeps are about a kilobyte each). Exit status 1 when a bound is broken: a process above ``--budget-mb``, parent
growth above ``GROWTH_MB_PER_10K`` per 10,000 samples, or a sample missing from the table. Not part of CI.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import sys
import tempfile
import time

GROWTH_MB_PER_10K = 50.0  # the parent keeps ~1 kB per row; 50 MB per 10,000 rows is 5x that, a leak beyond it


def _rss_mb(pid: int) -> float:
    try:
        with open(f"/proc/{pid}/status") as fh:
            return next(int(line.split()[1]) for line in fh if line.startswith("VmRSS:")) / 1024.0
    except (OSError, StopIteration):  # gone, or not Linux
        return float("nan")


def _children(pid: int) -> list:
    out = []
    for d in os.listdir("/proc") if os.path.isdir("/proc") else []:
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    if int(fh.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(d))
            except OSError:
                pass
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=10_000)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--duration", type=float, default=None, help="shorten each flight (s)")
    ap.add_argument("--kill-worker", type=int, default=None, metavar="K", help="SIGKILL a worker after K samples")
    ap.add_argument("--budget-mb", type=float, default=400.0, help="largest RSS allowed for any one process (MB)")
    ap.add_argument("--out", default=None, help="output folder (default: a temporary one)")
    args = ap.parse_args(argv)

    from cablequad.scenario import load_scenario
    from cablequad.studies.campaigns import run_campaign

    sc = load_scenario(os.path.join(os.path.dirname(__file__), "..", "scenarios", "montecarlo_swing.toml"))
    if args.duration is not None:
        sc = sc.with_overrides(**{"simulation.duration": args.duration})
    me = os.getpid()
    peak = {"parent": 0.0, "worker": 0.0}
    early = [None]
    killed = []

    def sample(done, total):
        parent = _rss_mb(me)
        peak["parent"] = max(peak["parent"], parent)
        workers = _children(me)
        for w in workers:
            rss = _rss_mb(w)
            if not math.isnan(rss):  # NaN: the worker ended meanwhile
                peak["worker"] = max(peak["worker"], rss)
        if early[0] is None and done >= total // 10:
            early[0] = parent
        if args.kill_worker is not None and not killed and done >= args.kill_worker and workers:
            killed.append(workers[0])
            os.kill(workers[0], signal.SIGKILL)

    with tempfile.TemporaryDirectory() as tmp:
        out = args.out or os.path.join(tmp, "soak")
        t0 = time.perf_counter()
        r = run_campaign(sc, args.samples, 0, workers=args.workers, out_dir=out, on_chunk=sample)
        wall = time.perf_counter() - t0
        s = r.summary
        growth = peak["parent"] - (early[0] if early[0] is not None else peak["parent"])
        allowed_growth = GROWTH_MB_PER_10K * args.samples / 10_000
        complete = [row["sample"] for row in r.rows] == list(range(args.samples))
        print(f"samples            {s['samples_finished']}/{args.samples} ({'all rows' if complete else 'MISSING'})"
              f", {s['samples_failed']} failed, terminations {s['terminations']}")
        print(f"wall time          {wall:.1f} s on {s['workers']} workers: {60 * args.samples / wall:.0f} "
              "trajectories/min")
        print(f"worker killed      {killed[0] if killed else '-'}")
        print(f"peak RSS parent    {peak['parent']:.0f} MB (budget {args.budget_mb:.0f})")
        print(f"peak RSS worker    {peak['worker']:.0f} MB (budget {args.budget_mb:.0f})")
        print(f"parent growth      {growth:.1f} MB from 10 % to the end (bound {allowed_growth:.0f} MB)")
        ok = (complete and max(peak.values()) <= args.budget_mb and growth <= allowed_growth)
        print("PASS" if ok else "FAIL")
        return 0 if ok else 1


if __name__ == "__main__":
    sys.exit(main())
