"""Wind and drag from a scenario file: the keys of issue 13, their one-line errors, the recorded wind, the energy
balance in summary.json, the stepping simulator's gusts, and Monte Carlo sampling of the new keys."""

import numpy as np
import pytest

from cablequad import Simulator, simulate
from cablequad.scenario import scenario_from_toml_text
from cablequad.simulation.trajectory import Trajectory
from cablequad.studies.campaigns import draw_samples, parse_montecarlo
from cablequad.studies.campaigns.sampling import validate_samples
from helpers import ROOT, cablequad, read_json

GUSTS = ROOT / "scenarios" / "wind_gusts.toml"
BASE = """
[vehicle]
mass = 0.5
inertia = [0.557e-2, 0.557e-2, 1.05e-2]
{vehicle}
[cable]
link_masses = [0.1, 0.1, 0.1]
link_lengths = [0.2, 0.2, 0.2]
{cable}
[environment]
{environment}
[simulation]
duration = 0.5
"""
CONTRACT = dict(vehicle="drag = [0.1, 0.1, 0.2]", cable="drag = [0.0, 0.0, 0.05]",
                environment='wind = [5.0, 0.0, 0.0]\n[environment.turbulence]\nmodel = "dryden"\n'
                            "sigma = [1.0, 1.0, 0.5]\nlength_scale = [200.0, 200.0, 50.0]\nseed = 0")


def _text(**parts) -> str:
    return BASE.format(**{**dict(vehicle="", cable="", environment=""), **parts})


def test_the_issues_keys_build_the_model():
    sc = scenario_from_toml_text(_text(**CONTRACT))
    p = sc.params
    assert np.array_equal(p.vehicle_drag, [0.1, 0.1, 0.2]) and np.array_equal(p.cable_drag, [0.0, 0.0, 0.05])
    assert np.array_equal(p.wind.mean, [5.0, 0.0, 0.0])
    assert p.wind.turbulence is not None and p.wind.turbulence.seed == 0
    assert np.array_equal(p.wind.turbulence.sigma, [1.0, 1.0, 0.5])
    assert np.array_equal(p.wind.turbulence.length_scale, [200.0, 200.0, 50.0])
    # the validated data gives the scenario back
    assert scenario_from_toml_text(_text(**CONTRACT)) == sc


def test_defaults_are_calm_air_without_drag():
    p = scenario_from_toml_text(_text()).params
    assert not p.has_drag and not p.wind.active and np.array_equal(p.cable_drag, np.zeros(3))


BAD = {
    "cable drag negative": (dict(cable="drag = [0.0, 0.0, -0.1]"), "scenario.cable.drag[2]: must be >= 0, got -0.1"),
    "cable drag length": (dict(cable="drag = [0.0, 0.1]"), "scenario.cable.drag: must have one entry per link (n = 3"),
    "vehicle drag negative": (dict(vehicle="drag = [0.1, -0.2, 0.0]"),
                              "scenario.vehicle.drag[1]: must be >= 0, got -0.2"),
    "vehicle drag length": (dict(vehicle="drag = [0.1, 0.2]"), "scenario.vehicle.drag: must have exactly 3 entries"),
    "wind length": (dict(environment="wind = [5.0, 0.0]"), "scenario.environment.wind: must have exactly 3 entries"),
    "turbulence without wind": (dict(environment="[environment.turbulence]\nsigma = [1.0, 1.0, 0.5]\n"
                                                 "length_scale = [200.0, 200.0, 50.0]"),
                                "scenario.environment.turbulence: needs a non-zero environment.wind"),
    "unknown model": (dict(environment='wind = [5.0, 0.0, 0.0]\n[environment.turbulence]\nmodel = "karman"\n'
                                       "sigma = [1.0, 1.0, 0.5]\nlength_scale = [200.0, 200.0, 50.0]"),
                      "scenario.environment.turbulence.model: must be 'dryden'"),
    "zero length scale": (dict(environment="wind = [5.0, 0.0, 0.0]\n[environment.turbulence]\n"
                                           "sigma = [1.0, 1.0, 0.5]\nlength_scale = [200.0, 0.0, 50.0]"),
                          "scenario.environment.turbulence.length_scale[1]: must be > 0, got 0"),
    "negative sigma": (dict(environment="wind = [5.0, 0.0, 0.0]\n[environment.turbulence]\n"
                                        "sigma = [1.0, -1.0, 0.5]\nlength_scale = [200.0, 200.0, 50.0]"),
                       "scenario.environment.turbulence.sigma[1]: must be >= 0"),
    "fractional seed": (dict(environment="wind = [5.0, 0.0, 0.0]\n[environment.turbulence]\n"
                                         "sigma = [1.0, 1.0, 0.5]\nlength_scale = [200.0, 200.0, 50.0]\nseed = 1.5"),
                        "scenario.environment.turbulence.seed:"),
}


