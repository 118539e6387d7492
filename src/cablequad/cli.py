"""The ``cablequad`` command: a thin layer over the Python API.

Exit status: 0 success; 1 the run stopped early (NaN, controller domain, a slack cable, Ctrl-C; what was computed
is written); 2 bad input (one ``cablequad: <field>: <what is wrong>`` line on stderr, nothing written).
"""

from __future__ import annotations

import argparse
import logging
import socket
import sys
import time
from pathlib import Path
from urllib.parse import urlsplit

from . import __version__
from .errors import CablequadInputError

EXIT_OK, EXIT_STOPPED, EXIT_INPUT = 0, 1, 2
# How long --scheduler is given to answer, s: Dask's own connection timeout.
SCHEDULER_TIMEOUT = 10.0


class _Parser(argparse.ArgumentParser):
    """argparse, but usage errors are ours: one line, exit status 2."""

    def error(self, message):
        raise CablequadInputError(f"command line: {message} (see 'cablequad --help')")


def _out_dir(path: str) -> Path:
    out = Path(path)
    if path == "":
        raise CablequadInputError("--out: empty path; give a folder (e.g. '.' for the current one)")
    if out.exists() and not out.is_dir():
        raise CablequadInputError(f"--out: '{path}' exists and is not a folder")
    return out


def _cmd_simulate(args) -> int:
    from .analysis.metrics import min_tension, payload_tracking, slack_intervals
    from .scenario import load_scenario
    from .simulation.io import RunFolder, energy_report, energy_warning, write_json, write_trajectory
    from .simulation.loop import simulate

    scenario = load_scenario(args.scenario)
    folder = RunFolder(args.out)  # checked (and made) before the run
    try:
        progress = _progress(args)
        t0 = time.perf_counter()
        traj = simulate(scenario, progress=progress)
        wall = time.perf_counter() - t0
    except BaseException:
        folder.discard()
        raise
    with folder.writing() as stage:  # Ctrl-C from here on waits until the files are written
        traj_path = write_trajectory(traj, stage / f"trajectory.{args.format}", args.format)
        energy = energy_report(traj, scenario.params)
        warning = energy_warning(energy, scenario.simulation.step)
        warnings = [] if warning is None else [warning]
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
            "energy": energy,
            "tension_min": min_tension(traj),
            "files": [traj_path.name, "summary.json"],
            "warnings": warnings,
        }
        intervals = slack_intervals(traj)
        if intervals is not None:  # on_slack = "continue": when the rigid rods pushed
            summary["slack_intervals"] = intervals
        tracking = payload_tracking(traj)
        if tracking is not None:
            summary["tracking"] = tracking
        write_json(summary, stage / "summary.json")
    traj_path, summary_path = folder.files
    for line in warnings:
        print(f"cablequad: warning: {line}", file=sys.stderr)
    if traj.termination.value != "completed":
        print(f"cablequad: run stopped early: {traj.message}; {len(traj)} samples kept in {traj_path}",
              file=sys.stderr)
        return EXIT_STOPPED
    print(f"wrote {traj_path} ({len(traj)} samples, n = {scenario.params.n}) and {summary_path}: "
          f"{traj.t_end:g} s simulated in {wall:.2f} s")
    return EXIT_OK


def _cmd_analyze(args) -> int:
    from .analysis.stability import analyze, format_report
    from .scenario import load_scenario
    from .simulation.io import dumps_json

    report = analyze(load_scenario(args.scenario), omega_c_max=args.omega_c_max)
    print(dumps_json(report) if args.json else format_report(report))
    return EXIT_OK


def _load_trajectory(path: str):
    from .simulation.trajectory import Trajectory

    try:
        return Trajectory.load_npz(path)
    except OSError as exc:
        raise CablequadInputError(f"trajectory: cannot read '{path}': {exc.strerror or exc}") from None
    except ValueError as exc:
        reason = " ".join(str(exc).splitlines())
        raise CablequadInputError(f"trajectory: '{path}' is not a cablequad trajectory.npz ({reason})") from None


def _progress(args) -> bool:
    return sys.stderr.isatty() if args.progress is None else args.progress


def _cmd_paper(args) -> int:
    from .simulation.io import RunFolder
    from .studies.paper import reproduce

    _require_viz()
    if args.duration is not None and not args.duration > 0:
        raise CablequadInputError(f"--duration: must be > 0, got {args.duration}")
    folder = RunFolder(args.out)  # checked (and made) before the runs
    out = folder.out
    t0 = time.perf_counter()
    try:
        result = reproduce(folder, scenario_path=args.scenario, duration=args.duration, progress=_progress(args),
                           animation=not args.no_animation)
    except BaseException:  # refused (the folder made for it goes again) or failed
        folder.discard()
        raise
    cases = result.summary["cases"]
    for name, c in cases.items():
        print(f"{name:>18}: |x - x_d| = {c['position_error_m'] * 1e3:.2f} mm, e_q = {c['e_q']:.2e}, "
              f"e_omega = {c['e_omega_rad_s']:.2e} rad/s, Psi = {c['Psi']:.2e} at t = {c['final_time_s']:g} s")
    print(f"wrote {len(result.files)} files to {out} in {time.perf_counter() - t0:.1f} s "
          f"(open {out / 'viewer.html'} in a browser)")
    stopped = [n for n, c in cases.items() if c["termination"] != "completed"]
    return EXIT_STOPPED if stopped else EXIT_OK


