"""Atomic file writes: a file is either its old or its new content, whatever kills the writer.

Every writer goes to a temporary file beside the target (same folder, so
the rename cannot cross file systems; same suffix, so libraries that append
one, like stable-baselines3's ``save``, keep the name), which is flushed to
disk and then renamed over the target with ``os.replace``; the folder is
synced so that the rename itself survives a power loss. A kill leaves at
most a hidden ``.<stem>.<token>.tmp<suffix>`` file, which
:func:`remove_leftovers` clears.
"""

from __future__ import annotations

import csv
import io
import os
import secrets
import shutil
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

__all__ = ["copy_file", "remove_leftovers", "replace_file", "sync_folder", "write_csv", "write_text"]


def sync_folder(folder: Path) -> None:
    """Flushes a folder's entries (renames, new files) to disk."""
    descriptor = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


def replace_file(path: Path, write: Callable[[Path], Any]) -> None:
    """Calls ``write(temporary)`` and renames the synced temporary file over ``path``."""
    path = Path(path)
    temporary = path.with_name(f".{path.stem}.{secrets.token_hex(4)}.tmp{path.suffix}")
    try:
        write(temporary)
        # fsync through a new descriptor: the writer (a library) closed its own.
        descriptor = os.open(temporary, os.O_RDONLY)
        try:
            os.fsync(descriptor)
        finally:
            os.close(descriptor)
        os.replace(temporary, path)
    finally:
        temporary.unlink(missing_ok=True)
    sync_folder(path.parent)


def write_text(path: Path, text: str) -> None:
    replace_file(path, lambda temporary: temporary.write_text(text))


def copy_file(source: Path, path: Path) -> None:
    replace_file(path, lambda temporary: shutil.copyfile(source, temporary))


def write_csv(path: Path, rows: Iterable[dict[str, Any]]) -> None:
    """A CSV of ``rows`` (the first row's keys as header; ``timesteps`` alone when there are none)."""
    rows = list(rows)
    buffer = io.StringIO(newline="")
    writer = csv.DictWriter(buffer, fieldnames=list(rows[0]) if rows else ["timesteps"])
    writer.writeheader()
    writer.writerows(rows)
    replace_file(path, lambda temporary: temporary.write_text(buffer.getvalue(), newline=""))


def remove_leftovers(folder: Path) -> None:
    """Deletes the temporary files a killed writer left in ``folder``."""
    for leftover in folder.glob(".*.tmp*"):
        leftover.unlink(missing_ok=True)
