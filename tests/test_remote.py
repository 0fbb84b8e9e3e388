"""The shared-memory server and the remote envs: equality with in-process
envs, concurrent clients, and faults (dead server, dead client, restart,
Ctrl-C)."""

import os
import signal
import subprocess
import sys
import threading
import time
import uuid

import numpy as np
import pytest
from test_envs import assert_infos_equal

import cranegym
from cranegym import CraneVecEnv, CraneVectorEnv, RemoteVecEnv, RemoteVectorEnv


def start_server(service, *extra):
    process = subprocess.Popen(
        [sys.executable, "-m", "cranegym", "serve", "--service", service, "--threads", "1", *extra],
        stdout=subprocess.PIPE,
        text=True,
    )
    assert process.stdout is not None and process.stdout.readline().strip() == "ready"
    return process


@pytest.fixture
def service():
    name = f"cranegym-test-{uuid.uuid4().hex[:10]}"
    process = start_server(name)
    yield name
    process.kill()
    process.wait()


def actions(n, k, seed):
    return np.random.default_rng(seed).uniform(-1.2, 1.2, (k, n, 2)).astype(np.float32)


def test_remote_vec_env_equals_the_in_process_one(service, short):
    n, steps = 8, 60
    remote, local = RemoteVecEnv(n, seed=11, service=service, **short), CraneVecEnv(n, seed=11, **short)
    np.testing.assert_array_equal(remote.reset(), local.reset())
    dones = 0
    for a in actions(n, steps, 0):
        ro, rr, rd, ri = remote.step(a)
        lo, lr, ld, li = local.step(a)
        np.testing.assert_array_equal(ro, lo)
        np.testing.assert_array_equal(rr, lr)
        np.testing.assert_array_equal(rd, ld)
        for x, y in zip(ri, li, strict=True):
            assert x.keys() == y.keys()
            if "terminal_observation" in y:
                np.testing.assert_array_equal(x["terminal_observation"], y["terminal_observation"])
                assert x["episode_return"] == y["episode_return"] and x["cause"] == y["cause"]
        dones += int(rd.sum())
    assert dones >= n  # autoresets happened and matched
    remote.close()


def test_remote_vector_env_equals_the_in_process_one(service, short):
    remote = RemoteVectorEnv(4, service=service, autoreset_mode="SameStep", **short)
    local = CraneVectorEnv(4, autoreset_mode="SameStep", **short)
    np.testing.assert_array_equal(remote.reset(seed=5)[0], local.reset(seed=5)[0])
    mask = np.array([True, False, True, False])
    for k, a in enumerate(actions(4, 35, 1)):
        r, l = remote.step(a), local.step(a)
        for x, y in zip(r[:4], l[:4], strict=True):
            np.testing.assert_array_equal(x, y)
        # The dense info rows the server sends: the same infos, final ones included.
        assert_infos_equal(r[4], l[4], f"step {k}")
    np.testing.assert_array_equal(remote.reset(options={"reset_mask": mask})[0], local.reset(options={"reset_mask": mask})[0])
    remote.close()


