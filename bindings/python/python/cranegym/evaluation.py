"""Paired evaluation of controllers on seeded scenario suites, with reports.

Every controller of a suite runs on the *same* scenarios: scenario ``i`` is
the first episode of an env seeded ``seed + i`` (see
:class:`cranegym.CraneVectorEnv`). Rust controllers — the operator's
time-optimal moves, unshaped or input-shaped, and exported policy MLPs —
run whole episodes in parallel in Rust; Python policies (a stable-baselines3
model, any callable) step all scenarios of a suite together.

Controllers, by spec:

- ``"unshaped"``, ``"zv"``, ``"zvd"``, ``"zvdd"``, ``"ei"``, ``"ei2"``: the
  operator's trapezoid, unshaped or shaped (designed from the rope length the
  controllers are told: the hoist's, or in the ``length_error`` suite a
  mis-estimated one);
- ``"lqr"``: the gain-scheduled LQR of :mod:`cranegym.lqr` tracking the
  unshaped trapezoid, in Rust;
- a path to a ``policy.json`` written by ``agents/train.py``: its MLP, in
  Rust (with the document's ``env_overrides``, the controller-side settings
  it was trained with, such as a residual agent's ``task.action_mode`` and
  ``task.residual``);
- a path to a training run folder (``model.zip`` + ``vecnormalize.pkl``): the
  stable-baselines3 model, in Python;
- a callable ``f(observations) -> actions`` on ``(n, obs_size)`` float32
  arrays.

Metrics per episode (``METRIC_NAMES``): ``success_rate``, ``settle_time``,
``move_time``, ``peak_swing_deg``, ``residual_swing_deg``,
``residual_swing_mm``, ``final_pos_error_m``, ``ise``, ``effort``, ``ctv`` —
defined in ``env/src/metrics.rs``. Reports give means with percentile
bootstrap confidence intervals.
"""

from __future__ import annotations

import csv
import json
import math
import time
import tomllib
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from cranegym import _native
from cranegym._config import as_actions, check_seed

METRIC_NAMES: list[str] = list(_native.METRIC_NAMES)
TRACE_FIELDS: list[str] = list(_native.TRACE_FIELDS)
SHAPERS: list[str] = list(_native.SHAPERS)
RUST_OPERATORS = ["unshaped", *SHAPERS]
BASELINES = [*RUST_OPERATORS, "lqr"]
# The settings a controller may bring to a suite's config: how its actions
# are applied, never the scenarios or the success definition.
CONTROLLER_SETTINGS = {"action_mode", "residual", "action_repeat"}
Policy = Callable[[np.ndarray], np.ndarray]


def suites() -> dict[str, dict[str, Any]]:
    """The scenario suites (``configs/suites.toml``): name → config, overrides, description."""
    return tomllib.loads(_native.suites_text())


@dataclass
class Outcome:
    """One controller on one suite."""

    suite: str
    controller: str
    metrics: np.ndarray
    causes: list[str]
    trace: np.ndarray | None
    scenarios: np.ndarray

    def column(self, name: str) -> np.ndarray:
        """One metric over the episodes."""
        return self.metrics[:, METRIC_NAMES.index(name)]


@dataclass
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

    @property
    def suites(self) -> list[str]:
        return list(dict.fromkeys(o.suite for o in self.outcomes))

    @property
    def controllers(self) -> list[str]:
        return list(dict.fromkeys(o.controller for o in self.outcomes))


def _sb3_policy(run: Path) -> Policy:
    """A stable-baselines3 run folder as a deterministic policy on raw observations."""
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.vec_env import VecNormalize

    from cranegym.sb3 import CraneVecEnv

    model = None
    for algorithm in (PPO, SAC, TD3):
        try:
            model = algorithm.load(run / "model.zip", device="cpu")
            break
        except (KeyError, ValueError, TypeError):
            continue
    if model is None:
        raise ValueError(f"{run / 'model.zip'}: not a PPO, SAC or TD3 model")
    normalization = VecNormalize.load(str(run / "vecnormalize.pkl"), CraneVecEnv(1))
    normalization.training = False

    def policy(observations: np.ndarray) -> np.ndarray:
        actions, _ = model.predict(normalization.normalize_obs(observations), deterministic=True)
        return actions

    return policy


def _policy_document(path: Path) -> tuple[str, dict[str, Any]]:
    """The text of a ``policy.json`` and its controller-side env overrides, checked."""
    text = path.read_text()
    overrides = json.loads(text).get("env_overrides") or {}
    unknown = set(overrides) - {"task"} or set(overrides.get("task", {})) - CONTROLLER_SETTINGS
    if unknown:
        raise ValueError(f"{path}: env_overrides may set only task.{sorted(CONTROLLER_SETTINGS)}, got {sorted(unknown)}")
    return text, overrides


