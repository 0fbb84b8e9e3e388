"""Every code block of the docs runs (``codeblocks``), and the committed environment pages are the generator's.

Each Python block has a check in ``CHECKS`` of what it must have done; each
shell command is run (``COMMANDS``: with its sizes made small, then a check)
or named in ``NOT_RUN`` with the reason; each TOML block is checked against
what it describes (``TOML``). A block the tables do not know fails the
test, so that a new block of any page, a new page's included, is a decision
to run it. Training commands take a few thousand steps.
"""

from __future__ import annotations

import subprocess
import sys
import time
import tomllib
from collections.abc import Callable
from pathlib import Path

import pytest
from _pytest.mark import ParameterSet
from codeblocks import ROOT, Block, bind_last_expression, blocks, commands, environment, run_command, run_python, shrink
from conftest import tiny_preset

import cranegym

DOCS = ROOT / "docs"
sys.path.insert(0, str(DOCS / "_ext"))
import cranegym_pages  # noqa: E402  (docs/_ext is the docs build's, not a package)

PAGES = sorted(p for p in DOCS.rglob("*.md") if "_build" not in p.parts)
ALL = [block for page in PAGES for block in blocks(page)]
PREAMBLE = "import cranegym\n"
# The docs' sizes are real runs'; the tests shrink these, each exactly once in its block.
SMALLER = {
    "docs/tutorials/train.md:python:0": {"timesteps=4_000_000": "timesteps=2_048"},
    "docs/tutorials/train.md:python:1": {"CraneVecEnv(64,": "CraneVecEnv(4,", "n_steps=256": "n_steps=64", "learn(100_000)": "learn(256)"},
    "docs/tutorials/evaluate.md:python:0": {"episodes=500": "episodes=8"},
    "docs/tutorials/evaluate.md:python:1": {"episodes=100": "episodes=8"},
    "docs/tutorials/residual.md:python:1": {"episodes=50": "episodes=8"},
    "docs/tutorials/ray.md:python:0": {
        "num_env_runners=2, num_envs_per_env_runner=64": "num_env_runners=0, num_envs_per_env_runner=4",
        "train_batch_size_per_learner=8192": "train_batch_size_per_learner=256, minibatch_size=128, num_epochs=1",
        "range(10)": "range(2)",
    },
}
# What each Python block must have done, checked after it in the same interpreter.
CHECKS = {
    "docs/guide.md:python:0": "assert _.num_envs == 64 and _.config['name'] == 'tower_crane' and _.config['task']['time_limit'] == 45.0\n"
    "assert _.config['randomize']['payload_mass'] == {'loguniform': [500.0, 1.0e4]}\n",
    "docs/tutorials/train.md:python:0": "import pathlib\n"
    "assert result['timesteps'] >= 2048 and pathlib.Path('runs/polar_lr/policy.json').is_file()\n"
    "assert result['selection'] and preset['hyperparameters']['learning_rate'] == 2.0e-4\n",
    "docs/tutorials/train.md:python:1": "assert model.num_timesteps >= 256 and venv.num_envs == 4\n",
    "docs/tutorials/evaluate.md:python:0": "assert len(lines) == 2 and 0 <= won <= 2 and results.controllers[-1] == 'agent'\n",
    "docs/tutorials/evaluate.md:python:1": "assert results.get('nominal', 'still').column('success_rate').mean() == 0.0\n"
    "assert results.get('nominal', 'zv').column('success_rate').mean() == 1.0\n",
    "docs/tutorials/residual.md:python:0": "assert info['is_success'] and 10.0 < info['episode_time'] < 60.0\n",
    "docs/tutorials/residual.md:python:1": "assert all(results.get('nominal', n).column('success_rate').mean() == 1.0\n"
    "           for n in ('agent', 'zv'))\n",
    "docs/tutorials/serve.md:python:0": "assert observations.shape == (64, 22)\n",
    "docs/tutorials/serve.md:python:1": "assert observations.shape == (16, 22)\n",
    # RLlib trained on the native batch (the local env runner samples when there are no remote ones).
    "docs/tutorials/ray.md:python:0": "assert algo.iteration == 2 and type(algo.env_runner.env.unwrapped).__name__ == 'CraneVectorEnv'\n",
}
# The environment pages' Arguments: each makes its env on the page's preset.
for page in PAGES:
    if page.parent.name == "presets":
        CHECKS[f"{page.relative_to(ROOT)}:python:0"] = f"assert env.unwrapped.config['name'] == {page.stem!r}\n"
    elif page.parent.name == "environments" and page.stem != "index":
        CHECKS[f"{page.relative_to(ROOT)}:python:0"] = "assert env.unwrapped.config['task']['time_limit'] == 60.0\n"
