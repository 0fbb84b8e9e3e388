"""The gymnasium single and vector environments."""

import re
import warnings
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from gymnasium.vector import AutoresetMode

import cranegym
from cranegym import CraneEnv, CraneVectorEnv, _native

TIME_LIMIT = CraneEnv.metadata["causes"].index("time_limit")


@pytest.mark.parametrize("env_id", ["cranegym/PolarCrane-v0", "cranegym/TowerCrane-v0"])
def test_gymnasium_checker_passes(env_id):
    env = gym.make(env_id)
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_sb3_checker_passes():
    from stable_baselines3.common.env_checker import check_env as sb3_check_env

    # Every warning the checker gives is a finding: it fails the test.
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        sb3_check_env(CraneEnv(), warn=True)


def test_make_passes_config_and_overrides():
    env = gym.make("cranegym/PolarCrane-v0", config="polar_crane_kinematic", task={"time_limit": 20.0, "axes": "all"})
    assert isinstance(env.unwrapped, CraneEnv)
    assert env.unwrapped.config["drives"]["trolley"]["kind"] == "kinematic"
    assert env.unwrapped.config["task"]["time_limit"] == 20.0
    assert env.action_space.shape == (3,)
    assert env.observation_space.shape == (23,)
    tower = gym.make("cranegym/TowerCrane-v0")
    assert isinstance(tower.unwrapped, CraneEnv)
    assert tower.unwrapped.config["crane"]["rail_radius"] == 50.0


def test_make_vec_uses_the_vector_entry_point():
    envs = gym.make_vec("cranegym/PolarCrane-v0", num_envs=3, vectorization_mode="vector_entry_point", seed=7)
    assert isinstance(envs, CraneVectorEnv)
    assert envs.metadata["autoreset_mode"] == AutoresetMode.NEXT_STEP
    obs, _ = envs.reset()
    assert obs.shape == (3, 22) and obs.dtype == np.float32
    assert envs.observation_space.contains(obs)


def rollout(env, seed, steps, action_seed=0):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    trace = [obs.copy()]
    for _ in range(steps):
        obs, reward, terminated, truncated, _ = env.step(rng.uniform(-1, 1, env.action_space.shape).astype(np.float32))
        trace.append(np.concatenate([np.ravel(obs), np.ravel(reward)]))
        if np.ndim(terminated) == 0 and (terminated or truncated):
            obs, _ = env.reset()
    return trace


def test_same_seed_same_trajectory(short):
    a = rollout(CraneEnv(**short), 3, 100)
    b = rollout(CraneEnv(**short), 3, 100)
    c = rollout(CraneEnv(**short), 4, 100)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not all(np.array_equal(x, y) for x, y in zip(a, c, strict=True))


def test_vector_env_i_is_a_single_env_seeded_seed_plus_i_for_any_thread_count(short):
    n, steps, seed = 5, 80, 11
    actions = np.random.default_rng(0).uniform(-1, 1, (steps, n, 2)).astype(np.float32)
    results = []
    for threads in (1, 2):
        envs = CraneVectorEnv(n, num_threads=threads, autoreset_mode=AutoresetMode.SAME_STEP, **short)
        obs, _ = envs.reset(seed=seed)
        frames = [obs]
        for k in range(steps):
            frames.append(envs.step(actions[k])[0])
        results.append(np.array(frames))
    np.testing.assert_array_equal(results[0], results[1])
    for i in range(n):
        env = CraneEnv(**short)
        obs, _ = env.reset(seed=seed + i)
        single = [obs]
        for k in range(steps):
            obs, _, terminated, truncated, _ = env.step(actions[k, i])
            if terminated or truncated:
                obs, _ = env.reset()
            single.append(obs)
        np.testing.assert_array_equal(results[0][:, i], np.array(single))


def test_per_env_seed_list_matches_single_envs():
    envs = CraneVectorEnv(3)
    obs, _ = envs.reset(seed=[5, 100, 42])
    for i, seed in enumerate([5, 100, 42]):
        single, _ = CraneEnv().reset(seed=seed)
        np.testing.assert_array_equal(obs[i], single)


def test_single_env_episode_end_and_info(at_target):
    env = CraneEnv(**at_target)
    env.reset(seed=0)
    for k in range(100):  # noqa: B007 - k counts the steps, read after the loop
        obs, reward, terminated, truncated, info = env.step(np.zeros(2, np.float32))
        if terminated:
            break
        # Running steps carry the same keys: cause 0 and the episode so far.
        assert info["cause"] == 0 and not info["is_success"] and info["episode_length"] == k + 1
    assert terminated and not truncated
    assert env.metadata["causes"][info["cause"]] == "success" and info["is_success"]
    assert info["episode_length"] == k + 1 == 30  # the 3 s hold at 10 Hz
    assert float(reward) > 40.0  # the settle bonus
    assert info["final_position_error"] < 1e-9 and info["residual_swing"] < 1e-9
    with pytest.raises(cranegym.StateError, match="reset"):
        env.step(np.zeros(2, np.float32))


