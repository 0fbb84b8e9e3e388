"""The README's generated tables, from the files in ``results/``: the verdict and the performance.

- The verdict: ``results/evaluation/results.csv`` (``make demo``'s
  evaluation), judged by :mod:`agents.demo`'s own rule (:func:`~agents.demo.verdict`,
  :func:`~agents.demo.best_classical`, :class:`~agents.demo.Score`), so the
  table follows whichever controllers that rule counts.
- The performance: ``results/performance/raw_batch.csv`` (``make bench``'s
  raw Rust batch), with its date and machine.

Each table stands in the README between ``<!-- NAME -->`` and
``<!-- /NAME -->``; ``make demo`` refreshes them (:func:`refresh`) and
``tests/test_readme.py`` checks that the README's copy is what the files
give. Run ``python -m agents.readme`` to refresh by hand, ``--check`` to
only compare.
"""

from __future__ import annotations

import argparse
import csv
import math
import re
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np

from agents.demo import AGENT, Score, best_classical, verdict
from cranegym import evaluation

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
EVALUATION = ROOT / "results" / "evaluation" / "results.csv"
PERFORMANCE = ROOT / "results" / "performance" / "raw_batch.csv"
# How the report's controller names read in prose; others (time_optimal, ...) show as code.
NAMES = {"unshaped": "unshaped", "zv": "ZV", "zvd": "ZVD", "zvdd": "ZVDD", "ei": "EI", "ei2": "2-hump EI", "lqr": "LQR"}


def display(name: str) -> str:
    if name in NAMES:
        return NAMES[name]
    if name.endswith("_2mode") and name.removesuffix("_2mode") in NAMES:
        return f"two-mode {NAMES[name.removesuffix('_2mode')]}"
    return f"`{name}`"


def load_results(path: Path = EVALUATION) -> evaluation.Results:
    """The evaluation of ``results.csv`` as :class:`cranegym.evaluation.Results`.

    The file holds each metric's mean over the episodes, so each outcome has
    one row: the means, which is what :class:`agents.demo.Score` reads (the
    success rate's mean and the settled episodes' mean settle time, NaN
    where none settled).
    """
    results = evaluation.Results()
    with path.open(newline="") as file:
        for row in csv.DictReader(file):
            metrics = np.array([[float(row[name]) for name in evaluation.METRIC_NAMES]])
            results.outcomes.append(evaluation.Outcome(row["suite"], row["controller"], metrics, [], None, np.empty((0, 0))))
            results.episodes = int(row["episodes"])
    return results


def _score(score: Score) -> str:
    settle = "—" if math.isinf(score.settle) else f"{score.settle:.2f} s"
    return f"{100 * score.success:.1f} %, {settle}"


def verdict_table(results: evaluation.Results) -> str:
    """Per suite the agent, the best classical controller and who wins by the demo's rule, or the agent's reach; the counts under it."""
    lines = [
        f"Success rate and mean settle time on {results.episodes} held-out scenarios per suite:",
        "",
        "| suite | agent | best classical | verdict |",
        "|---|---|---|---|",
    ]
    standings = []
    for suite in results.suites:
        best = best_classical(results, suite)
        ours, theirs = Score.of(results, suite, AGENT), Score.of(results, suite, best)
        standing = ours.standing(theirs)
        if standing == "won":
            points = 100 * (ours.success - theirs.success)
            margin = f"{theirs.settle - ours.settle:.2f} s sooner" + (f", {points:+.1f} points" if abs(points) >= 0.05 else "")
            outcome = f"agent, {margin}"
        elif standing == "within":
            outcome = f"{display(best)}; agent within reach, {100 * (ours.settle / theirs.settle - 1):.1f} % slower"
        else:
            outcome = display(best)
        standings.append(standing)
        lines.append(f"| {suite} | {_score(ours)} | {display(best)} {_score(theirs)} | {outcome} |")
    _, won = verdict(results)
    within = standings.count("within")
    lines += ["", f"The agents win {won} of {len(results.suites)} suites and are within reach of {within} more."]
    return "\n".join(lines)


def performance_table(path: Path = PERFORMANCE, envs: int = 4096) -> str:
    """Env steps per second of the raw Rust batch at ``envs`` envs, per preset and thread count, with the date and machine."""
    with path.open(newline="") as file:
        rows = [row for row in csv.DictReader(file) if int(row["envs"]) == envs]
    if not rows:
        raise ValueError(f"{path}: no measurement at {envs} envs")
    threads = sorted({int(row["threads"]) for row in rows})
    presets = list(dict.fromkeys(row["preset"] for row in rows))
    rate = {(row["preset"], int(row["threads"])): float(row["steps_per_second"]) for row in rows}
    dates, machines = sorted({row["date"] for row in rows}), sorted({row["machine"] for row in rows})
    lines = [
        f"Env steps per second of the raw Rust batch, {envs} envs (`make bench`; {', '.join(dates)}, {'; '.join(machines)}):",
        "",
        "| config | " + " | ".join(f"{t} thread{'s' if t > 1 else ''}" for t in threads) + " |",
        "|---|" + "---:|" * len(threads),
    ]
    for preset in presets:
        cells = [f"{rate[preset, t] / 1e6:.2f} M" if (preset, t) in rate else "—" for t in threads]
        lines.append(f"| {preset} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


TABLES: dict[str, Callable[[], str]] = {
    "verdict": lambda: verdict_table(load_results()),
    "performance": performance_table,
}


def block(text: str, name: str) -> str:
    """The README's copy of table ``name`` (between its markers)."""
    match = re.search(rf"<!-- {name} -->\n(.*?)\n<!-- /{name} -->", text, flags=re.DOTALL)
    if match is None:
        raise ValueError(f"the README has no <!-- {name} --> ... <!-- /{name} --> block")
    return match.group(1)


def refresh(readme: Path = README) -> bool:
    """Rewrites the README's tables from ``results/``; returns whether any changed."""
    text = readme.read_text()
    new = text
    for name, make in TABLES.items():
        old = block(new, name)
        new = new.replace(f"<!-- {name} -->\n{old}\n<!-- /{name} -->", f"<!-- {name} -->\n{make()}\n<!-- /{name} -->")
    if new != text:
        readme.write_text(new)
    return new != text


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--check", action="store_true", help="only compare: exit 1 if the README's tables are not the results' files'")
    args = parser.parse_args()
    if args.check:
        stale = [name for name, make in TABLES.items() if block(README.read_text(), name) != make()]
        if stale:
            sys.exit(f"README.md: the {', '.join(stale)} table(s) differ from results/; run python -m agents.readme")
        return
    print("README.md: tables refreshed" if refresh() else "README.md: tables already current")


if __name__ == "__main__":
    main()
