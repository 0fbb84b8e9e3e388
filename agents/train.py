"""Trains a stable-baselines3 agent on a cranegym environment from a preset.

Presets live in ``configs/train/``. The recommended ones are
``polar_residual`` (the default of ``--preset``) and ``tower_residual``,
the default agents of ``make demo``: PPO corrections on top of a shaped
operator; ``hook_residual`` is the same for a polar crane lifting through a
hook block (the ``hook`` suite), ``push_residual`` for one whose payload is pushed
(the ``push`` suite). ``ppo`` commands the speed references itself, from
scratch (``results/from_scratch.md``); ``sac`` and ``td3`` are the off-policy alternatives.
A run writes into ``--out`` (default ``runs/<preset>``):

- ``model.zip`` and ``vecnormalize.pkl``: the policy and the observation
  normalization statistics (load both to evaluate);
- ``policy.json``: the policy MLP with its normalization, for Rust-side
  rollouts (``cranegym.evaluation.evaluate``, the ``cranegym evaluate`` CLI);
- ``learning_curve.csv``: timesteps, wall time, mean episode return and
  success rate of the training episodes;
- ``selection.csv``: the periodic selection — the native paired evaluation
  of the current policy on held-out scenarios of the preset's selection
  suites (success rate and mean settle time per suite); the kept policy is
  the best one by success rate, then settle time, not the last iterate;
- ``last/``: the last iterate's model, normalization and ``policy.json``;
- ``run.json``: the preset, step count and seed of the run;
- ``state.json`` and ``checkpoints/<steps>/``: the last checkpoint (taken at
  every selection): model with its optimizer state, normalization, replay
  buffer (SAC, TD3), the envs mid-episode and the random streams, the kept
  policy, and the records so far;
- ``tb/``: TensorBoard logs.

The run folder itself holds the *selected* policy, so ``cranegym evaluate
--controllers runs/<name>`` evaluates the kept one.

Every file is written atomically (agents/atomic.py), so the folder is valid
whenever the run is killed, and ``--resume`` continues a killed run from its
last checkpoint with the run's own preset, step count and seed: the resumed
run is, bit for bit, the one that was not killed (docs/training.md).
Resuming a finished run does nothing.

Run: ``python -m agents.train [--preset polar_residual] [--timesteps N] [--out DIR] [--seed K]``
or ``python -m agents.train --resume DIR``.
"""

from __future__ import annotations

import argparse
import json
import pickle
import random
import shutil
import time
import tomllib
from collections.abc import Callable
from itertools import pairwise
from pathlib import Path
from typing import Any

import numpy as np
import torch
from stable_baselines3 import PPO, SAC, TD3
from stable_baselines3.common.callbacks import BaseCallback, CallbackList
from stable_baselines3.common.noise import NormalActionNoise
from stable_baselines3.common.off_policy_algorithm import OffPolicyAlgorithm
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.running_mean_std import RunningMeanStd
from stable_baselines3.common.utils import LinearSchedule
from stable_baselines3.common.vec_env import VecEnv, VecMonitor, VecNormalize

from agents.atomic import copy_file, remove_leftovers, replace_file, sync_folder, write_csv, write_text
from cranegym import CraneVecEnv, evaluation, merge_overrides
from cranegym.progress import Display, Progress
from cranegym.sb3 import CurriculumCallback

__all__ = [
    "ALGORITHMS",
    "PRESETS",
    "ROOT",
    "SECTIONS",
    "SELECTION_SEED",
    "TRAIN_SEED",
    "LearningCurve",
    "Selection",
    "SuiteMixture",
    "build_model",
    "check_preset",
    "curriculum",
    "export_policy",
    "is_complete",
    "load_preset",
    "make_env",
    "preset_names",
    "print_curve",
    "read_run",
    "read_state",
    "replaces",
    "resume",
    "selection_score",
    "train",
]

