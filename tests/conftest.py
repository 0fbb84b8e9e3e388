"""Shared fixtures."""

import os
import signal

import pytest

# The core-install suite runs in a venv of its own, without the extras
# (`make test-core`); this suite's venv has them all.
collect_ignore = ["core"]

# The tests that start a Ray instance run in one pytest-xdist worker, one
# after another (`make test` runs two workers): two local instances at once
# would compete for the machine's two cores and Ray's ports (tests/test_docs.py
# marks its Ray cases itself).
RAY_TEST_FILES = {"test_ray.py", "test_resume.py"}


def pytest_collection_modifyitems(items):
    for item in items:
        if item.path.name in RAY_TEST_FILES:
            item.add_marker(pytest.mark.xdist_group("ray"))


def pytest_configure(config):
    """A shell that runs a job in the background (``make test &``) starts it
    with SIGINT ignored, Python then keeps it ignored (no KeyboardInterrupt),
    and the servers the tests start inherit it: the Ctrl-C tests get what an
    interactive run has, Python's own handler (which a child resets to the
    default at exec)."""
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)


@pytest.fixture(autouse=True, scope="session")
def sb3_log_folder(tmp_path_factory):
    """SB3 makes a log folder for every model that learns without a TensorBoard
    folder (``$SB3_LOGDIR``, else a new ``/tmp/SB3-<date>``): the session's
    temporary directory gets them, so that no test leaves one behind."""
    os.environ["SB3_LOGDIR"] = str(tmp_path_factory.mktemp("sb3"))


# Episodes that end quickly: the start is the target (success after the 3 s
# hold), or a hard push breaks a tight swing limit.
AT_TARGET = {
    "task": {
        "start": {"trolley": 10.0, "slew": 0.5, "rope": 10.0},
        "target": {"trolley": 10.0, "slew_offset": 0.0},
    }
}
SHORT = {"task": {"time_limit": 3.0}}


def policy_document(weight: float = 0.0, **fields):
    """A valid policy document for the default preset (22 inputs, 2 outputs, one tanh layer of ``weight``) with ``fields`` replaced."""
    doc = {
        "format": "cranegym-mlp-v1",
        "observation_mean": [0.0] * 22,
        "observation_var": [1.0] * 22,
        "epsilon": 1e-8,
        "clip_observation": 10.0,
        "layers": [{"weight": [[weight] * 22] * 2, "bias": [0.0, 0.0], "activation": "tanh"}],
    }
    doc.update(fields)
    return doc


def tiny_preset(total_timesteps: int = 2048) -> str:
    """A training preset small enough for a trial of a few seconds.

    PPO on 8 envs: 8 x 128 = 1024 steps a rollout, one epoch of two
    minibatches, the selection on 8 nominal scenarios after every 1024
    steps; ``total_timesteps`` in all. Tables appended to it add to it.
    """
    return f"""
name = "tiny"
algorithm = "ppo"
env = "polar_crane"
num_envs = 8
total_timesteps = {total_timesteps}
seed = 0
[env_overrides]
[controller]
task = {{ action_repeat = 5 }}
[normalize]
observation = true
reward = true
clip_observation = 10.0
[policy]
net_arch = [16, 16]
activation = "tanh"
[hyperparameters]
n_steps = 128
batch_size = 256
n_epochs = 1
learning_rate = 3.0e-4
gamma = 0.99
[selection]
every = 1024
suites = ["nominal"]
episodes = 8
"""


@pytest.fixture
def at_target():
    return AT_TARGET


@pytest.fixture
def short():
    return SHORT


def assert_lqr_settles_a_standing_sway(crane: dict | None = None) -> None:
    """No move (the start is the target) and a payload swung by 0.03 rad in
    both directions, on the polar crane with the overrides ``crane`` (e.g. a
    hook block): four scenarios stay swinging (over 1°) open loop and settle
    (under 0.01 rad) under the LQR."""
    import numpy as np

    from cranegym import _native, evaluation
    from cranegym.evaluation import lqr

    overrides = {
        **(crane or {}),
        "task": {
            "start": {"trolley": 11.0, "slew": 0.2, "rope": 12.0, "swing_radial": 0.03, "swing_tangential": -0.03},
            "target": {"trolley": 11.0, "slew_offset": 0.0},
        },
    }

    free = _native.Evaluation("polar_crane", 4, 0, None, 0, overrides)
    free.run_operator(None)
    held = _native.Evaluation("polar_crane", 4, 0, None, 0, overrides)
    held.run_lqr(*lqr.gain_schedule("polar_crane", overrides))
    free_metrics, free_causes = free.metrics()
    held_metrics, held_causes = held.metrics()
    residual = evaluation.METRIC_NAMES.index("residual_swing_deg")
    assert set(free_causes) == {"time_limit"} and np.all(free_metrics[:, residual] > 1.0)
    assert set(held_causes) == {"success"}
    assert np.all(held_metrics[:, residual] < np.degrees(0.01))
