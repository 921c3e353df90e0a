"""The backend-neutral node API: messages, QoS and the :class:`Context` every backend implements.

Node code is written once against this module and runs on every backend
(``rclpy``, ``dds``, ``inproc``)::

    with open_backend(node_name="policy_node") as ctx:
        pub = ctx.create_publisher(COMMAND_TOPIC, "string")
        ctx.create_subscription(IMAGE_TOPIC, "image", on_image, qos=SENSOR_DATA_QOS)
        ctx.spin()

Messages are plain dataclasses with the ROS field names (:class:`Image`,
:class:`String`), so duck-typed converters such as ``msg_adapters`` work on all
backends. Publishers accept any object with those fields (these dataclasses, an
rclpy message, a Cyclone IDL sample); subscription callbacks always receive these
dataclasses, with ``Image.data`` as ``bytes``.
"""

from __future__ import annotations

import abc
import argparse
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from types import TracebackType
from typing import Any, Literal, Protocol, TypeVar

from remobot_ros import config as config_mod
from remobot_ros import topics
from remobot_ros.errors import ConfigError, MiddlewareError
from remobot_ros.middleware.names import is_valid_token, normalize_namespace, resolve_topic
from remobot_ros.middleware.ros_args import RemapRule, parse_ros_args
from remobot_ros.qos import CLOCK_QOS, DEFAULT_QOS, QoS
from remobot_ros.quoting import quote

T = TypeVar("T")

#: The message kinds a publisher or subscription can carry.
MessageKind = Literal["image", "string", "clock"]
#: kind -> ROS type name (``sensor_msgs/msg/Image`` ...), from the one vocabulary.
ROS_TYPES: dict[str, str] = {
    "image": topics.IMAGE_TYPE,
    "string": topics.STRING_TYPE,
    "clock": topics.CLOCK_TYPE,
}


@dataclass(slots=True)
class Time:
    """``builtin_interfaces/msg/Time``: seconds and nanoseconds since the epoch."""

    sec: int = 0
    nanosec: int = 0

    @classmethod
    def from_ns(cls, ns: int) -> Time:
        sec, nanosec = divmod(int(ns), 1_000_000_000)
        return cls(sec=sec, nanosec=nanosec)

    def to_ns(self) -> int:
        return int(self.sec) * 1_000_000_000 + int(self.nanosec)


@dataclass(slots=True)
class Header:
    """``std_msgs/msg/Header``."""

    stamp: Time = field(default_factory=Time)
    frame_id: str = ""


@dataclass(slots=True)
class Image:
    """``sensor_msgs/msg/Image``: ``data`` holds ``height * step`` bytes.

    When publishing, ``data`` may be any C-contiguous buffer (``bytes``, ``bytearray``,
    a uint8 numpy array as ``msg_adapters.rgb_to_image_fields`` returns); received
    messages always carry ``bytes``.
    """

    header: Header = field(default_factory=Header)
    height: int = 0
    width: int = 0
    encoding: str = ""
    is_bigendian: int = 0
    step: int = 0
    data: bytes = b""


@dataclass(slots=True)
class String:
    """``std_msgs/msg/String``."""

    data: str = ""


@dataclass(slots=True)
class Clock:
    """``rosgraph_msgs/msg/Clock``: a time on ``/clock`` (simulated time)."""

    clock: Time = field(default_factory=Time)


MESSAGE_CLASSES: dict[str, type] = {"image": Image, "string": String, "clock": Clock}


def check_kind(kind: str) -> str:
    """Return ``kind`` if it is a known message kind, else raise naming the choices."""
    if kind not in MESSAGE_CLASSES:
        raise MiddlewareError(
            f"unknown message kind {kind!r}: expected one of {', '.join(MESSAGE_CLASSES)}"
        )
    return kind


def as_bytes(data: Any) -> bytes:
    """Image data as bytes: a contiguous buffer (bytes, bytearray, memoryview,
    array('B'), uint8 ndarray) or a list of ints 0..255 (an element-wise decoded
    ``sequence<uint8>``)."""
    if isinstance(data, bytes):
        return data
    try:
        if isinstance(data, list | tuple):
            return bytes(data)
        return memoryview(data).tobytes()
    except (TypeError, ValueError):
        raise MiddlewareError(
            f"Image.data must be a bytes-like buffer or a list of ints 0..255, "
            f"got {type(data).__name__}"
        ) from None


