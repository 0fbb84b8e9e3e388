"""End-to-end training throughput of a preset against its earlier batching, side by side (``make bench-train``).

Trains the ``ppo`` preset (or ``--preset``) as ``agents.train`` does —
rollouts, PPO updates, the periodic selection and checkpoints — for
``--timesteps`` agent steps, in alternating runs with the same preset
under ``BASELINE``: the batching the ``ppo`` preset had before (128 envs
of 128 steps a rollout, minibatches of 2048 at a learning rate of 3e-4,
one torch thread). Both learn from the same 16 384 decisions an update
with the same reward, network and schedules, so the ratio is what the
minibatches and the threads buy. The medians of the runs are printed as agent steps per second
with their ratio to the baseline's, and written to
``results/benchmark/training.md`` with the date and the machine. The
machine is shared and noisy: read the ratios.

Usage: ``python -m agents.bench.training [--preset ppo] [--timesteps 2000000] [--repeats 2]``.
"""

from __future__ import annotations

import argparse
import datetime
import statistics
import tempfile
from pathlib import Path
from typing import Any

from agents.bench.raw import ROOT, machine, report, write_report
from agents.train import load_preset, train

__all__ = ["BASELINE", "baseline", "main", "steps_per_second"]

# The ppo preset's batching before its minibatches grew: top-level keys and hyperparameters.
BASELINE: dict[str, Any] = {
    "num_envs": 128,
    "torch_threads": 1,
    "hyperparameters": {"n_steps": 128, "batch_size": 2048, "learning_rate": 3.0e-4},
}


def baseline(preset: dict[str, Any]) -> dict[str, Any]:
    """``preset`` with the batching of ``BASELINE`` and everything else its own."""
    hyper = {**preset["hyperparameters"], **BASELINE["hyperparameters"]}
    return {**preset, "num_envs": BASELINE["num_envs"], "torch_threads": BASELINE["torch_threads"], "hyperparameters": hyper}


def steps_per_second(preset: dict[str, Any], timesteps: int) -> float:
    """Agent steps per second of one training run of ``preset`` for ``timesteps`` steps, selection and checkpoints included."""
    with tempfile.TemporaryDirectory(prefix="cranegym-bench-train-") as folder:
        result = train(preset, Path(folder) / "run", timesteps, progress=False)
    return result["timesteps"] / result["seconds"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--preset", default="ppo", help="training preset name or .toml path")
    parser.add_argument("--timesteps", type=int, default=2_000_000, help="agent steps per run")
    parser.add_argument("--repeats", type=int, default=2, help="alternating runs per configuration")
    parser.add_argument("--out", type=Path, default=ROOT / "results" / "benchmark" / "training.md")
    args = parser.parse_args()
    preset = load_preset(args.preset)
    configs = {"baseline": baseline(preset), preset["name"]: preset}
    rates: dict[str, list[float]] = {name: [] for name in configs}
    for _ in range(args.repeats):
        for name, config in configs.items():
            rates[name].append(steps_per_second(config, args.timesteps))
            print(f"{name}: {rates[name][-1]:,.0f} steps/s", flush=True)
    medians = {name: statistics.median(values) for name, values in rates.items()}
    reference = medians["baseline"]

    def batching(config: dict[str, Any]) -> str:
        hyper = config["hyperparameters"]
        return (
            f"{config['num_envs']} envs × {hyper['n_steps']} steps, minibatches of {hyper['batch_size']} "
            f"at {hyper['learning_rate']:g}, {config.get('torch_threads', 1)} torch thread(s)"
        )

    text = report(
        "Training throughput",
        f"`make bench-train`, {datetime.date.today().isoformat()}, on {machine()}; the `{args.preset}` preset trained for "
        f"{args.timesteps:,} agent steps a run (selection and checkpoints included), medians of {args.repeats} "
        "alternating runs.",
        ["configuration", "batching", "agent steps/s", "ratio to the baseline"],
        [[name, batching(configs[name]), f"{rate:,.0f}", f"{rate / reference:.2f}"] for name, rate in medians.items()],
        text_columns=2,
    )
    print(text)
    write_report(args.out, text)


if __name__ == "__main__":
    main()
