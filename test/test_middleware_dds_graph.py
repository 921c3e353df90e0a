"""The dds backend in the ROS graph, without ROS 2: what it announces and serves.

* the bookkeeping of a participant's nodes and endpoints (every change announced);
* USER_DATA as rmw_cyclonedds_cpp writes and parses it;
* over DDS, seen by a plain cyclonedds program (its own types, no project code):
  ``ros_discovery_info`` lists our node with the GUIDs of its endpoints and of the
  participant, late joiners get it (transient local), endpoints carry the type hash,
  and a node that shuts down is withdrawn;
* the read-only parameter services answered over DDS, including a reply held back
  until the client's reply reader is matched;
* ``ReadOnlyParameters.list`` against a brute-force reading of rclpy's rule.

The same behaviour against the real ROS 2 tools is in ``test_ros2_graph.py``.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from remobot_ros.config import option
from remobot_ros.errors import MiddlewareError
from remobot_ros.middleware import dds_topic_name
from remobot_ros.middleware.dds_graph import (
    NodeEntities,
    endpoint_user_data,
    format_gid,
    parse_user_data,
)
from remobot_ros.middleware.read_only_params import (
    DEPTH_RECURSIVE,
    PARAMETER_DOUBLE,
    PARAMETER_INTEGER,
    PARAMETER_NOT_SET,
    PARAMETER_STRING,
    Parameter,
    ReadOnlyParameters,
)
from remobot_ros.ros_types import type_hash
from remobot_ros.topics import COMMAND_TOPIC, EXECUTED_TOPIC, STRING_TYPE

CHILD_TIMEOUT_S = 40.0
GID_A, GID_B, GID_C = bytes(range(16)), bytes(range(1, 17)), bytes(range(2, 18))


# -- bookkeeping -----------------------------------------------------------------------
def test_every_change_is_announced_with_the_whole_list():
    seen = []
    graph = NodeEntities(GID_A, lambda gid, nodes: seen.append((gid, nodes)))
    a = graph.add_node(namespace="/", name="policy_node")
    b = graph.add_node(namespace="/robot1", name="teleop")
    graph.add_endpoint(a, GID_B, reader=True)
    graph.add_endpoint(a, GID_C, reader=False)
    graph.remove_endpoint(a, GID_B)
    graph.add_endpoints(b, readers=[GID_A], writers=[GID_B, GID_C])  # one announcement
    graph.remove_node(b)
    graph.remove_node(b)  # already gone: nothing announced
    assert all(gid == GID_A for gid, _ in seen)
    assert [nodes for _, nodes in seen] == [
        [("/", "policy_node", [], [])],
        [("/", "policy_node", [], []), ("/robot1", "teleop", [], [])],
        [("/", "policy_node", [GID_B], []), ("/robot1", "teleop", [], [])],
        [("/", "policy_node", [GID_B], [GID_C]), ("/robot1", "teleop", [], [])],
        [("/", "policy_node", [], [GID_C]), ("/robot1", "teleop", [], [])],
        [("/", "policy_node", [], [GID_C]), ("/robot1", "teleop", [GID_A], [GID_B, GID_C])],
        [("/", "policy_node", [], [GID_C])],
    ]


def test_bookkeeping_errors_name_the_value():
    with pytest.raises(MiddlewareError, match="16 bytes, got 3"):
        NodeEntities(b"abc", lambda *a: None)
    graph = NodeEntities(GID_A, lambda *a: None)
    with pytest.raises(MiddlewareError, match="node key 7"):
        graph.add_endpoint(7, GID_B, reader=True)


def test_user_data_as_rmw_writes_and_parses_it():
    raw = endpoint_user_data(STRING_TYPE, extra="serviceid= 1.f.2;")
    assert raw == f"serviceid= 1.f.2;typehash={type_hash(STRING_TYPE)};".encode()
    assert parse_user_data(raw) == {"serviceid": " 1.f.2", "typehash": type_hash(STRING_TYPE)}
    # rmw's parse_key_value: entries without '=' or with an empty key are skipped
    assert parse_user_data(b"enclave=/;junk;=x;a=b=c;") == {"enclave": "/", "a": "b=c"}
    assert format_gid(GID_A) == "00.01.02.03.04.05.06.07.08.09.0a.0b.0c.0d.0e.0f"


# -- over DDS, seen by a plain cyclonedds program ----------------------------------------
PLAIN_TYPES = Path(__file__).with_name("plain_ros_peer_types.py").read_text()
GRAPH_PEER = PLAIN_TYPES + textwrap.dedent(
    """
    import json, os, sys, time
    from cyclonedds.core import Policy, Qos
    from cyclonedds.domain import DomainParticipant
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic
    from cyclonedds.util import duration

    name = sys.argv[1]
    deadline = time.monotonic() + float(sys.argv[2])
    dp = DomainParticipant(int(os.environ["ROS_DOMAIN_ID"]))
    # as rmw_cyclonedds_cpp subscribes: reliable, keep-all, transient local
    info = DataReader(dp, Topic(dp, "ros_discovery_info", ParticipantEntitiesInfo_), qos=Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepAll,
        Policy.Durability.TransientLocal,
        Policy.DataRepresentation(use_cdrv0_representation=True)))
    commands = DataReader(dp, Topic(dp, sys.argv[3], String_), qos=Qos(
        Policy.Reliability.Reliable(duration(milliseconds=100)), Policy.History.KeepLast(10),
        Policy.DataRepresentation(use_cdrv0_representation=True)))

    def user_data(endpoint):
        q = endpoint.qos
        return bytes(q[Policy.Userdata].data).decode() if Policy.Userdata in q else ""

    def nodes_until(cond):
        while time.monotonic() < deadline:
            for s in info.take(N=20):
                if isinstance(s, ParticipantEntitiesInfo_):
                    nodes = {n.node_namespace + "|" + n.node_name: n
                             for n in s.node_entities_info_seq}
                    if cond(nodes):
                        return s, nodes
            time.sleep(0.05)
        sys.exit("timed out")

    sample, nodes = nodes_until(lambda nodes: any(k.endswith("|" + name) for k in nodes))
    while not commands.get_matched_publications() and time.monotonic() < deadline:
        time.sleep(0.05)
    writers = [commands.get_matched_publication_data(h)
               for h in commands.get_matched_publications()]
    info_writers = [info.get_matched_publication_data(h)
                    for h in info.get_matched_publications()]
    node = [n for k, n in nodes.items() if k.endswith("|" + name)][0]
    print(json.dumps({
        "participant": bytes(sample.gid.data).hex(),
        "namespace": node.node_namespace,
        "readers": sorted(bytes(g.data).hex() for g in node.reader_gid_seq),
        "writers": sorted(bytes(g.data).hex() for g in node.writer_gid_seq),
        "command_writers": [[e.key.bytes.hex(), e.participant_key.bytes.hex(), user_data(e)]
                            for e in writers],
        "info_writers": [[e.participant_key.bytes.hex(), user_data(e)] for e in info_writers],
    }), flush=True)
    nodes_until(lambda nodes: not any(k.endswith("|" + name) for k in nodes))
    print("withdrawn", flush=True)
    """
)


def test_a_plain_peer_sees_the_node_its_endpoints_and_their_type_hash():
    from remobot_ros.middleware.dds import DdsContext

    ctx = DdsContext(node_name="graph_probe", namespace="/probe_ns")
    pub = ctx.create_publisher(COMMAND_TOPIC, "string")
    sub = ctx.create_subscription(EXECUTED_TOPIC, "string", lambda m: None)
    # started after the announcement was written: transient local brings it
    child = subprocess.Popen(
        [
            sys.executable,
            "-c",
            GRAPH_PEER,
            "graph_probe",
            str(CHILD_TIMEOUT_S),
            dds_topic_name(pub.topic),
        ],
        env=dict(os.environ),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        line = child.stdout.readline()
        assert line, child.stderr.read()
        seen = json.loads(line)
        dp = ctx._dp
        assert seen["participant"] == dp.guid.bytes.hex()
        assert seen["namespace"] == "/probe_ns"
        assert seen["writers"] == [pub.writer.guid.bytes.hex()]
        assert seen["readers"] == [sub.reader.guid.bytes.hex()]
        hash_entry = f"typehash={type_hash(STRING_TYPE)};"
        assert [pub.writer.guid.bytes.hex(), dp.guid.bytes.hex(), hash_entry] in seen[
            "command_writers"
        ]
        info_hash = f"typehash={type_hash('rmw_dds_common/msg/ParticipantEntitiesInfo')};"
        assert [dp.guid.bytes.hex(), info_hash] in seen["info_writers"]
        ctx.shutdown()  # the node leaves the graph: announced without it
        assert child.stdout.readline().strip() == "withdrawn", child.stderr.read()
        assert child.wait(timeout=10) == 0
    finally:
        ctx.shutdown()
        if child.poll() is None:
            child.kill()
            child.wait()


# -- parameter services over DDS ---------------------------------------------------------
@dataclass(frozen=True, kw_only=True)
class ProbeConfig:
    gain: float = option(0.5, "a gain", minimum=0.0, maximum=2.0)
    steps: int = option(3, "how many steps", minimum=1)
    label: str | None = option(None, "an optional label")


def _client(dp, service: str, srv_type: str, client_id: str, *, reply_reader: bool = True):
    """A service client as rmw_cyclonedds_cpp makes one (request writer, reply reader,
    both with ``clientid=``), on its own participant."""
    from cyclonedds.pub import DataWriter
    from cyclonedds.sub import DataReader
    from cyclonedds.topic import Topic

    from remobot_ros.middleware import dds_param_types as t
    from remobot_ros.middleware.dds import dds_qos
    from remobot_ros.middleware.dds_params import SERVICE_QOS, service_topics

    request_cls, response_cls = t.SERVICE_TYPES[srv_type]
    rq, rr = service_topics(service)
    user_data = f"clientid={client_id};".encode()
    writer = DataWriter(
        dp, Topic(dp, rq, request_cls), qos=dds_qos(SERVICE_QOS, user_data=user_data)
    )

    def make_reader():
        return DataReader(
            dp, Topic(dp, rr, response_cls), qos=dds_qos(SERVICE_QOS, user_data=user_data)
        )

    return writer, (make_reader() if reply_reader else make_reader), request_cls


def _wait_replies(ctx, reader, *, count: int = 1, timeout_s: float = 10.0):
    got = []
    deadline = time.monotonic() + timeout_s
    while len(got) < count and time.monotonic() < deadline:
        ctx.spin_once(0.02)
        got.extend(reader.take(N=10))
    return got


def test_parameter_services_answer_over_dds_and_refuse_a_set():
    from cyclonedds.domain import DomainParticipant

    from remobot_ros.middleware import dds_param_types as t
    from remobot_ros.middleware.dds import DdsContext

    ctx = DdsContext(node_name="param_probe")
    ctx.load_config(ProbeConfig, overrides={"steps": 7})
    client_dp = DomainParticipant(ctx.domain_id)
    try:
        writer, reader, req = _client(
            client_dp, "/param_probe/list_parameters", "ListParameters", "c1"
        )
        assert ctx.spin_until(writer.get_matched_subscriptions, timeout_s=10)
        writer.write(req(header_guid=42, header_seq=7, prefixes=[], depth=DEPTH_RECURSIVE))
        (reply,) = _wait_replies(ctx, reader)
        assert (reply.header_guid, reply.header_seq) == (42, 7)  # the request's header back
        assert list(reply.result.names) == ["gain", "steps", "label"]

        writer, reader, req = _client(
            client_dp, "/param_probe/get_parameters", "GetParameters", "c2"
        )
        assert ctx.spin_until(writer.get_matched_subscriptions, timeout_s=10)
        writer.write(req(header_guid=1, header_seq=1, names=["steps", "label", "nope"]))
        (reply,) = _wait_replies(ctx, reader)
        values = [(v.type, v.integer_value, v.string_value) for v in reply.values]
        assert values == [
            (PARAMETER_INTEGER, 7, ""),
            (PARAMETER_STRING, 0, ""),
            (PARAMETER_NOT_SET, 0, ""),
        ]

        writer, reader, req = _client(
            client_dp, "/param_probe/set_parameters", "SetParameters", "c3"
        )
        assert ctx.spin_until(writer.get_matched_subscriptions, timeout_s=10)
        value = t.ParameterValue_(type=PARAMETER_DOUBLE, double_value=2.0)
        writer.write(req(header_guid=5, header_seq=9, parameters=[t.Parameter_("gain", value)]))
        (reply,) = _wait_replies(ctx, reader)
        (result,) = reply.results
        assert not result.successful
        assert "'gain' is read-only on the dds backend" in result.reason
        assert "--gain 2.0" in result.reason
    finally:
        ctx.shutdown()


def test_a_reply_waits_until_the_clients_reply_reader_is_matched():
    from cyclonedds.domain import DomainParticipant

    from remobot_ros.middleware.dds import DdsContext

    ctx = DdsContext(node_name="late_reader_probe")
    ctx.load_config(ProbeConfig)
    client_dp = DomainParticipant(ctx.domain_id)
    try:
        service = "/late_reader_probe/describe_parameters"
        writer, make_reader, req = _client(
            client_dp, service, "DescribeParameters", "late", reply_reader=False
        )
        assert ctx.spin_until(writer.get_matched_subscriptions, timeout_s=10)
        writer.write(req(header_guid=3, header_seq=4, names=["gain", "label"]))
        (server,) = [s for s in ctx._services if s.service == service]
        assert ctx.spin_until(lambda: server.waiting, timeout_s=5)  # taken, held back
        reader = make_reader()  # volatile: it gets the reply only if it was held back
        (reply,) = _wait_replies(ctx, reader)
        assert (reply.header_guid, reply.header_seq) == (3, 4)
        gain, label = reply.descriptors
        assert (gain.name, gain.type, gain.description, gain.read_only) == (
            "gain",
            PARAMETER_DOUBLE,
            "a gain",
            True,
        )
        assert label.additional_constraints == "'' means unset"
        assert [(r.from_value, r.to_value, r.step) for r in gain.floating_point_range] == [
            (0.0, 2.0, 0.0)
        ]
        assert (gain.integer_range, label.integer_range, label.floating_point_range) == (
            [],
            [],
            [],
        )
        assert not server.waiting
    finally:
        ctx.shutdown()


# -- the list rule -----------------------------------------------------------------------
def _reference_list(names: list[str], prefixes: list[str], depth: int) -> list[str]:
    """rclpy's ``list_parameters``, read literally: with no prefixes, names of fewer than
    ``depth`` separators (all at depth 0); with prefixes, a name equal to one, or below
    one with fewer than ``depth`` separators after it (any at depth 0)."""
    out = []
    for name in names:
        if not prefixes:
            ok = depth == 0 or name.count(".") < depth
        else:
            ok = False
            for p in prefixes:
                if name == p:
                    ok = True
                elif name.startswith(p + "."):
                    rest = name[len(p) + 1 :]
                    ok = ok or depth == 0 or rest.count(".") < depth
        if ok:
            out.append(name)
    return out


_token = st.sampled_from(["a", "b", "gain", "x1"])
_name = st.lists(_token, min_size=1, max_size=4).map(".".join)


@settings(max_examples=200, deadline=None)
@given(
    names=st.lists(_name, unique=True, max_size=8),
    prefixes=st.lists(_name, max_size=3),
    depth=st.integers(0, 4),
)
def test_list_matches_the_rule(names, prefixes, depth):
    params = ReadOnlyParameters(
        [Parameter(n, PARAMETER_INTEGER, 1, "") for n in names], node="/n", backend="dds"
    )
    got, got_prefixes = params.list_names(prefixes, depth)
    assert got == _reference_list(names, prefixes, depth)
    expected_prefixes = []
    for n in got:
        if "." in n and n.rsplit(".", 1)[0] not in expected_prefixes:
            expected_prefixes.append(n.rsplit(".", 1)[0])
    assert got_prefixes == expected_prefixes


def test_from_config_describes_every_field():
    params = ReadOnlyParameters.from_config(ProbeConfig(label="x"), node="/probe", backend="dds")
    assert params.names == ["gain", "steps", "label"]
    assert params.get(["label", "gain"]) == [(PARAMETER_STRING, "x"), (PARAMETER_DOUBLE, 0.5)]
    assert params.types(["steps", "zzz"]) == [PARAMETER_INTEGER, PARAMETER_NOT_SET]
    assert [p.description for p in params.describe(["steps"])] == ["how many steps"]
    ranges = [p.value_range for p in params.describe(["gain", "steps", "label"])]
    assert ranges == [(0.0, 2.0), (1, 2**63 - 1), None]  # one-sided: to int64's limit
    assert "is not declared on /probe" in params.refuse("zzz", PARAMETER_INTEGER, 1)
    assert "--steps 4" in params.refuse("steps", PARAMETER_INTEGER, 4)


def test_a_request_that_cannot_be_answered_is_logged_and_the_node_keeps_serving(
    monkeypatch, caplog
):
    from cyclonedds.domain import DomainParticipant

    from remobot_ros.middleware import dds_params
    from remobot_ros.middleware.dds import DdsContext

    real_answer = dds_params.answer

    def flaky(params, srv_type, request):
        if list(request.names) == ["boom"]:
            raise ValueError("boom")
        return real_answer(params, srv_type, request)

    monkeypatch.setattr(dds_params, "answer", flaky)
    ctx = DdsContext(node_name="flaky_probe")
    ctx.load_config(ProbeConfig)
    client_dp = DomainParticipant(ctx.domain_id)
    try:
        writer, reader, req = _client(
            client_dp, "/flaky_probe/get_parameter_types", "GetParameterTypes", "f1"
        )
        assert ctx.spin_until(writer.get_matched_subscriptions, timeout_s=10)
        with caplog.at_level("WARNING"):
            writer.write(req(header_guid=1, header_seq=1, names=["boom"]))
            assert _wait_replies(ctx, reader, timeout_s=1.0) == []
        assert "get_parameter_types: cannot answer a request: ValueError('boom')" in caplog.text
        writer.write(req(header_guid=1, header_seq=2, names=["steps"]))
        (reply,) = _wait_replies(ctx, reader)
        assert (reply.header_seq, list(reply.types)) == (2, [PARAMETER_INTEGER])
        assert ctx.ok()
    finally:
        ctx.shutdown()
