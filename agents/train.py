"""Trains a stable-baselines3 agent on a cranegym environment from a preset.

Presets live in ``configs/train/`` (``ppo`` is the default; ``sac``,
``td3``). A run writes into ``--out`` (default ``runs/<preset>``):

- ``model.zip`` and ``vecnormalize.pkl``: the policy and the observation
  normalization statistics (load both to evaluate);
- ``policy.json``: the policy MLP with its normalization, for Rust-side
  rollouts (``cranegym.evaluate``);
- ``learning_curve.csv``: timesteps, mean episode return and success rate of
  the training episodes, and of the periodic deterministic evaluations;
- ``checkpoints/``: periodic model and normalization snapshots;
- ``tb/``: TensorBoard logs.

Run: ``python -m agents.train [--preset ppo] [--timesteps N] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
import tomllib
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback, CallbackList, CheckpointCallback, EvalCallback
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

from cranegym import CraneVecEnv

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ROOT / "configs" / "train"
ALGORITHMS = {"ppo": PPO, "sac": SAC, "td3": TD3}
ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
SECTIONS = {"name", "algorithm", "env", "num_envs", "total_timesteps", "seed", "env_overrides", "normalize", "policy", "hyperparameters", "evaluation"}
EVAL_SEED = 1_000_000


def load_preset(name_or_path: str) -> dict[str, Any]:
    """A training preset by name (``configs/train/<name>.toml``) or path, checked for unknown keys."""
    path = Path(name_or_path)
    if not path.suffix:
        path = PRESETS / f"{name_or_path}.toml"
    if not path.is_file():
        available = ", ".join(sorted(p.stem for p in PRESETS.glob("*.toml")))
        raise FileNotFoundError(f"no training preset {name_or_path!r}; expected one of: {available}, or a .toml path")
    preset = tomllib.loads(path.read_text())
    unknown = set(preset) - SECTIONS
    if unknown:
        raise ValueError(f"{path}: unknown keys {sorted(unknown)}; expected {sorted(SECTIONS)}")
    if preset["algorithm"] not in ALGORITHMS:
        raise ValueError(f"{path}: algorithm {preset['algorithm']!r}, expected one of {sorted(ALGORITHMS)}")
    return preset


class LearningCurve(BaseCallback):
    """Records, after each rollout, the mean return and success rate of the last 100 training episodes."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every
        self.rows: list[dict[str, float]] = []
        self._next = 0

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next and len(self.model.ep_info_buffer) > 0:
            self._next = self.num_timesteps + self.every
            returns = [info["r"] for info in self.model.ep_info_buffer]
            success = list(self.model.ep_success_buffer)
            self.rows.append(
                {
                    "timesteps": self.num_timesteps,
                    "episodes": len(returns),
                    "mean_return": float(np.mean(returns)),
                    "success_rate": float(np.mean(success)) if success else float("nan"),
                }
            )
        return True


def make_env(preset: dict[str, Any], num_envs: int, seed: int, training: bool) -> VecNormalize:
    venv = VecMonitor(CraneVecEnv(num_envs, config=preset["env"], seed=seed, **preset.get("env_overrides", {})))
    norm = preset["normalize"]
    return VecNormalize(
        venv,
        training=training,
        norm_obs=norm["observation"],
        norm_reward=norm["reward"] and training,
        clip_obs=norm["clip_observation"],
        gamma=preset["hyperparameters"]["gamma"],
    )


def export_policy(model: Any, venv: VecNormalize, path: Path) -> None:
    """Writes the deterministic policy MLP and its observation normalization as JSON.

    Layers are ``{"weight": [[...]], "bias": [...], "activation": ...}``,
    applied to ``clip((obs - mean) / sqrt(var + eps), ±clip)``; the output is
    the action before clipping to ``[-1, 1]`` (PPO's Gaussian mean; SAC's and
    TD3's actors end in ``tanh``).
    """
    policy = model.policy
    if isinstance(model, PPO):
        modules = list(policy.mlp_extractor.policy_net) + [policy.action_net]
    else:
        modules = list(policy.actor.latent_pi) + [policy.actor.mu] if isinstance(model, SAC) else list(policy.actor.mu)
    layers: list[dict[str, Any]] = []
    for module in modules:
        if isinstance(module, torch.nn.Linear):
            layers.append(
                {
                    "weight": module.weight.detach().cpu().numpy().tolist(),
                    "bias": module.bias.detach().cpu().numpy().tolist(),
                    "activation": "identity",
                }
            )
        elif isinstance(module, (torch.nn.Tanh, torch.nn.ReLU)):
            layers[-1]["activation"] = "tanh" if isinstance(module, torch.nn.Tanh) else "relu"
    if isinstance(model, SAC):
        layers[-1]["activation"] = "tanh"
    rms = venv.obs_rms
    document = {
        "format": "cranegym-mlp-v1",
        "observation_mean": rms.mean.tolist(),
        "observation_var": rms.var.tolist(),
        "epsilon": venv.epsilon,
        "clip_observation": venv.clip_obs if venv.norm_obs else None,
        "layers": layers,
    }
    path.write_text(json.dumps(document))


