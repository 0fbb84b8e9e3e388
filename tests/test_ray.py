"""RLlib on the native batch and Tune sweeps of the training presets, on a local Ray this module starts and stops."""

import csv
import math
import signal

import numpy as np
import pytest
import ray
from conftest import tiny_preset
from gymnasium.vector import SyncVectorEnv

from agents import train
from agents import tune as sweeps
from cranegym import ENV_IDS, CraneEnv, CraneVectorEnv, cli, evaluation
from cranegym.rllib import RunnerSeeds, algorithm_config

IDS = ["cranegym/PolarCrane-v0", "cranegym/TowerCrane-v0"]
# A preset small enough for a trial of a few seconds: 8 envs, 2048 steps,
# the selection on 8 nominal scenarios after every 1024 steps.
TINY_PRESET = tiny_preset(2048)
TWO_LEARNING_RATES = "[tune]\nhyperparameters.learning_rate = { grid_search = [1.0e-4, 1.0e-3] }\n"


@pytest.fixture(scope="module", autouse=True)
def local_ray():
    # address="local": a new instance even when the machine runs a cluster.
    ray.init(address="local", num_cpus=2, include_dashboard=False, log_to_driver=False)
    yield
    ray.shutdown()


def ppo(env_id, **kwargs):
    """One PPO iteration = 256 env steps over 8 envs, one epoch of two minibatches."""
    return algorithm_config(env_id, num_envs_per_env_runner=8, **kwargs).training(
        train_batch_size_per_learner=256, minibatch_size=128, num_epochs=1
    )


@pytest.mark.parametrize("env_id", IDS)
def test_one_ppo_iteration_samples_the_train_batch_on_the_native_batch(env_id):
    algo = ppo(env_id, task={"action_repeat": 5}).build_algo()
    try:
        env = algo.env_runner.env.unwrapped
        assert type(env) is CraneVectorEnv and env.num_envs == 8
        # env_config reached the env: the override and the id's preset.
        assert env.config["task"]["action_repeat"] == 5
        assert env.config == CraneVectorEnv(1, config=ENV_IDS[env_id], task={"action_repeat": 5}).config
        result = algo.train()
        sampled = result["env_runners"]["num_env_steps_sampled"]
        # Whole vector steps until 256 are reached; a step that autoresets an env samples nothing for it.
        assert 256 <= sampled < 256 + 8
        assert result["env_runners"]["num_env_steps_sampled_lifetime"] == sampled
        losses = result["learners"]["default_policy"]
        for key in ("total_loss", "policy_loss", "vf_loss", "entropy", "mean_kl_loss"):
            assert math.isfinite(losses[key]), (key, losses[key])
    finally:
        algo.stop()


def test_one_sac_iteration_trains_on_the_native_batch():
    config = algorithm_config(IDS[0], "sac", num_envs_per_env_runner=4).training(
        num_steps_sampled_before_learning_starts=64,
        train_batch_size_per_learner=32,
        replay_buffer_config={"type": "EpisodeReplayBuffer", "capacity": 10_000},
    )
    algo = config.build_algo()
    try:
        assert type(algo.env_runner.env.unwrapped) is CraneVectorEnv
        # Iterations sample until the 64 steps before learning starts are in the buffer, then update.
        for _ in range(20):
            losses = algo.train().get("learners", {}).get("default_policy", {})
            if "qf_loss" in losses:
                break
        assert algo.env_runner.num_env_steps_sampled_lifetime >= 64
        for key in ("qf_loss", "policy_loss", "alpha_loss"):
            assert math.isfinite(losses[key]), (key, losses[key])
    finally:
        algo.stop()


def test_remote_env_runners_hold_native_batches_and_rllib_sync_the_single_envs():
    for native, expected in ((True, CraneVectorEnv), (False, SyncVectorEnv)):
        algo = ppo(IDS[0], num_env_runners=1, native=native).build_algo()
        try:
            (kind,) = algo.env_runner_group.foreach_env_runner(
                lambda runner: (
                    type(runner.env.unwrapped),
                    runner.env.unwrapped.num_envs,
                    [type(e.unwrapped) for e in getattr(runner.env.unwrapped, "envs", [])],
                ),
                local_env_runner=False,
            )
        finally:
            algo.stop()
        assert kind[0] is expected and kind[1] == 8
        assert kind[2] == ([] if native else [CraneEnv] * 8)


