"""The arrays a batch step exchanges with the core: actions in, outputs out."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from cranegym import _native

__all__ = ["CAUSES", "INFO_FIELDS", "NativeBatch", "StepBuffers", "as_actions"]

CAUSES: list[str] = _native.cause_names()
INFO_FIELDS: list[str] = list(_native.INFO_FIELDS)


# The native batches a step writes through: in process or served, one interface.
NativeBatch = _native.Batch | _native.RemoteBatch


def as_actions(actions: Any, num_envs: int, action_size: int) -> npt.NDArray[np.float32]:
    """Actions as a C-contiguous ``float32`` array of shape ``(num_envs, action_size)``.

    Accepts any real numeric array-like of that shape (a single env may also
    pass shape ``(action_size,)``). Raises :class:`TypeError` for
    non-numeric dtypes and :class:`cranegym.ShapeError` for wrong shapes,
    naming the shape given: the core sees the flat buffer only. NaN and
    infinities are the core's to reject (:class:`cranegym.NonFiniteError`).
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
        raise _native.ShapeError(f"wrong shape for `actions`: expected ({num_envs}, {action_size}), got {tuple(array.shape)}")
    return np.ascontiguousarray(array, dtype=np.float32)


class StepBuffers:
    """Fresh output arrays for one batch step, as the core writes them.

    Fresh per step, because callers keep what a step returns (gymnasium's
    vector envs copy their buffers for the same reason).
    """

    __slots__ = ("final_observations", "infos", "observations", "rewards", "terminated", "truncated")

    def __init__(self, num_envs: int, observation_size: int) -> None:
        self.observations = np.empty((num_envs, observation_size), dtype=np.float32)
        self.rewards = np.empty(num_envs, dtype=np.float32)
        self.terminated = np.empty(num_envs, dtype=np.bool_)
        self.truncated = np.empty(num_envs, dtype=np.bool_)
        self.final_observations = np.empty((num_envs, observation_size), dtype=np.float32)
        self.infos = np.empty((num_envs, len(INFO_FIELDS)), dtype=np.float64)

    def step(self, batch: NativeBatch, actions: npt.NDArray[np.float32]) -> None:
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

    def ended(self) -> npt.NDArray[np.intp]:
        """The indices of the envs whose episode ended at this step."""
        return np.flatnonzero(self.terminated | self.truncated)

    def episode_info(self, index: int) -> dict[str, Any]:
        """Env ``index``'s episode summary, for an env whose episode ended."""
        row = self.infos[index]
        info: dict[str, Any] = {name: float(value) for name, value in zip(INFO_FIELDS[1:], row[1:], strict=True)}
        info["episode_length"] = int(row[2])
        cause = CAUSES[int(row[0])]
        info["cause"] = cause
        info["is_success"] = cause == "success"
        return info
