"""Trains a stable-baselines3 agent on a cranegym environment from a preset.

Presets live in ``configs/train/`` (``ppo`` is the default; ``sac``,
``td3``). A run writes into ``--out`` (default ``runs/<preset>``):

- ``model.zip`` and ``vecnormalize.pkl``: the policy and the observation
  normalization statistics (load both to evaluate);
- ``policy.json``: the policy MLP with its normalization, for Rust-side
  rollouts (``cranegym.evaluate``);
- ``learning_curve.csv``: timesteps, wall time, mean episode return and
  success rate of the training episodes;
- ``selection.csv``: the periodic selection — the native paired evaluation
  of the current policy on held-out scenarios of the preset's selection
  suites (success rate and mean settle time per suite); the kept policy is
  the best one by success rate, then settle time, not the last iterate;
- ``last/``: the last iterate's model, normalization and ``policy.json``;
- ``tb/``: TensorBoard logs.

The run folder itself holds the *selected* policy, so ``cranegym evaluate
--controllers runs/<name>`` evaluates the kept one.

Run: ``python -m agents.train [--preset ppo] [--timesteps N] [--out DIR]``.
"""

from __future__ import annotations

import argparse
import csv
import json
import time
import tomllib
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from cranegym import CraneVecEnv, _native, evaluation

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ROOT / "configs" / "train"
ALGORITHMS = {"ppo": PPO, "sac": SAC, "td3": TD3}
ACTIVATIONS = {"tanh": torch.nn.Tanh, "relu": torch.nn.ReLU}
SECTIONS = {
    "name",
    "algorithm",
    "env",
    "num_envs",
    "total_timesteps",
    "seed",
    "env_overrides",
    "training_suites",
    "controller",
    "normalize",
    "policy",
    "hyperparameters",
    "schedules",
    "selection",
    "tune",
}
# Seeds: training env i of a run seeded s starts its stream at
# TRAIN_SEED + 1000 s + i, the selection's scenarios are SELECTION_SEED + i,
# and the reports evaluate on seeds below 1000 — no scenario is shared.
TRAIN_SEED = 10_000
SELECTION_SEED = 1_000_000


def load_preset(name_or_path: str) -> dict[str, Any]:
    """A training preset by name (``configs/train/<name>.toml``) or path, checked for unknown keys."""
    path = Path(name_or_path)
    if not path.suffix:
        path = PRESETS / f"{name_or_path}.toml"
    if not path.is_file():
        available = ", ".join(sorted(p.stem for p in PRESETS.glob("*.toml")))
        raise FileNotFoundError(f"no training preset {name_or_path!r}; expected one of: {available}, or a .toml path")
    preset = tomllib.loads(path.read_text())
    check_preset(preset, str(path))
    return preset


def check_preset(preset: dict[str, Any], source: str) -> None:
    """Raises ``ValueError`` (prefixed ``source``) on unknown sections, algorithms or schedules."""
    unknown = set(preset) - SECTIONS
    if unknown:
        raise ValueError(f"{source}: unknown keys {sorted(unknown)}; expected {sorted(SECTIONS)}")
    if preset["algorithm"] not in ALGORITHMS:
        raise ValueError(f"{source}: algorithm {preset['algorithm']!r}, expected one of {sorted(ALGORITHMS)}")
    for key, kind in preset.get("schedules", {}).items():
        if kind not in ("constant", "linear"):
            raise ValueError(f"{source}: schedules.{key} = {kind!r}, expected 'constant' or 'linear'")


class LearningCurve(BaseCallback):
    """Records, after each rollout, the mean return and success rate of the last 100 training episodes."""

    def __init__(self, every: int) -> None:
        super().__init__()
        self.every = every
        self.rows: list[dict[str, float]] = []
        self._next = 0
        self._start = time.perf_counter()

    def _on_step(self) -> bool:
        episodes, successes = self.model.ep_info_buffer, self.model.ep_success_buffer
        if self.num_timesteps >= self._next and episodes is not None and len(episodes) > 0:
            self._next = self.num_timesteps + self.every
            returns = [info["r"] for info in episodes]
            success = list(successes or ())
            self.rows.append(
                {
                    "timesteps": self.num_timesteps,
                    "seconds": time.perf_counter() - self._start,
                    "episodes": len(returns),
                    "mean_return": float(np.mean(returns)),
                    "success_rate": float(np.mean(success)) if success else float("nan"),
                }
            )
        return True


