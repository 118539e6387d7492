"""The vector environments of cablequad.envs.vector: make_vec's entry point, and equality with SyncVectorEnv of the
single environments (observations, rewards, ends, infos bit for bit, over autoresets, either task and action map,
with domain randomisation), in each autoreset mode."""

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode

import cablequad.envs  # noqa: F401  (registers the ids)
from cablequad.envs import CableVectorEnv, PayloadTrackingVectorEnv, SwingDampingVectorEnv
from test_envs import IDS, _randomized_swing

# Short episodes, a tight box and tilt: within a few dozen random actions episodes both terminate and truncate.
ENDS = {"time_limit": 0.15, "max_tilt": 25.0, "box": 0.6}


def _pair(env_id, num_envs, mode=AutoresetMode.NEXT_STEP, threads=None, **options):
    """The vector environment and SyncVectorEnv of the single environments, of the same options."""
    vector = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", autoreset_mode=mode,
                          threads=threads, **options)
    sync = gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync", vector_kwargs={"autoreset_mode": mode},
                        **options)
    return vector, sync


def _assert_infos_equal(mine, theirs, keys=("t", "payload_error")):
    for key in keys:
        np.testing.assert_array_equal(mine[key], theirs[key], err_msg=key)
        np.testing.assert_array_equal(mine[f"_{key}"], theirs[f"_{key}"], err_msg=f"_{key}")


def _assert_samples_equal(mine, theirs):
    assert ("sample" in mine) == ("sample" in theirs)
    if "sample" in theirs:
        np.testing.assert_array_equal(mine["_sample"], theirs["_sample"])
        assert mine["sample"].keys() == theirs["sample"].keys()
        for key, value in theirs["sample"].items():
            assert [np.asarray(v).tolist() for v in mine["sample"][key]] == [np.asarray(v).tolist() for v in value]


def _fly_both(vector, sync, steps, seed, actions_rng):
    """Reset both with ``seed`` and step them with the same uniform random actions; assert every output equal bit
    for bit; return the number of terminations and truncations seen."""
    (obs_v, info_v), (obs_s, info_s) = vector.reset(seed=seed), sync.reset(seed=seed)
    np.testing.assert_array_equal(obs_v, obs_s)
    _assert_infos_equal(info_v, info_s)
    _assert_samples_equal(info_v, info_s)
    ends = np.zeros(2, dtype=int)
    for k in range(steps):
        actions = actions_rng.uniform(-1.0, 1.0, vector.action_space.shape).astype(np.float32)
        mine, theirs = vector.step(actions), sync.step(actions)
        for name, a, b in zip(("observations", "rewards", "terminations", "truncations"), mine[:4], theirs[:4]):
            np.testing.assert_array_equal(a, b, err_msg=f"step {k}: {name}")
            assert a.dtype == b.dtype, name
        _assert_infos_equal(mine[4], theirs[4])
        _assert_samples_equal(mine[4], theirs[4])
        ends += [theirs[2].sum(), theirs[3].sum()]
    return ends


@pytest.mark.parametrize("action", ["wrench", "rotors"])
@pytest.mark.parametrize("env_id", IDS)
def test_the_vector_env_is_sync_vector_env_of_the_single_envs_bit_for_bit(env_id, action):
    """Five copies, seed 11, 60 uniform random actions: the same observations, rewards, terminations, truncations
    and infos as SyncVectorEnv of the single environments with seeds 11 + i, through autoresets after both kinds
    of ends (at least one of each seen)."""
    vector, sync = _pair(env_id, 5, action=action, **ENDS)
    assert isinstance(vector, CableVectorEnv)
    ends = _fly_both(vector, sync, 60, 11, np.random.default_rng(0))
    assert ends[0] > 0 and ends[1] > 0, ends


@pytest.mark.parametrize("env_id", IDS)
def test_with_domain_randomisation_each_copy_flies_its_own_drawn_plant_as_the_single_env(env_id, tmp_path):
    """A [montecarlo] scenario: every episode of every copy draws its plant (the same draws, samples in the infos
    and plants as the single environments'), through autoresets; another seed on the second run."""
    vector, sync = _pair(env_id, 3, scenario=str(_randomized_swing(tmp_path)), **ENDS)
    for seed in (5, 6):
        ends = _fly_both(vector, sync, 40, seed, np.random.default_rng(seed))
        assert ends.sum() > 0
    for i, env in enumerate(sync.envs):
        np.testing.assert_array_equal(vector.unwrapped.sim.params[i].link_masses, env.unwrapped.params.link_masses)