def first_observations(algo):
    episodes = algo.env_runner.sample(num_timesteps=64, explore=True)
    return np.concatenate([e.get_observations() for e in episodes]), np.concatenate([e.get_actions() for e in episodes])


def test_same_seed_and_layout_sample_the_same_trajectories():
    runs = []
    for seed in (7, 7, 8):
        algo = ppo(IDS[0], seed=seed).build_algo()
        try:
            runs.append(first_observations(algo))
        finally:
            algo.stop()
    np.testing.assert_array_equal(runs[0][0], runs[1][0])
    np.testing.assert_array_equal(runs[0][1], runs[1][1])
    assert not np.array_equal(runs[0][0][:8], runs[2][0][:8])


def test_runner_seeds_give_every_runner_and_vector_index_its_own_stream():
    # RLlib seeds runner w with seed + w; runner w's env i starts from (seed + w) * num_envs + i.
    starts = []
    for worker in (1, 2):
        env = RunnerSeeds(CraneVectorEnv(4))
        observations, _ = env.reset(seed=7 + worker)
        reference = [CraneEnv().reset(seed=(7 + worker) * 4 + i)[0] for i in range(4)]
        np.testing.assert_array_equal(observations, np.stack(reference))
        starts.append(observations)
    rows = np.concatenate(starts)
    assert len({row.tobytes() for row in rows}) == 8


def test_env_config_errors_name_the_key():
    with pytest.raises(ValueError, match=r"env_id: 'CartPole-v1', expected one of"):
        algorithm_config("CartPole-v1")
    with pytest.raises(ValueError, match=r"algorithm: 'dqn', expected one of \['ppo', 'sac'\]"):
        algorithm_config(IDS[0], "dqn")
    with pytest.raises(Exception, match="no_such_section"):
        ppo(IDS[0], no_such_section={"x": 1}).build_algo()


def write_preset(tmp_path, text):
    path = tmp_path / "tiny.toml"
    path.write_text(text)
    return train.load_preset(str(path))


def test_a_two_trial_sweep_writes_both_run_folders_with_their_scores(tmp_path):
    preset = write_preset(tmp_path, TINY_PRESET + TWO_LEARNING_RATES)
    interrupt = signal.getsignal(signal.SIGINT)
    results = sweeps.sweep(preset, samples=1, out=str(tmp_path / "sweep"))
    assert len(results) == 2 and not results.errors
    assert signal.getsignal(signal.SIGINT) is interrupt  # Tune's handler does not outlive the sweep
    assert sorted(r.config["hyperparameters.learning_rate"] for r in results) == [1.0e-4, 1.0e-3]
    folders = [sweeps.run_folder(preset, r) for r in results]
    for result, folder in zip(results, folders, strict=True):
        assert result.metrics["timesteps"] == 2048
        for name in ("model.zip", "vecnormalize.pkl", "policy.json", "selection.csv", "learning_curve.csv", "last/policy.json"):
            assert (folder / name).is_file(), folder / name
        # The reported score is the kept row of the folder's selection, and re-evaluating the kept policy gives it again.
        kept = [row for row in csv.DictReader((folder / "selection.csv").open()) if row["kept"] == "True"][-1]
        assert result.metrics["success_rate"] == float(kept["nominal_success_rate"])
        metrics, _, _, _, _ = evaluation.run_controller("nominal", folder, 8, train.SELECTION_SEED, traced=0)
        assert result.metrics["success_rate"] == float(np.mean(metrics[:, evaluation.METRIC_NAMES.index("success_rate")]))
    best = sweeps.best_result(results)

    def score(result):
        return result.metrics["success_rate"], -result.metrics["settle_time"]

    assert all(score(best) >= score(r) for r in results)
    # `cranegym evaluate --controllers` takes the run folders.
    arguments = ["evaluate", "--suites", "nominal", "--episodes", "2", "--out", str(tmp_path / "eval"), "--controllers", *map(str, folders)]
    assert cli.main(arguments) == 0
    names = {row["controller"] for row in csv.DictReader((tmp_path / "eval" / "results.csv").open())}
    assert names == {f.name for f in folders}


