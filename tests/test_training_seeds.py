"""Training envs draw from the run's own seeds, which no evaluation uses."""

import numpy as np
import pytest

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
        for k, name in enumerate(preset["training_suites"]):
            overrides = merge_overrides(suites[name].get("overrides") or {}, *layers)
            expected.append(CraneVecEnv(2, config=suites[name]["config"], seed=base + 10 * k, **overrides).reset())
    else:
        expected = [CraneVecEnv(10, config=preset["env"], seed=base).reset()]
    np.testing.assert_array_equal(observations, np.concatenate(expected))
    venv.close()
