"""The nodes' ROS 2 parameters on real rclpy, with the ROS 2 tools (Jazzy sourced): each
node started with ``ros2 run ... --params-file share/remobot_ros/config/<node>.yaml``;
``ros2 param dump`` round-trips with that file, ``ros2 param describe`` shows the
descriptions, types, ranges and read-only flags of the config dataclass, and
``ros2 param set`` either applies a change or refuses it with the reason."""

from __future__ import annotations

import os
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from ros2_support import requires_ros2, start, stop

from remobot_ros import config as config_mod
from remobot_ros.nodes.policy_loop import PolicyNodeConfig
from remobot_ros.nodes.recorder_core import RecorderConfig
from remobot_ros.nodes.teleop_core import TeleopConfig
from sim_bridge.bridge_core import BridgeConfig

pytestmark = requires_ros2

NODES: dict[str, type] = {
    "policy_node": PolicyNodeConfig,
    "sim_bridge": BridgeConfig,
    "teleop": TeleopConfig,
    "recorder": RecorderConfig,
}
#: parameters every rclpy node has, not ours
ROS_OWN = {"use_sim_time", "start_type_description_service"}
ROOT = Path(__file__).resolve().parents[1]


def ros2(env: dict[str, str], *args: str, timeout_s: float = 60) -> subprocess.CompletedProcess:
    """A ``ros2`` command; ``ros2 param`` without the daemon (nothing is left running)."""
    verb = list(args[:2])
    no_daemon = ["--no-daemon"] if args[0] == "param" else []
    return subprocess.run(
        ["ros2", *verb, *no_daemon, *args[2:]],
        env=env, capture_output=True, text=True, timeout=timeout_s,
    )  # fmt: skip


def _start_nodes(env, folder: Path, params: dict[str, Path]) -> tuple[list, dict[str, Path]]:
    procs, logs = [], {}
    for node, file in params.items():
        logs[node] = folder / f"{node}.log"
        extra = ["-p", f"input_file:={folder / 'keys'}"]
        cmd = ["ros2", "run", "remobot_ros", node, "--ros-args", "--params-file", str(file)]
        procs.append(start([*cmd, *(extra if node == "teleop" else [])], env=env, cwd=folder,
                           log=logs[node]))  # fmt: skip
    return procs, logs


def _dump(env, node: str) -> dict:
    out = ros2(env, "param", "dump", f"/{node}", "--timeout", "60")
    assert out.returncode == 0, out.stdout + out.stderr
    return yaml.safe_load(out.stdout)


@pytest.fixture(scope="module")
def nodes(ros2_env, ros2_workspace, tmp_path_factory):
    """The four nodes, each on its shipped parameter file, in a folder outside the repo."""
    folder = tmp_path_factory.mktemp("param_nodes")
    keys = _open_fifo(folder / "keys")  # teleop's script: open, empty, so it keeps running
    share = ros2_workspace / "install" / "remobot_ros" / "share" / "remobot_ros"
    files = {node: share / "config" / f"{node}.yaml" for node in NODES}
    env = {**ros2_env}
    procs, logs = _start_nodes(env, folder, files)
    try:
        dumps = {node: _dump(env, node) for node in NODES}
        yield {"env": env, "folder": folder, "files": files, "dumps": dumps, "logs": logs,
               "procs": procs}  # fmt: skip
    finally:
        stop(procs)
        os.close(keys)


def _open_fifo(path: Path) -> int:
    """A FIFO at ``path``, held open for writing (a reader sees no end of file)."""
    os.mkfifo(path)
    return os.open(path, os.O_RDWR)


@pytest.mark.parametrize("node", NODES)
def test_param_dump_has_the_config_file_values(nodes, node):
    shipped = yaml.safe_load(nodes["files"][node].read_text())[node]["ros__parameters"]
    dumped = nodes["dumps"][node][f"/{node}"]["ros__parameters"]
    ours = {k: v for k, v in dumped.items() if k not in ROS_OWN}
    if node == "teleop":  # started with -p input_file:=<its script>
        shipped = {**shipped, "input_file": str(nodes["folder"] / "keys")}
    assert ours == shipped
    assert [type(v) for v in ours.values()] == [type(shipped[k]) for k in ours]
    assert set(dumped) - set(ours) == ROS_OWN
    assert config_mod.from_mapping(NODES[node], ours) == config_mod.from_mapping(
        NODES[node], shipped
    )


