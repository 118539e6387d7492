"""Streamed campaigns: rows to Parquet partitions as chunks finish, bounded memory, resumable after SIGKILL."""

import json
import os
import re
import shlex
import signal
import subprocess
import sys
import time

import numpy as np
import pytest

from cablequad import cli
from cablequad.scenario import scenario_from_dict
from cablequad.studies.campaigns import (
    OUTCOME_COLUMNS,
    STREAM_SAMPLES,
    draw_indices,
    draw_samples,
    engines,
    output,
    parse_montecarlo,
    run_campaign,
)
from cablequad.studies.campaigns.sampling import draw_sample
from helpers import CLI, ENV, ROOT, resume_after_kill
from test_campaigns import normalised, paper_dict, write_toml

pq = pytest.importorskip("pyarrow.parquet")


def cheap_dict(duration=0.02) -> dict:
    """A one-link open-loop hover of a few steps (the campaign machinery dominates), with a swing and a mass drawn."""
    return {
        "vehicle": {"mass": 0.791, "inertia": [0.56e-2, 0.56e-2, 1.05e-2]},
        "cable": {"link_masses": [0.036], "link_lengths": [0.7]},
        "controller": {"kind": "open_loop", "moment": [0.0, 0.0, 0.0]},
        "simulation": {"duration": duration, "step": 1e-3, "output_interval": 1e-3},
        "montecarlo": {"parameters": {
            "initial.swing_angle_deg": {"dist": "uniform", "low": 0.0, "high": 30.0},
            "cable.link_masses": {"dist": "normal", "mean": 0.036, "std": 0.005, "clip": [0.01, 0.1]}},
            # the hover drifts little in 20 ms: a loose band makes about half the samples converge
            "convergence": {"position_tolerance": 0.5, "deflection_tolerance_deg": 15.0}},
    }


def partition_rows(paths) -> list:
    """Every row of the partitions, sorted by sample; each partition's own rows are checked sorted and disjoint."""
    rows, seen = [], set()
    for p in paths:
        part = pq.read_table(p).to_pylist()
        idx = [r["sample"] for r in part]
        assert idx == sorted(idx) and not seen & set(idx)
        seen |= set(idx)
        rows += part
    return sorted(rows, key=lambda r: r["sample"])


SUMMARY_FACTS = ("samples_requested", "samples_finished", "samples_failed", "converged", "success_rate",
                 "terminations", "cable_slack", "settling_time_s", "seed", "parameters", "scenario")


# ---- drawing a range -----------------------------------------------------------------------------------------------
def test_draw_indices_equals_the_slice_of_the_whole_draw_bit_for_bit():
    sc = scenario_from_dict(paper_dict(duration=1.0))
    spec = parse_montecarlo(sc)
    whole = draw_samples(spec, sc, 40, seed=5)
    # the documented definition: sample i from default_rng(SeedSequence(seed).spawn(n)[i])
    reference = [draw_sample(spec, np.random.default_rng(child), sc.params.n)[1]
                 for child in np.random.SeedSequence(5).spawn(40)]
    assert whole.overrides == reference
    for indices in (range(0, 7), range(33, 40), [39, 2, 17, 17, 0]):
        part = draw_indices(spec, sc, indices, seed=5)
        assert part.values == [whole.values[i] for i in indices]
        assert part.overrides == [whole.overrides[i] for i in indices]
    # beyond the whole draw: sample 100 of a campaign of 200 without drawing the other 199
    assert draw_indices(spec, sc, [100], seed=5).values == [draw_samples(spec, sc, 101, seed=5).values[100]]


