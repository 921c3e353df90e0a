"""The real ROS 2 Jazzy tools against nodes on the dds backend (requires a sourced Jazzy).

A node process on the dds backend (two nodes in it: ``graph_talker`` with a config, a
publisher, a subscription; ``graph_talker_extra``) is looked at with ``ros2 topic``,
``ros2 node`` and ``ros2 param`` as a ROS user would: every tool must run without a
warning (Jazzy's rmw warns ``Failed to parse type hash`` for an endpoint without the
hash in its USER_DATA), ``ros2 topic info -v`` must show rosidl's hash, ``ros2 node
list/info`` must show the nodes with their topics and services, and nodes must leave
the graph when they are shut down or their process stops.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import yaml
from ros2_cli import (
    node_info,
    node_list,
    noise,
    ros2,
    ros2_until_interrupted,
    start,
    stop,
    wait_for,
    wait_for_line,
)
from ros2_support import requires_ros2

from remobot_ros.middleware.dds_params import SERVICES
from remobot_ros.nodes.teleop_core import TeleopConfig
from remobot_ros.ros_types import type_hash
from remobot_ros.topics import STRING_TYPE

pytestmark = requires_ros2

ROOT = Path(__file__).resolve().parents[1]
NODE = "graph_talker"
NODE_PROGRAM = textwrap.dedent(
    """
    import sys, time
    from remobot_ros.middleware import String
    from remobot_ros.middleware.dds import DdsContext
    from remobot_ros.nodes.teleop_core import TeleopConfig
    from remobot_ros.topics import COMMAND_TOPIC, EXECUTED_TOPIC, EPISODE_TOPIC

    main = DdsContext(node_name=sys.argv[1])
    extra = DdsContext(node_name=sys.argv[1] + "_extra")
    main.load_config(TeleopConfig, overrides={"ack_timeout_s": 2.5})
    pub = main.create_publisher(COMMAND_TOPIC, "string")

    def on_executed(msg):
        print("executed", msg.data, flush=True)
        if msg.data == "drop_extra":
            extra.shutdown()

    main.create_subscription(EXECUTED_TOPIC, "string", on_executed)
    extra.create_publisher(EPISODE_TOPIC, "string")
    from remobot_ros.middleware.dds_graph import format_gid
    print("gid", format_gid(pub.writer.guid.bytes), flush=True)
    print("ready", flush=True)
    due = 0.0
    try:
        while main.ok():
            if time.monotonic() >= due:
                pub.publish(String(data="body_forward"))
                due = time.monotonic() + 0.1
            main.spin_once(0.02)
    except KeyboardInterrupt:
        pass
    """
)


@pytest.fixture(scope="module")
def talker(tmp_path_factory):
    log = tmp_path_factory.mktemp("graph") / "talker.log"
    proc = start(["-c", NODE_PROGRAM, NODE], log)
    wait_for_line(log, "ready", timeout_s=60, proc=proc)
    wait_for(lambda: f"/{NODE}" in node_list(), timeout_s=30, what=f"/{NODE} in ros2 node list")
    yield proc, log
    stop([proc])


def test_topic_tools_run_without_warnings_and_show_the_type_hash(talker):
    proc, log = talker
    listed = ros2("topic", "list", "--no-daemon", "--spin-time", "1")
    assert {"/remobot/command", "/remobot/executed"} <= set(listed.stdout.split())
    info = ros2("topic", "info", "-v", "/remobot/command", "--no-daemon", "--spin-time", "1")
    assert f"Topic type hash: {type_hash(STRING_TYPE)}" in info.stdout
    assert f"Node name: {NODE}" in info.stdout
    assert "Node namespace: /" in info.stdout
    assert "INVALID" not in info.stdout
    (gid,) = [line.split()[1] for line in log.read_text().splitlines() if line.startswith("gid ")]
    assert f"GID: {gid}" in info.stdout  # the GID rmw derives from our writer's GUID
    echo = ros2("topic", "echo", "--once", "/remobot/command", "--no-daemon", "--spin-time", "1")
    assert "data: body_forward" in echo.stdout
    hz_out, hz_err = ros2_until_interrupted("topic", "hz", "/remobot/command", until="average rate")
    assert "average rate" in hz_out, hz_out + hz_err
    pub = ros2(
        "topic", "pub", "--once", "-w", "1", "/remobot/executed", STRING_TYPE, "{data: hello}"
    )
    wait_for_line(log, "executed hello", timeout_s=20, proc=proc)
    for tool in (listed, info, echo, pub):
        assert noise(tool.stdout + tool.stderr) == [], tool.args
    assert noise(hz_err) == []


def test_node_list_and_info_show_the_nodes_their_topics_and_services(talker):
    names = node_list()
    assert {f"/{NODE}", f"/{NODE}_extra"} <= set(names)
    info = node_info(f"/{NODE}")
    assert info["Publishers"] == ["/remobot/command: std_msgs/msg/String"]
    assert info["Subscribers"] == ["/remobot/executed: std_msgs/msg/String"]
    assert sorted(info["Service Servers"]) == sorted(
        f"/{NODE}/{name}: rcl_interfaces/srv/{srv}" for name, srv in SERVICES.items()
    )
    extra = node_info(f"/{NODE}_extra")
    assert extra["Publishers"] == ["/remobot/episode: std_msgs/msg/String"]
    assert extra["Service Servers"] == []  # no config loaded: no parameter services


def test_the_participant_is_in_the_default_enclave(talker):
    """rclpy's graph query files our node under enclave "/" (the participant USER_DATA)."""
    code = textwrap.dedent(
        """
        import json, sys, time, rclpy
        rclpy.init()
        node = rclpy.create_node("enclave_probe")
        deadline = time.monotonic() + 20
        while time.monotonic() < deadline:
            rclpy.spin_once(node, timeout_sec=0.2)
            found = [e for e in node.get_node_names_and_namespaces_with_enclaves()
                     if e[0] == sys.argv[1]]
            if found:
                print(json.dumps(found[0]))
                break
        node.destroy_node()
        rclpy.try_shutdown()
        """
    )
    out = subprocess.run(
        [sys.executable, "-c", code, NODE],
        capture_output=True,
        text=True,
        timeout=60,
        env=dict(os.environ),
    )
    assert json.loads(out.stdout) == [NODE, "/", "/"], out.stderr


