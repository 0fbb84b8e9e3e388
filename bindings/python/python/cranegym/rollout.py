"""Rendering an evaluated episode to an animated GIF (the ``plot`` extra: matplotlib and Pillow)."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from cranegym import _native
from cranegym._adapter import BatchAdapter, InProcess
from cranegym._optional import require

__all__ = ["render_rollout"]


def render_rollout(controller: Any, out: Path, suite: str = "nominal", seed: int = 0, fps: int = 20, every: int = 5) -> Path:
    """Runs ``controller`` on scenario 0 of ``suite`` (seed ``seed``) and writes every ``every``-th frame to ``out`` (GIF)."""
    image = require("PIL.Image", "rendering a GIF")

    from cranegym.evaluation import run_controller, suite_definition
    from cranegym.render import render_frame

    out = Path(out)
    if out.suffix.lower() != ".gif":
        raise ValueError(f"out: render_rollout writes GIF files, got {out.name!r}; for MP4 use gymnasium's RecordVideo on CraneEnv")
    fps = _native.check_count(fps, "fps", 1, 1000)
    every = _native.check_count(every, "every", 1, 1_000_000)
    definition = suite_definition(suite)
    _, _, trace, _, _ = run_controller(suite, controller, 1, seed, num_threads=1, traced=1)
    assert trace is not None, "traced=1 traces scenario 0"
    batch = BatchAdapter(InProcess(num_threads=1), definition["config"], 1, seed, "disabled", definition.get("overrides") or {})
    target = batch.targets()[0]
    states = trace[:, 1:6]
    frames = [image.fromarray(render_frame(batch.config, states[k], target, states[: k + 1])) for k in range(0, len(states), every)]
    out.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(out, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0)
    return out
