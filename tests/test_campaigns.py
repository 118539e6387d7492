"""Monte Carlo campaigns: distributions, the derived swing angle, schema errors, the table, engines, Ctrl-C."""

import copy
import csv
import json
import math
import os
import signal
import subprocess
import sys
import tomllib
from pathlib import Path

import numpy as np
import pytest

from cablequad import cli
from cablequad.scenario import load_scenario, scenario_from_dict
from cablequad.studies.campaigns import (
    OUTCOME_COLUMNS,
    CampaignError,
    draw_samples,
    parse_montecarlo,
    run_campaign,
    swing_overrides,
    validate_samples,
)
from cablequad.studies.paper import paper_scenario_path
from helpers import CLI, ENV, ROOT

MC = {
    "parameters": {
        "initial.swing_angle_deg": {"dist": "uniform", "low": 0.0, "high": 60.0},
        "cable.link_masses": {"dist": "normal", "mean": 0.1, "std": 0.01, "clip": [0.01, 1.0]},
        "environment.force_disturbance": {"dist": "normal", "mean": [0, 0, 0], "std": 0.01},
        "controller.k_x": {"dist": "choice", "values": [8.0, 12.8, 16.0]},
    },
    # loose enough that a 1 s run of the paper example converges from small swings and not from large ones
    "convergence": {"position_tolerance": 0.5, "deflection_tolerance_deg": 10.0},
}


def paper_dict(duration=1.0, montecarlo=MC) -> dict:
    d = tomllib.loads(paper_scenario_path().read_text())
    d["simulation"]["duration"] = duration
    if montecarlo is not None:
        d["montecarlo"] = copy.deepcopy(montecarlo)
    return d


def write_toml(path: Path, d: dict) -> Path:
    """A tiny TOML writer for the scenario dicts used here (tables of numbers, strings, booleans, arrays)."""
    def val(v):
        if isinstance(v, bool):
            return "true" if v else "false"
        if isinstance(v, str):
            return json.dumps(v)
        if isinstance(v, (list, tuple)):
            return "[" + ", ".join(val(x) for x in v) + "]"
        if isinstance(v, dict):
            return "{ " + ", ".join(f"{k} = {val(x)}" for k, x in v.items()) + " }"
        return repr(float(v)) if isinstance(v, float) else str(v)

    lines = []

    def table(name, t):
        lines.append(f"[{name}]")
        subs = {k: v for k, v in t.items() if isinstance(v, dict) and name != "montecarlo.parameters"}
        for k, v in t.items():
            if k not in subs:
                lines.append(f"{json.dumps(k) if '.' in k else k} = {val(v)}")
        for k, v in subs.items():
            table(f"{name}.{k}", v)

    for name, t in d.items():
        table(name, t)
    path.write_text("\n".join(lines) + "\n")
    return path


