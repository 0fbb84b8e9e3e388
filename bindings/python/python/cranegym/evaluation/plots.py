"""Plots of evaluation results (matplotlib, the ``plot`` extra; written as PNG)."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType
from typing import TYPE_CHECKING

import numpy as np

from cranegym._optional import require
from cranegym.evaluation.statistics import LIMIT
from cranegym.evaluation.statistics import excess_settle_times as excess

__all__ = ["COLUMN", "excess_settle_times", "sensitivity", "settle_times", "swing_vs_time", "write_all"]

if TYPE_CHECKING:
    from cranegym.evaluation.results import Results

COLUMN = {
    name: i
    for i, name in enumerate(["time", "slew", "trolley", "rope", "swing_radial", "swing_tangential", "position_error", "swing_amplitude"])
}


def _pyplot() -> ModuleType:
    matplotlib = require("matplotlib", "plotting")

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def swing_vs_time(results: Results, suite: str, path: Path) -> Path:
    """Swing amplitude and position error vs time of the suite's first scenario, one line per controller."""
    plt = _pyplot()
    fig, (top, bottom) = plt.subplots(2, 1, figsize=(10, 6.5), sharex=True)
    for outcome in results.outcomes:
        if outcome.suite != suite or outcome.trace is None:
            continue
        trace = outcome.trace[1:]
        t = trace[:, COLUMN["time"]]
        top.plot(t, np.degrees(trace[:, COLUMN["swing_amplitude"]]), lw=1.0, label=outcome.controller)
        bottom.plot(t, trace[:, COLUMN["position_error"]], lw=1.0, label=outcome.controller)
    top.set(ylabel="swing amplitude θ_eq [°]", title=f"{suite}: scenario 0")
    bottom.set(xlabel="time [s]", ylabel="payload distance to target [m]", yscale="log")
    top.legend(ncol=4, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def settle_times(results: Results, suite: str, path: Path) -> Path:
    """Distribution of settle times per controller, with the success rate."""
    outcomes = [o for o in results.outcomes if o.suite == suite]
    data = [o.column("settle_time")[np.isfinite(o.column("settle_time"))] for o in outcomes]
    labels = [f"{o.controller}\n{np.mean(o.column('success_rate')):.0%} settled" for o in outcomes]
    title = f"{suite}: settle-time distribution ({results.episodes} scenarios)"
    return _boxplot(data, labels, "settle time [s]", title, path)


def excess_settle_times(results: Results, suite: str, path: Path) -> Path:
    """Distribution of each controller's settle time in excess of ``time_optimal`` on the same scenarios."""
    data = {name: values[np.isfinite(values)] for name, values in excess(results, suite).items()}
    labels = [f"{name}\n{d.size} paired" for name, d in data.items()]
    title = f"{suite}: settle time in excess of {LIMIT} (same scenarios)"
    return _boxplot(list(data.values()), labels, f"settle time − {LIMIT}'s [s]", title, path, zero_line=True)


def _boxplot(data: list[np.ndarray], labels: list[str], ylabel: str, title: str, path: Path, zero_line: bool = False) -> Path:
    """One box per entry of ``data`` (an empty one drawn as NaN), labelled, written to ``path``."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(10, 4.5))
    ax.boxplot([d if d.size else [np.nan] for d in data], showfliers=True)
    ax.set_xticks(range(1, len(data) + 1), labels)
    if zero_line:
        ax.axhline(0.0, color="k", lw=0.8)
    ax.set(ylabel=ylabel, title=title)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def sensitivity(curves: dict[str, np.ndarray], path: Path) -> Path:
    """Residual swing against the rope-length error of the shaper design."""
    plt = _pyplot()
    fig, ax = plt.subplots(figsize=(8, 4.5))
    errors = 100.0 * curves["error"]
    for name, values in curves.items():
        if name != "error":
            ax.plot(errors, values, marker="o", ms=3, label=name)
    ax.set(
        xlabel="rope-length estimate error [%]",
        ylabel="mean residual swing [°]",
        yscale="log",
        title="Sensitivity to the rope-length estimate",
    )
    ax.legend(ncol=3, fontsize=8)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def write_all(results: Results, out: Path, curves: dict[str, np.ndarray] | None = None) -> list[Path]:
    """Every plot of a report into ``out``: per suite the swing of its first scenario (if a trace of it was
    recorded), the settle times and, with ``time_optimal``, their excess over it."""
    paths = []
    for suite in results.suites:
        if any(o.suite == suite and o.trace is not None for o in results.outcomes):
            paths.append(swing_vs_time(results, suite, out / f"swing_{suite}.png"))
        paths.append(settle_times(results, suite, out / f"settle_times_{suite}.png"))
        if excess(results, suite):
            paths.append(excess_settle_times(results, suite, out / f"settle_excess_{suite}.png"))
    if curves is not None:
        paths.append(sensitivity(curves, out / "sensitivity.png"))
    return paths
