"""The rclpy backend's glue, driven through a recording stand-in for rclpy.

rclpy cannot run here (no ROS 2); CI type-checks the backend against rclpy's real
sources (.ci/check_rclpy_types.sh). This test checks what types cannot: the call
order of the Jazzy demos (init, Node, spin, destroy_node, try_shutdown), the QoS
and message conversions, and the parameter hook. The stand-in is installed in
``sys.modules`` for one test at a time only.
"""

from __future__ import annotations

import array
import enum
import sys
import types
from dataclasses import dataclass

import pytest

from remobot_ros import config
from remobot_ros.middleware import (
    ENV_VAR,
    SENSOR_DATA_QOS,
    Header,
    Image,
    QoS,
    String,
    Time,
    choose_backend,
    open_backend,
)
from remobot_ros.topics import COMMAND_TOPIC, IMAGE_TOPIC


class ExternalShutdownException(Exception):  # noqa: N818 - rclpy's name
    pass


class _Policy(enum.Enum):
    KEEP_LAST = 1
    RELIABLE = 2
    BEST_EFFORT = 3
    VOLATILE = 4
    TRANSIENT_LOCAL = 5


class _Fake:
    """Records calls; plays the role of rclpy + the message packages."""

    def __init__(self) -> None:
        self.calls: list[str] = []
        self.initialised = False
        self.spin_raises: type[BaseException] | None = None
        self.overrides: dict[str, object] = {}
        self.nodes: list[object] = []

    def modules(self) -> dict[str, types.ModuleType]:
        fake = self

        class Node:
            def __init__(self, name: str, *, namespace: str = "") -> None:
                fake.calls.append(f"Node({name!r}, namespace={namespace!r})")
                self.name, self.namespace = name, namespace
                self.publishers: list[tuple] = []
                self.subscriptions: list[tuple] = []
                self.params: dict[str, object] = {}
                fake.nodes.append(self)

            def create_publisher(self, cls, topic, qos):
                self.publishers.append((cls, topic, qos))
                node = self

                class Pub:
                    topic_name = node.namespace.rstrip("/") + "/" + topic

                    def __init__(self):
                        self.sent: list = []

                    def publish(self, msg):
                        self.sent.append(msg)

                return Pub()

            def create_subscription(self, cls, topic, callback, qos):
                self.subscriptions.append((cls, topic, callback, qos))
                return types.SimpleNamespace(topic_name="/" + topic)

            def create_timer(self, period, callback):
                return types.SimpleNamespace(period=period, callback=callback, cancel=lambda: None)

            def declare_parameter(self, name, value):
                self.params[name] = fake.overrides.get(name, value)

            def get_parameter(self, name):
                return types.SimpleNamespace(value=self.params[name])

            def get_logger(self):
                return types.SimpleNamespace(debug=print, info=print, warning=print, error=print)

            def get_clock(self):
                now = types.SimpleNamespace(nanoseconds=123)
                return types.SimpleNamespace(now=lambda: now)

            def destroy_node(self):
                fake.calls.append("destroy_node")

        def init(*, args=None):
            fake.calls.append(f"init(args={args!r})")
            fake.initialised = True

        def ok():
            return fake.initialised

        def spin(node):
            fake.calls.append("spin")
            if fake.spin_raises is not None:
                raise fake.spin_raises()

        def spin_once(node, *, timeout_sec=None):
            fake.calls.append(f"spin_once({timeout_sec})")

        def try_shutdown():
            fake.calls.append("try_shutdown")
            fake.initialised = False

        rclpy = types.ModuleType("rclpy")
        rclpy.__path__ = []  # a package
        rclpy.init, rclpy.ok, rclpy.spin = init, ok, spin
        rclpy.spin_once, rclpy.try_shutdown = spin_once, try_shutdown
        node_mod = types.ModuleType("rclpy.node")
        node_mod.Node = Node
        executors = types.ModuleType("rclpy.executors")
        executors.ExternalShutdownException = ExternalShutdownException
        qos = types.ModuleType("rclpy.qos")
        qos.QoSProfile = lambda **kw: dict(kw)
        qos.HistoryPolicy = qos.ReliabilityPolicy = qos.DurabilityPolicy = _Policy

        @dataclass
        class TimeMsg:
            sec: int = 0
            nanosec: int = 0

        @dataclass
        class HeaderMsg:
            stamp: TimeMsg = None  # type: ignore[assignment]
            frame_id: str = ""

            def __post_init__(self):
                self.stamp = TimeMsg()

        @dataclass
        class ImageMsg:
            header: HeaderMsg = None  # type: ignore[assignment]
            height: int = 0
            width: int = 0
            encoding: str = ""
            is_bigendian: int = 0
            step: int = 0
            data: object = None

            def __post_init__(self):
                self.header = HeaderMsg()
                self.data = array.array("B")

        @dataclass
        class StringMsg:
            data: str = ""

        sensor = types.ModuleType("sensor_msgs.msg")
        sensor.Image = ImageMsg
        std = types.ModuleType("std_msgs.msg")
        std.String = StringMsg
        return {
            "rclpy": rclpy,
            "rclpy.node": node_mod,
            "rclpy.executors": executors,
            "rclpy.qos": qos,
            "sensor_msgs": types.ModuleType("sensor_msgs"),
            "sensor_msgs.msg": sensor,
            "std_msgs": types.ModuleType("std_msgs"),
            "std_msgs.msg": std,
        }


