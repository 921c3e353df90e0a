"""The ``rclpy`` backend: ROS 2 Jazzy, following the jazzy branch of ros2/demos.

One context is one ``rclpy.node.Node`` (composition, not a subclass), used as the
demos do::

    rclpy.init(args=args)                        # RclpyContext.__init__
    node = Node(name, namespace=ns)
    pub = node.create_publisher(String, topic, QoSProfile(depth=10, ...))
    try:
        rclpy.spin(node)                         # RclpyContext.spin
    except (KeyboardInterrupt, ExternalShutdownException):
        pass
    finally:
        node.destroy_node()                      # RclpyContext.shutdown
        rclpy.try_shutdown()

No ``with rclpy.init():`` (that is Rolling, not Jazzy). Message classes
(``sensor_msgs.msg.Image``, ``std_msgs.msg.String``) are imported when the first
publisher or subscription of that kind is made. Topic names are passed to rclpy
unresolved, so ROS remapping (``--ros-args -r``) applies.

This module cannot run where ROS 2 is not installed; CI type-checks it against
rclpy's Python sources (``.ci/check_rclpy_types.sh``). The API used exists
unchanged in Humble and Jazzy (see docs/middleware.md).
"""

from __future__ import annotations

import array
import contextlib
import signal
import socket
import sys
import threading
from collections.abc import Callable, Iterator, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import rclpy
from rclpy.clock import Clock as RosClock
from rclpy.clock import ClockType  # Jazzy re-exports it from rclpy.clock_type; Humble has it here
from rclpy.executors import ExternalShutdownException
from rclpy.node import Node
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

from remobot_ros import config as config_mod
from remobot_ros.errors import MiddlewareError
from remobot_ros.middleware.base import (
    Context,
    Logger,
    MessageKind,
    as_bytes,
    check_kind,
    to_neutral,
)
from remobot_ros.qos import DEFAULT_QOS, QoS


def _try_shutdown() -> None:
    """``rclpy.try_shutdown()``, where rclpy's signal handler may be shutting down too.

    On Ctrl-C rclpy's own thread shuts every context down while the main thread leaves
    ``spin`` and comes here; Jazzy's rclpy (7.1.2, in our prefix) checks ``ok()`` and
    then shuts down without a lock shared with that thread, so the loser of the race
    raises ``RCLError: rcl_shutdown already called on the given context`` and the node
    would exit 1 after a clean stop (ros2/rclpy#1352, fixed in later rclpy). That error,
    once the context is no longer valid, is the shutdown having happened.
    """
    try:
        rclpy.try_shutdown()
    except Exception:
        if rclpy.ok():
            raise
        rclpy.try_shutdown()  # shut down already: this only lets a later rclpy.init() start afresh


#: the signals that stop a node (SIGTERM is treated as Ctrl-C; rclpy handles both)
STOP_SIGNALS = frozenset({int(signal.SIGINT), int(signal.SIGTERM)})


class StopSignals:
    """Whether SIGINT or SIGTERM reached Python while rclpy ran, told by Python's wakeup fd.

    rclpy's C handler calls Python's and tells its own thread to shut the context down.
    Python raises ``KeyboardInterrupt`` at the next bytecode; when that bytecode is in the
    message class rclpy's C++ take is building, pybind11 reports ``RuntimeError: Unable to
    convert call argument to Python object`` and the interrupt is gone. If rclpy's thread
    has not shut the context down yet (a loaded machine), that error looks like any other
    (a policy node exited 1 at ``ros2 launch``'s Ctrl-C so, in CI). Python's C handler
    writes each signal's number to the wakeup fd, so the arrival is known for certain,
    without replacing a handler (which would drop rclpy's).

    Only on the main thread (Python's rule for the wakeup fd) and only where no one else
    (asyncio) holds it; elsewhere :meth:`arrived` is ``False`` and the caller falls back
    on ``context.ok()``.
    """

    def __init__(self) -> None:
        self._reader, self._writer = socket.socketpair()
        self._reader.setblocking(False)
        self._writer.setblocking(False)

    @contextlib.contextmanager
    def watching(self) -> Iterator[None]:
        """Point the wakeup fd at this watch for the ``with`` block, then put it back."""
        if self._writer.fileno() == -1 or threading.current_thread() is not threading.main_thread():
            yield
            return
        self.arrived()  # nothing from before this call counts
        previous = signal.set_wakeup_fd(self._writer.fileno(), warn_on_full_buffer=False)
        if previous != -1:  # someone else's: leave it to them
            signal.set_wakeup_fd(previous)
            yield
            return
        try:
            yield
        finally:
            signal.set_wakeup_fd(-1)

    def arrived(self) -> bool:
        """Whether a stop signal was written since the last look (and forget what was)."""
        seen: set[int] = set()
        while True:
            try:
                chunk = self._reader.recv(256)
            except (BlockingIOError, OSError):
                break
            if not chunk:
                break
            seen.update(chunk)
        return bool(seen & STOP_SIGNALS)

    def close(self) -> None:
        self._reader.close()
        self._writer.close()


