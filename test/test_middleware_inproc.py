"""The inproc backend and the backend-neutral API (names, QoS, timers, config hook)."""

from __future__ import annotations

import argparse
import threading
from dataclasses import dataclass

import numpy as np
import pytest

from msg_adapters import image_to_rgb, rgb_to_image_fields
from remobot_ros import config
from remobot_ros.errors import ConfigError, MiddlewareError
from remobot_ros.middleware import (
    SENSOR_DATA_QOS,
    Header,
    Image,
    QoS,
    String,
    Time,
    open_backend,
    resolve_topic,
    spin_all,
)
from remobot_ros.middleware.inproc import Bus, InprocContext
from remobot_ros.topics import COMMAND_TOPIC, EXECUTED_TOPIC, IMAGE_TOPIC


def _rgb(seed: int, height: int = 6, width: int = 5) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


@pytest.fixture
def bus() -> Bus:
    return Bus()


def test_string_pub_sub_in_order(bus):
    talker = InprocContext(node_name="talker", bus=bus)
    listener = InprocContext(node_name="listener", bus=bus)
    got: list[str] = []
    listener.create_subscription(COMMAND_TOPIC, "string", lambda m: got.append(m.data))
    pub = talker.create_publisher(COMMAND_TOPIC, "string")
    sent = [f"cmd {i}" for i in range(7)]
    for text in sent:
        pub.publish(String(data=text))
    while listener.spin_once(0.0):
        pass
    assert got == sent
    assert not talker.spin_once(0.0)  # the talker has no subscription: nothing to run


def test_image_round_trip_with_msg_adapters(bus):
    ctx = InprocContext(node_name="camera", bus=bus)
    got: list[Image] = []
    ctx.create_subscription(IMAGE_TOPIC, "image", got.append, qos=SENSOR_DATA_QOS)
    rgb = _rgb(0)
    msg = Image(
        header=Header(stamp=Time.from_ns(1_700_000_000_123_456_789), frame_id="body"),
        **rgb_to_image_fields(rgb),  # data is a numpy array here
    )
    ctx.create_publisher(IMAGE_TOPIC, "image").publish(msg)
    assert ctx.spin_once(0.0)
    (received,) = got
    assert isinstance(received.data, bytes)
    assert received.header.stamp.to_ns() == 1_700_000_000_123_456_789
    assert received.header.frame_id == "body"
    np.testing.assert_array_equal(image_to_rgb(received), rgb)


def test_keep_last_depth_drops_oldest(bus):
    ctx = InprocContext(node_name="n", bus=bus)
    got: list[str] = []
    ctx.create_subscription("chatter", "string", lambda m: got.append(m.data), qos=QoS(depth=3))
    pub = ctx.create_publisher("chatter", "string")
    for i in range(10):
        pub.publish(String(data=str(i)))
    while ctx.spin_once(0.0):
        pass
    assert got == ["7", "8", "9"]


def test_transient_local_replays_to_late_subscription(bus):
    latched = QoS(depth=2, transient_local=True)
    pub_ctx = InprocContext(node_name="pub", bus=bus)
    pub = pub_ctx.create_publisher("episode", "string", qos=latched)
    for i in range(4):
        pub.publish(String(data=str(i)))
    late = InprocContext(node_name="late", bus=bus)
    got: list[str] = []
    late.create_subscription("episode", "string", lambda m: got.append(m.data), qos=latched)
    volatile: list[str] = []
    late.create_subscription("episode", "string", lambda m: volatile.append(m.data))
    while late.spin_once(0.0):
        pass
    assert got == ["2", "3"]
    assert volatile == []


def test_two_nodes_lockstep_deterministic():
    """A camera/executor and a policy ping-pong; the transcript is the same every run."""

    def run() -> list[str]:
        bus = Bus()
        executor = InprocContext(node_name="executor", bus=bus)
        policy = InprocContext(node_name="policy", bus=bus)
        log: list[str] = []
        img_pub = executor.create_publisher(IMAGE_TOPIC, "image")
        cmd_pub = policy.create_publisher(COMMAND_TOPIC, "string")
        done_pub = executor.create_publisher(EXECUTED_TOPIC, "string")

        def on_command(msg: String) -> None:
            log.append("exec " + msg.data)
            done_pub.publish(msg)
            img_pub.publish(Image(height=1, width=1, encoding="rgb8", step=3, data=b"abc"))

        def on_image(msg: Image) -> None:
            log.append(f"image {len(log)}")
            if len(log) < 12:
                cmd_pub.publish(String(data=f"step{len(log)}"))

        executor.create_subscription(COMMAND_TOPIC, "string", on_command)
        policy.create_subscription(IMAGE_TOPIC, "image", on_image)
        policy.create_subscription(EXECUTED_TOPIC, "string", lambda m: log.append("ack"))
        img_pub.publish(Image(height=1, width=1, encoding="rgb8", step=3, data=b"abc"))
        assert spin_all([executor, policy], done=lambda: len(log) >= 12, timeout_s=5.0)
        return log

    first = run()
    assert len(first) >= 12
    assert first[0] == "image 0"
    assert run() == first


