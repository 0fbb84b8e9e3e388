"""Pickling and deep copies: a copy of any in-process env continues its
original's trajectory bit for bit; remote envs refuse with a clear error."""

import copy
import pickle

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.vector import AutoresetMode
from test_envs import assert_infos_equal

import cranegym
from cranegym import ConfigError, CraneEnv, CraneVecEnv, CraneVectorEnv, RemoteVecEnv, RemoteVectorEnv, StateError, _native

COPIES = {"pickle": lambda env: pickle.loads(pickle.dumps(env)), "deepcopy": copy.deepcopy}
# Episodes of 50 steps, so that a few hundred steps cross several ends.
SHORT = {"time_limit": 5.0}
# Everything an env carries beyond its crane: an embedded shaped operator,
# noise drawn from the env's stream, a delay line.
STATEFUL = {**SHORT, "action_mode": "residual", "observation_noise": 0.01, "action_delay": 2}


def step_twins(original, twin, steps):
    """Steps a single env and its copy alike, resetting both at episode ends; returns the number of ends."""
    ends = 0
    for k in range(steps):
        action, twin_action = original.action_space.sample(), twin.action_space.sample()
        np.testing.assert_array_equal(twin_action, action, err_msg=f"step {k}: the action spaces' streams")
        expected, got = original.step(action), twin.step(action)
        np.testing.assert_array_equal(got[0], expected[0], err_msg=f"step {k}")
        assert got[1:4] == expected[1:4], f"step {k}"
        np.testing.assert_equal(got[4], expected[4], err_msg=f"step {k}")
        if expected[2] or expected[3]:
            ends += 1
            # Unseeded: each continues its own (copied) stream.
            np.testing.assert_array_equal(twin.reset()[0], original.reset()[0], err_msg=f"reset after step {k}")
    return ends


@pytest.mark.parametrize("how", COPIES)
@pytest.mark.parametrize("env_id", ["cranegym/PolarCrane-v0", "cranegym/TowerCrane-v0"])
def test_a_made_env_copied_mid_episode_continues_bit_for_bit(env_id, how):
    original = gym.make(env_id, task=SHORT)
    original.reset(seed=3)
    original.action_space.seed(4)
    for _ in range(20):
        original.step(original.action_space.sample())
    twin = COPIES[how](original)
    assert step_twins(original, twin, 160) >= 2
    # gymnasium's generator of the env was copied too.
    assert twin.unwrapped.np_random.random() == original.unwrapped.np_random.random()


@pytest.mark.parametrize("how", COPIES)
def test_a_residual_env_with_noise_delay_and_rendering_continues_bit_for_bit(how):
    original = CraneEnv(task=STATEFUL, render_mode="rgb_array")
    original.reset(seed=8)
    original.action_space.seed(9)
    for _ in range(30):
        original.step(original.action_space.sample())
    twin = COPIES[how](original)
    # The copy has envs of its own: stepping it leaves the original where it was.
    before = original.crane_state
    twin.step(np.zeros(2, dtype=np.float32))
    np.testing.assert_array_equal(original.crane_state, before)
    twin = COPIES[how](original)
    assert step_twins(original, twin, 120) >= 2
    assert twin.episode == original.episode
    # The payload path drawn so far came along.
    np.testing.assert_array_equal(twin.render(), original.render())


def test_an_env_copied_at_an_episode_end_still_needs_a_reset():
    env = CraneEnv(task=SHORT)
    env.reset(seed=1)
    while not any(env.step(np.ones(2, dtype=np.float32))[2:4]):
        pass
    for twin in (copy.deepcopy(env), pickle.loads(pickle.dumps(env))):
        with pytest.raises(StateError, match=r"call reset\(\) before step\(\)"):
            twin.step(np.zeros(2, dtype=np.float32))


def test_an_env_pickled_before_its_first_reset_works():
    original = gym.make("cranegym/PolarCrane-v0", task=SHORT)
    twin = pickle.loads(pickle.dumps(original))
    np.testing.assert_array_equal(twin.reset(seed=5)[0], original.reset(seed=5)[0])
    original.action_space.seed(6)
    twin.action_space.seed(6)
    assert step_twins(original, twin, 60) >= 1


