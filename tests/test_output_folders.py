"""Fault tests of a run's output folder: paths refused before the run, a full disk and ``ulimit -f``, Ctrl-C at
every phase of ``simulate``, stale files of an earlier run, two runs writing one folder at once."""

import os
import resource
import signal
import subprocess
import sys

import numpy as np
import pytest

from cablequad import cli
from cablequad.simulation import io as sio
from cablequad.simulation import loop
from helpers import CLI, ENV, read_json
from test_cli import BASE, scenario_file

THREE_LINKS = BASE.replace("link_masses = [0.1, 0.1]", "link_masses = [0.1, 0.1, 0.1]").replace(
    "link_lengths = [0.1, 0.2]", "link_lengths = [0.1, 0.2, 0.1]").replace(
    "link_directions = [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8]]",
    "link_directions = [[0.0, 0.0, 1.0], [0.6, 0.0, 0.8], [0.0, 0.0, 1.0]]").replace(
    "link_angular_velocities = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0]]",
    "link_angular_velocities = [[0.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 0.0]]").replace(
    "thrust = 6.867", "thrust = 7.848")
LONG_OUTPUT = BASE.replace("output_interval = 1e-2", "output_interval = 1e-3").replace(
    "duration = 0.5", "duration = 2.0")  # 2001 samples: a csv of about 1 MB


def _stages(folder) -> list:
    return [p for p in folder.iterdir() if p.name.startswith(sio.STAGE_PREFIX)] if folder.exists() else []


def _consistent(out, n_links: int | None = None) -> dict:
    """The folder holds one run: every file its summary lists exists, the trajectory matches the summary."""
    s = read_json(out / "summary.json")
    assert sorted(s["files"]) == sorted(p.name for p in out.iterdir() if not p.name.startswith("."))
    d = np.load(out / "trajectory.npz")
    assert d["q"].shape[1] == s["n_links"] and d["t"].size == s["samples"]
    assert n_links is None or s["n_links"] == n_links
    assert not _stages(out)
    return s


def _no_simulation(*args, **kwargs):
    raise AssertionError("the simulation ran before the output path was checked")


@pytest.mark.parametrize("where, reason", [("/proc/self/x", "cannot write to '/proc/self/x'"),
                                           ("a_file/sub", "cannot write to"),
                                           ("", "empty path"),
                                           ("a_file", "exists and is not a folder")])
def test_output_path_is_refused_before_the_run(where, reason, tmp_path, monkeypatch, capsys):
    if where == "/proc/self/x" and not os.path.isdir("/proc/self"):
        pytest.skip("no /proc")
    monkeypatch.chdir(tmp_path)
    (tmp_path / "a_file").write_text("")
    path = scenario_file(tmp_path)
    monkeypatch.setattr(loop, "simulate", _no_simulation)
    assert cli.main(["simulate", str(path), "--out", where]) == 2
    err = capsys.readouterr().err
    assert err.startswith("cablequad: --out: ") and reason in err and len(err.splitlines()) == 1
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a_file", "s.toml"]  # nothing written


def test_a_missing_output_folder_is_made_before_the_run_and_removed_if_it_fails(tmp_path, monkeypatch):
    path = scenario_file(tmp_path)
    monkeypatch.setattr(loop, "simulate", _no_simulation)
    with pytest.raises(AssertionError):
        cli.main(["simulate", str(path), "--out", str(tmp_path / "a" / "b")])
    assert not (tmp_path / "a").exists()  # the folders it made go again


def test_a_new_run_removes_the_files_of_the_earlier_one_and_keeps_the_users(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["simulate", str(scenario_file(tmp_path, THREE_LINKS)), "--out", str(out), "--format",
                     "csv"]) == 0
    (out / "notes.txt").write_text("mine")
    assert cli.main(["simulate", str(scenario_file(tmp_path)), "--out", str(out)]) == 0
    names = sorted(p.name for p in out.iterdir())
    assert names == ["notes.txt", "summary.json", "trajectory.npz"]  # the n = 3 run's csv is gone
    s = read_json(out / "summary.json")
    assert s["n_links"] == 2 and np.load(out / "trajectory.npz")["q"].shape[1] == 2