@pytest.mark.parametrize("case", sorted(BAD))
def test_bad_wind_and_drag_keys_exit_2_in_one_line_naming_the_field(case, tmp_path):
    parts, expected = BAD[case]
    path = tmp_path / "s.toml"
    path.write_text(_text(**parts))
    r = cablequad("simulate", path, "--out", tmp_path / "out")
    lines = r.stderr.strip().splitlines()
    assert r.returncode == 2 and len(lines) == 1, r.stderr
    assert lines[0].startswith(f"cablequad: {path}: {expected}"), lines[0]
    assert not (tmp_path / "out").exists()


def test_simulate_records_the_wind_and_keeps_the_energy_balance(tmp_path):
    r = cablequad("simulate", GUSTS, "--out", tmp_path)
    assert r.returncode == 0, r.stderr
    summary = read_json(tmp_path / "summary.json")
    tr = Trajectory.load_npz(tmp_path / "trajectory.npz")
    w = tr.extra["wind"]
    print(f"wind_gusts.toml: energy residual {summary['energy']['max_energy_balance_error_J']:.2e} J "
          f"({summary['energy']['max_energy_balance_error_relative']:.2e} relative); wind mean {w.mean(axis=0)}, "
          f"std {w.std(axis=0)} m/s")
    assert w.shape == (len(tr), 3)
    # 10 s of gusts with tau = L / V = 40 s and 10 s: the gust wanders by about sigma around the mean
    assert np.all(np.abs(w.mean(axis=0) - [5.0, 0.0, 0.0]) < 3 * np.array([1.0, 1.0, 0.5]))
    assert np.all(w.std(axis=0) > 0)
    # RKMK4 on the rough Dryden gust is of order 2: ~3e-8 relative here (tests/test_wind.py measures it)
    assert summary["energy"]["max_energy_balance_error_relative"] < 1e-6
    # the tensions read back from the file use the recorded wind (drag depends on it): the run's own
    again = simulate(scenario_from_toml_text(GUSTS.read_text()))
    assert np.allclose(tr.tension, again.tension, rtol=0, atol=1e-12)
    assert np.array_equal(again.extra["wind"], w)


def test_a_calm_run_records_no_wind(tmp_path):
    tr = simulate(scenario_from_toml_text(_text()))
    assert "wind" not in tr.extra


def test_the_simulator_sees_the_batch_runs_gusts():
    # The Simulator builds its table as it goes (twice as long each time); the gusts are the batch run's,
    # and so is the motion, to round-off.
    text = _text(**CONTRACT).replace("duration = 0.5", "duration = 5.0")
    sc = scenario_from_toml_text(text)
    batch = simulate(sc)
    sim = Simulator(sc)
    sim.reset()
    f = sc.params.hover_thrust
    for _ in range(50):
        sim.step(f, (0.0, 0.0, 0.0), 0.1)
    tr = sim.trajectory()
    assert np.allclose(tr.extra["wind"], batch.extra["wind"][::10], rtol=0, atol=1e-14)
    # the batch run's open-loop default is hover thrust at every stage: the same inputs
    assert np.max(np.abs(tr.x - batch.x[::10])) < 1e-12


