"""Every Python block of the README runs, as written but for the sizes below.

Each block runs in a fresh interpreter in an empty folder, so that it sees
only what ``import cranegym`` gives (the README's ``cranegym.evaluation``
after a bare ``import cranegym`` among it). Blocks after the quick start
continue its session: they get its ``import cranegym`` and nothing else.
"""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest

import cranegym

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCKS = re.findall(r"^```python\n(.*?)^```$", README.read_text(), flags=re.MULTILINE | re.DOTALL)
# The README's sizes are a real run's; the test shrinks only these. Each
# must stand in exactly one block, exactly once, or the test fails, so that
# a change of the README is a change of this table.
SMALLER = {
    "cranegym.CraneVecEnv(16, seed=0)": "cranegym.CraneVecEnv(2, seed=0)",
    "learn(200_000)": "learn(4_096)",
    "episodes=1000": "episodes=8",
    "num_env_runners=2, num_envs_per_env_runner=64": "num_env_runners=0, num_envs_per_env_runner=4",
    "train_batch_size_per_learner=8192": "train_batch_size_per_learner=256, minibatch_size=128, num_epochs=1",
    "range(10)": "range(2)",
}
# What each block must have done, checked after it in the same interpreter.
CHECKS = {
    0: 'assert states.shape == (101, 10) and states.dtype.name == "float64"\n'
    'assert [(o.suite, o.controller) for o in results.outcomes][:2] == [("nominal", "unshaped"), ("nominal", "zv")]\n',
    # Both constructors opened a session (the private server has stopped since).
    1: "assert venv.num_envs == 64\n",
    # RLlib trained on the native batch (the local env runner samples when there are no remote ones).
    2: "assert algo.iteration == 2 and type(algo.env_runner.env.unwrapped).__name__ == 'CraneVectorEnv'\n",
    # The block is one expression: the REPL's `_` holds the env it built.
    3: "assert _.num_envs == 64 and _.config['name'] == 'tower_crane' and _.config['task']['time_limit'] == 45.0\n"
    "assert _.config['randomize']['payload_mass'] == {'loguniform': [500.0, 1.0e4]}\n",
}
PRELUDE = "import cranegym\n"


def bind_last_expression(code: str) -> str:
    """``code`` with its last statement, if a bare expression, bound to ``_`` (as the REPL does), so that a check can read it."""
    last = ast.parse(code).body[-1]
    if not isinstance(last, ast.Expr):
        return code
    lines = code.splitlines(keepends=True)
    start = sum(len(line) for line in lines[: last.lineno - 1]) + last.col_offset
    return code[:start] + "_ = " + code[start:]


@pytest.fixture(scope="module")
def service() -> Iterator[str]:
    """The server the README's ``cranegym serve --service cranegym`` starts, under a name of this run's own."""
    with cranegym.server(threads=1) as name:
        yield name


def test_the_readme_has_the_blocks_this_test_knows():
    assert len(BLOCKS) == len(CHECKS)
    for old in SMALLER:
        assert sum(block.count(old) for block in BLOCKS) == 1, old


@pytest.mark.parametrize("index", range(len(BLOCKS)))
def test_readme_block_runs(index: int, service: str, tmp_path: Path) -> None:
    code = BLOCKS[index]
    for old, new in SMALLER.items():
        code = code.replace(old, new)
    # The README's server is the one `cranegym serve --service cranegym` starts.
    code = code.replace('service="cranegym"', f"service={service!r}")
    prelude = "" if index == 0 else PRELUDE
    code = bind_last_expression(code)
    done = subprocess.run([sys.executable, "-c", prelude + code + CHECKS[index]], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    if index == 0:
        # `print(cranegym.evaluation.markdown(results))`: a table per suite asked for.
        assert "### nominal" in done.stdout and "### tower" in done.stdout and "| zvd |" in done.stdout
