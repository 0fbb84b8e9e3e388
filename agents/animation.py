"""The README's animation: a trained agent and ZV on the same move (``make animation``).

Both run scenario ``k`` of a suite, the first of its first ``--search``
scenarios where the agent settles and ZV does not (by default on
``initial_sway``, where the payload starts swinging and open-loop shaping
cannot damp it), and the GIF shows each one's top and side views
(:func:`cranegym.render.render_frame`), the agent above ZV, with each
one's outcome, beside their swing amplitude and distance to the target
over time.

Run: ``python -m agents.animation [--policy assets/polar_residual/policy.json] [--out assets/readme.gif]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.figure import Figure
from PIL import Image, ImageDraw

from cranegym import CraneVectorEnv, evaluation
from cranegym.render import render_frame

ROOT = Path(__file__).resolve().parents[1]
POLICY = ROOT / "assets" / "polar_residual" / "policy.json"
OUT = ROOT / "assets" / "readme.gif"
SUCCESS = evaluation.METRIC_NAMES.index("success_rate")
SETTLE = evaluation.METRIC_NAMES.index("settle_time")
SWING = evaluation.METRIC_NAMES.index("residual_swing_deg")
SWING_FIELD = evaluation.TRACE_FIELDS.index("swing_amplitude")
ERROR_FIELD = evaluation.TRACE_FIELDS.index("position_error")


def pick_scenario(policy: Path, suite: str, search: int) -> int:
    """The first of the suite's first ``search`` scenarios (seeds 0, 1, ...) where the agent settles and ZV does not."""
    results = evaluation.evaluate({"agent": str(policy), "zv": "zv"}, [suite], episodes=search, seed=0)
    agent, zv = (results.get(suite, name).metrics[:, SUCCESS] for name in ("agent", "zv"))
    shown = np.flatnonzero((agent == 1.0) & (zv == 0.0))
    if shown.size == 0:
        raise ValueError(f"--search {search}: no {suite} scenario where the agent settles and ZV does not; search more")
    return int(shown[0])


def outcome(metrics: np.ndarray) -> str:
    if metrics[SUCCESS] == 1.0:
        return f"settled at {metrics[SETTLE]:.1f} s"
    return f"not settled: {metrics[SWING]:.2f}° of swing left"


def curves(panels: list[tuple[str, np.ndarray]], dt: float, k: int, size: tuple[int, int]) -> Image.Image:
    """The swing amplitude and the distance to the target of both controllers up to step ``k`` (a cursor at its time)."""
    figure = Figure(figsize=(size[0] / 100, size[1] / 100), dpi=100)
    canvas = FigureCanvasAgg(figure)
    axes = figure.subplots(2, 1, sharex=True)
    for (title, trace), colour in zip(panels, ("tab:red", "tab:blue"), strict=True):
        time, name = np.arange(len(trace)) * dt, title.split(":")[0]
        shown = slice(0, min(k, len(trace) - 1) + 1)
        axes[0].plot(time[shown], np.degrees(trace[shown, SWING_FIELD]), color=colour, label=name)
        axes[1].plot(time[shown], trace[shown, ERROR_FIELD], color=colour)
    span = max(len(trace) for _, trace in panels) * dt
    for ax, label, tolerance in zip(axes, ("swing amplitude [°]", "distance to target [m]"), (0.57, 0.2), strict=True):
        ax.axvline(k * dt, color="0.6", lw=0.8)
        ax.axhline(tolerance, color="k", lw=0.8, ls=":")
        ax.set_ylabel(label, fontsize=8)
        ax.set_xlim(0, span)
        ax.tick_params(labelsize=7)
    axes[0].set_yscale("log")
    axes[0].set_ylim(0.01, 2.0)
    axes[1].set_yscale("log")
    axes[1].set_ylim(0.01, 20.0)
    axes[1].set_xlabel("time [s]", fontsize=8)
    axes[0].legend(fontsize=7, loc="upper right")
    axes[0].set_title("dotted: the success tolerances", fontsize=8)
    figure.tight_layout()
    canvas.draw()
    return Image.fromarray(np.asarray(canvas.buffer_rgba())[..., :3].copy())


def render(policy: Path, out: Path, suite: str, search: int, every: int, fps: int, scale: float) -> Path:
    """Writes the GIF; returns its path."""
    seed = pick_scenario(policy, suite, search)
    definition = evaluation.suite_definition(suite)
    # Scenario `seed` of the suite is the first episode of an env seeded `seed`: its target.
    envs = CraneVectorEnv(1, config=definition["config"], seed=seed, num_threads=1, **(definition.get("overrides") or {}))
    envs.reset()
    target = np.asarray(envs.episode(0)["target"])
    panels = []
    for label, controller in (("agent (PPO corrections on ZV)", str(policy)), ("ZV", "zv")):
        metrics, _, trace, _, _ = evaluation.run_controller(suite, controller, 1, seed, num_threads=1, traced=1)
        assert trace is not None, "traced=1 traces scenario 0"
        panels.append((f"{label}: {outcome(metrics[0])}", trace))
    steps = max(len(trace) for _, trace in panels)
    dt = float(envs.config["sim"]["dt"])
    band = 22  # the label above each crane view
    frames = []
    for k in range(0, steps, every):
        views = []
        for title, trace in panels:
            i = min(k, len(trace) - 1)
            states = trace[: i + 1, 1:6]
            view = Image.fromarray(render_frame(envs.config, states[-1], target, states))
            view = view.resize((int(view.width * scale), int(view.height * scale)), Image.Resampling.LANCZOS)
            labelled = Image.new("RGB", (view.width, view.height + band), "white")
            labelled.paste(view, (0, band))
            ImageDraw.Draw(labelled).text((8, 5), f"{title}   t = {k * dt:.0f} s", fill=(0, 0, 0))
            views.append(labelled)
        height = sum(v.height for v in views)
        plot = curves(panels, dt, k, (int(0.8 * views[0].width), height))
        frame = Image.new("RGB", (views[0].width + plot.width, height), "white")
        for j, view in enumerate(views):
            frame.paste(view, (0, j * view.height))
        frame.paste(plot, (views[0].width, 0))
        frames.append(frame.quantize(colors=64))
    out.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(out, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0, optimize=True)
    print(f"Wrote {out}: {suite} scenario {seed}, {len(frames)} frames")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--policy", type=Path, default=POLICY, help="the agent's policy.json or run folder")
    parser.add_argument("--out", type=Path, default=OUT)
    parser.add_argument("--suite", default="initial_sway")
    parser.add_argument("--search", type=int, default=50, help="scenarios to search for one the agent settles and ZV does not")
    parser.add_argument("--every", type=int, default=10, help="a frame every this many control steps")
    parser.add_argument("--fps", type=int, default=5)
    parser.add_argument("--scale", type=float, default=0.6, help="the frames' size against render_frame's 800 x 400")
    args = parser.parse_args()
    for name in ("search", "every", "fps"):
        if getattr(args, name) < 1:
            parser.error(f"argument --{name}: {getattr(args, name)}; allowed: an integer >= 1")
    if not 0 < args.scale <= 1:
        parser.error(f"argument --scale: {args.scale}; allowed: a number in (0, 1]")
    render(args.policy, args.out, args.suite, args.search, args.every, args.fps, args.scale)


if __name__ == "__main__":
    main()