def test_truncation_is_not_termination(short):
    env = CraneEnv(**short)
    env.reset(seed=1)
    for _ in range(30):
        _, _, terminated, truncated, info = env.step(np.array([0.2, -0.2], np.float32))
    assert truncated and not terminated and env.metadata["causes"][info["cause"]] == "time_limit"


def test_fault_terminates_with_its_cause():
    env = CraneEnv(config="polar_crane_kinematic", task={"swing_limit": 0.006, "swing_tolerance": 0.001})
    env.reset(seed=2)
    for _ in range(200):
        _, reward, terminated, truncated, info = env.step(np.array([0.0, 1.0], np.float32))
        if terminated:
            break
    assert terminated and env.metadata["causes"][info["cause"]] == "swing_limit"
    # The fault costs the worst return of the rest of the episode.
    assert float(reward) < -100.0


def test_next_step_autoreset_ignores_the_reset_steps_action(short):
    a = CraneVectorEnv(2, **short)
    b = CraneVectorEnv(2, **short)
    a.reset(seed=3)
    b.reset(seed=3)
    zeros = np.zeros((2, 2), np.float32)
    for _ in range(30):
        oa, _, _, trunc, infos = a.step(zeros)
        b.step(zeros)
    assert trunc.all()
    assert infos["cause"].tolist() == [TIME_LIMIT, TIME_LIMIT] and infos["_cause"].all()
    assert oa[:, -1].tolist() == [0.0, 0.0]  # the old episodes' last observations
    oa, ra, ta, tra, infos_a = a.step(np.ones((2, 2), np.float32))
    ob, rb, _, _, _ = b.step(-np.ones((2, 2), np.float32))
    np.testing.assert_array_equal(oa, ob)
    assert oa[:, -1].tolist() == [1.0, 1.0]
    assert (ra == 0).all() and not ta.any() and not tra.any() and infos_a == {}


def test_same_step_autoreset_reports_final_obs_and_info(short):
    envs = CraneVectorEnv(2, autoreset_mode="SameStep", **short)
    envs.reset(seed=0)
    for _ in range(30):
        obs, _, term, trunc, infos = envs.step(np.zeros((2, 2), np.float32))
    assert trunc.all() and not term.any()
    assert obs[:, -1].tolist() == [1.0, 1.0]
    assert infos["_final_obs"].all()
    assert infos["final_obs"][0][-1] == 0.0
    assert infos["final_info"]["cause"][1] == TIME_LIMIT and infos["_final_info"].all()
    # The ended envs' top-level infos are their reset's (none), as in SyncVectorEnv.
    assert "cause" not in infos


def assert_infos_equal(ours, theirs, where):
    """Batched infos equal key for key, with the same dtypes (``final_obs``: object arrays)."""
    assert ours.keys() == theirs.keys(), where
    for key, expected in theirs.items():
        got = ours[key]
        if isinstance(expected, dict):
            assert_infos_equal(got, expected, f"{where}, {key}")
            continue
        assert got.dtype == expected.dtype, f"{where}, {key}: {got.dtype} vs {expected.dtype}"
        if expected.dtype == object:
            for a, b in zip(got, expected, strict=True):
                assert (a is None) == (b is None), f"{where}, {key}"
                if b is not None:
                    np.testing.assert_array_equal(a, b)
        else:
            np.testing.assert_array_equal(got, expected, err_msg=f"{where}, {key}")


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_vector_env_equals_a_sync_vector_env_of_single_envs(short, mode):
    n, seed = 3, 21
    ours = CraneVectorEnv(n, autoreset_mode=mode, **short)
    sync = gym.vector.SyncVectorEnv([lambda: CraneEnv(**short) for _ in range(n)], autoreset_mode=mode)
    for mine, theirs in zip(ours.reset(seed=seed), sync.reset(seed=seed), strict=True):
        np.testing.assert_equal(mine, theirs)
    assert ours.np_random_seed == sync.np_random_seed == (seed, seed + 1, seed + 2)
    rng = np.random.default_rng(2)
    for k in range(75):
        if k == 5:
            # Env 0 restarts: its episodes end at other steps than the others'.
            mask = np.array([True, False, False])
            np.testing.assert_array_equal(ours.reset(options={"reset_mask": mask})[0], sync.reset(options={"reset_mask": mask})[0])
        actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        got, expected = ours.step(actions), sync.step(actions)
        for a, b in zip(got[:4], expected[:4], strict=True):
            assert a.dtype == b.dtype
            np.testing.assert_array_equal(a, b, err_msg=f"step {k}")
        assert_infos_equal(got[4], expected[4], f"step {k}")
        if mode == AutoresetMode.DISABLED and (ended := got[2] | got[3]).any():
            np.testing.assert_array_equal(ours.reset(options={"reset_mask": ended})[0], sync.reset(options={"reset_mask": ended})[0])
    assert got[1].dtype == np.float64
    assert ours.np_random_seed == sync.np_random_seed
    for name in ("episode", "render_mode", "config", "observation_space", "np_random_seed"):
        assert ours.get_attr(name) == sync.get_attr(name), name
    for a, b in zip(ours.call("crane_state"), sync.call("crane_state"), strict=True):
        np.testing.assert_array_equal(a, b)