ROOT = Path(__file__).resolve().parents[1]
PRESETS = ROOT / "configs" / "train"
ALGORITHMS: dict[str, type[PPO] | type[SAC] | type[TD3]] = {"ppo": PPO, "sac": SAC, "td3": TD3}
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
    "curriculum",
    "tune",
    "torch_threads",
}
# Seeds: training env i of a run seeded s starts its stream at
# TRAIN_SEED + 1000 s + i, the selection's scenarios are SELECTION_SEED + i,
# and the reports evaluate on seeds below 1000 — no scenario is shared.
TRAIN_SEED = 10_000
SELECTION_SEED = 1_000_000
# The run folder's own files (docs/training.md).
RUN_FORMAT = "cranegym-run-v1"
RUN, STATE, CHECKPOINTS, REPLAY_BUFFER, SESSION = "run.json", "state.json", "checkpoints", "replay_buffer.pkl", "session.pkl"
POLICY_FILES = ("model.zip", "vecnormalize.pkl", "policy.json")


def preset_names() -> list[str]:
    """The training presets' names: the files of ``configs/train/``."""
    return sorted(p.stem for p in PRESETS.glob("*.toml"))


def load_preset(name_or_path: str) -> dict[str, Any]:
    """A training preset by name (``configs/train/<name>.toml``) or path, checked for unknown keys."""
    path = Path(name_or_path)
    if not path.suffix:
        path = PRESETS / f"{name_or_path}.toml"
    if not path.is_file():
        available = ", ".join(preset_names())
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
    for k, stage in enumerate(preset.get("curriculum", [])):
        if not isinstance(stage, dict) or set(stage) != {"timestep", "change"}:
            raise ValueError(f"{source}: curriculum[{k}] = {stage!r}, expected a table of 'timestep' and 'change'")
    for k, part in enumerate(preset.get("training_suites", [])):
        if not (isinstance(part, str) or (isinstance(part, dict) and "suite" in part and set(part) <= {"suite", "overrides"})):
            raise ValueError(f"{source}: training_suites[{k}] = {part!r}, expected a suite's name or a table of 'suite' and 'overrides'")
    tolerance = preset.get("selection", {}).get("tolerance", 0.0)
    if not isinstance(tolerance, (int, float)) or isinstance(tolerance, bool) or not 0.0 <= tolerance < 1.0:
        raise ValueError(f"{source}: selection.tolerance = {tolerance!r}, expected a success rate in [0, 1)")
    threads = preset.get("torch_threads", 1)
    if not isinstance(threads, int) or isinstance(threads, bool) or threads < 1:
        raise ValueError(f"{source}: torch_threads = {threads!r}, expected a whole number of threads, 1 or more")
    evaluation.check_controller_settings(f"{source}: [controller]", preset.get("controller", {}))


def training_parts(preset: dict[str, Any]) -> list[tuple[str, dict[str, Any]]]:
    """The preset's ``training_suites`` as (suite, overrides of that part alone) pairs.

    An entry is a suite's name, or a table of ``suite`` and training-only
    ``overrides`` of that part (a part of the wind suite's scenarios with
    light payloads, say); empty without ``training_suites``.
    """
    return [
        (part, {}) if isinstance(part, str) else (part["suite"], part.get("overrides", {})) for part in preset.get("training_suites", [])
    ]


def curriculum(preset: dict[str, Any], after: int) -> list[CurriculumCallback]:
    """The preset's ``[[curriculum]]`` stages after step ``after`` as a :class:`cranegym.sb3.CurriculumCallback` (none left: none).

    A resumed run continues after its checkpoint's step: the envs of the
    checkpoint hold every change of the stages at or before it (a stage's
    change is applied at the step it names, a checkpoint is taken at a
    rollout's start, after it).
    """
    stages = [(stage["timestep"], stage["change"]) for stage in preset.get("curriculum", []) if stage["timestep"] > after]
    return [CurriculumCallback(stages)] if stages else []


class LearningCurve(BaseCallback):
    """Records, every ``every`` steps, the mean return and success rate of the last 100 training episodes.

    ``rows`` and ``next_row`` continue a resumed run's record; ``start`` is
    the ``time.perf_counter()`` its wall time counts from.
    """

    def __init__(self, every: int, start: float, rows: list[dict[str, Any]] | None = None, next_row: int = 0) -> None:
        super().__init__()
        self.every, self.start = every, start
        self.rows: list[dict[str, Any]] = list(rows or [])
        self.next_row = next_row

    def _on_step(self) -> bool:
        episodes, successes = self.model.ep_info_buffer, self.model.ep_success_buffer
        if self.num_timesteps >= self.next_row and episodes is not None and len(episodes) > 0:
            self.next_row = self.num_timesteps + self.every
            returns = [info["r"] for info in episodes]
            success = list(successes or ())
            self.rows.append(
                {
                    "timesteps": self.num_timesteps,
                    "seconds": time.perf_counter() - self.start,
                    "episodes": len(returns),
                    "mean_return": float(np.mean(returns)),
                    "success_rate": float(np.mean(success)) if success else float("nan"),
                }
            )
        return True


