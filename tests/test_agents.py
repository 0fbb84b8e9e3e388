"""The learned and classical controllers: residual actions, the LQR baseline, training's selection."""

import json

import numpy as np
import pytest
from conftest import assert_lqr_settles_a_standing_sway, policy_document

from agents import train
from cranegym import _native, evaluation, load_config
from cranegym.evaluation import lqr


def run_to_end(evaluation_, act):
    while not evaluation_.done().all():
        evaluation_.step(act(evaluation_.observations()))
    return evaluation_.metrics()


def test_zero_residual_equals_the_shaper_bit_for_bit():
    for shaper in ("zv", "zvd", "ei2"):
        metrics, causes, trace, _, _ = evaluation.run_controller("hoisting", shaper, 24, 3)
        residual = _native.Evaluation(
            "polar_crane",
            24,
            3,
            None,
            1,
            {**evaluation.suites()["hoisting"]["overrides"], "task.action_mode": "residual", "task.residual.shaper": shaper},
        )
        residual_metrics, residual_causes = run_to_end(residual, lambda obs: np.zeros((obs.shape[0], 2), np.float32))
        assert residual_causes == causes
        np.testing.assert_array_equal(residual_metrics, metrics)
        np.testing.assert_array_equal(residual.trace(0), trace)


@pytest.mark.parametrize("preset", ["polar_crane", "tower_crane"])
def test_lqr_gains_stabilise_the_linearised_swing_at_every_scheduled_rope(preset):
    ropes, gains = lqr.gain_schedule(preset)
    document = load_config(preset)
    assert ropes[0] == document["crane"]["rope_min"] and np.isclose(ropes[-1], document["crane"]["rope_max"])
    for rope, rope_gains in zip(ropes, gains, strict=True):
        for model, gain in zip(lqr.axis_models(document), rope_gains, strict=True):
            a, b = lqr.linear_model(model, rope)
            # Open loop: an undamped pendulum on a drifting axis (poles on the imaginary axis).
            assert np.max(np.linalg.eigvals(a).real) == pytest.approx(0.0, abs=1e-9)
            closed = np.linalg.eigvals(a - b @ gain[None, :])
            assert np.max(closed.real) < -1e-3, (preset, model.name, rope, closed)


def test_lqr_damps_a_small_initial_sway_in_the_nonlinear_model():
    # No move: the start is the target, and the payload swings by 0.03 rad
    # in both directions. Without feedback the swing stays; the LQR brings it
    # under the success tolerance.
    assert_lqr_settles_a_standing_sway()


def test_lqr_is_a_controller_of_the_evaluation():
    results = evaluation.evaluate(["lqr", "zv"], ["initial_sway"], episodes=40, seed=2)
    success = {name: results.get("initial_sway", name).column("success_rate").mean() for name in ("lqr", "zv")}
    # Open-loop shaping cannot damp the initial sway; feedback does.
    assert success["lqr"] > success["zv"] + 0.2


def test_policy_env_overrides_are_limited_to_controller_settings(tmp_path):
    document = policy_document(env_overrides={"task": {"action_mode": "residual"}})
    path = tmp_path / "policy.json"
    path.write_text(json.dumps(document))
    # A zero network in residual mode is the ZV operator.
    results = evaluation.evaluate({"zero": str(path), "zv": "zv"}, ["nominal"], episodes=16, seed=4)
    np.testing.assert_array_equal(results.get("nominal", "zero").metrics, results.get("nominal", "zv").metrics)
    document["env_overrides"] = {"task": {"position_tolerance": 1.0}}
    path.write_text(json.dumps(document))
    with pytest.raises(ValueError, match="env_overrides may set only"):
        evaluation.evaluate({"loose": str(path)}, ["nominal"], episodes=2)


