"""``--ros-args -r`` on the backends without rcl (inproc, dds): the rules as rcl reads them
(topic remaps, ``__node``, ``__ns``, a node-only rule, the first match wins), checked on
the names the backends resolve and on messages that cross a remapped topic. The rclpy
backend gets the same rules from rcl itself (test_middleware_rclpy.py, remapping)."""

from __future__ import annotations

import pytest

from remobot_ros.errors import ConfigError
from remobot_ros.middleware import String, open_backend
from remobot_ros.middleware.inproc import Bus
from remobot_ros.middleware.ros_args import RemapRule, parse_ros_args


def _node(*rules: str, name: str = "policy_node", namespace: str = "", bus=None):
    args = ["--ros-args"] + [t for r in rules for t in ("-r", r)]
    return open_backend("inproc", node_name=name, namespace=namespace, bus=bus or Bus(),
                        ros_args=args)  # fmt: skip


def test_rules_are_read_in_order_with_their_node():
    args = ["prog", "--ros-args", "-r", "a:=b", "--remap", "policy_node:c:=/d", "-p", "k:=3",
            "--log-level", "debug"]  # fmt: skip
    got = parse_ros_args(args, node_name="policy_node")
    assert got.rules == [RemapRule("", "a", "b"), RemapRule("policy_node", "c", "/d")]
    assert got.parameters == {"k": 3}
    assert got.ignored == ["--log-level", "debug"]  # not -r: it is applied now
    for bad in ("camera", ":=x", "camera:=", "n::=x"):
        with pytest.raises(ConfigError, match=rf"-r {bad!r}: expected FROM:=TO"):
            parse_ros_args(["--ros-args", "-r", bad], node_name="n")
    with pytest.raises(ConfigError, match="-r needs a value"):
        parse_ros_args(["--ros-args", "-r"], node_name="n")


def test_topic_names_are_remapped_after_expansion_and_the_first_rule_wins():
    ctx = _node("camera/image:=/spot/camera/image", "/remobot/command:=cmd", "~/debug:=dbg",
                "camera/image:=/never", namespace="/robot1")  # fmt: skip
    try:
        assert ctx.resolve("camera/image") == "/spot/camera/image"
        assert ctx.resolve("/robot1/camera/image") == "/spot/camera/image"  # same name
        assert ctx.resolve("/remobot/command") == "/robot1/cmd"  # TO expands in the node's ns
        assert ctx.resolve("~/debug") == "/robot1/dbg"
        assert ctx.resolve("remobot/command") == "/robot1/remobot/command"  # not /remobot/..
        assert ctx.ignored_ros_args == []
    finally:
        ctx.shutdown()


def test_node_name_and_namespace_rules_and_rules_for_another_node():
    ctx = _node("__node:=policy2", "__ns:=/robot2", "sim_bridge:camera/image:=/elsewhere",
                "~/state:=state_of_policy2")  # fmt: skip
    try:
        assert (ctx.node_name, ctx.namespace) == ("policy2", "/robot2")
        assert ctx.resolve("camera/image") == "/robot2/camera/image"  # the bridge's rule
        assert ctx.resolve("~/state") == "/robot2/state_of_policy2"  # ~ is the new name
        assert ctx.resolve("~/other") == "/robot2/policy2/other"
    finally:
        ctx.shutdown()
    bridge = _node("sim_bridge:camera/image:=/elsewhere", name="sim_bridge")
    try:
        assert bridge.resolve("camera/image") == "/elsewhere"
    finally:
        bridge.shutdown()


def test_a_renamed_node_reads_its_own_entry_of_a_parameter_file(tmp_path):
    params = tmp_path / "params.yaml"
    params.write_text(
        "policy_node:\n  ros__parameters:\n    k: 3\n"
        "/robot2/policy2:\n  ros__parameters:\n    k: 7\n"
    )
    args = ["--ros-args", "--params-file", str(params), "-r", "__node:=policy2",
            "-r", "__ns:=/robot2"]  # fmt: skip
    ctx = open_backend("inproc", node_name="policy_node", bus=Bus(), ros_args=args)
    try:
        assert ctx.ros_parameters == {"k": 7}
    finally:
        ctx.shutdown()


def test_bad_rules_name_the_argument():
    for rule, match in (
        ("__node:=9lives", r"-r __node:=9lives: node name '9lives' is invalid"),
        ("__ns:=robot2", r"-r __ns:=robot2: expected an absolute namespace \('/robot2'\)"),
        ("__ns:=/robot 2", r"-r __ns:=/robot 2: namespace '/robot 2' is not a valid ROS name"),
        ("camera/image:=bad name", r"-r camera/image:=bad name: topic 'bad name' is not a valid"),
    ):
        with pytest.raises(ConfigError, match=match):
            _node(rule)


@pytest.mark.parametrize("backend", ["inproc", "dds"])
def test_messages_cross_a_remapped_topic(backend):
    """A publisher remapped onto the topic another node subscribes to (as `ros2 run
    remobot_ros policy_node --ros-args -r remobot/command:=/spot/command` would)."""
    bus = Bus()
    args = ["--ros-args", "-r", "remobot/command:=/spot/command"]
    talker = open_backend(backend, node_name="talker", bus=bus, ros_args=args)
    listener = open_backend(backend, node_name="listener", bus=bus)
    got: list[str] = []
    try:
        listener.create_subscription("/spot/command", "string", lambda m: got.append(m.data))
        pub = talker.create_publisher("remobot/command", "string")
        assert pub.topic == "/spot/command"

        def delivered() -> bool:
            pub.publish(String(data="body_forward"))
            talker.spin_once(0.0)
            return listener.spin_until(lambda: bool(got), timeout_s=0.2)

        assert any(delivered() for _ in range(50))
        assert got[0] == "body_forward"
    finally:
        talker.shutdown()
        listener.shutdown()
