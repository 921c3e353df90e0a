"""ROS 2's parameter services for a dds node, answered from its config (read-only).

Six services per node, as rclpy and rclcpp create them (``/<node>/list_parameters``,
``get_parameters``, ``get_parameter_types``, ``describe_parameters``,
``set_parameters``, ``set_parameters_atomically``), so ``ros2 param list/get/describe/
dump`` work against a dds node and ``ros2 param set`` gets a reason instead of a
timeout. The answers are :class:`~.read_only_params.ReadOnlyParameters`'.

Services on the wire, as rmw_cyclonedds_cpp (2.2) makes them:

* a request topic ``rq<service>Request`` read by the server and a reply topic
  ``rr<service>Reply`` written by it (``rq/policy_node/list_parametersRequest``),
  QoS ``rmw_qos_profile_services_default`` (reliable, keep-last 10, volatile);
* each sample is the request header (``uint64 guid``, ``int64 seq``) then the message
  (:mod:`.dds_param_types`); the reply copies its request's header;
* both endpoints carry ``serviceid=<id>;typehash=...;`` in USER_DATA (a client asks
  for a server whose request reader and reply writer share a ``serviceid``); a
  client's carry ``clientid=<id>;``, and the server answers only once it has matched
  the reply reader of the request's client (else the reply would be lost), waiting
  up to :data:`REPLY_WAIT_S`.
"""

from __future__ import annotations

import itertools
import logging
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from cyclonedds.core import Policy, ReadCondition
from cyclonedds.internal import InvalidSample
from cyclonedds.pub import DataWriter
from cyclonedds.sub import DataReader

from remobot_ros.middleware import dds_param_types as t
from remobot_ros.middleware.dds_graph import endpoint_user_data, parse_user_data
from remobot_ros.middleware.dds_take import take
from remobot_ros.middleware.read_only_params import (
    PARAMETER_BOOL,
    PARAMETER_DOUBLE,
    PARAMETER_INTEGER,
    PARAMETER_STRING,
    Parameter,
    ReadOnlyParameters,
)
from remobot_ros.qos import QoS

#: service name (relative to the node) -> rcl_interfaces/srv type
SERVICES: dict[str, str] = {
    "describe_parameters": "DescribeParameters",
    "get_parameters": "GetParameters",
    "get_parameter_types": "GetParameterTypes",
    "list_parameters": "ListParameters",
    "set_parameters": "SetParameters",
    "set_parameters_atomically": "SetParametersAtomically",
}
#: rmw_qos_profile_services_default
SERVICE_QOS = QoS(reliable=True, depth=10)
#: how long a reply waits for the client's reply reader to be matched
REPLY_WAIT_S = 5.0
_ids = itertools.count(1)
_log = logging.getLogger("remobot.dds_params")


def service_topics(service: str) -> tuple[str, str]:
    """``"/n/list_parameters"`` -> the DDS request and reply topic names."""
    return f"rq{service}Request", f"rr{service}Reply"


def service_id(participant_gid: bytes, counter: int) -> str:
    """A server's id as rmw_cyclonedds_cpp makes one: the participant's GUID prefix with
    a big-endian counter as entity id, printed as hex bytes joined by dots."""
    raw = participant_gid[:12] + counter.to_bytes(4, "big")
    return f"{raw[0]:>2x}" + "".join(f".{b:x}" for b in raw[1:])


def value_of(value: Any) -> tuple[int, Any]:
    """A ``ParameterValue_``'s (type id, scalar value) (scalars only; arrays as None)."""
    kind = int(value.type)
    field = {
        PARAMETER_BOOL: "bool_value",
        PARAMETER_INTEGER: "integer_value",
        PARAMETER_DOUBLE: "double_value",
        PARAMETER_STRING: "string_value",
    }.get(kind)
    return kind, (getattr(value, field) if field else None)


def to_value(type_id: int, value: Any) -> t.ParameterValue_:
    """A ``ParameterValue_`` of a scalar parameter."""
    msg = t.ParameterValue_(type=type_id)
    if type_id == PARAMETER_BOOL:
        msg.bool_value = bool(value)
    elif type_id == PARAMETER_INTEGER:
        msg.integer_value = int(value)
    elif type_id == PARAMETER_DOUBLE:
        msg.double_value = float(value)
    elif type_id == PARAMETER_STRING:
        msg.string_value = str(value)
    return msg


def _descriptor(param: Parameter) -> t.ParameterDescriptor_:
    """The ``ParameterDescriptor`` of one read-only parameter, its range included."""
    desc = t.ParameterDescriptor_(
        name=param.name,
        type=param.type_id,
        description=param.description,
        additional_constraints=param.additional_constraints,
        read_only=True,
    )
    if param.value_range is None:  # (only an int or a float has one)
        return desc
    low, high = param.value_range
    if param.type_id == PARAMETER_INTEGER:
        desc.integer_range = [t.IntegerRange_(from_value=low, to_value=high)]
    else:
        desc.floating_point_range = [t.FloatingPointRange_(from_value=low, to_value=high)]
    return desc


