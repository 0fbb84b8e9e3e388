"""cranegym: anti-sway control of a polar (circular) crane, in Rust, from Python.

The environment's physics, drives, task and batching run in Rust
(``cranegym._native``); this package adds the gymnasium and
stable-baselines3 interfaces:

- :func:`simulate`: open-loop simulation, the validation entry point;
- :class:`CraneEnv`: a ``gymnasium.Env`` (ids ``cranegym/PolarCrane-v0`` and
  ``cranegym/TowerCrane-v0``);
- :class:`CraneVectorEnv`: a ``gymnasium.vector.VectorEnv``;
- :class:`CraneVecEnv`: a stable-baselines3 ``VecEnv`` (needs the
  ``train`` extra, ``pip install 'cranegym[train]'``);
- :class:`RemoteVecEnv`, :class:`RemoteVectorEnv`: the same, served by a
  shared-memory server (``cranegym serve``); :func:`server` starts one,
  :func:`server_status` counts its sessions and clients;
- :func:`load_config` and :func:`merge_overrides`: configurations and
  override layers as dicts.
"""

from __future__ import annotations

import importlib
from typing import Any

import gymnasium

from cranegym._config import merge_overrides
from cranegym._config import resolve as load_config
from cranegym._native import (
    ConfigError,
    InternalError,
    NonFiniteError,
    RemoteError,
    ShapeError,
    SimulationError,
    StateError,
    __version__,
    parameter_names,
    preset_text,
    presets,
)
from cranegym._optional import require
from cranegym.envs import CraneEnv
from cranegym.simulation import simulate
from cranegym.vector import CraneVectorEnv

__all__ = [
    "ConfigError",
    "CraneEnv",
    "CraneVecEnv",
    "CraneVectorEnv",
    "InternalError",
    "NonFiniteError",
    "RemoteError",
    "RemoteVecEnv",
    "RemoteVectorEnv",
    "ShapeError",
    "SimulationError",
    "StateError",
    "__version__",
    "load_config",
    "merge_overrides",
    "parameter_names",
    "preset_text",
    "presets",
    "server",
    "server_status",
    "simulate",
]

SUBMODULES = ("evaluation", "render", "rollout")
ENV_IDS = {"cranegym/PolarCrane-v0": "polar_crane", "cranegym/TowerCrane-v0": "tower_crane"}


def register_envs() -> None:
    """Registers the gymnasium ids (done on import)."""
    for env_id, preset in ENV_IDS.items():
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="cranegym.envs:CraneEnv",
                vector_entry_point="cranegym.vector:CraneVectorEnv",
                kwargs={"config": preset},
            )


register_envs()


def __getattr__(name: str) -> Any:
    # stable-baselines3 (and torch) load only when its VecEnvs are asked for.
    if name in ("CraneVecEnv", "RemoteVecEnv"):
        require("stable_baselines3", f"cranegym.{name}")
        from cranegym import sb3

        return getattr(sb3, name)
    if name in ("RemoteVectorEnv", "server", "server_status"):
        from cranegym import remote

        return getattr(remote, name)
    if name in SUBMODULES:
        # `cranegym.evaluation.evaluate(...)` after `import cranegym`, as the
        # README shows, without importing the reports' dependencies upfront.
        return importlib.import_module(f"cranegym.{name}")
    raise AttributeError(f"module 'cranegym' has no attribute {name!r}")
