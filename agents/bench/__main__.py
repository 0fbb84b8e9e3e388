"""Env-steps per second, side by side in one run (``make bench``).

Rows: batch sizes 1, 16, 256, 1024, 4096 and 1 or 2 threads. Columns: the raw
Rust batch (``env/examples/throughput.rs``: the loop in Rust, no Python),
``CraneVecEnv`` (SB3) and ``CraneVectorEnv`` (gymnasium) through Python, the
numpy-vectorized implementation of the same model and task
(``agents/bench/numpy_crane.py``), and gymnasium's ``CartPoleVectorEnv``
(numpy, a far simpler model) for scale. The machine is shared and noisy:
read the ratios.

Usage: ``python -m agents.bench [--sizes 1 16 ...] [--seconds 0.5]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import re
import subprocess
import time
from pathlib import Path

import numpy as np
from gymnasium.envs.classic_control.cartpole import CartPoleVectorEnv

import cranegym
from agents.bench.numpy_crane import NumpyCraneBatch
from cranegym import CraneVecEnv, CraneVectorEnv

ROOT = Path(__file__).resolve().parents[2]
THROUGHPUT = ROOT / "target" / "release" / "examples" / "throughput"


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


def raw_rust(preset: str, n: int, threads: int, seconds: float, kinematic_rate: float = 4e6) -> float:
    steps = max(20, int(seconds * kinematic_rate / n))
    out = subprocess.run([str(THROUGHPUT), preset, str(n), str(threads), str(steps)], check=True, capture_output=True, text=True).stdout
    rate = re.search(r"([0-9.]+) M steps/s", out)
    if rate is None:
        raise RuntimeError(f"{THROUGHPUT.name} printed no rate: {out!r}")
    return float(rate.group(1)) * 1e6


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


def fmt(rate: float) -> str:
    return f"{rate / 1e6:.3f} M" if rate >= 1e5 else f"{rate / 1e3:.1f} k"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 256, 1024, 4096])
    parser.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    parser.add_argument("--presets", nargs="+", default=["polar_crane_kinematic", "polar_crane"])
    parser.add_argument("--seconds", type=float, default=0.5, help="time per measurement")
    args = parser.parse_args()

    subprocess.run(["cargo", "build", "--release", "--quiet", "-p", "cranegym-env", "--example", "throughput"], check=True, cwd=ROOT)
    print(f"machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}")
    print(f"python {platform.python_version()}, numpy {np.__version__}, cranegym {cranegym.__version__}\n")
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
