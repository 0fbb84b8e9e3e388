"""The time-optimal plans of the Rust core: against the SciPy oracle, the linear and the nonlinear model, and their failures by cause."""

import math

import numpy as np
import pytest
import scipy.integrate

from agents.bench import scipy_time_optimal as oracle
from agents.bench.scipy_time_optimal import AxisProblem
from cranegym import _native, evaluation
from cranegym._config import resolve
from cranegym.evaluation.scenarios import suite_definition

# The oracle's sample: 20 scenarios in all (SciPy takes about 3 s a nominal
# plan and 10 s a robust one), the 200-scenario run is `make bench-plan`'s.
ORACLE_NOMINAL = 16
ORACLE_ROBUST = 4


def _rhs(axis: AxisProblem, rope: float, u: float):
    """The linearised pendulum under its drive, from the physics (not the planner's matrices): for an ODE solver."""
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
        assert abs(u) <= axis.max_speed * (1 + 1e-6), (k, u)
        state = scipy.integrate.solve_ivp(_rhs(axis, rope, u), (0.0, dt), state, rtol=1e-10, atol=1e-12).y[:, -1]
        states.append(state)
    return np.array(states)


def _oracle_plans(suite: str, episodes: int, robust: bool):
    """The suite's first scenarios planned by SciPy and by Rust (an evaluation of each), with the metrics of both."""
    overrides = suite_definition(suite).get("overrides") or {}
    scipy_run = _native.Evaluation("polar_crane", episodes, 0, None, 0, overrides)
    plan = oracle.plan_scenarios(resolve("polar_crane", overrides), scipy_run.scenarios(), scipy_run.plan_inputs(), robust=robust)
    scipy_run.run_playback(plan.tables)
    rust_run = _native.Evaluation("polar_crane", episodes, 0, None, 0, overrides)
    rust_run.run_time_optimal(robust)
    return plan, scipy_run.metrics()[0], rust_run.reports(), rust_run.metrics()[0]


@pytest.mark.parametrize(("suite", "episodes", "robust"), [("nominal", ORACLE_NOMINAL, False), ("length_error", ORACLE_ROBUST, True)])
def test_the_rust_plan_matches_the_scipy_oracle(suite, episodes, robust):
    plan, scipy_metrics, reports, rust_metrics = _oracle_plans(suite, episodes, robust)
    assert (plan.horizons > 0).all() and all(cause is None for cause in reports["fallback"])
    # The same bound within one control period (the Rust plan's success set
    # has second-order cones where SciPy's has 16-gons).
    assert np.abs(reports["horizon"] - plan.horizons).max() <= 1, (reports["horizon"], plan.horizons)
    # The Rust plan settles the nonlinear crane wherever SciPy's does.
    success = evaluation.METRIC_NAMES.index("success_rate")
    assert (rust_metrics[:, success] >= scipy_metrics[:, success]).all()


@pytest.fixture(scope="module")
def nominal():
    """The first nominal scenarios, their Rust plans, the oracle's axis models of them and ZV's metrics."""
    document = resolve("polar_crane")
    run = _native.Evaluation("polar_crane", 5, 0, None, 0)
    plans = [run.plan(i, False) for i in range(5)]
    zv = _native.Evaluation("polar_crane", 5, 0, None, 0)
    zv.run_operator("zv")
    return document, run.scenarios(), run.plan_inputs(), plans, zv.metrics()[0]


