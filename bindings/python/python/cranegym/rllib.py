"""RLlib (new API stack) on the native batch: an env creator and algorithm configs.

Each RLlib ``SingleAgentEnvRunner`` builds its envs with ``gym.make_vec``;
with ``gym_env_vectorize_mode="vector_entry_point"`` it calls
:func:`make_env` once with ``num_envs``, which returns one
:class:`cranegym.CraneVectorEnv` (one Rust call steps all of the runner's
envs) instead of a ``SyncVectorEnv`` looping over single envs::

    from cranegym.rllib import algorithm_config

    config = algorithm_config("cranegym/PolarCrane-v0", task={"action_repeat": 5})
    algo = config.build_algo()
    print(algo.train()["env_runners"]["episode_return_mean"])

``env_config`` holds the env id and the env's keyword arguments (config
overrides and randomization, as for ``gym.make``); unknown keys raise
:class:`cranegym.ConfigError` when the env runner builds its env.

Seeding: RLlib seeds env runner ``w`` with ``seed + w`` (``EnvRunner``);
:class:`RunnerSeeds` then seeds its env ``i`` with ``(seed + w) * num_envs
+ i``, so that every (runner, vector index) pair has its own stream and a
fixed layout (seed, ``num_env_runners``, ``num_envs_per_env_runner``)
samples the same trajectories. Needs ``pip install cranegym[ray]``.
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium.vector import VectorEnv, VectorWrapper
from ray.rllib.algorithms.algorithm_config import AlgorithmConfig
from ray.rllib.algorithms.ppo import PPOConfig
from ray.rllib.algorithms.sac import SACConfig
from ray.tune.registry import register_env

from cranegym import ENV_IDS

__all__ = ["ALGORITHMS", "ENV_NAME", "RunnerSeeds", "algorithm_config", "make_env"]

ALGORITHMS = {"ppo": PPOConfig, "sac": SACConfig}
# RLlib takes an env class or a registered name, not a function: the
# creator is registered under this name (Ray's registry reaches every node).
ENV_NAME = "cranegym"


class RunnerSeeds(VectorWrapper):
    """Seeds env ``i`` of a vector env reset with seed ``s`` with ``s * num_envs + i``.

    RLlib gives env runner ``w`` the seed ``seed + w`` and gymnasium's vector
    envs seed env ``i`` with ``seed + i``, so that runner ``w``'s env ``i + 1``
    would replay runner ``w + 1``'s env ``i``; spreading the seeds by
    ``num_envs`` keeps the runners' streams apart.
    """

    def reset(self, *, seed: int | list[int | None] | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict[str, Any]]:
        if isinstance(seed, (int, np.integer)):
            seed = [int(seed) * self.num_envs + i for i in range(self.num_envs)]
        # gymnasium types VectorEnv.reset's seed as an int; its vector envs, ours included, take a list too.
        return self.env.reset(seed=seed, options=options)  # type: ignore[arg-type]


def make_env(env_config: dict[str, Any]) -> gym.Env | VectorEnv:
    """RLlib's env creator: the native batch when RLlib asks for ``num_envs``, else one ``CraneEnv``.

    ``env_config`` is ``{"id": <a cranegym id>, **env kwargs}``, plus
    ``num_envs`` from RLlib's ``vector_entry_point``. The batch steps on
    ``num_threads`` threads (default 1: the CPU Ray reserves per env
    runner). Without ``num_envs`` (``gym_env_vectorize_mode="sync"``) it
    returns a single env, which RLlib vectorizes itself.
    """
    kwargs = dict(env_config)
    env_id = kwargs.pop("id", None)
    if env_id not in ENV_IDS:
        raise ValueError(f"env_config['id']: {env_id!r} is not a cranegym env; expected one of {sorted(ENV_IDS)}")
    num_envs = kwargs.pop("num_envs", None)
    if num_envs is None:
        kwargs.pop("num_threads", None)
        return gym.make(env_id, **kwargs)
    kwargs.setdefault("num_threads", 1)
    return RunnerSeeds(gym.make_vec(env_id, num_envs=num_envs, vectorization_mode="vector_entry_point", **kwargs))


def algorithm_config(
    env_id: str,
    algorithm: str = "ppo",
    *,
    seed: int = 0,
    num_env_runners: int = 0,
    num_envs_per_env_runner: int = 8,
    native: bool = True,
    **env_kwargs: Any,
) -> AlgorithmConfig:
    """An RLlib ``PPOConfig`` or ``SACConfig`` (new API stack, torch) on a cranegym id.

    ``native=True`` steps each env runner's ``num_envs_per_env_runner`` envs
    as one native batch (``vector_entry_point``); ``native=False`` uses
    RLlib's default, a gymnasium ``SyncVectorEnv`` of single ``CraneEnv``\\ s.
    ``env_kwargs`` (config overrides, randomization, ``num_threads``) go into
    ``env_config``. Training settings are left at RLlib's defaults; chain
    ``.training(...)`` on the result to change them.
    """
    if algorithm not in ALGORITHMS:
        raise ValueError(f"algorithm: {algorithm!r}, expected one of {sorted(ALGORITHMS)}")
    if env_id not in ENV_IDS:
        raise ValueError(f"env_id: {env_id!r}, expected one of {sorted(ENV_IDS)}")
    register_env(ENV_NAME, make_env)
    return (
        ALGORITHMS[algorithm]()
        .framework("torch")
        .environment(env=ENV_NAME, env_config={"id": env_id, **env_kwargs})
        .env_runners(
            num_env_runners=num_env_runners,
            num_envs_per_env_runner=num_envs_per_env_runner,
            gym_env_vectorize_mode="vector_entry_point" if native else "sync",
        )
        .debugging(seed=seed)
    )
