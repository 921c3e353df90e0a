"""Shared parts of the tests that run the Spot emulator as a process and talk to it.

* :class:`EmulatorProcess`: ``spot_emulator`` on the ``dds`` backend (loopback, the
  suite's domain), its own port, TLS folder and login file; started, waited for,
  killed and restarted; its output kept in a file.
* :class:`Operator`: a DDS node of the test that sends ``spot_emulator/operator`` and
  ``remobot/reset`` messages and collects ``remobot/episode`` statuses.
* :func:`sdk_robot`: a second SDK client (another program on the robot's network).

The login's password is :data:`SECRET`; tests assert it appears in no output.
"""

from __future__ import annotations

import logging
import os
import signal
import socket
import ssl
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from ros2_cli import stop

USER = "operator"
SECRET = "emu-pw-1f9c7e2a-never-logged"
READY_LINE = "spot_emulator ready"


def free_port() -> int:
    """A TCP port on loopback that nobody listens on now."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return int(sock.getsockname()[1])


def write_credentials(folder: Path, *, user: str = USER, password: str = SECRET) -> Path:
    path = folder / "login.txt"
    path.write_text(f"username: {user}\npassword: {password}\n")
    path.chmod(0o600)
    return path


def start_node(module: str, args: list[str], env: dict[str, str], log: Path) -> subprocess.Popen:
    """A node as a process on the dds backend at ``--log-level debug``, output to ``log``."""
    with log.open("wb") as out:
        return subprocess.Popen(
            [sys.executable, "-m", module, "--middleware", "dds", "--log-level", "debug", *args],
            env=env,
            stdout=out,
            stderr=subprocess.STDOUT,
        )


def interrupt(procs: list[subprocess.Popen], *, timeout_s: float = 20.0) -> list[int]:
    """Ctrl-C to each process still running, then their exit codes (killed if stuck):
    ``ros2_cli.stop`` with the emulator's longer shutdown allowance."""
    return stop(procs, timeout_s=timeout_s)


class EmulatorProcess:
    """One ``spot_emulator`` process (restartable on the same port and TLS folder)."""

    def __init__(self, folder: Path, *, extra: tuple[str, ...] = ()) -> None:
        self.folder = folder
        self.port = free_port()
        self.tls_dir = folder / "tls"
        self.credentials = write_credentials(folder)
        self.extra = extra
        self.log_path = folder / "spot_emulator.log"
        self.proc: subprocess.Popen | None = None
        self.starts = 0

    @property
    def ca_file(self) -> Path:
        return self.tls_dir / "ca.crt"

    def start(self, *, timeout_s: float = 60.0) -> EmulatorProcess:
        self.starts += 1
        args = [
            sys.executable, "-m", "sim_bridge.spot_emulator.node", "--middleware", "dds",
            "--port", str(self.port), "--tls-dir", str(self.tls_dir),
            "--credentials-file", str(self.credentials), *self.extra,
        ]  # fmt: skip
        with self.log_path.open("ab") as out:
            out.write(f"--- start {self.starts}\n".encode())
            out.flush()
            self.proc = subprocess.Popen(args, stdout=out, stderr=subprocess.STDOUT)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if self.proc.poll() is not None:
                raise AssertionError(f"spot_emulator exited: {self.report()}")
            if self.log().count(READY_LINE) >= self.starts and self._tls_answers():
                return self
            time.sleep(0.1)
        raise AssertionError(f"spot_emulator not ready after {timeout_s} s: {self.log()[-3000:]}")

    def _tls_answers(self) -> bool:
        context = ssl.create_default_context(cafile=str(self.ca_file))
        context.check_hostname = False
        try:
            with (
                socket.create_connection(("127.0.0.1", self.port), timeout=1.0) as sock,
                context.wrap_socket(sock, server_hostname="api.spot.robot"),
            ):
                return True
        except OSError:
            return False

    def log(self) -> str:
        return self.log_path.read_text(errors="replace") if self.log_path.exists() else ""

    def report(self, *, chars: int = 6000) -> str:
        """The part of the log that explains an exit: from the first crash report
        (faulthandler's ``Fatal Python error``, or a ``Traceback``) when there is one,
        with the lines just before it; else the tail."""
        return crash_report(self.log(), chars=chars)

    def kill(self) -> None:
        """As a power cut: SIGKILL, nothing is cleaned up."""
        if self.proc is not None and self.proc.poll() is None:
            self.proc.send_signal(signal.SIGKILL)
            self.proc.wait(timeout=10)

    def stop(self) -> int:
        return interrupt([self.proc])[0] if self.proc is not None else 0

    def executor_config(self, **overrides: Any) -> Any:
        from remobot_ros.spot import SpotConfig

        return SpotConfig(
            hostname="127.0.0.1", port=self.port, ca_file=str(self.ca_file), **overrides
        )


