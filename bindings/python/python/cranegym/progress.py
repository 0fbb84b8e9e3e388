"""Progress of long work — training, evaluation, the main job — on a terminal or in a log.

On a terminal :class:`Progress` is a live tqdm bar; off one (CI, a log
file, a pipe) it writes a plain line at the first update, every
``interval`` seconds and at the end (none for work that fails before its
first step, so that the error stands alone), so that a log holds a readable record instead of a
bar's carriage returns. Each shows the steps done of the total, the
elapsed time, the estimated time left, the rate and, where the work knows
it, the current success rate::

    train polar_residual:  30% 1.20M/4.00M steps [01:41 elapsed, ETA 03:56, 11.9k steps/s, success 87.5%]
"""

from __future__ import annotations

import sys
import time
from types import TracebackType
from typing import Literal, TextIO

from tqdm import tqdm

__all__ = ["DISPLAYS", "Display", "Progress"]

Display = Literal["auto", "bar", "lines"]
DISPLAYS: tuple[Display, ...] = ("auto", "bar", "lines")
# The plain line: tqdm's own formatting of the counts and times, without the bar.
LINE_FORMAT = "{desc}: {percentage:3.0f}% {n_fmt}/{total_fmt}{unit} [{elapsed} elapsed, ETA {remaining}, {rate_fmt}{postfix}]"


class Progress:
    """Steps done out of ``total``, shown as a bar on a terminal and as a line a minute elsewhere.

    ``display``: ``"auto"`` (a bar if ``stream`` is a terminal, else lines),
    ``"bar"`` or ``"lines"`` (what runs side by side in processes that
    share a terminal should write: their bars would overwrite each other).
    ``initial``: the steps done before this display started (a resumed
    run); the rate and the time left count only the steps since. Use it
    as a context manager, or call :meth:`close`.
    """

    def __init__(
        self,
        total: int,
        description: str,
        *,
        unit: str = "steps",
        initial: int = 0,
        display: Display = "auto",
        interval: float = 60.0,
        stream: TextIO | None = None,
    ) -> None:
        if display not in DISPLAYS:
            raise ValueError(f"display: expected one of {list(DISPLAYS)}, got {display!r}")
        if not interval >= 0:
            raise ValueError(f"interval: expected a number of seconds >= 0, got {interval!r}")
        self.stream = sys.stderr if stream is None else stream
        self.total, self.description, self.unit, self.initial, self.interval = total, description, unit, initial, interval
        self.done, self.note = initial, ""
        self.success: float | None = None
        live = display == "bar" or (display == "auto" and self.stream.isatty())
        # Millions of training steps read as 1.20M; hundreds of episodes as they are.
        self._scale = total >= 100_000
        self._bar = None
        if live:
            self._bar = tqdm(total=total, initial=initial, desc=description, unit=f" {unit}", unit_scale=self._scale, file=self.stream)
        self._start = time.monotonic()
        self._last_line = -float("inf")
        self._lined: int | None = None  # the steps the last line showed
        self._updated = False
        self._closed = False

    def update(self, done: int, success: float | None = None, note: str = "") -> None:
        """``done`` steps in all so far; ``success``, the current success rate in [0, 1], if known; ``note``, what the work is at."""
        self.done, self._updated = done, True
        if success is not None:
            self.success = success
        self.note = note or self.note
        if self._bar is not None:
            self._bar.set_postfix_str(self._postfix(), refresh=False)
            self._bar.update(done - self._bar.n)
        elif time.monotonic() - self._last_line >= self.interval:
            self._line()

    def close(self) -> None:
        """Ends the display: the bar's last state, or a last line."""
        if self._closed:
            return
        self._closed = True
        if self._bar is not None:
            self._bar.close()
        elif self._updated and self._lined != self.done:
            self._last_line = -float("inf")
            self._line()

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, trace: TracebackType | None) -> None:
        self.close()

    def _postfix(self) -> str:
        parts = [self.note] if self.note else []
        if self.success is not None:
            parts.append(f"success {self.success:.1%}")
        return ", ".join(parts)

    def _line(self) -> None:
        if self._bar is not None:
            return
        elapsed = time.monotonic() - self._start
        # A training's last rollout overshoots its total: tqdm would show
        # the count past it as 0 % of an unknown total, so the total grows.
        line = tqdm.format_meter(
            self.done,
            max(self.total, self.done),
            elapsed,
            prefix=self.description,
            unit=f" {self.unit}",
            unit_scale=self._scale,
            bar_format=LINE_FORMAT,
            postfix=self._postfix(),
            initial=self.initial,
        )
        print(line, file=self.stream, flush=True)
        self._last_line, self._lined = time.monotonic(), self.done