def to_neutral(kind: str, msg: Any) -> Image | String | Clock:
    """A duck-typed message (rclpy, IDL sample or neutral) as the neutral dataclass.

    ``Image.data`` comes out as immutable ``bytes`` (copied unless it already is).
    Raises :class:`MiddlewareError` naming the field that is missing or of a wrong type.
    """
    try:
        if kind == "clock":
            if isinstance(msg, Clock) and isinstance(msg.clock, Time):
                return msg
            return Clock(clock=Time(sec=int(msg.clock.sec), nanosec=int(msg.clock.nanosec)))
        if kind == "string":
            if isinstance(msg, String) and isinstance(msg.data, str):
                return msg
            if not isinstance(msg.data, str):
                raise MiddlewareError(
                    f"String.data must be a str, got {type(msg.data).__name__} {quote(msg.data)}"
                )
            return String(data=msg.data)
        if isinstance(msg, Image) and isinstance(msg.data, bytes):
            return msg
        stamp = msg.header.stamp
        return Image(
            header=Header(
                stamp=Time(sec=int(stamp.sec), nanosec=int(stamp.nanosec)),
                frame_id=str(msg.header.frame_id),
            ),
            height=int(msg.height),
            width=int(msg.width),
            encoding=str(msg.encoding),
            is_bigendian=int(msg.is_bigendian),
            step=int(msg.step),
            data=as_bytes(msg.data),
        )
    except AttributeError as exc:
        raise MiddlewareError(
            f"{type(msg).__name__} is not a {ROS_TYPES[kind]} message: {exc}"
        ) from None
    except (TypeError, ValueError) as exc:
        raise MiddlewareError(
            f"bad {ROS_TYPES[kind]} field in {type(msg).__name__}: {exc}"
        ) from None


# QoS lives in the core (remobot_ros.qos), beside what each publisher offers


class Logger(Protocol):
    """What node code may call on ``ctx.logger`` (``logging.Logger`` and rclpy's logger fit)."""

    def debug(self, msg: str, /) -> Any: ...
    def info(self, msg: str, /) -> Any: ...
    def warning(self, msg: str, /) -> Any: ...
    def error(self, msg: str, /) -> Any: ...


class Publisher(Protocol):
    topic: str

    def publish(self, msg: Any) -> None: ...

    def get_subscription_count(self) -> int:
        """Matched subscriptions now (rclpy's name); a message published at 0 reaches nobody."""
        ...


class Subscription(Protocol):
    topic: str


class Timer(Protocol):
    def cancel(self) -> None: ...


