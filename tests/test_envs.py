"""The Gymnasium environments of cablequad.envs: the checker, vectorisation, seeding, the maps, the episode ends."""

from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cablequad.envs  # noqa: F401  (registers the ids)
from cablequad.envs import PayloadTracking, SwingDamping
from cablequad.simulation.rotors import Rotors
from cablequad.studies.campaigns import CampaignError

IDS = ["cablequad/SwingDamping-v0", "cablequad/PayloadTracking-v0"]
SHORT = {"time_limit": 0.5}  # episodes long enough for the checks, short enough for the suite


def _fly_baseline(env, seed):
    obs, _ = env.reset(seed=seed)
    policy = env.baseline()
    total, info = 0.0, {}
    while True:
        obs, reward, terminated, truncated, info = env.step(env.action_of(*policy(env.sim.t, env.sim.state)))
        total += reward
        if terminated or truncated:
            return total, terminated, info


@pytest.mark.filterwarnings("ignore:.*Box observation space m:UserWarning")  # velocities are unbounded: inf is right
@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_checker_passes(env_id):
    env = gym.make(env_id, **SHORT)
    check_env(env.unwrapped, skip_render_check=True)


@pytest.mark.parametrize("env_id", IDS)
def test_sync_vector_env_steps_four_copies(env_id):
    envs = gym.make_vec(env_id, num_envs=4, vectorization_mode="sync", **SHORT)
    obs, _ = envs.reset(seed=7)
    assert obs.shape == (4, envs.single_observation_space.shape[0]) and obs.dtype == np.float32
    assert len({o.tobytes() for o in obs}) == 4  # each copy draws its own episode
    for _ in range(3):
        obs, reward, terminated, truncated, _ = envs.step(envs.action_space.sample())
    assert reward.shape == (4,) and np.all(np.isfinite(reward))
    envs.close()


@pytest.mark.parametrize("cls", [SwingDamping, PayloadTracking])
def test_the_same_seed_gives_the_same_episode(cls):
    """reset(seed) draws with self.np_random: the same seed and actions give the same observations, bit for bit;
    another seed another start."""
    env = cls(**SHORT)
    actions = np.random.default_rng(0).uniform(-0.2, 0.2, (20, 4)).astype(np.float32)

    def episode(seed):
        out = [env.reset(seed=seed)[0]]
        out += [env.step(a)[0] for a in actions]
        return np.array(out)

    first, again, other = episode(3), episode(3), episode(4)
    np.testing.assert_array_equal(first, again)
    assert not np.array_equal(first[0], other[0])


def test_action_map_and_its_inverse():
    """a = (-1, 0, 0, 0) is zero thrust, (1, ...) f_max = 2 hover thrusts, a_j = +-1 the moment bound; action_of
    inverts the map (to float32 round-off)."""
    env = SwingDamping()
    hover = env.params.hover_thrust
    np.testing.assert_allclose(env.action_of(0.0, np.zeros(3)), [-1, 0, 0, 0])
    np.testing.assert_allclose(env.action_of(2 * hover, [0.5, -0.5, 0.25]), [1, 1, -1, 0.5])
    np.testing.assert_allclose(env.action_of(hover, np.zeros(3)), [0, 0, 0, 0], atol=1e-7)  # float32
    np.testing.assert_array_equal(env.action_of(10 * hover, [9, -9, 0]), [1, 1, -1, 0])  # clipped


def test_observation_is_the_state_with_the_position_error():
    env = SwingDamping()
    obs, _ = env.reset(seed=1)
    s = env.sim.state
    expected = np.concatenate([s.x - env.x_d, s.v, s.R.ravel(), s.Omega, s.q.ravel(), s.omega.ravel()])
    np.testing.assert_allclose(obs, expected, rtol=1e-6, atol=1e-7)  # float32 of the float64 state
    assert obs.shape == (18 + 6 * 5,)


@pytest.mark.filterwarnings("ignore:.*Box observation space m:UserWarning")  # as above
def test_any_number_of_links_from_a_scenario_file():
    env = SwingDamping("scenarios/single_pendulum.toml", **SHORT)
    obs, _ = env.reset(seed=0)
    assert env.n == 1 and obs.shape == (24,)
    check_env(env, skip_render_check=True)


def test_truncation_at_the_time_limit():
    env = SwingDamping(time_limit=0.05, max_swing=0.0)
    env.reset(seed=0)
    ends = [env.step(env.a_hover)[2:4] for _ in range(5)]
    assert ends == [(False, False)] * 4 + [(False, True)]


