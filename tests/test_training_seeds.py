"""Training envs draw from the run's own seeds, which no evaluation uses."""

import numpy as np
import pytest

import cranegym
from agents import train
from cranegym import CraneVecEnv, evaluation, merge_overrides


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
        suites, layers = evaluation.suites(), [preset["env_overrides"], preset["controller"]]
        expected = []
        for k, (name, own) in enumerate(train.training_parts(preset)):
            overrides = merge_overrides(suites[name].get("overrides") or {}, own, *layers)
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
    nominal, layers = evaluation.suites()["nominal"], [preset["env_overrides"], preset["controller"]]
    base = train.TRAIN_SEED + 1000 * 3
    plain = CraneVecEnv(2, config=nominal["config"], seed=base, **merge_overrides(nominal.get("overrides") or {}, *layers)).reset()
    own = merge_overrides(nominal.get("overrides") or {}, short, *layers)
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
