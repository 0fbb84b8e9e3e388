"""Messages about the user's own input, and a package layout without import cycles."""

import ast
import graphlib
import subprocess
import sys
from pathlib import Path
from typing import Any

import gymnasium as gym
import pytest
from gymnasium.vector import AutoresetMode

import cranegym
from agents import train
from cranegym import ConfigError, CraneEnv, CraneVecEnv, CraneVectorEnv, RemoteVecEnv, RemoteVectorEnv, evaluation, merge_overrides

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "bindings" / "python" / "python"
# A dotted key whose section is misspelt (typed for **: the front ends' other parameters are not dicts).
MISSPELT_SECTION: dict[str, Any] = {"tsk.time_limit": 3.0}


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda: CraneVectorEnv(8, num_env=8), "unknown argument `num_env` of CraneVectorEnv; did you mean `num_envs`?"),
        (lambda: CraneVecEnv(4, seeds=3), "unknown argument `seeds` of CraneVecEnv; did you mean `seed`?"),
        (lambda: CraneEnv(rendermode="rgb_array"), "unknown argument `rendermode` of CraneEnv; did you mean `render_mode`?"),
        (lambda: CraneEnv(**MISSPELT_SECTION), "unknown argument `tsk.time_limit` of CraneEnv; did you mean `task.time_limit`?"),
        (lambda: CraneVectorEnv(2, randomise={}), "unknown argument `randomise` of CraneVectorEnv; did you mean `randomize`?"),
        # A misspelt section, once the config loader's `unknown field` (tests/test_envs.py).
        (lambda: CraneEnv(tasks={}), "unknown argument `tasks` of CraneEnv; did you mean `task`?"),
        # Refused before any connection: no server needed.
        (lambda: RemoteVectorEnv(2, service="none", spin=10), "unknown argument `spin` of RemoteVectorEnv; did you mean `spin_us`?"),
        (lambda: RemoteVecEnv(2, service="none", timeot=1.0), "unknown argument `timeot` of RemoteVecEnv; did you mean `timeout`?"),
    ],
)
def test_an_unknown_keyword_is_an_unknown_argument_with_the_closest_parameter_or_section(make, message):
    with pytest.raises(TypeError) as error:
        make()
    assert str(error.value) == message


def test_gymnasium_front_doors_report_the_unknown_argument():
    with pytest.raises(TypeError, match="unknown argument `rendermode` of CraneEnv; did you mean `render_mode`"):
        gym.make("cranegym/PolarCrane-v0", rendermode="rgb_array")
    with pytest.raises(TypeError) as error:
        gym.make_vec("cranegym/PolarCrane-v0", 2, vectorization_mode="vector_entry_point", max_episode_steps=50)
    instead = 'set the time limit in seconds with `task={"time_limit": ...}`'
    assert str(error.value) == f"unknown argument `max_episode_steps` of CraneVectorEnv; {instead}"


def test_a_keyword_like_nothing_lists_the_parameters_and_sections():
    with pytest.raises(TypeError) as error:
        CraneEnv(zzzz=1)
    assert str(error.value) == (
        "unknown argument `zzzz` of CraneEnv; expected a parameter (config, render_mode), "
        "a config section (crane, drives, sim, task, disturbance, randomize) or a dotted key (`task.time_limit`)"
    )


HOOK = {"hook_mass": 1.0e4}
KAIMAL = {"mean_speed": 5.0, "spectrum": "kaimal"}