def test_a_zero_network_on_a_plan_base_is_the_plan(tmp_path):
    # 27 inputs: the default 22 and the plan's five. On hoisting the plan is
    # the time-varying one along the hoist; length_error's own table of
    # settings puts the robust plan there. The zero correction plays either
    # exactly.
    residual: dict[str, object] = {"base": "time_optimal"}
    robust = {"length_error": {"task": {"residual": {"base": "time_optimal_robust"}}}}
    controller = {"task": {"action_mode": "residual", "residual": residual}, "suites": robust}
    document = policy_document(env_overrides=controller)
    document.update(observation_mean=[0.0] * 27, observation_var=[1.0] * 27)
    document["layers"][0]["weight"] = [[0.0] * 27] * 2
    path = tmp_path / "policy.json"
    path.write_text(json.dumps(document))
    plans = ["time_optimal", "time_optimal_robust"]
    results = evaluation.evaluate({"zero": str(path), **{plan: plan for plan in plans}}, ["hoisting", "length_error"], episodes=6, seed=4)
    for suite, plan in zip(("hoisting", "length_error"), plans, strict=True):
        np.testing.assert_array_equal(results.get(suite, "zero").metrics, results.get(suite, plan).metrics)
    # A pool is for training: the evaluation draws its own scenarios.
    residual["plan_pool"] = 16
    path.write_text(json.dumps(policy_document(env_overrides=controller)))
    with pytest.raises(ValueError, match="task.residual.plan_pool"):
        evaluation.evaluate({"pooled": str(path)}, ["nominal"], episodes=2)


def test_selection_keeps_the_best_evaluated_policy(tmp_path):
    preset = train.load_preset("ppo")
    preset.update(num_envs=8, total_timesteps=6 * 1024)
    preset["hyperparameters"].update(n_steps=128, batch_size=256, n_epochs=2)
    preset["selection"] = {"every": 1024, "suites": ["nominal", "initial_sway"], "episodes": 16}
    result = train.train(preset, tmp_path, progress=False)
    rows = result["selection"]
    assert len(rows) >= 6
    scores = [
        train.selection_score(
            [{"success_rate": r[f"{s}_success_rate"], "settle_time": r[f"{s}_settle_time"]} for s in ("nominal", "initial_sway")]
        )
        for r in rows
    ]
    best = max(range(len(rows)), key=lambda i: scores[i])
    assert rows[best]["kept"] and sum(r["kept"] for r in rows[best + 1 :]) == 0
    # The run folder's policy is the best one: evaluated again, it scores the best row's score.
    again = []
    for suite in ("nominal", "initial_sway"):
        metrics, _, _, _, _ = evaluation.run_controller(suite, tmp_path, 16, train.SELECTION_SEED, traced=0)
        settle = metrics[:, evaluation.METRIC_NAMES.index("settle_time")]
        again.append({"success_rate": metrics[:, 0].mean(), "settle_time": np.nanmean(settle) if np.isfinite(settle).any() else np.nan})
    assert train.selection_score(again) == scores[best]
    assert (tmp_path / "last" / "policy.json").is_file() and (tmp_path / "selection.csv").is_file()


def kept_under(scores, tolerance):
    """The index of the policy a selection keeps from ``scores`` in order, by :func:`agents.train.replaces`."""
    kept, top = None, -np.inf
    for i, score in enumerate(scores):
        top = max(top, score[0])
        if kept is None or train.replaces(score, scores[kept], top, tolerance):
            kept = i
    return kept


def test_without_a_tolerance_the_selection_keeps_the_best_score():
    rng = np.random.default_rng(0)
    for _ in range(200):
        # Success rates of 40 selection scenarios, so that ties happen.
        scores = [(rng.integers(0, 41) / 40, -float(rng.integers(18, 25))) for _ in range(12)]
        best = max(scores)
        assert scores[kept_under(scores, 0.0)] == best
        assert kept_under(scores, 0.0) == scores.index(best)


