"""The ``dds`` backend: Eclipse Cyclone DDS speaking ROS 2's wire conventions.

A ROS 2 graph on ``rmw_cyclonedds_cpp`` (same domain, reachable network) sees these
topics as ordinary ROS topics:

* topic ``remobot/command`` of a node in namespace ``/`` is the DDS topic
  ``rt/remobot/command`` (see :mod:`remobot_ros.middleware.names`);
* types are ``std_msgs::msg::dds_::String_`` and ``sensor_msgs::msg::dds_::Image_``
  (with ``std_msgs::msg::dds_::Header_``, ``builtin_interfaces::msg::dds_::Time_``),
  final structs in plain XCDR1 (:mod:`remobot_ros.middleware.dds_types`);
* QoS maps one to one: reliable / best effort, keep-last ``depth``, volatile /
  transient local, and data representation XCDR1 as ``rmw_cyclonedds_cpp`` sets it.

The domain id is ``ROS_DOMAIN_ID`` (default 0), as in ROS 2; Cyclone reads its
configuration from ``CYCLONEDDS_URI`` (tests use :mod:`~remobot_ros.middleware.loopback`).
One participant per process and domain is shared by all nodes, as ROS 2 does.
Callbacks run on the thread that spins the context; ``publish`` and ``shutdown``
may be called from any thread.

The process's participant and its endpoints carry the USER_DATA that Jazzy's rmw
gives them, and each node is announced on ``ros_discovery_info`` as rmw does, so
``ros2 node list`` / ``ros2 node info`` and the ``ros2 topic`` tools see the nodes
(:mod:`~remobot_ros.middleware.dds_graph`).
"""

from __future__ import annotations

import argparse
import logging
import os
import threading
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, TypeVar

from remobot_ros.errors import ConfigError, MiddlewareError
from remobot_ros.middleware.base import (
    DEFAULT_QOS,
    ROS_TYPES,
    Context,
    Logger,
    MessageKind,
    QoS,
    check_kind,
    to_neutral,
)
from remobot_ros.middleware.names import dds_topic_name
from remobot_ros.middleware.timers import Timer, TimerSet
from remobot_ros.optional import require

if TYPE_CHECKING:
    from remobot_ros.middleware.dds_params import ServiceServer
    from remobot_ros.middleware.read_only_params import ReadOnlyParameters

T = TypeVar("T")

require("cyclonedds", purpose="the dds middleware backend")

from cyclonedds.core import GuardCondition, Policy, Qos, ReadCondition, WaitSet  # noqa: E402
from cyclonedds.domain import DomainParticipant  # noqa: E402
from cyclonedds.internal import InvalidSample  # noqa: E402
from cyclonedds.pub import DataWriter  # noqa: E402
from cyclonedds.sub import DataReader  # noqa: E402
from cyclonedds.topic import Topic  # noqa: E402
from cyclonedds.util import duration  # noqa: E402

from remobot_ros.middleware.dds_graph import (  # noqa: E402
    PARTICIPANT_USER_DATA,
    NodeEntities,
    announce_on,
    endpoint_user_data,
)
from remobot_ros.middleware.dds_take import take  # noqa: E402
from remobot_ros.middleware.dds_types import IDL_TYPES  # noqa: E402

#: samples taken from one reader per take() call
_TAKE_BATCH = 16
#: wait between retries of a service reply whose client reader is not matched yet
_REPLY_RETRY_S = 0.01
_ANY_STATE = 0  # cyclonedds: mask 0 = any sample/view/instance state

_participants: dict[int, DomainParticipant] = {}
_graphs: dict[int, NodeEntities] = {}
_topics: dict[tuple[int, str, str], Topic] = {}
_lock = threading.Lock()


def domain_id_from_env(env: dict[str, str] | None = None) -> int:
    """``ROS_DOMAIN_ID`` as an int (0 when unset), validated to 0..232."""
    raw = (os.environ if env is None else env).get("ROS_DOMAIN_ID", "").strip()
    if not raw:
        return 0
    if not raw.isdigit() or not 0 <= int(raw) <= 232:
        raise ConfigError(f"ROS_DOMAIN_ID={raw!r} is invalid: expected an integer in 0..232")
    return int(raw)