@pytest.mark.parametrize(
    ("overrides", "field", "value", "allowed"),
    [
        ({"crane": {"hook_mass": -1.0}}, "crane.hook_mass", "-1", "a mass >= 0 kg"),
        ({"crane": {"hook_mass": float("inf")}}, "crane.hook_mass", "inf", "a finite number"),
        ({"crane": {**HOOK, "rigging_length": 25.0}}, "crane.rigging_length", "25", "a length in [0, 20] m"),
        ({"crane": {**HOOK, "rigging_length": -1.0}}, "crane.rigging_length", "-1", "a length in [0, 20] m"),
        ({"crane": {"rigging_length": 2.0}}, "crane.hook_mass", "0", "a mass > 0 kg under rigging (rigging_length = 2 m)"),
        # A drawn rigging out of range is named, not the step that could not resolve its shortest length.
        (
            {"crane": HOOK, "randomize": {"rigging_length": {"uniform": [1.0, 30.0]}}},
            "randomize.rigging_length (as crane.rigging_length)",
            "30",
            "a length in [0, 20] m",
        ),
        (
            {"crane": HOOK, "randomize": {"rigging_length": {"uniform": [0.0, 3.0]}}},
            "randomize.rigging_length",
            "a distribution over [0, 3] m",
            "rigging lengths all > 0 (the hook model in every episode) or all 0",
        ),
        (
            {"crane": HOOK, "randomize": {"rigging_length": {"choice": [0.0, 2.0]}}},
            "randomize.rigging_length",
            "a distribution over [0, 2] m",
            "rigging lengths all > 0 (the hook model in every episode) or all 0",
        ),
        ({"randomize": {"hook_mass": {"uniform": [-5.0, 1.0e3]}}}, "randomize.hook_mass (as crane.hook_mass)", "-5", "a mass >= 0 kg"),
        (
            {"crane": {"hook_mass": 1.0e3, "rigging_length": 1.0e-7}},
            "sim.dt",
            "0.1",
            "RK4 needs 10 substeps per period of the hook block's fast swing",
        ),
        ({"disturbance": {"wind": KAIMAL}}, "disturbance.wind.length_scale", "none", 'a length scale > 0 m for spectrum = "kaimal"'),
        (
            {"disturbance": {"wind": {**KAIMAL, "length_scale": -10.0}}},
            "disturbance.wind.length_scale",
            "-10",
            "a finite length scale > 0 m",
        ),
        (
            {"disturbance": {"wind": {**KAIMAL, "mean_speed": 0.0, "length_scale": 100.0}}},
            "disturbance.wind.mean_speed",
            "0",
            "mean speeds > 0 m/s under a turbulence spectrum",
        ),
        ({"disturbance": {"wind": {"intensity": -0.1}}}, "disturbance.wind.intensity", "-0.1", "a ratio sigma_u / U in [0, 1]"),
        ({"disturbance": {"wind": {"intensity": 1.5}}}, "disturbance.wind.intensity", "1.5", "a ratio sigma_u / U in [0, 1]"),
        ({"disturbance": {"wind": {"mean_speed": -1.0}}}, "disturbance.wind.mean_speed", "-1", "speeds in [0, 100] m/s"),
        (
            {"disturbance": {"wind": {"mean_speed": {"uniform": [2.0, 150.0]}}}},
            "disturbance.wind.mean_speed",
            "a distribution over [2, 150]",
            "speeds in [0, 100] m/s",
        ),
        ({"disturbance": {"wind": {"payload_area": -2.0}}}, "disturbance.wind.payload_area", "-2", "a finite number >= 0"),
        ({"disturbance": {"push": {"rate": -1.0}}}, "disturbance.push.rate", "-1", "a rate in [0, 1 / sim.dt] = [0, 10] pushes per second"),
        ({"disturbance": {"push": {"magnitude": -5.0}}}, "disturbance.push.magnitude", "-5", "impulses in [0, 1e7] N s"),
        (
            {"disturbance": {"push": {"magnitude": {"uniform": [-5.0, 3.0]}}}},
            "disturbance.push.magnitude",
            "a distribution over [-5, 3]",
            "impulses in [0, 1e7] N s",
        ),
    ],
)
def test_a_bad_parameter_names_the_field_the_value_and_the_allowed_range(overrides, field, value, allowed):
    with pytest.raises(ConfigError) as error:
        CraneVectorEnv(1, **overrides)
    message = str(error.value)
    assert message.startswith(f"invalid value for `{field}`: expected ") and message.endswith(f", got {value}"), message
    assert allowed in message, message


