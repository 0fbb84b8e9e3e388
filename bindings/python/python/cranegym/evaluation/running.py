"""Running controllers on the paired scenarios of the suites."""

from __future__ import annotations

import time
from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from cranegym import _native
from cranegym._buffers import as_actions
from cranegym._config import merge_overrides
from cranegym._seeding import check_seed
from cranegym.evaluation.controllers import RUST_OPERATORS, named_controllers, refuse_string, resolve_controller, suite_settings
from cranegym.evaluation.results import METRIC_NAMES, Outcome, Results
from cranegym.evaluation.scenarios import suite_definition
from cranegym.evaluation.scenarios import suites as known_suites
from cranegym.progress import Display, Progress

__all__ = ["evaluate", "run_controller", "sensitivity"]


def run_controller(
    suite: str,
    spec: Any,
    episodes: int,
    seed: int,
    num_threads: int | None = None,
    traced: int = 1,
    overrides: Mapping[str, Any] | None = None,
) -> tuple[np.ndarray, list[str], np.ndarray | None, np.ndarray, dict[str, Any]]:
    """Runs one controller on ``episodes`` scenarios of ``suite``; returns metrics, causes, trace 0, scenarios and reports.

    The reports are what a planner or the MPC reported per scenario
    (``Evaluation.reports``: plan horizons and times, fallbacks), empty for
    the other controllers.

    ``overrides`` are merged into the suite's own (e.g. a fixed
    ``task.rope_estimate_error`` for a sensitivity study).
    """
    definition = suite_definition(suite)
    kind, payload, controller_overrides = resolve_controller(spec)
    merged = merge_overrides(definition.get("overrides") or {}, overrides or {}, suite_settings(controller_overrides, suite))
    evaluation = _native.Evaluation(definition["config"], episodes, seed, num_threads, traced, merged)
    if kind == "operator":
        evaluation.run_operator(payload)
    elif kind == "lqr":
        from cranegym.evaluation.lqr import gain_schedule

        evaluation.run_lqr(*gain_schedule(definition["config"], merged))
    elif kind == "time_optimal":
        evaluation.run_time_optimal(payload)
    elif kind == "mpc":
        evaluation.run_mpc()
    elif kind == "mlp":
        evaluation.run_policy(payload)
    else:
        while not evaluation.done().all():
            actions = as_actions(payload(evaluation.observations()), episodes, evaluation.action_size)
            evaluation.step(actions)
    metrics, causes = evaluation.metrics()
    return metrics, causes, evaluation.trace(0), evaluation.scenarios(), evaluation.reports()


def evaluate(
    controllers: Sequence[Any] | Mapping[str, Any] = tuple(RUST_OPERATORS),
    suites: Sequence[str] = ("nominal",),
    episodes: int = 100,
    seed: int = 0,
    num_threads: int | None = None,
    progress: bool | Display = False,
) -> Results:
    """Runs every controller on the same seeded scenarios of every suite.

    ``controllers``: a list of specs (see :mod:`cranegym.evaluation`), or a
    mapping of report names to specs; ``suites``: a list of suite names.
    Both are collections: a bare string (``"zv"``, ``"nominal"``) is refused
    with a ``TypeError`` rather than read as a list of its letters.
    ``progress``: show the episodes run, elapsed time, ETA and the last
    controller's success rate (:mod:`cranegym.progress`; True: a bar on a
    terminal, a line a minute elsewhere).
    """
    refuse_string("suites", suites)
    episodes = _native.check_count(episodes, "episodes", 1, _native.MAX_EPISODES)
    seed = check_seed(seed, episodes - 1)
    known = known_suites()
    unknown = [s for s in suites if s not in known]
    if unknown:
        raise _native.ConfigError(f"unknown suite(s) {unknown}; expected some of {list(known)}")
    named = named_controllers(controllers)
    results = Results(episodes=episodes, seed=seed)
    shown = None
    if progress is not False:
        shown = Progress(episodes * len(suites) * len(named), "evaluate", unit="episodes", display="auto" if progress is True else progress)
    for suite in suites:
        for name, spec in named.items():
            start = time.perf_counter()
            metrics, causes, trace, scenarios, reports = run_controller(suite, spec, episodes, seed, num_threads, 1)
            results.seconds[f"{suite}/{name}"] = time.perf_counter() - start
            results.outcomes.append(Outcome(suite, name, metrics, causes, trace, scenarios, reports))
            if shown is not None:
                success = float(np.mean(results.outcomes[-1].column("success_rate")))
                shown.update(len(results.outcomes) * episodes, success, f"{suite}/{name}")
    if shown is not None:
        shown.close()
    return results


def sensitivity(
    controllers: Sequence[Any] | Mapping[str, Any],
    errors: Sequence[float] = tuple(np.linspace(-0.3, 0.3, 13)),
    episodes: int = 100,
    seed: int = 0,
    suite: str = "nominal",
) -> dict[str, np.ndarray]:
    """Mean residual swing [°] against the relative error of the rope length every controller is told."""
    named = named_controllers(controllers)
    out: dict[str, np.ndarray] = {"error": np.asarray(errors, dtype=float)}
    index = METRIC_NAMES.index("residual_swing_deg")
    for name, spec in named.items():
        values = [
            np.nanmean(
                run_controller(suite, spec, episodes, seed, traced=0, overrides={"task": {"rope_estimate_error": float(e)}})[0][:, index]
            )
            for e in errors
        ]
        out[name] = np.asarray(values)
    return out