def test_vector_env_call_get_attr_and_set_attr():
    envs = CraneVectorEnv(2, seed=4)
    assert envs.np_random_seed == (4, 5)
    envs.reset(seed=[9, None])
    assert envs.np_random_seed == (9, 5)
    assert envs.call("render") == (None, None)  # no render mode
    envs.set_attr("render_mode", "rgb_array")
    frames = envs.call("render")
    assert len(frames) == 2 and frames[0].shape == (400, 800, 3) and envs.get_attr("render_mode") == ("rgb_array", "rgb_array")
    envs.set_attr("render_mode", [None, None])
    assert envs.render_mode is None
    with pytest.raises(AttributeError, match=r"'np_random'.*available are render, episode"):
        envs.call("np_random")
    with pytest.raises(AttributeError, match=r"cannot set 'config'.*only render_mode"):
        envs.set_attr("config", {})
    with pytest.raises(ValueError, match=r"values: expected one value or 2 \(one per env\), got 3"):
        envs.set_attr("render_mode", [None] * 3)
    with pytest.raises(ValueError, match=r"render_mode: expected None or one of \['rgb_array'\], got 'human'"):
        envs.set_attr("render_mode", "human")


# The attributes a SyncVectorEnv reads off every env that CraneVectorEnv answers for the batch.
SYNC_ATTRIBUTES = ("spec", "metadata", "render_mode", "observation_space", "action_space", "np_random_seed")


@pytest.mark.parametrize(
    "kwargs",
    [{}, {"config": "tower_crane", "task": {"time_limit": 20.0}}, {"render_mode": "rgb_array", "task.axes": "all"}],
    ids=["default", "overrides", "render_mode"],
)
def test_get_attr_answers_as_a_sync_vector_env_of_made_envs(kwargs):
    ours = gym.make_vec("cranegym/PolarCrane-v0", 3, vectorization_mode="vector_entry_point", **kwargs)
    sync = gym.make_vec("cranegym/PolarCrane-v0", 3, vectorization_mode="sync", **kwargs)
    assert isinstance(ours, CraneVectorEnv) and isinstance(sync, gym.vector.SyncVectorEnv)
    ours.reset(seed=7)
    sync.reset(seed=7)
    for name in SYNC_ATTRIBUTES:
        assert ours.get_attr(name) == sync.get_attr(name), name
    # The spec is the id's with the env's arguments, none of the vector's.
    assert ours.get_attr("spec")[0].kwargs == {"config": "polar_crane", **kwargs}
    assert ours.spec is not None and "num_envs" in ours.spec.kwargs


def test_get_attr_answers_as_a_sync_vector_env_of_crane_envs():
    ours = CraneVectorEnv(2, config="polar_crane_kinematic", seed=3)
    sync = gym.vector.SyncVectorEnv([lambda: CraneEnv(config="polar_crane_kinematic") for _ in range(2)])
    sync.reset(seed=3)
    for name in SYNC_ATTRIBUTES:
        assert ours.get_attr(name) == sync.get_attr(name), name
    assert ours.get_attr("spec") == (None, None)
    assert "autoreset_mode" in ours.metadata and "autoreset_mode" not in ours.get_attr("metadata")[0]


def test_get_attr_refuses_what_the_envs_do_not_have():
    with pytest.raises(AttributeError, match=r"no attribute 'unwrapped': available are render, episode, crane_state, spec, metadata"):
        CraneVectorEnv(2).get_attr("unwrapped")


