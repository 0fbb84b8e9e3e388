"""What a residual base costs a training step, side by side in one run (``make bench-base``).

A training batch of residual envs on a suite's scenarios, stepped as the
default agents train (a decision every 5 control periods, random small
corrections, episodes reset as they end), under three bases in
alternating runs:

- ``operator``: the ZV-shaped operator the default agents correct;
- ``time_optimal``: the minimum-time plan, planned at every reset;
- ``time_optimal`` with a plan pool (``task.residual.plan_pool``), warmed
  first so that every scenario of the pool is planned: the steady cost of
  a pooled training.

The medians of the runs are printed as decisions per second with their
ratio to the operator's, and written to ``results/benchmark/residual_base.md``
with the date and the machine. The machine is shared and noisy: read the
ratios.

Usage: ``python -m agents.bench.residual_base [--suite nominal] [--envs 64] [--seconds 4] [--repeats 3]``.
"""

from __future__ import annotations

import argparse
import datetime
import statistics
import time
from pathlib import Path
from typing import Any

import numpy as np

from agents.bench.raw import ROOT, machine, report, write_report
from cranegym import CraneVecEnv, merge_overrides
from cranegym.evaluation.scenarios import suite_definition

__all__ = ["BASES", "decisions_per_second", "main"]

# The bases and their residual settings (training's: a decision every 5 periods).
BASES: dict[str, dict[str, Any]] = {
    "operator (ZV)": {"base": "operator"},
    "time_optimal, planned every reset": {"base": "time_optimal"},
    "time_optimal, pool (warm)": {"base": "time_optimal", "plan_pool": 64},
}


def batch(suite: str, envs: int, residual: dict[str, Any]) -> CraneVecEnv:
    """``envs`` residual envs of the suite under ``residual``, on one thread per 32 envs as training runs them."""
    definition = suite_definition(suite)
    task = {"task": {"action_mode": "residual", "action_repeat": 5, "residual": residual}}
    return CraneVecEnv(envs, config=definition["config"], seed=0, **merge_overrides(definition.get("overrides") or {}, task))


def decisions_per_second(venv: CraneVecEnv, seconds: float, rng: np.random.Generator) -> float:
    """Steps ``venv`` with corrections of 0.05 standard deviation for ``seconds``; decisions (env steps) per second."""
    shape = (venv.num_envs, *venv.action_space.shape)
    steps, start = 0, time.perf_counter()
    while (elapsed := time.perf_counter() - start) < seconds:
        venv.step(np.clip(0.05 * rng.standard_normal(shape), -1, 1).astype(np.float32))
        steps += venv.num_envs
    return steps / elapsed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--suite", default="nominal", help="the suite whose scenarios the batch draws")
    parser.add_argument("--envs", type=int, default=64, help="envs in the batch")
    parser.add_argument("--seconds", type=float, default=4.0, help="seconds per run")
    parser.add_argument("--repeats", type=int, default=3, help="alternating runs per base")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "benchmark" / "residual_base.md")
    args = parser.parse_args()
    rng = np.random.default_rng(0)
    venvs = {name: batch(args.suite, args.envs, residual) for name, residual in BASES.items()}
    for venv in venvs.values():
        venv.reset()
    # Warm the pool: step until every one of its scenarios has been drawn
    # (a pool of 64 is drawn whole within a few hundred resets).
    decisions_per_second(venvs["time_optimal, pool (warm)"], 2 * args.seconds, rng)
    rates: dict[str, list[float]] = {name: [] for name in venvs}
    for _ in range(args.repeats):
        for name, venv in venvs.items():
            rates[name].append(decisions_per_second(venv, args.seconds, rng))
    medians = {name: statistics.median(values) for name, values in rates.items()}
    reference = medians["operator (ZV)"]
    text = report(
        "Residual bases: cost per training step",
        f"`make bench-base`, {datetime.date.today().isoformat()}, on {machine()}; {args.envs} residual envs of the "
        f"`{args.suite}` suite, a decision every 5 control periods, corrections of 0.05 standard deviation, "
        f"medians of {args.repeats} alternating runs of {args.seconds:g} s.",
        ["base", "decisions/s", "ratio to the operator"],
        [[name, f"{rate:,.0f}", f"{rate / reference:.3f}"] for name, rate in medians.items()],
    )
    print(text)
    write_report(args.out, text)


if __name__ == "__main__":
    main()
