"""The stable-baselines3 ``VecEnv`` interface over the Rust batch, in
process (:class:`CraneVecEnv`) or served (:class:`RemoteVecEnv`, see
:mod:`cranegym.remote`); needs the ``train`` extra."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from types import MappingProxyType
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices

from cranegym import _native
from cranegym._adapter import BatchAdapter, BatchFactory, InProcess, Served
from cranegym._config import check_overrides

__all__ = ["NO_INFO", "PER_ENV", "CraneVecEnv", "CurriculumCallback", "RemoteVecEnv"]


# The info of an env whose episode goes on: one shared, read-only empty
# mapping instead of a fresh dict per env and step (a fresh dict per env costs
# ~90 µs per step at 1024 envs, a third of the Rust step itself).
NO_INFO: Mapping[str, Any] = MappingProxyType({})
# The per-env values of `get_attr` and `env_method`, read from the batch.
PER_ENV = ("episode", "crane_state", "target")


class CraneVecEnv(VecEnv):
    """``num_envs`` crane environments as a stable-baselines3 ``VecEnv``.

    Same-step autoreset, as SB3 expects: where an episode ends, ``dones[i]``
    is true, the returned observation is the new episode's first, and
    ``infos[i]`` holds ``terminal_observation`` (the old episode's last),
    ``TimeLimit.truncated`` (ended by the time limit rather than terminated),
    ``is_success`` and the episode summary (``cause``, the numeric code of
    :class:`cranegym.CraneEnv`'s infos, ``episode_return``,
    ``final_position_error``, ``residual_swing`` ..., and ``wind``, the
    last step's wind velocity as an array of shape ``(3,)``) in a fresh
    dict. The
    other entries are one shared, read-only empty mapping (``NO_INFO``):
    reading them works as for an empty dict, writing raises ``TypeError``.
    Works with ``VecNormalize``, ``VecMonitor``, PPO, SAC and TD3.

    One Rust call steps the batch with the GIL released; env ``i`` of a batch
    seeded ``s`` is :class:`cranegym.CraneEnv` reset with seed ``s + i``.
    ``get_attr``/``env_method`` reach the per-env values ``episode`` (sampled
    parameters and target), ``crane_state`` and ``target``, and the batch's
    own attributes; ``set_attr`` sets batch-wide attributes such as
    ``render_mode``. ``env_method("set_task", change, indices=...)`` is
    :meth:`set_task`, so that callbacks reach it through SB3's wrappers
    (:class:`CurriculumCallback` schedules it). It pickles and deep-copies; the copy continues every
    env's trajectory bit for bit.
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
        self._open(InProcess(num_threads), num_envs, config, seed, render_mode, overrides)

    def _open(
        self, factory: BatchFactory, num_envs: int, config: str, seed: int, render_mode: str | None, overrides: dict[str, Any]
    ) -> None:
        """The constructor's work, for the batch ``factory`` opens (in process or served)."""
        check_overrides(type(self), overrides)
        self._batch = BatchAdapter(factory, config, num_envs, seed, "same_step", overrides)
        self.config: dict[str, Any] = self._batch.config
        self.render_mode = render_mode
        super().__init__(num_envs, self._batch.observation_space, self._batch.action_space)
        self._seed = seed
        self._reset_once = False
        self._actions: np.ndarray | None = None

    def reset(self) -> np.ndarray:
        seeds: list[int | None] = list(self._seeds)
        if all(s is None for s in seeds) and not self._reset_once:
            seeds = [self._seed + i for i in range(self.num_envs)]
        self._reset_once = True
        observations = np.empty((self.num_envs, self._batch.observation_size), dtype=np.float32)
        self._batch.reset(observations, seeds)
        self._reset_seeds()
        self._reset_options()
        return observations

    def step_async(self, actions: np.ndarray) -> None:
        self._actions = self._batch.actions(actions)

    # SB3 types the infos as dicts; the ongoing envs' NO_INFO is a read-only
    # Mapping (see the class docstring), which SB3 and its wrappers only read.
    def step_wait(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, list[Mapping[str, Any]]]:  # type: ignore[override]
        if self._actions is None:
            raise _native.StateError("step_wait() without step_async()")
        buffers = self._batch.step(self._actions)
        self._actions = None
        infos: list[Mapping[str, Any]] = [NO_INFO] * self.num_envs
        for i in buffers.ended():
            info = buffers.info(i)
            info["terminal_observation"] = buffers.final_observations[i]
            info["TimeLimit.truncated"] = bool(buffers.truncated[i] and not buffers.terminated[i])
            infos[i] = info
        return buffers.observations, buffers.rewards, buffers.terminated | buffers.truncated, infos

    def close(self) -> None:
        self._batch.close()

    def set_task(self, change: dict[str, Any], indices: VecEnvIndices = None) -> None:
        """Changes the task distributions of the envs at ``indices`` (all without), from each env's next reset.

        As :meth:`cranegym.CraneVectorEnv.set_task`: ``change`` is a config
        override under ``task.start``, ``task.target``, ``randomize`` or
        ``disturbance``, validated as a whole config (a bad change raises
        :class:`cranegym.ConfigError` and changes no env); the infos'
        ``task_version`` counts an episode's changes. ``indices`` are SB3's
        (an int, a list or ``None``).
        """
        self._batch.set_task(change, None if indices is None else self._indices(indices))

    def _indices(self, indices: VecEnvIndices) -> list[int]:
        return list(self._get_indices(indices))

    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        idx = self._indices(indices)
        if attr_name in PER_ENV:
            if not self._batch.in_process:
                raise AttributeError(f"{type(self).__name__} keeps per-env state ({attr_name!r}) in the server process")
            if attr_name == "episode":
                return [self._batch.episode(i) for i in idx]
            values = self._batch.states() if attr_name == "crane_state" else self._batch.targets()
            return [values[i] for i in idx]
        if hasattr(self, attr_name):
            return [getattr(self, attr_name) for _ in idx]
        raise AttributeError(f"{type(self).__name__} has no per-env attribute {attr_name!r} (per-env: {', '.join(PER_ENV)})")

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        if attr_name not in ("render_mode",):
            raise AttributeError(
                f"{type(self).__name__} cannot set {attr_name!r}: its envs live in Rust; change the config instead (settable: render_mode)"
            )
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args: Any, indices: VecEnvIndices = None, **method_kwargs: Any) -> list[Any]:
        if method_name == "render":
            frames = self.get_images()
            return [frames[i] for i in self._indices(indices)]
        if method_name in PER_ENV:
            return self.get_attr(method_name, indices)
        if method_name == "set_task":
            self.set_task(*method_args, **{**method_kwargs, "indices": indices})
            return [None for _ in self._indices(indices)]
        raise AttributeError(f"{type(self).__name__} has no env method {method_name!r} (available: render, set_task, {', '.join(PER_ENV)})")

    def env_is_wrapped(self, wrapper_class: type, indices: VecEnvIndices = None) -> list[bool]:
        # The envs are not gymnasium envs, so no gymnasium wrapper wraps them.
        return [False for _ in self._indices(indices)]

    def get_images(self) -> Sequence[np.ndarray | None]:
        if self.render_mode != "rgb_array" or not self._batch.in_process:
            return [None for _ in range(self.num_envs)]
        return self._batch.frames()


class RemoteVecEnv(CraneVecEnv):
    """A stable-baselines3 ``VecEnv`` whose envs run in a ``cranegym serve`` process.

    Args:
        num_envs, config, seed, ``**overrides``: as for :class:`cranegym.CraneVecEnv`.
        service: the server's service name.
        timeout: seconds to wait for the server at connection and for each response.
        spin_us: busy-poll this long for a response before blocking (lower latency for small batches).

    It cannot be pickled or copied (``TypeError``): its envs live in the
    server process. Pickle a :class:`cranegym.CraneVecEnv` instead.
    """

    def __init__(
        self,
        num_envs: int = 1,
        config: str = "polar_crane",
        seed: int = 0,
        service: str = "cranegym",
        timeout: float = 5.0,
        spin_us: int = 50,
        **overrides: Any,
    ) -> None:
        self._open(Served(service, timeout, spin_us), num_envs, config, seed, None, overrides)


class CurriculumCallback(BaseCallback):
    """Changes the training envs' task on a schedule of timesteps (a curriculum).

    Args:
        schedule: ``(timestep, change)`` pairs in increasing timestep order;
            once the model has taken ``timestep`` env steps in all,
            ``change`` goes to ``env_method("set_task", change,
            indices=indices)`` of the training env (through SB3's wrappers,
            to :meth:`CraneVecEnv.set_task`), so every env draws its next
            episode from the changed distributions. A stage at timestep 0
            applies when training starts, after ``learn`` has reset the
            envs: to each env's second episode on (give the first stage's
            distributions as the env's overrides to cover the first too).
        indices: the envs the changes are for (all without); for a mixture
            of suites, the envs of one suite.

    The changes apply between steps at the timesteps given, so the same
    seed and the same schedule give the same trajectories. The stage
    reached is logged as ``curriculum/stage`` (the changes applied).
    """

    def __init__(self, schedule: Sequence[tuple[int, Mapping[str, Any]]], indices: VecEnvIndices = None, verbose: int = 0) -> None:
        super().__init__(verbose)
        steps = [step for step, _ in schedule]
        if any(not isinstance(step, int) or step < 0 for step in steps) or steps != sorted(steps):
            raise ValueError(f"invalid value for `schedule`: expected non-negative integer timesteps in increasing order, got {steps}")
        self.schedule = [(step, dict(change)) for step, change in schedule]
        self.indices = indices
        self.stage = 0

    def _on_training_start(self) -> None:
        self._advance()

    def _on_step(self) -> bool:
        self._advance()
        return True

    def _advance(self) -> None:
        """Applies every stage whose timestep has been reached."""
        while self.stage < len(self.schedule) and self.num_timesteps >= self.schedule[self.stage][0]:
            self.training_env.env_method("set_task", self.schedule[self.stage][1], indices=self.indices)
            self.stage += 1
            self.logger.record("curriculum/stage", self.stage)