class Context(abc.ABC):
    """One node on one backend. Not thread-safe except :meth:`Publisher.publish` and
    :meth:`shutdown`; callbacks run on the thread that calls :meth:`spin`/:meth:`spin_once`.

    Use as a context manager (``with open_backend(...) as ctx:``) so :meth:`shutdown`
    always runs.
    """

    #: the backend's name: "rclpy", "dds" or "inproc"
    backend: str = ""

    def __init__(
        self, *, node_name: str, namespace: str = "", ros_args: Sequence[str] | None = None
    ) -> None:
        if not is_valid_token(node_name):
            raise ConfigError(
                f"node name {node_name!r} is invalid: expected letters, digits and '_', "
                "not starting with a digit"
            )
        self.node_name = node_name
        self.namespace = normalize_namespace(namespace)
        parsed = parse_ros_args(ros_args, node_name=node_name, namespace=self.namespace)
        rules = [r for r in parsed.rules if r.applies_to(node_name)]
        self._rename(rules)
        if (self.node_name, self.namespace) != (node_name, normalize_namespace(namespace)):
            # a parameter file's entries are the renamed node's, as rcl reads them
            parsed = parse_ros_args(ros_args, node_name=self.node_name, namespace=self.namespace)
        #: the parameters the ROS arguments give this node (``-p``, ``--params-file``)
        self.ros_parameters = parsed.parameters
        #: the topic remappings (absolute FROM -> absolute TO), the first match wins
        self.topic_remaps = self._topic_remaps(rules)
        self.ignored_ros_args = parsed.ignored
        self._clock_ns: int = 0  # the newest /clock (use_sim_time)

    def _rename(self, rules: Sequence[RemapRule]) -> None:
        """``__node:=`` / ``__name:=`` and ``__ns:=`` (the first of each wins, as in rcl)."""
        name = next((r for r in rules if r.source in ("__node", "__name")), None)
        if name is not None:
            if not is_valid_token(name.target):
                raise ConfigError(
                    f"ROS argument -r {name.source}:={name.target}: node name "
                    f"{name.target!r} is invalid: expected letters, digits and '_'"
                )
            self.node_name = name.target
        ns = next((r for r in rules if r.source == "__ns"), None)
        if ns is not None:
            if not ns.target.startswith("/"):
                raise ConfigError(
                    f"ROS argument -r __ns:={ns.target}: expected an absolute namespace "
                    f"('/{ns.target}')"
                )
            try:
                self.namespace = normalize_namespace(ns.target)
            except MiddlewareError as exc:
                raise ConfigError(f"ROS argument -r __ns:={ns.target}: {exc}") from None

    def _topic_remaps(self, rules: Sequence[RemapRule]) -> list[tuple[str, str]]:
        remaps = []
        for rule in rules:
            if rule.source.startswith("__"):
                continue
            try:
                remaps.append((self._expand(rule.source), self._expand(rule.target)))
            except MiddlewareError as exc:
                raise ConfigError(f"ROS argument -r {rule.source}:={rule.target}: {exc}") from None
        return remaps

    # -- names and time -------------------------------------------------------------
    def _expand(self, topic: str) -> str:
        return resolve_topic(topic, namespace=self.namespace, node_name=self.node_name)

    def resolve(self, topic: str) -> str:
        """The absolute topic name (``remobot/command`` in ``/ns`` -> ``/ns/remobot/command``),
        then the first ``-r`` remapping whose FROM (expanded the same way) is that name."""
        name = self._expand(topic)
        return next((to for source, to in self.topic_remaps if source == name), name)

    @property
    def use_sim_time(self) -> bool:
        """ROS's ``use_sim_time`` parameter of this node (``-p use_sim_time:=true``): the
        node clock is the newest ``/clock`` (0 before the first), as in ROS 2."""
        value = self.ros_parameters.get("use_sim_time", False)
        if not isinstance(value, bool):
            raise ConfigError(f"parameter use_sim_time must be true or false, got {value!r}")
        return value

    def now_ns(self) -> int:
        """The node clock in nanoseconds: system time (since the epoch), or with
        ``use_sim_time`` the simulated time of ``/clock``."""
        return self._clock_ns if self.use_sim_time else time.time_ns()

    def _start_time_source(self) -> None:
        """With ``use_sim_time``, follow ``/clock`` (subclasses call it once they can
        subscribe)."""
        if self.use_sim_time:
            self.create_subscription(topics.CLOCK_TOPIC, "clock", self._on_clock, qos=CLOCK_QOS)

    def _on_clock(self, msg: Clock) -> None:
        self._clock_ns = msg.clock.to_ns()

    def _timer_clock(self, steady: bool) -> Callable[[], float]:
        """Seconds on the clock a timer runs on: steady, or the node clock (sim time)."""
        if steady or not self.use_sim_time:
            return time.monotonic
        return lambda: self._clock_ns / 1e9

    def _check_open(self) -> None:
        """Raise :class:`MiddlewareError` when the node has been shut down."""
        if not self.ok():
            raise MiddlewareError(f"node {self.node_name!r} is shut down")

    # -- entities -------------------------------------------------------------------
    @property
    @abc.abstractmethod
    def logger(self) -> Logger: ...

    @abc.abstractmethod
    def create_publisher(
        self, topic: str, kind: MessageKind, *, qos: QoS = DEFAULT_QOS
    ) -> Publisher: ...

    @abc.abstractmethod
    def create_subscription(
        self,
        topic: str,
        kind: MessageKind,
        callback: Callable[[Any], None],
        *,
        qos: QoS = DEFAULT_QOS,
    ) -> Subscription: ...

    @abc.abstractmethod
    def create_timer(
        self, period_s: float, callback: Callable[[], None], *, steady: bool = False
    ) -> Timer:
        """Call ``callback`` every ``period_s`` on the node clock (simulated time with
        ``use_sim_time``, as ROS 2 timers), or on the steady clock with ``steady``."""

    # -- execution ------------------------------------------------------------------
    @abc.abstractmethod
    def spin_once(self, timeout_s: float | None = 0.0) -> bool:
        """Run the callbacks that are ready (waiting up to ``timeout_s``); True if any ran."""

    def spin(self) -> None:
        """Run callbacks until :meth:`shutdown` (from a callback or another thread) or Ctrl-C.

        As in rclpy, an exception raised by a callback propagates out of ``spin``:
        nodes catch and log bad input inside their callbacks.
        """
        try:
            while self.ok():
                self.spin_once(0.1)
        except KeyboardInterrupt:
            pass

    def spin_until(self, done: Callable[[], bool], *, timeout_s: float) -> bool:
        """Spin until ``done()`` is true (returns True) or ``timeout_s`` passes (False)."""
        deadline = time.monotonic() + timeout_s
        while not done():
            left = deadline - time.monotonic()
            if left <= 0 or not self.ok():
                return done()
            self.spin_once(min(left, 0.05))
        return True

    @abc.abstractmethod
    def ok(self) -> bool:
        """False once :meth:`shutdown` was called."""

    @abc.abstractmethod
    def shutdown(self) -> None:
        """Release the node's entities; idempotent."""

    def __enter__(self) -> Context:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.shutdown()

    # -- parameters -----------------------------------------------------------------
    def load_config(
        self,
        cls: type[T],
        *,
        cli: argparse.Namespace | None = None,
        overrides: Mapping[str, Any] | None = None,
    ) -> T:
        """Build the node's config dataclass ``cls``.

        Precedence (low to high): dataclass defaults, ROS parameters (rclpy backend
        only, declared here from ``cls``), command-line flags the user gave (made
        with :func:`remobot_ros.config.add_arguments`), then ``overrides``. On rclpy the
        declared parameters end up equal to the returned config. A ROS parameter given
        by a former name of a setting (``-p k:=5`` for ``remobot.k``) is taken, with a
        warning that names the new name.
        """
        given: dict[str, Any] = {}
        if cli is not None:
            given.update(config_mod.given_values(cls, cli))
        given.update(config_mod.canonical(cls, overrides or {}))
        for old, new in config_mod.former_names(cls, self.ros_parameters).items():
            self.logger.warning(
                f"parameter {old!r} is now {new!r}: {old}:={self.ros_parameters[old]!r} is "
                f"taken as {new} (rename it in the launch or parameter file)"
            )
            if new not in given and new not in self.ros_parameters:
                given[new] = self.ros_parameters[old]
        values = self._parameter_values(cls, given)
        values.update(given)
        return config_mod.from_mapping(cls, values)

    def _parameter_values(self, cls: type, given: Mapping[str, Any]) -> dict[str, Any]:
        """Values from the backend's parameter system: here the ROS arguments' (``-p``,
        ``--params-file``) for the settings of ``cls``; ``given``: the values of flags and
        overrides, which win."""
        names = {s.name for s in config_mod.settings(cls)}
        return {k: v for k, v in self.ros_parameters.items() if k in names}

    def watch_config(self, config: Any, apply: Callable[[Any], None]) -> None:
        """Hand run-time parameter changes of ``config``'s settings to ``apply(new_config)``.

        On rclpy, ``ros2 param set`` of a field marked ``runtime`` is validated through the
        config dataclass and applied by ``apply`` (which raises :class:`ConfigError` to
        refuse it), every other field is read-only. dds and inproc have no parameter
        service: nothing changes a running node there.
        """
        return


def spin_all(contexts: list[Context], *, done: Callable[[], bool], timeout_s: float) -> bool:
    """Spin several contexts in this thread, round robin, until ``done()`` or the timeout.

    On the inproc backend each ``spin_once(0)`` runs at most one callback, so a
    single-threaded run of several nodes is deterministic.
    """
    if not contexts:
        raise MiddlewareError("spin_all needs at least one context")
    deadline = time.monotonic() + timeout_s
    while not done():
        if time.monotonic() >= deadline or not all(c.ok() for c in contexts):
            return done()
        ran = False
        for ctx in contexts:
            ran = ctx.spin_once(0.0) or ran
        if not ran:
            contexts[0].spin_once(0.005)
    return True