class ShowProgress(BaseCallback):
    """The run's progress (:mod:`cranegym.progress`): steps of the planned total, elapsed time, ETA.

    And the success rate of the last 100 training episodes.
    """

    def __init__(self, description: str, total: int, display: Display) -> None:
        super().__init__()
        self.description, self.total, self.display = description, total, display
        self.progress: Progress | None = None

    def _on_training_start(self) -> None:
        self.progress = Progress(self.total, self.description, initial=self.model.num_timesteps, display=self.display)

    def _on_step(self) -> bool:
        assert self.progress is not None  # made when training starts
        successes = self.model.ep_success_buffer
        self.progress.update(self.num_timesteps, float(np.mean(successes)) if successes else None)
        return True

    def _on_training_end(self) -> None:
        assert self.progress is not None
        self.progress.close()


def selection_score(results: list[dict[str, float]]) -> tuple[float, float]:
    """Mean success rate over the suites, then the negated mean settle time: larger is better."""
    success = float(np.mean([r["success_rate"] for r in results]))
    settle = float(np.mean([r["settle_time"] for r in results]))
    return success, -settle if np.isfinite(settle) else -np.inf


def replaces(score: tuple[float, float], kept: tuple[float, float], top: float, tolerance: float) -> bool:
    """Whether a policy of ``score`` replaces the kept one's (both :func:`selection_score`).

    Success rates within ``tolerance`` of ``top``, the highest seen (this
    one's included), count as equal: among them the faster policy is kept,
    and a kept policy that falls below them is replaced. With tolerance 0
    this is the order of the scores. A tolerance keeps a faster policy
    that missed one more of the selection's scenarios, a difference the
    verdict's rule (``docs/evaluation.md``) counts as noise; measured
    against the highest rate, the kept one's cannot drift down.
    """
    if score[0] < top - tolerance:
        return False
    if kept[0] < top - tolerance:
        return True
    return score[1] > kept[1] or (score[1] == kept[1] and score[0] > kept[0])


def evaluate_candidate(policy: Path, suites: list[str], episodes: int) -> list[dict[str, float]]:
    """Success rate and mean settle time of an exported policy on ``episodes`` selection scenarios of each suite."""
    results = []
    for suite in suites:
        metrics, *_ = evaluation.run_controller(suite, policy, episodes, SELECTION_SEED, traced=0)
        settle = metrics[:, evaluation.METRIC_NAMES.index("settle_time")]
        results.append(
            {
                "success_rate": float(np.mean(metrics[:, evaluation.METRIC_NAMES.index("success_rate")])),
                "settle_time": float(np.nanmean(settle)) if np.isfinite(settle).any() else float("nan"),
            }
        )
    return results


