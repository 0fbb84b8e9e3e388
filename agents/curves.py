"""Learning curves over training seeds, and the training throughput of each preset.

Trains every preset with every seed (``runs/curves/<preset>/seed<k>/``) and
writes into ``--out`` (default ``results/training/``):

- ``curves_<preset>.png``: success rate and mean settle time of the
  periodic selection (native paired evaluation on held-out scenarios)
  against steps and against wall time, the mean over the seeds with their
  range;
- ``summary.md`` and ``summary.csv``: per preset and seed, end-to-end
  throughput (env steps/s), wall time to 99 % success on the held-out
  nominal scenarios, and the kept policy's selection scores; then the mean
  and range over the seeds.

``--baseline`` adds the training setup of the first release (16 envs,
4096 steps per update, 20 epochs over minibatches of 256) on the same
preset, with the first seed, measured in the same run, for the throughput
comparison.

Run: ``python -m agents.curves [--presets polar_residual ...] [--seeds 0 1 2] [--timesteps N] [--baseline ppo]``.
"""

from __future__ import annotations

import argparse
import copy
import csv
import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from agents import train
from agents.atomic import replace_file, write_csv, write_text

ROOT = Path(__file__).resolve().parents[1]
TARGET_SUCCESS = 0.99
# The first release's PPO setup: few envs, long rollouts, many epochs.
FIRST_RELEASE = {"num_envs": 16, "hyperparameters": {"n_steps": 256, "batch_size": 256, "n_epochs": 20}}


def first_release(preset: dict[str, Any]) -> dict[str, Any]:
    """``preset`` with the first release's batching (and otherwise unchanged)."""
    old = copy.deepcopy(preset)
    old["name"] = f"{preset['name']} (first release's batching)"
    old["num_envs"] = FIRST_RELEASE["num_envs"]
    old["hyperparameters"].update(FIRST_RELEASE["hyperparameters"])
    return old


def time_to_success(rows: list[dict[str, Any]], suite: str) -> tuple[float, float]:
    """Steps and wall time [s] of the first selection with ``TARGET_SUCCESS`` on ``suite`` (NaN: never)."""
    for row in rows:
        if row[f"{suite}_success_rate"] >= TARGET_SUCCESS:
            return float(row["timesteps"]), float(row["seconds"])
    return math.nan, math.nan


def summarize(label: str, suite: str, seed: int, rows: list[dict[str, Any]]) -> dict[str, Any]:
    """One run's figures from its selection rows (the last row is the end of training)."""
    steps, seconds = time_to_success(rows, suite)
    kept = [r for r in rows if r["kept"]][-1]  # the last improvement is the policy the run keeps
    summary: dict[str, Any] = {
        "preset": label,
        "suite": suite,
        "seed": seed,
        "steps": int(rows[-1]["timesteps"]),
        "seconds": float(rows[-1]["seconds"]),
        "steps_per_second": int(rows[-1]["timesteps"]) / float(rows[-1]["seconds"]),
        "steps_to_99": steps,
        "seconds_to_99": seconds,
        "seconds_to_kept": float(kept["seconds"]),
        "start_success_rate": float(rows[0][f"{suite}_success_rate"]),
        "start_settle_time": float(rows[0][f"{suite}_settle_time"]),
    }
    summary["kept_success_rate"], summary["kept_settle_time"] = kept[f"{suite}_success_rate"], kept[f"{suite}_settle_time"]
    return summary


def read_selection(path: Path) -> list[dict[str, Any]]:
    """A run's ``selection.csv`` as rows of numbers (``kept`` as a bool)."""
    with path.open() as f:
        return [{k: v == "True" if k == "kept" else float(v) for k, v in row.items()} for row in csv.DictReader(f)]