def _participant_and_graph(domain_id: int) -> tuple[DomainParticipant, NodeEntities]:
    """The process's participant on ``domain_id`` (created on first use, with the
    ``enclave=/;`` USER_DATA of a ROS 2 participant) and the announcer of its nodes."""
    with _lock:
        if domain_id not in _participants:
            try:
                dp = DomainParticipant(
                    domain_id, qos=Qos(Policy.Userdata(data=PARTICIPANT_USER_DATA))
                )
            except Exception as exc:
                raise MiddlewareError(
                    f"cannot create a Cyclone DDS participant on domain {domain_id} "
                    f"(CYCLONEDDS_URI={os.environ.get('CYCLONEDDS_URI', '')!r}): {exc}"
                ) from exc
            _graphs[domain_id] = announce_on(dp)
            _participants[domain_id] = dp
        return _participants[domain_id], _graphs[domain_id]


def _topic(dp: DomainParticipant, domain_id: int, name: str, idl_type: type) -> Topic:
    key = (domain_id, name, idl_type.__name__)
    with _lock:
        if key not in _topics:
            _topics[key] = Topic(dp, name, idl_type)
        return _topics[key]


def dds_qos(qos: QoS, *, user_data: bytes = b"") -> Qos:
    """The Cyclone QoS for a :class:`~remobot_ros.middleware.base.QoS`, with ``user_data``
    (an endpoint's ``typehash=...;``, see :func:`~.dds_graph.endpoint_user_data`)."""
    return Qos(
        Policy.Reliability.Reliable(max_blocking_time=duration(milliseconds=100))
        if qos.reliable
        else Policy.Reliability.BestEffort,
        Policy.History.KeepLast(depth=qos.depth),
        Policy.Durability.TransientLocal if qos.transient_local else Policy.Durability.Volatile,
        Policy.DataRepresentation(use_cdrv0_representation=True),
        *([Policy.Userdata(data=user_data)] if user_data else []),
    )


@dataclass(eq=False)
class _Publisher:
    topic: str
    kind: str
    writer: Any
    convert: Callable[[Any], Any]
    owner: DdsContext

    def publish(self, msg: Any) -> None:
        writer = self.writer  # a local reference keeps the entity alive during write
        if writer is None or not self.owner.ok():
            raise MiddlewareError(f"publisher on {self.topic!r}: node is shut down")
        writer.write(self.convert(msg))

    def get_subscription_count(self) -> int:
        writer = self.writer
        if writer is None or not self.owner.ok():
            return 0
        return int(writer.get_publication_matched_status().current_count)


@dataclass(eq=False)
class _Subscription:
    topic: str
    kind: str
    reader: Any
    condition: Any
    callback: Callable[[Any], None]


