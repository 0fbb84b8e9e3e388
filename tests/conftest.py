"""Shared fixtures."""

import pytest

# The core-install suite runs in a venv of its own, without the extras
# (`make test-core`); this suite's venv has them all.
collect_ignore = ["core"]

# The tests that start a Ray instance run in one pytest-xdist worker, one
# after another (`make test` runs two workers): two local instances at once
# would compete for the machine's two cores and Ray's ports.
RAY_TEST_FILES = {"test_ray.py", "test_resume.py", "test_readme.py"}


def pytest_collection_modifyitems(items):
    for item in items:
        if item.path.name in RAY_TEST_FILES:
            item.add_marker(pytest.mark.xdist_group("ray"))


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


@pytest.fixture
def at_target():
    return AT_TARGET


@pytest.fixture
def short():
    return SHORT