def _limit_file_size(nbytes):
    def set_limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (nbytes, nbytes))
    return set_limit


@pytest.mark.skipif(not hasattr(resource, "RLIMIT_FSIZE"), reason="no RLIMIT_FSIZE")
def test_ulimit_f_gives_one_line_and_leaves_the_earlier_run_as_it_was(tmp_path):
    out = tmp_path / "run"
    first = subprocess.run([*CLI, "simulate", str(scenario_file(tmp_path, THREE_LINKS)), "--out", str(out)],
                           capture_output=True, text=True, env=ENV)
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    # SIGXFSZ is ignored by Python: writing past the limit fails with EFBIG ("File too large")
    r = subprocess.run([*CLI, "simulate", str(scenario_file(tmp_path, LONG_OUTPUT)), "--out", str(out), "--format",
                        "csv"], capture_output=True, text=True, env=ENV, preexec_fn=_limit_file_size(256 * 1024))
    assert r.returncode == 2, r.stderr
    assert r.stderr.splitlines() == [f"cablequad: --out: cannot write the results to '{out}': File too large; "
                                     "nothing was written (earlier results there are unchanged)"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    _consistent(out, 3)


@pytest.fixture
def small_tmpfs(tmp_path):
    """A 512 KiB tmpfs: a real full disk (needs root and mount)."""
    mnt = tmp_path / "small"
    mnt.mkdir()
    if not sys.platform.startswith("linux") or os.geteuid() != 0:
        pytest.skip("mounting a tmpfs needs root on Linux; the ulimit -f test covers the same path")
    r = subprocess.run(["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(mnt)], capture_output=True, text=True)
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip()}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", str(mnt)], check=True)


def test_a_full_disk_gives_one_line_and_leaves_the_earlier_run_as_it_was(small_tmpfs, tmp_path):
    out = small_tmpfs / "run"
    first = subprocess.run([*CLI, "simulate", str(scenario_file(tmp_path, THREE_LINKS)), "--out", str(out)],
                           capture_output=True, text=True, env=ENV)
    assert first.returncode == 0, first.stderr
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    free = os.statvfs(small_tmpfs).f_bfree
    r = subprocess.run([*CLI, "simulate", str(scenario_file(tmp_path, LONG_OUTPUT)), "--out", str(out), "--format",
                        "csv"], capture_output=True, text=True, env=ENV)
    assert r.returncode == 2, r.stderr
    assert r.stderr.splitlines() == [f"cablequad: --out: cannot write the results to '{out}': No space left on "
                                     "device; nothing was written (earlier results there are unchanged)"]
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert os.statvfs(small_tmpfs).f_bfree == free  # the half-written file is gone
    _consistent(out, 3)


def _sigint_then(fn):
    def wrapped(*args, **kwargs):
        os.kill(os.getpid(), signal.SIGINT)  # delivered now, while this phase runs
        return fn(*args, **kwargs)
    return wrapped


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to this process")
@pytest.mark.parametrize("phase", ["load", "before the run", "trajectory write", "summary write"])
def test_sigint_at_every_phase_of_simulate_keeps_all_or_nothing(phase, tmp_path, monkeypatch, capsys):
    import cablequad.scenario as scenario_pkg

    target = {"load": (scenario_pkg, "load_scenario"), "before the run": (loop, "simulate"),
              "trajectory write": (sio, "write_trajectory"), "summary write": (sio, "write_json")}[phase]
    monkeypatch.setattr(*target, _sigint_then(getattr(*target)))
    out = tmp_path / "run"
    assert cli.main(["simulate", str(scenario_file(tmp_path)), "--out", str(out)]) == 1
    err = capsys.readouterr().err
    if phase in ("load", "before the run"):  # nothing was computed: nothing is written
        assert err == "cablequad: interrupted\n" and not out.exists()
    else:  # the finished run is not thrown away: its files are committed, then the interrupt is reported
        assert err == f"cablequad: interrupted; the finished run was written completely to '{out}' first\n"
        s = _consistent(out, 2)
        assert s["termination"] == "completed" and s["samples"] == 51


def test_ctrl_c_while_the_figures_are_drawn_keeps_the_staged_files_and_says_where(tmp_path):
    folder = sio.RunFolder(tmp_path / "run")
    with pytest.raises(KeyboardInterrupt, match="kept in") as e:
        with folder.writing(hold_sigint=False) as stage:
            (stage / "a.npz").write_bytes(b"x")
            raise KeyboardInterrupt
    folder.discard()  # what a caller's clean-up does: the kept files stay
    assert str(folder.stage) in str(e.value) and (folder.stage / "a.npz").read_bytes() == b"x"
    assert not (tmp_path / "run" / "a.npz").exists()


def test_two_runs_writing_one_folder_at_once_leave_one_whole_run(tmp_path):
    out = tmp_path / "run"
    procs = [subprocess.Popen([*CLI, "simulate", str(scenario_file(tmp_path, text, f"{k}.toml")), "--out",
                               str(out)], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV)
             for k, text in enumerate([BASE, THREE_LINKS, BASE, THREE_LINKS])]
    for p in procs:
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    _consistent(out)  # n = 2 or n = 3, whichever committed last, never a mix


def test_view_refuses_an_unwritable_viewer_in_one_line_and_keeps_the_old_page(tmp_path, capsys):
    out = tmp_path / "run"
    assert cli.main(["simulate", str(scenario_file(tmp_path)), "--out", str(out)]) == 0
    assert cli.main(["view", str(out / "trajectory.npz")]) == 0
    page = (out / "viewer.html").read_bytes()
    capsys.readouterr()
    os.chmod(out, 0o500)
    try:
        if os.access(out, os.W_OK):  # root ignores the mode: make the write fail another way
            assert cli.main(["view", str(out / "trajectory.npz"), "--out", "/proc/self/viewer.html"]) == 2
        else:
            assert cli.main(["view", str(out / "trajectory.npz")]) == 2
    finally:
        os.chmod(out, 0o700)
    err = capsys.readouterr().err
    assert err.startswith("cablequad: --out: cannot write") and len(err.splitlines()) == 1
    assert (out / "viewer.html").read_bytes() == page
    assert [p.name for p in out.iterdir() if p.name.startswith(".")] == []


@pytest.mark.parametrize("command", ["montecarlo", "paper", "experiment"])
def test_every_command_checks_its_output_folder_before_it_runs(command, tmp_path, monkeypatch, capsys):
    import cablequad.studies.campaigns as campaigns
    import cablequad.studies.experiment as experiment
    import cablequad.studies.paper as paper
    from test_campaigns import paper_dict, write_toml

    (tmp_path / "a_file").write_text("")
    out = str(tmp_path / "a_file" / "sub")
    runner = {"montecarlo": (campaigns, "run_campaign"), "paper": (paper, "reproduce"),
              "experiment": (experiment, "run_cases")}[command]
    monkeypatch.setattr(*runner, _no_simulation)
    args = {"montecarlo": ["montecarlo", str(write_toml(tmp_path / "mc.toml", paper_dict())), "--samples", "2",
                           "--seed", "0"], "paper": ["paper"], "experiment": ["experiment"]}[command]
    assert cli.main([*args, "--out", out]) == 2
    err = capsys.readouterr().err
    assert err == f"cablequad: --out: cannot write to '{out}': Not a directory\n"


def test_a_campaign_on_a_full_disk_gives_one_line_and_keeps_the_earlier_campaign(small_tmpfs, tmp_path, capsys):
    from test_campaigns import paper_dict, write_toml

    path = write_toml(tmp_path / "mc.toml", paper_dict(duration=0.2))
    out = small_tmpfs / "mc"
    args = ["montecarlo", str(path), "--seed", "0", "--workers", "1", "--out", str(out), "--no-progress"]
    assert cli.main([*args, "--samples", "2"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    st = os.statvfs(small_tmpfs)
    (small_tmpfs / "filler").write_bytes(b"\0" * (st.f_bavail * st.f_frsize - 8192))  # room for 8 KiB more
    capsys.readouterr()
    assert cli.main([*args, "--samples", "3"]) == 2
    err = capsys.readouterr().err
    assert err.startswith(f"cablequad: --out: cannot write the results to '{out}': ")
    assert "No space left on device" in err and len(err.splitlines()) == 1  # pyarrow words it its own way
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