@pytest.fixture
def fake(monkeypatch):
    stand_in = _Fake()
    for name, module in stand_in.modules().items():
        monkeypatch.setitem(sys.modules, name, module)
    monkeypatch.delitem(sys.modules, "remobot_ros.middleware.rclpy_backend", raising=False)
    monkeypatch.delenv(ENV_VAR, raising=False)
    return stand_in


@pytest.mark.parametrize("raised", [None, KeyboardInterrupt, ExternalShutdownException])
def test_lifecycle_follows_the_jazzy_demos(fake, raised):
    assert choose_backend() == "rclpy"  # auto: rclpy is importable now
    fake.spin_raises = raised
    ros_args = ["--ros-args", "-p", "k:=9"]
    ctx = open_backend(node_name="policy_node", namespace="robot1", ros_args=ros_args)
    assert ctx.backend == "rclpy"
    ctx.spin()  # Ctrl-C and external shutdown end spin quietly
    ctx.shutdown()
    ctx.shutdown()  # idempotent
    assert fake.calls == [
        f"init(args={[sys.argv[0], *ros_args]!r})",  # a program name comes first
        "Node('policy_node', namespace='/robot1')",
        "spin",
        "destroy_node",
        "try_shutdown",
    ]


def test_qos_and_messages_convert_both_ways(fake):
    with open_backend("rclpy", node_name="bridge") as ctx:
        (node,) = fake.nodes
        img_pub = ctx.create_publisher(IMAGE_TOPIC, "image", qos=SENSOR_DATA_QOS)
        cmd_pub = ctx.create_publisher(COMMAND_TOPIC, "string", qos=QoS(transient_local=True))
        (_, topic, qos), (_, _, qos2) = node.publishers
        assert topic == IMAGE_TOPIC  # unresolved, so ROS remapping applies
        assert qos == {
            "history": _Policy.KEEP_LAST,
            "depth": 5,
            "reliability": _Policy.BEST_EFFORT,
            "durability": _Policy.VOLATILE,
        }
        assert qos2["reliability"] is _Policy.RELIABLE
        assert qos2["durability"] is _Policy.TRANSIENT_LOCAL
        assert qos2["depth"] == 10

        frame = Image(
            header=Header(stamp=Time(sec=3, nanosec=4), frame_id="cam"),
            height=1,
            width=2,
            encoding="rgb8",
            step=6,
            data=bytearray(b"abcdef"),
        )
        img_pub.publish(frame)
        (ros,) = img_pub.publisher.sent
        assert isinstance(ros.data, array.array)
        assert ros.data.typecode == "B"
        assert ros.data.tobytes() == b"abcdef"
        assert (ros.header.stamp.sec, ros.header.stamp.nanosec, ros.header.frame_id) == (
            3,
            4,
            "cam",
        )
        assert (ros.height, ros.width, ros.encoding, ros.step) == (1, 2, "rgb8", 6)
        cmd_pub.publish(String(data="grasp"))
        assert cmd_pub.publisher.sent[-1].data == "grasp"

        got: list = []
        ctx.create_subscription(IMAGE_TOPIC, "image", got.append)
        assert not ctx.spin_once(0.1)
        assert fake.calls[-1] == "spin_once(0.1)"
        (_, _, callback, _) = node.subscriptions[0]
        callback(ros)  # what rclpy's executor does with a received message
        (received,) = got
        assert isinstance(received, Image)
        assert received.data == b"abcdef"
        assert received.header == frame.header
        assert (received.height, received.step, received.encoding) == (1, 6, "rgb8")
        assert ctx.now_ns() == 123


@dataclass(kw_only=True)
class _NodeConfig:
    k: int = config.option(4, "neighbours")
    debug_image: bool = config.option(False, "publish the debug image")
    bags: str | None = config.option(None, "bag folder")


def test_parameters_declared_from_config(fake):
    fake.overrides = {"k": 9, "bags": ""}  # as given with --ros-args -p k:=9
    with open_backend("rclpy", node_name="policy_node") as ctx:
        cfg = ctx.load_config(_NodeConfig)
        (node,) = fake.nodes
        assert set(node.params) == {"k", "debug_image", "bags"}
        assert cfg == _NodeConfig(k=9, debug_image=False, bags=None)
        assert ctx.load_config(_NodeConfig, overrides={"k": 2}).k == 2
