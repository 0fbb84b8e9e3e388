"""Optional dependencies: imported where they are used, and a missing one
reported in one line that names the extra bringing it
(``bindings/python/pyproject.toml``'s ``[project.optional-dependencies]``)."""

from __future__ import annotations

import importlib
import importlib.util
from types import ModuleType

__all__ = ["EXTRAS", "MissingExtra", "available", "require"]

# The extra that installs each optional top-level module.
EXTRAS = {
    "matplotlib": "plot",
    "PIL": "plot",
    "moviepy": "plot",
    "stable_baselines3": "train",
    "torch": "train",
    "ray": "ray",
}


class MissingExtra(ModuleNotFoundError):
    """An optional dependency is not installed; the message names the extra to install."""


def available(module: str) -> bool:
    """Whether ``module`` (a top-level module of :data:`EXTRAS`) can be imported."""
    return importlib.util.find_spec(module) is not None


def require(module: str, purpose: str) -> ModuleType:
    """Imports ``module``, or raises :class:`MissingExtra` saying that
    ``purpose`` needs it and which extra to install."""
    top = module.partition(".")[0]
    try:
        return importlib.import_module(module)
    except ModuleNotFoundError as e:
        if e.name is None or e.name.partition(".")[0] != top:
            raise  # the module is there but one of its own imports is missing
        extra = EXTRAS[top]
        raise MissingExtra(f"{purpose} needs {top}, which is not installed: pip install 'cranegym[{extra}]'", name=top) from None
