"""Shared-memory server benchmark (``make bench-remote``): round-trip latency
and env-steps per second of ``RemoteVecEnv`` against the in-process
``CraneVecEnv`` and stable-baselines3's ``SubprocVecEnv`` over the same env,
and the idle servers' CPU use, in one run.

- *round trip*: one ``step`` of the gymnasium ``VectorEnv``
  (``CraneVectorEnv`` in process, ``RemoteVectorEnv`` through the server;
  the same Python work on both sides, so their difference is the transport):
  median and p99 over many calls, for three servers: the default (adaptive
  spin: up to 100 µs after an answer while the client keeps up), ``--spin-us
  100`` (always spins 100 µs) and ``--spin-us 0`` (always blocks, the old
  default);
- *idle CPU*: each server's user + system time from ``/proc/<pid>/stat``
  over a few seconds without clients;
- *steps/s*: through the SB3 ``VecEnv`` interface (``step`` of the VecEnv);
- ``SubprocVecEnv`` runs one env per worker process, so it is measured only
  where the worker count fits the machine (n <= 16).

Usage: ``python -m agents.bench.remote [--sizes 1 16 256] [--seconds 1]``.
"""

from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
import uuid
from collections.abc import Iterator
from contextlib import ExitStack, contextmanager

import numpy as np

from cranegym import CraneEnv, CraneVecEnv, CraneVectorEnv, RemoteVecEnv, RemoteVectorEnv

# The servers compared: name, extra flags of ``cranegym serve``.
SERVERS = [("default", []), ("--spin-us 100", ["--spin-us", "100"]), ("--spin-us 0", ["--spin-us", "0"])]


@contextmanager
def serve(threads: int, flags: list[str]) -> Iterator[tuple[str, int]]:
    """A private server; yields its service name and pid."""
    name = f"cranegym-bench-{uuid.uuid4().hex[:8]}"
    process = subprocess.Popen(
        [sys.executable, "-m", "cranegym", "serve", "--service", name, "--threads", str(threads), *flags], stdout=subprocess.PIPE, text=True
    )
    try:
        # `cranegym.server` hides the pid this bench reads; a server that
        # fails to start exits, which ends this read.
        assert process.stdout is not None, "started with stdout=PIPE"
        if process.stdout.readline().strip() != "ready":
            raise RuntimeError(f"server {flags} did not start")
        yield name, process.pid
    finally:
        process.terminate()
        process.wait(timeout=10)


def cpu_seconds(pid: int) -> float:
    """User + system CPU time of a process so far [s] (``/proc/<pid>/stat``)."""
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def idle_cpu(pids: dict[str, int], seconds: float) -> dict[str, float]:
    """Each process's CPU use [% of a core] over ``seconds`` of idling."""
    time.sleep(1.0)  # let the last session's close and housekeeping pass
    before = {name: cpu_seconds(pid) for name, pid in pids.items()}
    time.sleep(seconds)
    return {name: 100.0 * (cpu_seconds(pid) - before[name]) / seconds for name, pid in pids.items()}


def latencies(venv: CraneVectorEnv, n: int, k: int, seconds: float) -> np.ndarray:
    """Seconds per ``step`` of ``venv`` (``n`` envs, ``k`` actions), after a warm-up; the envs are closed after."""
    venv.reset(seed=0)
    actions = np.zeros((n, k), np.float32)
    for _ in range(20):
        venv.step(actions)
    times: list[float] = []
    end = time.perf_counter() + seconds
    while time.perf_counter() < end or len(times) < 20:
        start = time.perf_counter()
        venv.step(actions)
        times.append(time.perf_counter() - start)
    venv.close()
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


def cell(t: np.ndarray) -> str:
    return f"{np.median(t):.1f} / {np.percentile(t, 99):.1f}"


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--sizes", type=int, nargs="+", default=[1, 16, 256])
    parser.add_argument("--seconds", type=float, default=1.0)
    parser.add_argument("--idle-seconds", type=float, default=10.0)
    parser.add_argument("--threads", type=int, default=2, help="threads of the in-process batch and of the server")
    args = parser.parse_args()
    print(f"machine: {platform.machine()}, {os.cpu_count()} cores; preset polar_crane (force drives), {args.threads} threads")
    print("round trips: one VectorEnv step, median / p99 [µs]\n")
    names = [name for name, _ in SERVERS]
    print(
        "| n | in-process | "
        + " | ".join(f"remote, {n} server" for n in names)
        + " | CraneVecEnv | RemoteVecEnv (default server) | remote / in-process | SubprocVecEnv | remote / subproc |"
    )
    print("|---:|" + "---:|" * (len(names) + 6))
    with ExitStack() as stack:
        servers = {name: stack.enter_context(serve(args.threads, flags)) for name, flags in SERVERS}
        for n in args.sizes:
            local_t = latencies(CraneVectorEnv(n, num_threads=args.threads, autoreset_mode="same_step"), n, 2, args.seconds) * 1e6
            remote_t = {
                name: latencies(RemoteVectorEnv(n, service=service, autoreset_mode="same_step"), n, 2, args.seconds) * 1e6
                for name, (service, _) in servers.items()
            }
            local = vec_rate(CraneVecEnv(n, num_threads=args.threads), n, args.seconds)
            remote_env = RemoteVecEnv(n, service=servers["default"][0])
            remote = vec_rate(remote_env, n, args.seconds)
            remote_env.close()
            subproc_cells = ("—", "—")
            if n <= 16:
                subproc = subproc_rate(n, args.seconds)
                subproc_cells = (fmt(subproc), f"{remote / subproc:.0f}×")
            print(
                f"| {n} | {cell(local_t)} | " + " | ".join(cell(remote_t[name]) for name in names) + " | "
                f"{fmt(local)} | {fmt(remote)} | {remote / local:.0%} | {subproc_cells[0]} | {subproc_cells[1]} |",
                flush=True,
            )
        cpu = idle_cpu({name: pid for name, (_, pid) in servers.items()}, args.idle_seconds)
    print(f"\nidle server CPU over {args.idle_seconds:.0f} s without clients (/proc/<pid>/stat, % of one core):")
    print("| server | idle CPU [%] |\n|---|---:|")
    for name in names:
        print(f"| {name} | {cpu[name]:.2f} |")


if __name__ == "__main__":
    main()
