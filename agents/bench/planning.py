"""Per-call times of the planners and the MPC on every suite, on 2 cores (``make bench-plan``).

For each suite, ``env/examples/control_timing.rs`` plans the scenarios with
``time_optimal`` and ``time_optimal_robust`` and runs the MPC through them,
half of them on each of two threads (as the evaluation runs them), and
times every plan and every MPC decision. The table gives the mean, median
and p99 per call beside the budgets (``docs/planning.md``, "How fast"),
and is written to ``results/benchmark/planning.md`` with the date and the
machine. The machine is shared and noisy: the means over many calls are
what the budgets are on.

Usage: ``python -m agents.bench.planning [--scenarios 100] [--seed 5000] [--suites ...]``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
from pathlib import Path

import numpy as np

from agents.bench.__main__ import toml_text
from agents.bench.raw import ROOT, machine, write_report
from cranegym.evaluation.scenarios import suite_definition, suites

__all__ = ["BUDGETS", "main", "timings"]

BINARY = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release" / "examples" / "control_timing"
# The budgets on the mean per call [ms] (the demo pays the sum), and the MPC's on its p99.
BUDGETS = {"time_optimal": 20.0, "time_optimal_robust": 60.0, "mpc_decision": 0.2}
P99_BUDGET = {"mpc_decision": 2.0}
COLUMNS = {
    "time_optimal": "time_optimal plan",
    "time_optimal_robust": "time_optimal_robust plan",
    "mpc_plan": "mpc plan (reset)",
    "mpc_decision": "mpc decision",
}


def timings(suite: str, scenarios: int, seed: int) -> dict[str, np.ndarray]:
    """Each call's time [ms] on the suite's first ``scenarios`` scenarios from ``seed``, by kind of call."""
    definition = suite_definition(suite)
    command = [str(BINARY), definition["config"], str(scenarios), str(seed)]
    if definition.get("overrides"):
        command.append(toml_text(definition["overrides"]))
    out = subprocess.run(command, check=True, capture_output=True, text=True).stdout
    return {kind: 1e3 * np.asarray(values) for kind, values in json.loads(out).items()}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--scenarios", type=int, default=100, help="scenarios per suite")
    parser.add_argument("--seed", type=int, default=5000, help="the first scenario's seed")
    parser.add_argument("--suites", nargs="+", default=list(suites()), help="suites (default: all nine)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "benchmark" / "planning.md")
    args = parser.parse_args()
    subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "cranegym-env", "--example", "control_timing"], check=True, cwd=ROOT)
    lines = [
        "# Planners and MPC: time per call",
        "",
        f"`make bench-plan`, {datetime.date.today().isoformat()}, on {machine()}; {args.scenarios} scenarios per suite from seed "
        f"{args.seed}, half on each of two threads. Per call, in ms: mean / median / p99.",
        "",
        "| suite | " + " | ".join(COLUMNS.values()) + " |",
        "|---|" + "---|" * len(COLUMNS),
    ]
    everything: dict[str, list[np.ndarray]] = {kind: [] for kind in COLUMNS}
    for suite in args.suites:
        measured = timings(suite, args.scenarios, args.seed)
        cells = []
        for kind in COLUMNS:
            values = measured[kind]
            everything[kind].append(values)
            cells.append(f"{values.mean():.3g} / {np.median(values):.3g} / {np.percentile(values, 99):.3g}")
        lines.append(f"| {suite} | " + " | ".join(cells) + " |")
        print(lines[-1], flush=True)
    lines += ["", 'Over every suite, against the budgets (`docs/planning.md`, "How fast"):', ""]
    lines += ["| call | mean | median | p99 | budget |", "|---|---|---|---|---|"]
    for kind, label in COLUMNS.items():
        values = np.concatenate(everything[kind])
        limits = [f"mean ≤ {BUDGETS[kind]:g}"] if kind in BUDGETS else []
        limits += [f"p99 ≤ {P99_BUDGET[kind]:g}"] if kind in P99_BUDGET else []
        budget = ", ".join(limits) or "—"
        lines.append(f"| {label} | {values.mean():.3g} | {np.median(values):.3g} | {np.percentile(values, 99):.3g} | {budget} |")
    text = "\n".join(lines) + "\n"
    print("\n".join(lines[-len(COLUMNS) - 4 :]))
    print()
    write_report(args.out, text)


if __name__ == "__main__":
    main()