def test_a_tolerance_keeps_the_faster_of_nearly_equal_success_rates_without_drifting_down():
    # A later policy missed one more selection scenario in 400 (0.25 points) and is 1 s faster: kept.
    assert kept_under([(1.0, -22.0), (0.9975, -21.0)], 0.005) == 1
    assert kept_under([(1.0, -22.0), (0.9975, -21.0)], 0.0) == 0
    # Each step within half a point of the last, but the last 1.5 points below the best: the band is the best's.
    assert kept_under([(1.0, -22.0), (0.996, -21.0), (0.992, -20.0), (0.985, -19.0)], 0.005) == 1
    # A higher rate moves the band: a kept policy below it is replaced, even by a slower one.
    assert kept_under([(0.9, -20.0), (0.99, -25.0)], 0.005) == 1
    assert kept_under([(0.9, -20.0), (0.99, -25.0), (0.992, -24.0)], 0.005) == 2
    preset = train.load_preset("ppo")
    for wrong in (-0.1, 1.0, "half"):
        with pytest.raises(ValueError, match=rf"test: selection.tolerance = {wrong!r}, expected a success rate in \[0, 1\)"):
            train.check_preset(preset | {"selection": preset["selection"] | {"tolerance": wrong}}, "test")


def test_torch_threads_are_checked_by_name():
    preset = train.load_preset("ppo")
    for wrong in (0, 1.5, True):
        with pytest.raises(ValueError, match=rf"test: torch_threads = {wrong!r}, expected a whole number of threads, 1 or more"):
            train.check_preset(preset | {"torch_threads": wrong}, "test")


def test_the_training_benchmarks_baseline_differs_from_the_preset_in_its_batching_alone():
    from agents.bench import training

    preset = train.load_preset("ppo")
    baseline = training.baseline(preset)
    train.check_preset(baseline, "baseline")
    assert {key for key in preset.keys() | baseline.keys() if preset.get(key) != baseline.get(key)} <= {
        "num_envs",
        "torch_threads",
        "hyperparameters",
    }
    ours, theirs = preset["hyperparameters"], baseline["hyperparameters"]
    assert {key for key in ours if ours[key] != theirs[key]} <= {"n_steps", "batch_size", "learning_rate"}
    # The same decisions an update: what differs is how they are batched.
    assert preset["num_envs"] * ours["n_steps"] == baseline["num_envs"] * theirs["n_steps"]


def test_the_demos_trainings_side_by_side_train_the_agents_of_one_after_the_other(tmp_path):
    from agents import demo

    presets = {}
    for name in ("polar_residual", "hook_residual"):
        preset = train.load_preset(name)
        preset.update(num_envs=8, total_timesteps=2 * 512)
        preset["hyperparameters"].update(n_steps=64, batch_size=256, n_epochs=2)
        preset["selection"].update(every=512, episodes=8)
        presets[name] = preset
    side_by_side = demo.train_agents(presets, tmp_path / "jobs2", None, jobs=2)
    assert set(side_by_side) == set(presets)
    for name, preset in presets.items():
        train.train(preset, tmp_path / "alone" / name, progress=False)
        for file in ("policy.json", "last/policy.json"):
            assert (tmp_path / "jobs2" / name / file).read_bytes() == (tmp_path / "alone" / name / file).read_bytes()