def train(preset: dict[str, Any], out: Path, timesteps: int | None = None, progress: bool = True) -> dict[str, Any]:
    """Trains from a preset; returns the learning curve and the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    algorithm = ALGORITHMS[preset["algorithm"]]
    seed = preset["seed"]
    total = timesteps or preset["total_timesteps"]
    torch.set_num_threads(1)
    venv = make_env(preset, preset["num_envs"], seed, training=True)
    eval_env = make_env(preset, min(preset["evaluation"]["episodes"], 16), EVAL_SEED, training=False)
    hyper = dict(preset["hyperparameters"])
    sigma = hyper.pop("action_noise_sigma", None)
    if sigma is not None:
        n_actions = venv.action_space.shape[0]
        hyper["action_noise"] = NormalActionNoise(np.zeros(n_actions), sigma * np.ones(n_actions))
    policy = dict(preset["policy"])
    policy_kwargs = {"net_arch": list(policy.pop("net_arch")), "activation_fn": ACTIVATIONS[policy.pop("activation")], **policy}
    model = algorithm("MlpPolicy", venv, seed=seed, device="cpu", policy_kwargs=policy_kwargs, tensorboard_log=str(out / "tb"), verbose=0, **hyper)

    every = preset["evaluation"]["every"]
    curve = LearningCurve(every=every)
    evaluation = EvalCallback(
        eval_env,
        n_eval_episodes=preset["evaluation"]["episodes"],
        eval_freq=max(every // preset["num_envs"], 1),
        deterministic=True,
        best_model_save_path=str(out / "best"),
        log_path=str(out / "eval"),
        verbose=0,
    )
    checkpoints = CheckpointCallback(max(every // preset["num_envs"], 1) * 5, str(out / "checkpoints"), save_vecnormalize=True)
    start = time.perf_counter()
    model.learn(total_timesteps=total, callback=CallbackList([curve, evaluation, checkpoints]), progress_bar=progress)
    elapsed = time.perf_counter() - start

    model.save(out / "model")
    venv.save(str(out / "vecnormalize.pkl"))
    export_policy(model, venv, out / "policy.json")
    evaluations = [
        {"timesteps": int(t), "eval_mean_return": float(np.mean(r)), "eval_success_rate": float(np.mean(s)) if len(s) else float("nan")}
        for t, r, s in zip(evaluation.evaluations_timesteps, evaluation.evaluations_results, evaluation.evaluations_successes or [[]] * len(evaluation.evaluations_timesteps))
    ]
    with (out / "learning_curve.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["timesteps", "episodes", "mean_return", "success_rate"])
        writer.writeheader()
        writer.writerows(curve.rows)
    with (out / "evaluations.csv").open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=["timesteps", "eval_mean_return", "eval_success_rate"])
        writer.writeheader()
        writer.writerows(evaluations)
    venv.close()
    eval_env.close()
    return {"curve": curve.rows, "evaluations": evaluations, "seconds": elapsed, "timesteps": model.num_timesteps, "out": out}


def print_curve(result: dict[str, Any]) -> None:
    print(f"\nTrained {result['timesteps']} steps in {result['seconds']:.0f} s ({result['timesteps'] / result['seconds']:.0f} steps/s)")
    print("\n| timesteps | training episodes | mean return (last 100) | success rate (last 100) |")
    print("|---:|---:|---:|---:|")
    for row in result["curve"]:
        print(f"| {row['timesteps']} | {row['episodes']} | {row['mean_return']:.1f} | {row['success_rate']:.2f} |")
    if result["evaluations"]:
        print("\n| timesteps | evaluation mean return | evaluation success rate |")
        print("|---:|---:|---:|")
        for row in result["evaluations"]:
            print(f"| {row['timesteps']} | {row['eval_mean_return']:.1f} | {row['eval_success_rate']:.2f} |")
    print(f"\nWrote {result['out']}/model.zip, vecnormalize.pkl, policy.json, learning_curve.csv, evaluations.csv")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="ppo", help="training preset name or .toml path")
    parser.add_argument("--timesteps", type=int, default=None, help="override total_timesteps")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default runs/<preset name>)")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args()
    preset = load_preset(args.preset)
    result = train(preset, args.out or ROOT / "runs" / preset["name"], args.timesteps, progress=not args.no_progress)
    print_curve(result)


if __name__ == "__main__":
    main()