def _cmd_experiment(args) -> int:
    from math import isfinite

    from .simulation.io import RunFolder
    from .studies.experiment import load_experiment, run_cases, write_results

    _require_viz()
    config = load_experiment(args.scenario, duration=args.duration, seed=args.seed)
    folder = RunFolder(args.out)  # checked (and made) before the runs
    out = folder.out
    t0 = time.perf_counter()
    try:
        runs = run_cases(config)
    except BaseException:  # the folder made for the runs goes again
        folder.discard()
        raise
    s = write_results(config, runs, folder)
    for name in ("case_I", "case_II"):
        c = s[name]
        st = c["swing_settling_time_s"]
        print(f"{name:>8}: RMS deflection {c['rms_deflection_deg']:.2f} deg (max {c['max_deflection_deg']:.1f}), "
              f"RMS |x - x_d| = {c['rms_position_error_m'] * 1e3:.1f} mm, swing "
              + ("still above the threshold at the end" if st is None else f"settles at {st:.2f} s"))
        tk = c["tracking"]
        if tk is not None:
            after = tk["payload_rms_after_settle"]
            print(f"{'':>8}  payload |x_n - y_d|: RMS {tk['payload_rms'] * 1e3:.3g} mm (max "
                  f"{tk['payload_max'] * 1e3:.3g}), after t = {tk['settle_time']:g} s RMS "
                  + ("-" if after is None or not isfinite(after) else f"{after * 1e3:.3g} mm (max "
                     f"{tk['payload_max_after_settle'] * 1e3:.3g})"))
    ratio = s.get("payload_rms_ratio_II_over_I")
    print(f"RMS deflection ratio II/I = {s['rms_deflection_ratio_II_over_I']:.3f}"
          + ("" if ratio is None else f", payload RMS error ratio II/I = {ratio:.3g}")
          + f"; wrote {len(s['files'])} files to {out} in {time.perf_counter() - t0:.1f} s")
    stopped = [n for n in ("case_I", "case_II") if s[n]["termination"] != "completed"]
    return EXIT_STOPPED if stopped else EXIT_OK


def _require_viz():
    try:
        import matplotlib  # noqa: F401
    except ImportError:
        raise CablequadInputError("figures need matplotlib: pip install 'cablequad[viz]'") from None


def _cmd_plot(args) -> int:
    from .viz import plot_run

    _require_viz()
    traj = _load_trajectory(args.trajectory)
    out = _out_dir(args.out or str(Path(args.trajectory).parent))
    files = plot_run(traj, out, animation=args.animate)
    print("wrote " + ", ".join(str(f) for f in files))
    return EXIT_OK


def _cmd_view(args) -> int:
    from .viz.viewer import write_viewer

    cases = dict(zip(_case_names(args.trajectories), map(_load_trajectory, args.trajectories)))
    for path, traj in zip(args.trajectories, cases.values()):
        if traj.params is None:  # a file of an older version, which did not save the model
            raise CablequadInputError(f"trajectory: '{path}' has no model (param_* arrays); the viewer needs the "
                                      "link lengths and masses")
    out = Path(args.out or Path(args.trajectories[0]).parent / "viewer.html")
    if out.exists() and out.is_dir():
        raise CablequadInputError(f"--out: '{out}' is a folder; give the .html file to write")
    try:  # written atomically: a failed write leaves the earlier page
        out.parent.mkdir(parents=True, exist_ok=True)
        path = write_viewer(cases, out)
    except OSError as e:
        raise CablequadInputError(f"--out: cannot write '{out}': {e.strerror or e}") from None
    print(f"wrote {path} (open it in a browser)")
    return EXIT_OK


def _case_names(paths: list[str]) -> list[str]:
    """One distinct case name per file: its folder's name, the path as given where two folders share a name,
    ``(2)``, ``(3)``, ... after a file given again."""
    short = [Path(p).parent.name or Path(p).stem for p in paths]
    names: list[str] = []
    for p, name in zip(paths, short):
        base = name = name if short.count(name) == 1 else p
        while name in names:
            name = f"{base} ({sum(n == base or n.startswith(base + ' (') for n in names) + 1})"
        names.append(name)
    return names