def test_reset_mask_resets_only_masked_envs():
    envs = CraneVectorEnv(3)
    obs0, _ = envs.reset(seed=0)
    for _ in range(5):
        obs, *_ = envs.step(np.full((3, 2), 0.5, np.float32))
    obs1, _ = envs.reset(options={"reset_mask": np.array([False, True, False])})
    np.testing.assert_array_equal(obs1[[0, 2]], obs[[0, 2]])
    assert obs1[1, -1] == 1.0 and obs[1, -1] < 1.0
    with pytest.raises(cranegym.ShapeError, match="reset_mask"):
        envs.reset(options={"reset_mask": np.array([True, False])})


def test_actions_outside_the_box_are_clipped():
    a, b = CraneEnv(), CraneEnv()
    a.reset(seed=9)
    b.reset(seed=9)
    for _ in range(20):
        oa, ra, *_ = a.step(np.array([5.0, -3.0], np.float32))
        ob, rb, *_ = b.step(np.array([1.0, -1.0], np.float32))
    np.testing.assert_array_equal(oa, ob)
    assert ra == rb


@pytest.mark.parametrize(
    ("action", "error", "match"),
    [
        (np.zeros(3, np.float32), cranegym.ShapeError, r"expected \(1, 2\), got \(3,\)"),
        (np.zeros((2, 2), np.float32), cranegym.ShapeError, r"got \(2, 2\)"),
        (np.array(["a", "b"]), TypeError, r"real numeric"),
        (np.array([np.nan, 0.0]), cranegym.NonFiniteError, r"index 0"),
        (np.array([0.0, np.inf]), cranegym.NonFiniteError, r"index 1"),
    ],
)
def test_bad_actions_raise_and_lose_nothing(action, error, match):
    env, reference = CraneEnv(), CraneEnv()
    env.reset(seed=4)
    reference.reset(seed=4)
    with pytest.raises(error, match=match):
        env.step(action)
    np.testing.assert_array_equal(env.step(np.zeros(2))[0], reference.step(np.zeros(2))[0])


def test_float64_and_integer_actions_are_accepted():
    # They act as the float32 actions of the same values: the same trajectory.
    given = [np.array([0.5, -0.5]), [1, 0], np.array([0, -1], np.int64), np.array([0.25, 0.75], np.float16)]
    env, reference = CraneEnv(), CraneEnv()
    env.reset(seed=0)
    reference.reset(seed=0)
    for action in given:
        observation, reward, *_ = env.step(action)
        expected, expected_reward, *_ = reference.step(np.asarray(action, dtype=np.float32))
        np.testing.assert_array_equal(observation, expected)
        assert reward == expected_reward
    np.testing.assert_array_equal(env.crane_state, reference.crane_state)
    # ... and they did move the crane: the second env stood still.
    still = CraneEnv()
    still.reset(seed=0)
    for _ in given:
        still.step(np.zeros(2, np.float32))
    assert not np.array_equal(env.crane_state, still.crane_state)


def test_step_before_reset_and_after_close():
    env = CraneEnv()
    with pytest.raises(cranegym.StateError, match="reset"):
        env.step(np.zeros(2, np.float32))
    env.reset()
    env.close()
    with pytest.raises(cranegym.StateError, match="closed"):
        env.step(np.zeros(2, np.float32))
    envs = CraneVectorEnv(2)
    envs.close()
    with pytest.raises(cranegym.StateError, match="closed"):
        envs.step(np.zeros((2, 2), np.float32))


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"task": {"time_limt": 3.0}}, r"unknown field `time_limt`.*time_limit"),
        ({"crane": {"payload_mass": -1.0}}, r"crane.payload_mass.*> 0, got -1"),
        ({"task.swing_limit": 0.0}, r"task.swing_limit"),
        ({"randomize": {"payload_mass": {"uniform": [5.0, 1.0]}}}, r"low <= high"),
        ({"task": {"axes": "four"}}, r"four"),
        ({"sim": {"substeps": 1.5}}, r"substeps|integer"),
    ],
)
def test_invalid_configs_raise_config_error(overrides, match):
    with pytest.raises(cranegym.ConfigError, match=match):
        CraneEnv(**overrides)
    with pytest.raises(cranegym.ConfigError, match=match):
        CraneVectorEnv(2, **overrides)


def test_unconvertible_override_and_missing_file():
    with pytest.raises(TypeError, match="task: time_limit"):
        CraneEnv(task={"time_limit": None})
    with pytest.raises(FileNotFoundError, match="nope.toml"):
        CraneEnv(config="nope.toml")


