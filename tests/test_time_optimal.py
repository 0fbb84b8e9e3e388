"""The time-optimal baseline: its LP commands settle the linear model, beat ZV, and run in the evaluation."""

import math

import numpy as np
import pytest
import scipy.integrate

from cranegym import _native, evaluation
from cranegym._config import resolve
from cranegym.evaluation import time_optimal
from cranegym.evaluation.time_optimal import AxisProblem

# Few scenarios: each plan solves about twenty LPs.
SCENARIOS = 5


def _rhs(axis: AxisProblem, rope: float, u: float):
    """The linearised pendulum under its drive, from the physics (not the module's matrices): for an ODE solver."""
    g, m1, m2 = axis.gravity, axis.base_mass, axis.load

    def derivative(_t, s):
        if axis.force:
            x, v, w, z, theta, rate = s
            force = axis.kp * (w - v) + z
            accel = (force + m2 * g * theta) / m1
            return [v, accel, (u - w) / axis.lag, axis.ki * (w - v), rate, -(g * theta + accel) / rope]
        x, v, theta, rate = s
        accel = (u - v) / axis.lag
        return [v, accel, rate, -(g * theta + accel) / rope]

    return derivative


def _simulate(axis: AxisProblem, rope: float, references: np.ndarray, dt: float, periods: int) -> np.ndarray:
    """States at every period boundary under the held references (zero after them), integrated by RK45."""
    state = np.zeros(6 if axis.force else 4)
    state[-2:] = axis.swing
    states = [state]
    for k in range(periods):
        u = references[k] if k < len(references) else 0.0
        w = state[2] if axis.force else state[1]
        # The setpoint's rate stays within the drive's limit: the rate limiter of the env never engages.
        assert abs(u - w) / axis.lag <= axis.max_accel * (1 + 1e-6), (k, u, w)
        state = scipy.integrate.solve_ivp(_rhs(axis, rope, u), (0.0, dt), state, rtol=1e-10, atol=1e-12).y[:, -1]
        states.append(state)
    return np.array(states)


@pytest.fixture(scope="module")
def nominal():
    """The first scenarios of the nominal suite, their plans and ZV's metrics on them."""
    document = resolve("polar_crane")
    run = _native.Evaluation("polar_crane", SCENARIOS, 0, None, 0)
    scenarios, inputs = run.scenarios(), run.plan_inputs()
    plan = time_optimal.plan_scenarios(document, scenarios, inputs)
    zv = _native.Evaluation("polar_crane", SCENARIOS, 0, None, 0)
    zv.run_operator("zv")
    return document, scenarios, inputs, plan, zv.metrics()[0]


def test_the_plan_settles_every_nominal_scenario_in_the_linear_model(nominal):
    document, scenarios, inputs, plan, _ = nominal
    task, dt = document["task"], document["sim"]["dt"]
    hold = round(task["hold_time"] / dt)
    assert (plan.horizons > 0).all()
    for i, scenario in enumerate(scenarios):
        row = {key: np.asarray(value)[i] for key, value in inputs.items()}
        axes = time_optimal.axis_problems(document, scenario, row)
        rope, horizon = scenario[2], plan.horizons[i]
        # Each axis' references: the table times its top speed along the axis.
        runs = [_simulate(axis, rope, plan.tables[i, :horizon, j] * axis.max_speed, dt, horizon + hold) for j, axis in enumerate(axes)]
        window = [r[horizon:] for r in runs]
        omega = math.sqrt(axes[0].gravity / rope)
        offsets = np.stack([w[:, 0] - axis.distance + rope * w[:, -2] for w, axis in zip(window, axes, strict=True)])
        amplitude = np.sqrt(sum(w[:, -2] ** 2 + (w[:, -1] / omega) ** 2 for w in window))
        speeds = np.stack([np.abs(w[:, 1]) / axis.max_speed for w, axis in zip(window, axes, strict=True)])
        # The task's success set at every sample of the hold, in 2-D.
        assert np.hypot(*offsets).max() <= task["position_tolerance"], i
        assert amplitude.max() <= task["swing_tolerance"], i
        assert speeds.max() <= time_optimal.AT_REST, i
        # Each axis' payload offset swings within |x − d| + l A_axis after
        # the hold, so the free swing keeps the 2-D distance inside forever.
        reach = [
            abs(w[-1, 0] - axis.distance) + rope * math.hypot(w[-1, -2], w[-1, -1] / omega) for w, axis in zip(window, axes, strict=True)
        ]
        assert math.hypot(*reach) <= task["position_tolerance"], i