def _check_scheduler(address: str) -> None:
    """Refuse a ``--scheduler`` that is not ``[tcp://|tls://]HOST:PORT`` or that nothing answers at (a TCP
    connection tried for SCHEDULER_TIMEOUT s), before the campaign starts."""
    from .schema import quote

    url = urlsplit(address if "://" in address else "tcp://" + address)
    try:
        host, port = url.hostname, url.port
    except ValueError:  # a port that is not a number in 0..65535
        host = port = None
    if url.scheme not in ("tcp", "tls") or not host or port is None:
        raise CablequadInputError(f"--scheduler: expected tcp://HOST:PORT, got {quote(address)}")
    try:
        socket.create_connection((host, port), timeout=SCHEDULER_TIMEOUT).close()
    except OSError as exc:
        raise CablequadInputError(f"--scheduler: cannot reach {quote(address)}: {exc.strerror or exc}") from None


def _cmd_montecarlo(args) -> int:
    from .scenario import load_scenario
    from .simulation.io import RunFolder
    from .studies.campaigns import run_campaign

    if args.scheduler and args.local_dask:
        raise CablequadInputError("command line: --scheduler and --local-dask exclude each other")
    if args.seed < 0:  # numpy's SeedSequence takes integers >= 0
        raise CablequadInputError(f"--seed: must be an integer >= 0, got {args.seed}")
    if args.scheduler is not None:
        _check_scheduler(args.scheduler)
    scenario = load_scenario(args.scenario)
    out = Path(args.out)
    engine = "dask" if (args.scheduler or args.local_dask) else "local"
    folder = RunFolder(args.out)  # checked (and made) before the campaign runs
    try:
        result = run_campaign(scenario, args.samples, args.seed, workers=args.workers, engine=engine,
                              scheduler=args.scheduler, chunk_size=args.chunk_size, out_dir=folder,
                              progress=_progress(args), resume=args.resume, stream=args.stream,
                              partition_rows=args.partition_rows, batch_size=args.batch_size)
    except BaseException:  # refused (nothing was written: the folder made for it goes again) or failed
        folder.discard()
        raise
    s = result.summary
    rate = "n/a" if s["success_rate"] is None else f"{100 * s['success_rate']:.1f} %"
    slack = f", {s['cable_slack']} with a slack cable" if s["cable_slack"] else ""
    parts = f" ({s['partitions']} partitions in {out / 'samples'})" if s["streamed"] else ""
    print(f"{s['samples_finished']}/{s['samples_requested']} samples, {s['converged']} converged ({rate}){slack}, "
          f"{s['wall_time_s']:.1f} s on {s['workers']} workers ({s['engine']}); wrote {out}{parts}")
    if result.interrupted:
        print(f"cablequad: interrupted; {s['samples_finished']} finished samples kept in {out}", file=sys.stderr)
        return EXIT_STOPPED
    return EXIT_OK


