"""``spot_executor``: runs primitives on a real Spot (ROS 2 Jazzy, through ``bosdyn-client``).

``ros2 run remobot_ros spot_executor --hostname 192.168.80.3`` (see docs/spot.md).
Subscribes ``remobot/command`` (a primitive name per message); executes one primitive
at a time on the robot; publishes ``remobot/executed`` once a primitive has completed,
then one fresh ``body_camera/image`` frame stamped after that acknowledgement (the
step protocol of DESIGN.md), and camera frames at ``image_rate_hz`` in between.

Commands are admitted by :class:`~remobot_ros.spot.gate.CommandGate`: unknown names
are rejected and logged; a command arriving while a primitive runs is dropped
(``busy_policy drop``, default) or kept as the one next command (``queue_one``).
A primitive that fails or times out is logged and, unless ``ack_failures``, not
acknowledged. Robot trouble (E-Stop, lease, power, network) is logged with what to do,
and the node keeps running: every command first re-checks the robot, so it recovers
once the cause is fixed. Missing credentials or a missing SDK stop the node at start.

Threads: the robot is commanded from one worker thread and the camera is read from
another, so the node keeps spinning (and logging) while a step runs; both only
publish, which every backend allows from any thread. No frame is streamed while a step
runs: a streamed frame whose capture began before a command was admitted or acknowledged
is dropped, never published after it, so the frames around an acknowledgement are its
fresh one and none shows the robot moving.
"""

from __future__ import annotations

import logging
import queue
import sys
import threading
import time
from collections.abc import Sequence
from typing import Any, Protocol

from msg_adapters import rgb_to_image_fields
from remobot_ros.middleware import DEFAULT_QOS, Context, Header, Image, String, Time
from remobot_ros.nodes.runtime import run_node
from remobot_ros.primitives import Primitive
from remobot_ros.qos import OFFERED_QOS
from remobot_ros.spot.config import SpotConfig
from remobot_ros.spot.gate import CommandGate, Verdict
from remobot_ros.spot.plan import max_timeout_s
from remobot_ros.topics import COMMAND_TOPIC, EXECUTED_TOPIC, IMAGE_TOPIC

NODE_NAME = "spot_executor"
#: how long to look for a frame stamped after the acknowledgement, s
FRESH_FRAME_S = 1.0
#: slack of the watchdog over the longest timeout of a primitive: a command may first
#: have to power on (20 s), stand (10 s) and ready the arm (6 s), s
WATCHDOG_SLACK_S = 45.0


class Executor(Protocol):
    """What the node needs from :class:`~remobot_ros.spot.executor.SpotExecutor` (tests fake it)."""

    def prepare(self) -> None: ...
    def execute(self, primitive: Primitive) -> Any: ...  # -> StepResult
    def capture(self) -> Any: ...  # -> Frame
    def stop(self) -> None: ...
    def close(self) -> None: ...


class _RateLimitedLog:
    """Logs a repeated message once, then again only when it changes (camera errors)."""

    def __init__(self, log: Any) -> None:
        self.log = log
        self.last = ""

    def error(self, text: str) -> None:
        if text != self.last:
            self.log.error(text)
            self.last = text

    def clear(self) -> None:
        if self.last:
            self.log.info("camera frames are back")
        self.last = ""