def test_exported_policy_holds_its_action_for_the_repeat_it_was_trained_with(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecNormalize

    from cranegym import CraneVecEnv

    controller = {"task": {"action_mode": "residual", "action_repeat": 3}}
    venv = VecNormalize(CraneVecEnv(4, seed=0, **controller))
    model = PPO("MlpPolicy", venv, n_steps=64, batch_size=64, seed=0, device="cpu")
    model.learn(256)
    train.export_policy(model, venv, tmp_path / "policy.json", controller)
    rust = evaluation.evaluate({"exported": str(tmp_path / "policy.json")}, ["nominal"], episodes=6, seed=5)
    venv.training = False
    held: dict[str, np.ndarray] = {}
    steps = [0]

    def sb3(observations):
        # The Python evaluation calls every control period: decide every third.
        if steps[0] % 3 == 0:
            held["action"], _ = model.predict(venv.normalize_obs(observations), deterministic=True)
        steps[0] += 1
        return held["action"]

    sb3.__name__ = "sb3"
    # The callable runs on the suite's config with the same controller settings.
    _, _, trace, _, _ = evaluation.run_controller("nominal", sb3, 6, 5, overrides=controller)
    rust_trace = rust.outcomes[0].trace
    assert rust_trace is not None and trace is not None and rust_trace.shape[0] > 30
    np.testing.assert_allclose(rust_trace[:, 8:10], trace[:, 8:10], atol=1e-5)


def test_the_reproductions_claims_follow_from_its_numbers():
    from agents import reproduce_paper as paper

    # The printed verdict is the computed one, either way.
    assert paper.within(0.002, 0.003, 1) == "within 0.3 % (largest gap 0.20 %)"
    assert paper.within(0.004, 0.003, 1) == "not within 0.3 % (largest gap 0.40 %)"
    # The simulated residual swing of a 10 s phase is linear in the
    # acceleration and matches the small-angle closed form.
    low, high = paper.summary(0.1, 10.0), paper.summary(0.2, 10.0)
    assert high["residual_deg"] == pytest.approx(2 * low["residual_deg"], rel=1e-3)
    assert abs(high["residual_deg"] / high["analytic_residual_deg"] - 1) < 0.01


def _outcome(suite: str, controller: str, success: float, settle: float) -> evaluation.Outcome:
    metrics = np.zeros((100, len(evaluation.METRIC_NAMES)))
    metrics[:, evaluation.METRIC_NAMES.index("success_rate")] = np.arange(100) < round(100 * success)
    metrics[:, evaluation.METRIC_NAMES.index("settle_time")] = settle
    return evaluation.Outcome(suite, controller, metrics, [], None, np.zeros((100, 11)))


def test_the_verdict_judges_the_agent_against_the_best_classical_controller():
    from agents import demo

    results = evaluation.Results(episodes=100)
    # On the hook suite the best classical controller is the LQR, then a
    # two-mode shaper; the unshaped operator never counts.
    for controller, success, settle in [("unshaped", 1.0, 1.0), ("zv", 0.9, 20.0), ("zv_2mode", 0.95, 22.0), ("lqr", 0.99, 30.0)]:
        results.outcomes.append(_outcome("hook", controller, success, settle))
    results.outcomes.append(_outcome("hook", "agent", 0.99, 29.0))
    results.outcomes += [_outcome("nominal", name, 1.0, 21.0) for name in ("unshaped", "zv", "lqr")]
    results.outcomes.append(_outcome("nominal", "agent", 1.0, 21.5))
    assert demo.best_classical(results, "hook") == "lqr"
    assert "zv_2mode" not in evaluation.baselines("nominal") and "zv_2mode" in evaluation.baselines("hook")
    lines, won = demo.verdict(results)
    assert won == 1
    assert lines[0].startswith("- hook: agent 99.0% settled, 29.00 s; best classical lqr 99.0% settled, 30.00 s")
    # 21.5 s against ZV's 21.0 s: 2.4 % slower, within reach; 22 s would not be.
    assert lines[0].endswith("the agent wins") and lines[1].endswith("zv wins, the agent within reach")
    results.outcomes[-1] = _outcome("nominal", "agent", 1.0, 22.0)
    assert demo.verdict(results)[0][1].endswith("zv wins")


def test_the_planners_verdict_takes_the_better_plan_and_names_the_shapers_it_does_not_beat():
    from agents import demo

    results = evaluation.Results(episodes=100)
    # The robust plan settles more often than the nominal one, so it is the
    # one judged: it beats ZV (as often, sooner) but not 2-hump EI (five
    # points more often); the MPC settles less often than the LQR.
    for controller, success, settle in [
        ("zv", 0.95, 22.0),
        ("ei2", 1.0, 30.0),
        ("lqr", 0.99, 30.0),
        ("time_optimal", 0.90, 18.0),
        ("time_optimal_robust", 0.95, 19.0),
        ("mpc", 0.97, 20.0),
    ]:
        results.outcomes.append(_outcome("tower", controller, success, settle))
    (line,) = demo.planners_verdict(results)
    assert line.startswith("- tower: time_optimal_robust 95.0% settled, 19.00 s does not beat ei2;")
    assert line.endswith("mpc 97.0% settled, 20.00 s does not beat the LQR (99.0% settled, 30.00 s)")


def test_the_demo_judges_every_suite():
    from agents import demo

    # Each default agent's suites, together: every suite, none twice.
    judged = [suite for agent in demo.AGENTS.values() for suite in agent.suites]
    assert sorted(judged) == sorted(evaluation.suites())
