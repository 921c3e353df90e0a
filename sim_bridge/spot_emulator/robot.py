"""The emulated Spot: the simulator's world behind the robot's power, E-Stop, lease and commands.

:class:`EmulatedSpot` is what the gRPC servicers (:mod:`sim_bridge.spot_emulator.services`)
call; tests drive it without a network. Its world is :class:`sim_bridge.env.SimEnv`:
body trajectories move the base, arm Cartesian goals move the hand, the claw grasps
the cloth, the camera renders, and the task's stages are counted per motion.

One *world thread* runs the motions. A command's motion is a
:class:`~sim_bridge.simulation.Move` (the simulator's own physics for that motion) run
in chunks paced in wall time: it ends no earlier than the command asks (the velocity
limits of a body trajectory, the duration of an arm trajectory), divided by
``speed_scale``, and it can be cut short where the robot would be: a stop command, an
E-Stop, motors off, a lease gone stale, the command's end time. Between motions the
world is at rest (physics runs only during a motion and its settle time, as in
``sim_bridge``), so a motion equal to a primitive is that primitive exactly.
"""

from __future__ import annotations

import collections
import logging
import math
import threading
import time
from collections.abc import Callable
from typing import Any

import numpy as np

from remobot_ros.episode import EpisodeStatus
from remobot_ros.errors import ConfigError
from remobot_ros.optional import require
from remobot_ros.primitives import Primitive
from sim_bridge.robot import BODY_HEIGHT_M
from sim_bridge.simulation import Outcome
from sim_bridge.spot_emulator import commands as cmd
from sim_bridge.spot_emulator import motions
from sim_bridge.spot_emulator.clock import RobotClock
from sim_bridge.spot_emulator.config import EmulatorConfig
from sim_bridge.spot_emulator.estop import EstopSystem
from sim_bridge.spot_emulator.leases import LeaseTable, Owner

log = logging.getLogger(__name__)

_PURPOSE = "the Spot emulator"
#: physics steps run per hold of the world lock (keeps camera and state calls responsive)
CHUNK_STEPS = 6
TICK_S = 0.02
STAND_UP_S = 0.5
OPERATOR_COMMANDS = (
    "estop", "estop_settle", "release", "take_lease", "return_lease",
    "camera_fault <STATUS_...|internal>", "camera_ok", "speed <0..1>",
)  # fmt: skip
TABLET = Owner(client_name="emulated tablet", user_name="operator")


