"""The core install on its own (``pip install ./bindings/python``, no
extras): the ids, the vector envs, ``simulate``, the paired evaluation, the
server with ``RemoteVectorEnv``, and the CLI without plots; each optional
feature says which extra it needs. ``make test-core`` runs this suite in a
venv that holds the wheel and pytest only; the main suite skips it."""

import subprocess
import sys
from typing import Any

import gymnasium as gym
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

import cranegym
from cranegym._optional import MissingExtra, available

SHORT: dict[str, Any] = {"task": {"time_limit": 3.0}}


def test_this_venv_has_no_extra():
    absent = [m for m in ("stable_baselines3", "torch", "matplotlib", "PIL", "moviepy", "ray") if available(m)]
    assert not absent, f"the core-install suite runs without the extras, but {absent} are installed"


@pytest.mark.parametrize("env_id", ["cranegym/PolarCrane-v0", "cranegym/TowerCrane-v0"])
def test_ids_pass_gymnasiums_checker(env_id):
    env = gym.make(env_id)
    assert env.metadata["render_modes"] == []  # rgb_array needs matplotlib: not advertised
    check_env(env.unwrapped)
    obs, _ = env.reset(seed=0)
    assert env.observation_space.contains(obs)


def test_vector_env_equals_single_envs():
    n, steps = 3, 25
    vector = gym.make_vec("cranegym/PolarCrane-v0", num_envs=n, vectorization_mode="vector_entry_point", **SHORT)
    singles = [gym.make("cranegym/PolarCrane-v0", **SHORT) for _ in range(n)]
    obs, _ = vector.reset(seed=5)
    for i, env in enumerate(singles):
        np.testing.assert_array_equal(obs[i], env.reset(seed=5 + i)[0])
    rng = np.random.default_rng(0)
    for _ in range(steps):  # within every env's first episode (3 s, 30 steps)
        actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
        obs, rewards, _, _, _ = vector.step(actions)
        for i, env in enumerate(singles):
            single_obs, single_reward, *_ = env.step(actions[i])
            np.testing.assert_array_equal(obs[i], single_obs)
            assert rewards[i] == single_reward


def test_simulate_swings_as_a_small_angle_pendulum():
    # A plumb-released 0.01 rad swing on a fixed support: α(t) = α0 cos(√(g/l) t)
    # up to the amplitude's period correction (α0²/16 ≈ 6e-6).
    l, alpha0, dt, steps = 10.0, 0.01, 0.05, 200
    gravity = cranegym.load_config("polar_crane")["crane"]["gravity"]
    states = cranegym.simulate("polar_crane", q0=[0, 10, l, alpha0, 0], qd0=[0] * 5, inputs=np.zeros((steps, 3)), dt=dt)
    t = np.arange(steps + 1) * dt
    np.testing.assert_allclose(states[:, 3], alpha0 * np.cos(np.sqrt(gravity / l) * t), atol=2e-6)


def test_evaluation_shapes_better_than_unshaped_moves():
    results = cranegym.evaluation.evaluate(["unshaped", "zv", "lqr"], ["nominal"], episodes=16, seed=3)
    residual = {c: np.nanmean(results.get("nominal", c).column("residual_swing_deg")) for c in ("unshaped", "zv")}
    assert residual["zv"] < 0.1 * residual["unshaped"]
    assert "| zv |" in cranegym.evaluation.markdown(results)


def test_server_and_remote_vector_env_match_in_process():
    n, steps = 4, 30
    with cranegym.server() as service:
        remote = cranegym.RemoteVectorEnv(n, service=service, seed=9, **SHORT)
        local = cranegym.CraneVectorEnv(n, seed=9, **SHORT)
        np.testing.assert_array_equal(remote.reset()[0], local.reset()[0])
        rng = np.random.default_rng(1)
        for _ in range(steps):
            actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
            for r, loc in zip(remote.step(actions)[:4], local.step(actions)[:4], strict=True):
                np.testing.assert_array_equal(r, loc)
        remote.close()


def cli(*args, cwd):
    return subprocess.run([sys.executable, "-m", "cranegym", *args], capture_output=True, text=True, cwd=cwd, timeout=300)


def test_cli_evaluate_writes_and_prints_tables_then_names_the_plot_extra(tmp_path):
    common = ("evaluate", "--suites", "nominal", "--controllers", "unshaped", "zv", "--episodes", "8")
    done = cli(*common, "--no-plots", "--out", "a", cwd=tmp_path)
    assert done.returncode == 0, done.stderr
    assert "| zv |" in done.stdout and (tmp_path / "a" / "results.md").read_text() in done.stdout
    assert sorted(p.name for p in (tmp_path / "a").iterdir()) == ["results.csv", "results.md"]
    # Without --no-plots: the same tables, then one line naming the extra.
    done = cli(*common, "--out", "b", cwd=tmp_path)
    assert done.returncode == 2 and "| zv |" in done.stdout and (tmp_path / "b" / "results.csv").is_file()
    # The run's progress lines (off a terminal, tqdm being a core dependency), then one line naming the extra.
    *progress, error = done.stderr.strip().splitlines()
    assert progress and all(line.startswith("evaluate: ") for line in progress), progress
    assert error == "cranegym: error: plotting needs matplotlib, which is not installed: pip install 'cranegym[plot]'"


def test_cli_render_names_the_plot_extra(tmp_path):
    done = cli("render", "--out", "x.gif", cwd=tmp_path)
    assert done.returncode == 2 and "Traceback" not in done.stderr
    assert "pip install 'cranegym[plot]'" in done.stderr and not (tmp_path / "x.gif").exists()


def test_optional_front_ends_name_their_extra():
    with pytest.raises(MissingExtra, match=r"cranegym\.CraneVecEnv needs stable_baselines3.*pip install 'cranegym\[train\]'"):
        _ = cranegym.CraneVecEnv
    with pytest.raises(ValueError, match=r"render_mode: expected None or one of \[\], got 'rgb_array'; .*cranegym\[plot\]"):
        cranegym.CraneEnv(render_mode="rgb_array")