def test_param_describe_shows_description_type_range_and_read_only(nodes):
    out = ros2(
        nodes["env"], "param", "describe", "/policy_node", "remobot.k", "settle_s", "dataset",
        "method",
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    text = out.stdout
    k, settle, dataset, method = text.split("Parameter name: ")[1:]
    assert "Type: integer" in k
    assert "Description: K: how many dataset states nearest to the current frame form G" in k
    assert "Min value: 1" in k
    assert "formerly k" in k  # ReMoBot's K was the parameter k before the options were nested
    assert "Read only" not in k  # K can be set while running
    from remobot_ros.policies import method_names

    assert f"one of: {', '.join(method_names())}" in method
    assert "Type: double" in settle
    assert "Min value: 0.0" in settle
    assert "Type: string" in dataset
    assert "Read only: true" in dataset
    assert "read-only: set it when the node starts" in dataset


def _set(nodes, node: str, name: str, value: str) -> str:
    out = ros2(nodes["env"], "param", "set", f"/{node}", name, value)
    return out.stdout + out.stderr


def _get(nodes, node: str, name: str) -> str:
    out = ros2(nodes["env"], "param", "get", f"/{node}", name)
    return out.stdout.strip()


def test_param_set_applies_or_refuses_with_the_reason(nodes):
    assert "Set parameter successful" in _set(nodes, "policy_node", "remobot.k", "7")
    assert _get(nodes, "policy_node", "remobot.k") == "Integer value is: 7"
    refused = _set(nodes, "policy_node", "remobot.l", "9")  # L > K: the policy refuses it
    assert "Setting parameter failed: RetrievalOptions.l must be <= k" in refused
    assert _get(nodes, "policy_node", "remobot.l") == "Integer value is: 5"
    assert "Setting parameter failed" in _set(nodes, "policy_node", "remobot.k", "0")  # range
    bogus = _set(nodes, "policy_node", "method", "bogus")
    assert "Setting parameter failed: unknown method 'bogus': expected one of remobot" in bogus
    read_only = _set(nodes, "policy_node", "dataset", "/elsewhere")
    assert "Setting parameter failed" in read_only
    assert "read-only" in read_only
    assert _get(nodes, "policy_node", "dataset") == "String value is:"  # unchanged: empty
    assert "Set parameter successful" in _set(nodes, "policy_node", "settle_s", "0.25")
    strict = _set(nodes, "teleop", "ack_timeout_s", "0.0")
    assert "Setting parameter failed: TeleopConfig.ack_timeout_s must be > 0 seconds" in strict
    assert "Set parameter successful" in _set(nodes, "sim_bridge", "frame_id", "cam2")
    assert "Setting parameter failed" in _set(nodes, "sim_bridge", "seed", "5")  # read-only
    deadline = time.monotonic() + 10
    log = nodes["logs"]["policy_node"]
    while "settle_s=0.25" not in log.read_text() and time.monotonic() < deadline:
        time.sleep(0.2)
    text = log.read_text()
    assert "parameters set: remobot.k=7 (remobot.k from the next episode)" in text
    assert "parameters set: settle_s=0.25" in text


def test_a_recorder_parameter_set_while_running_takes_effect(nodes):
    new = nodes["folder"] / "elsewhere"
    assert "Set parameter successful" in _set(nodes, "recorder", "out_dir", str(new))
    pub = ros2(nodes["env"], "topic", "pub", "/remobot/recorder", "std_msgs/msg/String",
               "{data: start}", "--once", "-w", "1")  # fmt: skip
    assert pub.returncode == 0, pub.stderr
    log = nodes["logs"]["recorder"]
    deadline = time.monotonic() + 20
    want = f"recording {new}/table_uncover_teleop_000"  # ("recording" alone: "recordings/")
    while want not in log.read_text() and time.monotonic() < deadline:
        time.sleep(0.2)
    assert want in log.read_text()
    assert (new / "table_uncover_teleop_000.partial").is_dir()


def test_the_dump_starts_a_node_with_the_same_parameters(nodes, tmp_path):
    """Round trip: a node started on the dump of another dumps the same parameters."""
    env = nodes["env"]
    dumps = {}
    for node in ("recorder", "teleop"):  # the two that start fast; the others as above
        dumps[node] = tmp_path / f"{node}.yaml"
        dumps[node].write_text(yaml.safe_dump(nodes["dumps"][node]))
    keys = _open_fifo(tmp_path / "keys")
    renamed = {}
    for node, file in dumps.items():  # under another name beside the running one
        data = yaml.safe_load(file.read_text())
        renamed[node] = tmp_path / f"{node}_again.yaml"
        renamed[node].write_text(yaml.safe_dump({f"/{node}_again": data[f"/{node}"]}))
    procs = []
    try:
        for node, file in renamed.items():
            cmd = ["ros2", "run", "remobot_ros", node, "--ros-args", "-r", f"__node:={node}_again",
                   "--params-file", str(file)]  # fmt: skip
            if node == "teleop":
                cmd += ["-p", f"input_file:={tmp_path / 'keys'}"]
            procs.append(start(cmd, env=env, cwd=tmp_path, log=tmp_path / f"{node}.log"))
        for node in renamed:
            again = _dump(env, f"{node}_again")[f"/{node}_again"]["ros__parameters"]
            first = nodes["dumps"][node][f"/{node}"]["ros__parameters"]
            if node == "teleop":
                first = {**first, "input_file": str(tmp_path / "keys")}
            assert again == first
    finally:
        stop(procs)
        os.close(keys)
