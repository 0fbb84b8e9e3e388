"""The stable-baselines3 VecEnv contract and training with PPO, SAC and TD3."""

from functools import partial

import numpy as np
import pytest
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.monitor import Monitor
from stable_baselines3.common.vec_env import DummyVecEnv, VecMonitor, VecNormalize

import cranegym
from cranegym import CraneEnv, CraneVecEnv


def test_same_step_autoreset_with_terminal_observation(short):
    venv = CraneVecEnv(3, **short)
    venv.reset()
    previous = None
    for _ in range(30):
        obs, rewards, dones, infos = venv.step(np.zeros((3, 2), np.float32))
        if not dones.any():
            previous = obs
    assert dones.all() and obs.dtype == np.float32 and rewards.dtype == np.float32
    for i, info in enumerate(infos):
        assert info["TimeLimit.truncated"] is True
        assert CraneEnv.metadata["causes"][info["cause"]] == "time_limit" and info["is_success"] is False
        terminal = info["terminal_observation"]
        assert terminal[-1] == 0.0 and obs[i, -1] == 1.0
        # The terminal observation continues the old episode.
        assert previous is not None and np.abs(terminal[:-1] - previous[i, :-1]).max() < 0.05


def test_termination_is_not_marked_as_truncation(at_target):
    venv = CraneVecEnv(2, **at_target)
    venv.reset()
    for _ in range(30):
        _, _, dones, infos = venv.step(np.zeros((2, 2), np.float32))
    assert dones.all()
    assert all(info["TimeLimit.truncated"] is False and info["is_success"] for info in infos)


def test_matches_dummy_vec_env_of_single_envs(short):
    n = 4
    ours = CraneVecEnv(n, seed=20, **short)
    reference = DummyVecEnv([partial(_seeded, CraneEnv(**short), 20 + i) for i in range(n)])
    obs_a = ours.reset()
    reference.seed(20)
    obs_b = reference.reset()
    np.testing.assert_array_equal(obs_a, obs_b)
    rng = np.random.default_rng(1)
    for _ in range(70):
        actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        a = ours.step(actions)
        b = reference.step(actions)
        np.testing.assert_array_equal(a[0], b[0])
        np.testing.assert_array_equal(a[1], b[1])
        np.testing.assert_array_equal(a[2], b[2])
        for ia, ib in zip(a[3], b[3], strict=True):
            if "terminal_observation" in ib:
                np.testing.assert_array_equal(ia["terminal_observation"], ib["terminal_observation"])
                assert ia["TimeLimit.truncated"] == ib.get("TimeLimit.truncated", False)


def _seeded(env, seed):
    env.reset(seed=seed)
    return env


def test_seed_then_reset_is_deterministic():
    venv = CraneVecEnv(3)
    venv.seed(123)
    a = venv.reset()
    venv.step(np.ones((3, 2), np.float32))
    venv.seed(123)
    b = venv.reset()
    np.testing.assert_array_equal(a, b)
    single, _ = CraneEnv().reset(seed=124)
    np.testing.assert_array_equal(a[1], single)


def test_threads_do_not_change_results():
    results = []
    for threads in (1, 2):
        venv = CraneVecEnv(256, num_threads=threads)
        venv.reset()
        rng = np.random.default_rng(0)
        results.append([venv.step(rng.uniform(-1, 1, (256, 2)).astype(np.float32))[0] for _ in range(50)])
    np.testing.assert_array_equal(np.array(results[0]), np.array(results[1]))


def test_attributes_and_methods():
    venv = CraneVecEnv(3)
    venv.reset()
    episodes = venv.get_attr("episode")
    assert len(episodes) == 3 and set(episodes[0]["params"]) == set(cranegym.parameter_names())
    assert venv.get_attr("render_mode", indices=[1]) == [None]
    assert len(venv.env_method("crane_state", indices=[0, 2])) == 2
    assert venv.env_is_wrapped(Monitor) == [False, False, False]
    venv.set_attr("render_mode", "rgb_array")
    frames = venv.get_images()
    assert len(frames) == 3 and frames[0].shape == (400, 800, 3)
    with pytest.raises(AttributeError, match="no per-env attribute"):
        venv.get_attr("nonexistent")
    with pytest.raises(AttributeError, match="cannot set"):
        venv.set_attr("gravity", 1.0)
    with pytest.raises(AttributeError, match="no env method"):
        venv.env_method("nonexistent")


def test_bad_actions_raise(short):
    venv = CraneVecEnv(2, **short)
    venv.reset()
    with pytest.raises(cranegym.ShapeError, match=r"expected \(2, 2\), got \(2,\)"):
        venv.step(np.zeros(2, np.float32))
    with pytest.raises(cranegym.NonFiniteError):
        venv.step(np.full((2, 2), np.nan, np.float32))
    venv.close()
    with pytest.raises(cranegym.StateError, match="closed"):
        venv.step(np.zeros((2, 2), np.float32))


@pytest.mark.parametrize("algo", [PPO, SAC, TD3])
def test_sb3_algorithms_train_with_vec_normalize_and_monitor(algo, tmp_path):
    venv = VecNormalize(VecMonitor(CraneVecEnv(4, seed=0, task={"time_limit": 20.0})))
    kwargs = {"n_steps": 256, "batch_size": 256} if algo is PPO else {"learning_starts": 200, "buffer_size": 5000, "train_freq": 8}
    model = algo("MlpPolicy", venv, seed=0, device="cpu", policy_kwargs={"net_arch": [32, 32]}, **kwargs)
    model.learn(total_timesteps=2048)
    assert model.num_timesteps >= 2048
    assert len(model.ep_info_buffer) > 0  # VecMonitor saw whole episodes
    model.save(tmp_path / "model")
    venv.save(tmp_path / "vecnormalize.pkl")
    loaded = algo.load(tmp_path / "model", device="cpu")
    action, _ = loaded.predict(venv.reset(), deterministic=True)
    assert action.shape == (4, 2) and np.all(np.abs(action) <= 1.0)
