"""Soak benchmark of the shared-memory server (``make soak``): clients step
in a loop while one of them is killed (SIGKILL) and restarted on a cycle;
the table reports, over time, the steps completed, the clients' errors, the
sessions open on the server and the server's resident memory (``VmRSS`` from
``/proc/<pid>/status``). Bounded in time (``--seconds``, default 40), local
shared memory only.

A healthy server ends with as many sessions as live clients (the killed
clients' sessions freed), no errors, and a flat memory curve.

Usage: ``python -m agents.bench.soak [--seconds 40] [--clients 3] [--cycle 10] [--envs 16]``.
"""

from __future__ import annotations

import argparse
import signal
import subprocess
import sys
import threading
import time

import numpy as np

from agents.bench.remote import serve


def client(service: str, num_envs: int) -> None:
    """A client process: steps until SIGTERM, printing ``steps errors`` every 0.2 s."""
    # The gymnasium twin of `RemoteVecEnv`: no stable-baselines3 (and torch)
    # to import into every restarted client.
    from cranegym import RemoteVectorEnv

    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    steps = errors = 0
    venv = RemoteVectorEnv(num_envs, service=service, autoreset_mode="same_step")
    venv.reset(seed=0)
    actions = np.random.default_rng(0).uniform(-1, 1, (num_envs, 2)).astype(np.float32)
    last = time.monotonic()
    while not stop.is_set():
        try:
            venv.step(actions)
            steps += num_envs
        except Exception as e:  # noqa: BLE001 - every failure is counted and reported
            errors += 1
            print(f"error {type(e).__name__}: {e}", file=sys.stderr, flush=True)
            time.sleep(0.05)
        if time.monotonic() - last >= 0.2:
            print(steps, errors, flush=True)
            last = time.monotonic()
    venv.close()
    print(steps, errors, flush=True)


class Client:
    """A client process and the last counts it reported."""

    def __init__(self, service: str, num_envs: int) -> None:
        self.process = subprocess.Popen(
            [sys.executable, "-m", "agents.bench.soak", "--client", service, "--envs", str(num_envs)], stdout=subprocess.PIPE, text=True
        )
        self.steps = self.errors = 0
        threading.Thread(target=self._read, daemon=True).start()

    def _read(self) -> None:
        assert self.process.stdout is not None, "started with stdout=PIPE"
        for line in self.process.stdout:
            steps, errors = line.split()
            self.steps, self.errors = int(steps), int(errors)

    def kill(self) -> None:
        self.process.kill()
        self.process.wait()

    def stop(self) -> None:
        self.process.terminate()
        self.process.wait(timeout=30)


def rss_mb(pid: int) -> float:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024
    return float("nan")


def arguments() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    parser.add_argument("--seconds", type=float, default=40.0)
    parser.add_argument("--clients", type=int, default=3)
    parser.add_argument("--cycle", type=float, default=10.0, help="kill and restart client 0 every this many seconds")
    parser.add_argument("--sample", type=float, default=5.0)
    parser.add_argument("--envs", type=int, default=16)
    parser.add_argument("--client", help=argparse.SUPPRESS)
    return parser.parse_args()


def main() -> None:
    args = arguments()
    if args.client:
        client(args.client, args.envs)
        return

    from cranegym import server_status

    print(
        f"soak: {args.clients} clients of {args.envs} envs for {args.seconds:.0f} s, "
        f"client 0 killed (SIGKILL) and restarted every {args.cycle:.0f} s\n"
    )
    print(
        "| t [s] | steps | errors | kills | sessions | clients (with this probe) | server RSS [MB] |\n|---:|---:|---:|---:|---:|---:|---:|"
    )
    with serve(1, []) as (service, pid):
        start = time.monotonic()
        rss_start = rss_mb(pid)
        print(f"| 0 | 0 | 0 | 0 | 0 | 0 | {rss_start:.1f} |", flush=True)
        clients = [Client(service, args.envs) for _ in range(args.clients)]
        done_steps = done_errors = kills = 0
        next_kill, next_sample = start + args.cycle, start + args.sample

        def row(t: float) -> None:
            sessions, connected = server_status(service)
            steps = done_steps + sum(c.steps for c in clients)
            errors = done_errors + sum(c.errors for c in clients)
            print(f"| {t:.0f} | {steps} | {errors} | {kills} | {sessions} | {connected} | {rss_mb(pid):.1f} |", flush=True)

        while (now := time.monotonic()) < start + args.seconds:
            if now >= next_kill:
                victim = clients[0]
                victim.kill()
                done_steps, done_errors, kills = done_steps + victim.steps, done_errors + victim.errors, kills + 1
                clients[0] = Client(service, args.envs)
                next_kill += args.cycle
            if now >= next_sample:
                row(now - start)
                next_sample += args.sample
            time.sleep(0.05)
        for c in clients:
            c.stop()
        done_steps += sum(c.steps for c in clients)
        done_errors += sum(c.errors for c in clients)
        clients = []
        # The killed clients' sessions go at the server's next housekeeping.
        time.sleep(1.0)
        sessions, connected = server_status(service)
        rss_end = rss_mb(pid)
        print(f"| end | {done_steps} | {done_errors} | {kills} | {sessions} | {connected} | {rss_end:.1f} |")
    print(
        f"\nsteps {done_steps}, errors {done_errors}, sessions left {sessions} (0 expected: all clients gone), "
        f"server RSS {rss_start:.1f} -> {rss_end:.1f} MB"
    )


if __name__ == "__main__":
    main()