def test_config_file_with_base(tmp_path):
    path = tmp_path / "light.toml"
    path.write_text('base = "polar_crane"\nname = "light"\n[randomize]\npayload_mass = 2.0e4\n')
    env = CraneEnv(config=str(path))
    assert env.config["name"] == "light"
    env.reset(seed=0)
    assert env.episode["params"]["payload_mass"] == 2.0e4


def test_randomization_is_per_episode_and_within_bounds():
    env = CraneEnv()
    masses, ropes = [], []
    for seed in range(50):
        env.reset(seed=seed)
        masses.append(env.episode["params"]["payload_mass"])
        ropes.append(env.crane_state[2])
    assert 2.0e4 <= min(masses) and max(masses) <= 2.17e5 and np.std(masses) > 3e4
    assert 5.0 <= min(ropes) and max(ropes) <= 30.0 and np.std(ropes) > 4.0


def test_observation_noise_changes_only_the_observation():
    clean = CraneEnv()
    noisy = CraneEnv(task={"observation_noise": 0.01})
    oc, _ = clean.reset(seed=1)
    on, _ = noisy.reset(seed=1)
    assert not np.array_equal(oc, on) and np.abs(oc - on).max() < 0.1
    np.testing.assert_array_equal(clean.crane_state, noisy.crane_state)


def test_rgb_array_rendering():
    env = CraneEnv(render_mode="rgb_array")
    env.reset(seed=0)
    env.step(np.ones(2, np.float32))
    frame = env.render()
    assert frame is not None and frame.shape == (400, 800, 3) and frame.dtype == np.uint8
    assert frame.std() > 10  # something was drawn
    # The frame shows the state: the same state draws the same frame, a
    # moved crane another, and both views change (top: the bridge slews and
    # the trolley runs; side: the rope swings).
    np.testing.assert_array_equal(env.render(), frame)
    for _ in range(30):
        env.step(np.ones(2, np.float32))
    moved = env.render()
    changed = np.any(moved != frame, axis=2)
    assert changed[:, :400].sum() > 500 and changed[:, 400:].sum() > 500
    # The trolley's marker (tab:orange) moved in the top view.
    orange = np.array([255, 127, 14])

    def trolley(image):
        return np.argwhere(np.all(image[:, :400] == orange, axis=2)).mean(axis=0)

    assert np.abs(trolley(moved) - trolley(frame)).max() > 2.0


def docstring_table(section: str) -> list[list[str]]:
    """The rows of the first table under ``## section`` of CraneEnv's docstring, cells stripped (header and rule left out)."""
    text = (CraneEnv.__doc__ or "").split(f"## {section}\n", 1)[1].split("\n    ## ", 1)[0]
    lines = [line.strip() for line in text.splitlines() if line.strip().startswith("|")]
    return [[cell.strip() for cell in line.strip("|").split("|")] for line in lines[2:]]


def test_the_docstring_observation_table_is_the_native_one():
    # Each row names its entries (``name``); its Num is their index, or a range of them.
    options = {
        "privileged": True,
        "action_mode": "residual",
        "residual": {"base": "time_optimal"},
        "error_filter": {"enabled": True},
        "anemometer": {"enabled": True},
    }
    batch = _native.Batch("polar_crane", overrides={"task": options})
    documented: dict[int, str] = {}
    for num, observation, *_ in docstring_table("Observation Space"):
        first, _, last = num.partition("-")
        names = re.findall(r"``(\w+)``", observation.split(" (")[0])
        documented.update(zip(range(int(first), int(last or first) + 1), names, strict=True))
    assert list(documented.values()) == batch.observation_names
    assert list(documented) == list(range(batch.observation_size))
    assert f"``Box(-1, 1, ({_native.Batch().observation_size},), float32)``" in (CraneEnv.__doc__ or "")


def test_the_docstring_reward_terms_are_the_reward_config():
    # Every weight of RewardConfig is in the table and the formula, with the default preset's value.
    reward = cranegym.load_config("polar_crane")["task"]["reward"]
    doc = CraneEnv.__doc__ or ""
    formula = re.search(r"``r = -\((.*?)\) / W``", doc)
    assert formula is not None
    rows = docstring_table("Rewards")
    assert sorted(row[1].strip("`") for row in rows) == sorted(key for key in reward if key.endswith("_weight"))
    for symbol, key, _term, default in rows:
        assert symbol.strip("`") in formula.group(1), symbol
        assert float(default.split()[0]) == reward[key.strip("`")], key
    # The training presets that shape the reward all set the time cost the table names.
    for preset in ("ppo", "polar_residual", "tower_residual"):
        assert "time_weight = 1.0" in (Path(__file__).resolve().parents[1] / "configs" / "train" / f"{preset}.toml").read_text()