def _add_progress(parser) -> None:
    parser.add_argument("--progress", dest="progress", action="store_true", default=None,
                        help="show a progress bar (default: when stderr is a terminal)")
    parser.add_argument("--no-progress", dest="progress", action="store_false")


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``cablequad`` command and its subcommands.

    Returns
    -------
    argparse.ArgumentParser
        A parser whose errors exit with status 2 after a ``cablequad: `` message; each subcommand sets ``func``.
    """
    p = _Parser(prog="cablequad", description="Quadrotor with a payload on a flexible cable "
                                              "(Goodarzi, Lee & Lee): simulate, analyse, control.")
    p.add_argument("--version", action="version", version=f"cablequad {__version__}")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", parser_class=_Parser)
    s = sub.add_parser("simulate", help="run a scenario file and write its trajectory")
    s.add_argument("scenario", help="scenario file (TOML)")
    s.add_argument("--out", required=True, help="output folder (created if needed)")
    s.add_argument("--format", choices=("npz", "csv", "mat"), default="npz", help="trajectory format")
    _add_progress(s)
    s.set_defaults(func=_cmd_simulate)
    a = sub.add_parser("analyze", help="linear design and the checkable sufficient conditions of Prop. 3")
    a.add_argument("scenario", help="scenario file (TOML) with a geometric or linear_simplified controller")
    a.add_argument("--json", action="store_true", help="print the report as JSON")
    a.add_argument("--omega-c-max", type=float, default=None, metavar="RAD_S",
                   help="bound on |Omega_c| for B_2 of eqn:c2 (default: measured along a run of the scenario)")
    a.set_defaults(func=_cmd_analyze)
    r = sub.add_parser("paper", help="reproduce the paper's numerical example (Figs. 2-4, animation, viewer)")
    r.add_argument("--out", default="paper-results", help="output folder (default: paper-results)")
    r.add_argument("--duration", type=float, default=None, help="shorten the runs (s; the paper's is 10)")
    r.add_argument("--scenario", default=None, help="scenario file (default: the shipped paper_5link.toml)")
    r.add_argument("--no-animation", action="store_true", help="skip the animation (the slowest artefact)")
    _add_progress(r)
    r.set_defaults(func=_cmd_paper)
    pl = sub.add_parser("plot", help="figures (six panels, snapshots) of a simulate run")
    pl.add_argument("trajectory", help="trajectory.npz written by simulate")
    pl.add_argument("--out", default=None, help="output folder (default: the trajectory's folder)")
    pl.add_argument("--animate", action="store_true", help="also write animation.gif (and .mp4)")
    pl.set_defaults(func=_cmd_plot)
    v = sub.add_parser("view", help="self-contained interactive 3-D viewer (HTML) of one or more runs")
    v.add_argument("trajectories", nargs="+", help="trajectory.npz files (each becomes a selectable case)")
    v.add_argument("--out", default=None, help="HTML file to write (default: viewer.html beside the first run)")
    v.set_defaults(func=_cmd_view)
    mc = sub.add_parser("montecarlo", help="Monte Carlo campaign over the scenario's [montecarlo] distributions")
    mc.add_argument("scenario", help="scenario file (TOML) with a [montecarlo] table")
    mc.add_argument("--samples", type=int, required=True, help="number of samples")
    mc.add_argument("--seed", type=int, required=True, help="seed of numpy.random.default_rng (reproducible)")
    mc.add_argument("--workers", type=int, default=None, help="worker processes (default: the number of CPUs)")
    mc.add_argument("--chunk-size", type=int, default=None,
                    help="samples per task (default: equal tasks, as many a worker, each at most 512 samples and "
                         "512 MiB of records)")
    mc.add_argument("--batch-size", type=int, default=None, metavar="B",
                    help="lanes of one batched compiled loop in a worker (default: a task's samples of one chain "
                         "size, kind and timing together; 1: each sample alone); the rows do not depend on it")
    mc.add_argument("--scheduler", default=None, metavar="ADDRESS", help="run on this Dask scheduler")
    mc.add_argument("--local-dask", action="store_true", help="start a Dask LocalCluster of --workers processes")
    mc.add_argument("--out", required=True, help="output folder (created if needed)")
    mc.add_argument("--resume", default=None, metavar="DIR",
                    help="continue the interrupted campaign in DIR (same scenario and seed): keep its finished samples")
    mc.add_argument("--stream", dest="stream", action="store_true", default=None,
                    help="write the rows to Parquet partitions DIR/samples/part-NNNNN.parquet as they finish, holding "
                         "none in memory (default: from 100000 samples on; then no samples.csv)")
    mc.add_argument("--no-stream", dest="stream", action="store_false",
                    help="hold every row and write samples.csv and samples.parquet, however many samples")
    mc.add_argument("--partition-rows", type=int, default=None, metavar="N",
                    help="rows per partition of a streamed campaign (default 20000; also written every 30 s)")
    _add_progress(mc)
    mc.set_defaults(func=_cmd_montecarlo)
    ex = sub.add_parser("experiment", help="the paper's Sec. 6 experiment in software: Case I vs Case II")
    ex.add_argument("--out", default="experiment-results", help="output folder (default: experiment-results)")
    ex.add_argument("--scenario", default=None, help="experiment file (default: the shipped experiment.toml)")
    ex.add_argument("--duration", type=float, default=None, help="run length (s; default from the file, 12)")
    ex.add_argument("--seed", type=int, default=None, help="sensor-noise seed (default from the file)")
    ex.set_defaults(func=_cmd_experiment)
    return p


def main(argv=None) -> int:
    """Run the ``cablequad`` command (the console-script entry point).

    Parameters
    ----------
    argv : list of str, optional
        The arguments after the program name; ``None`` reads ``sys.argv``.

    Returns
    -------
    int
        The exit status: 0 on success, 2 for bad input (:class:`~cablequad.CablequadInputError`, printed as one
        ``cablequad: ...`` line), 1 when interrupted (Ctrl-C) or when a run stopped early.
    """
    logging.basicConfig(level=logging.INFO, format="cablequad: %(message)s")
    try:
        args = build_parser().parse_args(argv)
        if not getattr(args, "func", None):
            build_parser().print_help()
            return EXIT_INPUT
        return args.func(args)
    except CablequadInputError as e:
        print(f"cablequad: {e}", file=sys.stderr)
        return EXIT_INPUT
    except KeyboardInterrupt as e:  # its text, if any, says what was kept (RunFolder.writing)
        print("cablequad: interrupted" + (f"; {e}" if str(e) else ""), file=sys.stderr)
        return EXIT_STOPPED


if __name__ == "__main__":
    sys.exit(main())