# Shell commands that run, with their sizes made small, and what each must leave behind.
COMMANDS: dict[str, tuple[dict[str, str], Callable[[Path, subprocess.CompletedProcess[str]], bool]]] = {
    "python -m agents.train --preset polar_residual --timesteps 4_000_000 --out runs/polar": (
        {"4_000_000": "2048"},
        lambda cwd, done: (cwd / "runs/polar/policy.json").is_file(),
    ),
    "python -m agents.train --resume runs/polar": ({}, lambda cwd, done: "the run is complete" in done.stdout),
    "cranegym evaluate --suites nominal initial_sway --controllers zv lqr assets/polar_residual/policy.json --episodes 500 "
    "--out results/mine": (
        {"500": "8"},
        lambda cwd, done: "### initial_sway" in done.stdout and (cwd / "results/mine/results.csv").is_file(),
    ),
    "python -m agents.train --preset polar_residual --timesteps 4_000_000 --out runs/residual": (
        {"4_000_000": "2048"},
        lambda cwd, done: (cwd / "runs/residual/policy.json").is_file(),
    ),
    "cranegym evaluate --suites nominal --controllers zv runs/residual --episodes 500 --out results/residual": (
        {"500": "8"},
        lambda cwd, done: (cwd / "results/residual/results.md").is_file(),
    ),
    # The tutorial's search space (its [tune] block) over conftest's tiny preset, one trial.
    "python -m agents.tune --preset ppo --samples 8": (
        {"--preset ppo": "--preset tiny.toml", "--samples 8": "--samples 1 --out tune"},
        lambda cwd, done: (
            "Best configuration: {'hyperparameters.learning_rate'" in done.stdout and any((cwd / "tune").rglob("policy.json"))
        ),
    ),
}
# `cranegym serve` serves until stopped: test_serve_tutorial starts it.
SERVE = "cranegym serve --service cranegym --threads 2"
NOT_RUN = {
    "pip install": "installs from the network; make install did it for this suite",
}


def checked(block: Block) -> bool:
    if block.language == "python":
        return block.name in CHECKS
    if block.language == "bash":
        return all(c in COMMANDS or c == SERVE or any(c.startswith(p) for p in NOT_RUN) for c in commands(block.code))
    return block.name in TOML


def ppo_search_space(block: Block) -> None:
    preset = tomllib.loads((ROOT / "configs" / "train" / "ppo.toml").read_text())
    assert tomllib.loads(block.code) == {"tune": preset["tune"]}, "the tutorial's [tune] table is configs/train/ppo.toml's"


def curriculum_applies(block: Block) -> None:
    stages = tomllib.loads(block.code)["curriculum"]
    assert [s["timestep"] for s in stages] == sorted(s["timestep"] for s in stages)
    # The first stage's short moves: every next episode's target trolley radius in its range.
    low, high = stages[0]["change"]["task.target.trolley"]["uniform"]
    envs = cranegym.CraneVectorEnv(8)
    envs.set_task(stages[0]["change"])  # validated as a config: a bad key raises
    envs.reset(seed=0)
    assert all(low <= envs.episode(i)["target"][1] <= high for i in range(8))
    for stage in stages[1:]:
        envs.set_task(stage["change"])


TOML: dict[str, Callable[[Block], None]] = {
    "docs/tutorials/ray.md:toml:0": ppo_search_space,
    "docs/training.md:toml:0": curriculum_applies,
}


def test_every_code_block_of_the_docs_is_run_or_said_why_not():
    unknown = [block.name for block in ALL if not checked(block)]
    assert not unknown, f"blocks without a check in tests/test_docs.py: {unknown}"
    # Every entry of the tables still stands in the docs.
    names = {block.name for block in ALL}
    assert set(CHECKS) <= names and set(SMALLER) <= names and set(TOML) <= names
    shown = {c for block in ALL if block.language == "bash" for c in commands(block.code)}
    assert set(COMMANDS) | {SERVE} <= shown


