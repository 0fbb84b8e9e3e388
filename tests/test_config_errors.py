"""Config errors name the user's own input (issue 17): a file's path, line
and key, or an override's key path as it was passed — never a line of the
document merged from the preset, the file and the overrides."""

import re
from pathlib import Path

import pytest

import cranegym
from cranegym import CraneEnv


def config_error(call) -> str:
    with pytest.raises(cranegym.ConfigError) as info:
        call()
    return str(info.value)


def test_a_typo_in_a_file_names_the_file_and_its_own_line(tmp_path: Path) -> None:
    path = tmp_path / "typo.toml"
    path.write_text('base = "polar_crane"\n[task]\ntime_limt = 60\n')
    message = config_error(lambda: CraneEnv(config=str(path)))
    assert f"invalid configuration in `{path}`" in message
    assert re.findall(r"line (\d+)", message) == ["3"], message
    assert "3 | time_limt = 60" in message
    assert "unknown field `time_limt`" in message and "`time_limit`" in message


@pytest.mark.parametrize(
    ("overrides", "path", "value"),
    [
        ({"crane": {"gravity": "9.81"}}, "crane.gravity", '"9.81"'),
        ({"task.time_limit": "x"}, "task.time_limit", '"x"'),
        ({"task": {"reward.swing_weight": "heavy"}}, "task.reward.swing_weight", '"heavy"'),
    ],
)
def test_a_wrongly_typed_override_names_its_key_path(overrides: dict, path: str, value: str) -> None:
    message = config_error(lambda: CraneEnv(**overrides))
    assert "invalid configuration in the overrides" in message
    assert f"in `{path}`" in message and value in message and "expected f64" in message, message
    assert "polar_crane" not in message and "line" not in message, message


def test_an_error_in_a_base_chain_names_the_file_that_has_it(tmp_path: Path) -> None:
    parent = tmp_path / "parent.toml"
    parent.write_text('base = "polar_crane"\n[drives.slew]\nkind = "hydraulic"\n')
    child = tmp_path / "child.toml"
    child.write_text(f'base = "{parent}"\n[task]\ntime_limit = 30.0\n')
    message = config_error(lambda: cranegym.load_config(str(child), {}))
    assert f"invalid configuration in `{parent}`" in message and str(child) not in message
    assert re.findall(r"line (\d+)", message) == ["3"], message
    assert "unknown variant `hydraulic`, expected `kinematic` or `force`" in message


def test_a_valid_file_over_a_base_loads_as_the_preset_with_that_layer(tmp_path: Path) -> None:
    layer = {
        "crane": {"payload_mass": 8.0e3},
        "task": {"time_limit": 30.0, "reward": {"swing_weight": 2.0}},
        "drives": {"slew": {"kind": "kinematic"}},
    }
    path = tmp_path / "over_base.toml"
    path.write_text(
        'base = "tower_crane"\n[crane]\npayload_mass = 8.0e3\n[task]\ntime_limit = 30.0\n'
        '[task.reward]\nswing_weight = 2.0\n[drives.slew]\nkind = "kinematic"\n'
    )
    from_file = cranegym.load_config(str(path), {})
    merged = cranegym.load_config("tower_crane", layer)
    assert from_file == merged
    preset = cranegym.load_config("tower_crane", {})
    assert from_file["task"]["time_limit"] == 30.0 != preset["task"]["time_limit"]
    assert from_file["drives"]["slew"] == {**preset["drives"]["slew"], "kind": "kinematic"}
    assert "payload_mass" not in from_file["randomize"]
