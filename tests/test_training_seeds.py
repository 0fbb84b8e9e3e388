"""Training envs draw from the run's own seeds, which no evaluation uses."""

import numpy as np
import pytest

import cranegym
from agents import train
from cranegym import CraneVecEnv, evaluation, merge_overrides


def part_layers(preset, suite, seed):
    """The layers a training part adds to its suite's overrides: the preset's, its suite's controller table, its pool's seed."""
    controller = {key: value for key, value in preset["controller"].items() if key != "suites"}
    own = preset["controller"].get("suites", {}).get(suite, {})
    return [preset["env_overrides"], controller, own, {"task": {"residual": {"plan_pool_seed": seed}}}]


@pytest.mark.parametrize("name", ["sac", "polar_residual"])
def test_training_envs_start_at_the_runs_seeds(name):
    preset = train.load_preset(name)
    preset["num_envs"] = 10
    preset["hyperparameters"]["batch_size"] = 64
    model, venv = train.build_model(preset, seed=3)
    observations = venv.venv.reset()  # the monitor's: before normalization
    base = train.TRAIN_SEED + 1000 * 3
    if preset.get("training_suites"):
        # A mixture: part k (two envs of each of the five suites) at base + 10 k.
        # Each part's envs get the controller settings of its suite and a
        # plan pool seeded with the part's seed.
        suites = evaluation.suites()
        expected = []
        for k, (name, own) in enumerate(train.training_parts(preset)):
            overrides = merge_overrides(suites[name].get("overrides") or {}, own, *part_layers(preset, name, base + 10 * k))
            expected.append(CraneVecEnv(2, config=suites[name]["config"], seed=base + 10 * k, **overrides).reset())
    else:
        expected = [CraneVecEnv(10, config=preset["env"], seed=base).reset()]
    np.testing.assert_array_equal(observations, np.concatenate(expected))
    venv.close()


def test_a_training_part_may_override_its_suite():
    preset = train.load_preset("polar_residual")
    short = {"task": {"start": {"rope": {"uniform": [6.0, 7.0]}}}}
    preset |= {"num_envs": 4, "training_suites": ["nominal", {"suite": "nominal", "overrides": short}]}
    preset["hyperparameters"]["batch_size"] = 64
    train.check_preset(preset, "test")
    _, venv = train.build_model(preset, seed=3)
    observations = venv.venv.reset()
    nominal = evaluation.suites()["nominal"]
    base = train.TRAIN_SEED + 1000 * 3
    plain = merge_overrides(nominal.get("overrides") or {}, *part_layers(preset, "nominal", base))
    plain = CraneVecEnv(2, config=nominal["config"], seed=base, **plain).reset()
    own = merge_overrides(nominal.get("overrides") or {}, short, *part_layers(preset, "nominal", base + 4))
    np.testing.assert_array_equal(
        observations, np.concatenate([plain, CraneVecEnv(2, config=nominal["config"], seed=base + 4, **own).reset()])
    )
    # The rope-length entry (l / rope_max) of the overridden part's envs: 6-7 m.
    rope_max = cranegym.load_config("polar_crane")["crane"]["rope_max"]
    ropes = np.asarray(observations)[2:, 4] * rope_max
    assert np.all((ropes >= 6.0 - 1e-4) & (ropes <= 7.0 + 1e-4))
    venv.close()
    with pytest.raises(ValueError, match=r"training_suites\[1\].*a suite's name or a table of 'suite' and 'overrides'"):
        train.check_preset(preset | {"training_suites": ["nominal", {"overrides": short}]}, "test")


def test_a_part_gets_its_suites_controller_settings():
    # polar_residual's length_error part corrects the robust plan, the
    # others the nominal one, as the evaluation runs the exported policy.
    preset = train.load_preset("polar_residual")
    controller = preset["controller"]
    assert evaluation.suite_settings(controller, "length_error")["task"]["residual"]["base"] == "time_optimal_robust"
    assert evaluation.suite_settings(controller, "nominal")["task"]["residual"]["base"] == "time_optimal"
    assert "suites" not in evaluation.suite_settings(controller, "nominal")
    with pytest.raises(ValueError, match=r"suites\.nominal\.task.*position_tolerance"):
        train.check_preset(preset | {"controller": {"suites": {"nominal": {"task": {"position_tolerance": 1.0}}}}}, "test")
    with pytest.raises(ValueError, match=r"env_overrides may set only task.*reward"):
        train.check_preset(preset | {"controller": {"task": {"reward": {}}}}, "test")