def test_the_plan_settles_every_nominal_scenario_in_the_linear_model(nominal):
    document, scenarios, inputs, plans, _ = nominal
    task, dt = document["task"], document["sim"]["dt"]
    hold = round(task["hold_time"] / dt)
    for i, (scenario, (table, horizon, bound)) in enumerate(zip(scenarios, plans, strict=True)):
        assert table.shape == (horizon, 2) and bound == pytest.approx((horizon - 1) * dt)
        row = {key: np.asarray(value)[i] for key, value in inputs.items()}
        axes = oracle.axis_problems(document, scenario, row)
        rope = scenario[2]
        # Each axis' references: the table times its top speed along the axis.
        runs = [_simulate(axis, rope, table[:, j] * axis.max_speed, dt, horizon + hold) for j, axis in enumerate(axes)]
        window = [r[horizon:] for r in runs]
        omega = math.sqrt(axes[0].gravity / rope)
        offsets = np.stack([w[:, 0] - axis.distance + rope * w[:, -2] for w, axis in zip(window, axes, strict=True)])
        amplitude = np.sqrt(sum(w[:, -2] ** 2 + (w[:, -1] / omega) ** 2 for w in window))
        speeds = np.stack([np.abs(w[:, 1]) / axis.max_speed for w, axis in zip(window, axes, strict=True)])
        # The task's success set at every sample of the hold, in 2-D.
        assert np.hypot(*offsets).max() <= task["position_tolerance"], i
        assert amplitude.max() <= task["swing_tolerance"], i
        assert speeds.max() <= oracle.AT_REST, i
        # Each axis' payload offset swings within |x − d| + l A_axis after
        # the hold, so the free swing keeps the 2-D distance inside forever.
        reach = [
            abs(w[-1, 0] - axis.distance) + rope * math.hypot(w[-1, -2], w[-1, -1] / omega) for w, axis in zip(window, axes, strict=True)
        ]
        assert math.hypot(*reach) <= task["position_tolerance"], i


def test_the_plan_is_no_slower_than_zv(nominal):
    # ZV is a swing-free move within the same limits, so the minimum time
    # cannot exceed its settle time (up to the linearisation; measured margin > 1 s).
    *_, plans, zv = nominal
    zv_settle = zv[:, evaluation.METRIC_NAMES.index("settle_time")]
    bounds = np.array([bound for _, _, bound in plans])
    assert (bounds <= zv_settle).all(), (bounds, zv_settle)


def test_the_robust_plan_bounds_the_swing_across_the_band():
    # A kinematic crane: the oracle's axis model of a plan's references at the
    # told rope and at the band's ends, integrated independently.
    document = resolve("polar_crane_kinematic")
    run = _native.Evaluation("polar_crane_kinematic", 3, 0, None, 0)
    tol, dt = oracle.tolerances(document), document["sim"]["dt"]
    for i, scenario in enumerate(run.scenarios()):
        row = {key: np.asarray(value)[i] for key, value in run.plan_inputs().items()}
        axes = oracle.axis_problems(document, scenario, row)
        (_, nominal_horizon, _), (table, horizon, _) = run.plan(i, False), run.plan(i, True)
        assert horizon >= nominal_horizon
        rope = scenario[2]
        for factor in (1.0 - _native.ROBUST_BAND, 1.0, 1.0 + _native.ROBUST_BAND):
            for j, axis in enumerate(axes):
                final = _simulate(axis, rope * factor, table[:, j] * axis.max_speed, dt, horizon + tol.hold)[-1]
                amplitude = math.hypot(final[-2], final[-1] / math.sqrt(axis.gravity / (rope * factor)))
                assert amplitude <= tol.swing * (1 + 1e-6), (i, factor, j)


def _rigid_bound(document: dict, scenario: np.ndarray, target: np.ndarray) -> float:
    """No plan can settle before both axes' rigid trapezoids over their distance less the position tolerance [s]."""
    drives, tolerance = document["drives"], document["task"]["position_tolerance"]
    arc = 0.5 * (scenario[1] + target[1])
    distances = {"slew": arc * abs(math.remainder(target[0] - scenario[0], 2 * math.pi)), "trolley": abs(target[1] - scenario[1])}
    times = []
    for name, distance in distances.items():
        scale = arc if name == "slew" else 1.0
        speed, accel = drives[name]["max_speed"] * scale, drives[name]["max_accel"] * scale
        length = max(distance - tolerance, 0.0)
        times.append(length / speed + speed / accel if length * accel >= speed * speed else 2 * math.sqrt(length / accel))
    return max(times)


