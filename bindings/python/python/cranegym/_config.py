"""Configurations: presets, TOML files and overrides, loaded and validated in Rust."""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from typing import Any

from cranegym import _native

__all__ = ["parse", "resolve"]


def resolve(config: str, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Loads, merges and validates a configuration in Rust; returns it as a dict.

    ``config`` is a preset name (see :func:`cranegym.presets`) or a path to a
    TOML file; ``overrides`` are top-level sections (``task={"time_limit": 60}``)
    or dotted keys (``{"task.time_limit": 60}``). Raises
    :class:`cranegym.ConfigError` for unknown keys and invalid values.
    """
    return parse(_native.load_config(config, dict(overrides or {}) or None))


def parse(text: str) -> dict[str, Any]:
    """A loaded configuration's TOML text (``load_config``, ``Batch.config_toml``) as a dict."""
    return tomllib.loads(text)
