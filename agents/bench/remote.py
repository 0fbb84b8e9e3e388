"""Shared-memory server benchmark (``make bench-remote``): round-trip latency
and env-steps per second of ``RemoteVecEnv`` against the in-process
``CraneVecEnv`` and stable-baselines3's ``SubprocVecEnv`` over the same env,
in one run.

- *round trip*: one ``step`` of the raw batch (``_native.Batch`` in process,
  ``_native.RemoteBatch`` through the server) into preallocated buffers:
  median and p99 over many calls;
- *steps/s*: through the SB3 ``VecEnv`` interface (``step`` of the VecEnv);
- ``SubprocVecEnv`` runs one env per worker process, so it is measured only
  where the worker count fits the machine (n <= 16).

Usage: ``python -m agents.bench.remote [--sizes 1 16 256 1024 4096] [--seconds 1]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import time

import numpy as np

import cranegym
from cranegym import CraneEnv, CraneVecEnv, RemoteVecEnv, _native
from cranegym._config import StepBuffers


def latencies(batch, n: int, k: int, seconds: float) -> np.ndarray:
    buffers = StepBuffers(n, batch.observation_size)
    actions = np.zeros((n, k), np.float32)
    for _ in range(20):
        buffers.step(batch, actions)
    times = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or len(times) < 20:
        start = time.perf_counter()
        buffers.step(batch, actions)
        times.append(time.perf_counter() - start)
    return np.array(times)


def vec_rate(venv, n: int, seconds: float) -> float:
    venv.reset()
    actions = np.random.default_rng(0).uniform(-1, 1, (n, 2)).astype(np.float32)
    for _ in range(5):
        venv.step(actions)
    calls, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds or calls < 5:
        venv.step(actions)
        calls += 1
    return calls * n / (time.perf_counter() - start)


def subproc_rate(n: int, seconds: float) -> float:
    from stable_baselines3.common.vec_env import SubprocVecEnv

    venv = SubprocVecEnv([CraneEnv for _ in range(n)], start_method="fork")
    try:
        return vec_rate(venv, n, seconds)
    finally:
        venv.close()


def fmt(rate: float) -> str:
    return f"{rate / 1e6:.3f} M" if rate >= 1e5 else f"{rate / 1e3:.1f} k"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 256, 1024, 4096])
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--threads", type=int, default=2, help="threads of the in-process batch and of the server")
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; preset polar_crane (force drives), {args.threads} threads")
    print("round trips: one raw batch step into preallocated buffers; the server blocks between requests (default) or busy-polls 100 µs first (`--spin-us 100`)\n")
    print("| n | round trip in-process p50 / p99 [µs] | remote, blocking server | remote, spinning server | CraneVecEnv | RemoteVecEnv | remote / in-process | SubprocVecEnv | remote / subproc |")
    print("|---:|---:|---:|---:|---:|---:|---:|---:|---:|")
    with cranegym.server(threads=args.threads) as blocking, cranegym.server(threads=args.threads, spin_us=100) as spinning:
        for n in args.sizes:
            local_batch = _native.Batch("polar_crane", n, 0, args.threads, "same_step", None)
            local_batch.reset(np.empty((n, local_batch.observation_size), np.float32))
            local_t = latencies(local_batch, n, 2, args.seconds) * 1e6
            remote_t = {}
            for name, service in (("blocking", blocking), ("spinning", spinning)):
                remote_batch = _native.RemoteBatch(service, "polar_crane", n, 0, "same_step", None, 5.0, 50)
                remote_batch.reset(np.empty((n, remote_batch.observation_size), np.float32))
                remote_t[name] = latencies(remote_batch, n, 2, args.seconds) * 1e6
                remote_batch.close()
            local = vec_rate(CraneVecEnv(n, num_threads=args.threads), n, args.seconds)
            remote_env = RemoteVecEnv(n, service=blocking)
            remote = vec_rate(remote_env, n, args.seconds)
            remote_env.close()
            subproc_cells = ("—", "—")
            if n <= 16:
                subproc = subproc_rate(n, args.seconds)
                subproc_cells = (fmt(subproc), f"{remote / subproc:.0f}×")

            def cell(t: np.ndarray) -> str:
                return f"{np.median(t):.1f} / {np.percentile(t, 99):.1f}"

            print(
                f"| {n} | {cell(local_t)} | {cell(remote_t['blocking'])} | {cell(remote_t['spinning'])} | "
                f"{fmt(local)} | {fmt(remote)} | {remote / local:.0%} | {subproc_cells[0]} | {subproc_cells[1]} |",
                flush=True,
            )

if __name__ == "__main__":
    main()