@pytest.mark.parametrize("suite", ["hoisting", "hook", "tower", "heavy_payload", "initial_sway"])
def test_where_the_oracle_cannot_plan_the_plan_settles_the_nonlinear_crane(suite):
    # The time-varying model along the hoist, the double pendulum, the fast
    # slew corrected along its trajectory: the simulation is the check.
    definition = suite_definition(suite)
    overrides = definition.get("overrides") or {}
    run = _native.Evaluation(definition["config"], 6, 0, None, 0, overrides)
    run.run_time_optimal(False)
    metrics, causes = run.metrics()
    reports = run.reports()
    assert all(cause is None for cause in reports["fallback"])
    # The hoisting suite's longest hoists do not finish within the time limit, whatever the plan.
    settled = metrics[:, evaluation.METRIC_NAMES.index("success_rate")]
    assert settled.mean() >= (5 / 6 if suite == "hoisting" else 1.0), causes
    document = resolve(definition["config"], overrides)
    targets = run.plan_inputs()["target"]
    for i, scenario in enumerate(run.scenarios()):
        assert reports["bound"][i] >= _rigid_bound(document, scenario, targets[i]) - document["sim"]["dt"], i


def test_a_scenario_without_a_plan_names_its_cause_and_moves_as_zv_does():
    short = {"task": {"time_limit": 12.0, "target": {"trolley": 14.0, "slew_offset": 0.0}, "start": {"trolley": 8.0}}}
    run = _native.Evaluation("polar_crane", 2, 0, None, 0, short)
    with pytest.raises(_native.ConfigError, match=r"horizon cap reached: no trolley plan of at most 90 control periods"):
        run.plan(0, False)
    run.run_time_optimal(False)
    assert run.reports()["fallback"] == ["horizon_cap", "horizon_cap"]
    zv = _native.Evaluation("polar_crane", 2, 0, None, 0, short)
    zv.run_operator("zv")
    np.testing.assert_array_equal(run.metrics()[0], zv.metrics()[0])
    # A trolley drive too weak for the payload: with its force limit lifted it would plan.
    weak = {"drives": {"trolley": {"max_force": 500.0}}, **short}
    weak["task"] = {**short["task"], "time_limit": 60.0}
    with pytest.raises(_native.ConfigError, match=r"limit too tight: `drives.trolley.max_force` keeps the trolley from settling"):
        _native.Evaluation("polar_crane", 1, 0, None, 0, weak).plan(0, False)
    # Acceleration references are not a model the planner plans.
    accelerations = {"task": {"action_mode": "acceleration"}}
    with pytest.raises(_native.ConfigError, match=r"unsupported model: `task.action_mode` = acceleration"):
        _native.Evaluation("polar_crane", 1, 0, None, 0, accelerations).plan(0, False)
    with pytest.raises(_native.ConfigError, match=r"unsupported model"):
        _native.Evaluation("polar_crane", 1, 0, None, 0, accelerations).run_time_optimal(True)
    with pytest.raises(_native.ConfigError, match=r"`index`: expected a scenario index below 1, got 1"):
        _native.Evaluation("polar_crane", 1, 0, None, 0).plan(1, False)


def test_time_optimal_runs_in_the_paired_evaluation():
    results = evaluation.evaluate(["zv", "time_optimal", "time_optimal_robust"], ["nominal"], episodes=3)
    zv, best, robust = (o.metrics for o in results.outcomes)
    assert best[:, 0].all() and robust[:, 0].all()
    settle = evaluation.METRIC_NAMES.index("settle_time")
    assert (best[:, settle] < zv[:, settle]).all()
    assert results.outcomes[1].reports["horizon"].min() > 0 and not results.outcomes[0].reports
    assert "What the planners and the MPC reported" in evaluation.markdown(results)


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
