"""The rclpy backend against rclpy itself (ROS 2 Jazzy sourced): the jazzy demos' life
cycle, QoS, messages both ways with plain rclpy nodes, remapping, the clock and the
parameter hook.

Every test runs where ``source jazzy/setup.bash`` was done; elsewhere they skip with
the allow-listed reason (``ros2_support.requires_ros2``). Cyclone DDS stays on loopback
in a per-run domain (``conftest.py``).
"""

from __future__ import annotations

import signal
import threading
import time
from dataclasses import dataclass

import pytest
from ros2_support import requires_ros2

from remobot_ros import config
from remobot_ros.errors import ConfigError
from remobot_ros.middleware import (
    DEFAULT_QOS,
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

pytestmark = requires_ros2


@pytest.fixture
def rclpy(monkeypatch):
    """rclpy, with no context left initialised and Python's SIGINT handler back after."""
    import rclpy as real

    monkeypatch.delenv(ENV_VAR, raising=False)
    handler = signal.getsignal(signal.SIGINT)
    yield real
    real.try_shutdown()
    signal.signal(signal.SIGINT, handler)


def _spin_until(ctx, done, timeout_s: float = 10.0) -> None:
    assert ctx.spin_until(done, timeout_s=timeout_s), "timed out"


def test_auto_selection_picks_rclpy_and_the_life_cycle_is_the_demos(rclpy):
    assert choose_backend() == "rclpy"
    ctx = open_backend(node_name="lifecycle", namespace="robot1", ros_args=["--ros-args"])
    assert ctx.backend == "rclpy"
    assert rclpy.ok()
    assert ctx.node.get_fully_qualified_name() == "/robot1/lifecycle"
    ticks: list[int] = []

    def tick() -> None:
        ticks.append(1)
        if len(ticks) == 3:
            ctx.shutdown()  # from a callback, as teleop's quit does

    ctx.create_timer(0.02, tick)
    ctx.spin()  # returns once the node shut down
    assert len(ticks) == 3
    assert not ctx.ok()
    assert not rclpy.ok()  # it initialised rclpy, so it shut it down
    ctx.shutdown()  # idempotent


def test_spin_ends_quietly_on_an_external_shutdown(rclpy):
    ctx = open_backend("rclpy", node_name="external")
    threading.Timer(0.3, rclpy.try_shutdown).start()  # what rclpy's SIGINT handler does
    started = time.monotonic()
    ctx.spin()  # ExternalShutdownException is the demos' normal way out
    assert time.monotonic() - started < 5
    ctx.shutdown()
    assert not ctx.ok()


def test_a_shutdown_raced_by_rclpys_signal_thread_is_a_clean_stop(rclpy, monkeypatch):
    """On Ctrl-C rclpy's handler thread may shut the context down between
    ``try_shutdown``'s ``ok()`` and its ``shutdown()`` (ros2/rclpy#1352): rcl's error
    that follows means the stop happened, and rclpy can be initialised again after."""
    ctx = open_backend("rclpy", node_name="raced")
    cls = type(ctx.node.context)
    real = cls.try_shutdown
    raced: list[str] = []

    def lost_the_race(self) -> None:
        handle = self.handle
        real(self)  # the signal thread's shutdown, done first
        if not raced:
            with handle:
                try:
                    handle.shutdown()  # ours, after ok() said yes
                except Exception as exc:  # the genuine error rcl raises
                    raced.append(str(exc))
                    raise

    monkeypatch.setattr(cls, "try_shutdown", lost_the_race)
    ctx.shutdown()
    assert len(raced) == 1
    assert "already called" in raced[0]
    assert not ctx.ok()
    assert not rclpy.ok()
    monkeypatch.undo()
    again = open_backend("rclpy", node_name="after")
    assert rclpy.ok()
    again.shutdown()
    assert not rclpy.ok()


def test_messages_and_qos_with_plain_rclpy_nodes(rclpy):
    from rclpy.qos import DurabilityPolicy, ReliabilityPolicy
    from sensor_msgs.msg import Image as RosImage
    from std_msgs.msg import String as RosString

    ctx = open_backend("rclpy", node_name="ours")
    plain = rclpy.create_node("plain_peer")  # a second node in the initialised context
    got_plain: list = []
    plain.create_subscription(RosImage, IMAGE_TOPIC, got_plain.append, 10)
    plain_pub = plain.create_publisher(RosString, COMMAND_TOPIC, 10)
    got_ours: list = []
    ctx.create_subscription(COMMAND_TOPIC, "string", got_ours.append)
    img_pub = ctx.create_publisher(IMAGE_TOPIC, "image", qos=DEFAULT_QOS)
    latched = ctx.create_publisher("latched", "string", qos=QoS(depth=1, transient_local=True))
    best_effort = ctx.create_publisher("sensor", "image", qos=SENSOR_DATA_QOS)
    assert img_pub.topic == "/" + IMAGE_TOPIC
    profile = best_effort.publisher.qos_profile
    assert profile.reliability == ReliabilityPolicy.BEST_EFFORT
    assert profile.depth == 5
    assert latched.publisher.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL

    frame = Image(
        header=Header(stamp=Time(sec=3, nanosec=4), frame_id="cam"),
        height=1,
        width=2,
        encoding="rgb8",
        step=6,
        data=bytearray(b"abcdef"),
    )

    def exchange() -> bool:
        if img_pub.get_subscription_count() and not got_plain:
            img_pub.publish(frame)
        if plain_pub.get_subscription_count() and not got_ours:
            plain_pub.publish(RosString(data="grasp"))
        rclpy.spin_once(plain, timeout_sec=0.01)
        return bool(got_plain and got_ours)

    _spin_until(ctx, exchange)
    ros = got_plain[0]
    assert bytes(ros.data) == b"abcdef"
    assert (ros.header.stamp.sec, ros.header.stamp.nanosec, ros.header.frame_id) == (3, 4, "cam")
    assert (ros.height, ros.width, ros.encoding, ros.step) == (1, 2, "rgb8", 6)
    assert got_ours[0] == String(data="grasp")  # the neutral dataclass

    echoed: list = []
    ctx.create_subscription(IMAGE_TOPIC, "image", echoed.append)
    _spin_until(ctx, lambda: img_pub.get_subscription_count() >= 2)
    img_pub.publish(ros)  # an rclpy message is published as is
    _spin_until(ctx, lambda: bool(echoed))
    assert isinstance(echoed[0], Image)
    assert echoed[0].data == b"abcdef"
    assert echoed[0].header == frame.header
    plain.destroy_node()
    ctx.shutdown()


def test_remapping_and_the_ros_clock(rclpy):
    ros_args = ["--ros-args", "-r", f"{COMMAND_TOPIC}:=robot/cmd"]
    with open_backend("rclpy", node_name="remapped", ros_args=ros_args) as ctx:
        pub = ctx.create_publisher(COMMAND_TOPIC, "string")
        assert pub.topic == "/robot/cmd"
        assert abs(ctx.now_ns() - time.time_ns()) < 1_000_000_000  # ROS time = system time


@dataclass(frozen=True, kw_only=True)
class _NodeConfig:
    k: int = config.option(4, "neighbours", minimum=1, runtime=True)
    debug_image: bool = config.option(False, "publish the debug image")
    bags: str | None = config.option(None, "bag folder")

    def __post_init__(self) -> None:
        config.validate(self)


def test_parameters_declared_from_the_config_with_descriptors(rclpy):
    from rcl_interfaces.msg import ParameterType
    from rclpy.parameter import Parameter

    ros_args = ["--ros-args", "-p", "k:=9", "-p", "bags:=''", "-p", "debug_image:=true"]
    with open_backend("rclpy", node_name="params", ros_args=ros_args) as ctx:
        cfg = ctx.load_config(_NodeConfig, overrides={"debug_image": False})  # a flag wins
        assert cfg == _NodeConfig(k=9, debug_image=False, bags=None)
        node = ctx.node
        assert node.get_parameter("k").value == 9
        assert node.get_parameter("debug_image").value is False  # equals the config in force
        k = node.describe_parameter("k")
        assert (k.type, k.description, k.read_only) == (
            ParameterType.PARAMETER_INTEGER,
            "neighbours",
            False,
        )
        assert (k.integer_range[0].from_value, k.integer_range[0].to_value) == (1, 2**63 - 1)
        assert node.describe_parameter("bags").read_only

        applied: list = []

        def apply(new):
            if new.k == 13:
                raise ConfigError("13 is unlucky")
            applied.append(new)

        ctx.watch_config(cfg, apply)
        (ok,) = node.set_parameters([Parameter("k", value=11)])
        assert ok.successful
        assert applied == [_NodeConfig(k=11, debug_image=False, bags=None)]
        (no,) = node.set_parameters([Parameter("k", value=13)])
        assert (no.successful, no.reason) == (False, "13 is unlucky")
        (low,) = node.set_parameters([Parameter("k", value=0)])  # the descriptor's range
        assert not low.successful
        (ro,) = node.set_parameters([Parameter("bags", value="x")])
        assert not ro.successful
        assert "read-only" in ro.reason
        assert node.get_parameter("k").value == 11
        assert len(applied) == 1


def test_a_bad_parameter_override_is_a_config_error_naming_it(rclpy):
    with (
        open_backend("rclpy", node_name="bad", ros_args=["--ros-args", "-p", "k:=many"]) as ctx,
        pytest.raises(ConfigError, match=r"parameter 'k' of bad: .*expected a int within 1"),
    ):
        ctx.load_config(_NodeConfig)
