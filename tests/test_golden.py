"""Golden trajectories: each registered id, on each preset it can load, reproduces its committed trajectory.

An id's version promises its learning results (docs/versioning.md): the
same seed and actions give the same observations, rewards, episode ends
and infos. Each ``(id, preset)`` pair has a trajectory under
``tests/golden/<id name>/<preset>.npz``, recorded once when the version is
released: 800 steps from ``reset(seed=0)``, resetting (unseeded) when an
episode ends, of random actions each held for 20 steps (so that the crane
swings, settles and hits its limits, not only jitters).

- On the machine kind that recorded it (the same architecture, C library
  and CPU model) the replay is bit-exact.
- On another CPU the sines and cosines are the same bits (the ``libm``
  crate), but ``exp``, ``tanh`` and ``atan2`` come from the platform's C
  library, which may round the last bit differently. Perturbing an initial
  coordinate by one ulp grows the state's difference at most 28 times over
  a 60 s move (``cranegym.simulate``, every coordinate, on the polar
  crane), so ulp-level differences stay near 1e-14 of each quantity's
  scale; the tolerance is ``TOLERANCE`` = 1e-9 of each column's largest
  magnitude, and the episode ends and their causes must be equal.

A change that fails this test changes learning results: it needs a new
version of the ids (a new id version with its own recorded trajectories,
and an entry in CHANGELOG.md), never a re-recording of a released one.
``python tests/test_golden.py --record`` writes the trajectories that are
missing and refuses to overwrite one.
"""

from __future__ import annotations

import platform
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import pytest

import cranegym

GOLDEN = Path(__file__).resolve().parent / "golden"
STEPS, HOLD, SEED = 800, 20, 0
TOLERANCE = 1e-9
# The episode ends and their causes: equal on every machine.
DISCRETE = ("terminated", "truncated", "info_cause", "info_is_success", "info_episode_length", "info_task_version")
IDS = sorted(env_id for env_id in gym.registry if env_id.startswith("cranegym/"))
PAIRS = [(env_id, preset) for env_id in IDS for preset in cranegym.presets()]


def machine_kind() -> str:
    """The architecture, C library and CPU model: where a replay must be bit-exact."""
    model = ""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.is_file():
        model = next((line.split(":", 1)[1].strip() for line in cpuinfo.read_text().splitlines() if line.startswith("model name")), "")
    return f"{platform.machine()}, {' '.join(platform.libc_ver())}, {model or platform.processor()}"


def path_of(env_id: str, preset: str) -> Path:
    return GOLDEN / env_id.removeprefix("cranegym/") / f"{preset}.npz"


def trajectory(env_id: str, preset: str, actions: np.ndarray | None = None) -> dict[str, np.ndarray]:
    """The id's env on ``preset`` under ``actions`` (by default the recording's: held random actions) from ``reset(seed=SEED)``."""
    env = gym.make(env_id, config=preset)
    crane = env.unwrapped
    assert isinstance(crane, cranegym.CraneEnv)
    if actions is None:
        rng = np.random.default_rng(SEED)
        shape = (STEPS // HOLD, *(env.action_space.shape or ()))
        actions = np.repeat(rng.uniform(-1.0, 1.0, shape), HOLD, axis=0).astype(np.float32)
    observation, _ = env.reset(seed=SEED)
    rows: dict[str, list[Any]] = {"observation": [observation], "state": [crane.crane_state]}
    for action in actions:
        observation, reward, terminated, truncated, info = env.step(action)
        for key, value in {"reward": reward, "terminated": terminated, "truncated": truncated}.items():
            rows.setdefault(key, []).append(value)
        for key, value in info.items():
            rows.setdefault(f"info_{key}", []).append(value)
        if terminated or truncated:
            observation, _ = env.reset()
        rows["observation"].append(observation)
        rows["state"].append(crane.crane_state)
    env.close()
    return {"actions": actions, **{key: np.asarray(values) for key, values in rows.items()}}


def test_every_registered_id_and_preset_has_a_golden_trajectory_and_no_other_is_kept():
    missing = [str(path_of(*pair).relative_to(GOLDEN)) for pair in PAIRS if not path_of(*pair).is_file()]
    assert not missing, f"no golden trajectory for {missing}: record them with `python tests/test_golden.py --record`"
    kept = {path.relative_to(GOLDEN) for path in GOLDEN.glob("*/*.npz")}
    assert kept == {path_of(*pair).relative_to(GOLDEN) for pair in PAIRS}, "golden trajectories of ids or presets that are not registered"


def compare(got: dict[str, np.ndarray], expected: dict[str, np.ndarray], exact: bool, where: str) -> None:
    """Asserts ``got`` is the golden ``expected``: bit for bit if ``exact``, else within ``TOLERANCE`` with the episode ends equal."""
    assert sorted(got) == sorted(expected), f"{where}: the trajectory's fields (the info's keys) changed"
    for key in DISCRETE:
        np.testing.assert_array_equal(got[key], expected[key], err_msg=f"{where}: {key}")
    for key, value in expected.items():
        if exact or value.dtype.kind not in "f":
            np.testing.assert_array_equal(got[key], value, err_msg=f"{where}: {key}, bit for bit")
        else:
            scale = np.abs(value).max(axis=0) if value.size else 0.0
            assert np.all(np.abs(got[key] - value) <= TOLERANCE * scale), f"{where}: {key} beyond {TOLERANCE} of its scale"


def golden(env_id: str, preset: str) -> tuple[dict[str, np.ndarray], str]:
    """The recorded trajectory and the machine kind that recorded it."""
    with np.load(path_of(env_id, preset)) as file:
        expected = {key: file[key] for key in file.files}
    return expected, str(expected.pop("machine_kind"))


@pytest.mark.parametrize(("env_id", "preset"), PAIRS)
def test_the_trajectory_is_the_golden_one(env_id: str, preset: str) -> None:
    if not path_of(env_id, preset).is_file():
        pytest.fail(f"no golden trajectory {path_of(env_id, preset)}")
    expected, recorded_on = golden(env_id, preset)
    compare(trajectory(env_id, preset, expected["actions"]), expected, recorded_on == machine_kind(), f"{env_id} on {preset}")


def test_a_changed_step_fails_both_comparisons():
    # The checks are sharp: a thousandth more trolley command in one step moves the trajectory
    # beyond the other CPUs' tolerance too, and the steps before it stay bit for bit.
    env_id, preset = PAIRS[0]
    expected, _ = golden(env_id, preset)
    actions = expected["actions"].copy()
    actions[100, 1] *= 1.001
    changed = trajectory(env_id, preset, actions)
    changed["actions"] = expected["actions"]
    np.testing.assert_array_equal(changed["observation"][:101], expected["observation"][:101])
    for exact in (True, False):
        with pytest.raises(AssertionError, match="observation|state|reward"):
            compare(changed, expected, exact, "changed")
    compare(trajectory(env_id, preset, expected["actions"]), expected, False, "the tolerance accepts the exact replay")


def record() -> None:
    """Writes the missing golden trajectories (never over a recorded one)."""
    for env_id, preset in PAIRS:
        path = path_of(env_id, preset)
        if path.exists():
            print(f"kept {path} (a released trajectory is never recorded again)")
            continue
        path.parent.mkdir(parents=True, exist_ok=True)
        fields: dict[str, Any] = {"machine_kind": np.array(machine_kind()), **trajectory(env_id, preset)}
        np.savez_compressed(path, **fields)
        print(f"recorded {path}")


if __name__ == "__main__":
    if sys.argv[1:] != ["--record"]:
        sys.exit("usage: python tests/test_golden.py --record")
    record()
