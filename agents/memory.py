"""Does memory help? RecurrentPPO against PPO on a preset's envs, the same steps and seeds.

Trains sb3-contrib's ``RecurrentPPO`` (an LSTM before the policy and value
heads, ``MlpLstmPolicy``) and stable-baselines3's ``PPO`` with a preset's
training envs, hyperparameters, schedules and network, for ``--timesteps``
agent steps each, then evaluates both, paired on ``--episodes`` held-out
scenarios per suite from ``--eval-seed``, through the same step loop of the
native evaluation (``cranegym.evaluation.running.run_controller`` with a
Python policy), the LSTM state carried from decision to decision.
The preset's controller settings (a residual agent's shaper, the decision
interval) apply to both.

It prints, per algorithm, the training throughput and, per suite, the
success rate and mean settle time. The question is the one issue 16 asks:
whether an agent with memory settles more of the suites where the model is
not what the controllers are told (``length_error``) or the payload is
disturbed (``push``), at the same number of samples.

Run: ``python -m agents.memory [--preset push_residual] [--timesteps 2000000] [--seed 0]
[--suites push length_error] [--algorithms ppo recurrent_ppo]``.
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
import torch
from stable_baselines3.common.vec_env import VecNormalize

from agents import train
from agents.demo import Score
from cranegym.evaluation.results import Outcome, Results
from cranegym.evaluation.running import run_controller

__all__ = ["LSTM", "ALGORITHMS", "Deterministic", "build", "evaluate", "main"]

# The LSTM in front of each head: one layer of 64 units for the actor and one
# for the critic (sb3-contrib's defaults but for the size, which matches the
# presets' 64-unit layers).
LSTM = {"lstm_hidden_size": 64, "n_lstm_layers": 1, "shared_lstm": False, "enable_critic_lstm": True}
ALGORITHMS = ("ppo", "recurrent_ppo")


class Deterministic:
    """A trained model as the deterministic policy of a batch of scenarios
    that start together, on raw observations. The evaluation calls it every
    control period; it decides every ``repeat`` periods (the preset's
    ``task.action_repeat``, as in training) and holds the action between, and
    a recurrent model's state is carried from decision to decision."""

    def __init__(self, model: Any, normalization: VecNormalize, repeat: int) -> None:
        self.model, self.normalization, self.repeat = model, normalization, repeat
        self.state: Any = None
        self.calls = 0
        self.actions = np.empty(0)

    def __call__(self, observations: np.ndarray) -> np.ndarray:
        if self.calls % self.repeat == 0:
            starts = np.full(len(observations), self.calls == 0)
            self.actions, self.state = self.model.predict(
                self.normalization.normalize_obs(observations), state=self.state, episode_start=starts, deterministic=True
            )
        self.calls += 1
        return self.actions


def build(preset: dict[str, Any], algorithm: str, seed: int) -> tuple[Any, VecNormalize]:
    """The untrained model of ``algorithm`` on the preset's training envs (as ``agents.train`` builds it)."""
    if algorithm == "ppo":
        return train.build_model(preset, seed)
    from sb3_contrib import RecurrentPPO

    return train.build_model(preset, seed, algorithm=RecurrentPPO, policy="MlpLstmPolicy", extra_policy_kwargs=LSTM)


def evaluate(model: Any, normalization: VecNormalize, preset: dict[str, Any], suites: list[str], episodes: int, seed: int) -> Results:
    """The trained model, paired on every suite, with the preset's controller settings."""
    normalization.training = False
    results = Results(episodes=episodes, seed=seed)
    controller = preset.get("controller") or {}
    repeat = controller.get("task", {}).get("action_repeat", 1)
    for suite in suites:
        policy = Deterministic(model, normalization, repeat)
        metrics, causes, trace, scenarios, _ = run_controller(suite, policy, episodes, seed, overrides=controller)
        results.outcomes.append(Outcome(suite, "agent", metrics, causes, trace, scenarios))
    return results


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--preset", default="push_residual", help="training preset (configs/train/)")
    parser.add_argument("--timesteps", type=int, default=2_000_000, help="agent steps per algorithm")
    parser.add_argument("--seed", type=int, default=0, help="training seed")
    parser.add_argument("--suites", nargs="+", default=["push", "length_error"])
    parser.add_argument("--episodes", type=int, default=500)
    parser.add_argument("--eval-seed", type=int, default=0, help="first scenario seed of the evaluation")
    parser.add_argument("--algorithms", nargs="+", choices=ALGORITHMS, default=list(ALGORITHMS))
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    preset = train.load_preset(args.preset)
    for algorithm in args.algorithms:
        model, venv = build(preset, algorithm, args.seed)
        start = time.perf_counter()
        model.learn(args.timesteps)
        wall = time.perf_counter() - start
        results = evaluate(model, venv, preset, args.suites, args.episodes, args.eval_seed)
        scores = "; ".join(f"{suite}: {Score.of(results, suite, 'agent')}" for suite in args.suites)
        print(
            f"{algorithm} {args.preset} seed {args.seed}: {args.timesteps} steps in {wall:.0f} s "
            f"({args.timesteps / wall:.0f} steps/s); {scores}",
            flush=True,
        )


if __name__ == "__main__":
    main()
