"""Lane-steps per second of B drag-free plants under held inputs: the scalar lane loop vs the SoA advance.

Run:  python benchmarks/batch_soa.py [--n 1 5 20] [--batch 1 8 64 512 4096] [--lane-steps N] [--repeat K]
      python benchmarks/batch_soa.py --count-flops   (the floating-point operations of one step, then exits)
      python benchmarks/batch_soa.py --closed-loop [--batch 1 4 8 16 64 128 256] [--duration 2] [--repeat K]
      (the paper's closed loop through ``run_batch``, one thread: the lanes' scalar loop vs the SoA closed loop)

(a) ``scalar``: one compiled loop ``for b in range(B)`` calling the stepping simulator's held advance
(:func:`cablequad.simulation.stepper.advance_for`: ``rkmk4_step`` with the open-loop kind, its backup and
non-finite check) for ``k`` steps on lane b's own flat state (array of structures) and packed model;
(b) ``soa``: :func:`cablequad.simulation.soa.advance_held` on the same lanes in structure-of-arrays layout.
Both run in this process, alternately, ``--repeat`` times after a warm-up; each figure is the best run. Every lane
is the paper's vehicle with an n-link 1 m cable of 0.5 kg, its masses and lengths varied by up to 10 % per lane,
released from a bent shape. The lanes of (a) and (b) end bit for bit equal (checked).

Floating-point rate: the operations of one scalar step are counted exactly by running ``rkmk4_step`` as plain
Python (``NUMBA_DISABLE_JIT=1``) on numbers that count their own additions, multiplications, divisions and square
roots (``--count-flops``, in a subprocess); the SoA step does the same operations per lane (it is bit-for-bit the
same arithmetic) plus ``ny`` for its non-finite check. GFLOP/s = lane-steps/s x flops per step. The machine's peak:
2 cores x 2.6 GHz (the clock of ``/proc/cpuinfo``; turbo unknown in this VM) x 2 vector ports x 8 float64 lanes
(AVX-512) x 2 (fused multiply-add) = 166 GFLOP/s; the code has no fused multiply-adds (contracting them would
change the rounding, and the results must equal the scalar path's), so its own ceiling is half that, 83 GFLOP/s,
and 41.6 GFLOP/s at the 256-bit width LLVM chooses for this CPU (it prefers ymm on AVX-512 parts), 20.8 per core.
The loops are single-threaded: one core.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import time

import numpy as np
from numba import njit

from cablequad.model.dynamics.fast import pack_params
from cablequad.model.params import Params
from cablequad.model.state import LINKS_START, State
from cablequad.simulation.integrators import make_workspace
from cablequad.simulation.soa import advance_held, stack_params
from cablequad.simulation.stepper import advance_for

H = 1e-3
CORES, CLOCK_GHZ, PORTS, WIDTH = 2, 2.6, 2, 8
PEAK_FMA = CORES * CLOCK_GHZ * PORTS * WIDTH * 2  # GFLOP/s
_ADVANCE = advance_for()


@njit(cache=True)
def scalar_lanes(k, h, Ys, Ws, Ps, cps, n, backup, ws):
    """(a): each lane's ``k`` held steps by the scalar advance, one lane after the other."""
    z = np.zeros(0)
    for b in range(Ys.shape[0]):
        _ADVANCE(k, 0.0, h, Ys[b], Ws[b:b + 1], Ps[b], n, cps[b], z, backup, ws)


