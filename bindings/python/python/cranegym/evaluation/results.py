"""The outcomes of an evaluation: per-episode metrics by suite and controller."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from cranegym import _native

__all__ = ["METRIC_NAMES", "TRACE_FIELDS", "Outcome", "Results"]

METRIC_NAMES: list[str] = list(_native.METRIC_NAMES)
TRACE_FIELDS: list[str] = list(_native.TRACE_FIELDS)


@dataclass
class Outcome:
    """One controller on one suite."""

    suite: str
    controller: str
    metrics: np.ndarray
    causes: list[str]
    trace: np.ndarray | None
    scenarios: np.ndarray
    # What a planner or the MPC reported per scenario (`Evaluation.reports`):
    # arrays by name, empty for the other controllers.
    reports: dict[str, Any] = field(default_factory=dict)

    def column(self, name: str) -> np.ndarray:
        """One metric over the episodes."""
        return self.metrics[:, METRIC_NAMES.index(name)]


@dataclass(repr=False)
class Results:
    """Outcomes of an evaluation, by suite and controller."""

    outcomes: list[Outcome] = field(default_factory=list)
    episodes: int = 0
    seed: int = 0
    seconds: dict[str, float] = field(default_factory=dict)

    def get(self, suite: str, controller: str) -> Outcome:
        for outcome in self.outcomes:
            if outcome.suite == suite and outcome.controller == controller:
                return outcome
        raise KeyError(f"no outcome for suite {suite!r} and controller {controller!r}")

    def __repr__(self) -> str:
        # What was evaluated, not the per-episode arrays (kilobytes of them).
        return f"Results(suites={self.suites}, controllers={self.controllers}, episodes={self.episodes}, seed={self.seed})"

    @property
    def suites(self) -> list[str]:
        return list(dict.fromkeys(o.suite for o in self.outcomes))

    @property
    def controllers(self) -> list[str]:
        return list(dict.fromkeys(o.controller for o in self.outcomes))
