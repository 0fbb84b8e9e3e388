"""The fenced code blocks of the README and the docs, and how the tests run them.

A block with a language is code: ``python`` blocks run in a fresh
interpreter in an empty folder (the repository on the path, so that
``agents`` imports), with their sizes made small by a table of
replacements and an assertion after them of what they must have done;
``bash`` blocks run their commands there too, the same way, but for the
commands a table says are not run and why; ``toml`` blocks are read and
checked by their test. Blocks without a language (equations, layouts) are
not code.
"""

from __future__ import annotations

import ast
import os
import re
import shlex
import subprocess
import sys
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
POLICY = "assets/polar_residual/policy.json"


@dataclass(frozen=True)
class Block:
    path: Path
    index: int  # among the file's blocks of this language
    language: str
    code: str

    @property
    def name(self) -> str:
        return f"{self.path.relative_to(ROOT)}:{self.language}:{self.index}"


def blocks(path: Path) -> list[Block]:
    """The fenced blocks with a language in a Markdown file, numbered per language."""
    found: list[Block] = []
    counts: dict[str, int] = {}
    for language, code in re.findall(r"^```(\w+)\n(.*?)^```$", path.read_text(), flags=re.MULTILINE | re.DOTALL):
        found.append(Block(path, counts.get(language, 0), language, code))
        counts[language] = counts.get(language, 0) + 1
    return found


def shrink(code: str, smaller: dict[str, str], where: str) -> str:
    """``code`` with each of ``smaller``'s sizes replaced; each must stand in it exactly once."""
    for old, new in smaller.items():
        if code.count(old) != 1:
            raise AssertionError(f"{where}: {old!r} stands {code.count(old)} times in the block, not once")
        code = code.replace(old, new)
    # The committed agent, wherever the block runs.
    return code.replace(POLICY, str(ROOT / POLICY))


def bind_last_expression(code: str) -> str:
    """``code`` with its last statement, if a bare expression, bound to ``_`` (as the REPL does), so that a check can read it."""
    last = ast.parse(code).body[-1]
    if not isinstance(last, ast.Expr):
        return code
    lines = code.splitlines(keepends=True)
    start = sum(len(line) for line in lines[: last.lineno - 1]) + last.col_offset
    return code[:start] + "_ = " + code[start:]


def environment() -> dict[str, str]:
    """The tests' environment with the repository on Python's path (``agents``)."""
    return {**os.environ, "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}


def run_python(code: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    done = subprocess.run([sys.executable, "-c", code], cwd=cwd, capture_output=True, text=True, timeout=timeout, env=environment())
    assert done.returncode == 0, done.stderr[-3000:]
    return done


def commands(code: str) -> list[str]:
    """A bash block's commands: continuation lines joined, comments dropped."""
    joined = code.replace("\\\n", " ")
    lines = [re.sub(r"\s+#\s.*$", "", line).strip() for line in joined.splitlines()]
    return [" ".join(line.split()) for line in lines if line and not line.startswith("#")]


def run_command(command: str, cwd: Path, timeout: float = 600) -> subprocess.CompletedProcess[str]:
    """A shell command as the docs write it (``python`` is this interpreter, ``cranegym`` its command line)."""
    argv = shlex.split(command)
    if argv[0] == "python":
        argv[0] = sys.executable
    elif argv[0] == "cranegym":
        argv = [sys.executable, "-m", "cranegym", *argv[1:]]
    done = subprocess.run(argv, cwd=cwd, capture_output=True, text=True, timeout=timeout, env=environment())
    assert done.returncode == 0, f"{command}\n{done.stderr[-3000:]}"
    return done