class DdsContext(Context):
    """A node on Cyclone DDS."""

    backend = "dds"

    def __init__(
        self,
        *,
        node_name: str,
        namespace: str = "",
        domain_id: int | None = None,
        ros_args: Sequence[str] | None = None,
    ) -> None:
        super().__init__(node_name=node_name, namespace=namespace, ros_args=ros_args)
        self.domain_id = domain_id_from_env() if domain_id is None else domain_id
        self._dp, self._graph = _participant_and_graph(self.domain_id)
        self._waitset = WaitSet(self._dp)
        self._guard = GuardCondition(self._dp)
        self._waitset.attach(self._guard)
        self._pubs: list[_Publisher] = []
        self._subs: list[_Subscription] = []
        self._services: list[ServiceServer] = []  # the parameter services, once configured
        self._params: ReadOnlyParameters | None = None
        self._timers = TimerSet()
        self._state_lock = threading.Lock()
        self._ok = True
        self._spinning = False
        self._logger = logging.getLogger(f"remobot.{self.node_name}")
        self._graph_key = self._graph.add_node(namespace=self.namespace, name=self.node_name)
        self._start_time_source()

    @property
    def logger(self) -> Logger:
        return self._logger

    def create_publisher(
        self, topic: str, kind: MessageKind, *, qos: QoS = DEFAULT_QOS
    ) -> _Publisher:
        self._check_open()
        idl_type, convert = IDL_TYPES[check_kind(kind)]
        name = self.resolve(topic)
        dds_topic = _topic(self._dp, self.domain_id, dds_topic_name(name), idl_type)
        user_data = endpoint_user_data(ROS_TYPES[kind])
        writer = DataWriter(self._dp, dds_topic, qos=dds_qos(qos, user_data=user_data))
        pub = _Publisher(name, kind, writer, convert, self)
        self._pubs.append(pub)
        self._graph.add_endpoint(self._graph_key, writer.guid.bytes, reader=False)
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
        idl_type, _ = IDL_TYPES[check_kind(kind)]
        name = self.resolve(topic)
        dds_topic = _topic(self._dp, self.domain_id, dds_topic_name(name), idl_type)
        user_data = endpoint_user_data(ROS_TYPES[kind])
        reader = DataReader(self._dp, dds_topic, qos=dds_qos(qos, user_data=user_data))
        condition = ReadCondition(reader, _ANY_STATE)
        self._waitset.attach(condition)
        sub = _Subscription(name, kind, reader, condition, callback)
        self._subs.append(sub)
        self._graph.add_endpoint(self._graph_key, reader.guid.bytes, reader=True)
        return sub

    def load_config(
        self,
        cls: type[T],
        *,
        cli: argparse.Namespace | None = None,
        overrides: Mapping[str, Any] | None = None,
    ) -> T:
        """As :meth:`Context.load_config`; the node then serves ROS 2's parameter services,
        read-only, from the config (``ros2 param list/get/describe/dump`` work; ``set``
        is refused with a reason). Called again, it serves the newer config."""
        config = super().load_config(cls, cli=cli, overrides=overrides)
        self._serve_parameters(config)
        return config

    def _serve_parameters(self, config: Any) -> None:
        from remobot_ros.middleware.dds_params import parameter_servers
        from remobot_ros.middleware.read_only_params import ReadOnlyParameters

        self._check_open()
        node = self.resolve("~")
        first = self._params is None
        self._params = ReadOnlyParameters.from_config(config, node=node, backend=self.backend)
        if not first:
            return  # the services answer from the newer config
        self._services = parameter_servers(
            self._dp,
            node=node,
            params=lambda: self._params,
            topic=lambda name, idl_type: _topic(self._dp, self.domain_id, name, idl_type),
            qos=dds_qos,
            participant_gid=self._dp.guid.bytes,
        )
        for server in self._services:
            self._waitset.attach(server.condition)
        self._graph.add_endpoints(
            self._graph_key,
            readers=[s.reader.guid.bytes for s in self._services],
            writers=[s.writer.guid.bytes for s in self._services],
        )

    def create_timer(
        self, period_s: float, callback: Callable[[], None], *, steady: bool = False
    ) -> Timer:
        self._check_open()
        timer = self._timers.add(period_s, callback, clock=self._timer_clock(steady))
        self._guard.set(True)  # a spinner waiting without timers re-plans its wait
        return timer

    # -- execution ------------------------------------------------------------------
    def spin_once(self, timeout_s: float | None = 0.0) -> bool:
        with self._state_lock:
            if not self._ok:
                return False
            self._spinning = True
        try:
            return self._spin_once(timeout_s)
        finally:
            with self._state_lock:
                self._spinning = False
                closing = not self._ok
            if closing:
                self._destroy()

    def _spin_once(self, timeout_s: float | None) -> bool:
        waits = [w for w in (timeout_s, self._timers.seconds_to_next()) if w is not None]
        if any(s.waiting for s in self._services):
            waits.append(_REPLY_RETRY_S)  # a reply waits for its client's reader
        wait_s = min(waits) if waits else 3600.0
        if wait_s > 0:
            self._waitset.wait(int(wait_s * 1e9))  # 0 on timeout: timers may be due now
        self._guard.set(False)
        ran = False
        for sub in list(self._subs):
            while self._ok and sub.condition.is_triggered():  # a sample (or notice) waits
                samples = take(sub.reader, _TAKE_BATCH)  # Ctrl-C cannot crash it
                for sample in samples:
                    if not isinstance(sample, InvalidSample):  # dispose/unregister notices
                        sub.callback(to_neutral(sub.kind, sample))
                        ran = True
                if len(samples) < _TAKE_BATCH:
                    break
        for server in self._services:
            ran = server.spin_once() or ran
        callback = self._timers.pop_due() if self._ok else None
        if callback is not None:
            callback()
            ran = True
        return ran

    def ok(self) -> bool:
        return self._ok

    def shutdown(self) -> None:
        with self._state_lock:
            if not self._ok:
                return
            self._ok = False
            deferred = self._spinning
        if deferred:
            self._guard.set(True)  # the spinning thread wakes up and destroys
        else:
            self._destroy()

    def _destroy(self) -> None:
        """Delete readers and writers: cyclonedds deletes an entity with its last Python
        reference, so the handles given to the node code let go of theirs too. The
        node leaves the ROS graph first (its announcement is withdrawn)."""
        self._graph.remove_node(self._graph_key)
        self._timers.cancel_all()
        for sub in self._subs:
            self._waitset.detach(sub.condition)
            sub.condition = sub.reader = None
        for pub in self._pubs:
            pub.writer = None
        for server in self._services:
            self._waitset.detach(server.condition)
        self._services = []
        self._waitset.detach(self._guard)
        self._subs.clear()
        self._pubs.clear()
