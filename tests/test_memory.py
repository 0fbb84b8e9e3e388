"""agents.memory: RecurrentPPO against PPO, evaluated through one Python step loop."""

import numpy as np
import torch

from agents import memory, train
from cranegym import evaluation

EPISODES, SEED = 12, 7


def test_the_python_loop_equals_the_native_rollout_of_the_exported_policy(tmp_path):
    # The push agent's preset: ZV residuals decided every 5 control periods.
    preset = train.load_preset("push_residual")
    model, venv = memory.build(preset, "ppo", seed=0)
    with torch.no_grad():  # corrections far from zero, so that a wrong hold or normalization shows
        model.policy.action_net.weight.mul_(50.0)
    train.export_policy(model, venv, tmp_path / "policy.json", preset["controller"])
    native = evaluation.evaluate({"agent": str(tmp_path / "policy.json")}, ["push"], EPISODES, SEED).outcomes[0]
    python = memory.evaluate(model, venv, preset, ["push"], EPISODES, SEED).outcomes[0]
    assert native.trace is not None and python.trace is not None and native.trace.shape[0] > 100
    np.testing.assert_allclose(python.trace[:, 8:10], native.trace[:, 8:10], atol=1e-5)
    np.testing.assert_allclose(python.metrics, native.metrics, rtol=1e-4, atol=1e-6)
    assert python.causes == native.causes


def test_the_recurrent_policy_carries_its_state_and_restarts_it_per_evaluation():
    preset = train.load_preset("push_residual")
    model, venv = memory.build(preset, "recurrent_ppo", seed=0)
    assert type(model).__name__ == "RecurrentPPO" and model.policy.lstm_actor.hidden_size == memory.LSTM["lstm_hidden_size"]
    with torch.no_grad():
        model.policy.action_net.weight.mul_(50.0)
    first = memory.evaluate(model, venv, preset, ["push"], EPISODES, SEED).outcomes[0]
    again = memory.evaluate(model, venv, preset, ["push"], EPISODES, SEED).outcomes[0]
    np.testing.assert_array_equal(first.metrics, again.metrics)  # a new state at each evaluation's first step
    # The same network without memory (its state restarted at every decision) commands otherwise.
    _, _, trace, _, _ = evaluation.run_controller("push", Forgetful(model, venv, repeat=5), EPISODES, SEED, overrides=preset["controller"])
    assert trace is not None and first.trace is not None
    rows = min(len(trace), len(first.trace))
    assert not np.allclose(trace[:rows, 8:10], first.trace[:rows, 8:10], atol=1e-3)


class Forgetful(memory.Deterministic):
    def __call__(self, observations: np.ndarray) -> np.ndarray:
        self.state = None
        return super().__call__(observations)