def test_a_full_roll_moment_tips_the_body_and_terminates_with_the_penalty():
    env = SwingDamping(max_swing=0.0)
    env.reset(seed=0)
    for _ in range(200):
        _, reward, terminated, truncated, _ = env.step(np.array([0.0, 1.0, 0.0, 0.0], np.float32))
        if terminated:
            break
    assert terminated and not truncated and reward < -env.crash_penalty
    assert env.sim.state.R[2, 2] <= env.cos_tilt or np.any(env.sim.state.q[:, 2] <= 0)


def test_the_geometric_baseline_brings_the_swinging_payload_to_rest_and_beats_random_actions():
    """The paper's controller (through CompiledPolicy at 100 Hz) damps a 60 deg swing: the payload ends within 2 cm
    of its target after 10 s (the integral terms remove the disturbances' offset) and its return is far above a
    random policy's, which crashes."""
    env = SwingDamping(max_swing=60.0)
    total, terminated, info = _fly_baseline(env, seed=5)
    assert not terminated and info["payload_error"] < 0.02
    env.reset(seed=5)
    random_total = 0.0
    while True:
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        random_total += reward
        if terminated or truncated:
            break
    assert total > random_total + 5.0


def test_the_baseline_of_a_chain_other_than_the_papers_is_its_lqr_design():
    """A one-link scenario without a geometric controller (``single_pendulum.toml``, open loop): the paper's five
    link gains do not apply, the baseline is the LQR design of its own model and damps a 40 deg swing to 2 cm."""
    env = SwingDamping(scenario=Path(__file__).resolve().parents[1] / "scenarios" / "single_pendulum.toml",
                       max_swing=40.0)
    _, terminated, info = _fly_baseline(env, seed=3)
    assert env._baseline_config().gains == "lqr"
    assert not terminated and info["payload_error"] < 0.02


def test_tracking_draws_a_feasible_reference_and_the_baseline_follows_it():
    env = PayloadTracking(time_limit=3.0)
    total, terminated, info = _fly_baseline(env, seed=2)
    assert env.reference is not None and not terminated
    assert info["payload_error"] < 0.05  # m: the flat feed-forward's tracking after 3 s


def _randomized_swing(tmp_path):
    """scenarios/montecarlo_swing.toml without its swing-angle key (the environment draws the initial state)."""
    text = Path("scenarios/montecarlo_swing.toml").read_text()
    kept = "\n".join(line for line in text.splitlines() if not line.startswith('"initial.swing_angle_deg"'))
    (tmp_path / "dr.toml").write_text(kept)
    return tmp_path / "dr.toml"


@pytest.mark.parametrize("cls", [SwingDamping, PayloadTracking])
def test_domain_randomisation_draws_the_plant_of_each_episode_from_the_seed(cls, tmp_path):
    """With a [montecarlo] table every reset draws the payload mass and the disturbance with self.np_random: the same
    seed gives the same draws and plant bit for bit, another seed others; the plant flown is the drawn one."""
    env = cls(_randomized_swing(tmp_path), **SHORT)
    draws = {}
    for seed in (3, 4, 3):
        _, info = env.reset(seed=seed)
        sample = info["sample"]
        assert set(sample) == {"cable.link_masses", "environment.force_disturbance"}
        np.testing.assert_array_equal(env.sim.params.link_masses, sample["cable.link_masses"])
        np.testing.assert_array_equal(env.sim.params.force_disturbance, sample["environment.force_disturbance"])
        assert env.params is env.sim.params
        np.testing.assert_array_equal(env.a_hover, env.action_of(env.params.hover_thrust, np.zeros(3)))
        if seed in draws:
            assert draws[seed] == sample
        draws[seed] = sample
    assert draws[3]["cable.link_masses"][-1] != draws[4]["cable.link_masses"][-1]  # the payload's mass
    assert draws[3]["environment.force_disturbance"] != draws[4]["environment.force_disturbance"]
    assert np.all(0.02 <= np.array(draws[4]["cable.link_masses"]))  # the table's clip = [0.02, 0.3] kg


@pytest.mark.filterwarnings("ignore:.*Box observation space m:UserWarning")  # as above
def test_gymnasium_checker_passes_with_domain_randomisation(tmp_path):
    check_env(SwingDamping(_randomized_swing(tmp_path), **SHORT), skip_render_check=True)


def test_randomize_false_flies_the_base_scenario(tmp_path):
    env = SwingDamping(_randomized_swing(tmp_path), randomize=False, **SHORT)
    _, info = env.reset(seed=3)
    assert env.randomization is None and "sample" not in info
    np.testing.assert_array_equal(env.sim.params.link_masses, [0.1] * 5)


def test_a_key_the_environment_sets_itself_is_refused_at_construction():
    """montecarlo_swing.toml samples initial.swing_angle_deg: the environment draws the initial state itself."""
    with pytest.raises(CampaignError, match=r'montecarlo\.parameters\["initial\.swing_angle_deg"\]: is not sampled '
                                            r"by an environment"):
        SwingDamping("scenarios/montecarlo_swing.toml")


