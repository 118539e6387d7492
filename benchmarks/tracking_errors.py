"""Payload tracking errors: the README's table (accuracy, not speed).

Run:  python benchmarks/tracking_errors.py

Rows: the shipped figure-8 (scenarios/track_figure8.toml, the paper's 0.5 m five-link chain, 1.7-2.7 m/s, up to
26 deg of tilt) and a demanding path of a 1 m five-link cable (0.2 m links; figure-8 of 3 m x 1.5 m at 1.1 rad/s:
4.7 m/s, 31 deg of tilt; LQR gains), each with and without feed-forward and with and without the paper's
disturbances Delta_x, Delta_R, started on the reference; and converging onto it from rest 0.5 m away. Columns: RMS
and max payload error (m) after the reference's settle_time (3 s), the ratio of the baseline's RMS to the
feed-forward's, and the largest tilt and payload speed of the reference run.
"""

from __future__ import annotations

import os

import numpy as np

from cablequad import load_scenario, simulate
from cablequad.scenario.load import scenario_from_dict

ROOT = os.path.join(os.path.dirname(__file__), "..")
DEMANDING = {"cable.link_lengths": [0.2] * 5, "reference.amplitude": [3.0, 1.5, 0.0],
             "reference.angular_frequency": [1.1, 2.2, 0.0], "controller.gains": "lqr"}
CALM = {"environment.force_disturbance": [0.0, 0.0, 0.0], "environment.moment_disturbance": [0.0, 0.0, 0.0]}


def errors(sc):
    traj = simulate(sc)
    if traj.termination.value != "completed":
        return None, traj
    err = np.linalg.norm(traj.payload - traj.extra["payload_desired"], axis=1)[traj.t >= sc.reference.settle_time]
    return (float(np.sqrt(np.mean(err ** 2))), float(err.max())), traj


def main():
    base = load_scenario(os.path.join(ROOT, "scenarios", "track_figure8.toml"))
    rows = []
    for path, keys in (("figure-8, paper chain (0.5 m)", {}), ("demanding, 1 m cable, LQR", DEMANDING)):
        for dist, extra in (("paper's Delta_x, Delta_R", {}), ("no disturbance", CALM)):
            sc = base.with_overrides(**keys, **extra)
            ff, traj = errors(sc)
            no_ff, _ = errors(sc.with_overrides(**{"controller.feedforward": False}))
            yd = traj.extra["payload_desired"]
            speed = np.linalg.norm(np.gradient(yd, traj.t, axis=0), axis=1).max()
            tilt = np.degrees(np.arccos(np.clip(traj.R[:, 2, 2], -1.0, 1.0))).max()
            # Without disturbances the feed-forward is exact (round-off): no ratio to speak of.
            ratio = no_ff[0] / ff[0] if ff and no_ff and ff[0] > 1e-9 else float("nan")
            rows.append((path, dist, ff, no_ff, ratio, tilt, speed))
        # The same path, with the paper's disturbances, from rest 0.44 m off its start.
        rest = dict(base.with_overrides(**keys).raw)
        rest["initial"] = {"position": [0.3, -0.3, 0.1]}
        rest["simulation"] = {**rest["simulation"], "duration": 12.0}
        rest["reference"] = {**rest["reference"], "settle_time": 9.0}
        ff, _ = errors(scenario_from_dict(rest, source=base.source))
        rows.append((path, "from rest 0.44 m off, paper's disturbances, after 9 s", ff, None, float("nan"),
                     float("nan"), float("nan")))

    def fmt(e):
        return "diverged" if e is None else f"{e[0]:.2e} / {e[1]:.2e}"

    print("| path | case | with feed-forward: RMS / max (m) | without: RMS / max (m) | ratio | tilt | speed |")
    print("|---|---|---|---|---|---|---|")
    for path, case, ff, no_ff, ratio, tilt, speed in rows:
        print(f"| {path} | {case} | {fmt(ff)} | {'' if np.isnan(tilt) else fmt(no_ff)} | "
              f"{'' if np.isnan(ratio) else f'{ratio:.0f}x'} | {'' if np.isnan(tilt) else f'{tilt:.0f} deg'} | "
              f"{'' if np.isnan(speed) else f'{speed:.1f} m/s'} |")


if __name__ == "__main__":
    main()
