"""The ``cablequad`` command: a thin layer over the Python API.

Exit status: 0 success; 1 the run stopped early (NaN, controller domain, Ctrl-C; what was computed is written);
2 bad input (one ``cablequad: <field>: <what is wrong>`` line on stderr, nothing written).
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from . import __version__
from .errors import CablequadInputError

EXIT_OK, EXIT_STOPPED, EXIT_INPUT = 0, 1, 2


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are ours: one line, exit status 2."""

    def error(self, message):
        raise CablequadInputError(f"command line: {message} (see 'cablequad --help')")


def _out_dir(path: str) -> Path:
    out = Path(path)
    if out.exists() and not out.is_dir():
        raise CablequadInputError(f"--out: '{path}' exists and is not a folder")
    return out


def _cmd_simulate(args) -> int:
    from .io import energy_report, write_json, write_trajectory
    from .scenario import load_scenario
    from .simulation import simulate

    scenario = load_scenario(args.scenario)
    out = _out_dir(args.out)
    progress = sys.stderr.isatty() if args.progress is None else args.progress
    t0 = time.perf_counter()
    traj = simulate(scenario, progress=progress)
    wall = time.perf_counter() - t0
    out.mkdir(parents=True, exist_ok=True)
    traj_path = write_trajectory(traj, out / f"trajectory.{args.format}", args.format)
    summary = {
        "cablequad_version": __version__,
        "scenario_file": str(scenario.source) if scenario.source else None,
        "scenario": scenario.data,
        "n_links": scenario.params.n,
        "samples": len(traj),
        "simulated_time_s": traj.t_end,
        "wall_time_s": wall,
        "termination": traj.termination.value,
        "message": traj.message,
        "energy": energy_report(traj, scenario.params),
        "files": [traj_path.name, "summary.json"],
    }
    write_json(summary, out / "summary.json")
    if traj.termination.value != "completed":
        print(f"cablequad: run stopped early: {traj.message}; {len(traj)} samples kept in {traj_path}",
              file=sys.stderr)
        return EXIT_STOPPED
    print(f"wrote {traj_path} ({len(traj)} samples, n = {scenario.params.n}) and {out / 'summary.json'}: "
          f"{traj.t_end:g} s simulated in {wall:.2f} s")
    return EXIT_OK


def _cmd_analyze(args) -> int:
    from .control.stability import analyze, format_report
    from .io import dumps_json
    from .scenario import load_scenario

    report = analyze(load_scenario(args.scenario), omega_c_max=args.omega_c_max)
    print(dumps_json(report) if args.json else format_report(report))
    return EXIT_OK


def build_parser() -> argparse.ArgumentParser:
    p = _Parser(prog="cablequad", description="Quadrotor with a payload on a flexible cable "
                                              "(Goodarzi, Lee & Lee): simulate, analyse, control.")
    p.add_argument("--version", action="version", version=f"cablequad {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    s = sub.add_parser("simulate", help="run a scenario file and write its trajectory")
    s.add_argument("scenario", help="scenario file (TOML)")
    s.add_argument("--out", required=True, help="output folder (created if needed)")
    s.add_argument("--format", choices=("npz", "csv", "mat"), default="npz", help="trajectory format")
    s.add_argument("--progress", dest="progress", action="store_true", default=None,
                   help="show a progress bar (default: when stderr is a terminal)")
    s.add_argument("--no-progress", dest="progress", action="store_false")
    s.set_defaults(func=_cmd_simulate)
    a = sub.add_parser("analyze", help="linear design and the checkable sufficient conditions of Prop. 3")
    a.add_argument("scenario", help="scenario file (TOML) with a geometric or linear_simplified controller")
    a.add_argument("--json", action="store_true", help="print the report as JSON")
    a.add_argument("--omega-c-max", type=float, default=None, metavar="RAD_S",
                   help="bound on |Omega_c| for B_2 of eqn:c2 (default: measured along a run of the scenario)")
    a.set_defaults(func=_cmd_analyze)
    return p


def main(argv=None) -> int:
    try:
        args = build_parser().parse_args(argv)
        if not getattr(args, "func", None):
            build_parser().print_help()
            return EXIT_INPUT
        return args.func(args)
    except CablequadInputError as e:
        print(f"cablequad: {e}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt:
        print("cablequad: interrupted", file=sys.stderr)
        return EXIT_STOPPED


if __name__ == "__main__":
    sys.exit(main())
