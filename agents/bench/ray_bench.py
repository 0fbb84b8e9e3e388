"""Ray figures, side by side in one run (``make bench-ray``).

1. RLlib sampling throughput (env steps/s, the env runners' ``sample()``
   with the PPO module's exploration): each env runner on one native batch
   (:mod:`cranegym.rllib`) against RLlib's default, a gymnasium
   ``SyncVectorEnv`` of single ``CraneEnv``\\ s, at 1 and 2 remote env
   runners; and the time of one vector ``env.step`` (RLlib's
   ``env_step_timer``), the part of sampling the env is.
2. A Tune sweep's wall time against the same trials one after another
   (:func:`agents.train.train` in this process): the ``ppo`` preset made
   small, a grid of learning rates.
3. A short RLlib PPO run on ``cranegym/PolarCrane-v0`` with the ``ppo``
   preset's reward and decision interval (through ``env_config``): the mean
   episode return per iteration.

The machine is shared and noisy: read the ratios. Usage: ``python -m
agents.bench.ray_bench [--envs 64] [--steps 4096] [--trials 4] [--iterations 15]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import tempfile
import time
from pathlib import Path

import ray

from agents import train
from agents import tune as sweeps
from cranegym import merge_overrides
from cranegym.rllib import algorithm_config

ENV_ID = "cranegym/PolarCrane-v0"


def sampling(native: bool, runners: int, envs: int, steps: int, repeats: int = 3) -> tuple[float, float]:
    """Env steps/s of ``runners`` remote env runners sampling ``steps`` each in parallel (median of ``repeats``).

    Also returns the mean time [s] of one vector ``env.step``.
    """
    algo = algorithm_config(ENV_ID, num_env_runners=runners, num_envs_per_env_runner=envs, native=native).build_algo()
    try:

        def sample(runner, steps=steps):
            return sum(len(episode) for episode in runner.sample(num_timesteps=steps, explore=True))

        group = algo.env_runner_group
        group.foreach_env_runner(sample, local_env_runner=False)  # warm-up
        rates = []
        for _ in range(repeats):
            start = time.perf_counter()
            sampled = sum(group.foreach_env_runner(sample, local_env_runner=False))
            rates.append(sampled / (time.perf_counter() - start))
        step_time = statistics.mean(group.foreach_env_runner(lambda runner: runner.metrics.peek("env_step_timer"), local_env_runner=False))
        return statistics.median(rates), step_time
    finally:
        algo.stop()


def small_ppo(trials: int, timesteps: int) -> dict:
    """The ``ppo`` preset with 16 envs, an update every 1024 steps, one selection on 50 nominal scenarios.

    Its search space: a grid of ``trials`` learning rates.
    """
    preset = sweeps.with_values(
        train.load_preset("ppo"),
        {
            "num_envs": 16,
            "total_timesteps": timesteps,
            "hyperparameters.n_steps": 64,
            "hyperparameters.batch_size": 256,
            "selection.every": timesteps,
            "selection.suites": ["nominal"],
            "selection.episodes": 50,
        },
    )
    rates = [1.0e-4 * 10 ** (k / max(trials - 1, 1)) for k in range(trials)]
    preset["tune"] = {"hyperparameters": {"learning_rate": {"grid_search": rates}}}
    return preset


def sweep_versus_sequence(trials: int, timesteps: int) -> tuple[float, float]:
    preset = small_ppo(trials, timesteps)
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        results = sweeps.sweep(preset, samples=1, out=str(Path(folder) / "sweep"))
        swept = time.perf_counter() - start
        assert len(results) == trials
        start = time.perf_counter()
        for k, rate in enumerate(preset["tune"]["hyperparameters"]["learning_rate"]["grid_search"]):
            train.train(sweeps.with_values(preset, {"hyperparameters.learning_rate": rate}), Path(folder) / f"sequence_{k}", progress=False)
        sequence = time.perf_counter() - start
    return swept, sequence


def learning_curve(iterations: int) -> list[tuple[int, int, int, float]]:
    """(iteration, env steps, episodes so far, mean episode return) of an RLlib PPO run with the ``ppo`` preset's env settings."""
    preset = train.load_preset("ppo")
    env_kwargs = merge_overrides(preset["env_overrides"], preset["controller"])
    config = algorithm_config(ENV_ID, num_envs_per_env_runner=32, **env_kwargs).training(
        train_batch_size_per_learner=4096, minibatch_size=512, num_epochs=5, lr=3.0e-4, gamma=0.99, lambda_=0.95
    )
    algo = config.build_algo()
    rows = []
    try:
        for iteration in range(1, iterations + 1):
            runners = algo.train()["env_runners"]
            steps, episodes = int(runners["num_env_steps_sampled_lifetime"]), int(runners["num_episodes_lifetime"])
            rows.append((iteration, steps, episodes, float(runners.get("episode_return_mean", float("nan")))))
            print(f"  iteration {rows[-1][0]}: {rows[-1][1]} env steps, {rows[-1][2]} episodes, mean return {rows[-1][3]:.1f}", flush=True)
    finally:
        algo.stop()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--envs", type=int, default=64, help="envs per env runner")
    parser.add_argument("--steps", type=int, default=4096, help="env steps per env runner per timed sample")
    parser.add_argument("--trials", type=int, default=4)
    parser.add_argument("--trial-timesteps", type=int, default=65_536, help="steps per trial (outlasting a trial's process start)")
    parser.add_argument("--iterations", type=int, default=15, help="PPO iterations of the learning curve")
    args = parser.parse_args()
    ray.init(address="local", num_cpus=os.cpu_count(), include_dashboard=False, log_to_driver=False)
    print(f"Ray {ray.__version__}, {os.cpu_count()} CPUs, {args.envs} envs per env runner, {args.steps} steps per runner per sample")

    rates = {(native, runners): sampling(native, runners, args.envs, args.steps) for runners in (1, 2) for native in (True, False)}
    print("\n| env runners | native batch [steps/s] | SyncVectorEnv of CraneEnv [steps/s] | ratio | env.step, native / sync [ms] |")
    print("|---:|---:|---:|---:|---:|")
    for runners in (1, 2):
        (native, native_step), (sync, sync_step) = rates[True, runners], rates[False, runners]
        print(f"| {runners} | {native:,.0f} | {sync:,.0f} | {native / sync:.2f} | {1e3 * native_step:.2f} / {1e3 * sync_step:.2f} |")

    swept, sequence = sweep_versus_sequence(args.trials, args.trial_timesteps)
    print(f"\n| {args.trials} trials of {args.trial_timesteps} steps | wall time [s] |\n|---|---:|")
    print(f"| Tune sweep (1 CPU per trial) | {swept:.1f} |\n| one after another | {sequence:.1f} |\n| ratio | {sequence / swept:.2f} |")

    print("\nRLlib PPO learning curve (cranegym/PolarCrane-v0, the ppo preset's reward and action repeat):")
    rows = learning_curve(args.iterations)
    print("\n| iteration | env steps | episodes | mean episode return |\n|---:|---:|---:|---:|")
    for row in rows:
        print(f"| {row[0]} | {row[1]} | {row[2]} | {row[3]:.1f} |")
    ray.shutdown()


if __name__ == "__main__":
    main()