class Selection(BaseCallback):
    """Evaluates the current policy natively on held-out scenarios, keeps the best, and checkpoints the run.

    It selects at the first rollout start at or after every multiple of
    ``every`` steps (step 0 included: the untrained policy, where the
    curves start) and, called by :func:`run`, after the last rollout. At a
    rollout start the model has trained on every step it took (PPO's
    rollout buffer is empty; SAC's and TD3's replay buffer is saved), so a
    checkpoint there, with the envs mid-episode, loses nothing. The policy
    is exported (``policy.json``) and run by the Rust evaluation on
    ``episodes`` scenarios of each selection suite, seeded
    ``SELECTION_SEED``; the best by :func:`selection_score` is the run
    folder's (model, normalization, policy). ``state`` continues a resumed
    run's record.
    """

    def __init__(
        self,
        preset: dict[str, Any],
        out: Path,
        venv: VecNormalize,
        curve: LearningCurve,
        state: dict[str, Any] | None = None,
        on_checkpoint: Callable[[dict[str, Any]], None] | None = None,
    ) -> None:
        super().__init__()
        selection = preset["selection"]
        self.every, self.suites, self.episodes = selection["every"], list(selection["suites"]), selection["episodes"]
        self.tolerance: float = selection.get("tolerance", 0.0)
        self.preset, self.out, self.venv, self.curve, self.on_checkpoint = preset, out, venv, curve, on_checkpoint
        state = state or {}
        self.rows: list[dict[str, Any]] = list(state.get("selection", []))
        best = state.get("best", (-np.inf, -np.inf))
        self.best: tuple[float, float] = (best[0], best[1])
        rates = [np.mean([row[f"{suite}_success_rate"] for suite in self.suites]) for row in self.rows]
        self.top = float(max(rates, default=-np.inf))
        self.next_selection: int = state.get("next_selection", 0)
        self.resumed_at: list[int] = list(state.get("resumed_at", []))
        self.checkpoint: str | None = state.get("checkpoint")

    def _on_rollout_start(self) -> None:
        if self.model.num_timesteps >= self.next_selection:
            self.select()

    def _on_step(self) -> bool:
        return True

    def select(self) -> None:
        """Evaluates the current iterate, records it, and commits a checkpoint of the run with it."""
        steps = self.model.num_timesteps
        self.next_selection = (steps // self.every + 1) * self.every
        folder = self.out / CHECKPOINTS / f"{steps:012d}"
        if folder.exists():  # an uncommitted checkpoint of a killed session
            shutil.rmtree(folder)
        (folder / "kept").mkdir(parents=True)
        export_policy(self.model, self.venv, folder / "policy.json", self.preset.get("controller"))
        results = evaluate_candidate(folder / "policy.json", self.suites, self.episodes)
        score = selection_score(results)
        row: dict[str, Any] = {"timesteps": steps, "seconds": time.perf_counter() - self.curve.start}
        for suite, result in zip(self.suites, results, strict=True):
            row[f"{suite}_success_rate"], row[f"{suite}_settle_time"] = result["success_rate"], result["settle_time"]
        self.top = max(self.top, score[0])
        row["kept"] = replaces(score, self.best, self.top, self.tolerance)
        self.rows.append(row)
        if row["kept"]:
            self.best = score
        previous = None if self.checkpoint is None else self.out / self.checkpoint
        write_checkpoint(folder, self.model, self.venv, None if row["kept"] else previous)
        self.checkpoint = str(folder.relative_to(self.out))
        state = {
            "timesteps": steps,
            "checkpoint": self.checkpoint,
            "seconds": row["seconds"],
            "selection": self.rows,
            "curve": self.curve.rows,
            "best": list(self.best),
            "next_selection": self.next_selection,
            "next_curve": self.curve.next_row,
            "resumed_at": self.resumed_at,
            "complete": False,
        }
        commit(self.out, state)
        if self.on_checkpoint is not None:
            self.on_checkpoint(summary(self.out, state))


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
    e.g. reward weights) and controller settings (``controller``, with its
    suite's ``controller.suites.<name>`` table, as the evaluation applies
    them) on top of its suite's and its own (:func:`training_parts`); part ``k`` is
    seeded ``seed + k * num_envs`` so that no two envs share a stream.
    """
    scenario, controller = preset.get("env_overrides", {}), preset.get("controller", {})
    named = training_parts(preset)
    if not named:
        layers = [scenario, evaluation.suite_settings(controller, ""), pool_seed(seed)]
        return CraneVecEnv(num_envs, config=preset["env"], seed=seed, **merge_overrides(*layers))
    definitions = evaluation.suites()
    sizes = [num_envs // len(named) + (k < num_envs % len(named)) for k in range(len(named))]
    parts = []
    for k, ((name, own), size) in enumerate(zip(named, sizes, strict=True)):
        suite = definitions[name]
        layers = [scenario, evaluation.suite_settings(controller, name), pool_seed(seed + k * num_envs)]
        overrides = merge_overrides(suite.get("overrides") or {}, own, *layers)
        parts.append(CraneVecEnv(size, config=suite["config"], seed=seed + k * num_envs, **overrides))
    return SuiteMixture(parts)


def pool_seed(seed: int) -> dict[str, Any]:
    """The override that seeds a part's plan pool (``task.residual.plan_pool``) with the part's seed.

    Without it every training seed would train on the same pooled scenarios.
    """
    return {"task": {"residual": {"plan_pool_seed": seed}}}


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
    write_text(path, json.dumps(document))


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


def build_model(
    preset: dict[str, Any],
    seed: int,
    tensorboard_log: Path | None = None,
    algorithm: type[Any] | None = None,
    policy: str = "MlpPolicy",
    extra_policy_kwargs: dict[str, Any] | None = None,
) -> tuple[Any, VecNormalize]:
    """The untrained model of a preset on its training envs (seeded ``seed``), and those envs.

    ``algorithm``, ``policy`` and ``extra_policy_kwargs`` replace the
    preset's algorithm class, SB3's policy name and add to its network
    (``agents.memory``: sb3-contrib's RecurrentPPO with an LSTM policy).
    """
    venv = make_env(preset, preset["num_envs"], TRAIN_SEED + 1000 * seed, training=True)
    network = dict(preset["policy"])
    policy_kwargs = {
        "net_arch": list(network.pop("net_arch")),
        "activation_fn": ACTIVATIONS[network.pop("activation")],
        **network,
        **(extra_policy_kwargs or {}),
    }
    model = (algorithm or ALGORITHMS[preset["algorithm"]])(
        policy,
        venv,
        seed=seed,
        device="cpu",
        policy_kwargs=policy_kwargs,
        tensorboard_log=None if tensorboard_log is None else str(tensorboard_log),
        verbose=0,
        **hyperparameters(preset, get_action_dim(venv.action_space)),
    )
    # The model's seeding reseeded the envs at its own seed (env i at seed + i,
    # the evaluation's seeds): back to the run's streams before the first reset.
    venv.seed(TRAIN_SEED + 1000 * seed)
    return model, venv


def save_model(model: Any, path: Path) -> None:
    replace_file(path, model.save)


def save_normalization(venv: VecNormalize, path: Path) -> None:
    replace_file(path, lambda temporary: venv.save(str(temporary)))


def write_checkpoint(folder: Path, model: Any, venv: VecNormalize, kept_from: Path | None) -> None:
    """The model (with its optimizer state), normalization and replay buffer into ``folder``, beside its ``policy.json``.

    ``folder/kept/`` gets the kept policy: this iterate when ``kept_from``
    is None, else a copy of the checkpoint ``kept_from``'s.
    """
    save_model(model, folder / "model.zip")
    save_normalization(venv, folder / "vecnormalize.pkl")
    save_session(folder / SESSION, model, venv)
    if isinstance(model, OffPolicyAlgorithm):
        replace_file(folder / REPLAY_BUFFER, model.save_replay_buffer)
    source = folder if kept_from is None else kept_from / "kept"
    for name in POLICY_FILES:
        copy_file(source / name, folder / "kept" / name)
    sync_folder(folder)


def commit(out: Path, state: dict[str, Any]) -> None:
    """Makes ``state`` (and the checkpoint it names) the run's, then updates the folder's files from it.

    The rename of ``state.json`` is the commit: a kill before it leaves the
    previous checkpoint in force, a kill after it is repaired by
    :func:`resume`, which publishes again.
    """
    write_text(out / STATE, json.dumps(state))
    publish(out, state)
    for folder in (out / CHECKPOINTS).iterdir():
        if folder.name != Path(state["checkpoint"]).name:
            shutil.rmtree(folder)


def publish(out: Path, state: dict[str, Any]) -> None:
    """The kept policy, ``last/`` and the CSVs of the run folder, from the state's checkpoint."""
    checkpoint = out / state["checkpoint"]
    (out / "last").mkdir(exist_ok=True)
    for name in POLICY_FILES:
        copy_file(checkpoint / "kept" / name, out / name)
        copy_file(checkpoint / name, out / "last" / name)
    write_csv(out / "selection.csv", state["selection"])
    write_csv(out / "learning_curve.csv", state["curve"])


def summary(out: Path, state: dict[str, Any]) -> dict[str, Any]:
    """What :func:`train` returns: the records, the kept score, the steps and wall time, the folder."""
    return {
        "curve": state["curve"],
        "selection": state["selection"],
        "best": tuple(state["best"]),
        "seconds": state["seconds"],
        "timesteps": state["timesteps"],
        "complete": state["complete"],
        "out": out,
    }


def start_run(out: Path, preset: dict[str, Any], total: int, seed: int) -> dict[str, Any]:
    """Clears the run files of an earlier run in ``out`` and writes the new run's ``run.json``; returns its record."""
    out.mkdir(parents=True, exist_ok=True)
    # The state first: without it the folder is no longer a checkpointed run.
    (out / STATE).unlink(missing_ok=True)
    for folder in (CHECKPOINTS, "last"):
        shutil.rmtree(out / folder, ignore_errors=True)
    for name in (*POLICY_FILES, "selection.csv", "learning_curve.csv"):
        (out / name).unlink(missing_ok=True)
    remove_leftovers(out)
    record = {"format": RUN_FORMAT, "preset": preset, "total_timesteps": total, "seed": seed}
    write_text(out / RUN, json.dumps(record, indent=2))
    return record


def read_run(out: Path) -> dict[str, Any]:
    """The record of the run in ``out`` (``run.json``); raises ``ValueError`` naming the folder if it holds none."""
    path = Path(out) / RUN
    if not path.is_file():
        raise ValueError(f"{out} is not a training run folder: it has no {RUN} (python -m agents.train writes one)")
    record = json.loads(path.read_text())
    if not isinstance(record, dict) or record.get("format") != RUN_FORMAT:
        raise ValueError(f"{path}: not a {RUN_FORMAT} record")
    check_preset(record["preset"], str(path))
    return record


def read_state(out: Path) -> dict[str, Any] | None:
    """The last committed checkpoint's state, or None before the first."""
    path = Path(out) / STATE
    return json.loads(path.read_text()) if path.is_file() else None


def is_complete(out: Path) -> bool:
    state = read_state(out)
    return state is not None and state["complete"]


def load_checkpoint(preset: dict[str, Any], folder: Path, tensorboard_log: Path) -> tuple[Any, VecNormalize]:
    """The model, its training envs with their normalization, its replay buffer and the random streams, as a checkpoint saved them."""
    session = pickle.loads((folder / SESSION).read_bytes())
    monitor = VecMonitor(session["envs"])
    monitor.episode_returns, monitor.episode_lengths, monitor.episode_count = session["monitor"]
    venv = VecNormalize.load(str(folder / "vecnormalize.pkl"), monitor)
    venv.returns = session["returns"]
    algorithm = ALGORITHMS[preset["algorithm"]]
    # force_reset=False: the envs are mid-episode, where the saved last observation left them.
    model = algorithm.load(folder / "model.zip", env=venv, device="cpu", tensorboard_log=str(tensorboard_log), force_reset=False)
    if isinstance(model, OffPolicyAlgorithm):
        model.load_replay_buffer(folder / REPLAY_BUFFER)
    # After load, which seeds them from the run's seed.
    torch.set_rng_state(session["torch"])
    np.random.set_state(session["numpy"])
    random.setstate(session["python"])
    model.action_space.np_random.bit_generator.state = session["action_space"]
    return model, venv


def save_session(path: Path, model: Any, venv: VecNormalize) -> None:
    """What SB3's files leave out: the training envs mid-episode, the running episode and return sums, the random streams."""
    monitor = venv.venv
    assert isinstance(monitor, VecMonitor)  # make_env's stack
    session = {
        "envs": monitor.venv,  # cranegym's envs pickle with their full state (every env's stream, episode and drives)
        "monitor": (monitor.episode_returns, monitor.episode_lengths, monitor.episode_count),
        "returns": venv.returns,  # the reward normalization's discounted sums, which VecNormalize does not pickle
        "torch": torch.get_rng_state(),
        "numpy": np.random.get_state(),
        "python": random.getstate(),
        "action_space": model.action_space.np_random.bit_generator.state,
    }
    replace_file(path, lambda temporary: temporary.write_bytes(pickle.dumps(session)))


def train(
    preset: dict[str, Any],
    out: Path,
    timesteps: int | None = None,
    progress: bool | Display = True,
    seed: int | None = None,
    on_checkpoint: Callable[[dict[str, Any]], None] | None = None,
) -> dict[str, Any]:
    """Trains from a preset into ``out`` (replacing an earlier run there); returns :func:`summary` of the finished run.

    ``on_checkpoint`` is called with the summary so far after every checkpoint.
    ``progress``: show the run's progress (True: a bar on a terminal, a line
    a minute elsewhere; or a :data:`cranegym.progress.Display`) or not.
    """
    seed = preset["seed"] if seed is None else seed
    record = start_run(Path(out), preset, timesteps or preset["total_timesteps"], seed)
    return run(Path(out), record, None, progress, on_checkpoint)


def resume(out: Path, progress: bool | Display = True, on_checkpoint: Callable[[dict[str, Any]], None] | None = None) -> dict[str, Any]:
    """Continues the run in ``out`` from its last checkpoint to its planned length; a finished run is returned untouched."""
    out = Path(out)
    record, state = read_run(out), read_state(out)
    if state is not None and not state["complete"]:
        remove_leftovers(out)
        if (out / "last").is_dir():
            remove_leftovers(out / "last")
        commit(out, state)  # a kill may have come between a commit and its publication
    return run(out, record, state, progress, on_checkpoint)


def run(
    out: Path,
    record: dict[str, Any],
    state: dict[str, Any] | None,
    progress: bool | Display,
    on_checkpoint: Callable[[dict[str, Any]], None] | None,
) -> dict[str, Any]:
    """Trains the run of ``record`` from ``state`` (None: from the start) to its total steps, then marks it complete."""
    if state is not None and state["complete"]:
        return summary(out, state)
    preset, total, seed = record["preset"], record["total_timesteps"], record["seed"]
    torch.set_num_threads(preset.get("torch_threads", 1))
    if state is None:
        model, venv = build_model(preset, seed, out / "tb")
    else:
        model, venv = load_checkpoint(preset, out / state["checkpoint"], out / "tb")
    start = time.perf_counter() - (0.0 if state is None else state["seconds"])
    every = preset["selection"]["every"] // 4
    curve = LearningCurve(every, start) if state is None else LearningCurve(every, start, state["curve"], state["next_curve"])
    selection = Selection(preset, out, venv, curve, state, on_checkpoint)
    if state is not None:
        selection.resumed_at.append(state["timesteps"])
    if model.num_timesteps < total:
        shown = [] if progress is False else [ShowProgress(f"train {preset['name']}", total, "auto" if progress is True else progress)]
        callbacks = CallbackList([curve, selection, *curriculum(preset, -1 if state is None else state["timesteps"]), *shown])
        model.learn(total - model.num_timesteps, callback=callbacks, reset_num_timesteps=state is None)
        selection.select()
    venv.close()
    final = read_state(out)
    assert final is not None  # learn's first rollout, at the latest, committed a checkpoint
    final["complete"] = True
    write_text(out / STATE, json.dumps(final))
    return summary(out, final)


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


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
        epilog=f"presets (configs/train/): {', '.join(preset_names())}; "
        "recommended: polar_residual, tower_residual, hook_residual, push_residual",
    )
    parser.add_argument(
        "--preset", default=None, help="training preset name or .toml path (default polar_residual, recommended; see the presets below)"
    )
    parser.add_argument("--timesteps", type=int, default=None, help="override total_timesteps")
    parser.add_argument("--out", type=Path, default=None, help="output folder (default runs/<preset name>)")
    parser.add_argument("--seed", type=int, default=None, help="override the preset's seed")
    parser.add_argument(
        "--resume",
        type=Path,
        default=None,
        metavar="RUN_DIR",
        help="continue the killed run in RUN_DIR from its last checkpoint, with the preset, timesteps and seed in RUN_DIR/run.json",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress display (a bar on a terminal, a line a minute elsewhere)")
    args = parser.parse_args(argv)
    if args.resume is None:
        preset = load_preset(args.preset or "polar_residual")
        out = args.out or ROOT / "runs" / preset["name"]
        state = read_state(out) if (out / RUN).is_file() else None
        if state is not None and not state["complete"]:
            parser.error(f"--out {out} holds an unfinished run (at {state['timesteps']} steps): continue it with --resume {out}")
        print_curve(train(preset, out, args.timesteps, progress=not args.no_progress, seed=args.seed))
        return
    given = [f"--{name}" for name in ("preset", "timesteps", "out", "seed") if getattr(args, name) is not None]
    if given:
        drop = ", ".join(given)
        parser.error(f"--resume {args.resume} takes the run's preset, timesteps, seed and folder from its run.json; drop {drop}")
    try:
        read_run(args.resume)
    except ValueError as error:
        parser.error(f"--resume: {error}")
    if is_complete(args.resume):
        state = read_state(args.resume)
        assert state is not None
        print(f"{args.resume}: the run is complete ({state['timesteps']} steps); nothing to resume")
        return
    print_curve(resume(args.resume, progress=not args.no_progress))


if __name__ == "__main__":
    main()
