"""Configuration helpers shared by the Python front ends."""

from __future__ import annotations

import tomllib
from typing import Any

import numpy as np
from gymnasium import spaces

from cranegym import _native


def resolve(config: str, overrides: dict[str, Any]) -> dict[str, Any]:
    """Loads, merges and validates a configuration in Rust; returns it as a dict.

    ``config`` is a preset name (see :func:`cranegym.presets`) or a path to a
    TOML file; ``overrides`` are top-level sections (``task={"time_limit": 60}``)
    or dotted keys (``{"task.time_limit": 60}``). Raises
    :class:`cranegym.ConfigError` for unknown keys and invalid values.
    """
    return tomllib.loads(_native.load_config(config, overrides or None))


def observation_space(batch: _native.Batch) -> spaces.Box:
    """The single-env observation space: every entry in ``[-1, 1]``."""
    return spaces.Box(-1.0, 1.0, shape=(batch.observation_size,), dtype=np.float32)


def action_space(batch: _native.Batch) -> spaces.Box:
    """The single-env action space: references as fractions of the drive limits."""
    return spaces.Box(-1.0, 1.0, shape=(batch.action_size,), dtype=np.float32)


def as_actions(actions: Any, num_envs: int, action_size: int) -> np.ndarray:
    """Actions as a C-contiguous ``float32`` array of shape ``(num_envs, action_size)``.

    Accepts any real numeric array-like of that shape (a single env may also
    pass shape ``(action_size,)``). Raises :class:`TypeError` for
    non-numeric dtypes and :class:`cranegym.ShapeError` for wrong shapes; NaN
    and infinities are rejected by the core (:class:`cranegym.NonFiniteError`).
    """
    try:
        array = np.asarray(actions)
    except ValueError as e:  # ragged nesting
        raise _native.ShapeError(f"wrong shape for `actions`: expected ({num_envs}, {action_size}), got a ragged sequence ({e})") from None
    if array.dtype.kind not in "fiub":
        raise TypeError(f"actions: expected a real numeric array, got dtype {array.dtype}")
    if num_envs == 1 and array.shape == (action_size,):
        array = array.reshape(1, action_size)
    if array.shape != (num_envs, action_size):
        raise _native.ShapeError(
            f"wrong shape for `actions`: expected ({num_envs}, {action_size}), got {tuple(array.shape)}"
        )
    return np.ascontiguousarray(array, dtype=np.float32)


class StepBuffers:
    """Fresh output arrays for one batch step, as the core writes them."""

    __slots__ = ("observations", "rewards", "terminated", "truncated", "final_observations", "infos")

    def __init__(self, num_envs: int, observation_size: int) -> None:
        self.observations = np.empty((num_envs, observation_size), dtype=np.float32)
        self.rewards = np.empty(num_envs, dtype=np.float32)
        self.terminated = np.empty(num_envs, dtype=np.bool_)
        self.truncated = np.empty(num_envs, dtype=np.bool_)
        self.final_observations = np.empty((num_envs, observation_size), dtype=np.float32)
        self.infos = np.empty((num_envs, len(_native.INFO_FIELDS)), dtype=np.float64)

    def step(self, batch: _native.Batch, actions: np.ndarray) -> None:
        """Steps ``batch`` into these buffers (flags are written as bytes)."""
        batch.step(
            actions,
            self.observations,
            self.rewards,
            self.terminated.view(np.uint8),
            self.truncated.view(np.uint8),
            self.final_observations,
            self.infos,
        )


CAUSES: list[str] = _native.cause_names()
INFO_FIELDS: list[str] = list(_native.INFO_FIELDS)


def episode_info(row: np.ndarray) -> dict[str, Any]:
    """The per-episode summary of one ``infos`` row as a dict."""
    info: dict[str, Any] = {name: float(value) for name, value in zip(INFO_FIELDS[1:], row[1:])}
    info["episode_length"] = int(row[2])
    cause = CAUSES[int(row[0])]
    info["cause"] = cause
    info["is_success"] = cause == "success"
    return info


def reset_batch(
    batch: _native.Batch,
    observations: np.ndarray,
    seeds: int | list[int | None] | None,
    mask: np.ndarray | None = None,
) -> None:
    """Resets ``batch`` with one seed for all (env ``i`` gets ``seed + i``) or one per env.

    A per-env list gives env ``i`` exactly ``seeds[i]`` (``None`` entries
    continue their stream), so results match single envs seeded alike.
    Seeds follow :func:`check_seed`'s rule, checked in Rust.
    """
    num_envs = batch.num_envs
    if mask is not None:
        mask = np.asarray(mask)
        if mask.dtype != np.bool_ or mask.shape != (num_envs,):
            raise _native.ShapeError(
                f"wrong shape for `reset_mask`: expected a bool array of shape ({num_envs},), got {mask.dtype} {mask.shape}"
            )
        mask = np.ascontiguousarray(mask)
    batch.reset(observations, seed=seeds, mask=mask)


def reset_options(options: Any) -> dict[str, Any]:
    """The ``options`` of a ``reset``: ``None`` or a dict."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"options: expected a dict (such as {{'reset_mask': mask}}) or None, got {type(options).__name__} {options!r:.80}")
    return options


def check_seed(seed: Any, offset: int = 0) -> int:
    """The one seed rule of every front end, gymnasium's: a non-negative
    integer (numpy integers too), below ``2**64 - offset`` where ``offset``
    more envs take ``seed + 1, ...``; anything else raises
    :class:`cranegym.ConfigError` (a ``ValueError``)."""
    return _native.check_seed(seed, offset)