def test_one_copy_and_two_threads_give_the_same_episodes():
    """B = 1 (no parallel loop) and B = 4 on two threads are SyncVectorEnv's, as B = 5 on the default threads."""
    for num_envs, threads in ((1, 1), (4, 2)):
        vector, sync = _pair(IDS[0], num_envs, threads=threads, **ENDS)
        _fly_both(vector, sync, 30, 2, np.random.default_rng(1))


@pytest.mark.parametrize("env_id", IDS)
def test_same_step_autoreset_is_sync_vector_envs(env_id):
    """SAME_STEP: an ended copy is reset in the step that ended it; its last observation and info are in
    final_obs and final_info, equal to SyncVectorEnv's."""
    vector, sync = _pair(env_id, 4, AutoresetMode.SAME_STEP, **ENDS)
    assert vector.metadata["autoreset_mode"] == AutoresetMode.SAME_STEP
    vector.reset(seed=0)
    sync.reset(seed=0)
    rng, seen = np.random.default_rng(3), 0
    for _ in range(40):
        actions = rng.uniform(-1.0, 1.0, (4, 4)).astype(np.float32)
        mine, theirs = vector.step(actions), sync.step(actions)
        for a, b in zip(mine[:4], theirs[:4]):
            np.testing.assert_array_equal(a, b)
        _assert_infos_equal(mine[4], theirs[4])
        assert ("final_obs" in mine[4]) == ("final_obs" in theirs[4])
        if "final_obs" in theirs[4]:
            seen += 1
            np.testing.assert_array_equal(mine[4]["_final_obs"], theirs[4]["_final_obs"])
            for a, b in zip(mine[4]["final_obs"], theirs[4]["final_obs"]):
                assert (a is None and b is None) or np.array_equal(a, b)
            _assert_infos_equal(mine[4]["final_info"], theirs[4]["final_info"])
            np.testing.assert_array_equal(mine[4]["_final_info"], theirs[4]["_final_info"])
    assert seen > 0


def test_disabled_autoreset_and_a_reset_mask_reset_only_the_masked_copies():
    """DISABLED: the caller resets ended copies with options={"reset_mask": mask} (as SyncVectorEnv); the others
    keep their episodes."""
    vector, sync = _pair(IDS[1], 3, AutoresetMode.DISABLED, **ENDS)
    vector.reset(seed=4)
    sync.reset(seed=4)
    rng = np.random.default_rng(4)
    for _ in range(30):
        actions = rng.uniform(-1.0, 1.0, (3, 4)).astype(np.float32)
        mine, theirs = vector.step(actions), sync.step(actions)
        for a, b in zip(mine[:4], theirs[:4]):
            np.testing.assert_array_equal(a, b)
        mask = theirs[2] | theirs[3]
        if mask.any():
            (obs_v, info_v), (obs_s, info_s) = (env.reset(options={"reset_mask": mask.copy()})
                                                for env in (vector, sync))
            np.testing.assert_array_equal(obs_v, obs_s)
            _assert_infos_equal(info_v, info_s)


def test_make_vec_returns_the_batched_spaces_and_metadata():
    for env_id, cls in zip(IDS, (SwingDampingVectorEnv, PayloadTrackingVectorEnv)):
        envs = gym.make_vec(env_id, num_envs=3, vectorization_mode="vector_entry_point", time_limit=0.1)
        single = gym.make(env_id, time_limit=0.1)
        assert type(envs) is cls and envs.num_envs == 3
        assert envs.single_observation_space == single.observation_space
        assert envs.single_action_space == single.action_space
        assert envs.observation_space.shape == (3, *single.observation_space.shape)
        assert envs.action_space.shape == (3, 4) and envs.action_space.dtype == np.float32
        assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
        obs, _ = envs.reset(seed=[1, 2, 3])
        assert obs in envs.observation_space
        envs.close()
        assert envs.closed


def test_bad_arguments_are_refused():
    envs = SwingDampingVectorEnv(2, time_limit=0.1)
    with pytest.raises(RuntimeError, match="reset"):
        envs.step(np.zeros((2, 4), np.float32))
    with pytest.raises(ValueError, match="3 seeds for num_envs = 2"):
        envs.reset(seed=[1, 2, 3])
    with pytest.raises(ValueError, match="reset_mask"):
        envs.reset(options={"reset_mask": np.zeros(2, dtype=bool)})
    with pytest.raises(ValueError, match="num_envs must be an integer >= 1"):
        SwingDampingVectorEnv(0)
