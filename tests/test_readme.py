"""The README: its blocks run, its tables are results/' own, and it stays a page for users.

The Python block runs as written but for the sizes in ``SMALLER``, in a
fresh interpreter in an empty folder (``codeblocks``); its shell commands
are the suite itself and the install (``NOT_RUN``). The verdict and
performance tables are what ``agents.readme`` makes of ``results/``, and the
verdict's reading of ``results.csv`` judges as the demo judges a live
evaluation.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pytest
from codeblocks import POLICY, ROOT, bind_last_expression, blocks, commands, run_python, shrink

from agents import readme
from agents.demo import AGENT, Score, best_classical, verdict
from cranegym import evaluation

README = ROOT / "README.md"
PYTHON = [b for b in blocks(README) if b.language == "python"]
BASH = [b for b in blocks(README) if b.language == "bash"]
# The README's sizes are a real run's; the test shrinks only these.
SMALLER = {"episodes=1000": "episodes=8"}
CHECKS = [
    "assert env.observation_space.shape == (22,) and envs.num_envs == 64 and type(envs).__name__ == 'CraneVectorEnv'\n"
    "assert results.suites == ['nominal'] and len(results.controllers) == 3\n"
    "assert results.get('nominal', 'zv').column('success_rate').mean() == 1.0\n",
]
# Shell commands the test does not run, and why.
NOT_RUN = {
    "make demo": "the main job: trains four agents for minutes",
    "make test": "this suite itself",
    "pip install": "installs from the network; make install did it for this suite",
}


def test_the_readme_has_the_blocks_this_test_knows():
    assert len(PYTHON) == len(CHECKS)
    assert {b.language for b in blocks(README)} == {"python", "bash"}
    for block in BASH:
        for command in commands(block.code):
            assert any(command.startswith(prefix) for prefix in NOT_RUN), f"{command!r}: run it in a test or say why not in NOT_RUN"


@pytest.mark.parametrize("index", range(len(PYTHON)))
def test_readme_block_runs(index: int, tmp_path: Path) -> None:
    code = bind_last_expression(shrink(PYTHON[index].code, SMALLER, PYTHON[index].name))
    done = run_python(code + CHECKS[index], tmp_path)
    # `print(cranegym.evaluation.markdown(results))`: the nominal table with its three controllers.
    assert "### nominal" in done.stdout and "| zv |" in done.stdout and "| lqr |" in done.stdout


def test_the_readme_is_a_page_for_users():
    text = README.read_text()
    assert len(text.encode()) <= 12_000, f"README.md is {len(text.encode())} bytes; at most 12 kB"
    # Measurements and history live in results/ and CHANGELOG.md: no commit hashes here.
    assert not re.findall(r"\b(?=[0-9a-f]*[a-f])(?=[0-9a-f]*[0-9])[0-9a-f]{7,40}\b", text)
    # The two commands at the top, the picture near it.
    assert text.index("make demo") < 1500 and text.index("make test") < 1500 and text.index("![") < 2500
    assert (ROOT / "assets" / "readme.gif").is_file() and (ROOT / POLICY).is_file()


@pytest.mark.parametrize("name", sorted(readme.TABLES))
def test_the_readme_tables_are_what_results_give(name: str) -> None:
    assert readme.block(README.read_text(), name) == readme.TABLES[name](), f"run python -m agents.readme to refresh the {name} table"


def test_the_verdict_read_from_results_csv_is_the_live_one(tmp_path: Path) -> None:
    # A live evaluation and its results.csv, read back, judge alike by the demo's own rule.
    zero = {"agent": lambda observations: np.zeros((len(observations), 2), dtype=np.float32)}
    live = evaluation.evaluate({**{name: name for name in evaluation.baselines("nominal")}, **zero}, ["nominal", "initial_sway"], 8)
    evaluation.write_csv(live, tmp_path / "results.csv")
    read = readme.load_results(tmp_path / "results.csv")
    assert read.suites == live.suites and read.controllers == live.controllers and read.episodes == 8
    for suite in live.suites:
        assert best_classical(read, suite) == best_classical(live, suite)
        for name in live.controllers:
            ours, theirs = Score.of(read, suite, name), Score.of(live, suite, name)
            assert ours.success == pytest.approx(theirs.success) and ours.settle == pytest.approx(theirs.settle), (suite, name)
    assert verdict(read)[1] == verdict(live)[1]
    # The agent that never moves settles nothing: the table says so and names who wins, whichever the rule counts.
    table = readme.verdict_table(read)
    best = best_classical(live, "nominal")
    theirs = Score.of(live, "nominal", best)
    who = readme.display(best)
    assert f"| nominal | 0.0 %, — | {who} {100 * theirs.success:.1f} %, {theirs.settle:.2f} s | {who} |" in table
    assert "The agents win 0 of 2 suites and are within reach of 0 more." in table and Score.of(read, "nominal", AGENT).success == 0.0


def test_refresh_rewrites_only_the_tables(tmp_path: Path) -> None:
    stale = README.read_text().replace("The agents win", "The agents won")
    copy = tmp_path / "README.md"
    copy.write_text(stale)
    assert readme.refresh(copy) and copy.read_text() == README.read_text()
    assert not readme.refresh(copy)
    copy.write_text("no tables")
    with pytest.raises(ValueError, match=r"no <!-- verdict --> \.\.\. <!-- /verdict --> block"):
        readme.refresh(copy)
