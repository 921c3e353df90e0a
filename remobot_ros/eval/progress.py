"""A dependency-free progress bar on stderr.

On a terminal it redraws one line (``\\r``); in a log (not a TTY) it prints one
line per finished trial, so CI logs stay readable.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


class ProgressBar:
    """``update(success=...)`` once per finished trial; ``close()`` at the end."""

    def __init__(
        self, *, total: int, label: str, done: int = 0, stream: TextIO | None = None
    ) -> None:
        self.total = total
        self.label = label
        self.done = done
        self.successes = 0
        self.stream = stream if stream is not None else sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._start = time.monotonic()
        self._started_at = done
        if done:
            self._draw()

    def update(self, *, success: bool) -> None:
        self.done += 1
        self.successes += int(success)
        self._draw()

    def _draw(self) -> None:
        width = 24
        filled = int(width * self.done / max(self.total, 1))
        bar = "#" * filled + "." * (width - filled)
        ran = self.done - self._started_at
        elapsed = time.monotonic() - self._start
        eta = ""
        if ran > 0 and self.done < self.total:
            eta = f" eta {elapsed / ran * (self.total - self.done):.0f}s"
        text = (
            f"{self.label} [{bar}] {self.done}/{self.total} "
            f"(success {self.successes} this session){eta}"
        )
        if self.tty:
            self.stream.write("\r" + text)
        else:
            self.stream.write(text + "\n")
        self.stream.flush()

    def close(self) -> None:
        if self.tty:
            self.stream.write("\n")
            self.stream.flush()