class SpotExecutorNode:
    """Topics, gate, worker and camera threads around an executor.

    Args:
        ctx: the node's middleware context.
        config: the executor settings.
        executor: default :class:`~remobot_ros.spot.executor.SpotExecutor` on ``config``
            (reads the credentials; raises :class:`CredentialsError` without them).
    """

    def __init__(
        self, ctx: Context, config: SpotConfig, *, executor: Executor | None = None
    ) -> None:
        self.ctx = ctx
        self.config = config
        self.log = ctx.logger
        if executor is None:
            from remobot_ros.spot.executor import SpotExecutor

            executor = SpotExecutor(config)
        self.executor = executor
        self.gate = CommandGate(busy_policy=config.busy_policy)
        self.executed_pub = ctx.create_publisher(
            EXECUTED_TOPIC, "string", qos=OFFERED_QOS[EXECUTED_TOPIC]
        )
        self.image_pub = ctx.create_publisher(IMAGE_TOPIC, "image", qos=OFFERED_QOS[IMAGE_TOPIC])
        self.results: list[Any] = []  # StepResults, newest last (kept short)
        self.frames_published = 0
        self.last_ack_ns: int | None = None  # node clock when remobot/executed was last sent
        self._camera_log = _RateLimitedLog(self.log)
        self._camera_lock = threading.Lock()  # one capture at a time
        #: acknowledgements sent and commands admitted so far; the lock orders both with
        #: streamed frames
        self._acks = 0
        self._admitted = 0
        self._ack_lock = threading.Lock()
        self._jobs: queue.Queue[Primitive | None] = queue.Queue()
        self._stopping = threading.Event()
        self._camera_wanted = threading.Event()
        self._step_started: float | None = None
        self._watchdog_fired = False
        self._longest_s = max_timeout_s(config) + WATCHDOG_SLACK_S
        ctx.create_subscription(COMMAND_TOPIC, "string", self.on_command, qos=DEFAULT_QOS)
        if config.image_rate_hz > 0:
            ctx.create_timer(1.0 / config.image_rate_hz, self._camera_wanted.set)
        ctx.create_timer(0.5, self.on_watchdog)
        self._worker = threading.Thread(target=self._work, name="spot-commands", daemon=True)
        self._camera = threading.Thread(target=self._stream, name="spot-camera", daemon=True)
        self._worker.start()
        self._camera.start()
        self.log.info(
            f"{NODE_NAME} for {config.hostname}: steps {config.steps.body_translation_m} m, "
            f"{config.steps.body_yaw_deg} deg, arm {config.steps.arm_translation_m} m; busy policy "
            f"{config.busy_policy}; camera {config.image_source} at {config.image_rate_hz} Hz"
        )

    # -- callbacks (spinning thread) ----------------------------------------------------
    def on_command(self, msg: String) -> None:
        admission = self.gate.offer(msg.data)
        if admission.verdict is Verdict.REJECTED:
            what = "command" if admission.primitive is None else admission.primitive.wire_name
            self.log.warning(f"rejected {what}: {admission.reason}")
        elif admission.verdict is Verdict.QUEUED:
            assert admission.primitive is not None
            self.log.info(f"queued {admission.primitive.wire_name}: {admission.reason}")
        else:
            with self._ack_lock:  # a streamed frame whose capture began before it is dropped
                self._admitted += 1
            self._jobs.put(admission.primitive)

    def on_watchdog(self) -> None:
        """Stop the robot if a primitive (SDK calls included) hangs far past its timeout."""
        started = self._step_started
        if started is None or self._watchdog_fired:
            return
        if time.monotonic() - started > self._longest_s:
            self._watchdog_fired = True
            self.log.error(
                f"watchdog: {self.gate.running} has run {time.monotonic() - started:.0f} s, "
                "longer than any step may: sending stop"
            )
            self.executor.stop()

    # -- worker thread -------------------------------------------------------------------
    def _work(self) -> None:
        try:
            self.executor.prepare()
            self.log.info("robot ready: waiting for commands")
        except Exception as exc:  # robot trouble is reported, the node keeps running
            self.log.error(f"robot not ready ({exc}); commands will retry")
        while not self._stopping.is_set():
            primitive = self._jobs.get()
            while primitive is not None and not self._stopping.is_set():
                try:
                    self._run_one(primitive)
                except Exception as exc:  # e.g. publishing during shutdown: never wedge the gate
                    self.log.error(f"after {primitive.wire_name}: {type(exc).__name__}: {exc}")
                finally:
                    primitive = self.gate.finish()
            if primitive is None and self._stopping.is_set():
                return

    def _run_one(self, primitive: Primitive) -> None:
        self._step_started, self._watchdog_fired = time.monotonic(), False
        try:
            result = self.executor.execute(primitive)
            ok, detail = bool(result.ok), str(result.detail)
        except Exception as exc:  # a bug or an unexpected SDK error: report, keep running
            result, ok, detail = None, False, f"{type(exc).__name__}: {exc}"
        finally:
            self._step_started = None
        self.results = [*self.results[-99:], result]
        if ok:
            self.log.info(f"executed {primitive.wire_name}: {detail}")
        else:
            self.log.error(f"{primitive.wire_name} failed: {detail}")
        if ok or self.config.ack_failures:
            with self._ack_lock:
                self._acks += 1
                self.last_ack_ns = self.ctx.now_ns()
                self.executed_pub.publish(String(data=primitive.wire_name))
            self._publish_fresh_frame(after_ns=self.last_ack_ns)

    # -- camera ----------------------------------------------------------------------------
    def _capture(self) -> Any:
        with self._camera_lock:
            try:
                frame = self.executor.capture()
            except Exception as exc:
                self._camera_log.error(f"no camera frame: {exc}")
                return None
        self._camera_log.clear()
        return frame

    def _publish(self, frame: Any) -> None:
        fields = rgb_to_image_fields(frame.rgb, self.config.encoding)
        header = Header(stamp=Time.from_ns(frame.stamp_ns), frame_id=self.config.frame_id)
        self.image_pub.publish(Image(header=header, **fields))
        self.frames_published += 1

    def _publish_fresh_frame(self, *, after_ns: int) -> None:
        """Publish a frame stamped after ``after_ns`` (the acknowledgement), trying for
        :data:`FRESH_FRAME_S`; a camera may answer with a frame it took just before."""
        deadline = time.monotonic() + FRESH_FRAME_S
        frame = None
        while time.monotonic() < deadline and not self._stopping.is_set():
            frame = self._capture()
            if frame is not None and frame.stamp_ns > after_ns:
                self._publish(frame)
                return
            time.sleep(0.05)
        if frame is not None:
            self.log.warning("no frame stamped after the acknowledgement: sending the newest")
            self._publish(frame)

    def _stream(self) -> None:
        while not self._stopping.is_set():
            if not self._camera_wanted.wait(0.2):
                continue
            self._camera_wanted.clear()
            if self._stopping.is_set():
                return
            if self.gate.running is not None:
                continue  # a step is under way: its fresh frame follows its acknowledgement
            acks, admitted = self._acks, self._admitted
            frame = self._capture()
            with self._ack_lock:
                # a frame whose capture began before a command was admitted or acknowledged
                # is never sent after it: it may show the robot moving, and a policy that
                # stopped waiting for the acknowledgement (its ack timeout) or short of a
                # fresh frame (its clock safety net) might decide on it
                quiet = self._acks == acks and self._admitted == admitted
                if frame is not None and quiet and self.gate.running is None:
                    self._publish(frame)

    # -- shutdown ----------------------------------------------------------------------------
    def close(self) -> None:
        """Stop the threads, stop the robot if a step runs, return the lease."""
        self._stopping.set()
        self._jobs.put(None)
        self._camera_wanted.set()
        if self.gate.running is not None:
            self.executor.stop()
        self._worker.join(timeout=5.0)
        self._camera.join(timeout=5.0)
        self.executor.close()


def main(argv: Sequence[str] | None = None) -> int:
    logging.getLogger("bosdyn").setLevel(logging.WARNING)
    return run_node(
        node_name=NODE_NAME,
        description=__doc__ or "",
        config_cls=SpotConfig,
        make_node=SpotExecutorNode,
        argv=argv,
    )


if __name__ == "__main__":
    sys.exit(main())
