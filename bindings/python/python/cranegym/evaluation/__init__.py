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
- ``"lqr"``: the gain-scheduled LQR of :mod:`cranegym.evaluation.lqr` tracking the
  unshaped trapezoid, in Rust;
- ``"time_optimal"``, ``"time_optimal_robust"``: the physical limit, the
  minimum-time command of the linearised crane into the success set,
  planned in Rust when each scenario starts (``docs/planning.md``); the
  robust one over a band of rope lengths around the told one;
- ``"mpc"``: receding-horizon control of each axis from the estimated state,
  tracking the plan (the robust one where the config declares the told rope
  uncertain) under a headroom of the drives' limits, in Rust
  (``docs/planning.md``, "MPC");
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
defined in ``env/src/task/metrics.rs``. Reports give means with percentile
bootstrap confidence intervals.

``Evaluation`` is the native set of paired scenarios itself, for a driver
that plans or steps them on its own: ``plan_inputs()`` gives each scenario's
start, target and model, ``run_playback(tables)`` runs precomputed command
tables, ``step(actions)`` advances every scenario by one control period
(``agents/bench/oracle.py`` plays SciPy's plans through it).
"""

from cranegym._native import Evaluation
from cranegym.evaluation.controllers import (
    BASELINES,
    CONTROLLER_SETTINGS,
    MPC,
    RUST_OPERATORS,
    SHAPERS,
    TIME_OPTIMAL,
    TWO_MODE_SHAPERS,
    Policy,
    baselines,
    check_controller_settings,
    suite_settings,
)
from cranegym.evaluation.report import UNITS, markdown, write_csv, write_report, write_tables
from cranegym.evaluation.results import METRIC_NAMES, TRACE_FIELDS, Outcome, Results
from cranegym.evaluation.running import evaluate, run_controller, sensitivity
from cranegym.evaluation.scenarios import suite_definition, suites
from cranegym.evaluation.statistics import bootstrap, summary

__all__ = [
    "BASELINES",
    "CONTROLLER_SETTINGS",
    "METRIC_NAMES",
    "MPC",
    "RUST_OPERATORS",
    "SHAPERS",
    "TIME_OPTIMAL",
    "TRACE_FIELDS",
    "TWO_MODE_SHAPERS",
    "UNITS",
    "Evaluation",
    "Outcome",
    "Policy",
    "Results",
    "baselines",
    "bootstrap",
    "check_controller_settings",
    "evaluate",
    "markdown",
    "run_controller",
    "sensitivity",
    "suite_definition",
    "suite_settings",
    "suites",
    "summary",
    "write_csv",
    "write_report",
    "write_tables",
]
