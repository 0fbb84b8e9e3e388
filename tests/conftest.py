"""Shared fixtures."""

import pytest

# Episodes that end quickly: the start is the target (success after the 3 s
# hold), or a hard push breaks a tight swing limit.
AT_TARGET = {
    "task": {
        "start": {"trolley": 10.0, "slew": 0.5, "rope": 10.0},
        "target": {"trolley": 10.0, "slew_offset": 0.0},
    }
}
SHORT = {"task": {"time_limit": 3.0}}


@pytest.fixture
def at_target():
    return AT_TARGET


@pytest.fixture
def short():
    return SHORT
