"""Fixed-rate timers run by a context's spin loop (inproc and dds backends)."""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from remobot_ros.errors import MiddlewareError


@dataclass(eq=False)
class Timer:
    """Calls ``callback`` every ``period_s`` from the spinning thread until cancelled."""

    period_s: float
    callback: Callable[[], None]
    next_due: float
    cancelled: bool = False

    def cancel(self) -> None:
        self.cancelled = True


class TimerSet:
    """The timers of one context. Not locked: the owner serialises access."""

    def __init__(self) -> None:
        self._timers: list[Timer] = []

    def add(self, period_s: float, callback: Callable[[], None]) -> Timer:
        if isinstance(period_s, bool) or not isinstance(period_s, int | float) or not period_s > 0:
            raise MiddlewareError(f"timer period must be a number > 0 s, got {period_s!r}")
        timer = Timer(float(period_s), callback, time.monotonic() + float(period_s))
        self._timers.append(timer)
        return timer

    def pop_due(self, now: float) -> Callable[[], None] | None:
        """The callback of the most overdue timer (rescheduled), or None if none is due.

        A timer that fell behind skips the periods it missed instead of bursting.
        """
        self._timers = [t for t in self._timers if not t.cancelled]
        due = [t for t in self._timers if t.next_due <= now]
        if not due:
            return None
        timer = min(due, key=lambda t: t.next_due)
        missed = int((now - timer.next_due) // timer.period_s)
        timer.next_due += timer.period_s * (missed + 1)
        return timer.callback

    def seconds_to_next(self, now: float) -> float | None:
        """Seconds until the next timer is due (0 if one is overdue), None without timers."""
        live = [t.next_due for t in self._timers if not t.cancelled]
        return max(0.0, min(live) - now) if live else None

    def cancel_all(self) -> None:
        for timer in self._timers:
            timer.cancel()
        self._timers.clear()