@pytest.mark.parametrize(
    ("tune_table", "message"),
    [
        ("", r"has no \[tune\] search space"),
        ("[tune]\nname = { choice = ['a', 'b'] }\n", r"tune.name: section 'name' cannot be swept; expected one of \["),
        (
            "[tune]\nhyperparameters.learnin_rate = { choice = [1.0e-4] }\n",
            r"tune.hyperparameters.learnin_rate: not an argument of stable_baselines3.PPO; expected one of \[.*'learning_rate'",
        ),
        (
            "[tune]\npolicy.net_arc = { choice = [[8]] }\n",
            r"tune.policy.net_arc: policy has no key 'net_arc'; expected one of \['activation', 'net_arch'\]",
        ),
        (
            "[tune]\nhyperparameters.learning_rate = { normal = [0.0, 1.0] }\n",
            r"tune.hyperparameters.learning_rate: unknown kind 'normal'; expected one of \['choice', 'grid_search'",
        ),
        ("[tune]\nhyperparameters.learning_rate = 0.001\n", r"tune.hyperparameters.learning_rate = 0.001: expected a table with one of"),
        ("[tune]\nhyperparameters.learning_rate = { loguniform = [0.0, 1.0e-3] }\n", r"loguniform = \[0.0, 0.001\] \}: expected 0 < low"),
        (
            "[tune]\nhyperparameters.gamma = { uniform = [0.99, 0.9] }\n",
            r"tune.hyperparameters.gamma = \{ uniform = \[0.99, 0.9\] \}: expected low < high",
        ),
        ("[tune]\nhyperparameters.n_epochs = { randint = [1.5, 4] }\n", r"randint = \[1.5, 4\] \}: expected 2 integers, \[low, high\]"),
        ("[tune]\nhyperparameters.clip_range = { choice = [] }\n", r"choice = \[\] \}: expected a non-empty list"),
        (
            "[tune]\nenv_overrides.task.no_such_key = { choice = [1.0] }\n",
            r"tune.env_overrides.task.no_such_key = 1.0: the preset does not build with it: ConfigError: "
            r"(?s:.*)unknown field `no_such_key`, expected one of `time_limit`",
        ),
        (
            "[tune]\nhyperparameters.batch_size = { choice = [256, 1] }\n",
            r"tune.hyperparameters.batch_size = 1: the preset does not build with it",
        ),
    ],
)
def test_a_bad_search_space_fails_before_any_trial(tmp_path, tune_table, message):
    preset = write_preset(tmp_path, TINY_PRESET + tune_table)
    with pytest.raises(ValueError, match=message):
        sweeps.sweep(preset, samples=1, out=str(tmp_path / "sweep"))
    assert not (tmp_path / "sweep").exists()


def test_a_bad_preset_fails_before_any_trial(tmp_path):
    with pytest.raises(ValueError, match=r"unknown keys \['tunes'\]"):
        write_preset(tmp_path, TINY_PRESET + "[tunes]\n")
    preset = write_preset(tmp_path, TINY_PRESET + TWO_LEARNING_RATES)
    with pytest.raises(ValueError, match="samples: 0, expected at least 1"):
        sweeps.sweep(preset, samples=0, out=str(tmp_path / "sweep"))
    assert not (tmp_path / "sweep").exists()


def test_a_trial_uses_no_more_torch_threads_than_ray_reserves_it():
    preset = train.load_preset("ppo")
    assert preset["torch_threads"] == 2
    assert sweeps.trial_preset(preset, 1)["torch_threads"] == 1
    assert sweeps.trial_preset(preset, 0.5)["torch_threads"] == 1
    assert sweeps.trial_preset(preset, 4)["torch_threads"] == 2
    assert sweeps.trial_preset(train.load_preset("sac"), 4)["torch_threads"] == 1


@pytest.mark.parametrize("name", ["ppo", "polar_residual", "tower_residual"])
def test_the_presets_search_spaces_build(name):
    preset = train.load_preset(name)
    space, candidates = sweeps.search_space(preset)
    assert set(space) == set(candidates) and space
    sweeps.preflight(preset, candidates)
