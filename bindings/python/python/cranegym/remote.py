"""Environments served by a shared-memory server in another process.

:class:`RemoteVectorEnv` and :class:`cranegym.RemoteVecEnv` (in
:mod:`cranegym.sb3`, with stable-baselines3) have the contracts — and,
for the same seed, the trajectories — of :class:`cranegym.CraneVecEnv` and
:class:`cranegym.CraneVectorEnv`; their envs live in a ``cranegym serve``
process (or the ``cranegym-server`` binary) and are stepped through iceoryx2
shared memory. A dead server raises :class:`cranegym.RemoteError` within
about 50 ms of the next call's wait; Ctrl-C interrupts a waiting call.
Per-env state (``episode``, ``crane_state``, rendering) stays in the server
and is not exposed, and the envs cannot be pickled or copied (``TypeError``:
a copy cannot take the server's envs along; pickle an in-process env).

:func:`server` starts a private server for a script::

    with cranegym.server() as service:
        venv = cranegym.RemoteVectorEnv(1024, service=service)

Neither the server nor :class:`RemoteVectorEnv` needs more than the core
install.
"""

from __future__ import annotations

import os
import subprocess
import sys
import uuid
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

from gymnasium.vector import AutoresetMode

from cranegym import _native
from cranegym._adapter import Served
from cranegym.vector import CraneVectorEnv

__all__ = ["RemoteVectorEnv", "server", "server_status"]


class RemoteVectorEnv(CraneVectorEnv):
    """A gymnasium ``VectorEnv`` whose envs run in a ``cranegym serve`` process.

    Args:
        num_envs, config, seed, autoreset_mode, ``**overrides``: as for :class:`cranegym.CraneVectorEnv`.
        service: the server's service name.
        timeout: seconds to wait for the server at connection and for each response.
        spin_us: busy-poll this long for a response before blocking (lower latency for small batches).

    It cannot be pickled or copied (``TypeError``): its envs live in the
    server process. Pickle a :class:`cranegym.CraneVectorEnv` instead.
    """

    def __init__(
        self,
        num_envs: int = 1,
        config: str = "polar_crane",
        seed: int = 0,
        service: str = "cranegym",
        timeout: float = 5.0,
        spin_us: int = 50,
        autoreset_mode: AutoresetMode | str = AutoresetMode.NEXT_STEP,
        **overrides: Any,
    ) -> None:
        self._open(Served(service, timeout, spin_us), num_envs, config, seed, autoreset_mode, None, overrides)


@contextmanager
def server(service: str | None = None, threads: int = 0, spin_us: int | None = None, timeout: float = 30.0) -> Iterator[str]:
    """Starts a private ``cranegym serve`` process; yields its service name; stops it on exit.

    ``spin_us``: the server always busy-polls this long after each answer
    before blocking (0: always blocks); by default it spins up to 100 µs,
    adaptively, only while the client keeps up.
    """
    name = service or f"cranegym-{os.getpid()}-{uuid.uuid4().hex[:8]}"
    spin = [] if spin_us is None else ["--spin-us", str(spin_us)]
    process = subprocess.Popen(
        [sys.executable, "-m", "cranegym", "serve", "--service", name, "--threads", str(threads), *spin],
        stdout=subprocess.PIPE,
        text=True,
    )
    try:
        line = _read_line(process, timeout)
        if line.strip() != "ready":
            raise _native.RemoteError(f"the server for {name!r} did not start (exit code {process.poll()}, said {line!r})")
        yield name
    finally:
        process.terminate()
        try:
            process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            process.kill()
            process.wait()


def server_status(service: str = "cranegym", timeout: float = 5.0) -> tuple[int, int]:
    """``(sessions, clients)`` of the server ``service``: the sessions it holds and the clients connected.

    Waits up to ``timeout`` seconds for the answer; raises
    :class:`cranegym.RemoteError` if no server answers.
    """
    return _native.server_status(service, timeout)


def _read_line(process: subprocess.Popen[str], timeout: float) -> str:
    import selectors

    stdout = process.stdout
    assert stdout is not None, "started with stdout=PIPE"
    selector = selectors.DefaultSelector()
    selector.register(stdout, selectors.EVENT_READ)
    if not selector.select(timeout):
        raise _native.RemoteError(f"the server did not report ready within {timeout} s")
    return stdout.readline()