def on_ray(name: str) -> ParameterSet:
    """A case of the Ray tutorial joins the tests that start a Ray instance, in one worker (tests/conftest.py)."""
    return pytest.param(name, marks=pytest.mark.xdist_group("ray")) if "tutorials/ray.md" in name else pytest.param(name)


@pytest.mark.parametrize("name", [on_ray(n) for n in sorted(CHECKS) if "tutorials/serve.md" not in n])
def test_python_block_runs(name: str, tmp_path: Path) -> None:
    block = next(b for b in ALL if b.name == name)
    # The environment page's Arguments open a config file of the user's.
    (tmp_path / "my_crane.toml").write_text('base = "polar_crane"\n')
    code = bind_last_expression(shrink(block.code, SMALLER.get(name, {}), name))
    run_python(PREAMBLE + code + CHECKS[name], tmp_path)


@pytest.mark.parametrize("page", [on_ray(str(p.relative_to(ROOT))) for p in sorted({b.path for b in ALL if b.language == "bash"})])
def test_shell_commands_run(page: str, tmp_path: Path) -> None:
    # A page's commands run in order in one folder: a resume finds the run its page trained.
    search_space = next(b for b in ALL if b.name == "docs/tutorials/ray.md:toml:0").code
    (tmp_path / "tiny.toml").write_text(
        tiny_preset(1024).replace("[hyperparameters]", "log_std_init = -2.0\n[hyperparameters]", 1) + search_space
    )
    for block in (b for b in ALL if b.path == ROOT / page and b.language == "bash"):
        for command in commands(block.code):
            if command not in COMMANDS:
                continue
            smaller, check = COMMANDS[command]
            done = run_command(shrink(command, smaller, command), tmp_path)
            assert check(tmp_path, done), f"{command}\n{done.stdout[-2000:]}"


def test_serve_tutorial(tmp_path: Path) -> None:
    # The command serves under the tutorial's name, made this run's own; the tutorial's client connects to it.
    service = f"cranegym-docs-{time.monotonic_ns()}"
    argv = [sys.executable, "-m", "cranegym", *SERVE.split()[1:]]
    server = subprocess.Popen([*argv[:5], service, *argv[6:]], cwd=tmp_path, env=environment(), stderr=subprocess.PIPE, text=True)
    try:
        for _ in range(100):
            try:
                cranegym.server_status(service, timeout=0.1)
                break
            except cranegym.RemoteError:
                assert server.poll() is None, server.stderr.read() if server.stderr else ""
        for name in ("docs/tutorials/serve.md:python:0", "docs/tutorials/serve.md:python:1"):
            block = next(b for b in ALL if b.name == name)
            code = block.code.replace('service="cranegym"', f"service={service!r}")
            code = code.replace('server_status("cranegym")', f"server_status({service!r})")
            run_python(PREAMBLE + code + CHECKS[name], tmp_path)
    finally:
        server.terminate()
        server.wait(timeout=30)


@pytest.mark.parametrize("name", sorted(TOML))
def test_toml_block_is_what_it_says(name: str) -> None:
    TOML[name](next(b for b in ALL if b.name == name))


def test_the_environment_pages_are_the_generators():
    # The pages are committed, so that they read on the repository's own web view; the build writes them afresh.
    expected = {"index.md": cranegym_pages.index_page(cranegym.presets())}
    docs = cranegym_pages.field_docs()
    for env_id in cranegym_pages.ids():
        expected[f"{cranegym_pages.page_name(env_id)}.md"] = cranegym_pages.id_page(env_id, cranegym.presets(), docs)
    for preset in cranegym.presets():
        expected[f"presets/{preset}.md"] = cranegym_pages.preset_page(preset, docs)
    committed = {str(p.relative_to(cranegym_pages.OUT)): p.read_text() for p in cranegym_pages.OUT.rglob("*.md")}
    stale = sorted(name for name in expected.keys() | committed.keys() if expected.get(name) != committed.get(name))
    assert not stale, f"docs/environments/ is stale in {stale}: run python docs/_ext/cranegym_pages.py"
    # Every registered id and every preset has its page, with Gymnasium's sections.
    for env_id in cranegym_pages.ids():
        page = expected[f"{cranegym_pages.page_name(env_id)}.md"]
        assert all(f"\n## {section}\n" in page for section in cranegym_pages.SECTIONS), env_id
    for preset in cranegym.presets():
        assert f"# Preset `{preset}`" in expected[f"presets/{preset}.md"]