def normalised(rows):
    """Rows without the wall time, NaN made comparable."""
    return [{k: ("nan" if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()
             if k != "wall_time_s"} for r in rows]


# ---- distributions -----------------------------------------------------------------------------------------------
def test_distributions_moments_bounds_and_choice():
    mc = {"parameters": {
        "initial.swing_angle_deg": {"dist": "uniform", "low": 10.0, "high": 40.0},
        "cable.link_masses": {"dist": "normal", "mean": 0.1, "std": 0.02, "clip": [0.05, 1.0]},
        "environment.force_disturbance": {"dist": "normal", "mean": [0.0, 1.0, -1.0], "std": [0.1, 0.2, 0.3]},
        "controller.k_x": {"dist": "choice", "values": [8.0, 12.8, 16.0]},
        "controller.integral": {"dist": "choice", "values": [True, False]},
    }}
    sc = scenario_from_dict(paper_dict(montecarlo=mc))
    spec = parse_montecarlo(sc)
    n = 4000
    s = draw_samples(spec, sc, n, seed=7)
    col = {c: np.array([v[c] for v in s.values]) for c in s.columns}
    # 5 standard errors: a fixed seed, so never flaky, and still catches a wrong scale or offset
    se = 5 / math.sqrt(n)
    u = col["initial.swing_angle_deg"]
    assert u.min() >= 10.0 and u.max() <= 40.0
    assert abs(u.mean() - 25.0) < se * 30 / math.sqrt(12)
    for k, (m, sd) in enumerate([(0.0, 0.1), (1.0, 0.2), (-1.0, 0.3)]):
        x = col[f"environment.force_disturbance[{k}]"]
        assert abs(x.mean() - m) < se * sd and abs(x.std() - sd) < se * sd
    masses = np.stack([col[f"cable.link_masses[{i}]"] for i in range(5)])
    assert masses.min() == 0.05 and masses.max() <= 1.0  # clip: about 0.6 % of draws fall below 0.05
    assert len({tuple(r) for r in masses.T[:10]}) == 10  # each entry drawn independently
    assert set(col["controller.k_x"]) == {8.0, 12.8, 16.0}
    assert set(col["controller.integral"].tolist()) == {True, False}
    assert s.overrides[0]["cable.link_masses"] == [s.values[0][f"cable.link_masses[{i}]"] for i in range(5)]
    # the same seed draws the same samples, a different one does not
    assert draw_samples(spec, sc, 5, seed=7).values == s.values[:5]
    assert draw_samples(spec, sc, 5, seed=8).values != s.values[:5]


def test_swing_angle_rotates_the_straight_cable_about_e2():
    ov = swing_overrides(5, 30.0)
    sc = scenario_from_dict(paper_dict()).with_overrides(**ov)
    a = math.radians(30.0)
    np.testing.assert_allclose(sc.initial.q, np.tile([math.sin(a), 0.0, math.cos(a)], (5, 1)), atol=1e-15)
    np.testing.assert_array_equal(sc.initial.omega, 0.0)
    # through the sampler: angles from the table
    spec = parse_montecarlo(scenario_from_dict(paper_dict()))
    s = draw_samples(spec, scenario_from_dict(paper_dict()), 3, seed=0)
    for v, o in zip(s.values, s.overrides):
        th = math.radians(v["initial.swing_angle_deg"])
        assert o["initial.link_directions"][4] == [math.sin(th), 0.0, math.cos(th)]


# ---- schema errors -----------------------------------------------------------------------------------------------
@pytest.mark.parametrize("param, expected", [
    ({"controller.k_x": {"dist": "gaussian", "mean": 1.0, "std": 0.1}},
     'scenario.montecarlo.parameters["controller.k_x"].dist: unknown distribution \'gaussian\''),
    ({"controller.kx": {"dist": "uniform", "low": 1.0, "high": 2.0}},
     'scenario.montecarlo.parameters["controller.kx"]: unknown scenario key; did you mean \'controller.k_x\'?'),
    ({"vehicle.mass": {"dist": "normal", "mean": 0.5, "std": 1.0}},
     'scenario.montecarlo.parameters["vehicle.mass"]: sample '),
    ({"vehicle.mass": {"dist": "uniform", "low": 1.0}},
     'scenario.montecarlo.parameters["vehicle.mass"].high: missing required key'),
    ({"environment.force_disturbance": {"dist": "uniform", "low": [0, 0], "high": 1.0}},
     'scenario.montecarlo.parameters["environment.force_disturbance"].low: must have one entry per entry'),
    ({"initial.link_directions": {"dist": "uniform", "low": 0, "high": 1}},
     'scenario.montecarlo.parameters["initial.link_directions"]: nested arrays are not sampled'),
])
def test_schema_errors_exit_2_naming_the_field(tmp_path, capsys, param, expected):
    path = write_toml(tmp_path / "s.toml", paper_dict(montecarlo={"parameters": param}))
    code = cli.main(["montecarlo", str(path), "--samples", "50", "--seed", "0", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert code == 2 and err.startswith(f"cablequad: {path}: " + expected), err
    assert len(err.strip().splitlines()) == 1 and not (tmp_path / "out").exists()


def test_invalid_sampled_value_names_key_and_clip_fixes_it():
    d = paper_dict(montecarlo={"parameters": {"cable.link_masses": {"dist": "normal", "mean": 0.1, "std": 0.1}}})
    sc = scenario_from_dict(d)
    spec = parse_montecarlo(sc)
    with pytest.raises(CampaignError, match=r'\["cable.link_masses"\]: sample \d+ gives an invalid scenario: '
                                            r'scenario.cable.link_masses\[\d\]: must be > 0.*clip'):
        validate_samples(spec, sc, draw_samples(spec, sc, 50, seed=0))
    d["montecarlo"]["parameters"]["cable.link_masses"]["clip"] = [0.01, 1.0]
    sc = scenario_from_dict(d)
    spec = parse_montecarlo(sc)
    validate_samples(spec, sc, draw_samples(spec, sc, 50, seed=0))


def test_unknown_key_in_montecarlo_table_and_missing_parameters(tmp_path, capsys):
    d = paper_dict(montecarlo={"parameters": MC["parameters"], "convergense": {}})
    code = cli.main(["montecarlo", str(write_toml(tmp_path / "a.toml", d)), "--samples", "2", "--seed", "0",
                     "--out", str(tmp_path / "o")])
    assert code == 2 and "scenario.montecarlo.convergense: unknown key; did you mean 'convergence'?" \
        in capsys.readouterr().err
    code = cli.main(["montecarlo", str(write_toml(tmp_path / "b.toml", paper_dict(montecarlo=None))), "--samples",
                     "2", "--seed", "0", "--out", str(tmp_path / "o")])
    assert code == 2 and "scenario.montecarlo.parameters: missing" in capsys.readouterr().err
    # a single run ignores the table
    assert scenario_from_dict(paper_dict()) == scenario_from_dict(paper_dict(montecarlo=None))


# ---- campaigns ---------------------------------------------------------------------------------------------------
def test_small_campaign_through_the_cli_writes_table_summary_and_plots(tmp_path, capsys):
    path = write_toml(tmp_path / "s.toml", paper_dict(duration=1.0))
    out = tmp_path / "out"
    code = cli.main(["montecarlo", str(path), "--samples", "8", "--seed", "3", "--workers", "2", "--out", str(out),
                     "--no-progress"])
    assert code == 0, capsys.readouterr().err
    with open(out / "samples.csv") as fh:
        rows = list(csv.DictReader(fh))
    params = ["initial.swing_angle_deg", *[f"cable.link_masses[{i}]" for i in range(5)],
              *[f"environment.force_disturbance[{i}]" for i in range(3)], "controller.k_x"]
    assert list(rows[0]) == ["sample", *params, *OUTCOME_COLUMNS]
    assert [int(r["sample"]) for r in rows] == list(range(8))
    assert {r["termination"] for r in rows} == {"completed"}
    summary = json.loads((out / "summary.json").read_text())
    assert summary["seed"] == 3 and summary["samples_finished"] == 8 and summary["interrupted"] is False
    assert summary["workers"] == 2 and summary["engine"] == "local"
    assert summary["converged"] == sum(r["converged"] == "True" for r in rows)
    assert 0 < summary["converged"] < 8  # the loose criterion of MC: small swings converge, large ones not yet
    assert summary["scenario"]["montecarlo"]["parameters"]["controller.k_x"]["dist"] == "choice"
    assert set(summary["settling_time_s"]) >= {"q05", "q50", "q95", "min", "max"}
    for f in ("success_rate.png", "settling_time_hist.png"):
        assert (out / f).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    if (out / "samples.parquet").exists():
        pq = pytest.importorskip("pyarrow.parquet")
        t = pq.read_table(out / "samples.parquet")
        types = {f.name: str(f.type) for f in t.schema}
        assert types["sample"] == "int64" and types["converged"] == "bool" and types["termination"] == "string"
        assert all(types[c] == "double" for c in params + ["settling_time_s", "peak_tilt_deg", "wall_time_s"])
        assert t.column("final_position_error_m").to_pylist() == [float(r["final_position_error_m"]) for r in rows]


def test_outcomes_make_sense():
    sc = scenario_from_dict(paper_dict(duration=1.0, montecarlo={
        "parameters": {"initial.swing_angle_deg": {"dist": "choice", "values": [0.0, 45.0]}},
        "convergence": {"position_tolerance": 0.5, "deflection_tolerance_deg": 10.0}}))
    sc = sc.with_overrides(**{"initial.position": [0.0, 0.0, 0.0], "environment.force_disturbance": [0, 0, 0],
                              "environment.moment_disturbance": [0, 0, 0]})
    r = run_campaign(sc, 6, seed=1, workers=1)
    for row in r.rows:
        if row["initial.swing_angle_deg"] == 0.0:  # from rest at the set point: nothing moves
            assert row["converged"] and row["settling_time_s"] == 0.0
            assert row["peak_link_deflection_deg"] < 1e-6 and row["peak_tilt_deg"] < 1e-6
        else:  # 45 deg swing: deflection starts at 45 deg, the quadrotor tilts to catch it
            assert row["peak_link_deflection_deg"] >= 45.0 - 1e-9 and row["peak_tilt_deg"] > 1.0


def test_reproducible_across_workers_and_engines():
    sc = scenario_from_dict(paper_dict(duration=1.0))
    one = run_campaign(sc, 6, seed=11, workers=1)
    two = run_campaign(sc, 6, seed=11, workers=2, chunk_size=1)
    assert normalised(one.rows) == normalised(two.rows)
    for chunk, batch in ((6, None), (6, 1), (4, 3)):  # batched lanes (or each sample alone): the same rows
        other = run_campaign(sc, 6, seed=11, workers=2, chunk_size=chunk, batch_size=batch)
        assert normalised(other.rows) == normalised(one.rows) and other.summary["batch_size"] == batch
    assert one.summary["workers"] == 1 and two.summary["workers"] == 2
    pytest.importorskip("dask.distributed")
    dask = run_campaign(sc, 6, seed=11, workers=2, engine="dask")
    assert dask.summary["engine"] == "dask-local"
    assert normalised(dask.rows) == normalised(one.rows)


def test_interruption_keeps_finished_samples(tmp_path):
    sc = scenario_from_dict(paper_dict(duration=1.0))

    def stop(done, total):
        raise KeyboardInterrupt

    r = run_campaign(sc, 8, seed=2, workers=1, chunk_size=2, out_dir=tmp_path, on_chunk=stop)
    assert r.interrupted and [row["sample"] for row in r.rows] == [0, 1]
    summary = json.loads((tmp_path / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["samples_finished"] == 2
    with open(tmp_path / "samples.csv") as fh:
        assert len(list(csv.DictReader(fh))) == 2
    # the finished samples are those of an uninterrupted run
    full = run_campaign(sc, 8, seed=2, workers=1)
    assert normalised(r.rows) == normalised(full.rows[:2])


@pytest.mark.skipif(sys.platform == "win32", reason="SIGINT to a process")
def test_sigint_stops_a_cli_campaign_and_keeps_finished_samples(tmp_path):
    path = write_toml(tmp_path / "s.toml", paper_dict(duration=2.0))
    out = tmp_path / "out"
    cmd = [*CLI, "montecarlo", str(path), "--samples", "400", "--seed", "0",
           "--workers", "2", "--chunk-size", "2", "--out", str(out), "--no-progress"]
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, text=True, env=ENV)
    try:
        for line in proc.stderr:  # the first "k/N samples done" line comes after the first finished chunk
            if "samples done" in line:
                break
        os.kill(proc.pid, signal.SIGINT)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == 1, stderr
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and 2 <= summary["samples_finished"] < 400
    with open(out / "samples.csv") as fh:
        assert len(list(csv.DictReader(fh))) == summary["samples_finished"]


def test_shipped_campaign_scenario_draws_valid_samples():
    from cablequad.scenario import load_scenario

    base = load_scenario(Path(__file__).resolve().parents[1] / "scenarios" / "montecarlo_swing.toml")
    spec = parse_montecarlo(base)
    samples = draw_samples(spec, base, 50, seed=1)
    validate_samples(spec, base, samples)  # every sampled scenario is valid input
    angles = np.array([v["initial.swing_angle_deg"] for v in samples.values])
    assert angles.min() >= 0.0 and angles.max() <= 150.0


def test_batched_chunks_give_the_per_sample_outcomes_whatever_the_batch_size():
    # a chunk's samples run as lanes of one compiled loop; the outcomes are those of each sample run alone
    from cablequad.studies.campaigns.worker import run_chunk

    d = paper_dict(duration=1.0)
    d["montecarlo"]["parameters"]["initial.swing_angle_deg"]["high"] = 150.0  # some samples stop: cable_slack
    sc = scenario_from_dict(d)
    spec = parse_montecarlo(sc)
    items = list(enumerate(draw_samples(spec, sc, 7, 4).overrides))
    items.append((7, {"cable.link_masses": [-0.1] * 5}))  # a sample that fails validation: an "error" row
    tol = (spec.position_tolerance, spec.deflection_tolerance_deg)
    alone = run_chunk(sc.raw, tol, 1, items)
    assert {o["termination"] for _, o in alone} >= {"completed", "cable_slack", "error"}
    for size in (None, 3):
        batched = run_chunk(sc.raw, tol, size, items)
        assert [i for i, _ in batched] == [i for i, _ in alone]
        assert normalised([o for _, o in batched]) == normalised([o for _, o in alone])


def test_a_sample_the_batch_refuses_runs_alone_and_the_others_stay_batched(monkeypatch):
    # sample 114 of the shipped campaign's seed 1 has no controller (a drawn mass leaves the paper's gains' closed
    # loop not Hurwitz); in a task of 30 samples it is an error row, and the other 29 still run in the one batch (of the
    # vectorised closed loop: >= 16 lanes) to the rows each gives alone
    from cablequad.simulation import batch
    from cablequad.studies.campaigns import draw_indices
    from cablequad.studies.campaigns.worker import run_chunk

    sc = load_scenario(ROOT / "scenarios" / "montecarlo_swing.toml").with_overrides(**{"simulation.duration": 0.2})
    spec = parse_montecarlo(sc)
    items = list(zip(range(100, 130), draw_indices(spec, sc, range(100, 130), 1).overrides))
    tol = (spec.position_tolerance, spec.deflection_tolerance_deg)
    alone = run_chunk(sc.raw, tol, 1, items)
    assert [i for i, o in alone if o["termination"] == "error"] == [114]
    calls = []
    real = batch.run_batch

    def counted(p, *a, **k):
        trajs = real(p, *a, **k)
        calls.append((len(p), sorted(k["refused"]), sum(t is not None for t in trajs)))
        return trajs

    monkeypatch.setattr(batch, "run_batch", counted)
    batched = run_chunk(sc.raw, tol, None, items)
    assert calls == [(30, [14], 29)]  # one batch: sample 114 (lane 14) left out, the 29 others run together
    assert normalised([o for _, o in batched]) == normalised([o for _, o in alone])


def test_the_default_tasks_are_equal_as_many_a_worker_and_within_the_sample_and_memory_caps():
    from cablequad.simulation.samples import Samples
    from cablequad.studies.campaigns import campaign, default_chunk_size

    sc = load_scenario(ROOT / "scenarios" / "montecarlo_swing.toml")
    short = sc.with_overrides(**{"simulation.duration": 2.0})  # 201 samples a record: the sample cap binds
    assert default_chunk_size(sc, 1000, 2) == 500  # one round: a task a worker
    assert default_chunk_size(short, 1500, 2) == 375  # two rounds of two equal tasks, not 512 + 512 + 476
    assert default_chunk_size(sc, 3, 8) == 1
    assert default_chunk_size(short, 10 ** 6, 2) == campaign.CHUNK_CAP
    for samples in (1, 7, 999, 1025, 4097, 10 ** 6):
        for workers in (1, 2, 3, 16):
            size = default_chunk_size(short, samples, workers)
            tasks = math.ceil(samples / size)
            assert 1 <= size <= campaign.CHUNK_CAP
            assert math.ceil(samples / (workers * campaign.CHUNK_CAP)) * workers >= tasks  # the fewest rounds
    # 40 s recorded every 10 ms (2.7 MB a sample), and a minute recorded every step (40 MB): a task holds what
    # TASK_BYTES allow
    longer = sc.with_overrides(**{"simulation.duration": 40.0})
    fine = sc.with_overrides(**{"simulation.duration": 60.0, "simulation.output_interval": 1e-3})
    for scenario, N in ((longer, 4001), (fine, 60001)):
        record = Samples.nbytes(N, 5, 6)
        size = default_chunk_size(scenario, 10 ** 6, 2)
        assert size * record <= campaign.TASK_BYTES < (size + 1) * record
