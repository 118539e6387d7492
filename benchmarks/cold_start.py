"""Cold start: ``cablequad paper`` in a fresh process with an empty compiled-code cache, then with it warm.

Run:  python benchmarks/cold_start.py [--warm-runs N] [--target S]

"Fresh machine" here means an empty cache folder: ``CABLEQUAD_CACHE_DIR`` points at a new temporary folder
(``NUMBA_CACHE_DIR`` is removed from the children's environment, so nothing else is reused either), so the first
run compiles every compiled function the command needs and the next runs load them. Python's own bytecode
(``__pycache__``) is kept, as an installation writes it. Printed: the import time of ``cablequad.cli`` (fresh
process, warm cache), the wall time of the cold run and of each warm run, the ratio cold / warm (best warm run),
and whether the cold run meets the target (default 20 s).
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

TARGET_S = 20.0
IMPORT_PROBE = "import time; t0 = time.perf_counter(); import cablequad.cli; print(time.perf_counter() - t0)"


def _env(cache: str) -> dict:
    env = {k: v for k, v in os.environ.items() if k != "NUMBA_CACHE_DIR"}
    env["CABLEQUAD_CACHE_DIR"] = cache
    return env


def _paper(out: str, env: dict) -> float:
    """Wall time (s) of ``python -m cablequad.cli paper --out OUT`` in a fresh process."""
    t0 = time.perf_counter()
    r = subprocess.run([sys.executable, "-m", "cablequad.cli", "paper", "--out", out, "--no-progress"], env=env,
                       capture_output=True, text=True)
    wall = time.perf_counter() - t0
    if r.returncode != 0:
        raise RuntimeError(f"cablequad paper failed ({r.returncode}): {r.stderr.strip()}")
    return wall


def measure(warm_runs: int = 1) -> dict:
    """``{"cold_s", "warm_s" (list), "import_s"}`` measured in fresh processes on an empty, then warm, cache."""
    with tempfile.TemporaryDirectory(prefix="cablequad-cold-") as tmp:
        env = _env(os.path.join(tmp, "cache"))
        cold = _paper(os.path.join(tmp, "cold"), env)
        warm = [_paper(os.path.join(tmp, f"warm{k}"), env) for k in range(warm_runs)]
        probe = subprocess.run([sys.executable, "-c", IMPORT_PROBE], env=env, capture_output=True, text=True,
                               check=True)
    return {"cold_s": cold, "warm_s": warm, "import_s": float(probe.stdout.strip().splitlines()[-1])}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--warm-runs", type=int, default=2, help="runs with the warm cache (default 2)")
    ap.add_argument("--target", type=float, default=TARGET_S, help=f"target for the cold run, s (default {TARGET_S:g})")
    args = ap.parse_args(argv)
    m = measure(max(1, args.warm_runs))
    warm = min(m["warm_s"])
    print(f"{time.strftime('%Y-%m-%d %H:%M:%S')}, {os.cpu_count()} cores, Python {sys.version.split()[0]}")
    print(f"import cablequad.cli (fresh process)  {m['import_s']:6.2f} s")
    print(f"cablequad paper, empty cache (cold)   {m['cold_s']:6.2f} s")
    print(f"cablequad paper, warm cache           {', '.join(f'{w:.2f}' for w in m['warm_s'])} s")
    print(f"cold / warm (best warm run)           {m['cold_s'] / warm:6.2f}")
    met = m["cold_s"] <= args.target
    print(f"target: cold run <= {args.target:g} s: {'met' if met else 'missed'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
