"""The Rust planner against its SciPy oracle on many scenarios (``make bench-oracle``).

Plans the first ``--episodes`` scenarios of ``nominal`` (and, with
``--robust-episodes``, of ``length_error`` robustly) with the Rust planner
and with the SciPy oracle (``agents/bench/scipy_time_optimal.py``), runs
both plans on the nonlinear crane, and prints how the horizons differ and
where each settled, with the time per plan of each. ``make test`` checks a
sample of 20 scenarios (``tests/test_time_optimal.py``); this is the long
run, written to ``results/benchmark/oracle.md`` with the date and the
machine.

Usage: ``python -m agents.bench.oracle [--episodes 200] [--robust-episodes 0] [--seed 0]``.
"""

from __future__ import annotations

import argparse
import datetime
import time
from pathlib import Path

import numpy as np

from agents.bench import scipy_time_optimal as oracle
from agents.bench.raw import ROOT, machine, write_report
from cranegym import load_config
from cranegym.evaluation import METRIC_NAMES, Evaluation, suite_definition

__all__ = ["compare", "main"]


def compare(suite: str, episodes: int, seed: int, robust: bool) -> list[str]:
    """The markdown lines of one suite's comparison."""
    overrides = suite_definition(suite).get("overrides") or {}
    scipy_run = Evaluation("polar_crane", episodes, seed, None, 0, overrides)
    start = time.perf_counter()
    plan = oracle.plan_scenarios(load_config("polar_crane", overrides), scipy_run.scenarios(), scipy_run.plan_inputs(), robust=robust)
    scipy_seconds = time.perf_counter() - start
    scipy_run.run_playback(plan.tables)
    rust_run = Evaluation("polar_crane", episodes, seed, 1, 0, overrides)
    rust_run.run_time_optimal(robust)
    reports = rust_run.reports()
    difference = reports["horizon"] - plan.horizons
    values, counts = np.unique(difference, return_counts=True)
    success = METRIC_NAMES.index("success_rate")
    rust_success, scipy_success = rust_run.metrics()[0][:, success], scipy_run.metrics()[0][:, success]
    name = "time_optimal_robust" if robust else "time_optimal"
    return [
        f"### {name} on {suite}, {episodes} scenarios from seed {seed}",
        "",
        "Rust horizon less SciPy's [control periods]: " + ", ".join(f"{int(v):+d}: {c}" for v, c in zip(values, counts, strict=True)),
        "",
        f"- within one period: {np.mean(np.abs(difference) <= 1):.1%}; largest difference {int(np.abs(difference).max())}",
        f"- settled: Rust {rust_success.mean():.1%}, SciPy {scipy_success.mean():.1%}; "
        f"Rust where SciPy settled: {rust_success[scipy_success > 0].mean():.1%}",
        f"- time per plan: Rust {1e3 * np.mean(reports['seconds']):.1f} ms, SciPy {scipy_seconds / episodes:.2f} s",
        "",
    ]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--episodes", type=int, default=200, help="nominal scenarios")
    parser.add_argument("--robust-episodes", type=int, default=0, help="length_error scenarios planned robustly (SciPy: about 10 s each)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "benchmark" / "oracle.md")
    args = parser.parse_args()
    today = datetime.date.today().isoformat()
    lines = ["# The Rust planner against the SciPy oracle", "", f"`make bench-oracle`, {today}, on {machine()}.", ""]
    lines += compare("nominal", args.episodes, args.seed, robust=False)
    if args.robust_episodes:
        lines += compare("length_error", args.robust_episodes, args.seed, robust=True)
    text = "\n".join(lines)
    print(text)
    write_report(args.out, text)


if __name__ == "__main__":
    main()
