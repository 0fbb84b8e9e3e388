"""Env-steps per second, side by side in one run (``make bench``).

First the raw Rust batch of the models side by side
(``env/examples/throughput.rs``): ``polar_crane`` (force drives),
``polar_crane_kinematic``, both with the hook option (a 10 t hook block on
4 m of rigging, ``HOOK``), and the ``hook`` suite's
config as the evaluation runs it (``polar_crane`` with the suite's hook
block, rigging and payload ranges), in alternating runs whose medians are
printed with their ratios: the force preset's and the kinematic hook
option's to the kinematic single pendulum, ``polar_crane``'s with the hook
option and the hook suite's to ``polar_crane``. The hook
model takes the RK4 substeps its fast swing needs at each step's rope
(``docs/model.md``, "Hook block and rigging").
Then, per preset, rows: batch sizes 1, 16, 256, 1024, 4096 and 1 or 2 threads. Columns: the raw
Rust batch (``env/examples/throughput.rs``: the loop in Rust, no Python),
``CraneVecEnv`` (SB3) and ``CraneVectorEnv`` (gymnasium) through Python, the
numpy-vectorized implementation of the same model and task
(``agents/bench/numpy_crane.py``), and gymnasium's ``CartPoleVectorEnv``
(numpy, a far simpler model) for scale. The machine is shared and noisy:
read the ratios.

Usage: ``python -m agents.bench [--sizes 1 16 ...] [--seconds 0.5] [--raw-only]``.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from typing import Any

import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

import cranegym
from agents.bench.numpy_crane import NumpyCraneBatch
from agents.bench.raw import build, fmt, machine, steps_per_second
from cranegym import CraneVecEnv, CraneVectorEnv
from cranegym.evaluation.scenarios import suite_definition

# The hook option of issue 15's speed target: a 10 t hook block on 4 m of
# rigging under the preset's 20-217 t payloads (a fast swing of 0.49 s at
# the shortest rope under 217 t: 3 RK4 substeps per 0.1 s step there, 1-2
# on most ropes and payloads).
HOOK = "crane.hook_mass = 1.0e4\ncrane.rigging_length = 4.0"


def toml_text(table: dict[str, Any], prefix: str = "") -> str:
    """``table`` as TOML dotted keys, the form the throughput example's
    overrides take (numbers, strings and lists of them are all a suite holds)."""
    lines = []
    for key, value in table.items():
        if isinstance(value, dict):
            lines.append(toml_text(value, f"{prefix}{key}."))
        else:
            lines.append(f"{prefix}{key} = {json.dumps(value)}")
    return "\n".join(lines)


HOOK_SUITE = suite_definition("hook")
# The side-by-side models: label, preset, overrides, and a rough rate
# [steps/s, one thread] that sizes each run to about its share of time.
MODELS = [
    ("polar_crane", "polar_crane", None, 1.5e6),
    ("polar_crane_kinematic", "polar_crane_kinematic", None, 4e6),
    ("kinematic + hook", "polar_crane_kinematic", HOOK, 1.5e6),
    ("force + hook", "polar_crane", HOOK, 8e5),
    ("hook suite", HOOK_SUITE["config"], toml_text(HOOK_SUITE["overrides"]), 8e5),
]


def timed(step, batch: int, seconds: float) -> float:
    """Steps per second of ``step()`` (one call = ``batch`` env-steps), after a warm-up."""
    for _ in range(3):
        step()
    calls, start = 0, time.perf_counter()
    while True:
        step()
        calls += 1
        elapsed = time.perf_counter() - start
        if elapsed >= seconds and calls >= 5:
            return calls * batch / elapsed


def raw_rust(preset: str, n: int, threads: int, seconds: float, overrides: str | None = None, rate: float = 4e6) -> float:
    """The raw batch's steps/s over a run of about ``seconds`` at ``rate`` steps/s."""
    return steps_per_second(preset, n, threads, max(20, int(seconds * rate / n)), overrides)