def selection_score(results: list[dict[str, float]]) -> tuple[float, float]:
    """Mean success rate over the suites, then the negated mean settle time: larger is better."""
    success = float(np.mean([r["success_rate"] for r in results]))
    settle = float(np.mean([r["settle_time"] for r in results]))
    return success, -settle if np.isfinite(settle) else -np.inf


class Selection(BaseCallback):
    """Every ``every`` steps, evaluates the current policy natively on held-out scenarios; keeps the best.

    The policy is exported (``policy.json``) and run by the Rust evaluation
    on ``episodes`` scenarios of each selection suite, seeded
    ``SELECTION_SEED``; the best by :func:`selection_score` is saved into the
    run folder (model, normalization, policy).
    """

    def __init__(self, preset: dict[str, Any], out: Path, venv: VecNormalize) -> None:
        super().__init__()
        selection = preset["selection"]
        self.every, self.suites, self.episodes = selection["every"], list(selection["suites"]), selection["episodes"]
        self.preset, self.out, self.venv = preset, out, venv
        self.rows: list[dict[str, Any]] = []
        self.best: tuple[float, float] = (-np.inf, -np.inf)
        self._next = self.every
        self._start = time.perf_counter()

    def _on_training_start(self) -> None:
        self.select()  # the untrained policy: where the curves start

    def _on_step(self) -> bool:
        if self.num_timesteps >= self._next:
            self._next = self.num_timesteps + self.every
            self.select()
        return True

    def select(self) -> None:
        candidate = self.out / "candidate.json"
        export_policy(self.model, self.venv, candidate, self.preset.get("controller"))
        results = []
        for suite in self.suites:
            metrics, _, _, _ = evaluation.run_controller(suite, candidate, self.episodes, SELECTION_SEED, traced=0)
            settle = metrics[:, evaluation.METRIC_NAMES.index("settle_time")]
            results.append(
                {
                    "success_rate": float(np.mean(metrics[:, evaluation.METRIC_NAMES.index("success_rate")])),
                    "settle_time": float(np.nanmean(settle)) if np.isfinite(settle).any() else float("nan"),
                }
            )
        score = selection_score(results)
        row: dict[str, Any] = {"timesteps": self.num_timesteps, "seconds": time.perf_counter() - self._start}
        for suite, result in zip(self.suites, results, strict=True):
            row[f"{suite}_success_rate"], row[f"{suite}_settle_time"] = result["success_rate"], result["settle_time"]
        row["kept"] = score > self.best
        self.rows.append(row)
        write_csv(self.out / "selection.csv", self.rows)
        if score > self.best:
            self.best = score
            candidate.replace(self.out / "policy.json")
            self.model.save(self.out / "model")
            self.venv.save(str(self.out / "vecnormalize.pkl"))
        else:
            candidate.unlink()


class SuiteMixture(VecEnv):
    """Native batches of several scenario suites as one SB3 ``VecEnv``, envs side by side.

    Each part is a :class:`cranegym.CraneVecEnv` (one Rust call per step);
    actions are split, and observations, rewards, dones and infos joined, in
    the order of the parts.
    """

    def __init__(self, parts: list[CraneVecEnv]) -> None:
        self.parts = parts
        self.bounds = np.cumsum([0] + [p.num_envs for p in parts])
        super().__init__(int(self.bounds[-1]), parts[0].observation_space, parts[0].action_space)

    def _slices(self) -> list[slice]:
        return [slice(a, b) for a, b in pairwise(self.bounds)]

    def reset(self) -> np.ndarray:
        return np.concatenate([p.reset() for p in self.parts])

    def step_async(self, actions: np.ndarray) -> None:
        for part, rows in zip(self.parts, self._slices(), strict=True):
            part.step_async(actions[rows])

    def step_wait(self) -> Any:
        results = [p.step_wait() for p in self.parts]
        observations, rewards, dones, infos = zip(*results, strict=True)
        return np.concatenate(observations), np.concatenate(rewards), np.concatenate(dones), [i for part in infos for i in part]

    def close(self) -> None:
        for part in self.parts:
            part.close()

    def _each(self, indices: Any) -> list[tuple[CraneVecEnv, list[int]]]:
        wanted = list(self._get_indices(indices))
        return [(p, [i - a for i in wanted if a <= i < b]) for p, (a, b) in zip(self.parts, pairwise(self.bounds), strict=True)]

    def get_attr(self, attr_name: str, indices: Any = None) -> list[Any]:
        return [v for part, local in self._each(indices) if local for v in part.get_attr(attr_name, local)]

    def set_attr(self, attr_name: str, value: Any, indices: Any = None) -> None:
        for part, local in self._each(indices):
            if local:
                part.set_attr(attr_name, value, local)

    def env_method(self, method_name: str, *args: Any, indices: Any = None, **kwargs: Any) -> list[Any]:
        return [v for part, local in self._each(indices) if local for v in part.env_method(method_name, *args, indices=local, **kwargs)]

    def env_is_wrapped(self, wrapper_class: type, indices: Any = None) -> list[bool]:
        return [v for part, local in self._each(indices) if local for v in part.env_is_wrapped(wrapper_class, local)]


