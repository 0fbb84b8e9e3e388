"""The stable-baselines3 ``VecEnv`` interface over the Rust batch."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from cranegym import _native
from cranegym._config import StepBuffers, action_space, as_actions, episode_info, observation_space, reset_batch, resolve


# The info of an env whose episode goes on: one shared, read-only empty
# mapping instead of a fresh dict per env and step (a fresh dict per env costs
# ~90 µs per step at 1024 envs, a third of the Rust step itself).
NO_INFO: Mapping[str, Any] = MappingProxyType({})


class CraneVecEnv(VecEnv):
    """``num_envs`` crane environments as a stable-baselines3 ``VecEnv``.

    Same-step autoreset, as SB3 expects: where an episode ends, ``dones[i]``
    is true, the returned observation is the new episode's first, and
    ``infos[i]`` holds ``terminal_observation`` (the old episode's last),
    ``TimeLimit.truncated`` (ended by the time limit rather than terminated),
    ``is_success`` and the episode summary (``cause``, ``episode_return``,
    ``final_position_error``, ``residual_swing`` ...) in a fresh dict. The
    other entries are one shared, read-only empty mapping (``NO_INFO``):
    reading them works as for an empty dict, writing raises ``TypeError``.
    Works with ``VecNormalize``, ``VecMonitor``, PPO, SAC and TD3.

    One Rust call steps the batch with the GIL released; env ``i`` of a batch
    seeded ``s`` is :class:`cranegym.CraneEnv` reset with seed ``s + i``.
    ``get_attr``/``env_method`` reach the per-env values ``episode`` (sampled
    parameters and target), ``crane_state`` and ``target``, and the batch's
    own attributes; ``set_attr`` sets batch-wide attributes such as
    ``render_mode``.
    """

    def __init__(
        self,
        num_envs: int = 1,
        config: str = "polar_crane",
        seed: int = 0,
        num_threads: int | None = None,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self.config: dict[str, Any] = resolve(config, overrides)
        self._batch = self._open_batch(config, num_envs, seed, num_threads, overrides)
        self.render_mode = render_mode
        super().__init__(num_envs, observation_space(self._batch), action_space(self._batch))
        self._seed = seed
        self._reset_once = False
        self._actions: np.ndarray | None = None

    @staticmethod
    def _open_batch(config: str, num_envs: int, seed: int, num_threads: int | None, overrides: dict[str, Any]) -> Any:
        return _native.Batch(config, num_envs, seed, num_threads, "same_step", overrides or None)

    def reset(self) -> np.ndarray:
        seeds: list[int | None] = list(self._seeds)
        if all(s is None for s in seeds) and not self._reset_once:
            seeds = [self._seed + i for i in range(self.num_envs)]
        self._reset_once = True
        observations = np.empty((self.num_envs, self._batch.observation_size), dtype=np.float32)
        reset_batch(self._batch, observations, seeds)
        self._reset_seeds()
        self._reset_options()
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = as_actions(actions, self.num_envs, self._batch.action_size)

    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Mapping[str, Any]]]:
        if self._actions is None:
            raise _native.StateError("step_wait() without step_async()")
        buffers = StepBuffers(self.num_envs, self._batch.observation_size)
        buffers.step(self._batch, self._actions)
        self._actions = None
        dones = buffers.terminated | buffers.truncated
        infos: list[Mapping[str, Any]] = [NO_INFO] * self.num_envs
        for i in np.flatnonzero(dones):
            info = episode_info(buffers.infos[i])
            info["terminal_observation"] = buffers.final_observations[i]
            info["TimeLimit.truncated"] = bool(buffers.truncated[i] and not buffers.terminated[i])
            infos[i] = info
        return buffers.observations, buffers.rewards, dones, infos

    def close(self) -> None:
        self._batch.close()

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = self._indices(indices)
        if attr_name == "episode":
            return [self._batch.episode(i) for i in idx]
        if attr_name == "crane_state":
            states = self._batch.states()
            return [states[i] for i in idx]
        if attr_name == "target":
            targets = self._batch.targets()
            return [targets[i] for i in idx]
        if hasattr(self, attr_name):
            return [getattr(self, attr_name) for _ in idx]
        raise AttributeError(f"CraneVecEnv has no per-env attribute {attr_name!r} (per-env: episode, crane_state, target)")

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if attr_name not in ("render_mode",):
            raise AttributeError(
                f"CraneVecEnv cannot set {attr_name!r}: its envs live in Rust; change the config instead (settable: render_mode)"
            )
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        if method_name == "render":
            frames = self.get_images()
            return [frames[i] for i in self._indices(indices)]
        if method_name in ("episode", "crane_state", "target"):
            return self.get_attr(method_name, indices)
        raise AttributeError(f"CraneVecEnv has no env method {method_name!r} (available: render, episode, crane_state, target)")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        # The envs are not gymnasium envs, so no gymnasium wrapper wraps them.
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array":
            return [None for _ in range(self.num_envs)]
        from cranegym.render import render_frame

        states, targets = self._batch.states(), self._batch.targets()
        return [render_frame(self.config, states[i], targets[i]) for i in range(self.num_envs)]
