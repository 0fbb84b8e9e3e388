"""Configurations: presets, TOML files and overrides, loaded and validated in Rust."""

from __future__ import annotations

import difflib
import functools
import inspect
import tomllib
from collections.abc import Mapping
from typing import Any

from cranegym import _native

__all__ = ["check_overrides", "merge_overrides", "parse", "resolve", "sections"]

# Keywords gymnasium's own wrappers take, which a front end would otherwise
# read as a config section: what to use instead.
INSTEAD = {"max_episode_steps": 'set the time limit in seconds with `task={"time_limit": ...}`'}


def resolve(config: str, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """Loads, merges and validates a configuration in Rust; returns it as a dict.

    ``config`` is a preset name (see :func:`cranegym.presets`) or a path to a
    TOML file; ``overrides`` are top-level sections (``task={"time_limit": 60}``)
    or dotted keys (``{"task.time_limit": 60}``). Raises
    :class:`cranegym.ConfigError` for unknown keys and invalid values.
    """
    return parse(_native.load_config(config, dict(overrides or {}) or None))


def merge_overrides(*layers: Mapping[str, Any]) -> dict[str, Any]:
    """Override layers merged into one, later layers winning, as the config loader merges them.

    Each layer is a dict of sections and dotted keys (see :func:`resolve`);
    the result has nested sections only, ready to pass as ``**overrides``
    to a front end or to :func:`resolve`. Raises :class:`cranegym.ConfigError`
    for values TOML cannot hold.
    """
    return parse(_native.merge_overrides(*(dict(layer) for layer in layers)))


def parse(text: str) -> dict[str, Any]:
    """A loaded configuration's TOML text (``load_config``, ``Batch.config_toml``) as a dict."""
    return tomllib.loads(text)


@functools.cache
def sections() -> tuple[str, ...]:
    """The config's sections (``crane``, ``drives``, ``sim``, ``task``, ``randomize``): the tables of a loaded preset."""
    return tuple(name for name, value in resolve("polar_crane").items() if isinstance(value, dict))


def check_overrides(front_end: type, overrides: Mapping[str, Any]) -> None:
    """Refuses a front end's keyword that is neither one of its parameters nor a config section.

    The front ends take config sections as ``**overrides``; a misspelt
    parameter (``num_env=8``) would otherwise reach the config loader as an
    unknown section. Unknown keys *inside* a section stay the loader's error.
    Raises ``TypeError`` naming the keyword, with the closest parameter or
    section, as Python does for an unknown keyword.
    """
    known = sections()
    for key in overrides:
        if key.split(".", 1)[0] not in known:
            raise TypeError(f"unknown argument `{key}` of {front_end.__name__}; {_hint(front_end, key)}")


def _hint(front_end: type, key: str) -> str:
    """What ``key`` may have meant: a replacement, the closest parameter or section, or the list of both."""
    if key in INSTEAD:
        return INSTEAD[key]
    parameters = [p.name for p in inspect.signature(front_end).parameters.values() if p.kind is not p.VAR_KEYWORD]
    _, dot, rest = key.partition(".")
    if dot:
        # A dotted key: its section misspelt.
        candidates = [f"{section}.{rest}" for section in sections()]
    else:
        candidates = [*parameters, *sections()]
    close = difflib.get_close_matches(key, candidates, n=1)
    if close:
        return f"did you mean `{close[0]}`?"
    return f"expected a parameter ({', '.join(parameters)}), a config section ({', '.join(sections())}) or a dotted key (`task.time_limit`)"