def training_envs(preset: dict[str, Any], num_envs: int, seed: int) -> VecEnv:
    """The training envs: the preset's env, or an even mixture of its ``training_suites``.

    Every part gets the preset's scenario overrides (``env_overrides``,
    e.g. reward weights) and controller settings (``controller``) on top
    of its own; part ``k`` is seeded ``seed + k * num_envs`` so that no two
    envs share a stream.
    """
    layers = [preset.get("env_overrides", {}), preset.get("controller", {})]
    names = preset.get("training_suites")
    if not names:
        return CraneVecEnv(num_envs, config=preset["env"], seed=seed, **tomllib.loads(_native.merge_overrides(*layers)))
    definitions = evaluation.suites()
    sizes = [num_envs // len(names) + (k < num_envs % len(names)) for k in range(len(names))]
    parts = []
    for k, (name, size) in enumerate(zip(names, sizes, strict=True)):
        suite = definitions[name]
        overrides = tomllib.loads(_native.merge_overrides(suite.get("overrides") or {}, *layers))
        parts.append(CraneVecEnv(size, config=suite["config"], seed=seed + k * num_envs, **overrides))
    return SuiteMixture(parts)


def make_env(preset: dict[str, Any], num_envs: int, seed: int, training: bool) -> VecNormalize:
    venv = VecMonitor(training_envs(preset, num_envs, seed))
    norm = preset["normalize"]
    return VecNormalize(
        venv,
        training=training,
        norm_obs=norm["observation"],
        norm_reward=norm["reward"] and training,
        clip_obs=norm["clip_observation"],
        gamma=preset["hyperparameters"]["gamma"],
    )


def export_policy(model: Any, venv: VecNormalize, path: Path, controller: dict[str, Any] | None = None) -> None:
    """Writes the deterministic policy MLP and its observation normalization as JSON.

    Layers are ``{"weight": [[...]], "bias": [...], "activation": ...}``,
    applied to ``clip((obs - mean) / sqrt(var + eps), ±clip)``; the output is
    the action before clipping to ``[-1, 1]`` (PPO's Gaussian mean; SAC's and
    TD3's actors end in ``tanh``). ``controller`` (the preset's controller
    settings, e.g. a residual agent's ``task.action_mode``) is stored as
    ``env_overrides`` for the evaluation.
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
    assert isinstance(rms, RunningMeanStd)  # a Box observation space: one running mean
    document = {
        "format": "cranegym-mlp-v1",
        "observation_mean": rms.mean.tolist(),
        "observation_var": rms.var.tolist(),
        "epsilon": venv.epsilon,
        "clip_observation": venv.clip_obs if venv.norm_obs else None,
        "layers": layers,
        "env_overrides": controller or {},
    }
    path.write_text(json.dumps(document))


def hyperparameters(preset: dict[str, Any], n_actions: int) -> dict[str, Any]:
    """The algorithm's keyword arguments: the preset's, with its schedules and action noise."""
    hyper = dict(preset["hyperparameters"])
    for key, kind in preset.get("schedules", {}).items():
        if kind == "linear":
            hyper[key] = LinearSchedule(hyper[key], 0.0, 1.0)
    sigma = hyper.pop("action_noise_sigma", None)
    if sigma is not None:
        hyper["action_noise"] = NormalActionNoise(np.zeros(n_actions), sigma * np.ones(n_actions))
    return hyper


def write_csv(path: Path, rows: list[dict[str, Any]]) -> None:
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]) if rows else ["timesteps"])
        writer.writeheader()
        writer.writerows(rows)


def build_model(preset: dict[str, Any], seed: int, tensorboard_log: Path | None = None) -> tuple[Any, VecNormalize]:
    """The untrained model of a preset on its training envs (seeded ``seed``), and those envs."""
    venv = make_env(preset, preset["num_envs"], TRAIN_SEED + 1000 * seed, training=True)
    policy = dict(preset["policy"])
    policy_kwargs = {"net_arch": list(policy.pop("net_arch")), "activation_fn": ACTIVATIONS[policy.pop("activation")], **policy}
    model = ALGORITHMS[preset["algorithm"]](
        "MlpPolicy",
        venv,
        seed=seed,
        device="cpu",
        policy_kwargs=policy_kwargs,
        tensorboard_log=None if tensorboard_log is None else str(tensorboard_log),
        verbose=0,
        **hyperparameters(preset, get_action_dim(venv.action_space)),
    )
    return model, venv


def train(
    preset: dict[str, Any], out: Path, timesteps: int | None = None, progress: bool = True, seed: int | None = None
) -> dict[str, Any]:
    """Trains from a preset; returns the learning curve, the selection rows, the kept score and the paths written."""
    out.mkdir(parents=True, exist_ok=True)
    seed = preset["seed"] if seed is None else seed
    total = timesteps or preset["total_timesteps"]
    torch.set_num_threads(1)
    model, venv = build_model(preset, seed, out / "tb")
    curve = LearningCurve(every=preset["selection"]["every"] // 4)
    selection = Selection(preset, out, venv)
    start = time.perf_counter()
    model.learn(total_timesteps=total, callback=CallbackList([curve, selection]), progress_bar=progress)
    selection.select()
    elapsed = time.perf_counter() - start

    (out / "last").mkdir(exist_ok=True)
    model.save(out / "last" / "model")
    venv.save(str(out / "last" / "vecnormalize.pkl"))
    export_policy(model, venv, out / "last" / "policy.json", preset.get("controller"))
    write_csv(out / "learning_curve.csv", curve.rows)
    venv.close()
    return {
        "curve": curve.rows,
        "selection": selection.rows,
        "best": selection.best,
        "seconds": elapsed,
        "timesteps": model.num_timesteps,
        "out": out,
    }


def print_curve(result: dict[str, Any]) -> None:
    print(f"\nTrained {result['timesteps']} steps in {result['seconds']:.0f} s ({result['timesteps'] / result['seconds']:.0f} steps/s)")
    rows = result["selection"]
    suites = [k.removesuffix("_success_rate") for k in rows[0] if k.endswith("_success_rate")] if rows else []
    print("\n| timesteps | wall time [s] | " + " | ".join(f"{s} success / settle [s]" for s in suites) + " | kept |")
    print("|---:|---:|" + "---:|" * len(suites) + "---|")
    for row in rows:
        cells = [f"{row[f'{s}_success_rate']:.3f} / {row[f'{s}_settle_time']:.1f}" for s in suites]
        print(f"| {row['timesteps']} | {row['seconds']:.0f} | " + " | ".join(cells) + f" | {'✓' if row['kept'] else ''} |")
    print(f"\nWrote {result['out']}/model.zip, vecnormalize.pkl, policy.json (selected), last/, learning_curve.csv, selection.csv")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="ppo", help="training preset name or .toml path")
    parser.add_argument("--timesteps", type=int, default=None, help="override total_timesteps")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default runs/<preset name>)")
    parser.add_argument("--seed", type=int, default=None, help="override the preset's seed")
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    args = parser.parse_args()
    preset = load_preset(args.preset)
    result = train(preset, args.out or ROOT / "runs" / preset["name"], args.timesteps, progress=not args.no_progress, seed=args.seed)
    print_curve(result)


if __name__ == "__main__":
    main()