def _resolve(spec: Any) -> tuple[str, Any, dict[str, Any]]:
    """(kind, payload, overrides) of a controller spec: ("operator", shaper), ("lqr", None), ("mlp", json), ("python", callable)."""
    if callable(spec):
        return "python", spec, {}
    if isinstance(spec, str) and spec in RUST_OPERATORS:
        return "operator", None if spec == "unshaped" else spec, {}
    if spec == "lqr":
        return "lqr", None, {}
    if not isinstance(spec, (str, Path)):
        raise TypeError(f"controller: expected a name, a path or a callable, got {type(spec).__name__} {spec!r:.80}")
    path = Path(spec)
    if path.suffix == ".json" and not path.is_file():
        raise FileNotFoundError(f"controller {str(spec)!r}: no policy file at {path.resolve()}")
    if path.is_dir() and (path / "policy.json").is_file():
        path = path / "policy.json"
    if path.is_file() and path.suffix == ".json":
        return ("mlp", *_policy_document(path))
    if path.is_dir() and (path / "model.zip").is_file():
        return "python", _sb3_policy(path), {}
    if path.is_dir():
        raise FileNotFoundError(f"controller {str(spec)!r}: the folder holds neither policy.json nor model.zip (a training run's outputs)")
    raise ValueError(
        f"unknown controller {spec!r}: expected one of {BASELINES}, a policy.json, a training run folder, or a callable"
    )


def _name(spec: Any) -> str:
    if isinstance(spec, str) and spec in BASELINES:
        return spec
    if callable(spec):
        return getattr(spec, "__name__", "policy")
    path = Path(spec)
    return path.parent.name if path.name == "policy.json" else path.stem if path.suffix else path.name


def run_controller(
    suite: str,
    spec: Any,
    episodes: int,
    seed: int,
    num_threads: int | None = None,
    traced: int = 1,
    overrides: Mapping[str, Any] | None = None,
) -> tuple[np.ndarray, list[str], np.ndarray | None, np.ndarray]:
    """Runs one controller on ``episodes`` scenarios of ``suite``; returns metrics, causes, trace 0, scenarios.

    ``overrides`` are merged into the suite's own (e.g. a fixed
    ``task.rope_estimate_error`` for a sensitivity study).
    """
    definition = suite_definition(suite)
    kind, payload, controller_overrides = _resolve(spec)
    merged = tomllib.loads(_native.merge_overrides(definition.get("overrides") or {}, dict(overrides or {}), controller_overrides))
    evaluation = _native.Evaluation(definition["config"], episodes, seed, num_threads, traced, merged)
    if kind == "operator":
        evaluation.run_operator(payload)
    elif kind == "lqr":
        from cranegym.lqr import gain_schedule

        evaluation.run_lqr(*gain_schedule(definition["config"], merged))
    elif kind == "mlp":
        evaluation.run_policy(payload)
    else:
        while not evaluation.done().all():
            actions = as_actions(payload(evaluation.observations()), episodes, evaluation.action_size)
            evaluation.step(actions)
    metrics, causes = evaluation.metrics()
    return metrics, causes, evaluation.trace(0), evaluation.scenarios()


def suite_definition(suite: str) -> dict[str, Any]:
    """One suite's definition; an unknown name is a :class:`cranegym.ConfigError` listing the suites."""
    known = suites()
    if suite not in known:
        raise _native.ConfigError(f"unknown suite {suite!r}; expected one of: {', '.join(known)}")
    return known[suite]


def evaluate(
    controllers: Sequence[Any] | Mapping[str, Any] = tuple(RUST_OPERATORS),
    suites_: Sequence[str] = ("nominal",),
    episodes: int = 100,
    seed: int = 0,
    num_threads: int | None = None,
) -> Results:
    """Runs every controller on the same seeded scenarios of every suite."""
    episodes = _native.check_count(episodes, "episodes", 1, _native.MAX_EPISODES)
    seed = check_seed(seed, episodes - 1)
    known = suites()
    unknown = [s for s in suites_ if s not in known]
    if unknown:
        raise _native.ConfigError(f"unknown suite(s) {unknown}; expected some of {list(known)}")
    named = dict(controllers) if isinstance(controllers, Mapping) else {_name(spec): spec for spec in controllers}
    results = Results(episodes=episodes, seed=seed)
    for suite in suites_:
        for name, spec in named.items():
            start = time.perf_counter()
            metrics, causes, trace, scenarios = run_controller(suite, spec, episodes, seed, num_threads, 1)
            results.seconds[f"{suite}/{name}"] = time.perf_counter() - start
            results.outcomes.append(Outcome(suite, name, metrics, causes, trace, scenarios))
    return results


