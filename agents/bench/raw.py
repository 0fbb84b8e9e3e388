"""The raw Rust batch's throughput example (``env/examples/throughput.rs``), run from Python."""

from __future__ import annotations

import os
import platform
import re
import subprocess
from pathlib import Path

__all__ = ["ROOT", "THROUGHPUT", "build", "fmt", "machine", "report", "steps_per_second", "write_report"]

ROOT = Path(__file__).resolve().parents[2]
THROUGHPUT = Path(os.environ.get("CARGO_TARGET_DIR", ROOT / "target")) / "release" / "examples" / "throughput"


def build(checkout: Path = ROOT, target: Path | None = None) -> Path:
    """Builds the throughput example of ``checkout`` (into ``target``, default the usual one); its path."""
    command = ["cargo", "build", "--release", "--quiet", "-p", "cranegym-env", "--example", "throughput"]
    if target is not None:
        command += ["--target-dir", str(target)]
    subprocess.run(command, check=True, cwd=checkout)
    return THROUGHPUT if target is None else target / "release" / "examples" / "throughput"


def steps_per_second(preset: str, n: int, threads: int, steps: int, overrides: str | None = None, binary: Path = THROUGHPUT) -> float:
    """Env-steps per second of one run of ``binary``: ``steps`` steps of ``n`` envs on ``threads`` threads."""
    command = [str(binary), preset, str(n), str(threads), str(steps)] + ([overrides] if overrides else [])
    out = subprocess.run(command, check=True, capture_output=True, text=True).stdout
    rate = re.search(r"([0-9.]+) M steps/s", out)
    if rate is None:
        raise RuntimeError(f"{binary.name} printed no rate: {out!r}")
    return float(rate.group(1)) * 1e6


def fmt(rate: float) -> str:
    """A rate in steps/s, as ``1.234 M`` or ``56.7 k``."""
    return f"{rate / 1e6:.3f} M" if rate >= 1e5 else f"{rate / 1e3:.1f} k"


def machine() -> str:
    """The machine a report was measured on: processor, cores, system and release."""
    return f"{platform.processor() or platform.machine()}, {os.cpu_count()} cores, {platform.system()} {platform.release()}"


def report(title: str, caption: str, header: list[str], rows: list[list[str]], text_columns: int = 1) -> str:
    """A benchmark's report in Markdown: its title, the caption saying how it was measured, and its table.

    The first ``text_columns`` columns are left-aligned, the figures right.
    """
    align = "|" + "---|" * text_columns + "---:|" * (len(header) - text_columns)
    table = ["| " + " | ".join(row) + " |" for row in (header, *rows)]
    return "\n".join([f"# {title}", "", caption, "", table[0], align, *table[1:]]) + "\n"


def write_report(out: Path, text: str) -> None:
    """Writes a benchmark's report to ``out`` (creating its folder) and says where."""
    out.parent.mkdir(parents=True, exist_ok=True)
    out.write_text(text)
    print(f"Wrote {out.relative_to(ROOT) if out.is_relative_to(ROOT) else out}")