def test_montecarlo_samples_the_wind_and_drag_keys():
    text = _text(**CONTRACT) + """
[montecarlo.parameters]
"environment.wind" = { dist = "uniform", low = [2.0, -1.0, 0.0], high = [8.0, 1.0, 0.0] }
"cable.drag" = { dist = "uniform", low = 0.0, high = 0.1 }
"vehicle.drag" = { dist = "normal", mean = [0.1, 0.1, 0.2], std = 0.02, clip = [0.0, 1.0] }
"environment.turbulence.sigma" = { dist = "uniform", low = 0.0, high = 2.0 }
"""
    sc = scenario_from_toml_text(text)
    spec = parse_montecarlo(sc)
    samples = draw_samples(spec, sc, 8, seed=3)
    validate_samples(spec, sc, samples)
    # a choice among integer seeds stays integer: each sample its own gusts
    seeds = scenario_from_toml_text(_text(**CONTRACT) + """
[montecarlo.parameters]
"environment.turbulence.seed" = { dist = "choice", values = [0, 1, 2, 3] }
""")
    spec = parse_montecarlo(seeds)
    drawn = draw_samples(spec, seeds, 6, seed=0)
    validate_samples(spec, seeds, drawn)
    assert all(type(v["environment.turbulence.seed"]) is int for v in drawn.values)
    one = sc.with_overrides(**{"environment.wind": [6.0, 0.5, 0.0], "cable.drag": [0.0, 0.02, 0.1]})
    assert np.array_equal(one.params.wind.mean, [6.0, 0.5, 0.0])
    assert np.array_equal(one.params.cable_drag, [0.0, 0.02, 0.1])


# ------------------------------------------------------------------------------------------ the experiment
def test_the_experiment_flies_its_plant_in_the_wind_of_its_environment_table(tmp_path):
    from cablequad.errors import ScenarioError
    from cablequad.studies.experiment import ExperimentConfig, run_experiment

    air = dict(environment={"wind": (3.0, 0.0, 0.0), "turbulence": {"sigma": (0.5, 0.5, 0.2),
                                                                     "length_scale": (50.0, 50.0, 10.0), "seed": 2}},
               vehicle={"drag": (0.1, 0.1, 0.2)}, cable={"links": 2, "cable_mass": 0.01, "drag": (0.0, 0.02)})
    cfg = ExperimentConfig(timing={"duration": 0.5}, **air)
    plant = cfg.plant_params()
    np.testing.assert_array_equal(plant.vehicle_drag, [0.1, 0.1, 0.2])
    np.testing.assert_array_equal(plant.cable_drag, [0.0, 0.02])
    np.testing.assert_array_equal(plant.wind.mean, [3.0, 0.0, 0.0])
    assert plant.wind.turbulence is not None and not cfg.params.has_drag  # the design model is in still air
    traj = run_experiment(cfg, cfg.case_II).trajectory
    wind = traj.extra["wind"]
    assert wind.shape == (len(traj), 3) and np.ptp(wind[:, 0]) > 0.0  # gusts on the 3 m/s mean
    # the same vehicle in still air records no wind and flies another path
    calm = run_experiment(ExperimentConfig(timing={"duration": 0.5}, cable={"links": 2, "cable_mass": 0.01}),
                          cfg.case_II).trajectory
    assert "wind" not in calm.extra and not np.allclose(calm.x, traj.x)
    with pytest.raises(ScenarioError, match=r"cable\.drag: must have one entry per simulated mass \(links = 2\)"):
        ExperimentConfig(cable={"links": 2, "cable_mass": 0.01, "drag": (0.1,)})
    with pytest.raises(ScenarioError, match=r"environment\.turbulence: needs a non-zero environment\.wind"):
        ExperimentConfig(environment={"turbulence": {"sigma": (1.0, 1.0, 1.0), "length_scale": (1.0, 1.0, 1.0)}})