def test_an_unknown_wind_spectrum_names_the_field_the_value_and_the_spectra():
    with pytest.raises(ConfigError) as error:
        CraneVectorEnv(1, disturbance={"wind": {"spectrum": "von_karman"}})
    message = str(error.value)
    assert "unknown variant `von_karman`, expected one of `none`, `dryden`, `kaimal`" in message
    assert message.endswith("in `disturbance.wind.spectrum`"), message


def test_sections_and_dotted_keys_reach_the_config_and_an_unknown_key_inside_stays_its_error():
    dotted: dict[str, Any] = {"task.time_limit": 7.0}
    env = CraneEnv(**dotted, sim={"substeps": 3})
    assert (env.config["task"]["time_limit"], env.config["sim"]["substeps"]) == (7.0, 3)
    with pytest.raises(ConfigError, match="unknown field `time_limitt`, expected one of `time_limit`"):
        CraneEnv(task={"time_limitt": 3.0})


@pytest.mark.parametrize("mode", list(AutoresetMode))
def test_autoreset_mode_takes_the_enum_its_value_and_its_name(mode):
    for given in (mode, mode.value, mode.name, mode.name.lower()):
        assert CraneVectorEnv(1, autoreset_mode=given).autoreset_mode is mode


def test_an_unknown_autoreset_mode_names_the_value_and_the_allowed_ones():
    with pytest.raises(ValueError) as error:
        CraneVectorEnv(1, autoreset_mode="sometimes")
    message = str(error.value)
    assert message.startswith("invalid value for `autoreset_mode`") and message.endswith("got 'sometimes'")
    assert all(repr(m.value) in message and repr(m.name) in message for m in AutoresetMode)


def test_evaluate_takes_suites_by_keyword_and_results_have_a_short_repr():
    results = evaluation.evaluate(controllers=["zv"], suites=["nominal"], episodes=2, seed=4)
    assert results.suites == ["nominal"]
    assert repr(results) == "Results(suites=['nominal'], controllers=['zv'], episodes=2, seed=4)"


@pytest.mark.parametrize(
    ("call", "argument"),
    [
        (lambda: evaluation.evaluate(["zv"], "nominal", episodes=2), "suites"),
        (lambda: evaluation.evaluate("zv", ["nominal"], episodes=2), "controllers"),
        (lambda: evaluation.sensitivity("zv", [0.0], episodes=2), "controllers"),
    ],
)
def test_a_bare_string_for_a_list_of_names_is_refused(call, argument):
    with pytest.raises(TypeError, match=rf"invalid value for `{argument}`: expected a list of names, got the string '\w+'; use \['\w+'\]"):
        call()


def test_merge_overrides_returns_nested_sections_later_layers_winning():
    merged = merge_overrides({"task.time_limit": 3.0, "sim": {"substeps": 2}}, {"task": {"time_limit": 5.0, "axes": "all"}})
    assert merged == {"task": {"time_limit": 5.0, "axes": "all"}, "sim": {"substeps": 2}}
    assert cranegym.load_config("polar_crane", merged)["task"]["time_limit"] == 5.0


def test_train_help_lists_the_presets_and_names_the_recommended_ones(capsys):
    with pytest.raises(SystemExit):
        train.main(["--help"])
    text = capsys.readouterr().out
    presets = sorted(p.stem for p in (ROOT / "configs" / "train").glob("*.toml"))
    assert f"presets (configs/train/): {', '.join(presets)}; recommended: polar_residual, tower_residual" in text
    assert "cranegym.evaluation.evaluate" in text and "``cranegym.evaluate``" not in text


