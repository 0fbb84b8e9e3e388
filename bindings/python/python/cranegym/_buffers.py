"""The arrays a batch step exchanges with the core: actions in, outputs out."""

from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt

from cranegym import _native

__all__ = ["CAUSES", "INFO_FIELDS", "INFO_KEYS", "NativeBatch", "StepBuffers", "as_actions"]

# The episode-end causes by code (`Cause` in env/src/task/mod.rs): info["cause"]
# holds the code, 0 ("running") on every step that does not end an episode.
CAUSES: tuple[str, ...] = tuple(_native.cause_names())
# The fields of the info row the core writes per env and step.
INFO_FIELDS: tuple[str, ...] = tuple(_native.INFO_FIELDS)
# Info keys that hold a vector per env, and the row's fields of its components.
_VECTOR_FIELDS: dict[str, tuple[str, ...]] = {"wind": ("wind_x", "wind_y", "wind_z")}
# Each scalar info field's column in the core's info rows, by name.
_INFO_COLUMNS: dict[str, int] = {
    name: j for j, name in enumerate(INFO_FIELDS) if not any(name in fields for fields in _VECTOR_FIELDS.values())
}
# Each vector info key's columns, in component order.
_VECTOR_COLUMNS: dict[str, list[int]] = {key: [INFO_FIELDS.index(f) for f in fields] for key, fields in _VECTOR_FIELDS.items()}
# The keys of every step's info: the row's scalar fields, its vectors and `is_success`.
INFO_KEYS: tuple[str, ...] = (*_INFO_COLUMNS, *_VECTOR_COLUMNS, "is_success")
# Fields that count, as integers; the other fields are floats.
_INTEGER_FIELDS = ("cause", "episode_length", "task_version")
_SUCCESS = CAUSES.index("success")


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
    """Fresh output arrays for one batch step, as the core lays them out and writes them.

    The arrays come from :func:`cranegym._native.step_arrays`, by the core's
    table of outputs (``_native.STEP_FIELDS``), and go back to the batch's
    ``step`` as that one dict; the flags are bytes, read here as bools.
    Fresh per step, because callers keep what a step returns (gymnasium's
    vector envs copy their buffers for the same reason).
    """

    __slots__ = ("arrays", "final_observations", "infos", "observations", "rewards", "terminated", "truncated")

    def __init__(self, num_envs: int, observation_size: int) -> None:
        self.arrays = _native.step_arrays(num_envs, observation_size)
        self.observations: npt.NDArray[np.float32] = self.arrays["observations"]
        self.rewards: npt.NDArray[np.float32] = self.arrays["rewards"]
        self.terminated: npt.NDArray[np.bool_] = self.arrays["terminated"].view(np.bool_)
        self.truncated: npt.NDArray[np.bool_] = self.arrays["truncated"].view(np.bool_)
        self.final_observations: npt.NDArray[np.float32] = self.arrays["final_observations"]
        self.infos: npt.NDArray[np.float64] = self.arrays["infos"]

    def step(self, batch: NativeBatch, actions: npt.NDArray[np.float32]) -> None:
        """Steps ``batch`` into these buffers."""
        batch.step(actions, self.arrays)

    def ended(self) -> npt.NDArray[np.intp]:
        """The indices of the envs whose episode ended at this step."""
        return np.flatnonzero(self.terminated | self.truncated)

    def stepped(self) -> npt.NDArray[np.bool_]:
        """Where the env stepped, rather than being reset by a next-step autoreset.

        A step counts at least one step of its episode; the reset's row is
        the new episode's start, with none.
        """
        return self.infos[:, _INFO_COLUMNS["episode_length"]] > 0

    def info_columns(self) -> dict[str, npt.NDArray[Any]]:
        """Every env's info (:data:`INFO_KEYS`) as one array per key, fresh arrays.

        ``cause`` and ``episode_length`` are ``int64``, ``is_success``
        ``bool``, ``wind`` ``float64`` of shape ``(num_envs, 3)``, the rest
        ``float64``: the dtypes and shapes gymnasium's vector envs give the
        Python ``int``, ``bool``, ``float`` and arrays of :meth:`info`.
        """
        columns: dict[str, npt.NDArray[Any]] = {}
        for name, j in _INFO_COLUMNS.items():
            column = self.infos[:, j]
            columns[name] = column.astype(np.int64) if name in _INTEGER_FIELDS else column.copy()
        for key, js in _VECTOR_COLUMNS.items():
            columns[key] = self.infos[:, js]
        columns["is_success"] = columns["cause"] == _SUCCESS
        return columns

    def info(self, index: int) -> dict[str, Any]:
        """Env ``index``'s info (:data:`INFO_KEYS`): the episode so far, its summary where it ended.

        Scalars are Python ``int`` and ``float``; ``wind`` is a fresh
        ``float64`` array of shape ``(3,)``.
        """
        row = self.infos[index]
        info: dict[str, Any] = {}
        for name, j in _INFO_COLUMNS.items():
            info[name] = int(row[j]) if name in _INTEGER_FIELDS else float(row[j])
        for key, js in _VECTOR_COLUMNS.items():
            info[key] = row[js]
        info["is_success"] = info["cause"] == _SUCCESS
        return info
