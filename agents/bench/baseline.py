"""The raw batch against an earlier commit's, side by side in one run (``make bench-baseline``).

Issue 15 measures the kinematic preset's speed against commit ``5044b1f``, the
last before the hook model, wind and pushes. This builds that commit's
``env/examples/throughput.rs`` from ``git archive`` in a temporary directory
(its own target directory: about a minute of compiling), then runs it and
this checkout's in alternating rounds, swapping which goes first, so that
the shared machine's drift falls on both alike. Per row: the medians, their
ratio, and the median and quartiles of the rounds' own ratios.

Usage: ``python -m agents.bench.baseline [--commit 5044b1f] [--rows preset:n:threads ...] [--rounds 15]``.
"""

from __future__ import annotations

import argparse
import statistics
import subprocess
import tempfile
from pathlib import Path

from agents.bench.raw import ROOT, THROUGHPUT, build, fmt, steps_per_second

COMMIT = "5044b1f"
ROWS = ["polar_crane_kinematic:4096:2", "polar_crane_kinematic:256:1", "polar_crane:4096:2"]


def build_commit(commit: str, into: Path) -> Path:
    """``commit``'s throughput example, extracted and built in ``into``; its path."""
    archive = subprocess.run(["git", "archive", commit], cwd=ROOT, check=True, capture_output=True).stdout
    subprocess.run(["tar", "-x", "-C", str(into)], input=archive, check=True)
    return build(into, into / "target")


def row(base: Path, preset: str, n: int, threads: int, rounds: int, seconds: float) -> str:
    """One table row: ``rounds`` alternating runs of ``base`` and this checkout's example."""
    # About `seconds` of the baseline per run.
    steps = max(10, int(seconds * steps_per_second(preset, n, threads, 20, binary=base) / n))
    old, new = [], []
    for r in range(rounds):
        if r % 2 == 0:
            old.append(steps_per_second(preset, n, threads, steps, binary=base))
            new.append(steps_per_second(preset, n, threads, steps, binary=THROUGHPUT))
        else:
            new.append(steps_per_second(preset, n, threads, steps, binary=THROUGHPUT))
            old.append(steps_per_second(preset, n, threads, steps, binary=base))
    q1, median, q3 = statistics.quantiles([b / a for a, b in zip(old, new, strict=True)], n=4)
    o, w = statistics.median(old), statistics.median(new)
    return f"| {preset} | {n} | {threads} | {fmt(o)} | {fmt(w)} | {w / o:.3f} | {median:.3f} [{q1:.3f}, {q3:.3f}] |"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--commit", default=COMMIT, help="the baseline commit")
    parser.add_argument("--rows", nargs="+", default=ROWS, help="preset:num_envs:threads")
    parser.add_argument("--rounds", type=int, default=15, help="alternating rounds per row")
    parser.add_argument("--seconds", type=float, default=0.3, help="time per run")
    args = parser.parse_args()
    build()
    head = subprocess.run(["git", "rev-parse", "--short", "HEAD"], cwd=ROOT, check=True, capture_output=True, text=True).stdout.strip()
    with tempfile.TemporaryDirectory() as tmp:
        base = build_commit(args.commit, Path(tmp))
        print(f"### raw Rust batch, this checkout ({head}) against {args.commit}: {args.rounds} alternating rounds of {args.seconds} s\n")
        print(f"| preset | n | threads | {args.commit} | this checkout | ratio of medians | ratio per round, median [quartiles] |")
        print("|---|---:|---:|---:|---:|---:|---:|")
        for spec in args.rows:
            preset, n, threads = spec.split(":")
            print(row(base, preset, int(n), int(threads), args.rounds, args.seconds), flush=True)


if __name__ == "__main__":
    main()
