"""RGB frames of the crane: a top view of rail, bridge, trolley and payload,
and a side view of rope and swing (needs matplotlib, the ``plot`` extra)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from cranegym._optional import available, require

__all__ = ["RENDER_MODES", "check_render_mode", "render_frame"]

WIDTH, HEIGHT, DPI = 800, 400, 100
# The render modes the envs advertise: ``rgb_array`` only where it can work,
# so that gymnasium's checkers do not render on a core install.
RENDER_MODES: list[str] = ["rgb_array"] if available("matplotlib") else []


def check_render_mode(render_mode: str | None) -> str | None:
    """``render_mode`` if it is ``None`` or one of :data:`RENDER_MODES`; else a
    ``ValueError`` naming the value, the modes and, for ``rgb_array`` on a
    core install, the extra."""
    if render_mode is None or render_mode in RENDER_MODES:
        return render_mode
    hint = "; rgb_array needs matplotlib: pip install 'cranegym[plot]'" if render_mode == "rgb_array" else ""
    raise ValueError(f"render_mode: expected None or one of {RENDER_MODES}, got {render_mode!r}{hint}")


def _payload_xy(state: np.ndarray) -> tuple[float, float, float]:
    """Payload position in the building frame (x, y) and height z [m]."""
    phi, r, l, a, b = state[:5]
    x_b, y_b, z = r + l * np.sin(a) * np.cos(b), l * np.sin(b), -l * np.cos(a) * np.cos(b)
    c, s = np.cos(phi), np.sin(phi)
    return c * x_b - s * y_b, s * x_b + c * y_b, z


def render_frame(
    config: dict[str, Any],
    state: np.ndarray,
    target: np.ndarray,
    trace: Sequence[np.ndarray] | np.ndarray = (),
) -> np.ndarray:
    """One ``(400, 800, 3)`` uint8 frame for ``state`` (``(φ, r, l, α, β, ...)``)."""
    require("matplotlib", "rendering (render_mode='rgb_array')")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    crane = config["crane"]
    radius = crane["rail_radius"]
    phi, r, l, alpha, beta = (float(v) for v in state[:5])
    fig = Figure(figsize=(WIDTH / DPI, HEIGHT / DPI), dpi=DPI)
    canvas = FigureCanvasAgg(fig)
    top, side = fig.add_subplot(1, 2, 1), fig.add_subplot(1, 2, 2)

    # Top view, building frame.
    angles = np.linspace(0.0, 2.0 * np.pi, 200)
    top.plot(radius * np.cos(angles), radius * np.sin(angles), color="0.6", lw=1)
    ends = np.array([-radius, radius])
    top.plot(ends * np.cos(phi), ends * np.sin(phi), color="tab:blue", lw=4, solid_capstyle="butt")
    top.plot([r * np.cos(phi)], [r * np.sin(phi)], "s", color="tab:orange", ms=9)
    if len(trace) > 1:
        path = np.array([_payload_xy(s)[:2] for s in trace])
        top.plot(path[:, 0], path[:, 1], color="tab:green", lw=0.8, alpha=0.7)
    px, py, _ = _payload_xy(state)
    top.plot([px], [py], "o", color="tab:red", ms=7)
    t_phi, t_r = float(target[0]), float(target[1])
    top.plot([t_r * np.cos(t_phi)], [t_r * np.sin(t_phi)], "x", color="k", ms=10, mew=2)
    top.set_xlim(-1.1 * radius, 1.1 * radius)
    top.set_ylim(-1.1 * radius, 1.1 * radius)
    top.set_aspect("equal")
    top.set_title(f"top view  φ = {np.degrees(phi):.1f}°  r = {r:.2f} m", fontsize=9)

    # Side view along the bridge: radial position vs height; the tangential
    # offset is drawn as a second, lighter rope.
    side.axhline(0.0, color="tab:blue", lw=4)
    x_payload = r + l * np.sin(alpha) * np.cos(beta)
    z_payload = -l * np.cos(alpha) * np.cos(beta)
    side.plot([r, x_payload], [0.0, z_payload], color="k", lw=1.2)
    side.plot([x_payload], [z_payload], "o", color="tab:red", ms=9)
    side.plot([r], [0.0], "s", color="tab:orange", ms=9)
    side.plot([t_r], [-float(target[2])], "x", color="k", ms=10, mew=2)
    side.set_xlim(crane["trolley_min"] - 2.0, crane["trolley_max"] + 2.0)
    side.set_ylim(-crane["rope_max"] - 2.0, 2.0)
    side.set_title(f"side view  α = {np.degrees(alpha):.2f}°  β = {np.degrees(beta):.2f}°  l = {l:.1f} m", fontsize=9)
    fig.tight_layout()
    canvas.draw()
    frame = np.asarray(canvas.buffer_rgba())[..., :3].copy()
    return frame