def answer(params: ReadOnlyParameters, srv_type: str, request: Any) -> Any:
    """The response (without header) of service ``srv_type`` to ``request``."""
    if srv_type == "ListParameters":
        names, prefixes = params.list_names(list(request.prefixes), int(request.depth))
        return t.ListParametersResponse_(
            result=t.ListParametersResult_(names=names, prefixes=prefixes)
        )
    if srv_type == "GetParameters":
        return t.GetParametersResponse_(
            values=[to_value(k, v) for k, v in params.get(list(request.names))]
        )
    if srv_type == "GetParameterTypes":
        return t.GetParameterTypesResponse_(types=params.types(list(request.names)))
    if srv_type == "DescribeParameters":
        return t.DescribeParametersResponse_(
            descriptors=[_descriptor(p) for p in params.describe(list(request.names))]
        )
    reasons = [params.refuse(p.name, *value_of(p.value)) for p in request.parameters]
    if srv_type == "SetParameters":
        return t.SetParametersResponse_(
            results=[t.SetParametersResult_(successful=False, reason=r) for r in reasons]
        )
    return t.SetParametersAtomicallyResponse_(
        result=t.SetParametersResult_(successful=False, reason="; ".join(reasons))
    )


@dataclass
class _Pending:
    response: Any
    client_id: str
    deadline: float


class ServiceServer:
    """One service's request reader and reply writer on participant ``dp``.

    ``handle(request) -> response`` (IDL samples; the header is copied here).
    ``topic(name, idl_class)`` gives the participant's DDS topic (``dds`` caches them)
    and ``qos`` maps a :class:`QoS` and USER_DATA to Cyclone's (``dds.dds_qos``).
    """

    def __init__(
        self,
        dp: Any,
        *,
        service: str,
        srv_type: str,
        handle: Callable[[Any], Any],
        topic: Callable[[str, type], Any],
        qos: Callable[..., Any],
        participant_gid: bytes,
    ) -> None:
        self.service = service
        self.srv_type = srv_type
        self._handle = handle
        request_cls, response_cls = t.SERVICE_TYPES[srv_type]
        request_topic, reply_topic = service_topics(service)
        extra = f"serviceid={service_id(participant_gid, next(_ids))};"
        base = f"rcl_interfaces/srv/{srv_type}"
        self.reader = DataReader(
            dp,
            topic(request_topic, request_cls),
            qos=qos(SERVICE_QOS, user_data=endpoint_user_data(base + "_Request", extra=extra)),
        )
        self.writer = DataWriter(
            dp,
            topic(reply_topic, response_cls),
            qos=qos(SERVICE_QOS, user_data=endpoint_user_data(base + "_Response", extra=extra)),
        )
        self.condition = ReadCondition(self.reader, 0)
        self._pending: list[_Pending] = []

    @property
    def waiting(self) -> bool:
        """True while a reply waits for its client's reader."""
        return bool(self._pending)

    def spin_once(self) -> bool:
        """Answer the requests that came in and retry waiting replies; True if any."""
        ran = False
        requests = take(self.reader, 16) if self.condition.is_triggered() else []
        for request in requests:  # (take: Ctrl-C cannot crash it)
            if isinstance(request, InvalidSample):
                continue
            try:
                response = self._handle(request)
            except Exception as exc:  # a peer's request must not stop the node: log it
                _log.warning(f"{self.service}: cannot answer a request: {exc!r}")
                continue
            response.header_guid = request.header_guid
            response.header_seq = request.header_seq
            client = self._client_id(request.sample_info.publication_handle)
            if client is not None:
                self._pending.append(_Pending(response, client, time.monotonic() + REPLY_WAIT_S))
            ran = True
        if self._pending:
            ran = self._flush() or ran
        return ran

    def _client_id(self, handle: int) -> str | None:
        """The ``clientid`` of the request's writer ("" if it has none; None if gone)."""
        try:
            endpoint = self.reader.get_matched_publication_data(handle)
        except Exception:
            return None
        if endpoint is None:
            return None
        return parse_user_data(_user_data(endpoint.qos)).get("clientid", "")

    def _flush(self) -> bool:
        matched = None
        sent = False
        now = time.monotonic()
        keep = []
        for item in self._pending:
            if item.client_id:
                if matched is None:
                    matched = self._matched_clients()
                if item.client_id not in matched:
                    if now < item.deadline:
                        keep.append(item)
                    continue
            self.writer.write(item.response)
            sent = True
        self._pending = keep
        return sent

    def _matched_clients(self) -> set[str]:
        out = set()
        for handle in self.writer.get_matched_subscriptions():
            try:
                endpoint = self.writer.get_matched_subscription_data(handle)
            except Exception:
                continue
            if endpoint is not None:
                out.add(parse_user_data(_user_data(endpoint.qos)).get("clientid", ""))
        return out


def _user_data(qos: Any) -> bytes:
    return bytes(qos[Policy.Userdata].data) if Policy.Userdata in qos else b""


def parameter_servers(
    dp: Any,
    *,
    node: str,
    params: Callable[[], ReadOnlyParameters],
    topic: Callable[[str, type], Any],
    qos: Callable[..., Any],
    participant_gid: bytes,
) -> list[ServiceServer]:
    """The six parameter services of the node whose fully qualified name is ``node``;
    ``params()`` gives the parameters to answer from (the node's latest config)."""
    prefix = "" if node == "/" else node
    return [
        ServiceServer(
            dp,
            service=f"{prefix}/{name}",
            srv_type=srv_type,
            handle=lambda request, srv_type=srv_type: answer(params(), srv_type, request),
            topic=topic,
            qos=qos,
            participant_gid=participant_gid,
        )
        for name, srv_type in SERVICES.items()
    ]
