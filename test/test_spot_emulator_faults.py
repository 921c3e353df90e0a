"""Faults over the wire: the executor (real ``bosdyn-client``) against an emulated Spot.

One ``spot_emulator`` process (dds backend, loopback, TLS) serves the module's tests;
each test starts its own episode with ``remobot/reset`` and drives the executor in
this process, which talks gRPC/TLS to the emulator as to a robot. Faults are made
as on a robot: the emulated operator's E-Stop (``spot_emulator/operator``), another
SDK client taking the lease, the table in the way, a slow robot, a wrong password,
the image service's errors, and the emulator killed and started again (its own
process). Each behaves as docs/spot.md says; the password is in no log: not in the
emulator's output, not in anything logged here (captured at DEBUG).
"""

from __future__ import annotations

import logging
import math
import threading
import time

import pytest
from spot_emulator_support import (
    SECRET,
    USER,
    EmulatorProcess,
    Operator,
    body_pose,
    sdk_robot,
)

from remobot_ros.primitives import Primitive, StepSizes
from remobot_ros.spot import CameraError, ConnectionFailedError, Credentials
from remobot_ros.spot.executor import SpotExecutor

SEED = 0
LOGIN = Credentials(USER, SECRET, source="test")


@pytest.fixture(scope="module")
def emulator(tmp_path_factory):
    proc = EmulatorProcess(tmp_path_factory.mktemp("spot_emulator")).start()
    yield proc
    code = proc.stop()
    log = proc.log()
    assert SECRET not in log
    assert "Traceback" not in log, proc.report()
    assert code == 0, f"spot_emulator exit {code}: {proc.report()}"


@pytest.fixture(scope="module")
def operator(emulator):
    node = Operator()
    yield node
    node.close()


@pytest.fixture(scope="module")
def observer(emulator):
    robot = sdk_robot(emulator, name="test_observer")
    yield robot
    robot.shutdown()


@pytest.fixture(autouse=True)
def _no_password_in_logs(caplog, emulator):
    caplog.set_level(logging.DEBUG)
    yield
    assert SECRET not in caplog.text
    assert SECRET not in emulator.log()


@pytest.fixture
def fresh(operator):
    """A new episode at the module's seed, the robot at full speed and the camera fine."""
    operator.send("release", settle_s=0.0)
    operator.send("speed 1", settle_s=0.0)
    operator.send("camera_ok", settle_s=0.0)
    return operator.reset(SEED)


@pytest.fixture
def executor(emulator, fresh):
    made = []

    def make(**overrides):
        ex = SpotExecutor(emulator.executor_config(**overrides), credentials=LOGIN)
        made.append(ex)
        return ex

    yield make
    for ex in made:
        ex.close()


def _travelled(a, b) -> float:
    return math.hypot(b[0] - a[0], b[1] - a[1])


def test_a_wrong_password_is_refused_and_the_right_one_logs_in(emulator, executor, caplog):
    wrong = SpotExecutor(
        emulator.executor_config(), credentials=Credentials(USER, "not-" + SECRET, source="t")
    )
    with pytest.raises(ConnectionFailedError, match=f"refused the login of user '{USER}'") as err:
        wrong.prepare()
    assert "not-" not in str(err.value)
    wrong.close()
    assert f"refused a login of user '{USER}'" in emulator.log()
    good = executor()
    good.prepare()  # log in, time sync, lease, power on, stand, ready arm
    assert good.execute(Primitive.ARM_UP).ok


def test_estop_mid_step_stops_the_robot_and_a_release_lets_it_go_on(executor, operator, observer):
    ex = executor()
    ex.prepare()
    start = body_pose(observer)
    operator.send("speed 0.15")  # a 0.1 m step now takes over 2 s
    results = []
    stepping = threading.Thread(target=lambda: results.append(ex.execute(Primitive.BODY_FORWARD)))
    stepping.start()
    time.sleep(0.8)
    operator.send("estop", settle_s=0.0)
    stepping.join(timeout=20)
    (cut,) = results
    assert not cut.ok
    assert "body_forward cut short" in cut.detail
    assert "is E-Stopped" in cut.detail
    moved = _travelled(start, body_pose(observer))
    assert 0.0 < moved < 0.09  # stopped where the E-Stop caught it
    refused = ex.execute(Primitive.BODY_FORWARD)
    assert not refused.ok
    assert "is E-Stopped" in refused.detail
    assert _travelled(start, body_pose(observer)) == pytest.approx(moved, abs=1e-9)
    operator.send("release")
    operator.send("speed 1", settle_s=0.0)
    after = ex.execute(Primitive.BODY_FORWARD)  # powers on, stands, readies the arm, steps
    assert after.ok, after.detail
    assert _travelled(start, body_pose(observer)) == pytest.approx(moved + 0.1, abs=0.01)