def ros_qos(qos: QoS) -> QoSProfile:
    """The rclpy QoS profile equal to ``qos`` (keep-last history)."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=qos.depth,
        reliability=ReliabilityPolicy.RELIABLE if qos.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if qos.transient_local else DurabilityPolicy.VOLATILE
        ),
    )


def message_class(kind: str) -> Any:
    """The rclpy message class of a kind, imported on first use."""
    if check_kind(kind) == "image":
        from sensor_msgs.msg import Image

        return Image
    if kind == "clock":
        from rosgraph_msgs.msg import Clock

        return Clock
    from std_msgs.msg import String

    return String


def to_ros(kind: str, msg: Any, cls: Any) -> Any:
    """A duck-typed message as an instance of the rclpy class ``cls``."""
    if isinstance(msg, cls):
        return msg
    if kind == "string":
        return cls(data=str(msg.data))
    if kind == "clock":
        ros_clock = cls()
        ros_clock.clock.sec = int(msg.clock.sec)
        ros_clock.clock.nanosec = int(msg.clock.nanosec)
        return ros_clock
    ros = cls()
    ros.header.stamp.sec = int(msg.header.stamp.sec)
    ros.header.stamp.nanosec = int(msg.header.stamp.nanosec)
    ros.header.frame_id = str(msg.header.frame_id)
    ros.height = int(msg.height)
    ros.width = int(msg.width)
    ros.encoding = str(msg.encoding)
    ros.is_bigendian = int(msg.is_bigendian)
    ros.step = int(msg.step)
    # array('B') is taken as is by the generated setter; a list or bytes is checked
    # element by element (tens of ms per frame)
    ros.data = array.array("B", as_bytes(msg.data))
    return ros


def init_args(args: Sequence[str] | None) -> list[str] | None:
    """The argument list for ``rclpy.init``: None (sys.argv) or a program name followed by
    ``args``; ``args`` may be just the ROS arguments (``--ros-args ...``) from
    :func:`~remobot_ros.middleware.select.split_ros_args`."""
    if args is None:
        return None
    argv = list(args)
    if not argv or argv[0].startswith("-"):
        argv.insert(0, sys.argv[0] if sys.argv and sys.argv[0] else "remobot_ros")
    return argv


@dataclass(eq=False)
class _Publisher:
    topic: str
    kind: str
    publisher: Any
    cls: Any

    def publish(self, msg: Any) -> None:
        self.publisher.publish(to_ros(self.kind, msg, self.cls))

    def get_subscription_count(self) -> int:
        return int(self.publisher.get_subscription_count())


@dataclass(eq=False)
class _Subscription:
    topic: str
    subscription: Any


class RclpyContext(Context):
    """A node on ROS 2 through rclpy."""

    backend = "rclpy"

    def __init__(
        self, *, node_name: str, namespace: str = "", args: Sequence[str] | None = None
    ) -> None:
        # rcl reads the ROS arguments itself (parameters, remapping, use_sim_time)
        super().__init__(node_name=node_name, namespace=namespace)
        self._owns_init = not rclpy.ok()
        if self._owns_init:
            rclpy.init(args=init_args(args))
        self.node = Node(node_name, namespace=self.namespace)
        self._ran = False
        self._closed = False
        self._stops = StopSignals()

    @property
    def logger(self) -> Logger:
        logger: Logger = self.node.get_logger()
        return logger

    @property
    def use_sim_time(self) -> bool:
        return bool(self.node.get_parameter("use_sim_time").value)

    def now_ns(self) -> int:
        # the node's ROS clock: rclpy's TimeSource follows /clock with use_sim_time
        return int(self.node.get_clock().now().nanoseconds)

    def _track(self, callback: Callable[..., None]) -> Callable[..., None]:
        def run(*args: Any) -> None:
            self._ran = True
            callback(*args)

        return run

    def create_publisher(
        self, topic: str, kind: MessageKind, *, qos: QoS = DEFAULT_QOS
    ) -> _Publisher:
        cls = message_class(kind)
        pub = self.node.create_publisher(cls, topic, ros_qos(qos))
        return _Publisher(pub.topic_name, kind, pub, cls)

    def create_subscription(
        self,
        topic: str,
        kind: MessageKind,
        callback: Callable[[Any], None],
        *,
        qos: QoS = DEFAULT_QOS,
    ) -> _Subscription:
        cls = message_class(kind)

        def on_message(msg: Any) -> None:
            callback(to_neutral(kind, msg))

        sub = self.node.create_subscription(cls, topic, self._track(on_message), ros_qos(qos))
        return _Subscription(str(sub.topic_name), sub)

    def create_timer(
        self, period_s: float, callback: Callable[[], None], *, steady: bool = False
    ) -> Any:
        if isinstance(period_s, bool) or not period_s > 0:
            raise MiddlewareError(f"timer period must be a number > 0 s, got {period_s!r}")
        clock = RosClock(clock_type=ClockType.STEADY_TIME) if steady else None
        return self.node.create_timer(float(period_s), self._track(callback), clock=clock)

    def spin_once(self, timeout_s: float | None = 0.0) -> bool:
        """One round of rclpy's executor; a Ctrl-C lost inside a take is ``KeyboardInterrupt``."""
        self._ran = False
        try:
            with self._stops.watching():
                if timeout_s is None:
                    rclpy.spin_once(self.node)
                else:
                    rclpy.spin_once(self.node, timeout_sec=timeout_s)
        except Exception as exc:
            if self._stops.arrived():
                raise KeyboardInterrupt from exc
            raise
        return self._ran

    def spin(self) -> None:
        # the demos' try/except-pass around rclpy.spin(node)
        with contextlib.suppress(KeyboardInterrupt, ExternalShutdownException):
            try:
                with self._stops.watching():
                    rclpy.spin(self.node)
            except Exception:
                # a SIGINT (rclpy's handler shuts the context down) that lands while the
                # executor builds its wait set surfaces as RCLError "the given context is
                # not valid", and one that lands while a take builds its message as
                # pybind11's RuntimeError (StopSignals): both are the stop too
                if self.node.context.ok() and not self._stops.arrived():
                    raise

    def ok(self) -> bool:
        return not self._closed and rclpy.ok()

    def shutdown(self) -> None:
        if self._closed:
            return
        self._closed = True
        self._stops.close()
        self.node.destroy_node()
        if self._owns_init:
            _try_shutdown()

    def _parameter_values(self, cls: type, given: Mapping[str, Any]) -> dict[str, Any]:
        """Declare one ROS parameter per setting (with its descriptor) and read them."""
        from remobot_ros.middleware.rclpy_params import declare

        values = declare(self.node, cls, given)
        params: Any = config_mod.from_parameters(cls, values.__getitem__)
        return config_mod.flat(params)

    def watch_config(self, config: Any, apply: Callable[[Any], None]) -> None:
        from remobot_ros.middleware.rclpy_params import ConfigWatcher

        self.node.add_on_set_parameters_callback(ConfigWatcher(config, apply))