def side_by_side(sizes: list[int], threads: list[int], seconds: float, repeats: int) -> None:
    """The raw batch of every model in ``MODELS``, the models taking turns in
    each of ``repeats`` rounds (so that the machine's load drifts over all of
    them alike); medians, and their ratios."""
    print(f"### raw Rust batch, side by side (medians of {repeats} alternating runs of {seconds} s)\n")
    labels = [label for label, *_ in MODELS]
    ratios = ["force / kinematic", "hook / kinematic", "force + hook / polar_crane", "hook suite / polar_crane"]
    print("| n | threads | " + " | ".join(labels + ratios) + " |")
    print("|---:|---:|" + "---:|" * (len(labels) + len(ratios)))
    for n in sizes:
        for t in threads:
            runs: dict[str, list[float]] = {label: [] for label in labels}
            for _ in range(repeats):
                for label, preset, overrides, rate in MODELS:
                    runs[label].append(raw_rust(preset, n, t, seconds, overrides, rate))
            median = {label: statistics.median(rates) for label, rates in runs.items()}
            single, force = median["polar_crane_kinematic"], median["polar_crane"]
            cells = [fmt(median[label]) for label in labels] + [
                f"{value:.2f}"
                for value in (
                    force / single,
                    median["kinematic + hook"] / single,
                    median["force + hook"] / force,
                    median["hook suite"] / force,
                )
            ]
            print(f"| {n} | {t} | " + " | ".join(cells) + " |", flush=True)
    print()


def actions_for(n: int, size: int = 2) -> np.ndarray:
    return np.random.default_rng(0).uniform(-1, 1, (n, size)).astype(np.float32)


def python_rates(preset: str, n: int, threads: int, seconds: float) -> tuple[float, float]:
    actions = actions_for(n)
    venv = CraneVecEnv(n, config=preset, num_threads=threads)
    venv.reset()
    sb3 = timed(lambda: venv.step(actions), n, seconds)
    venv.close()
    genv = CraneVectorEnv(n, config=preset, num_threads=threads)
    genv.reset(seed=0)
    gym_rate = timed(lambda: genv.step(actions), n, seconds)
    genv.close()
    return sb3, gym_rate


def numpy_rate(preset: str, n: int, seconds: float) -> float:
    batch = NumpyCraneBatch(cranegym.load_config(preset, {}), n)
    actions = actions_for(n)
    return timed(lambda: batch.step(actions), n, seconds)


def cartpole_rate(n: int, seconds: float) -> float:
    env = CartPoleVectorEnv(num_envs=n)
    env.reset(seed=0)
    actions = np.random.default_rng(0).integers(0, 2, n)
    return timed(lambda: env.step(actions), n, seconds)


def rss_bytes() -> int:
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * os.sysconf("SC_PAGE_SIZE")


def memory_per_env(preset: str, n: int = 65536) -> float:
    """Resident bytes per env of a ``CraneVectorEnv`` of ``n`` envs (the Rust batch and its Python arrays)."""
    before = rss_bytes()
    venv = CraneVectorEnv(n, config=preset, num_threads=1)
    after = rss_bytes()
    venv.close()
    return (after - before) / n


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 256, 1024, 4096])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--presets", nargs="+", default=["polar_crane_kinematic", "polar_crane"])
    parser.add_argument("--seconds", type=float, default=0.5, help="time per measurement")
    parser.add_argument("--raw-sizes", type=int, nargs="+", default=[256, 4096], help="batch sizes of the side-by-side raw table")
    parser.add_argument("--repeats", type=int, default=5, help="alternating runs per model in the side-by-side raw table")
    parser.add_argument("--raw-only", action="store_true", help="print the side-by-side raw table only")
    args = parser.parse_args()

    build()
    print(f"machine: {machine()}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, cranegym {cranegym.__version__}\n")
    side_by_side(args.raw_sizes, args.threads, args.seconds, args.repeats)
    if args.raw_only:
        return
    cartpole = {n: cartpole_rate(n, args.seconds) for n in args.sizes}
    for preset in args.presets:
        drives = "kinematic drives" if "kinematic" in preset else "force drives (slew, trolley) + kinematic hoist"
        print(f"### {preset} ({drives}), dt = 0.1 s, default substeps; memory {memory_per_env(preset):.0f} B/env\n")
        print(
            "| n | threads | raw Rust | CraneVecEnv | CraneVectorEnv | numpy same model | CartPoleVectorEnv "
            "| VecEnv / raw | raw / numpy | raw 2T / 1T |"
        )
        print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
        for n in args.sizes:
            numpy_steps = numpy_rate(preset, n, args.seconds)
            raw_one = None
            for threads in args.threads:
                raw = raw_rust(preset, n, threads, args.seconds)
                raw_one = raw if threads == 1 else raw_one
                sb3, gym_rate = python_rates(preset, n, threads, args.seconds)
                speedup = f"{raw / raw_one:.2f}×" if threads > 1 and raw_one else ""
                print(
                    f"| {n} | {threads} | {fmt(raw)} | {fmt(sb3)} | {fmt(gym_rate)} | {fmt(numpy_steps)} | {fmt(cartpole[n])} | "
                    f"{sb3 / raw:.0%} | {raw / numpy_steps:.0f}× | {speedup} |",
                    flush=True,
                )
        print()


if __name__ == "__main__":
    main()
