"""A campaign of 1,000,000 samples on a Dask LocalCluster, streamed to Parquet partitions, client memory measured.

Run:  python benchmarks/million_campaign.py [--samples 1000000] [--workers 2] [--chunk-size 256] [--out DIR]

The scenario is a one-link open-loop hover of 5 steps of 1 ms (a swing angle and the payload mass drawn), so the
run is dominated by the campaign machinery: drawing, validating and building each sample's scenario, Dask's
per-task cost, shipping the results, writing the partitions. The per-sample cost of the simulation alone (the
worker's ``run_chunk``, in this process) is measured first and printed. Then the campaign runs on a LocalCluster of
``--workers`` processes with one thread each, streamed (``stream=True``). Printed: samples/s, the client's
peak resident memory (VmHWM of this process only, which also hosts the LocalCluster's scheduler; the workers are
other processes) and its RSS at each tenth of the campaign, the partitions written, and a check that every sample
has exactly one row. Not part of CI.
"""

from __future__ import annotations

import argparse
import copy
import sys
import tempfile
import time
from pathlib import Path

SCENARIO = """
[vehicle]
mass = 0.791
inertia = [0.56e-2, 0.56e-2, 1.05e-2]
[cable]
link_masses = [0.036]
link_lengths = [0.7]
[controller]
kind = "open_loop"
moment = [0.0, 0.0, 0.0]
[simulation]
duration = 0.005
step = 1e-3
output_interval = 1e-3
[montecarlo.parameters]
"initial.swing_angle_deg" = { dist = "uniform", low = 0.0, high = 30.0 }
"cable.link_masses" = { dist = "normal", mean = 0.036, std = 0.005, clip = [0.01, 0.1] }
"""


def _vm(field: str) -> float:
    """A VmXXX line of /proc/self/status, MB (NaN off Linux)."""
    try:
        with open("/proc/self/status") as fh:
            return next(int(line.split()[1]) for line in fh if line.startswith(field + ":")) / 1024.0
    except (OSError, StopIteration):
        return float("nan")


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--samples", type=int, default=1_000_000)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--chunk-size", type=int, default=None, help="samples per task (default: the campaign's)")
    ap.add_argument("--out", default=None, help="output folder (default: a temporary one)")
    args = ap.parse_args(argv)

    import tomllib

    import pyarrow.parquet as pq

    from cablequad.scenario import scenario_from_dict
    from cablequad.studies.campaigns import draw_samples, parse_montecarlo, run_campaign
    from cablequad.studies.campaigns.worker import run_chunk
    scenario = scenario_from_dict(tomllib.loads(SCENARIO))
    spec = parse_montecarlo(scenario)
    tolerances = (spec.position_tolerance, spec.deflection_tolerance_deg)
    drawn = draw_samples(spec, scenario, 600, seed=1)
    items = list(enumerate(drawn.overrides))
    run_chunk(copy.deepcopy(scenario.raw), tolerances, None, items[:100])  # compiled and cached
    t0 = time.perf_counter()
    run_chunk(copy.deepcopy(scenario.raw), tolerances, None, items[100:])
    per_sample = (time.perf_counter() - t0) / 500
    print(f"per-sample cost of run_chunk alone (one process): {1e3 * per_sample:.3f} ms "
          f"(at most {args.workers / per_sample:,.0f} samples/s on {args.workers} workers)")
    rss0 = _vm("VmRSS")
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(args.out or Path(tmp) / "mc")
        tenths: list = []  # the client's RSS (MB) as each tenth of the campaign finishes: flat when bounded

        def sample_rss(done, total):
            if done >= (len(tenths) + 1) * total / 10:
                tenths.append(_vm("VmRSS"))

        t0 = time.perf_counter()
        r = run_campaign(scenario, args.samples, seed=1, workers=args.workers, engine="dask",
                         chunk_size=args.chunk_size, out_dir=out, stream=True, on_chunk=sample_rss)
        wall = time.perf_counter() - t0
        s = r.summary
        rows = sum(pq.read_metadata(p).num_rows for p in r.partitions)
        sample = r.column("sample")
        complete = rows == args.samples == s["samples_finished"] and bool((sample == range(args.samples)).all())
        print(f"{s['samples_finished']:,} samples in {wall:.1f} s: {args.samples / wall:,.0f} samples/s "
              f"({s['trajectories_per_minute']:,.0f} trajectories/min), chunk {s['chunk_size']}, window "
              f"{s['window']} tasks, at most {s['max_samples_in_flight']} samples in flight")
        print(f"client peak RSS (VmHWM, this process incl. the scheduler): {_vm('VmHWM'):.0f} MB "
              f"(RSS {rss0:.0f} MB before the campaign)")
        print("client RSS at each tenth of the campaign (MB): " + " ".join(f"{m:.0f}" for m in tenths))
        size = sum(p.stat().st_size for p in r.partitions) / 1e6
        print(f"{len(r.partitions)} partitions, {size:.1f} MB, in {out / 'samples'}; every sample once: "
              f"{'yes' if complete else 'NO'}; terminations {s['terminations']}")
    return 0 if complete else 1


if __name__ == "__main__":
    sys.exit(main())