def test_the_plan_is_no_slower_than_zv(nominal):
    # ZV is a swing-free move within the same limits, so the minimum time
    # cannot exceed its settle time (up to the linearisation; measured margin > 1 s).
    _, _, _, plan, zv = nominal
    zv_settle = zv[:, evaluation.METRIC_NAMES.index("settle_time")]
    assert (plan.settle_time <= zv_settle).all(), (plan.settle_time, zv_settle)


def test_the_robust_plan_is_no_faster_and_bounds_the_swing_across_the_band():
    document = resolve("polar_crane_kinematic")
    tol = time_optimal.tolerances(document)
    axis = AxisProblem(False, 0.5, 1 / 6, 0.1, 0.0, 0.0, 0.0, 1.0, 1.0, 9.81, 1.0, (0.0, 0.0))
    rope = 12.0
    nominal_horizon, _ = time_optimal.min_horizon(axis, tol, [rope], -1, 120)
    ropes = [rope, 0.8 * rope, 1.2 * rope]
    robust_horizon, references = time_optimal.min_horizon(axis, tol, ropes, nominal_horizon - 1, nominal_horizon + 20)
    assert robust_horizon > nominal_horizon > 0 and references is not None
    for length in ropes:
        final = _simulate(axis, length, references, tol.dt, robust_horizon + tol.hold)[-1]
        amplitude = math.hypot(final[-2], final[-1] / math.sqrt(9.81 / length))
        assert amplitude <= tol.swing, length


def test_time_optimal_runs_in_the_paired_evaluation():
    results = evaluation.evaluate(["zv", "time_optimal"], ["nominal"], episodes=3)
    zv, best = (o.metrics for o in results.outcomes)
    assert best[:, 0].all()
    settle = evaluation.METRIC_NAMES.index("settle_time")
    assert (best[:, settle] < zv[:, settle]).all()


@pytest.mark.parametrize(
    ("suite", "field"),
    [
        ("hoisting", "task.target.rope_offset"),
        ("hook", "rigging_length"),
        ("tower", r"centrifugal acceleration .* 0\.351 m/s², must stay within 10%"),
    ],
)
def test_configs_it_is_not_exact_for_are_refused(suite, field):
    with pytest.raises(_native.ConfigError, match=field):
        evaluation.evaluate(["time_optimal"], [suite], episodes=1)


def test_playback_tables_are_checked():
    run = _native.Evaluation("polar_crane", 2, 0, None, 0)
    with pytest.raises(_native.ShapeError, match=r"expected \(2, steps, 2\), got \[1, 3, 2\]"):
        run.run_playback(np.zeros((1, 3, 2), dtype=np.float32))
    with pytest.raises(_native.ConfigError, match=r"playback table.*\[-1, 1\].*got 1.5 at row 2, axis 1"):
        tables = np.full((2, 3, 2), 0.5, dtype=np.float32)
        tables[1, 2, 1] = 1.5
        run.run_playback(tables)


def _outcome(controller: str, settle: list[float]) -> evaluation.Outcome:
    metrics = np.full((len(settle), len(evaluation.METRIC_NAMES)), np.nan)
    metrics[:, evaluation.METRIC_NAMES.index("settle_time")] = settle
    metrics[:, 0] = np.isfinite(settle)
    return evaluation.Outcome("nominal", controller, metrics, ["success"] * len(settle), None, np.zeros((len(settle), 11)))


def test_the_report_gives_each_controllers_excess_over_time_optimal(tmp_path):
    results = evaluation.Results(episodes=3, seed=0)
    results.outcomes = [
        _outcome("time_optimal", [10.0, 12.0, np.nan]),
        _outcome("zv", [13.0, 14.0, 20.0]),
        _outcome("lqr", [11.5, 15.0, 16.0]),
    ]
    text = evaluation.markdown(results)
    section = text[text.index("in excess of `time_optimal`") :]
    # Paired on the two scenarios both settled: zv 3 and 2 s over, lqr 1.5 and 3.
    assert "| zv | 2 | 2.5 [2, 3] | 2.5 | 2 | 3 |" in section, section
    assert "| lqr | 2 | 2.25 [1.5, 3] | 2.25 | 1.5 | 3 |" in section, section
    assert "time_optimal |" not in section.split("\n", 4)[-1]
    paths = evaluation.write_report(results, tmp_path)
    assert tmp_path / "settle_excess_nominal.png" in paths and (tmp_path / "settle_excess_nominal.png").stat().st_size > 0
    # No trace was recorded: no (empty) swing plot.
    assert not any(p.name.startswith("swing_") for p in paths)
    # Without time_optimal there is no such section or plot.
    results.outcomes = results.outcomes[1:]
    assert "in excess of" not in evaluation.markdown(results)
    assert not any("settle_excess" in p.name for p in evaluation.write_report(results, tmp_path / "plain"))
