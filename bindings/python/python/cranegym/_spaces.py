"""The observation and action spaces of one environment."""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

__all__ = ["action_space", "observation_space"]


def observation_space(size: int) -> spaces.Box:
    """``size`` observation entries, each scaled and clipped to ``[-1, 1]``."""
    return spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)


def action_space(size: int) -> spaces.Box:
    """``size`` references as fractions of the drive limits, in ``[-1, 1]``."""
    return spaces.Box(-1.0, 1.0, shape=(size,), dtype=np.float32)