def lanes(n: int, B: int, rng):
    """B packed models, states and hover thrusts (N): the benchmark chain, masses and lengths varied per lane."""
    Ps, ys, f = [], [], []
    th = np.linspace(0.2, 1.0, n)
    q = np.stack([np.sin(th), np.zeros(n), np.cos(th)], axis=1)
    w = np.cross(np.tile([0.0, 1.0, 0.0], (n, 1)), q)
    w -= np.sum(w * q, 1)[:, None] * q
    for _ in range(B):
        u = rng.uniform(0.9, 1.1, 2 * n + 1)
        p = Params(mass=0.5 * u[0], inertia=[0.557e-2, 0.557e-2, 1.05e-2], link_masses=0.5 / n * u[1:n + 1],
                   link_lengths=1.0 / n * u[n + 1:])
        Ps.append(pack_params(p))
        f.append(p.hover_thrust)
        ys.append(State(x=[0, 0, 0], v=[0, 0, 0], R=np.eye(3), Omega=[0.1, 0.2, 0.3], q=q, omega=w).pack())
    return Ps, np.array(ys), np.array(f)


def measure(n: int, B: int, lane_steps: int, repeat: int, rng):
    """Best lane-steps per second of (a) and (b), and whether every lane went the whole way, agreeing bit for
    bit. A timed run is ``calls`` calls of ``k`` steps (at most 1000: 1 s of flight, well inside the time the
    chain keeps its rods taut), each from the initial states."""
    k = max(2, min(1000, lane_steps // B))
    calls = max(1, lane_steps // (B * k))
    Ps, Y0, f = lanes(n, B, rng)
    cps = np.zeros((B, 4))
    cps[:, 0] = f
    Pa, PL = np.array(Ps), stack_params(Ps, n)
    ws, backup = make_workspace(n, 0, 0), np.empty(Y0.shape[1] + 1)
    M = np.zeros((3, B))
    Y0T = np.ascontiguousarray(Y0.T)
    ok = [True]

    def run_a():
        elapsed = 0.0
        for _ in range(calls):
            Ys, Ws = Y0.copy(), np.zeros(B)
            t = time.perf_counter()
            scalar_lanes(k, H, Ys, Ws, Pa, cps, n, backup, ws)
            elapsed += time.perf_counter() - t
        return elapsed, Ys

    def run_b():
        elapsed = 0.0
        for _ in range(calls):
            Y, W = Y0T.copy(), np.zeros(B)
            act, st, done = np.ones(B, bool), np.zeros(B, np.int64), np.zeros(B, np.int64)
            t = time.perf_counter()
            advance_held(k, H, np.zeros(B), Y, W, f, M, PL, n, act, st, done, np.zeros(B), np.zeros(B, np.int64))
            elapsed += time.perf_counter() - t
            ok[0] &= bool(np.all(done == k))
        return elapsed, Y.T

    run_a(), run_b()  # compile or load the cache
    ta, tb = [], []
    for _ in range(repeat):
        t, Ya = run_a()
        ta.append(t)
        t, Yb = run_b()
        tb.append(t)
    steps = B * k * calls
    return steps / min(ta), steps / min(tb), ok[0] and bool(np.array_equal(Ya, Yb))


PAPER = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "scenarios", "paper_5link.toml")


def count_flops(n: int, closed_loop: bool = False) -> dict:
    """The floating-point operations of one scalar RKMK4 step of the benchmark chain (run as plain Python); with
    ``closed_loop`` of the paper's example (n = 5) under its geometric controller at every stage instead. Writes of
    counted numbers into float arrays the step allocates itself are not followed, so it is a lower bound there."""
    code = f"""
import math, numpy as np
from collections import Counter
count = Counter()
class C:
    __slots__ = ("v",)
    def __init__(self, v): self.v = float(v)
    def _op(self, o, kind, f):
        count[kind] += 1
        return C(f(self.v, o.v if isinstance(o, C) else float(o)))
    def __add__(s, o): return s._op(o, "add", lambda a, b: a + b)
    def __radd__(s, o): return s._op(o, "add", lambda a, b: b + a)
    def __sub__(s, o): return s._op(o, "add", lambda a, b: a - b)
    def __rsub__(s, o): return s._op(o, "add", lambda a, b: b - a)
    def __mul__(s, o): return s._op(o, "mul", lambda a, b: a * b)
    def __rmul__(s, o): return s._op(o, "mul", lambda a, b: b * a)
    def __truediv__(s, o): return s._op(o, "div", lambda a, b: a / b)
    def __rtruediv__(s, o): return s._op(o, "div", lambda a, b: b / a)
    def __pow__(s, o): return s._op(o, "mul", lambda a, b: a ** b)  # the law squares (x ** 2): one multiplication
    def __neg__(s): return C(-s.v)
    def __abs__(s): return C(abs(s.v))
    def __float__(s): return s.v
    def __lt__(s, o): return s.v < float(o)
    def __gt__(s, o): return s.v > float(o)
    def __le__(s, o): return s.v <= float(o)
    def __ge__(s, o): return s.v >= float(o)
    def __eq__(s, o): return s.v == float(o)
    def __ne__(s, o): return s.v != float(o)
    def __hash__(s): return hash(s.v)
    def sqrt(s):
        count["sqrt"] += 1
        return C(math.sqrt(s.v))
    def sin(s):
        count["trig"] += 1
        return C(math.sin(s.v))
    def cos(s):
        count["trig"] += 1
        return C(math.cos(s.v))
    def isnan(s): return math.isnan(s.v)
    def isfinite(s): return math.isfinite(s.v)
    def arccos(s):
        count["trig"] += 1
        return C(math.acos(s.v))
import sys
sys.path.insert(0, {os.path.dirname(os.path.abspath(__file__))!r})
from batch_soa import lanes
from cablequad.simulation import integrators as I
obj = lambda a: np.array([C(x) for x in np.ravel(a)], dtype=object).reshape(np.shape(a))
if {closed_loop!r}:  # the paper's example under its geometric controller, evaluated at every stage
    from cablequad.model.dynamics.fast import pack_for_run
    from cablequad.scenario import load_scenario
    from cablequad.simulation.kinds import Horizon, compile_controller
    sc = load_scenario({str(PAPER)!r})
    ctrl = compile_controller(sc.controller, sc.params, Horizon(duration=1.0, step={H}))
    P, y, nz, kind, cp = pack_for_run(sc.params, {H}, 1), sc.initial.pack(), ctrl.nz, ctrl.kind, ctrl.cp
    z, law = np.asarray(ctrl.z0, dtype=float) + 1e-3, ctrl.workspace  # integrals off zero: their terms count
else:
    Ps, Y, f = lanes({n}, 1, np.random.default_rng(0))
    P, y, nz, kind, cp, z, law = Ps[0], Y[0], 0, 0, np.r_[f[0], 0.0, 0.0, 0.0], np.zeros(0), 0
ws = I.make_workspace({n}, nz, law)
ws = I.Workspace(*[a if name == "slack" else obj(a) for name, a in zip(I.Workspace._fields, ws)])
cp = obj(cp)
I.rkmk4_step(0.0, {H}, obj(y), obj(z), obj(np.zeros(1)), obj(P), {n}, nz, kind, cp, False, cp, cp, ws)
print(dict(count))
"""
    env = dict(os.environ, NUMBA_DISABLE_JIT="1")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
    if out.returncode:
        raise RuntimeError(f"counting the operations failed:\n{out.stderr}")
    return json.loads(out.stdout.strip().splitlines()[-1].replace("'", '"'))


def closed_loop(batches, duration: float, repeat: int) -> None:
    """Trajectories/s of ``run_batch`` on the first B campaign draws (``scenarios/montecarlo_swing.toml``, n = 5,
    ``duration`` s at 1 ms, a sample every 10 ms), one thread: the lanes' scalar loop against the SoA closed loop
    (``control._soa_geometric``), best of ``repeat``; the lanes of both checked equal."""
    from batch_engine import FIELDS, scenarios

    import cablequad
    import cablequad.control._soa_geometric  # noqa: F401  (registers the geometric law's SoA run)
    from cablequad.simulation import batch

    scs = scenarios(max(batches), duration)
    print(f"\nthe paper's closed loop, run_batch on 1 thread, {duration:g} s at 1 ms ({len(scs)} draws)")
    print(f"{'B':>5} {'scalar lanes traj/s':>20} {'SoA traj/s':>11} {'ratio':>6} {'equal':>6}")
    for B in batches:
        lanes = ([s.params for s in scs[:B]], [s.initial for s in scs[:B]], [s.controller for s in scs[:B]])
        best, out = {}, {}
        for path, minimum in (("scalar", 10 ** 9), ("soa", 1)):
            batch.SOA_RUN_MIN_LANES = minimum
            cablequad.run_batch(*lanes, duration=0.01, threads=1)  # compiled or loaded before timing
            for _ in range(repeat):
                t0 = time.perf_counter()
                out[path] = cablequad.run_batch(*lanes, duration=duration, threads=1)
                best[path] = min(best.get(path, np.inf), time.perf_counter() - t0)
        equal = all(np.array_equal(getattr(a, f), getattr(b, f), equal_nan=True)
                    for a, b in zip(out["scalar"], out["soa"]) for f in FIELDS)
        n = len(lanes[0])
        print(f"{n:>5} {n / best['scalar']:>20.1f} {n / best['soa']:>11.1f} {best['scalar'] / best['soa']:>6.2f} "
              f"{str(equal):>6}", flush=True)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--n", type=int, nargs="+", default=[5, 1, 20])
    ap.add_argument("--batch", type=int, nargs="+", default=[1, 8, 64, 512, 4096])
    ap.add_argument("--lane-steps", type=int, default=400_000, help="lane-steps per timed run (k = this / B)")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--count-flops", action="store_true", help="only count the operations of one step")
    ap.add_argument("--closed-loop", action="store_true", help="only the closed loop through run_batch")
    ap.add_argument("--duration", type=float, default=2.0, help="closed loop: simulated time (s)")
    args = ap.parse_args()
    if args.closed_loop:
        closed_loop(args.batch if args.batch != [1, 8, 64, 512, 4096] else [1, 4, 8, 16, 64, 128, 256],
                    args.duration, args.repeat)
        return
    flops = {}
    for n in args.n:
        c = count_flops(n)
        flops[n] = sum(c.values()) + LINKS_START + 6 * n  # + the SoA's non-finite check (one add a component)
        print(f"n = {n}: one step = {c} -> {flops[n]} flops a lane (with the non-finite check)")
    if args.count_flops:
        c = count_flops(5, closed_loop=True)
        print(f"the paper's closed loop (n = 5, geometric controller at every stage): one step = {c} -> "
              f"{sum(c.values())} flops")
        return
    rng = np.random.default_rng(15)
    print(f"\npeak: {PEAK_FMA:.0f} GFLOP/s with FMA (2 cores, AVX-512), {PEAK_FMA / 2:.0f} without; one core at "
          f"256 bits without FMA: {CLOCK_GHZ * PORTS * 4:.1f}")
    print("lane-steps/s: steps per second summed over the B lanes (each lane advances at that / B)")
    print(f"{'n':>3} {'B':>5} {'(a) scalar lane-steps/s':>24} {'(b) soa lane-steps/s':>22} {'(b)/(a)':>8} "
          f"{'GFLOP/s (b)':>12} {'% FMA peak':>10} {'% 1-core ymm':>12} {'all equal':>9}")
    for n in args.n:
        for B in args.batch:
            a, b, equal = measure(n, B, args.lane_steps, args.repeat, rng)
            g = b * flops[n] / 1e9
            print(f"{n:>3} {B:>5} {a:>24.4g} {b:>22.4g} {b / a:>8.2f} {g:>12.2f} {100 * g / PEAK_FMA:>10.1f} "
                  f"{100 * g / (CLOCK_GHZ * PORTS * 4):>12.1f} {str(equal):>9}", flush=True)


if __name__ == "__main__":
    main()