def step_vector_twins(original, twin, steps, rng):
    """Steps a vector env and its copy alike (resetting ended envs without autoreset); returns the number of ends."""
    ends = 0
    for k in range(steps):
        actions = rng.uniform(-1.0, 1.0, original.action_space.shape).astype(np.float32)
        expected, got = original.step(actions), twin.step(actions)
        for a, b in zip(got[:4], expected[:4], strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"step {k}")
        assert_infos_equal(got[4], expected[4], f"step {k}")
        done = expected[2] | expected[3]
        ends += int(done.sum())
        if original.autoreset_mode == AutoresetMode.DISABLED and done.any():
            options = {"reset_mask": done}
            np.testing.assert_array_equal(twin.reset(options=options)[0], original.reset(options=options)[0])
    return ends


@pytest.mark.parametrize("how", COPIES)
@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_a_vector_env_copied_mid_episode_continues_bit_for_bit(mode, how):
    n = 4
    original = CraneVectorEnv(n, seed=2, autoreset_mode=mode, task=STATEFUL)
    original.reset()
    rng = np.random.default_rng(0)
    for _ in range(25):
        actions = rng.uniform(-1.0, 1.0, original.action_space.shape).astype(np.float32)
        done = np.logical_or(*original.step(actions)[2:4])
        if mode == AutoresetMode.DISABLED and done.any():
            original.reset(options={"reset_mask": done})
    twin = COPIES[how](original)
    assert twin.autoreset_mode == mode
    assert step_vector_twins(original, twin, 110, rng) >= 2 * n


def test_a_vector_env_copied_before_its_first_reset_starts_from_its_seed():
    original = CraneVectorEnv(3, seed=12, task=SHORT)
    twin = copy.deepcopy(original)
    np.testing.assert_array_equal(twin.reset()[0], original.reset()[0])
    assert step_vector_twins(original, twin, 60, np.random.default_rng(1)) >= 3


def step_sb3_twins(original, twin, steps, rng):
    """Steps an SB3 VecEnv and its copy alike; returns the number of ends."""
    ends = 0
    for k in range(steps):
        actions = rng.uniform(-1.0, 1.0, (original.num_envs, 2)).astype(np.float32)
        expected, got = original.step(actions), twin.step(actions)
        for a, b in zip(got[:3], expected[:3], strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"step {k}")
        np.testing.assert_equal([dict(i) for i in got[3]], [dict(i) for i in expected[3]], err_msg=f"step {k}")
        ends += int(expected[2].sum())
    return ends


@pytest.mark.parametrize("how", COPIES)
def test_an_sb3_vec_env_continues_bit_for_bit(how):
    n = 4
    original = CraneVecEnv(n, seed=5, task=STATEFUL)
    rng = np.random.default_rng(2)
    # Copied before the first reset, then mid-episode.
    twin = COPIES[how](original)
    np.testing.assert_array_equal(twin.reset(), original.reset())
    step_sb3_twins(original, twin, 15, rng)
    twin = COPIES[how](original)
    assert step_sb3_twins(original, twin, 110, rng) >= 2 * n


def test_a_batch_restores_only_its_own_snapshot():
    batch = _native.Batch("polar_crane", 3, 0, 1, "next_step", {"task": STATEFUL})
    snapshot = batch.snapshot()
    restored = _native.Batch.restore(batch.config_toml, None, "same_step", snapshot)
    assert restored.snapshot() == snapshot
    other = _native.Batch("polar_crane", 3, 0, 1, "next_step", {"task": SHORT})
    for config, data, message in [
        (batch.config_toml, b"garbage", "7 bytes without the snapshot header"),
        (batch.config_toml, snapshot[:-1], "corrupt bytes"),
        (batch.config_toml, snapshot + b"\0", "followed by 1 more bytes"),
        (other.config_toml, snapshot, "a snapshot of a batch of another config"),
    ]:
        with pytest.raises(ConfigError, match=f"invalid value for `snapshot`: .*{message}"):
            _native.Batch.restore(config, 1, "next_step", data)
    with pytest.raises(ConfigError, match="autoreset mode `sometimes`"):
        _native.Batch.restore(batch.config_toml, 1, "sometimes", snapshot)


def test_a_closed_env_cannot_be_copied():
    env = CraneVectorEnv(2)
    env.close()
    with pytest.raises(StateError, match="closed"):
        pickle.dumps(env)


@pytest.fixture(scope="module")
def service():
    with cranegym.server(threads=1) as name:
        yield name


@pytest.mark.parametrize("make", [RemoteVecEnv, RemoteVectorEnv])
def test_a_remote_env_refuses_to_be_pickled_or_copied(service, make):
    env = make(2, service=service)
    for how in COPIES.values():
        with pytest.raises(TypeError, match="live in the server process.*pickle a CraneVectorEnv or CraneVecEnv"):
            how(env)
    # The refusal costs nothing: the session goes on.
    env.reset()
    env.close()
