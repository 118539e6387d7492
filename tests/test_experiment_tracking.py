"""The Sec. 6 experiment flying a payload reference (``[reference]`` in the experiment file): Case II with the flat
feed-forward against Case I following the point the cable's length above the payload's reference, through the
full sensor / estimator / 120 Hz chain and with the true state; the refusals of bad and infeasible references."""

import numpy as np
import pytest

from cablequad.control.tracking import feedforward_table, nominal
from cablequad.errors import ScenarioError
from cablequad.simulation.io import read_npz
from cablequad.studies.experiment import ExperimentConfig, load_experiment, run_cases, run_experiment, summary
from helpers import ROOT, cablequad, read_json

TRACK = ROOT / "scenarios" / "experiment_track.toml"
E3 = np.array([0.0, 0.0, 1.0])


def tracking_config(duration=6.0, **tables) -> ExperimentConfig:
    """The shipped tracking experiment, shortened."""
    cfg = load_experiment(TRACK, duration=duration)
    return cfg.with_(**tables) if tables else cfg


def test_cli_flies_the_reference_and_case_II_beats_case_I(tmp_path):
    out = tmp_path / "track"
    res = cablequad("experiment", "--scenario", TRACK, "--out", out, "--duration", "6", timeout=300)
    assert res.returncode == 0, res.stderr
    assert "payload |x_n - y_d|" in res.stdout and "payload RMS error ratio II/I" in res.stdout
    s = read_json(out / "summary.json")
    assert s["reference"]["kind"] == "lissajous" and "x_desired_steps" not in s
    rms = {c: s[c]["tracking"]["payload_rms_after_settle"] for c in ("case_I", "case_II")}
    print(f"payload RMS after 3 s (estimator chain, 6 s): Case I {rms['case_I']:.4f} m, Case II {rms['case_II']:.4f} m")
    # Measured (seed 0): Case I 0.45 m, Case II 0.029 m, ratio 0.063; 0.2 leaves a factor 3 for other seeds.
    assert rms["case_II"] <= 0.2 * rms["case_I"]
    assert s["payload_rms_after_settle_ratio_II_over_I"] == pytest.approx(rms["case_II"] / rms["case_I"])
    for case in ("case_I", "case_II"):
        d = read_npz(out / case / "trajectory.npz")  # what `cablequad plot` and `view` read
        t, extra = d["t"], d["extra"]
        assert extra["payload_desired"].shape == extra["x_desired"].shape == (t.size, 3)
        assert extra["settle_time"] == 3.0
        # The reference is the file's figure-8, y(t) = (sin 0.6 t, 0.5 sin 1.2 t, 0).
        yd = np.stack([np.sin(0.6 * t), 0.5 * np.sin(1.2 * t), 0 * t], axis=1)
        np.testing.assert_allclose(extra["payload_desired"], yd, atol=1e-12)  # round-off of sin only


def test_case_I_follows_the_point_the_cable_length_above_the_reference():
    cfg = tracking_config(duration=1.0)
    tr = run_experiment(cfg, cfg.case_I, "case_I").trajectory
    np.testing.assert_allclose(tr.extra["x_desired"], tr.extra["payload_desired"] - 0.7 * E3, atol=1e-15)


def test_runs_start_on_the_reference():
    cfg = tracking_config(duration=0.5)
    for case in ("case_I", "case_II"):
        tr = run_experiment(cfg, getattr(cfg, case), case).trajectory
        # Sample 0 is the initial state: the plant's flat state, so the payload is on y_d(0) to round-off.
        assert np.linalg.norm(tr.payload[0] - tr.extra["payload_desired"][0]) <= 1e-12
    # Case II's x_desired is the flat quadrotor position, where the run starts.
    np.testing.assert_allclose(tr.x[0], tr.extra["x_desired"][0], atol=1e-12)


def test_with_the_true_state_case_II_stays_on_the_reference():
    # No estimation error: only the 120 Hz zero-order hold of the flat inputs and the 20 ms motor lag remain.
    cfg = tracking_config(duration=6.0)
    cfg = cfg.with_(estimator=cfg.estimator.with_(true_state=True))
    s = summary(cfg, run_cases(cfg))
    tk = s["case_II"]["tracking"]
    print(f"true state, 6 s: Case I RMS {s['case_I']['tracking']['payload_rms']:.4f} m, Case II RMS "
          f"{tk['payload_rms']:.2e} m (max {tk['payload_max']:.2e} m)")
    assert tk["payload_max"] <= 5e-4  # measured 7e-5 m; the hold and lag errors are O(1/120 s) of 0.8 m/s^2
    assert s["case_II"]["rms_velocity_estimate_error_m_s"] == 0.0  # the controller saw the truth
    assert tk["payload_rms"] <= 1e-3 * s["case_I"]["tracking"]["payload_rms"]