def test_evaluate_help_lists_the_suites_and_controllers_with_their_defaults(capsys):
    from cranegym.cli import main

    with pytest.raises(SystemExit):
        main(["evaluate", "--help"])
    text = " ".join(capsys.readouterr().out.split())  # argparse wraps the lines
    assert f"scenario suites, of: {', '.join(evaluation.suites())} (default: ['nominal'])" in text
    assert f"built-in controllers ({', '.join(evaluation.BASELINES)})" in text
    assert f"(default: {list(evaluation.RUST_OPERATORS)})" in text


def test_a_pipe_closed_early_ends_quietly():
    # The reader has exited before the CLI writes (`cranegym presets | head
    # -0`): its write meets a closed pipe; it ends with status 1, without a
    # traceback or "Exception ignored" on stderr.
    reader = subprocess.Popen(["true"], stdin=subprocess.PIPE)
    reader.wait()
    assert reader.stdin is not None
    writer = subprocess.run(
        [sys.executable, "-m", "cranegym", "presets"],
        stdout=reader.stdin,
        stderr=subprocess.PIPE,
        text=True,
        timeout=120,
    )
    reader.stdin.close()
    assert writer.stderr == "" and writer.returncode == 1


def module_files() -> dict[str, Path]:
    """Every module of the cranegym package (with the native module's stub) and of agents, by dotted name."""
    files = [*PACKAGE.glob("cranegym/**/*.py"), *PACKAGE.glob("cranegym/**/*.pyi"), *ROOT.glob("agents/**/*.py")]
    modules = {}
    for path in files:
        base = PACKAGE if path.is_relative_to(PACKAGE) else ROOT
        parts = path.relative_to(base).with_suffix("").parts
        modules[".".join(parts[:-1] if parts[-1] == "__init__" else parts)] = path
    return modules


def imported(module: str, path: Path, known: set[str]) -> set[str]:
    """The known modules one file imports anywhere: top level, in functions, under ``TYPE_CHECKING``."""
    package = module if path.stem == "__init__" else module.rpartition(".")[0]
    targets: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            targets.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            anchor = package.split(".")[: len(package.split(".")) - node.level + 1] if node.level else []
            base = ".".join([*anchor, *([node.module] if node.module else [])])
            # `from package import submodule` imports the submodule; `from module import name` the module.
            targets.update(f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names)
    return targets & known


def test_the_package_and_agents_have_no_import_cycle():
    modules = module_files()
    assert {"cranegym", "cranegym._native", "cranegym.evaluation.plots", "agents.train", "agents.bench.soak"} <= set(modules)
    graph = {name: imported(name, path, set(modules)) - {name} for name, path in modules.items()}
    try:
        graphlib.TopologicalSorter(graph).prepare()
    except graphlib.CycleError as error:
        pytest.fail(f"import cycle: {' -> '.join(error.args[1])}")
    assert "cranegym.evaluation.results" in graph["cranegym.evaluation.plots"], "the walk sees TYPE_CHECKING imports"
    assert "cranegym.evaluation.lqr" in graph["cranegym.evaluation.running"], "the walk sees function-level imports"


def test_agents_use_public_cranegym_names_only():
    private = []
    for path in ROOT.glob("agents/**/*.py"):
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            names: list[str] = []
            if isinstance(node, ast.Import):
                names = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and (node.module or "").startswith("cranegym"):
                names = [node.module or "", *(f"{node.module}.{alias.name}" for alias in node.names)]
            elif isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name) and node.value.id == "cranegym":
                names = [f"cranegym.{node.attr}"]
            private += [f"{path.relative_to(ROOT)}: {name}" for name in names if _is_private(name)]
    assert private == []


def _is_private(name: str) -> bool:
    """A ``cranegym`` name with a private part (``_native``, ``_read_line``); dunders such as ``__version__`` are public."""
    parts = name.split(".")
    return parts[0] == "cranegym" and any(p.startswith("_") and not p.endswith("__") for p in parts[1:])
