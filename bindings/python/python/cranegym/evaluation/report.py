"""Reports of an evaluation: ``results.csv``, ``results.md`` and the plots."""

from __future__ import annotations

import csv
import math
from pathlib import Path

import numpy as np

from cranegym.evaluation.results import METRIC_NAMES, Results
from cranegym.evaluation.scenarios import suites
from cranegym.evaluation.statistics import LIMIT, bootstrap, excess_settle_times, summary

__all__ = ["UNITS", "markdown", "write_csv", "write_report", "write_tables"]


UNITS = {
    "success_rate": "",
    "settle_time": "s",
    "move_time": "s",
    "peak_swing_deg": "°",
    "residual_swing_deg": "°",
    "residual_swing_mm": "mm",
    "final_pos_error_m": "m",
    "ise": "m²·s",
    "effort": "s",
    "ctv": "",
}


def markdown(results: Results) -> str:
    """Markdown tables, one per suite: mean [95 % CI] of every metric per controller."""
    rows = summary(results)
    definitions = suites()
    lines = [f"Paired evaluation: {results.episodes} scenarios per suite, seed {results.seed}. Mean [95 % bootstrap CI].", ""]
    for suite in results.suites:
        lines += [f"### {suite}", "", definitions[suite]["description"], ""]
        header = ["controller", *[f"{n} [{UNITS[n]}]" if UNITS[n] else n for n in METRIC_NAMES]]
        lines += ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
        for row in (r for r in rows if r["suite"] == suite):
            cells = [row["controller"]]
            for name in METRIC_NAMES:
                mean, low, high = row[name], row[f"{name}_ci_low"], row[f"{name}_ci_high"]
                cells.append("—" if math.isnan(mean) else f"{_fmt(mean)} [{_fmt(low)}, {_fmt(high)}]")
            lines.append("| " + " | ".join(cells) + " |")
        lines.append("")
        lines += _excess_table(results, suite)
        lines += _reports_table(results, suite)
    return "\n".join(lines)


def _reports_table(results: Results, suite: str) -> list[str]:
    """The markdown lines of what the suite's planners and MPC reported: their time per plan and per decision, solves and fallbacks."""
    reported = [o for o in results.outcomes if o.suite == suite and o.reports]
    if not reported:
        return []
    lines = [
        "What the planners and the MPC reported, on one core each (fallbacks by cause):",
        "",
        "| controller | plan per scenario, mean [ms] | decision, mean [ms] | slowest decision [ms] | solves per scenario | fallbacks |",
        "|---|---|---|---|---|---|",
    ]
    for outcome in reported:
        r = outcome.reports
        decisions = float(np.sum(r["decisions"]))
        causes: dict[str, int] = {}
        for cause, count in zip(r["fallback"], r["fallbacks"], strict=True):
            if cause is not None:
                causes[cause] = causes.get(cause, 0) + max(int(count), 1)
        fallbacks = ", ".join(f"{cause} {count}" for cause, count in sorted(causes.items())) or "none"
        decision = f"{1e3 * np.sum(r['decision_seconds']) / decisions:.3f}" if decisions else "—"
        slowest = f"{1e3 * np.max(r['slowest_decision']):.2f}" if decisions else "—"
        plan = 1e3 * np.mean(r["seconds"])
        lines.append(f"| {outcome.controller} | {plan:.1f} | {decision} | {slowest} | {np.mean(r['solves']):.1f} | {fallbacks} |")
    return [*lines, ""]


def _excess_table(results: Results, suite: str) -> list[str]:
    """The markdown lines of a suite's excess over ``time_optimal``: mean [95 % CI], median and range over the scenarios both settled."""
    excess = excess_settle_times(results, suite)
    if not excess:
        return []
    lines = [
        f"Settle time in excess of `{LIMIT}` on the same scenarios (where both settled) [s]:",
        "",
        "| controller | scenarios | mean [95 % CI] | median | min | max |",
        "|---|---|---|---|---|---|",
    ]
    for name, values in excess.items():
        finite = values[np.isfinite(values)]
        if finite.size == 0:
            lines.append(f"| {name} | 0 | — | — | — | — |")
            continue
        mean, low, high = bootstrap(finite)
        spread = [_fmt(float(v)) for v in (np.median(finite), finite.min(), finite.max())]
        lines.append(f"| {name} | {finite.size} | {_fmt(mean)} [{_fmt(low)}, {_fmt(high)}] | " + " | ".join(spread) + " |")
    return [*lines, ""]


def _fmt(value: float) -> str:
    if value == 0 or 0.01 <= abs(value) < 1000:
        return f"{value:.3g}" if abs(value) < 10 else f"{value:.1f}"
    return f"{value:.2e}"


def write_csv(results: Results, path: Path) -> None:
    """``results.csv``: one row per suite and controller, one column per metric mean (and CI bounds)."""
    rows = summary(results)
    columns = ["suite", "controller", "episodes", *METRIC_NAMES, *[f"{n}_ci_{b}" for n in METRIC_NAMES for b in ("low", "high")]]
    with path.open("w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=columns)
        writer.writeheader()
        writer.writerows(rows)


def write_tables(results: Results, out: Path) -> list[Path]:
    """Writes ``results.csv`` and ``results.md`` into ``out`` (core install); returns the paths."""
    out.mkdir(parents=True, exist_ok=True)
    write_csv(results, out / "results.csv")
    (out / "results.md").write_text(markdown(results))
    return [out / "results.csv", out / "results.md"]


def write_report(results: Results, out: Path, sensitivity_curves: dict[str, np.ndarray] | None = None) -> list[Path]:
    """Writes the tables (:func:`write_tables`) and the plots (the ``plot`` extra) into ``out``; returns the paths."""
    from cranegym.evaluation import plots

    return write_tables(results, out) + plots.write_all(results, out, sensitivity_curves)