def test_a_flexible_cable_plant_flies_the_reference_on_its_own_flat_start():
    cfg = ExperimentConfig(cable={"links": 3, "cable_mass": 0.006}, reference={"kind": "circle", "radius": 1.0,
                                                                            "period": 6.0},
                           timing={"duration": 2.0})
    cfg.check_reference()
    tr = run_experiment(cfg, cfg.case_II, "case_II").trajectory
    assert tr.termination.value == "completed", tr.message
    assert tr.q.shape[1] == 3
    assert np.linalg.norm(tr.payload[0] - tr.extra["payload_desired"][0]) <= 1e-12


def _write(tmp_path, text):
    f = tmp_path / "exp.toml"
    f.write_text(text)
    return f


def test_a_bad_reference_key_is_one_line_with_exit_2(tmp_path):
    f = _write(tmp_path, '[reference]\nkind = "lissajous"\namplitude = [1.0, 0.5, 0.0]\n'
                         'angular_frequency = [0.6, 1.2, 0.0]\namplitud = 1.0\n')
    res = cablequad("experiment", "--scenario", f, "--out", tmp_path / "o", timeout=120)
    assert res.returncode == 2
    assert res.stderr.count("\n") == 1 and res.stderr.startswith(f"cablequad: {f}: experiment.reference.amplitud:")
    f = _write(tmp_path, '[reference]\nkind = "spiral"\n')
    res = cablequad("experiment", "--scenario", f, "--out", tmp_path / "o", timeout=120)
    assert res.returncode == 2 and res.stderr.count("\n") == 1 and "experiment.reference" in res.stderr


def test_a_manoeuvre_beside_a_reference_is_refused(tmp_path):
    f = _write(tmp_path, '[manoeuvre]\ninitial_swing_deg = 10.0\n[reference]\nkind = "circle"\nradius = 1.0\n'
                         'period = 6.0\n')
    with pytest.raises(ScenarioError, match=r"experiment\.manoeuvre: not used with a \[reference\]"):
        load_experiment(f)


def test_an_infeasible_reference_is_refused_with_the_tracking_line(tmp_path):
    # Payload bobbing 1 m at 4 rad/s: it would fall faster than g (16 m/s^2 down), the cable goes slack.
    table = {"kind": "lissajous", "amplitude": [0.0, 0.0, 1.0], "angular_frequency": [0.0, 0.0, 4.0]}
    f = _write(tmp_path, '[reference]\nkind = "lissajous"\namplitude = [0.0, 0.0, 1.0]\n'
                         'angular_frequency = [0.0, 0.0, 4.0]\n')
    cfg = ExperimentConfig(reference=table)
    with pytest.raises(ScenarioError) as caught:  # the line control.tracking writes for the design model
        feedforward_table(nominal(cfg.params), cfg.design_reference(cfg.bound_reference()), cfg.duration, 1 / 120)
    line = str(caught.value)
    assert line.startswith("reference: link 1 tension reaches 0 at t = ")
    res = cablequad("experiment", "--scenario", f, "--out", tmp_path / "o", timeout=120)
    assert res.returncode == 2
    assert res.stderr == f"cablequad: {f}: experiment.{line}\n"


def test_a_python_reference_is_read_relative_to_the_experiment_file(tmp_path):
    (tmp_path / "path8.py").write_text(
        "import numpy as np\n"
        "def figure8(t):\n"
        "    k = np.arange(7)[:, None]\n"
        "    a, w = np.array([1.0, 0.5, 0.0]), np.array([0.6, 1.2, 0.0])\n"
        "    return a * w ** k * np.sin(w * t + k * np.pi / 2)\n")
    f = _write(tmp_path, '[timing]\nduration = 1.0\n[reference]\nkind = "python"\nfunction = "path8.py:figure8"\n')
    cfg = load_experiment(f)
    lis = tracking_config(duration=1.0)
    a = run_experiment(cfg, cfg.case_II, "case_II").trajectory
    b = run_experiment(lis, lis.case_II, "case_II").trajectory
    # The same curve as the shipped lissajous: the same feed-forward to round-off of the two formulas.
    np.testing.assert_allclose(a.extra["x_desired"], b.extra["x_desired"], atol=1e-12)