def test_a_lease_taken_by_another_client_fails_the_next_step_until_it_is_returned(
    emulator, executor, observer
):
    from bosdyn.client.lease import LeaseClient

    ex = executor()
    assert ex.execute(Primitive.BODY_FORWARD).ok
    lease_client = observer.ensure_client(LeaseClient.default_service_name)
    taken = lease_client.take(timeout=5)
    lost = ex.execute(Primitive.BODY_FORWARD)
    assert not lost.ok
    assert "no longer holds the body lease" in lost.detail
    assert "STATUS_OLDER" in lost.detail
    assert "test_observer" in lost.detail  # who holds it now
    held = ex.execute(Primitive.BODY_FORWARD)
    assert not held.ok
    assert "held by another client" in held.detail
    lease_client.return_lease(taken, timeout=5)
    again = ex.execute(Primitive.BODY_FORWARD)
    assert again.ok, again.detail


def test_a_blocked_body_goal_fails_and_the_robot_stops_short(executor, observer, operator):
    # straight into the table, 1.7 m ahead; near the cloth the emulator's physics may be
    # slower than the commanded speed, so the timeout is generous
    steps = StepSizes(body_translation_m=2.0)
    ex = executor(steps=steps, body_max_speed_mps=1.0, body_timeout_s=20.0)
    start = body_pose(observer)
    before = len(operator.statuses)
    blocked = ex.execute(Primitive.BODY_FORWARD)
    assert not blocked.ok
    assert "the goal is blocked" in blocked.detail
    moved = _travelled(start, body_pose(observer))
    assert 0.5 < moved < 1.9  # walked up to the table, not through it
    operator.spin(0.5)
    assert any(s.noop and "blocked" in (s.noop_reason or "") for s in operator.statuses[before:])
    ex.close()
    back = executor().execute(Primitive.BODY_BACKWARD)  # the robot still takes commands
    assert back.ok, back.detail


def test_a_step_past_its_timeout_is_stopped(executor, operator, observer):
    ex = executor(body_timeout_s=1.0)  # 0.1 m at 0.3 m/s: its timeout is 1.67 s
    ex.prepare()
    operator.send("speed 0.1")  # the robot needs 3.3 s
    start = body_pose(observer)
    slow = ex.execute(Primitive.BODY_FORWARD)
    assert not slow.ok
    assert "body_forward not finished after 1.7 s" in slow.detail
    assert slow.detail.endswith("stopped")
    assert slow.duration_s < 3.0
    time.sleep(0.5)  # stopped: the robot goes no further
    moved = _travelled(start, body_pose(observer))
    assert 0.0 < moved < 0.09
    operator.send("speed 1")
    assert ex.execute(Primitive.BODY_FORWARD).ok


def test_image_service_errors_are_camera_errors_that_say_what_to_check(executor, operator):
    unknown = executor(image_source="no_such_camera")
    unknown.prepare()
    with pytest.raises(
        CameraError, match="'no_such_camera' answered STATUS_UNKNOWN_CAMERA: check "
    ):
        unknown.capture()
    unknown.close()
    ex = executor()
    ex.prepare()
    operator.send("camera_fault STATUS_IMAGE_DATA_ERROR")
    with pytest.raises(CameraError, match="answered STATUS_IMAGE_DATA_ERROR"):
        ex.capture()
    operator.send("camera_fault internal")
    with pytest.raises(CameraError, match="InternalServerError"):
        ex.capture()
    operator.send("camera_ok")
    asked_ns = time.time_ns()
    frame = ex.capture()
    answered_ns = time.time_ns()
    assert frame.rgb.shape == (480, 640, 3)
    assert frame.rgb.std() > 5
    # taken on the robot's clock between the request and its answer, converted to ours
    # (time sync's estimate is good to half a round trip: far less than the margin)
    margin_ns = 0.25e9
    assert asked_ns - margin_ns <= frame.stamp_ns <= answered_ns + margin_ns, (
        f"stamp {frame.stamp_ns} not within [{asked_ns}, {answered_ns}] +- {margin_ns:.0f} ns"
    )


def test_an_emulator_killed_and_started_again_is_logged_into_again(tmp_path, caplog):
    emulator = EmulatorProcess(tmp_path).start()
    ex = SpotExecutor(emulator.executor_config(), credentials=LOGIN)
    try:
        assert ex.execute(Primitive.BODY_FORWARD).ok
        emulator.kill()
        down = ex.execute(Primitive.BODY_FORWARD)
        assert not down.ok
        assert "cannot talk to robot 127.0.0.1" in down.detail
        emulator.start()  # the same port, CA and token key: the same robot, rebooted
        back = ex.execute(Primitive.BODY_FORWARD)  # logs in, syncs, new lease, power on
        assert back.ok, back.detail
        assert "starting over with the next command" in caplog.text
    finally:
        ex.close()
        emulator.stop()
    assert SECRET not in emulator.log()
    assert SECRET not in caplog.text
