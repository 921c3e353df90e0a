"""The ``inproc`` backend: nodes in one process share a :class:`Bus`; no network.

Delivery is deterministic: every publish gets a global sequence number, each
subscription keeps the newest ``qos.depth`` messages (keep-last), and
:meth:`InprocContext.spin_once` runs the oldest ready callback of its node
(a due timer first). Messages are passed by reference: do not mutate a message
after publishing it or inside a callback. ``transient_local`` publishers replay
their last ``depth`` messages to subscriptions created later, as in ROS 2.
Publishing is thread-safe; callbacks run on the thread spinning their node.
"""

from __future__ import annotations

import itertools
import logging
import threading
import time
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from remobot_ros.errors import MiddlewareError
from remobot_ros.middleware.base import (
    Context,
    Logger,
    MessageKind,
    check_kind,
    to_neutral,
)
from remobot_ros.middleware.timers import Timer, TimerSet
from remobot_ros.qos import DEFAULT_QOS, QoS


@dataclass(eq=False)
class _Subscription:
    topic: str
    kind: str
    callback: Callable[[Any], None]
    qos: QoS
    context: InprocContext
    queue: deque[tuple[int, Any]] = field(default_factory=deque)


@dataclass(eq=False)
class _Publisher:
    topic: str
    kind: str
    qos: QoS
    bus: Bus
    history: deque[tuple[int, Any]] = field(default_factory=deque)
    closed: bool = False

    def publish(self, msg: Any) -> None:
        if self.closed:
            raise MiddlewareError(f"publisher on {self.topic!r} is closed")
        self.bus.deliver(self, to_neutral(self.kind, msg))

    def get_subscription_count(self) -> int:
        return self.bus.subscription_count(self.topic)


class Bus:
    """The topics of one process; contexts opened on the same bus talk to each other."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._seq = itertools.count()
        self._kinds: dict[str, str] = {}
        self._subs: dict[str, list[_Subscription]] = {}
        self._pubs: dict[str, list[_Publisher]] = {}

    def _claim(self, topic: str, kind: str) -> None:
        known = self._kinds.setdefault(topic, kind)
        if known != kind:
            raise MiddlewareError(
                f"topic {topic!r} already carries {known!r} messages, cannot use it for {kind!r}"
            )

    def add_publisher(self, pub: _Publisher) -> None:
        with self._lock:
            self._claim(pub.topic, pub.kind)
            self._pubs.setdefault(pub.topic, []).append(pub)

    def add_subscription(self, sub: _Subscription) -> None:
        with self._lock:
            self._claim(sub.topic, sub.kind)
            self._subs.setdefault(sub.topic, []).append(sub)
            if sub.qos.transient_local:
                replay = sorted(
                    item
                    for pub in self._pubs.get(sub.topic, [])
                    if pub.qos.transient_local
                    for item in pub.history
                )
                for seq, msg in replay:
                    sub.context._enqueue(sub, seq, msg)

    def subscription_count(self, topic: str) -> int:
        """Subscriptions on ``topic`` (absolute name) in every context on this bus."""
        with self._lock:
            return len(self._subs.get(topic, []))

    def remove(self, entity: _Publisher | _Subscription) -> None:
        with self._lock:
            table: dict[str, list[Any]] = (
                self._pubs if isinstance(entity, _Publisher) else self._subs
            )
            entries = table.get(entity.topic, [])
            if entity in entries:
                entries.remove(entity)

    def deliver(self, pub: _Publisher, msg: Any) -> None:
        with self._lock:
            seq = next(self._seq)
            if pub.qos.transient_local:
                pub.history.append((seq, msg))
                while len(pub.history) > pub.qos.depth:
                    pub.history.popleft()
            subs = list(self._subs.get(pub.topic, []))
            for sub in subs:
                sub.context._enqueue(sub, seq, msg)


#: the process-wide bus used when ``open_backend("inproc")`` is given none
_DEFAULT_BUS = Bus()


class InprocContext(Context):
    """A node on an in-process :class:`Bus`."""

    backend = "inproc"

    def __init__(
        self,
        *,
        node_name: str,
        namespace: str = "",
        bus: Bus | None = None,
        ros_args: Sequence[str] | None = None,
    ) -> None:
        super().__init__(node_name=node_name, namespace=namespace, ros_args=ros_args)
        self.bus = bus if bus is not None else _DEFAULT_BUS
        self._cond = threading.Condition()
        self._subs: list[_Subscription] = []
        self._pubs: list[_Publisher] = []
        self._timers = TimerSet()
        self._ok = True
        self._logger = logging.getLogger(f"remobot.{self.node_name}")
        self._start_time_source()

    @property
    def logger(self) -> Logger:
        return self._logger

    def create_publisher(
        self, topic: str, kind: MessageKind, *, qos: QoS = DEFAULT_QOS
    ) -> _Publisher:
        self._check_open()
        pub = _Publisher(self.resolve(topic), check_kind(kind), qos, self.bus)
        self.bus.add_publisher(pub)
        self._pubs.append(pub)
        return pub

    def create_subscription(
        self,
        topic: str,
        kind: MessageKind,
        callback: Callable[[Any], None],
        *,
        qos: QoS = DEFAULT_QOS,
    ) -> _Subscription:
        self._check_open()
        sub = _Subscription(self.resolve(topic), check_kind(kind), callback, qos, self)
        self._subs.append(sub)
        self.bus.add_subscription(sub)
        return sub

    def create_timer(
        self, period_s: float, callback: Callable[[], None], *, steady: bool = False
    ) -> Timer:
        self._check_open()
        with self._cond:
            timer = self._timers.add(period_s, callback, clock=self._timer_clock(steady))
            self._cond.notify_all()
        return timer

    # -- delivery -------------------------------------------------------------------
    def _enqueue(self, sub: _Subscription, seq: int, msg: Any) -> None:
        with self._cond:
            if not self._ok:
                return
            sub.queue.append((seq, msg))
            while len(sub.queue) > sub.qos.depth:
                sub.queue.popleft()  # keep-last: the oldest is dropped
            self._cond.notify_all()

    def _take_ready(self) -> Callable[[], None] | None:
        """The next callback to run (caller holds the lock), or None."""
        due = self._timers.pop_due()
        if due is not None:
            return due
        ready = [s for s in self._subs if s.queue]
        if not ready:
            return None
        sub = min(ready, key=lambda s: s.queue[0][0])
        _, msg = sub.queue.popleft()
        callback = sub.callback
        return lambda: callback(msg)

    def spin_once(self, timeout_s: float | None = 0.0) -> bool:
        start = time.monotonic()
        with self._cond:
            while True:
                now = time.monotonic()
                work = self._take_ready() if self._ok else None
                if work is not None or not self._ok:
                    break
                to_timer = self._timers.seconds_to_next()
                waits = [] if to_timer is None else [to_timer]
                if timeout_s is not None:
                    left = start + timeout_s - now
                    if left <= 0:
                        break
                    waits.append(left)
                self._cond.wait(max(0.0, min(waits)) if waits else None)
        if work is None:
            return False
        work()
        return True

    def ok(self) -> bool:
        return self._ok

    def shutdown(self) -> None:
        with self._cond:
            if not self._ok:
                return
            self._ok = False
            self._cond.notify_all()
        for pub in self._pubs:
            pub.closed = True
            self.bus.remove(pub)
        for sub in self._subs:
            self.bus.remove(sub)
        with self._cond:
            self._timers.cancel_all()
