"""Fault tests of campaigns: a worker process killed mid-campaign (local pool and Dask), and ``--resume``."""

import csv
import io
import json
import os
import signal
import subprocess
import sys
import time

import pytest

from cablequad import cli
from cablequad.scenario import scenario_from_dict
from cablequad.studies.campaigns import engines, run_campaign
from cablequad.studies.campaigns.worker import _lost_chunk, _single_samples
from helpers import CLI, ENV, resume_after_kill
from test_campaigns import normalised, paper_dict, write_toml

linux_only = pytest.mark.skipif(not sys.platform.startswith("linux"), reason="reads /proc; kills with SIGKILL")


def _children(pid: int) -> list:
    """The pids whose parent is ``pid`` (from /proc)."""
    out = []
    for d in os.listdir("/proc"):
        if d.isdigit():
            try:
                with open(f"/proc/{d}/stat") as fh:
                    if int(fh.read().rsplit(")", 1)[1].split()[1]) == pid:
                        out.append(int(d))
            except (FileNotFoundError, ProcessLookupError):
                pass
    return out


def _cmdline(pid: int) -> bytes:
    try:
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return fh.read()
    except FileNotFoundError:
        return b""


def _fake_chunk(marks, items):
    """A stand-in for ``run_chunk``: ``"die"`` kills its worker every time, ``"die-once"`` the first time only;
    ``"die-after-K"`` every time too, but only once sample K has died (so that the pool, which terminates its
    other workers when one dies, cannot stop sample K before its own first death)."""
    for i, what in items:
        if what.startswith("die-after-"):
            first = marks / what.removeprefix("die-after-")
            deadline = time.monotonic() + 30.0
            while not first.exists() and time.monotonic() < deadline:
                time.sleep(0.01)
        if what.startswith("die-after-") or what == "die" or (what == "die-once" and not (marks / f"{i}").exists()):
            (marks / f"{i}").touch()
            os.kill(os.getpid(), signal.SIGKILL)
    return [(i, {"termination": "completed"}) for i, _ in items]


@linux_only
def test_a_killed_worker_costs_only_its_sample_which_is_retried_once(tmp_path, monkeypatch):
    monkeypatch.setattr(engines, "run_chunk", _fake_chunk)
    tasks = [[(0, "ok"), (1, "die-after-2")], [(2, "die-once")], [(3, "ok"), (4, "ok")], [(5, "ok")]]
    got = {}

    def collect(result):
        for i, out in result:
            assert i not in got  # each sample is reported once
            got[i] = out["termination"]

    engines._run_local(tasks, 2, (tmp_path,), collect, _lost_chunk, _single_samples)
    # 1 killed its worker on the first try and on the retry; 2 only on the first; 0 shared 1's chunk
    assert got == {0: "completed", 1: "worker_lost", 2: "completed", 3: "completed", 4: "completed",
                   5: "completed"}


@linux_only
def test_a_killed_worker_without_on_lost_raises_broken_pool(tmp_path, monkeypatch):
    from concurrent.futures.process import BrokenProcessPool

    monkeypatch.setattr(engines, "run_chunk", _fake_chunk)
    with pytest.raises(BrokenProcessPool):
        engines._run_local([[(0, "die")]], 1, (tmp_path,), lambda result: None)


@linux_only
def test_kill_9_of_a_worker_of_a_cli_campaign_keeps_every_sample(tmp_path):
    """The issue's reproduction: ``kill -9`` of one worker of ``montecarlo --workers 2 --chunk-size 1``."""
    path = write_toml(tmp_path / "s.toml", paper_dict(duration=1.0))
    out = tmp_path / "out"
    n = 12
    cmd = [*CLI, "montecarlo", str(path), "--samples", str(n), "--seed", "5", "--workers", "2", "--chunk-size",
           "1", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=ENV)
    killed = None
    try:
        for line in proc.stderr:  # after the first finished sample the workers are busy with the next ones
            if "samples done" in line:
                break
        workers = _children(proc.pid)
        assert workers, "no worker process found"
        killed = workers[0]
        os.kill(killed, signal.SIGKILL)
        stdout, stderr = proc.communicate(timeout=300)
    finally:
        proc.kill()
    assert proc.returncode == 0, stderr
    assert "Traceback" not in stderr and "a worker process died" in stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["samples_finished"] == n and summary["interrupted"] is False
    with open(out / "samples.csv") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["sample"]) for r in rows] == list(range(n))
    # the killed sample was retried and succeeded: the rows are those of a campaign nothing happened to
    assert summary["samples_failed"] == 0 and {r["termination"] for r in rows} == {"completed"}
    full = run_campaign(scenario_from_dict(paper_dict(duration=1.0)), n, seed=5, workers=1, out_dir=tmp_path / "f")
    with open(tmp_path / "f" / "samples.csv") as fh:
        assert _without_wall_time(rows) == _without_wall_time(list(csv.DictReader(fh)))
    assert full.summary["samples_failed"] == 0


def _without_wall_time(rows):
    return [{k: v for k, v in r.items() if k != "wall_time_s"} for r in rows]