# ---- the rows of a streamed campaign -------------------------------------------------------------------------------
@pytest.mark.parametrize("engine", ["local", "dask"])
def test_a_streamed_campaign_has_the_rows_and_summary_of_one_in_memory(tmp_path, engine):
    if engine == "dask":
        pytest.importorskip("dask.distributed")
    sc = scenario_from_dict(cheap_dict())
    held = run_campaign(sc, 600, seed=3, workers=1)
    streamed = run_campaign(sc, 600, seed=3, workers=2, engine=engine, chunk_size=16, out_dir=tmp_path,
                            stream=True, partition_rows=100)
    assert streamed.rows == [] and streamed.summary["streamed"] and not held.summary["streamed"]
    assert len(streamed.partitions) == streamed.summary["partitions"] >= 6  # 600 rows, 100 (and a chunk) each
    assert all(p.parent == tmp_path / "samples" for p in streamed.partitions)
    rows = partition_rows(streamed.partitions)
    assert normalised(rows) == normalised(held.rows)
    assert {k: streamed.summary[k] for k in SUMMARY_FACTS} == {k: held.summary[k] for k in SUMMARY_FACTS}
    assert 0 < held.summary["converged"] < 600  # the summary's counts are not trivially equal
    assert not (tmp_path / "samples.csv").exists() and (tmp_path / "success_rate.png").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["samples", "settling_time_hist.png", "success_rate.png",
                                                          "summary.json"]
    np.testing.assert_array_equal(streamed.column("peak_link_deflection_deg"),
                                  held.column("peak_link_deflection_deg"))
    # the window bounds what the client holds: at most window chunks of samples drawn and not finished
    s = streamed.summary
    assert s["window"] == engines.IN_FLIGHT_PER_WORKER * 2
    assert 16 < s["max_samples_in_flight"] <= s["window"] * 16


def test_the_window_bounds_the_tasks_in_flight_of_the_local_pool():
    """The pool pulls a task only when fewer than ``window`` are unfinished (counted where they are drawn)."""
    pulled, finished, most = [0], [0], [0]

    def tasks():
        for k in range(30):
            pulled[0] += 1
            most[0] = max(most[0], pulled[0] - finished[0])
            yield [(k, {})]

    def collect(result):
        finished[0] += 1

    engines._run_local(tasks(), 2, (cheap_dict(), (1.0, 1.0), None), collect, window=3)
    assert finished[0] == pulled[0] == 30 and most[0] == 3  # reached (two workers keep three busy) and not passed


