"""The LQR baseline: gains on the linearised swing, scheduled on the rope length.

Each horizontal axis — the slew in arc length at the trolley radius with the
tangential swing ``β``, the trolley with the radial swing ``α`` — is a
pendulum under a suspension point that a speed-controlled drive moves
(``docs/baselines.md``, "LQR"). Linearised about the hanging payload, with
the drive's speed following its reference ``u`` along a first-order lag
``τ``::

    ẋ = v,   v̇ = (u − v) / τ,   θ̈ = −(g / l) θ − v̇ / l

For a force drive the lag adds the PI speed loop's ``2 / bandwidth`` to the
reference shaping's ``τ`` (its two poles at ``−bandwidth``). The state is the
deviation from the operator's unshaped trapezoid, whose speed is fed
forward; the gains are those of the continuous-time LQR (SciPy's Riccati
solver) with Bryson's weights: the position tolerance, the drive's top
speed, the swing tolerance and its rate at the pendulum frequency. The Rust
controller interpolates them linearly in the estimated rope length.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from cranegym._config import resolve

__all__ = ["AxisModel", "axis_models", "gain_schedule", "linear_model", "lqr_gain"]

SCHEDULE_POINTS = 24


@dataclass(frozen=True)
class AxisModel:
    """One horizontal axis: drive lag, top speed along the axis, gravity."""

    name: str
    lag: float  # s
    max_speed: float  # m/s along the axis
    gravity: float  # m/s²


def axis_models(config: Mapping[str, Any]) -> list[AxisModel]:
    """The slew and trolley axis models of a config (as :func:`cranegym.load_config` returns it)."""
    crane, drives = config["crane"], config["drives"]
    models = []
    for name in ("slew", "trolley"):
        drive = drives[name]
        lag = drive["time_constant"] + (2.0 / drive["bandwidth"] if drive["kind"] == "force" else 0.0)
        # The slew's top speed as an arc at the rail, where the bridge speed is rated.
        speed = drive["max_speed"] * (crane["rail_radius"] if name == "slew" else 1.0)
        models.append(AxisModel(name, lag, speed, crane["gravity"]))
    return models


def linear_model(model: AxisModel, rope: float) -> tuple[np.ndarray, np.ndarray]:
    """``(A, B)`` of ``(x, v, θ, θ̇)`` with the speed reference as input, at rope length ``rope``."""
    tau, g, l = model.lag, model.gravity, rope
    a = np.array(
        [
            [0.0, 1.0, 0.0, 0.0],
            [0.0, -1.0 / tau, 0.0, 0.0],
            [0.0, 0.0, 0.0, 1.0],
            [0.0, 1.0 / (l * tau), -g / l, 0.0],
        ]
    )
    b = np.array([[0.0], [1.0 / tau], [0.0], [-1.0 / (l * tau)]])
    return a, b


def lqr_gain(model: AxisModel, rope: float, position_tolerance: float, swing_tolerance: float) -> np.ndarray:
    """The LQR gain ``K`` (shape ``(4,)``) of one axis at rope length ``rope``, Bryson's weights."""
    a, b = linear_model(model, rope)
    omega = np.sqrt(model.gravity / rope)
    q = np.diag([1.0 / position_tolerance**2, 1.0 / model.max_speed**2, 1.0 / swing_tolerance**2, 1.0 / (swing_tolerance * omega) ** 2])
    r = np.array([[1.0 / model.max_speed**2]])
    p = scipy.linalg.solve_continuous_are(a, b, q, r)
    return np.linalg.solve(r, b.T @ p).ravel()


def gain_schedule(
    config: str = "polar_crane", overrides: Mapping[str, Any] | None = None, points: int = SCHEDULE_POINTS
) -> tuple[np.ndarray, np.ndarray]:
    """Rope lengths (geometric over the rope limits) and gains, shape ``(points, 2, 4)``, for a config."""
    document = resolve(config, overrides)
    crane, task = document["crane"], document["task"]
    ropes = np.geomspace(crane["rope_min"], crane["rope_max"], points)
    models = axis_models(document)
    gains = np.array([[lqr_gain(model, rope, task["position_tolerance"], task["swing_tolerance"]) for model in models] for rope in ropes])
    return ropes, gains