def test_two_clients_at_once_get_independent_correct_results(service):
    results = {}

    def run(seed):
        venv = RemoteVecEnv(16, seed=seed, service=service)
        obs = [venv.reset()]
        for a in actions(16, 100, seed):
            obs.append(venv.step(a)[0])
        results[seed] = np.array(obs)
        venv.close()

    threads = [threading.Thread(target=run, args=(seed,)) for seed in (1, 2)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    for seed in (1, 2):
        local = CraneVecEnv(16, seed=seed)
        expected = [local.reset()] + [local.step(a)[0] for a in actions(16, 100, seed)]
        np.testing.assert_array_equal(results[seed], np.array(expected))
    assert not np.array_equal(results[1], results[2])


def test_sb3_ppo_trains_through_the_server(service):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import VecMonitor, VecNormalize

    venv = VecNormalize(VecMonitor(RemoteVecEnv(4, service=service, task={"time_limit": 20.0})))
    model = PPO("MlpPolicy", venv, n_steps=256, batch_size=256, seed=0, device="cpu", policy_kwargs={"net_arch": [32, 32]})
    model.learn(total_timesteps=2048)
    assert model.num_timesteps >= 2048 and model.ep_info_buffer is not None and len(model.ep_info_buffer) > 0


def test_a_killed_server_is_noticed_as_dead_not_waited_out():
    # The client checks the server's node at every quiet wait slice, so it
    # names the death long before a response timeout; the timeout is long so
    # that a loaded machine cannot turn the death into a timeout.
    name = f"cranegym-test-{uuid.uuid4().hex[:10]}"
    process = start_server(name)
    venv = RemoteVecEnv(4, service=name, timeout=120.0)
    venv.reset()
    process.send_signal(signal.SIGKILL)
    process.wait()
    with pytest.raises(cranegym.RemoteError, match="died"):
        venv.step(np.zeros((4, 2), np.float32))


def test_restart_after_a_crash_serves_new_clients():
    name = f"cranegym-test-{uuid.uuid4().hex[:10]}"
    first = start_server(name)
    RemoteVecEnv(2, service=name).reset()
    first.send_signal(signal.SIGKILL)
    first.wait()
    second = start_server(name)
    try:
        venv = RemoteVecEnv(2, service=name)
        local = CraneVecEnv(2)
        np.testing.assert_array_equal(venv.reset(), local.reset())
        np.testing.assert_array_equal(venv.step(np.ones((2, 2), np.float32))[0], local.step(np.ones((2, 2), np.float32))[0])
    finally:
        second.kill()
        second.wait()


def test_a_killed_client_frees_its_pool_for_the_next_client():
    name = f"cranegym-test-{uuid.uuid4().hex[:10]}"
    server = start_server(name, "--max-sessions", "1")
    try:
        client = subprocess.Popen(
            [
                sys.executable,
                "-c",
                f"import cranegym, time; v = cranegym.RemoteVecEnv(2, service={name!r}); v.reset(); "
                "print('open', flush=True); time.sleep(60)",
            ],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert client.stdout is not None and client.stdout.readline().strip() == "open"
        # The only session is taken.
        with pytest.raises(cranegym.ConfigError, match="maximum of 1 sessions"):
            RemoteVecEnv(2, service=name)
        client.send_signal(signal.SIGKILL)
        client.wait()
        # A hang guard, not a timing requirement: the server frees a dead
        # client's session at its next liveness check, well within this.
        deadline = time.perf_counter() + 60.0
        while True:
            try:
                venv = RemoteVecEnv(2, service=name)
                break
            except cranegym.ConfigError:
                assert time.perf_counter() < deadline, "the dead client's session was not freed"
                time.sleep(0.05)
        np.testing.assert_array_equal(venv.reset(), CraneVecEnv(2).reset())
    finally:
        server.kill()
        server.wait()


def test_ctrl_c_interrupts_a_waiting_call():
    name = f"cranegym-test-{uuid.uuid4().hex[:10]}"
    server = start_server(name)
    try:
        venv = RemoteVecEnv(2, service=name, timeout=30.0)
        venv.reset()
        server.send_signal(signal.SIGSTOP)  # alive, but silent
        timer = threading.Timer(0.3, os.kill, (os.getpid(), signal.SIGINT))
        timer.start()
        start = time.perf_counter()
        with pytest.raises(KeyboardInterrupt):
            venv.step(np.zeros((2, 2), np.float32))
        assert time.perf_counter() - start < 1.5
    finally:
        server.send_signal(signal.SIGCONT)
        server.kill()
        server.wait()


def test_no_server_and_bad_input_are_clear_errors(service):
    with pytest.raises(cranegym.RemoteError, match="no cranegym server"):
        RemoteVecEnv(2, service="cranegym-test-nobody", timeout=0.2)
    with pytest.raises(cranegym.ConfigError, match="unknown field `bogus`"):
        RemoteVecEnv(2, service=service, task={"bogus": 1})
    venv = RemoteVecEnv(2, service=service)
    venv.reset()
    with pytest.raises(cranegym.NonFiniteError, match="index 1"):
        venv.step(np.array([[0.0, np.nan], [0.0, 0.0]], np.float32))
    with pytest.raises(cranegym.ShapeError):
        venv.step(np.zeros((3, 2), np.float32))
    venv.step(np.zeros((2, 2), np.float32))
    venv.close()
    with pytest.raises(cranegym.StateError, match="closed"):
        venv.step(np.zeros((2, 2), np.float32))


def test_private_server_context_manager():
    with cranegym.server(threads=1) as name:
        venv = cranegym.RemoteVecEnv(3, service=name)
        np.testing.assert_array_equal(venv.reset(), CraneVecEnv(3).reset())
        venv.close()
    with pytest.raises(cranegym.RemoteError):
        cranegym.RemoteVecEnv(3, service=name, timeout=0.3)