class Operator:
    """The test's DDS node: operator messages and resets out, episode statuses in."""

    def __init__(self) -> None:
        from remobot_ros.episode import EpisodeStatus
        from remobot_ros.middleware import String
        from remobot_ros.middleware.dds import DdsContext
        from remobot_ros.qos import EPISODE_HISTORY_QOS
        from remobot_ros.topics import EMULATOR_OPERATOR_TOPIC, EPISODE_TOPIC, RESET_TOPIC

        self._string, self._status = String, EpisodeStatus
        self.ctx = DdsContext(node_name="test_operator", domain_id=int(os.environ["ROS_DOMAIN_ID"]))
        self.operator = self.ctx.create_publisher(EMULATOR_OPERATOR_TOPIC, "string")
        self.resetter = self.ctx.create_publisher(RESET_TOPIC, "string")
        self.statuses: list[Any] = []
        self.ctx.create_subscription(
            EPISODE_TOPIC, "string", self._on_status, qos=EPISODE_HISTORY_QOS
        )

    def _on_status(self, msg: Any) -> None:
        self.statuses.append(self._status.from_json(msg.data))

    def _send(self, publisher: Any, text: str, *, timeout_s: float = 20.0) -> None:
        deadline = time.monotonic() + timeout_s
        while publisher.get_subscription_count() == 0:
            assert time.monotonic() < deadline, "the emulator never subscribed"
            self.ctx.spin_once(0.05)
        publisher.publish(self._string(data=text))

    def send(self, text: str, *, settle_s: float = 0.3) -> None:
        """An operator action; returns once the emulator has had time to act on it."""
        self._send(self.operator, text)
        self.spin(settle_s)

    def reset(self, seed: int, *, timeout_s: float = 20.0) -> Any:
        """A new episode with ``seed``; returns its first status."""
        episodes = {s.episode for s in self.statuses}
        self._send(self.resetter, str(seed))
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            fresh = [s for s in self.statuses if s.episode not in episodes and s.step == 0]
            if fresh:
                return fresh[-1]
            self.ctx.spin_once(0.05)
        raise AssertionError("the emulator did not reset")

    def spin(self, seconds: float) -> None:
        deadline = time.monotonic() + seconds
        while time.monotonic() < deadline:
            self.ctx.spin_once(0.02)

    def close(self) -> None:
        self.ctx.shutdown()


def crash_report(log: str, *, chars: int = 6000) -> str:
    """``log`` cut to ``chars`` around its first crash report: faulthandler's dump puts
    the thread that crashed first, which a plain tail cuts off."""
    starts = [i for i in (log.find("Fatal Python error"), log.find("Traceback")) if i >= 0]
    if not starts:
        return log[-chars:]
    begin = max(0, min(starts) - 800)  # what the node logged just before
    return log[begin : begin + chars]


def sdk_robot(emulator: EmulatorProcess, *, name: str = "other_client") -> Any:
    """A logged-in SDK robot object of another client (its loggers kept at WARNING: the
    SDK prints requests, the password included, at DEBUG)."""
    import bosdyn.client

    logging.getLogger(name).setLevel(logging.WARNING)
    sdk = bosdyn.client.create_standard_sdk(name, cert_resource_glob=str(emulator.ca_file))
    robot = sdk.create_robot("127.0.0.1")
    robot.update_secure_channel_port(emulator.port)
    robot.authenticate(USER, SECRET, timeout=5)
    return robot


def body_pose(robot: Any) -> tuple[float, float, float]:
    """``(x, y, yaw)`` of the body in odom, read by an SDK client from the robot state."""
    from bosdyn.client.frame_helpers import get_a_tform_b
    from bosdyn.client.robot_state import RobotStateClient

    state = robot.ensure_client(RobotStateClient.default_service_name).get_robot_state(timeout=5)
    pose = get_a_tform_b(state.kinematic_state.transforms_snapshot, "odom", "body")
    return pose.x, pose.y, pose.rot.to_yaw()
