"""Controller specs: a baseline's name, a ``policy.json``, a training run folder or a callable."""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from cranegym import _native
from cranegym._config import merge_overrides
from cranegym.evaluation.scenarios import has_hook_block

__all__ = [
    "BASELINES",
    "CONTROLLER_SETTINGS",
    "MPC",
    "RUST_OPERATORS",
    "SHAPERS",
    "TIME_OPTIMAL",
    "TWO_MODE_SHAPERS",
    "baselines",
    "Policy",
    "check_controller_settings",
    "controller_name",
    "named_controllers",
    "refuse_string",
    "resolve_controller",
    "suite_settings",
]

SHAPERS: list[str] = list(_native.SHAPERS)
# The convolved designs for both modes of a hook block (the single-mode
# design where there is none): a suite with rigging runs them beside SHAPERS.
TWO_MODE_SHAPERS: list[str] = list(_native.TWO_MODE_SHAPERS)
RUST_OPERATORS = ["unshaped", *SHAPERS]
# The physical limit: the minimum-time command of the linearised crane per
# scenario, at the told rope and over a band of rope lengths
# (env/src/control/plan/, docs/planning.md).
TIME_OPTIMAL = ["time_optimal", "time_optimal_robust"]
# Receding-horizon control tracking a plan (robust where the rope is uncertain; env/src/control/mpc.rs).
MPC = "mpc"
BASELINES = [*RUST_OPERATORS, *TWO_MODE_SHAPERS, "lqr", *TIME_OPTIMAL, MPC]
# The settings a controller may bring to a suite's config: how its actions
# are applied and what it observes (the anemometer draws from a stream of
# its own), never the scenarios or the success definition; a table of them
# per suite (``suites.<name>``) may add to the common ones, e.g. another
# residual base where the rope is uncertain.
CONTROLLER_SETTINGS = {"action_mode", "residual", "action_repeat", "anemometer", "error_filter"}
Policy = Callable[[np.ndarray], np.ndarray]


def baselines(suite: str) -> list[str]:
    """The classical controllers of a suite: unshaped, the shapers (two-mode too, with a hook block), the LQR, the plans and the MPC."""
    return [*RUST_OPERATORS, *(TWO_MODE_SHAPERS if has_hook_block(suite) else []), "lqr", *TIME_OPTIMAL, MPC]


def _sb3_policy(run: Path) -> Policy:
    """A stable-baselines3 run folder as a deterministic policy on raw observations."""
    from stable_baselines3 import PPO, SAC, TD3
    from stable_baselines3.common.vec_env import VecNormalize

    from cranegym.sb3 import CraneVecEnv

    model = None
    for algorithm in (PPO, SAC, TD3):
        try:
            model = algorithm.load(run / "model.zip", device="cpu")
            break
        except (KeyError, ValueError, TypeError):
            continue
    if model is None:
        raise ValueError(f"{run / 'model.zip'}: not a PPO, SAC or TD3 model")
    normalization = VecNormalize.load(str(run / "vecnormalize.pkl"), CraneVecEnv(1))
    normalization.training = False

    def policy(observations: np.ndarray) -> np.ndarray:
        actions, _ = model.predict(normalization.normalize_obs(observations), deterministic=True)
        return actions

    return policy


def check_controller_settings(where: str, settings: Mapping[str, Any]) -> None:
    """Refuses controller-side settings beyond ``task.<CONTROLLER_SETTINGS>`` and per-suite tables of them (``suites.<name>``)."""
    layers = [("", settings), *((f"suites.{name}.", layer) for name, layer in (settings.get("suites") or {}).items())]
    for prefix, layer in layers:
        allowed = {"task", "suites"} if not prefix else {"task"}
        if not isinstance(layer, Mapping):
            raise ValueError(f"{where}: {prefix or 'the settings'} must be a table, got {layer!r:.80}")
        unknown = set(layer) - allowed or set(layer.get("task", {})) - CONTROLLER_SETTINGS
        if unknown:
            raise ValueError(f"{where}: env_overrides may set only {prefix}task.{sorted(CONTROLLER_SETTINGS)}, got {sorted(unknown)}")


def suite_settings(settings: Mapping[str, Any], suite: str) -> dict[str, Any]:
    """Controller-side settings for one suite: the common ones with the suite's own (``suites.<suite>``) merged on top."""
    common = {key: value for key, value in settings.items() if key != "suites"}
    return merge_overrides(common, (settings.get("suites") or {}).get(suite, {}))


def _policy_document(path: Path) -> tuple[str, dict[str, Any]]:
    """The text of a ``policy.json`` and its controller-side env overrides, checked."""
    text = path.read_text()
    overrides = json.loads(text).get("env_overrides") or {}
    check_controller_settings(str(path), overrides)
    return text, overrides


def resolve_controller(spec: Any) -> tuple[str, Any, dict[str, Any]]:
    """(kind, payload, overrides) of a controller spec.

    ("operator", shaper), ("lqr", None), ("time_optimal", robust), ("mpc", None), ("mlp", json) or ("python", callable).
    """
    if callable(spec):
        return "python", spec, {}
    if isinstance(spec, str) and (spec in RUST_OPERATORS or spec in TWO_MODE_SHAPERS):
        return "operator", None if spec == "unshaped" else spec, {}
    if spec == "lqr":
        return "lqr", None, {}
    if spec == MPC:
        return "mpc", None, {}
    if isinstance(spec, str) and spec in TIME_OPTIMAL:
        return "time_optimal", spec == "time_optimal_robust", {}
    if not isinstance(spec, (str, Path)):
        raise TypeError(f"controller: expected a name, a path or a callable, got {type(spec).__name__} {spec!r:.80}")
    path = Path(spec)
    if path.suffix == ".json" and not path.is_file():
        raise FileNotFoundError(f"controller {str(spec)!r}: no policy file at {path.resolve()}")
    if path.is_dir() and (path / "policy.json").is_file():
        path = path / "policy.json"
    if path.is_file() and path.suffix == ".json":
        return ("mlp", *_policy_document(path))
    if path.is_dir() and (path / "model.zip").is_file():
        return "python", _sb3_policy(path), {}
    if path.is_dir():
        raise FileNotFoundError(f"controller {str(spec)!r}: the folder holds neither policy.json nor model.zip (a training run's outputs)")
    raise ValueError(f"unknown controller {spec!r}: expected one of {BASELINES}, a policy.json, a training run folder, or a callable")


def named_controllers(controllers: Sequence[Any] | Mapping[str, Any]) -> dict[str, Any]:
    """Controller specs by name: a mapping as given, a sequence named by :func:`controller_name`."""
    refuse_string("controllers", controllers)
    return dict(controllers) if isinstance(controllers, Mapping) else {controller_name(spec): spec for spec in controllers}


def refuse_string(argument: str, value: Any) -> None:
    """Refuses a bare string where a list of names is expected (it would iterate as its letters)."""
    if isinstance(value, str):
        raise TypeError(f"invalid value for `{argument}`: expected a list of names, got the string {value!r}; use [{value!r}]")


def controller_name(spec: Any) -> str:
    """The name a report gives an unnamed spec: a baseline's own, a callable's, a run folder's."""
    if isinstance(spec, str) and spec in BASELINES:
        return spec
    if callable(spec):
        return getattr(spec, "__name__", "policy")
    path = Path(spec)
    return path.parent.name if path.name == "policy.json" else path.stem if path.suffix else path.name
