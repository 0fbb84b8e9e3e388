"""Seeds and reset options: the one rule every front end applies."""

from __future__ import annotations

from typing import Any

from cranegym import _native

__all__ = ["check_seed", "reset_options"]


def check_seed(seed: Any, offset: int = 0) -> int:
    """The one seed rule of every front end, gymnasium's: a non-negative
    integer (numpy integers too), below ``2**64 - offset`` where ``offset``
    more envs take ``seed + 1, ...``; anything else raises
    :class:`cranegym.ConfigError` (a ``ValueError``)."""
    return _native.check_seed(seed, offset)


def reset_options(options: Any) -> dict[str, Any]:
    """The ``options`` of a ``reset``: ``None`` or a dict."""
    if options is None:
        return {}
    if not isinstance(options, dict):
        raise TypeError(f"options: expected a dict (such as {{'reset_mask': mask}}) or None, got {type(options).__name__} {options!r:.80}")
    return options
