"""The spot_executor node on the inproc backend, with a fake executor (no SDK, no robot)."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import threading
import time

import numpy as np
import pytest

from msg_adapters import image_to_rgb
from remobot_ros.middleware import String, spin_all
from remobot_ros.middleware.inproc import Bus, InprocContext
from remobot_ros.nodes.spot_executor import SpotExecutorNode, main
from remobot_ros.primitives import Primitive
from remobot_ros.spot import CameraError, SpotConfig
from remobot_ros.spot.executor import Frame, StepResult
from remobot_ros.topics import COMMAND_TOPIC, EXECUTED_TOPIC, IMAGE_TOPIC


class FakeExecutor:
    """Records primitives; ``gate`` (if set) blocks execute until released."""

    def __init__(self, *, stale_frames: int = 0) -> None:
        self.executed: list[Primitive] = []
        self.gate: threading.Event | None = None
        self.started = threading.Event()
        self.fail: dict[Primitive, Exception | str] = {}
        self.stale_frames = stale_frames
        self.camera_error: Exception | None = None
        self.captures = 0
        self.stops = 0
        self.closed = False
        self.rgb = np.random.default_rng(5).integers(0, 256, (480, 640, 3), dtype=np.uint8)

    def prepare(self) -> None:
        pass

    def execute(self, primitive: Primitive) -> StepResult:
        self.started.set()
        if self.gate is not None:
            assert self.gate.wait(5.0)
        failure = self.fail.get(primitive)
        if isinstance(failure, Exception):
            raise failure
        self.executed.append(primitive)
        if isinstance(failure, str):
            return StepResult(primitive, False, failure)
        return StepResult(primitive, True, "at goal", 0.01)

    def capture(self) -> Frame:
        self.captures += 1
        if self.camera_error is not None:
            raise self.camera_error
        if self.stale_frames > 0:  # the camera answers with a frame taken a while ago
            self.stale_frames -= 1
            return Frame(self.rgb, time.time_ns() - 10**9)
        return Frame(self.rgb, time.time_ns())

    def stop(self) -> None:
        self.stops += 1

    def close(self) -> None:
        self.closed = True


class Graph:
    """The node plus a peer that sends commands and records what comes back."""

    def __init__(self, executor: FakeExecutor, **config) -> None:
        self.bus = Bus()
        self.ctx = InprocContext(node_name="spot_executor", bus=self.bus)
        self.peer = InprocContext(node_name="peer", bus=self.bus)
        self.executed: list[str] = []
        self.images: list = []
        self.peer.create_subscription(EXECUTED_TOPIC, "string", self._on_executed)
        self.peer.create_subscription(IMAGE_TOPIC, "image", self.images.append)
        self.commands = self.peer.create_publisher(COMMAND_TOPIC, "string")
        config.setdefault("image_rate_hz", 0.0)
        self.config = SpotConfig(hostname="spot.test", **config)
        self.node = SpotExecutorNode(self.ctx, self.config, executor=executor)
        self.acks_at: list[int] = []

    def _on_executed(self, msg: String) -> None:
        self.executed.append(msg.data)
        self.acks_at.append(len(self.images))  # frames received before this ack

    def send(self, *names: str) -> None:
        for name in names:
            self.commands.publish(String(data=name))

    def spin_until(self, done, timeout_s: float = 5.0) -> bool:
        return spin_all([self.ctx, self.peer], done=done, timeout_s=timeout_s)

    def close(self) -> None:
        self.node.close()
        self.ctx.shutdown()
        self.peer.shutdown()


@pytest.fixture
def make_graph():
    graphs: list[Graph] = []

    def make(executor: FakeExecutor, **config) -> Graph:
        graphs.append(Graph(executor, **config))
        return graphs[-1]

    yield make
    for graph in graphs:
        graph.close()


def test_each_primitive_is_acknowledged_then_followed_by_a_fresh_640x480_frame(make_graph):
    executor = FakeExecutor()
    graph = make_graph(executor, encoding="bgr8")
    graph.send("body_forward")
    assert graph.spin_until(lambda: len(graph.images) == 1)
    graph.send("arm_up")
    assert graph.spin_until(lambda: len(graph.images) == 2)
    assert graph.executed == ["body_forward", "arm_up"]
    assert executor.executed == [Primitive.BODY_FORWARD, Primitive.ARM_UP]
    assert graph.acks_at == [0, 1]  # no frame before the first ack; one fresh frame per ack
    last = graph.images[-1]
    assert (last.height, last.width, last.encoding) == (480, 640, "bgr8")
    assert last.header.frame_id == "body_camera"
    assert last.header.stamp.to_ns() > graph.node.last_ack_ns
    np.testing.assert_array_equal(image_to_rgb(last), executor.rgb)


def test_a_frame_taken_before_the_ack_is_not_sent_as_the_fresh_one(make_graph):
    executor = FakeExecutor(stale_frames=2)
    graph = make_graph(executor)
    graph.send("grasp")
    assert graph.spin_until(lambda: len(graph.images) == 1)
    assert executor.captures == 3  # two stale answers, then a fresh one
    assert graph.images[0].header.stamp.to_ns() > graph.node.last_ack_ns


class SlowCamera(FakeExecutor):
    """A camera whose first capture (the stream's) is held until ``release`` is set, or
    with ``until_a_step`` until a step has started (an emulated robot whose camera waits
    for its world while a motion runs); its frame is ``age_ns`` old when it comes."""

    def __init__(self, *, until_a_step: bool = False, age_ns: int = 10**9) -> None:
        super().__init__()
        self.in_capture = threading.Event()
        self.release = self.started if until_a_step else threading.Event()
        self.age_ns = age_ns

    def capture(self) -> Frame:
        if self.captures == 0:
            self.in_capture.set()
            assert self.release.wait(5.0)
            frame = Frame(self.rgb, time.time_ns() - self.age_ns)
            self.captures += 1
            return frame
        return super().capture()


def test_a_streamed_frame_taken_before_an_ack_is_never_sent_after_it(make_graph):
    """The stream's capture is under way when a step ends: its frame (the robot still
    moving) must not follow the acknowledgement, where a policy short of a fresh frame
    could decide on it."""
    executor = SlowCamera()  # its frame taken before the step ended
    graph = make_graph(executor, image_rate_hz=20.0)
    assert graph.spin_until(executor.in_capture.is_set)
    graph.send("arm_down")  # its fresh frame waits for the camera too
    assert graph.spin_until(lambda: graph.executed == ["arm_down"])
    executor.release.set()
    assert graph.spin_until(lambda: len(graph.images) >= 1)
    graph.spin_until(lambda: False, timeout_s=0.3)
    after_ack = graph.images[graph.acks_at[0] :]
    assert after_ack
    assert all(i.header.stamp.to_ns() > graph.node.last_ack_ns for i in after_ack)


def test_a_frame_whose_capture_began_before_a_command_is_not_sent_during_its_step(make_graph):
    """What made the emulator end-to-end test press one primitive twice on a loaded CI
    machine: that frame reached a policy that had stopped waiting for the slow step's
    acknowledgement (its ack timeout), and it decided on the robot mid-motion."""
    executor = SlowCamera(until_a_step=True, age_ns=0)  # stamped mid-step: the robot moving
    executor.gate = threading.Event()
    graph = make_graph(executor, image_rate_hz=20.0)
    assert graph.spin_until(executor.in_capture.is_set)
    graph.send("arm_up")
    assert graph.spin_until(lambda: executor.captures >= 1)  # the capture came back mid-step
    graph.spin_until(lambda: False, timeout_s=0.3)
    assert graph.images == []  # nothing while the step runs
    executor.gate.set()
    assert graph.spin_until(lambda: graph.executed == ["arm_up"] and len(graph.images) >= 1)
    assert graph.acks_at == [0]
    assert all(i.header.stamp.to_ns() > graph.node.last_ack_ns for i in graph.images)


def test_no_frame_is_streamed_while_a_step_runs(make_graph):
    executor = FakeExecutor()
    executor.gate = threading.Event()
    graph = make_graph(executor, image_rate_hz=20.0)
    assert graph.spin_until(lambda: executor.captures >= 2)  # streaming while idle
    graph.send("body_forward")
    assert graph.spin_until(executor.started.is_set)
    graph.spin_until(lambda: False, timeout_s=0.2)  # a capture under way may finish
    during = executor.captures
    graph.spin_until(lambda: False, timeout_s=0.5)  # ten stream periods
    assert executor.captures == during
    executor.gate.set()
    assert graph.spin_until(lambda: executor.captures > during + 2)  # the fresh one, then more


def test_commands_while_busy_are_dropped_by_default(make_graph):
    executor = FakeExecutor()
    executor.gate = threading.Event()
    graph = make_graph(executor)
    graph.send("body_left")
    assert graph.spin_until(executor.started.is_set)
    graph.send("body_right", "arm_down")
    assert graph.spin_until(lambda: graph.node.gate.counts["busy"] == 2)
    executor.gate.set()
    assert graph.spin_until(lambda: graph.executed == ["body_left"])
    graph.spin_until(lambda: False, timeout_s=0.2)  # nothing else arrives
    assert executor.executed == [Primitive.BODY_LEFT]
    graph.send("arm_down")  # idle again: accepted
    assert graph.spin_until(lambda: graph.executed == ["body_left", "arm_down"])


def test_queue_one_runs_the_newest_waiting_command(make_graph):
    executor = FakeExecutor()
    executor.gate = threading.Event()
    graph = make_graph(executor, busy_policy="queue_one")
    graph.send("body_left")
    assert graph.spin_until(executor.started.is_set)
    graph.send("body_right", "arm_down")
    assert graph.spin_until(lambda: graph.node.gate.counts["replaced"] == 1)
    executor.gate.set()
    assert graph.spin_until(lambda: len(graph.executed) == 2)
    assert graph.executed == ["body_left", "arm_down"]


def test_unknown_commands_are_logged_and_the_node_keeps_working(make_graph, caplog):
    executor = FakeExecutor()
    graph = make_graph(executor)
    with caplog.at_level(logging.WARNING):
        graph.send("moonwalk", "BODY_FORWARD")
        assert graph.spin_until(lambda: graph.node.gate.counts["unknown"] == 2)
    assert "rejected command: unknown primitive 'moonwalk'" in caplog.text
    assert "did you mean 'body_forward'" in caplog.text
    graph.send("release")
    assert graph.spin_until(lambda: graph.executed == ["release"])


def test_failures_are_reported_not_acknowledged_unless_asked(make_graph, caplog):
    executor = FakeExecutor()
    executor.fail = {
        Primitive.BODY_FORWARD: RuntimeError("grpc exploded"),
        Primitive.ARM_UP: "arm STATUS_TRAJECTORY_STALLED (out of reach?)",
    }
    graph = make_graph(executor)
    with caplog.at_level(logging.ERROR):
        graph.send("body_forward")
        assert graph.spin_until(lambda: "grpc exploded" in caplog.text)
        graph.send("arm_up")
        assert graph.spin_until(lambda: "STALLED" in caplog.text)
    graph.send("grasp")
    assert graph.spin_until(lambda: graph.executed == ["grasp"])  # failures were not acked

    acking = make_graph(FakeExecutor(), ack_failures=True)
    acking.node.executor.fail = {Primitive.ARM_UP: "stalled"}
    acking.send("arm_up")
    assert acking.spin_until(lambda: acking.executed == ["arm_up"])


def test_camera_errors_are_logged_once_and_frames_stream_at_the_rate(make_graph, caplog):
    executor = FakeExecutor()
    executor.camera_error = CameraError("image source 'nope' answered STATUS_UNKNOWN_CAMERA")
    with caplog.at_level(logging.ERROR):
        graph = make_graph(executor, image_rate_hz=20.0)
        assert graph.spin_until(lambda: executor.captures >= 4)
    assert caplog.text.count("STATUS_UNKNOWN_CAMERA") == 1
    executor.camera_error = None
    assert graph.spin_until(lambda: len(graph.images) >= 3)  # streaming without commands


def test_watchdog_stops_a_hung_step(make_graph, monkeypatch):
    executor = FakeExecutor()
    executor.gate = threading.Event()
    graph = make_graph(executor)
    graph.send("body_forward")
    assert graph.spin_until(executor.started.is_set)
    graph.node._longest_s = 0.3  # pretend the step is far past any timeout
    assert graph.spin_until(lambda: executor.stops == 1, timeout_s=3.0)
    executor.gate.set()
    assert graph.spin_until(lambda: graph.executed == ["body_forward"])


def test_close_stops_a_running_step_and_closes_the_executor():
    executor = FakeExecutor()
    executor.gate = threading.Event()
    graph = Graph(executor)
    graph.send("arm_left")
    assert graph.spin_until(executor.started.is_set)
    executor.gate.set()
    graph.close()
    assert executor.closed


ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def test_help_works_without_the_sdk_and_without_rclpy():
    code = (
        "import sys\n"
        "for name in ('bosdyn', 'bosdyn.client', 'rclpy', 'cyclonedds'):\n"
        "    sys.modules[name] = None  # importing them now fails\n"
        "from remobot_ros.nodes.spot_executor import main\n"
        "main(['--help'])\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT)
    assert out.returncode == 0, out.stderr
    assert "--hostname" in out.stdout
    assert "--busy-policy" in out.stdout


def test_missing_credentials_stop_the_node_with_a_clear_message(monkeypatch, capsys):
    monkeypatch.delenv("BOSDYN_CLIENT_USERNAME", raising=False)
    monkeypatch.delenv("BOSDYN_CLIENT_PASSWORD", raising=False)
    status = main(["--middleware", "inproc", "--hostname", "spot.test"])
    assert status == 2
    assert "BOSDYN_CLIENT_USERNAME" in capsys.readouterr().err


def test_without_the_sdk_the_node_says_which_extra_to_install(tmp_path):
    code = (
        "import sys\n"
        "sys.modules['bosdyn'] = None\n"
        "from remobot_ros.nodes.spot_executor import main\n"
        "sys.exit(main(['--middleware', 'inproc', '--hostname', 'spot.test']))\n"
    )
    env = {**os.environ, "BOSDYN_CLIENT_USERNAME": "operator", "BOSDYN_CLIENT_PASSWORD": "pw-zq-77"}
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=ROOT, env=env
    )
    assert out.returncode == 2, out.stderr
    assert "remobot_ros[spot]" in out.stderr
    assert "pw-zq-77" not in out.stderr