def _csv_without_wall_time(path) -> str:
    with open(path, newline="") as fh:
        rows = list(csv.reader(fh))
    k = rows[0].index("wall_time_s")
    buf = io.StringIO()
    csv.writer(buf).writerows([r[:k] + r[k + 1:] for r in rows])
    return buf.getvalue()


def test_resume_gives_the_table_of_an_uninterrupted_campaign_bit_for_bit(tmp_path):
    sc = scenario_from_dict(paper_dict(duration=1.0))

    def stop_after_two(done, total):
        if done >= 2:
            raise KeyboardInterrupt

    part = run_campaign(sc, 6, seed=4, workers=1, chunk_size=1, out_dir=tmp_path / "run", on_chunk=stop_after_two)
    assert part.interrupted and part.summary["samples_finished"] == 2
    kept = (tmp_path / "run" / "samples.csv").read_text().splitlines()
    done = run_campaign(sc, 6, seed=4, workers=1, out_dir=tmp_path / "run", resume=tmp_path / "run")
    assert not done.interrupted and done.summary["samples_resumed"] == 2 and done.summary["samples_finished"] == 6
    assert (tmp_path / "run" / "samples.csv").read_text().splitlines()[:3] == kept  # the old rows, as they were
    run_campaign(sc, 6, seed=4, workers=2, out_dir=tmp_path / "full")
    assert _csv_without_wall_time(tmp_path / "run" / "samples.csv") == _csv_without_wall_time(
        tmp_path / "full" / "samples.csv")


def test_resume_refuses_another_seed_or_scenario_in_one_line(tmp_path, capsys):
    path = write_toml(tmp_path / "s.toml", paper_dict(duration=0.2))
    run = tmp_path / "run"
    args = ["montecarlo", str(path), "--samples", "2", "--seed", "1", "--workers", "1", "--out", str(run),
            "--no-progress"]
    assert cli.main(args) == 0
    capsys.readouterr()
    assert cli.main([*args[:5], "2", *args[6:], "--resume", str(run)]) == 2
    assert capsys.readouterr().err == f"cablequad: --resume: the campaign in '{run}' has seed 1, not 2\n"
    other = write_toml(tmp_path / "t.toml", paper_dict(duration=0.3))
    assert cli.main([args[0], str(other), *args[2:], "--resume", str(run)]) == 2
    assert capsys.readouterr().err.startswith(f"cablequad: --resume: the campaign in '{run}' was run with another")
    assert cli.main([*args, "--resume", str(tmp_path / "nothing")]) == 2
    assert capsys.readouterr().err.startswith("cablequad: --resume: ")


@linux_only
def test_a_lost_dask_worker_does_not_end_the_campaign(tmp_path):
    pytest.importorskip("dask.distributed")
    sc = scenario_from_dict(paper_dict(duration=1.0))
    victim = []

    def kill_a_worker(done, total):  # the nannies run in this process; each worker is a spawned child
        if done == 1 and not victim:
            workers = [c for c in _children(os.getpid()) if b"spawn_main" in _cmdline(c)]
            if workers:
                victim.append(workers[0])
                os.kill(workers[0], signal.SIGKILL)

    r = run_campaign(sc, 8, seed=9, workers=2, chunk_size=1, engine="dask", on_chunk=kill_a_worker)
    assert victim and len(r.rows) == 8 and [row["sample"] for row in r.rows] == list(range(8))
    one = run_campaign(sc, 8, seed=9, workers=1)
    assert normalised([row for row in r.rows if row["termination"] != "worker_lost"]) == normalised(
        [row for row in one.rows if row["sample"] in {x["sample"] for x in r.rows
                                                        if x["termination"] != "worker_lost"}])
    assert r.summary["samples_failed"] == sum(row["termination"] == "worker_lost" for row in r.rows) <= 1


@linux_only
def test_a_campaign_killed_outright_resumes_from_its_journal_bit_for_bit(tmp_path):
    """``kill -9`` of the whole campaign (parent and workers, as a power cut): nothing committed, but the journal
    of the finished samples lets ``--resume`` complete it into the table of an uninterrupted campaign."""
    path = write_toml(tmp_path / "s.toml", paper_dict(duration=1.0))
    out = tmp_path / "run"
    cmd = [*CLI, "montecarlo", str(path), "--samples", "10", "--seed", "6", "--workers", "2", "--chunk-size", "1",
           "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=ENV,
                            start_new_session=True)
    try:
        for line in proc.stderr:  # at least one sample is finished (and journaled) by then
            if "samples done" in line:
                break
        os.killpg(proc.pid, signal.SIGKILL)
        proc.communicate(timeout=60)
    finally:
        proc.kill()
    summary = resume_after_kill(cmd, out)
    assert 1 <= summary["samples_resumed"] < 10 and summary["samples_finished"] == 10
    run_campaign(scenario_from_dict(paper_dict(duration=1.0)), 10, seed=6, workers=2, out_dir=tmp_path / "full")
    assert _csv_without_wall_time(out / "samples.csv") == _csv_without_wall_time(tmp_path / "full" / "samples.csv")
