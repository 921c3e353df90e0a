"""One primitive at a time: what happens to each ``remobot/command`` (pure, thread-safe).

:class:`CommandGate` admits a command when the executor is idle, and otherwise applies
the busy policy (``SpotConfig.busy_policy``):

* ``drop`` (default): a command that arrives while a primitive runs is rejected and
  logged. The policy node never does this in lockstep (it waits for
  ``remobot/executed``); a teleop key held down would, and on a real robot a burst
  of stale steps executed later is worse than a step lost.
* ``queue_one``: the newest such command is kept and runs when the current one
  finishes; an older waiting command is replaced (and counted as dropped).

Unknown names are always rejected with the list of primitives. Nothing rejected is
ever acknowledged.
"""

from __future__ import annotations

import enum
import threading
from dataclasses import dataclass

from remobot_ros.errors import ConfigError, UnknownPrimitiveError
from remobot_ros.primitives import Primitive, parse_primitive
from remobot_ros.spot.config import BUSY_POLICIES


class Verdict(enum.Enum):
    RUN = "run"  # start it now
    QUEUED = "queued"  # runs after the current primitive
    REJECTED = "rejected"


@dataclass(frozen=True)
class Admission:
    verdict: Verdict
    primitive: Primitive | None
    reason: str = ""


class CommandGate:
    """Busy/idle bookkeeping of the executor. ``offer`` from the subscription callback,
    ``finish`` from the thread that ran the primitive."""

    def __init__(self, *, busy_policy: str = "drop") -> None:
        if busy_policy not in BUSY_POLICIES:
            raise ConfigError(
                f"busy policy must be one of {', '.join(BUSY_POLICIES)}, got {busy_policy!r}"
            )
        self.busy_policy = busy_policy
        self._lock = threading.Lock()
        self._running: Primitive | None = None
        self._waiting: Primitive | None = None
        self.counts = {"accepted": 0, "unknown": 0, "busy": 0, "replaced": 0}

    @property
    def running(self) -> Primitive | None:
        """The primitive being executed, or None when idle."""
        with self._lock:
            return self._running

    @property
    def waiting(self) -> Primitive | None:
        with self._lock:
            return self._waiting

    def offer(self, data: object) -> Admission:
        """Decide about one command (``String.data``)."""
        try:
            primitive = parse_primitive(data if isinstance(data, str) else str(data))
        except UnknownPrimitiveError as exc:
            with self._lock:
                self.counts["unknown"] += 1
            return Admission(Verdict.REJECTED, None, str(exc))
        with self._lock:
            if self._running is None:
                self._running = primitive
                self.counts["accepted"] += 1
                return Admission(Verdict.RUN, primitive)
            busy = f"busy executing {self._running.wire_name}"
            if self.busy_policy == "drop":
                self.counts["busy"] += 1
                return Admission(
                    Verdict.REJECTED, primitive, f"{busy} (busy_policy drop: one at a time)"
                )
            reason = busy
            if self._waiting is not None:
                self.counts["replaced"] += 1
                reason += f"; replaces the waiting {self._waiting.wire_name}"
            self._waiting = primitive
            self.counts["accepted"] += 1
            return Admission(Verdict.QUEUED, primitive, reason)

    def finish(self) -> Primitive | None:
        """The running primitive ended: returns the waiting one (now running) or None (idle)."""
        with self._lock:
            self._running, self._waiting = self._waiting, None
            return self._running
