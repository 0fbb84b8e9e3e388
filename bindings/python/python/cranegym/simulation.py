"""Direct simulation: the system-identification and validation entry point."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cranegym import _native

__all__ = ["HOOK_STATE_NAMES", "STATE_NAMES", "simulate"]

STATE_NAMES = ("phi", "r", "l", "alpha", "beta", "phi_dot", "r_dot", "l_dot", "alpha_dot", "beta_dot")

#: The columns of ``simulate`` with rigging (``rigging_length > 0``): the
#: hook's swing ``alpha1, beta1`` and the payload's ``alpha2, beta2``.
HOOK_STATE_NAMES = (
    "phi", "r", "l", "alpha1", "beta1", "alpha2", "beta2",
    "phi_dot", "r_dot", "l_dot", "alpha1_dot", "beta1_dot", "alpha2_dot", "beta2_dot",
)  # fmt: skip


def _vector(name: str, value: Any, shape: tuple[int, ...], meaning: str) -> np.ndarray:
    array = np.asarray(value)
    if array.dtype.kind not in "fiu":
        raise TypeError(f"{name}: expected real numbers, got dtype {array.dtype}")
    if array.shape != shape and not (len(shape) == 2 and array.ndim == 2 and array.shape[1] == shape[1]):
        expected = f"({shape[0]},)" if len(shape) == 1 else "(T, 3)"
        raise _native.ShapeError(f"wrong shape for `{name}`: expected {expected} for {meaning}, got {tuple(array.shape)}")
    return np.ascontiguousarray(array, dtype=np.float64)


def simulate(
    params: Mapping[str, float] | str | None,
    q0: Sequence[float],
    qd0: Sequence[float],
    inputs: Any,
    dt: float,
    drive: str | Sequence[str] = "kinematic",
    substeps: int = _native.DEFAULT_SUBSTEPS,
) -> np.ndarray:
    """Simulates the crane open-loop with inputs held over each control interval.

    Args:
        params: crane parameters by name (``cranegym.parameter_names()``;
            missing ones take their defaults), a preset name (its
            ``[crane]`` section), or ``None`` for the defaults.
        q0: initial ``(φ, r, l, α, β)`` [rad, m, m, rad, rad]; with rigging
            (``rigging_length > 0``, the hook model of ``docs/model.md``)
            ``(φ, r, l, α1, β1, α2, β2)``: the hook's and the payload's swing.
        qd0: initial rates of ``q0``.
        inputs: shape ``(T, 3)``, ``(slew, trolley, hoist)`` per interval:
            accelerations (``φ̈`` rad/s², ``r̈``, ``l̈`` m/s²) for a kinematic
            axis; for a force axis the generalised force along the increasing
            coordinate (N·m, N; holding a hanging load takes ``Q_l = -m2 g``,
            ``m2`` the payload and the hook block).
        dt: control interval [s], in ``(0, 1]`` and at most a tenth of the
            shortest rope's swing period per substep (RK4's resolution).
        drive: ``"kinematic"``, ``"force"``, or one of those per axis.
        substeps: RK4 substeps per interval, 1 to 1000; with rigging the
            fewest: the hook model takes as many more as its fast swing
            needs at the interval's rope (``docs/model.md``).

    Returns:
        ``float64`` array of shape ``(T + 1, 10)``: the states at the control
        instants, ordered ``(φ, r, l, α, β, φ̇, ṙ, l̇, α̇, β̇)``
        (:data:`STATE_NAMES`); with rigging ``(T + 1, 14)``
        (:data:`HOOK_STATE_NAMES`).

    Raises:
        cranegym.ShapeError, cranegym.NonFiniteError, cranegym.ConfigError,
        cranegym.SimulationError (the state left the model's domain), TypeError.
    """
    # 5 or 7 coordinates; which one the parameters need is checked in Rust.
    coordinates = 7 if np.shape(q0) == (7,) else 5
    meaning = "(phi, r, l, alpha, beta)" if coordinates == 5 else "(phi, r, l, alpha1, beta1, alpha2, beta2)"
    q0_array = _vector("q0", q0, (coordinates,), meaning)
    qd0_array = _vector("qd0", qd0, (coordinates,), f"the rates of {meaning}")
    inputs_array = _vector("inputs", inputs, (0, 3), "(slew, trolley, hoist) per step")
    return _native.simulate(
        dict(params) if isinstance(params, Mapping) else params,
        q0_array,
        qd0_array,
        inputs_array,
        _period(dt),
        drive,
        substeps,
    )


def _period(dt: Any) -> float:
    """``dt`` as a float; its range (0, 1] s and resolution are checked in Rust."""
    try:
        return float(dt)
    except (TypeError, ValueError):
        raise _native.ConfigError(f"invalid value for `dt`: expected a number of seconds, got {dt!r}") from None