def bootstrap(values: np.ndarray, resamples: int = 1000, confidence: float = 0.95, seed: int = 0) -> tuple[float, float, float]:
    """Mean and percentile-bootstrap confidence interval of the finite values."""
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return math.nan, math.nan, math.nan
    rng = np.random.default_rng(seed)
    means = rng.choice(finite, size=(resamples, finite.size), replace=True).mean(axis=1)
    tail = (1.0 - confidence) / 2.0
    return float(finite.mean()), float(np.quantile(means, tail)), float(np.quantile(means, 1.0 - tail))


def summary(results: Results) -> list[dict[str, Any]]:
    """One row per suite and controller: every metric's mean and CI bounds."""
    rows = []
    for outcome in results.outcomes:
        row: dict[str, Any] = {"suite": outcome.suite, "controller": outcome.controller, "episodes": len(outcome.causes)}
        for name in METRIC_NAMES:
            mean, low, high = bootstrap(outcome.column(name))
            row[name], row[f"{name}_ci_low"], row[f"{name}_ci_high"] = mean, low, high
        rows.append(row)
    return rows


UNITS = {
    "success_rate": "",
    "settle_time": "s",
    "move_time": "s",
    "peak_swing_deg": "°",
    "residual_swing_deg": "°",
    "residual_swing_mm": "mm",
    "final_pos_error_m": "m",
    "ise": "m²·s",
    "effort": "s",
    "ctv": "",
}


def markdown(results: Results) -> str:
    """Markdown tables, one per suite: mean [95 % CI] of every metric per controller."""
    rows = summary(results)
    definitions = suites()
    lines = [f"Paired evaluation: {results.episodes} scenarios per suite, seed {results.seed}. Mean [95 % bootstrap CI].", ""]
    for suite in results.suites:
        lines += [f"### {suite}", "", definitions[suite]["description"], ""]
        header = ["controller", *[f"{n} [{UNITS[n]}]" if UNITS[n] else n for n in METRIC_NAMES]]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for row in (r for r in rows if r["suite"] == suite):
            cells = [row["controller"]]
            for name in METRIC_NAMES:
                mean, low, high = row[name], row[f"{name}_ci_low"], row[f"{name}_ci_high"]
                cells.append("—" if math.isnan(mean) else f"{_fmt(mean)} [{_fmt(low)}, {_fmt(high)}]")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
    return "\n".join(lines)


def _fmt(value: float) -> str:
    if value == 0 or 0.01 <= abs(value) < 1000:
        return f"{value:.3g}" if abs(value) < 10 else f"{value:.1f}"
    return f"{value:.2e}"


def write_csv(results: Results, path: Path) -> None:
    """``results.csv``: one row per suite and controller, one column per metric mean (and CI bounds)."""
    rows = summary(results)
    columns = ["suite", "controller", "episodes", *METRIC_NAMES, *[f"{n}_ci_{b}" for n in METRIC_NAMES for b in ("low", "high")]]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def sensitivity(
    controllers: Sequence[Any] | Mapping[str, Any],
    errors: Sequence[float] = tuple(np.linspace(-0.3, 0.3, 13)),
    episodes: int = 100,
    seed: int = 0,
    suite: str = "nominal",
) -> dict[str, np.ndarray]:
    """Mean residual swing [°] against the relative error of the rope length every controller is told."""
    named = dict(controllers) if isinstance(controllers, Mapping) else {_name(spec): spec for spec in controllers}
    out: dict[str, np.ndarray] = {"error": np.asarray(errors, dtype=float)}
    index = METRIC_NAMES.index("residual_swing_deg")
    for name, spec in named.items():
        values = [
            np.nanmean(run_controller(suite, spec, episodes, seed, traced=0, overrides={"task": {"rope_estimate_error": float(e)}})[0][:, index])
            for e in errors
        ]
        out[name] = np.asarray(values)
    return out


def write_report(results: Results, out: Path, sensitivity_curves: dict[str, np.ndarray] | None = None) -> list[Path]:
    """Writes ``results.csv``, ``results.md`` and the plots into ``out``; returns the paths."""
    from cranegym import plots

    out.mkdir(parents=True, exist_ok=True)
    write_csv(results, out / "results.csv")
    (out / "results.md").write_text(markdown(results))
    paths = [out / "results.csv", out / "results.md"]
    paths += plots.write_all(results, out, sensitivity_curves)
    return paths