class EmulatedSpot:
    """Power, E-Stop, lease, commands and camera of one emulated Spot.

    Args:
        config: the emulator's settings.
        env: the world (default: :func:`sim_bridge.env.make_env` of the config's task).
        clock: the robot's clock (default: local + ``config.clock_skew_s``).
        on_status: called with each :class:`EpisodeStatus` (after a reset or a motion).
    """

    def __init__(
        self,
        config: EmulatorConfig,
        *,
        env: Any = None,
        clock: RobotClock | None = None,
        on_status: Callable[[EpisodeStatus], None] | None = None,
    ) -> None:
        self.config = config
        self.clock = clock if clock is not None else RobotClock(skew_s=config.clock_skew_s)
        self.env = env if env is not None else self._make_env(config)
        self.on_status = on_status
        self.lock = threading.RLock()
        self.leases = LeaseTable(timeout_s=config.lease_timeout_s)
        self.estop = EstopSystem(operator_released=config.estop_released)
        self.speed_scale = config.speed_scale
        self.camera_fault: str | None = None
        self.hfov_deg = float(self.env.sim.config.camera_hfov_deg)
        self._bc = require("bosdyn.api.basic_command_pb2", purpose=_PURPOSE)
        self.motors = "on" if config.motors_on else "off"  # off, powering_on, on
        self.standing = config.motors_on
        self._power_ready_at = 0.0
        self._power_records: dict[int, int] = {}  # power command id -> PowerCommandStatus
        self._records: dict[int, cmd.Record] = {}
        #: guards what feedback reads (the records) apart from the world: a feedback call
        #: never waits for physics or a render, which on a loaded machine hold :attr:`lock`
        #: long enough for an SDK call to time out
        self._records_lock = threading.Lock()
        self._active: dict[str, int] = {}  # part -> command id
        self._jobs: collections.deque[motions.Job] = collections.deque()
        self._job: motions.Job | None = None
        self._next_id = 1
        self.world_version = 0
        self.episode = -1
        self.seed = config.seed
        self._stopping = threading.Event()
        self._wake = threading.Condition(self.lock)
        #: ``clock_identifier -> synced?``, set by the server (time sync is a service)
        self.timesync_ok: Callable[[str], bool] | None = None
        self.reset(config.seed)
        self._thread = threading.Thread(target=self._world, name="spot-emulator-world", daemon=True)
        self._thread.start()

    @staticmethod
    def _make_env(config: EmulatorConfig) -> Any:
        from sim_bridge.config import SimConfig
        from sim_bridge.env import make_env

        sim = SimConfig(
            image_width=config.image_width,
            image_height=config.image_height,
            render_observations=False,
        )
        return make_env(config.task, config.variation, sim)

    # -- episode ---------------------------------------------------------------------------
    def reset(self, seed: int | None = None) -> EpisodeStatus:
        """A new episode (``seed`` None: the next one); running motions stop first."""
        with self.lock:
            self._cancel_all(overridden=True, note="the world was reset")
            if seed is None:
                seed = self.seed + 1 if self.episode >= 0 else self.config.seed
            _, info = self.env.reset(seed=seed)
            self.seed, self.episode = seed, self.episode + 1
            self.world_version += 1
            status = self._status(info)
        self._publish(status)
        return status

    def _status(self, info: dict[str, Any], *, terminated: bool = False, truncated: bool = False):
        task = self.env.spec
        return EpisodeStatus(
            task=self.config.task,
            variation=self.config.variation,
            seed=self.seed,
            episode=self.episode,
            step=int(info["step"]),
            max_steps=task.max_steps,
            primitive=info.get("primitive"),
            stages={k: bool(v) for k, v in info["stages"].items()},
            success=bool(info["success"]),
            done=terminated or truncated,
            terminated=terminated,
            truncated=truncated and not terminated,
            noop=bool(info.get("noop", False)),
            noop_reason=info.get("noop_reason"),
        )

    def _publish(self, status: EpisodeStatus) -> None:
        if self.on_status is not None:
            try:
                self.on_status(status)
            except Exception as exc:  # publishing must never stop the robot
                log.warning("episode status not published: %s", exc)

    # -- the emulated operator ---------------------------------------------------------------
    def operate(self, text: str) -> str:
        """One operator action (``spot_emulator/operator``); returns what happened.

        Raises:
            ConfigError: not one of :data:`OPERATOR_COMMANDS`.
        """
        word, _, arg = text.strip().partition(" ")
        arg = arg.strip()
        if word in ("estop", "estop_settle"):
            self.estop.engage(settle=word == "estop_settle")
            self.enforce_estop()
            return "E-Stop engaged: motors off"
        if word == "release":
            self.estop.release()
            return "E-Stop released (the motors stay off until powered on)"
        if word == "take_lease":
            self.leases.take(TABLET)
            return "the emulated tablet took the body lease"
        if word == "return_lease":
            return f"the emulated tablet returned the lease: {self._tablet_return()}"
        if word == "camera_fault":
            image_pb = require("bosdyn.api.image_pb2", purpose=_PURPOSE)
            names = image_pb.ImageResponse.Status.keys()
            if arg != "internal" and (arg not in names or arg in ("STATUS_OK", "STATUS_UNKNOWN")):
                raise ConfigError(
                    f"camera_fault {arg!r}: expected 'internal' or one of "
                    f"{', '.join(n for n in names if n not in ('STATUS_OK', 'STATUS_UNKNOWN'))}"
                )
            self.camera_fault = arg
            return f"the image service now answers {arg}"
        if word == "camera_ok":
            self.camera_fault = None
            return "the image service answers normally"
        if word == "speed":
            try:
                scale = float(arg)
            except ValueError:
                scale = math.nan
            if not 0 < scale <= 1:
                raise ConfigError(f"speed {arg!r}: expected a fraction in (0, 1]")
            self.speed_scale = scale
            return f"the robot now moves at {scale:g} of the commanded speed"
        raise ConfigError(
            f"unknown operator command {text!r}: expected one of {', '.join(OPERATOR_COMMANDS)}"
        )

    def _tablet_return(self) -> str:
        owner = self.leases.owner
        if owner != TABLET:
            return "it does not hold it"
        pb = require("bosdyn.api.lease_pb2", purpose=_PURPOSE)
        listing = pb.ListLeasesResponse()
        self.leases.resources(listing)
        return self.leases.return_lease(listing.resources[0].lease)

    # -- power ---------------------------------------------------------------------------------
    def power_command(self, request: Any, response: Any) -> None:
        """Fill a ``PowerCommandResponse`` (the lease was checked by the servicer)."""
        power_pb = require("bosdyn.api.power_pb2", purpose=_PURPOSE)
        req = power_pb.PowerCommandRequest
        with self.lock:
            command_id = self._new_id()
            response.power_command_id = command_id
            if request.request == req.REQUEST_ON_MOTORS:
                if self.estop.stopped():
                    status = power_pb.STATUS_ESTOPPED
                elif self.motors == "on":
                    status = power_pb.STATUS_SUCCESS
                else:
                    if self.motors == "off":
                        self.motors = "powering_on"
                        self._power_ready_at = time.monotonic() + self.config.power_on_s
                    status = power_pb.STATUS_IN_PROGRESS
            elif request.request == req.REQUEST_OFF_MOTORS:
                self._motors_off("powered off on request")
                status = power_pb.STATUS_SUCCESS
            else:
                status = power_pb.STATUS_INTERNAL_ERROR  # not emulated: refuse, do nothing
            self._power_records[command_id] = status
            response.status = status

    def power_feedback(self, command_id: int) -> int:
        power_pb = require("bosdyn.api.power_pb2", purpose=_PURPOSE)
        with self.lock:
            status = self._power_records.get(command_id, power_pb.STATUS_UNKNOWN)
            if status == power_pb.STATUS_IN_PROGRESS and self.motors == "on":
                status = self._power_records[command_id] = power_pb.STATUS_SUCCESS
            elif status == power_pb.STATUS_IN_PROGRESS and self.motors == "off":
                status = self._power_records[command_id] = power_pb.STATUS_ESTOPPED
            return status

    def _motors_off(self, why: str) -> None:
        if self.motors != "off":
            log.info("motors off: %s", why)
        self._cancel_all(overridden=True, note=why)
        self.motors, self.standing = "off", False

    def enforce_estop(self) -> None:
        """Motors off if an E-Stop endpoint now stops the robot."""
        with self.lock:
            if self.estop.stopped() and self.motors != "off":
                self._motors_off("E-Stop")

    # -- commands --------------------------------------------------------------------------------
    def command(self, request: Any) -> tuple[str, int]:
        """Accept or refuse a ``RobotCommandRequest`` (lease already accepted):
        ``(RobotCommandResponse status name, command id or 0)``."""
        parsed = cmd.parse_command(request.command)
        if isinstance(parsed, str):
            return parsed, 0
        with self.lock:
            if self.motors != "on":
                return "STATUS_NOT_POWERED_ON", 0
            if parsed.end_ns:
                if not self._timesync_ok(request.clock_identifier):
                    return "STATUS_NO_TIMESYNC", 0
                if parsed.end_ns <= self.clock.now_ns():
                    return "STATUS_EXPIRED", 0
            record = cmd.initial_record(self._new_id(), parsed)
            with self._records_lock:
                self._records[record.command_id] = record
            self._start(record)
            self._wake.notify_all()
            return "STATUS_OK", record.command_id

    def _timesync_ok(self, clock_identifier: str) -> bool:
        return self.timesync_ok is None or self.timesync_ok(clock_identifier)

    def feedback(self, command_id: int, response: Any) -> bool:
        """Fill a ``RobotCommandFeedbackResponse``; False if the id is unknown."""
        with self._records_lock:
            record = self._records.get(command_id)
            if record is None:
                return False
            cmd.fill_feedback(record, response)
            return True

    def _new_id(self) -> int:
        command_id, self._next_id = self._next_id, self._next_id + 1
        return command_id

    def _override(self, part: str, record: cmd.Record) -> None:
        """``record`` replaces the part's previous command (a stop replaces all)."""
        parts = ("mobility", "arm", "gripper", "full_body") if part == "full_body" else (part,)
        for name in parts:
            old = self._records.get(self._active.get(name, -1))
            if old is not None and old is not record:
                self._end_job_of(
                    old, status=self._bc.RobotCommandFeedbackStatus.STATUS_COMMAND_OVERRIDDEN
                )
        if part == "full_body":
            self._active.clear()
        else:
            self._active.pop("full_body", None)
        self._active[part] = record.command_id

    def _start(self, record: cmd.Record) -> None:
        request = record.request
        self._override(request.part, record)
        if request.kind == "stop":
            return
        if request.kind == "stand":
            duration = 0.0 if self.standing else STAND_UP_S
            self.standing = True
            self._queue(motions.Job(record, None, duration))
            return
        planned = motions.plan(
            record,
            sim=self.env.sim,
            config=self.config,
            speed_scale=self.speed_scale,
            now_ns=self.clock.now_ns(),
        )
        if isinstance(planned, motions.Job):
            self._queue(planned)
            return
        self._finish(record, ok=planned.ok, note=planned.note, holding=planned.holding)
        if planned.outcome is not None:
            self._count_motion(planned.outcome, planned.primitive)

    def _finish(self, record: cmd.Record, **outcome: Any) -> None:
        """:func:`commands.finish` under the records' lock (what feedback reads)."""
        with self._records_lock:
            cmd.finish(record, **outcome)

    def _queue(self, job: motions.Job) -> None:
        self._jobs.append(job)

    # -- ending commands ---------------------------------------------------------------------------
    def _end_job_of(self, record: cmd.Record, *, status: int, note: str = "") -> None:
        """End ``record``'s command with feedback ``status``; its motion stops where it is."""
        if record.status != self._bc.RobotCommandFeedbackStatus.STATUS_PROCESSING:
            return
        jobs = [j for j in (self._job, *self._jobs) if j is not None and j.record is record]
        moving = [j for j in jobs if not j.done and j.move is not None and j.move.done > 0]
        outcomes = [(self._stop_job(j), j.primitive) for j in moving]
        for job in jobs:
            job.done = True  # one that never started moved nothing
        with self._records_lock:  # the new status and where the motion stopped, together
            record.status, record.note = status, note or record.note
            if moving:
                cmd.cut_short(record)
        for outcome, primitive in outcomes:
            self._count_motion(outcome, primitive, stopped=True)
        self._jobs = collections.deque(j for j in self._jobs if not j.done)

    def _stop_job(self, job: motions.Job) -> Outcome:
        """Stop ``job``'s motion where it is and let the world settle."""
        outcome = job.move.stop()
        self.env.sim.settle()
        self.world_version += 1
        return outcome

    def _cancel_all(self, *, overridden: bool, note: str) -> None:
        status = self._bc.RobotCommandFeedbackStatus.STATUS_COMMAND_OVERRIDDEN
        for command_id in list(self._active.values()):
            record = self._records.get(command_id)
            if record is not None:
                self._end_job_of(record, status=status, note=note)
        for job in list(self._jobs):
            self._end_job_of(job.record, status=status, note=note)
        self._jobs.clear()

    def _count_motion(
        self, outcome: Outcome, primitive: Primitive | None, *, stopped: bool = False
    ) -> None:
        """One episode step for a motion command that moved (or tried to)."""
        if stopped and not outcome.noop:
            outcome = Outcome(noop=False, reason=None, grasped=outcome.grasped)
        _, _, terminated, truncated, info = self.env.after_motion(outcome, primitive=primitive)
        status = self._status(info, terminated=terminated, truncated=truncated)
        if stopped:
            status.noop_reason = "stopped before its goal"
        self._publish(status)

    # -- the world thread ------------------------------------------------------------------
    def _world(self) -> None:
        while not self._stopping.is_set():
            with self.lock:
                self._tick()
                job = self._job
                if job is None and self._jobs:
                    job = self._job = self._jobs.popleft()
                    job.started = time.monotonic()
                if job is None:
                    self._wake.wait(TICK_S)
                    continue
                pause = 0.0 if job.done else self._step_job(job)
                if job.done:
                    self._job = None
                    continue
            if pause > 0:
                time.sleep(min(pause, TICK_S))

    def _step_job(self, job: motions.Job) -> float:
        """Run what of ``job`` is due now; returns how long to wait for the next part, s."""
        elapsed = time.monotonic() - job.started
        move = job.move
        if move is not None and move.remaining:
            if elapsed >= job.duration_s:
                due = move.n
            else:
                due = math.ceil(move.n * elapsed / job.duration_s)
            todo = min(max(due - move.done, 0), CHUNK_STEPS)
            if todo:
                move.advance(todo)
                self.world_version += 1
                return 0.0
            return job.started + job.duration_s * (move.done + 1) / move.n - time.monotonic()
        if elapsed < job.duration_s:
            return job.started + job.duration_s - time.monotonic()
        job.done = True
        record = job.record
        if move is None:  # stand, or a body goal blocked at once
            self._finish(record, ok=True, blocked=job.blocked)
            if job.blocked:
                self._count_motion(
                    Outcome(noop=True, reason="body blocked by an obstacle"), job.primitive
                )
            return 0.0
        outcome = move.finish()
        self.env.sim.settle()
        self.world_version += 1
        if job.blocked:
            outcome = Outcome(noop=True, reason="body blocked by an obstacle: stopped short")
        self._finish(record, ok=True, holding=self.env.sim.holding, blocked=job.blocked)
        self._count_motion(outcome, job.primitive)
        return 0.0

    def _tick(self) -> None:
        """Power-on completion, E-Stop, lease staleness and command end times."""
        now = time.monotonic()
        if self.motors == "powering_on" and now >= self._power_ready_at:
            self.motors = "on"
        if self.estop.stopped() and self.motors != "off":
            self._motors_off("E-Stop")
        if self.leases.poll_stale():
            self._cancel_all(overridden=True, note="the body lease went stale (no keep-alive)")
            log.warning("the body lease went stale: the robot stops")
        robot_now = self.clock.now_ns()
        timed_out = self._bc.RobotCommandFeedbackStatus.STATUS_COMMAND_TIMED_OUT
        for command_id in list(self._active.values()):
            record = self._records.get(command_id)
            if record is not None and record.request.end_ns and robot_now > record.request.end_ns:
                self._end_job_of(record, status=timed_out, note="its end time passed")

    # -- state and camera ------------------------------------------------------------------
    def hand_pose(self) -> tuple[tuple[float, float, float], tuple[float, float, float, float]]:
        """``body_T_hand``: the arm's goal position (within the IK tolerance of the tip)."""
        tip = self.env.sim.robot.tip_target
        return (float(tip[0]), float(tip[1]), float(tip[2])), motions.HAND_ROTATION

    def body_pose(self) -> tuple[float, float, float, float]:
        """``(x, y, z, yaw)`` of the body in odom (the simulator's world)."""
        pose = self.env.sim.base_pose()
        return pose.x, pose.y, BODY_HEIGHT_M, pose.yaw

    def render(self) -> np.ndarray:
        """The body camera now: (H, W, 3) uint8 RGB (cached while the world is unchanged)."""
        with self.lock:
            if self._stopping.is_set():
                raise RuntimeError("the emulated robot is shutting down")
            cached = getattr(self, "_frame", None)
            if cached is not None and cached[0] == self.world_version:
                return cached[1]
            frame = self.env.sim.render_body()
            self._frame = (self.world_version, frame)
            return frame

    def close(self) -> None:
        """Stop the world thread, then the simulator (never while something uses it)."""
        self._stopping.set()
        with self.lock:
            self._wake.notify_all()
        self._thread.join(timeout=10.0)
        if self._thread.is_alive():
            log.warning("the world thread did not stop: the simulator is left open")
            return
        with self.lock:
            self.env.close()