def test_callbacks_run_on_spinning_thread_publish_from_any(bus):
    ctx = InprocContext(node_name="n", bus=bus)
    threads: set[str] = set()
    got: list[tuple[int, int]] = []

    def on_msg(msg: String) -> None:
        threads.add(threading.current_thread().name)
        worker, index = msg.data.split()
        got.append((int(worker), int(index)))

    ctx.create_subscription("t", "string", on_msg, qos=QoS(depth=1000))
    pub = ctx.create_publisher("t", "string")

    def work(k: int) -> None:
        for i in range(50):
            pub.publish(String(data=f"{k} {i}"))

    workers = [threading.Thread(target=work, args=(k,)) for k in range(4)]
    for w in workers:
        w.start()
    assert ctx.spin_until(lambda: len(got) == 200, timeout_s=10.0)
    for w in workers:
        w.join()
    for k in range(4):  # each publisher's messages arrive in its order
        assert [i for worker, i in got if worker == k] == list(range(50))
    assert threads == {threading.current_thread().name}


def test_timer_fires_and_cancel_stops_it(bus):
    ctx = InprocContext(node_name="n", bus=bus)
    ticks: list[int] = []
    timer = ctx.create_timer(0.01, lambda: ticks.append(1))
    assert ctx.spin_until(lambda: len(ticks) >= 3, timeout_s=5.0)
    timer.cancel()
    count = len(ticks)
    ctx.spin_once(0.05)
    assert len(ticks) == count
    with pytest.raises(MiddlewareError, match="period"):
        ctx.create_timer(0.0, lambda: None)


def test_shutdown_from_other_thread_ends_spin(bus):
    ctx = InprocContext(node_name="n", bus=bus)
    threading.Timer(0.1, ctx.shutdown).start()
    ctx.spin()  # returns once shut down
    assert not ctx.ok()
    with pytest.raises(MiddlewareError, match="shut down"):
        ctx.create_publisher("t", "string")


def test_shutdown_stops_delivery(bus):
    a = InprocContext(node_name="a", bus=bus)
    b = InprocContext(node_name="b", bus=bus)
    got: list[str] = []
    b.create_subscription("t", "string", lambda m: got.append(m.data))
    pub = a.create_publisher("t", "string")
    b.shutdown()
    pub.publish(String(data="lost"))
    assert not b.spin_once(0.0)
    assert got == []
    a.shutdown()
    with pytest.raises(MiddlewareError, match="closed"):
        pub.publish(String(data="x"))


def test_kind_mismatch_and_unknown_kind(bus):
    ctx = InprocContext(node_name="n", bus=bus)
    ctx.create_publisher("t", "string")
    with pytest.raises(MiddlewareError, match="already carries 'string'"):
        ctx.create_subscription("t", "image", lambda m: None)
    with pytest.raises(MiddlewareError, match="unknown message kind 'pointcloud'"):
        ctx.create_publisher("u", "pointcloud")  # type: ignore[arg-type]


def test_namespaces_isolate_relative_topics(bus):
    r1 = InprocContext(node_name="policy", namespace="robot1", bus=bus)
    r2 = InprocContext(node_name="policy", namespace="/robot2/", bus=bus)
    got1: list[str] = []
    got_abs: list[str] = []
    r1.create_subscription(COMMAND_TOPIC, "string", lambda m: got1.append(m.data))
    r1.create_subscription("/shared", "string", lambda m: got_abs.append(m.data))
    r2.create_publisher(COMMAND_TOPIC, "string").publish(String(data="other robot"))
    r2.create_publisher("/shared", "string").publish(String(data="everyone"))
    while r1.spin_once(0.0):
        pass
    assert got1 == []
    assert got_abs == ["everyone"]
    assert r1.resolve(COMMAND_TOPIC) == "/robot1/" + COMMAND_TOPIC


