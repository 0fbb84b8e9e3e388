"""The scenario suites of the evaluation (``suites.toml`` beside this module)."""

from __future__ import annotations

import tomllib
from typing import Any

from cranegym import _native

__all__ = ["suite_definition", "suites"]


def suites() -> dict[str, dict[str, Any]]:
    """The scenario suites (``configs/suites.toml``): name → config, overrides, description."""
    return tomllib.loads(_native.suites_text())


def suite_definition(suite: str) -> dict[str, Any]:
    """One suite's definition; an unknown name is a :class:`cranegym.ConfigError` listing the suites."""
    known = suites()
    if suite not in known:
        raise _native.ConfigError(f"unknown suite {suite!r}; expected one of: {', '.join(known)}")
    return known[suite]