# ---- atomic partitions ---------------------------------------------------------------------------------------------
def test_a_partition_is_complete_or_absent(tmp_path, monkeypatch):
    sc = scenario_from_dict(cheap_dict())
    spec = parse_montecarlo(sc)
    columns = ["sample", *spec.columns, *OUTCOME_COLUMNS]
    full = run_campaign(sc, 20, seed=4, workers=1)
    writer = output._PartitionWriter(tmp_path, spec, columns, {"campaign": 1}, rows=1000)
    writer.add(full.rows[:10])
    real_write = pq.write_table

    def write_half_then_die(table, where, **kw):  # a write cut short (a full disk, a kill) after half the bytes
        real_write(table, where, **kw)
        with open(where, "r+b") as fh:
            fh.truncate(os.path.getsize(where) // 2)
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(pq, "write_table", write_half_then_die)
    with pytest.raises(OSError):
        writer.flush()
    assert list((tmp_path / "samples").iterdir()) == [] and writer.paths == []  # nothing, not half a file
    monkeypatch.setattr(pq, "write_table", real_write)
    writer.add(full.rows[10:])
    writer.flush()  # the rows of the failed write were kept for this one
    assert [p.name for p in (tmp_path / "samples").iterdir()] == ["part-00000.parquet"]
    assert normalised(partition_rows(writer.paths)) == normalised(full.rows)
    # a partition being written has a dot name: a half-written one left by a kill is not read back as finished
    (tmp_path / "samples" / ".part-00001.parquet.x1y2.parquet").write_bytes(b"PAR1 half a file")
    assert [p.name for p, _ in output._read_partitions(tmp_path)] == ["part-00000.parquet"]


# ---- Ctrl-C and SIGKILL, then --resume -------------------------------------------------------------------------------
def test_ctrl_c_keeps_the_finished_partitions_and_resume_completes_them(tmp_path):
    sc = scenario_from_dict(cheap_dict())

    def stop(done, total):
        if done >= 80:
            raise KeyboardInterrupt

    out = tmp_path / "run"
    r = run_campaign(sc, 200, seed=8, workers=1, chunk_size=20, out_dir=out, stream=True, partition_rows=50,
                     on_chunk=stop)
    # a partition of the first 60 (written once 50 had come), then on Ctrl-C one of the 20 still held
    assert r.interrupted and r.summary["samples_finished"] == 80
    assert [len(pq.read_table(p)) for p in r.partitions] == [60, 20]
    assert json.loads((out / "summary.json").read_text())["interrupted"] is True
    again = run_campaign(sc, 200, seed=8, workers=2, out_dir=out, stream=True, partition_rows=50, resume=out)
    assert again.summary["samples_resumed"] == 80 and not again.interrupted
    assert sorted(p.name for p in (out / "samples").iterdir()) == [p.name for p in again.partitions]  # none stale
    full = run_campaign(sc, 200, seed=8, workers=1)
    assert normalised(partition_rows(again.partitions)) == normalised(full.rows)


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="kills a process group with SIGKILL")
def test_a_streamed_campaign_killed_outright_resumes_to_the_rows_of_an_uninterrupted_one(tmp_path):
    """SIGKILL of the client and its workers once a partition is written; ``--resume`` keeps the finished
    partitions and runs only the rest, into the rows of an uninterrupted campaign (``wall_time_s`` aside)."""
    d = cheap_dict(duration=0.2)
    path = write_toml(tmp_path / "s.toml", d)
    out = tmp_path / "run"
    n = 3000
    cmd = [*CLI, "montecarlo", str(path), "--samples", str(n), "--seed", "6", "--workers", "2", "--chunk-size",
           "20", "--stream", "--partition-rows", "100", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=ENV,
                            start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while not list(out.glob(".cablequad-stage-*/samples/part-00001.parquet")):
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=60)
    finally:
        proc.kill()
    summary = resume_after_kill(cmd, out)
    assert 200 <= summary["samples_resumed"] < n and summary["samples_finished"] == n
    rows = partition_rows(sorted((out / "samples").glob("part-*.parquet")))
    full = run_campaign(scenario_from_dict(d), n, seed=6, workers=2)
    assert normalised(rows) == normalised(full.rows)


def test_resume_refuses_a_streamed_campaign_of_another_seed_in_one_line(tmp_path, capsys):
    path = write_toml(tmp_path / "s.toml", cheap_dict())
    out = tmp_path / "run"
    args = ["montecarlo", str(path), "--samples", "30", "--stream", "--out", str(out), "--no-progress"]
    assert cli.main([*args, "--seed", "1", "--workers", "1"]) == 0
    capsys.readouterr()
    assert cli.main([*args, "--seed", "2", "--resume", str(out)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cablequad: --resume: ") and "seed 1" in err and len(err.strip().splitlines()) == 1


# ---- the README's command ------------------------------------------------------------------------------------------
def test_the_readme_cluster_command_parses():
    readme = (ROOT / "README.md").read_text()
    commands = re.findall(r"`(cablequad montecarlo [^`]*--scheduler tcp://[^`]*)`", readme)
    assert commands
    for command in commands:
        args = cli.build_parser().parse_args(shlex.split(command)[1:])
        assert args.samples == 1_000_000 and args.scheduler.startswith("tcp://") and args.out
        assert args.samples >= STREAM_SAMPLES or args.stream  # it streams
    resume = re.findall(r"`(cablequad montecarlo [^`]*--resume [^`]*)`", readme)
    assert resume and all(cli.build_parser().parse_args(shlex.split(c)[1:]).resume for c in resume)
