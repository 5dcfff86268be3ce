"""A small progress bar for long runs (sweeps, benchmarks, ``fly``), on stderr.

Why not tqdm: the bar needs four features (count, percentage, elapsed time and an
estimate of the time left, silence when stderr is not a terminal) and no dependency
is cheaper than one. The bar is drawn only when the stream is a TTY (or when forced
with ``enabled=True``); ``enabled=False`` is ``--quiet``. It never warns, so it is safe
under ``filterwarnings = error``.

>>> import io
>>> out = io.StringIO()
>>> with Progress(2, "sweep", enabled=True, stream=out) as bar:
...     bar.update()
...     bar.update()
>>> "2/2" in out.getvalue() and out.getvalue().endswith("\\n")
True
>>> quiet = io.StringIO()
>>> list(progress([1, 2, 3], label="x", stream=quiet))  # not a TTY: no output
[1, 2, 3]
>>> quiet.getvalue()
''
"""

from __future__ import annotations

import sys
import time
from typing import Iterable, Iterator, TextIO, TypeVar

__all__ = ["Progress", "progress", "format_duration"]

T = TypeVar("T")


def format_duration(seconds: float) -> str:
    """``75.2 -> '1:15'``, ``3725 -> '1:02:05'``; '?' when unknown."""
    if not seconds >= 0 or seconds == float("inf"):
        return "?"
    total = int(round(seconds))
    hours, rest = divmod(total, 3600)
    minutes, secs = divmod(rest, 60)
    return f"{hours}:{minutes:02d}:{secs:02d}" if hours else f"{minutes}:{secs:02d}"


class Progress:
    """``label [#######.......] 12/40  30%  0:05 elapsed, 0:12 left`` on one line.

    total: the number of steps (0 or None: unknown, then no bar, only the count).
    enabled: None draws only on a TTY; True always (tests); False never (``--quiet``).
    min_interval_s: at most one redraw per interval, except the final one.
    """

    width = 28

    def __init__(
        self,
        total: int | None,
        label: str = "",
        *,
        enabled: bool | None = None,
        stream: TextIO | None = None,
        min_interval_s: float = 0.1,
    ) -> None:
        self.total = int(total) if total else 0
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        if enabled is None:
            isatty = getattr(self.stream, "isatty", None)
            enabled = bool(isatty and isatty())
        self.enabled = enabled
        self.count = 0
        self.min_interval_s = min_interval_s
        self._start = time.monotonic()
        self._last_draw = -float("inf")
        self._drawn_count = -1
        self._closed = False

    def __enter__(self) -> "Progress":
        self._draw(force=True)
        return self

    def __exit__(self, *exc_info) -> None:
        self.close()

    def update(self, n: int = 1) -> None:
        """Count ``n`` more steps done."""
        self.count += n
        self._draw(force=self.total > 0 and self.count >= self.total)

    def line(self) -> str:
        """The text of the bar as it stands (without the carriage return)."""
        elapsed = time.monotonic() - self._start
        prefix = f"{self.label} " if self.label else ""
        if self.total <= 0:
            return f"{prefix}{self.count} done  {format_duration(elapsed)} elapsed"
        fraction = min(self.count / self.total, 1.0)
        filled = int(round(fraction * self.width))
        bar = "#" * filled + "." * (self.width - filled)
        left = elapsed * (self.total - self.count) / self.count if self.count else float("inf")
        return (
            f"{prefix}[{bar}] {self.count}/{self.total} {100 * fraction:3.0f}%  "
            f"{format_duration(elapsed)} elapsed, {format_duration(left)} left"
        )

    def _draw(self, force: bool = False) -> None:
        if not self.enabled or self._closed:
            return
        now = time.monotonic()
        if not force and now - self._last_draw < self.min_interval_s:
            return
        self._last_draw = now
        self._drawn_count = self.count
        self.stream.write("\r" + self.line())
        self.stream.flush()

    def close(self) -> None:
        """Draw the final state and end the line (idempotent)."""
        if self._closed:
            return
        if self._drawn_count != self.count:
            self._draw(force=True)
        self._closed = True
        if self.enabled:
            self.stream.write("\n")
            self.stream.flush()


def progress(
    iterable: Iterable[T],
    total: int | None = None,
    label: str = "",
    *,
    enabled: bool | None = None,
    stream: TextIO | None = None,
) -> Iterator[T]:
    """Yield from ``iterable`` while drawing a :class:`Progress` bar."""
    if total is None:
        try:
            total = len(iterable)  # type: ignore[arg-type]
        except TypeError:
            total = None
    with Progress(total, label, enabled=enabled, stream=stream) as bar:
        for item in iterable:
            yield item
            bar.update()