def test_param_tools_read_the_config_and_refuse_a_set_with_a_reason(talker):
    listed = ros2("param", "list", f"/{NODE}", "--no-daemon", "--spin-time", "1")
    fields = list(TeleopConfig.__dataclass_fields__)
    assert listed.stdout.split() == sorted(fields)
    got = ros2("param", "get", f"/{NODE}", "ack_timeout_s", "--no-daemon", "--spin-time", "1")
    assert got.stdout.strip() == "Double value is: 2.5"
    described = ros2(
        "param", "describe", f"/{NODE}", "input", "--no-daemon", "--spin-time", "1"
    ).stdout
    assert "Type: string" in described
    assert "Read only: true" in described
    help_text = TeleopConfig.__dataclass_fields__["input"].metadata["help"]
    assert f"Description: {help_text}" in described
    refused = subprocess.run(
        ["ros2", "param", "set", f"/{NODE}", "ack_timeout_s", "3.0", "--no-daemon"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert "Setting parameter failed" in refused.stdout + refused.stderr
    assert "read-only on the dds backend" in refused.stdout + refused.stderr
    assert "--ack-timeout-s 3.0" in refused.stdout + refused.stderr
    dumped = ros2("param", "dump", f"/{NODE}", "--no-daemon", "--spin-time", "1")
    params = yaml.safe_load(dumped.stdout)[f"/{NODE}"]["ros__parameters"]
    assert params == {**{f: getattr(TeleopConfig(), f) for f in fields}, "ack_timeout_s": 2.5}
    for tool in (listed, got, dumped):
        assert noise(tool.stdout + tool.stderr) == []


def test_a_node_shut_down_leaves_the_graph_and_its_process_too(talker, tmp_path):
    proc, log = talker
    ros2(
        "topic", "pub", "--once", "-w", "1", "/remobot/executed", STRING_TYPE, "{data: drop_extra}"
    )
    wait_for_line(log, "executed drop_extra", timeout_s=20, proc=proc)
    wait_for(
        lambda: f"/{NODE}_extra" not in node_list(), timeout_s=20, what="the shut-down node to go"
    )
    assert f"/{NODE}" in node_list()  # its sibling in the same process stays

    other_log = tmp_path / "other.log"
    other = start(["-c", NODE_PROGRAM, "graph_other"], other_log)
    try:
        wait_for_line(other_log, "ready", timeout_s=60, proc=other)
        wait_for(lambda: "/graph_other" in node_list(), timeout_s=30, what="/graph_other")
    finally:
        assert stop([other]) == [0]
    wait_for(lambda: "/graph_other" not in node_list(), timeout_s=20, what="/graph_other to go")


# -- every node of an episode, each in its own process -----------------------------------
def _expect(info: dict[str, list[str]], section: str, topics: dict[str, str]) -> None:
    """Each ``topic: type`` of ``topics`` is listed in ``section`` of ``ros2 node info``."""
    listed = set(info.get(section, []))
    missing = [f"/{t}: {k}" for t, k in topics.items() if f"/{t}: {k}" not in listed]
    assert not missing, f"{section} lacks {missing}: {sorted(listed)}"


def test_every_node_of_an_episode_is_in_the_graph_with_its_topics(tmp_path):
    from remobot_ros import topics as t

    bags = ROOT / "bags" / "table_uncover"
    logs = {
        name: tmp_path / f"{name}.log"
        for name in ("sim_bridge", "policy_node", "recorder", "teleop")
    }
    dds = ["--middleware", "dds"]
    procs = {
        "sim_bridge": start(
            ["-m", "sim_bridge.bridge_node", *dds, "--task", "table_uncover", "--seed", "0"],
            logs["sim_bridge"],
        ),
        "policy_node": start(
            ["-m", "remobot_ros.nodes.policy_node", *dds, "--dataset", str(bags)],
            logs["policy_node"],
        ),
        "recorder": start(
            ["-m", "remobot_ros.nodes.recorder", *dds, "--out-dir", str(tmp_path / "rec")],
            logs["recorder"],
        ),
        "teleop": start(
            ["-m", "remobot_ros.nodes.teleop", *dds, "--input", "lines", "--no-quit-at-eof"],
            logs["teleop"],
            stdin=subprocess.PIPE,
        ),
    }
    try:
        # the episode runs across the processes: the policy decides on the bridge's frames
        wait_for_line(logs["policy_node"], "decision 2:", timeout_s=180, proc=procs["policy_node"])
        wait_for(
            lambda: {f"/{n}" for n in procs} <= set(node_list()),
            timeout_s=30,
            what="all four nodes",
        )
        string, image = STRING_TYPE, t.IMAGE_TYPE
        policy = node_info("/policy_node")
        _expect(policy, "Publishers", {t.COMMAND_TOPIC: string})
        _expect(
            policy,
            "Subscribers",
            {
                t.IMAGE_TOPIC: image,
                t.EXECUTED_TOPIC: string,
                t.RESET_TOPIC: string,
                t.EPISODE_TOPIC: string,
            },
        )
        bridge = node_info("/sim_bridge")
        _expect(
            bridge,
            "Publishers",
            {t.IMAGE_TOPIC: image, t.EXECUTED_TOPIC: string, t.EPISODE_TOPIC: string},
        )
        _expect(bridge, "Subscribers", {t.COMMAND_TOPIC: string, t.RESET_TOPIC: string})
        recorder = node_info("/recorder")
        _expect(
            recorder,
            "Subscribers",
            {
                t.IMAGE_TOPIC: image,
                t.COMMAND_TOPIC: string,
                t.EXECUTED_TOPIC: string,
                t.EPISODE_TOPIC: string,
                t.RECORDER_TOPIC: string,
            },
        )
        teleop = node_info("/teleop")
        _expect(
            teleop,
            "Publishers",
            {t.COMMAND_TOPIC: string, t.RESET_TOPIC: string, t.RECORDER_TOPIC: string},
        )
        _expect(teleop, "Subscribers", {t.EXECUTED_TOPIC: string, t.EPISODE_TOPIC: string})
        for info in (policy, bridge, recorder, teleop):
            assert len(info["Service Servers"]) == 6  # the read-only parameter services
        # described as rclpy describes it: range, choices and former name, read-only
        described = ros2(
            "param", "describe", "/policy_node", "remobot.k", "method", "--no-daemon"
        ).stdout
        k, method = described.split("Parameter name: ")[1:]
        assert "Type: integer" in k
        assert "Min value: 1" in k
        assert "formerly k" in k
        assert "Read only: true" in k
        assert "one of: remobot," in method
        # they leave one by one as they stop
        for name in ("teleop", "recorder", "policy_node", "sim_bridge"):
            assert stop([procs[name]]) == [0], logs[name].read_text()[-2000:]
            wait_for(lambda n=name: f"/{n}" not in node_list(), timeout_s=20, what=f"/{name} to go")
            left = {f"/{n}" for n, p in procs.items() if p.poll() is None}
            assert left <= set(node_list())
    finally:
        stop(list(procs.values()))
    text = "".join(log.read_text(errors="replace") for log in logs.values())
    assert "Traceback" not in text, text[-3000:]


def test_a_dds_node_started_with_remapping_is_where_the_rules_put_it(tmp_path):
    """`--ros-args -r` on the dds backend, seen with `ros2 node`: the recorder renamed and
    moved (``__node``, ``__ns``), its control topic remapped, its parameter services
    under the new name."""
    log = tmp_path / "recorder.log"
    rules = ("__node:=recorder_b", "__ns:=/robot2", "remobot/recorder:=/control/recorder_b")
    ros_args = [t for r in rules for t in ("-r", r)]
    argv = ["-m", "remobot_ros.nodes.recorder", "--middleware", "dds", "--out-dir",
            str(tmp_path / "bags"), "--ros-args", *ros_args]  # fmt: skip
    proc = start(argv, log)
    try:
        wait_for_line(log, "recorder ready", timeout_s=60, proc=proc)
        wait_for(lambda: "/robot2/recorder_b" in node_list(), timeout_s=30, what="the node")
        assert "/recorder" not in node_list()
        info = node_info("/robot2/recorder_b")
        assert "/control/recorder_b: std_msgs/msg/String" in info["Subscribers"]
        services = info["Service Servers"]
        assert "/robot2/recorder_b/get_parameters: rcl_interfaces/srv/GetParameters" in services
        assert "not applied" not in log.read_text()  # every rule applied: no warning
    finally:
        assert stop([proc]) == [0]