@pytest.mark.parametrize(
    ("topic", "namespace", "expected"),
    [
        ("remobot/command", "", "/remobot/command"),
        ("remobot/command", "/robot1", "/robot1/remobot/command"),
        ("/abs/topic", "/robot1", "/abs/topic"),
        ("~/debug", "/robot1", "/robot1/policy_node/debug"),
        ("~", "", "/policy_node"),
    ],
)
def test_resolve_topic(topic, namespace, expected):
    assert resolve_topic(topic, namespace=namespace, node_name="policy_node") == expected


@pytest.mark.parametrize("bad", ["", "a//b", "1abc", "a/2b", "a b", "tail/", "/"])
def test_resolve_topic_rejects_bad_names(bad):
    with pytest.raises(MiddlewareError, match=r"topic|name"):
        resolve_topic(bad, namespace="/", node_name="n")


def test_bad_node_name_and_qos():
    with pytest.raises(ConfigError, match="node name '2fast'"):
        InprocContext(node_name="2fast")
    with pytest.raises(ConfigError, match="QoS depth"):
        QoS(depth=0)


@dataclass(kw_only=True)
class _DemoConfig:
    k: int = config.option(4, "neighbours")
    encoder: str = config.option("thumbnail", "encoder id")

    def __post_init__(self) -> None:
        if self.k < 1:
            raise ConfigError(f"k must be >= 1, got {self.k}")


def test_load_config_precedence_flags_then_overrides():
    parser = argparse.ArgumentParser()
    config.add_arguments(parser, _DemoConfig)
    with open_backend("inproc", node_name="policy_node", bus=Bus()) as ctx:
        assert ctx.load_config(_DemoConfig) == _DemoConfig()
        cli = parser.parse_args(["--k", "7"])
        assert ctx.load_config(_DemoConfig, cli=cli) == _DemoConfig(k=7)
        both = ctx.load_config(_DemoConfig, cli=cli, overrides={"encoder": "x"})
        assert both == _DemoConfig(k=7, encoder="x")
        with pytest.raises(ConfigError, match="k must be >= 1"):
            ctx.load_config(_DemoConfig, cli=parser.parse_args(["--k", "0"]))
    assert not ctx.ok()


def test_time_from_ns_round_trip():
    for ns in (0, 1, 999_999_999, 1_000_000_000, 1_765_000_000_987_654_321):
        t = Time.from_ns(ns)
        assert 0 <= t.nanosec < 1_000_000_000
        assert t.to_ns() == ns


def test_bad_messages_are_rejected_with_the_field_named(bus):
    ctx = InprocContext(node_name="n", bus=bus)
    images = ctx.create_publisher(IMAGE_TOPIC, "image")
    strings = ctx.create_publisher(COMMAND_TOPIC, "string")

    def pixel(data: object) -> Image:
        return Image(height=1, width=1, encoding="rgb8", step=3, data=data)  # type: ignore[arg-type]

    with pytest.raises(MiddlewareError, match=r"String\.data must be a str, got NoneType"):
        strings.publish(String(data=None))  # type: ignore[arg-type]
    with pytest.raises(MiddlewareError, match="not a sensor_msgs/msg/Image message"):
        images.publish(String(data="not an image"))
    with pytest.raises(MiddlewareError, match=r"Image\.data must be a bytes-like buffer"):
        images.publish(pixel(object()))
    with pytest.raises(MiddlewareError, match=r"list of ints 0\.\.255"):
        images.publish(pixel([1, 2, 300]))
    ok: list[Image] = []
    ctx.create_subscription(IMAGE_TOPIC, "image", ok.append)
    images.publish(pixel([1, 2, 3]))
    assert ctx.spin_once(0.0)
    assert ok[0].data == b"\x01\x02\x03"


def test_subscription_count_sees_every_context_on_the_bus(bus):
    a = InprocContext(node_name="a", bus=bus)
    b = InprocContext(node_name="b", bus=bus, namespace="other")
    pub = a.create_publisher("chatter", "string")
    assert pub.get_subscription_count() == 0
    b.create_subscription("chatter", "string", lambda m: None)  # /other/chatter: not ours
    assert pub.get_subscription_count() == 0
    b.create_subscription("/chatter", "string", lambda m: None)
    a.create_subscription("chatter", "string", lambda m: None)
    assert pub.get_subscription_count() == 2
    b.shutdown()
    assert pub.get_subscription_count() == 1