def plot(label: str, suite: str, runs: list[list[dict[str, Any]]], path: Path) -> Path:
    """Success rate and settle time on the preset's first selection suite against steps and wall time: mean and range over seeds."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 2, figsize=(11, 6.5), sharey="row")
    n = min(len(r) for r in runs)
    for column, (x_key, x_label) in enumerate((("timesteps", "agent steps"), ("seconds", "wall time [s]"))):
        x = np.mean([[row[x_key] for row in r[:n]] for r in runs], axis=0)
        for row_index, (metric, y_label) in enumerate(
            ((f"{suite}_success_rate", "success rate"), (f"{suite}_settle_time", "mean settle time [s]"))
        ):
            y = np.array([[row[metric] for row in r[:n]] for r in runs], dtype=float)
            with warnings.catch_warnings():  # a selection no seed settled has no settle time: a gap in the curve
                warnings.simplefilter("ignore", RuntimeWarning)
                mean, low, high = np.nanmean(y, axis=0), np.nanmin(y, axis=0), np.nanmax(y, axis=0)
            ax = axes[row_index, column]
            line = ax.plot(x, mean, marker="o", ms=3, label=f"mean of {len(runs)} seeds")[0]
            ax.fill_between(x, low, high, color=line.get_color(), alpha=0.25, label="range")
            ax.set(xlabel=x_label, ylabel=y_label)
    axes[0, 0].legend(fontsize=8)
    fig.suptitle(f"{label}: held-out {suite} scenarios of the selection during training (step 0 = the untrained policy)")
    fig.tight_layout()
    replace_file(path, lambda temporary: fig.savefig(temporary, dpi=110))
    plt.close(fig)
    return path


def markdown(rows: list[dict[str, Any]]) -> str:
    def fmt(value: Any, digits: int = 1) -> str:
        return (
            "not reached"
            if isinstance(value, float) and math.isnan(value)
            else f"{value:.{digits}f}"
            if isinstance(value, float)
            else str(value)
        )

    lines = [
        "| preset | suite | seed | steps | wall time [s] | steps/s | wall time to 99 % success [s] "
        "| at step 0: success / settle [s] | kept: success / settle [s] | wall time to the kept policy [s] |",
        "|---|---|---:|---:|---:|---:|---:|---:|---:|---:|",
    ]
    for r in rows:
        lines.append(
            f"| {r['preset']} | {r['suite']} | {r['seed']} | {r['steps']} | {fmt(r['seconds'], 0)} | {fmt(r['steps_per_second'], 0)} | "
            f"{fmt(r['seconds_to_99'], 0)} | {fmt(r['start_success_rate'], 3)} / {fmt(r['start_settle_time'], 2)} | "
            f"{fmt(r['kept_success_rate'], 3)} / {fmt(r['kept_settle_time'], 2)} | {fmt(r['seconds_to_kept'], 0)} |"
        )
    lines += [
        "",
        "| preset | seeds | steps/s mean [min, max] | wall time to 99 % success, mean [min, max] (seeds reaching it) "
        "| kept settle time [s], mean [min, max] |",
        "|---|---:|---|---|---|",
    ]
    for label in dict.fromkeys(r["preset"] for r in rows):
        group = [r for r in rows if r["preset"] == label]
        rate = np.array([r["steps_per_second"] for r in group])
        reached = np.array([r["seconds_to_99"] for r in group if not math.isnan(r["seconds_to_99"])])
        to_99 = (
            f"{reached.mean():.0f} [{reached.min():.0f}, {reached.max():.0f}] ({len(reached)}/{len(group)})"
            if reached.size
            else f"not reached (0/{len(group)})"
        )
        settle = np.array([r["kept_settle_time"] for r in group])
        lines.append(
            f"| {label} | {len(group)} | {rate.mean():.0f} [{rate.min():.0f}, {rate.max():.0f}] | {to_99} "
            f"| {settle.mean():.2f} [{settle.min():.2f}, {settle.max():.2f}] |"
        )
    return "\n".join(lines) + "\n"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--presets", nargs="+", default=["polar_residual", "ppo", "tower_residual"])
    parser.add_argument("--seeds", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--timesteps", type=int, default=None, help="steps per run (default: each preset's)")
    parser.add_argument("--baseline", default=None, help="also train this preset with the first release's batching")
    parser.add_argument("--baseline-timesteps", type=int, default=None, help="steps of the baseline runs (default: --timesteps)")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "training")
    parser.add_argument(
        "--report-only", action="store_true", help="write the report from the run folders of an earlier call, without training"
    )
    args = parser.parse_args()
    args.out.mkdir(parents=True, exist_ok=True)

    jobs = [(name, train.load_preset(name), args.timesteps, args.seeds) for name in args.presets]
    if args.baseline:
        # One seed: the baseline is there for its throughput.
        jobs.append(
            ("first_release", first_release(train.load_preset(args.baseline)), args.baseline_timesteps or args.timesteps, args.seeds[:1])
        )
    rows: list[dict[str, Any]] = []
    curves: dict[tuple[str, str], list[Any]] = {}
    for name, preset, timesteps, seeds in jobs:
        for seed in seeds:
            run = ROOT / "runs" / "curves" / name / f"seed{seed}"
            if not args.report_only:
                train.train(preset, run, timesteps, progress=False, seed=seed)
            selection = read_selection(run / "selection.csv")
            suite = preset["selection"]["suites"][0]
            rows.append(summarize(preset["name"], suite, seed, selection))
            curves.setdefault((preset["name"], suite), []).append(selection)
            print(markdown(rows[-1:]).splitlines()[2], flush=True)
    write_csv(args.out / "summary.csv", rows)
    write_text(args.out / "summary.md", markdown(rows))
    paths = [
        plot(label, suite, runs, args.out / f"curves_{label.split()[0]}{'_first_release' if '(' in label else ''}.png")
        for (label, suite), runs in curves.items()
    ]
    print(markdown(rows))
    print(f"Wrote {args.out}/summary.md, summary.csv, " + ", ".join(p.name for p in paths))


if __name__ == "__main__":
    main()
