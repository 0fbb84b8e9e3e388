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


@pytest.mark.parametrize("substeps", [1, 5])
@pytest.mark.parametrize(
    "drive",
    [["kinematic"] * 3, ["force", "force", "kinematic"], ["kinematic", "force", "force"]],
    ids=["kinematic", "force", "mixed"],
)
def test_numpy_hook_model_matches_the_rust_simulation(drive, substeps):
    # The double pendulum (hook block and rigging) from Lagrange's equations in
    # numpy against the Rust Jacobian construction, to 1e-9 rad, at the
    # substeps of the fast swing's rule (each side its own: numpy's from the
    # eigenvalues of the linearised model, Rust's from the closed form).
    from agents.bench.numpy_crane import simulate_hook

    params = {**cranegym.load_config("polar_crane")["crane"], "hook_mass": 1.2e4, "rigging_length": 3.5, "swing_damping": 2.0e3}
    q0 = np.array([0.2, 6.0, 6.0, 0.08, -0.05, 0.15, 0.03])
    qd0 = np.array([0.004, 0.05, -0.02, 0.01, 0.02, -0.03, 0.05])
    steps, dt = 300, 0.1
    inputs = np.zeros((steps, 3))
    weight = (params["payload_mass"] + params["hook_mass"]) * params["gravity"]
    for axis, kind in enumerate(drive):
        scale = [1e-3, 0.08, 0.05][axis] if kind == "kinematic" else [2e5, 2e4, 0.0][axis]
        # Out and back to the starting speed, inside the end stops.
        inputs[:50, axis] = scale
        inputs[50:100, axis] = -scale
    if drive[2] == "force":
        inputs[:, 2] -= weight  # the hoist holds the payload and the hook block
    rust = cranegym.simulate(params, list(q0), list(qd0), inputs, dt, drive, substeps)
    reference, counts = simulate_hook(params, drive, q0, qd0, inputs, dt, substeps)
    # One substep asked: the rule takes 2 below a 6.39 m rope (the fast
    # swing's period under 1 s) and 1 above, where the hoist takes the rope.
    assert set(counts) == ({1, 2} if substeps == 1 else {5})
    assert rust.shape == (steps + 1, 14)
    np.testing.assert_allclose(rust[:, 3:7], reference[:, 3:7], rtol=0, atol=1e-9)
    np.testing.assert_allclose(rust, reference, rtol=1e-9, atol=1e-9)
    # The payload swung against the hook: both modes are in the comparison.
    assert np.abs(rust[:, 5] - rust[:, 3]).max() > 0.05
