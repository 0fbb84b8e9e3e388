"""The gymnasium vector interface over the Rust batch."""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any, SupportsIndex

import gymnasium as gym
import numpy as np
import numpy.typing as npt
from gymnasium.envs.registration import EnvSpec
from gymnasium.vector import AutoresetMode, VectorEnv
from gymnasium.vector.utils import batch_space

from cranegym._adapter import BatchAdapter, BatchFactory, InProcess
from cranegym._buffers import CAUSES
from cranegym._config import check_overrides
from cranegym._seeding import reset_options
from cranegym.render import RENDER_MODES, check_render_mode

__all__ = ["CraneVectorEnv"]

_NATIVE_MODES = {
    AutoresetMode.NEXT_STEP: "next_step",
    AutoresetMode.SAME_STEP: "same_step",
    AutoresetMode.DISABLED: "disabled",
}


def autoreset(mode: AutoresetMode | str) -> AutoresetMode:
    """``mode`` as gymnasium's ``AutoresetMode``: the enum, its value (``"SameStep"``) or its name (``"SAME_STEP"``, ``"same_step"``)."""
    if isinstance(mode, AutoresetMode):
        return mode
    if isinstance(mode, str):
        for member in AutoresetMode:
            if mode in (member.value, member.name, member.name.lower()):
                return member
    allowed = ", ".join(f"{m.value!r} ({m.name!r}, {m.name.lower()!r})" for m in AutoresetMode)
    raise ValueError(f"invalid value for `autoreset_mode`: expected an AutoresetMode or one of {allowed}, got {mode!r}")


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
    ``reset_mask``. ``autoreset_mode`` takes the enum, its value
    (``"SameStep"``) or its name (``"SAME_STEP"``, ``"same_step"``).

    ``infos`` are those of a ``SyncVectorEnv`` of :class:`cranegym.CraneEnv`:
    every key of a step's info (``cause``, ``episode_return`` ...: the
    episode so far, numeric; ``wind``, the step's wind velocity, shape
    ``(num_envs, 3)``) as one array over the envs with its ``_key``
    mask, true where the env stepped — false where it was reset instead
    (the next-step reset step, or under ``SAME_STEP`` the ending step, whose
    info is in ``final_info``), and zero there. Rewards are ``float64``.

    ``call``, ``get_attr`` and ``set_attr`` follow ``SyncVectorEnv``: one
    value per env of ``render`` (the frames), ``episode``, ``crane_state``,
    ``spec``, ``metadata``, ``np_random_seed``, ``render_mode``, ``config``,
    ``observation_space`` and ``action_space``; only ``render_mode`` can be
    set, one value for all envs. ``np_random_seed`` is the envs' seeds, ``(s, s + 1, ...)``
    after ``reset(seed=s)`` or from the constructor's ``seed``.

    It pickles and deep-copies; the copy continues every env's trajectory
    bit for bit, on the same number of threads.
    """

    metadata = {
        "render_modes": RENDER_MODES,
        "render_fps": 10,
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "causes": CAUSES,
    }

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
        check_overrides(type(self), overrides)
        mode = autoreset(autoreset_mode)
        self._batch = BatchAdapter(factory, config, num_envs, seed, _NATIVE_MODES[mode], overrides)
        self.config: dict[str, Any] = self._batch.config
        self.num_envs = num_envs
        self.single_observation_space = self._batch.observation_space
        self.single_action_space = self._batch.action_space
        self.observation_space = batch_space(self.single_observation_space, num_envs)
        self.action_space = batch_space(self.single_action_space, num_envs)
        self.metadata = {**self.metadata, "autoreset_mode": mode, "render_fps": round(1.0 / self._batch.dt)}
        self.render_mode = check_render_mode(render_mode)
        self._seed = seed
        self._reset_once = False
        # Env i's stream's seed: the constructor seeds the batch seed + i.
        self._env_seeds = [seed + i for i in range(num_envs)]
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
        self._record_seeds(seed, mask)
        return observations, {}

    def _record_seeds(self, seed: int | list[int | None] | None, mask: Any) -> None:
        """Notes the seeds a (checked) reset gave its envs, for :attr:`np_random_seed`."""
        if seed is None:
            return
        seeds = [int(seed) + i for i in range(self.num_envs)] if isinstance(seed, int | np.integer) else list(seed)
        for i, s in enumerate(seeds):
            if s is not None and (mask is None or mask[i]):
                self._env_seeds[i] = int(s)

    @property
    def np_random_seed(self) -> tuple[int, ...]:  # type: ignore[override]  # one seed per env, as SyncVectorEnv's
        """The seed of each env's stream: ``(s, s + 1, ...)`` after ``reset(seed=s)``."""
        return tuple(self._env_seeds)

    def step(self, actions: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, dict[str, Any]]:
        buffers = self._batch.step(self._batch.actions(actions))
        columns = buffers.info_columns()
        stepped = buffers.stepped()
        if self.autoreset_mode == AutoresetMode.SAME_STEP:
            ended = buffers.terminated | buffers.truncated
            infos = _batched(columns, stepped & ~ended)
            if ended.any():
                final_obs = np.full(self.num_envs, None, dtype=object)
                for i in np.flatnonzero(ended):
                    final_obs[i] = buffers.final_observations[i]
                infos.update(final_obs=final_obs, _final_obs=ended, final_info=_batched(columns, ended), _final_info=ended.copy())
        else:
            infos = _batched(columns, stepped)
        self._observations = buffers.observations
        return buffers.observations, buffers.rewards.astype(np.float64), buffers.terminated, buffers.truncated, infos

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

    def set_task(self, change: dict[str, Any], indices: Sequence[SupportsIndex] | None = None) -> None:
        """Changes the task distributions of the envs at ``indices`` (all without), from each env's next reset.

        ``change`` is a config override under ``task.start``,
        ``task.target``, ``randomize`` or ``disturbance`` (nested dicts or
        dotted keys, ``{"task.target.trolley": {"uniform": [9.0, 11.0]}}``),
        merged over each env's latest config and validated as a whole
        config: a bad change raises :class:`cranegym.ConfigError` naming
        the field, the value and the rule, and no env changes. The running
        episodes keep what they were drawn from; the info's
        ``task_version`` counts the changes of an episode's config. A
        change draws no randomness, so the same seed and the same changes
        at the same steps give the same trajectories (``docs/task.md``,
        "Curriculum"). :attr:`config` stays the batch's own.
        """
        self._batch.set_task(change, indices)

    def call(self, name: str, *args: Any, **kwargs: Any) -> tuple[Any, ...]:
        """Each env's ``name`` (:class:`cranegym.CraneEnv`'s), called with the arguments if a method.

        ``render`` gives the frames (``None`` each without a render mode, or
        remote); ``episode``, ``crane_state``, ``spec``, ``metadata``,
        ``np_random_seed``, ``render_mode``, ``config``,
        ``observation_space`` and ``action_space`` their per-env values,
        those of a ``SyncVectorEnv`` of :class:`cranegym.CraneEnv` envs (for
        ``gym.make_vec(id, vectorization_mode="vector_entry_point")``, those
        of ``vectorization_mode="sync"``). The envs are lanes of a Rust
        batch, so nothing else is reachable: other names raise
        :class:`AttributeError`.
        """
        match name:
            case "render":
                frames = self.render(*args, **kwargs)
                return (None,) * self.num_envs if frames is None else frames
            case "episode":
                return tuple(self.episode(i) for i in range(self.num_envs))
            case "crane_state":
                return tuple(self.crane_states)
            case "np_random_seed":
                return self.np_random_seed
            case "spec":
                return (self._single_spec(),) * self.num_envs
            case "metadata":
                # A single env's: the vector's own keys (the autoreset mode) are not the envs'.
                single = {key: value for key, value in self.metadata.items() if key != "autoreset_mode"}
                return (single,) * self.num_envs
            case "render_mode" | "config":
                return (getattr(self, name),) * self.num_envs
            case "observation_space" | "action_space":
                return (getattr(self, f"single_{name}"),) * self.num_envs
        raise AttributeError(f"{type(self).__name__} envs have no attribute {name!r}: available are {', '.join(_PER_ENV)}")

    def _single_spec(self) -> EnvSpec | None:
        """The spec ``gym.make_vec(..., vectorization_mode="sync")`` gives each env: this one's, less the vector's arguments."""
        if self.spec is None:
            return None
        kwargs = {key: value for key, value in self.spec.kwargs.items() if key not in _VECTOR_ARGUMENTS}
        return dataclasses.replace(self.spec, kwargs=kwargs)

    def get_attr(self, name: str) -> tuple[Any, ...]:
        """Each env's ``name``, as :meth:`call` gives it."""
        return self.call(name)

    def set_attr(self, name: str, values: list[Any] | tuple[Any, ...] | Any) -> None:
        """Sets ``name`` of the envs: one value for all, or a list or tuple of one per env.

        Only ``render_mode`` can be set (the envs share one, so the values
        must agree): the rest is the batch's config.
        """
        if name != "render_mode":
            raise AttributeError(f"{type(self).__name__} cannot set {name!r}: only render_mode can be set; the rest is the config's")
        if not isinstance(values, list | tuple):
            values = [values] * self.num_envs
        if len(values) != self.num_envs:
            raise ValueError(f"values: expected one value or {self.num_envs} (one per env), got {len(values)}")
        value = values[0]
        if any(v != value for v in values):
            raise ValueError(f"values: the envs share one render_mode, got {list(values)!r}")
        check_render_mode(value)
        self.render_mode = value


# What `CraneVectorEnv.call` reaches of each env.
_PER_ENV = (
    "render",
    "episode",
    "crane_state",
    "spec",
    "metadata",
    "np_random_seed",
    "render_mode",
    "config",
    "observation_space",
    "action_space",
)
# The keys gym.make_vec adds to a vector env's spec, and this class's own
# arguments: a sync vector env passes none of them to its envs.
_VECTOR_ARGUMENTS = {"num_envs", "vectorization_mode", "vector_kwargs", "wrappers", "seed", "num_threads", "autoreset_mode"}


def _batched(columns: dict[str, npt.NDArray[Any]], mask: npt.NDArray[np.bool_]) -> dict[str, Any]:
    """The infos of the envs where ``mask`` is true, batched as ``SyncVectorEnv`` batches them.

    Each key's values, zero (false) for the other envs, and its ``_key``
    mask; no keys where no env has an info.
    """
    if not mask.any():
        return {}
    infos: dict[str, Any] = {}
    for name, column in columns.items():
        # One flag per env, over all components of a vector key (``wind``).
        flags = mask.reshape(-1, *(1,) * (column.ndim - 1))
        infos[name] = np.where(flags, column, np.zeros_like(column))
        infos[f"_{name}"] = mask.copy()
    return infos
