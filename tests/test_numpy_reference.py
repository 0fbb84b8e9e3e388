"""Alignment of the Rust batch with the independent numpy implementation
(agents/bench/numpy_crane.py), EnvPool-style: identical episodes, identical
actions, the same observations and rewards."""

from typing import Any

import numpy as np
import pytest

import cranegym
from agents.bench.numpy_crane import NumpyCraneBatch


@pytest.mark.parametrize("preset", ["polar_crane", "polar_crane_kinematic", "tower_crane"])
def test_numpy_reference_matches_the_rust_batch(preset):
    n, steps = 16, 300
    # A time cost in the reward too, so that every weight is compared.
    overrides: dict[str, Any] = {"task": {"time_limit": 1000.0, "swing_limit": 0.5, "reward": {"time_weight": 0.5}}}
    rust = cranegym.CraneVectorEnv(n, config=preset, seed=3, **overrides)
    obs_rust, _ = rust.reset()
    reference = NumpyCraneBatch(cranegym.load_config(preset, overrides), n)
    reference.load_episodes(rust.crane_states, rust._batch.targets(), [rust.episode(i)["params"] for i in range(n)])
    np.testing.assert_allclose(reference.observe(), obs_rust, atol=1e-6)
    rng = np.random.default_rng(0)
    actions = rng.uniform(-1, 1, (n, 2)).astype(np.float32)
    # Each env is compared up to its first episode end (after that the two
    # draw new episodes from different generators).
    alive = np.ones(n, dtype=bool)
    for k in range(steps):
        if k % 50 == 0:
            actions = rng.uniform(-1.2, 1.2, (n, 2)).astype(np.float32)
        obs_rust, reward_rust, term, trunc, _ = rust.step(actions)
        obs_ref, reward_ref, term_ref, trunc_ref = reference.step(actions)
        np.testing.assert_array_equal(term[alive], term_ref[alive], err_msg=f"step {k}")
        np.testing.assert_allclose(reward_ref[alive], reward_rust[alive], atol=2e-5, err_msg=f"step {k}")
        alive &= ~(term | trunc)
        np.testing.assert_allclose(obs_ref[alive], obs_rust[alive], atol=2e-5, err_msg=f"step {k}")
        np.testing.assert_allclose(reference.q[alive], rust.crane_states[alive, :5], rtol=1e-9, atol=1e-9)
    assert alive.sum() >= n // 2