def test_randomize_true_needs_a_montecarlo_table():
    with pytest.raises(CampaignError, match=r"scenario\.montecarlo: missing; randomize=True"):
        SwingDamping(randomize=True)


# ---- rotor actions -------------------------------------------------------------------------------------------
@pytest.mark.filterwarnings("ignore:.*Box observation space m:UserWarning")  # velocities are unbounded: inf is right
@pytest.mark.parametrize("env_id", IDS)
def test_gymnasium_checker_passes_with_rotor_actions(env_id):
    check_env(gym.make(env_id, action="rotors", **SHORT).unwrapped, skip_render_check=True)


def test_rotor_action_map_and_its_inverse():
    """a_i = -1 commands T_min, +1 T_max, 0 their mean, per rotor (ideal rotors: the recorded produced thrust is
    the command); action_of is B^-1 [f; M] mapped back (float32 round-off), clipped."""
    rotors = Rotors(tau=0.0, thrust_min=0.5, thrust_max=4.5)
    env = SwingDamping(action="rotors", rotors=rotors, **SHORT)
    env.reset(seed=0)
    env.step(np.array([-1.0, 1.0, 0.0, 0.5], dtype=np.float32))
    produced = env.sim.trajectory()
    np.testing.assert_allclose(produced.f[0], 0.5 + 4.5 + 2.5 + 3.5, rtol=1e-15)
    np.testing.assert_allclose(produced.M[0], rotors.B[1:] @ [0.5, 4.5, 2.5, 3.5], rtol=0, atol=1e-15)
    f, M = 9.0, np.array([0.05, -0.03, 0.01])
    T = rotors.allocate(f, M)
    np.testing.assert_allclose(env.action_of(f, M), 2 * (T - 0.5) / 4.0 - 1, atol=1e-7)  # float32
    np.testing.assert_array_equal(env.action_of(100.0, np.zeros(3)), np.ones(4))  # clipped
    with pytest.raises(ValueError, match="action must be 'wrench' or 'rotors'"):
        SwingDamping(action="motors")


def test_with_ideal_rotors_the_rotor_env_flies_as_the_wrench_env():
    """The same (f, M) as a wrench action and, through action_of, as rotor commands to ideal rotors (no lag, limits
    far off): the same plant up to the float32 round-off of the two action maps (1e-7 relative of the inputs;
    2e-8 m measured after 50 steps, bound 1e-6 m)."""
    ideal = Rotors(tau=0.0, thrust_min=0.0, thrust_max=20.0)
    wrench, rotor = SwingDamping(**SHORT), SwingDamping(action="rotors", rotors=ideal, **SHORT)
    wrench.reset(seed=1)
    rotor.reset(seed=1)
    rng = np.random.default_rng(0)
    for _ in range(50):
        f, M = wrench.params.hover_thrust * (1 + 0.05 * rng.uniform(-1, 1)), 0.01 * rng.uniform(-1, 1, 3)
        wrench.step(wrench.action_of(f, M))
        rotor.step(rotor.action_of(f, M))
    np.testing.assert_allclose(rotor.sim.state.x, wrench.sim.state.x, rtol=0, atol=1e-6)


def test_the_baseline_through_the_rotors_damps_the_swing():
    """The geometric controller through the paper's rotors (20 ms lag, 0..6 N): the 60 deg swing of seed 5 ends
    within 2 cm of the target, as without rotors (4.9 mm measured for both), and beats random actions."""
    env = SwingDamping(action="rotors")
    total, terminated, info = _fly_baseline(env, seed=5)
    assert not terminated and info["payload_error"] < 0.02, info
    env.reset(seed=5)
    random_total, done = 0.0, False
    while not done:
        _, reward, terminated, truncated, _ = env.step(env.action_space.sample())
        random_total += reward
        done = terminated or truncated
    assert total > random_total + 5.0, (total, random_total)


def test_the_training_example_evaluates_its_baselines_without_the_rl_extra():
    """examples/train_swing_damping.py imports without stable-baselines3 (it is imported in main) and its
    evaluation flies the geometric baseline through either action map on its one-link plant (the returns of
    seeds 0 and 1 above a random policy's; the training itself is not run here: it needs the rl extra)."""
    import importlib.util

    path = Path(__file__).resolve().parents[1] / "examples" / "train_swing_damping.py"
    spec = importlib.util.spec_from_file_location("train_swing_damping", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    scenario = str(path.with_name("swing_damping_1link.toml"))
    for action in ("wrench", "rotors"):
        env = module.make_env(scenario, action).unwrapped
        assert env.action == action
        good = module.evaluate(env, 2, module.geometric)
        bad = module.evaluate(env, 2, module.random_actions)
        assert np.all(good > bad), (action, good, bad)
