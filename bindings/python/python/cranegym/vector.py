"""The gymnasium vector interface over the Rust batch."""

from __future__ import annotations

from typing import Any, SupportsIndex

import gymnasium as gym
import numpy as np
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from cranegym._adapter import BatchAdapter, BatchFactory, InProcess
from cranegym._seeding import reset_options

__all__ = ["CraneVectorEnv"]

_NATIVE_MODES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


class CraneVectorEnv(VectorEnv):
    """``num_envs`` crane environments stepped together in Rust.

    The environment is :class:`cranegym.CraneEnv`'s (see its docstring for
    spaces, reward and episode end); one call steps the whole batch with the
    GIL released, on ``num_threads`` threads (default: all cores).

    Env ``i`` reset with seed ``s`` is exactly a :class:`cranegym.CraneEnv`
    reset with seed ``s + i``. ``reset(seed=[s0, s1, ...])`` seeds each env
    individually; ``reset(options={"reset_mask": mask})`` resets only the
    envs where ``mask`` is true.

    Autoreset (``metadata["autoreset_mode"]``): ``NEXT_STEP`` (default) — the
    step after an episode ends resets that env and ignores its action;
    ``SAME_STEP`` — the ending step resets at once and puts the last
    observation in ``infos["final_obs"]`` and the episode summary in
    ``infos["final_info"]``; ``DISABLED`` — reset ended envs yourself with
    ``reset_mask``. Episode summaries (``cause``, ``episode_return`` ...) are
    in ``infos`` with gymnasium's ``_key`` masks, only for envs that ended.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 10, "autoreset_mode": AutoresetMode.NEXT_STEP}

    def __init__(
        self,
        num_envs: int = 1,
        config: str = "polar_crane",
        seed: int = 0,
        num_threads: int | None = None,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        render_mode: str | None = None,
        **overrides: Any,
    ) -> None:
        self._open(InProcess(num_threads), num_envs, config, seed, autoreset_mode, render_mode, overrides)

    def _open(
        self,
        factory: BatchFactory,
        num_envs: int,
        config: str,
        seed: int,
        autoreset_mode: AutoresetMode | str,
        render_mode: str | None,
        overrides: dict[str, Any],
    ) -> None:
        """The constructor's work, for the batch ``factory`` opens (in process or served)."""
        mode = AutoresetMode(autoreset_mode)
        self._batch = BatchAdapter(factory, config, num_envs, seed, _NATIVE_MODES[mode], overrides)
        self.config: dict[str, Any] = self._batch.config
        self.num_envs = num_envs
        self.single_observation_space = self._batch.observation_space
        self.single_action_space = self._batch.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {**self.metadata, "autoreset_mode": mode, "render_fps": round(1.0 / self._batch.dt)}
        self.render_mode = render_mode
        self._seed = seed
        self._reset_once = False
        self._observations = np.zeros((num_envs, self._batch.observation_size), dtype=np.float32)

    @property
    def autoreset_mode(self) -> AutoresetMode:
        """The autoreset mode this env was created with."""
        return self.metadata["autoreset_mode"]

    def reset(
        self,
        *,
        seed: int | list[int | None] | None = None,
        options: dict[str, Any] | None = None,
    ) -> tuple[np.ndarray, dict[str, Any]]:
        mask = reset_options(options).get("reset_mask")
        if seed is None and not self._reset_once:
            seed = self._seed
        self._reset_once = True
        # Envs outside the mask keep their current observation.
        observations = self._observations.copy()
        self._batch.reset(observations, seed, mask)
        self._observations = observations
        return observations, {}

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        buffers = self._batch.step(self._batch.actions(actions))
        infos: dict[str, Any] = {}
        for i in buffers.ended():
            info = buffers.episode_info(i)
            if self.autoreset_mode == AutoresetMode.SAME_STEP:
                infos = self._add_info(infos, {"final_obs": buffers.final_observations[i], "final_info": info}, i)
            else:
                infos = self._add_info(infos, info, i)
        self._observations = buffers.observations
        return buffers.observations, buffers.rewards, buffers.terminated, buffers.truncated, infos

    def render(self) -> tuple[np.ndarray, ...] | None:
        if not self._batch.in_process:
            return None  # the server renders nothing
        if self.render_mode is None:
            gym.logger.warn('render() without a render_mode; create the env with render_mode="rgb_array"')
            return None
        return tuple(self._batch.frames())

    def close_extras(self, **kwargs: Any) -> None:
        self._batch.close()

    def episode(self, index: SupportsIndex) -> dict[str, Any]:
        """Env ``index``'s sampled crane parameters, target, time and steps."""
        return self._batch.episode(index)

    @property
    def crane_states(self) -> np.ndarray:
        """Mechanical states of all envs, shape ``(num_envs, 10)``."""
        return self._batch.states()
