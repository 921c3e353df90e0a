"""The emulated robot as the SDK's clients see it: one emulator in this process, served
over gRPC/TLS on loopback, and ``bosdyn-client`` objects talking to it.

Checks what each client sends and checks in return: the token guard and the CA,
the directory, time sync against a robot clock 3.5 s ahead, commands refused as a
robot refuses them, the SDK's own E-Stop endpoint and keep-alive, images in each
format, and the executor's primitives moving the world exactly as the simulator's
primitives do.
"""

from __future__ import annotations

import io
import math
import time

import bosdyn.client
import numpy as np
import pytest
from bosdyn.api import image_pb2
from bosdyn.client import exceptions, robot_command
from bosdyn.client.estop import EstopClient, EstopEndpoint, EstopKeepAlive
from bosdyn.client.image import ImageClient, build_image_request
from bosdyn.client.robot_command import RobotCommandBuilder, RobotCommandClient
from PIL import Image as PilImage
from spot_emulator_support import free_port

from remobot_ros.errors import ConfigError
from remobot_ros.primitives import Primitive
from remobot_ros.spot import Credentials, SpotConfig
from remobot_ros.spot.executor import SpotExecutor
from sim_bridge.config import SimConfig
from sim_bridge.env import make_env
from sim_bridge.spot_emulator import EmulatorConfig
from sim_bridge.spot_emulator.robot import EmulatedSpot
from sim_bridge.spot_emulator.server import EmulatorServer
from sim_bridge.spot_emulator.services import SERVICES
from sim_bridge.spot_emulator.tls import ensure_identity

LOGIN = Credentials("operator", "pw-sdk-tests", source="test")
SKEW_S = 3.5


@pytest.fixture(scope="module")
def emulator(tmp_path_factory):
    folder = tmp_path_factory.mktemp("emulator")
    config = EmulatorConfig(port=free_port(), tls_dir=str(folder / "tls"), clock_skew_s=SKEW_S)
    robot = EmulatedSpot(config)
    server = EmulatorServer(robot, credentials=LOGIN).start()
    yield server
    server.stop()
    robot.close()


def _robot(server, *, ca=None, login=True):
    sdk = bosdyn.client.create_standard_sdk(
        "sdk_test", cert_resource_glob=str(ca or server.identity.ca_file)
    )
    robot = sdk.create_robot("127.0.0.1")
    robot.update_secure_channel_port(server.port)
    if login:
        robot.authenticate(LOGIN.username, LOGIN.password, timeout=5)
    return robot


@pytest.fixture
def client(emulator):
    robot = _robot(emulator)
    yield robot
    robot.time_sync.stop()  # its thread would call the closed channel a minute later
    robot.shutdown()


def _executor(server, **overrides) -> SpotExecutor:
    config = SpotConfig(
        hostname="127.0.0.1", port=server.port, ca_file=str(server.identity.ca_file), **overrides
    )
    return SpotExecutor(config, credentials=LOGIN)


def test_calls_need_a_token_and_the_robots_ca(emulator, tmp_path):
    anonymous = _robot(emulator, login=False)
    assert anonymous.get_id().serial_number == emulator.robot.config.serial_number  # open
    with pytest.raises(exceptions.UnauthenticatedError):
        anonymous.list_services()
    robot = _robot(emulator)
    assert [s.name for s in robot.list_services()] == [name for name, *_ in SERVICES]
    stranger = _robot(emulator, ca=ensure_identity(tmp_path / "other").ca_file, login=False)
    with pytest.raises(exceptions.RpcError):
        stranger.authenticate(LOGIN.username, LOGIN.password, timeout=3)


def test_time_sync_finds_the_robots_clock_and_images_are_stamped_on_it(client):
    client.time_sync.wait_for_sync(timeout_sec=5)
    skew = client.time_sync.endpoint.clock_skew.ToNanoseconds() / 1e9
    assert skew == pytest.approx(SKEW_S, abs=0.05)
    (response,) = client.ensure_client(ImageClient.default_service_name).get_image_from_sources(
        ["hand_color_image"]
    )
    acquired = response.shot.acquisition_time.ToNanoseconds() / 1e9
    assert acquired - time.time() == pytest.approx(SKEW_S, abs=0.5)  # robot clock
    local = client.time_sync.get_robot_time_converter().local_seconds_from_robot_timestamp(
        response.shot.acquisition_time
    )
    assert local == pytest.approx(time.time(), abs=0.5)


def test_images_in_each_format_and_an_unknown_source(client):
    images = client.ensure_client(ImageClient.default_service_name)
    (source,) = images.list_image_sources()
    assert (source.name, source.cols, source.rows) == ("hand_color_image", 640, 480)
    raw, grey, jpeg, half = images.get_image(
        [
            build_image_request("hand_color_image", image_format=image_pb2.Image.FORMAT_RAW),
            build_image_request(
                "hand_color_image",
                image_format=image_pb2.Image.FORMAT_RAW,
                pixel_format=image_pb2.Image.PIXEL_FORMAT_GREYSCALE_U8,
            ),
            build_image_request("hand_color_image", quality_percent=100),
            build_image_request("hand_color_image", resize_ratio=0.5),
        ]
    )
    rgb = np.frombuffer(raw.shot.image.data, np.uint8).reshape(480, 640, 3)
    assert rgb.std() > 5
    assert len(grey.shot.image.data) == 480 * 640
    decoded = np.asarray(PilImage.open(io.BytesIO(jpeg.shot.image.data)).convert("RGB"))
    assert np.abs(decoded.astype(int) - rgb).mean() < 3.0  # quality 100: near the RAW frame
    assert (half.shot.image.cols, half.shot.image.rows) == (320, 240)
    from bosdyn.client.image import UnknownImageSourceError

    with pytest.raises(UnknownImageSourceError):
        images.get_image_from_sources(["frontleft_fisheye_image"])


def test_the_executors_primitives_move_the_world_as_the_simulator_does(emulator):
    """The executor's commands (odom goals, body-frame hand goals, claw) against the
    simulator stepping the same primitives from the same episode start."""
    emulator.robot.reset(0)
    reference = make_env("table_uncover", config=SimConfig(render_observations=False))
    reference.reset(seed=0)
    ex = _executor(emulator)
    try:
        for name in ("body_forward", "body_turn_left", "body_left", "arm_down", "arm_forward",
                     "grasp", "release", "arm_up", "body_backward"):  # fmt: skip
            result = ex.execute(Primitive[name.upper()])
            assert result.ok, (name, result.detail)
            reference.step(name)
            sim, ref = emulator.robot.env.sim, reference.sim
            got, want = sim.base_pose(), ref.base_pose()
            assert (got.x, got.y, got.yaw) == pytest.approx((want.x, want.y, want.yaw), abs=1e-9)
            np.testing.assert_array_equal(sim.robot.tip_target, ref.robot.tip_target)
            assert sim.robot.fingers == ref.robot.fingers
        assert emulator.robot.env.step_count == reference.step_count
        assert emulator.robot.env.stages == reference.stages
    finally:
        ex.close()
        reference.close()


def test_feedback_answers_while_the_world_holds_the_robot(emulator, client):
    """A feedback call reads the command records only, so it answers while the world
    thread holds the robot's lock (physics and renders do: near the cloth on a loaded
    machine long enough that the executor's 5 s feedback call timed out mid-motion)."""
    from bosdyn.api import robot_command_pb2

    robot = emulator.robot
    robot.reset(0)
    ex = _executor(emulator)
    try:
        assert ex.execute(Primitive.BODY_BACKWARD).ok  # powered on and standing
    finally:
        ex.close()
    stand = RobotCommandBuilder.synchro_stand_command()
    status, command_id = robot.command(robot_command_pb2.RobotCommandRequest(command=stand))
    assert status == "STATUS_OK", status
    commands = client.ensure_client(RobotCommandClient.default_service_name)
    with robot.lock:  # the world, busy for as long as this block runs
        answer = commands.robot_command_feedback(command_id, timeout=3)
        mobility = answer.feedback.synchronized_feedback.mobility_command_feedback
        assert mobility.HasField("stand_feedback")
        with pytest.raises(exceptions.InvalidRequestError, match="unknown robot command id"):
            commands.robot_command_feedback(command_id + 1000, timeout=3)


def test_commands_are_refused_as_a_robot_refuses_them(emulator, client):
    from bosdyn.client.lease import LeaseClient, LeaseKeepAlive

    emulator.robot.operate("estop")  # motors off
    emulator.robot.operate("release")
    lease_client = client.ensure_client(LeaseClient.default_service_name)
    lease_client.take(timeout=5)
    commander = client.ensure_client(RobotCommandClient.default_service_name)
    client.time_sync.wait_for_sync(timeout_sec=5)
    with LeaseKeepAlive(lease_client, return_at_exit=True):
        with pytest.raises(robot_command.NotPoweredOnError):
            commander.robot_command(RobotCommandBuilder.synchro_stand_command(), timeout=5)
        client.power_on(timeout_sec=10)
        with pytest.raises(robot_command.UnsupportedError):
            commander.robot_command(RobotCommandBuilder.synchro_velocity_command(0.2, 0, 0))
        far = RobotCommandBuilder.synchro_se2_trajectory_point_command(0, 0, 0, "gpe")
        with pytest.raises(robot_command.UnknownFrameError):
            commander.robot_command(far, end_time_secs=time.time() + 5)
        goal = RobotCommandBuilder.synchro_se2_trajectory_point_command(0, 0, 0, "odom")
        with pytest.raises(robot_command.ExpiredError):
            commander.robot_command(goal, end_time_secs=time.time() - 1)
        with pytest.raises(exceptions.InvalidRequestError):
            commander.robot_command_feedback(987654, timeout=5)


def test_the_sdks_estop_endpoint_holds_and_releases_the_robot(emulator, client):
    emulator.robot.operate("estop")  # motors off: a new E-Stop configuration may be set
    emulator.robot.operate("release")
    estop_client = client.ensure_client(EstopClient.default_service_name)
    endpoint = EstopEndpoint(estop_client, "test_estop", estop_timeout=9.0)
    endpoint.force_simple_setup()
    assert client.is_estopped()  # registered, not yet checked in
    keepalive = EstopKeepAlive(endpoint)
    try:
        deadline = time.monotonic() + 5
        while client.is_estopped() and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not client.is_estopped()  # released by its keep-alive
        keepalive.stop()  # this endpoint presses its E-Stop
        assert client.is_estopped()
        assert emulator.robot.motors == "off"
        names = [s.name for s in client.ensure_client("robot-state").get_robot_state().estop_states]
        assert names == ["emulated_operator", "test_estop"]
    finally:
        keepalive.shutdown()
        empty = estop_client.get_config()
        del empty.endpoints[:]
        estop_client.set_config(empty, estop_client.get_config().unique_id)  # only the operator
    assert not client.is_estopped()


def test_operator_messages_are_validated(emulator):
    with pytest.raises(ConfigError, match=r"unknown operator command 'fly'.*estop"):
        emulator.robot.operate("fly")
    with pytest.raises(ConfigError, match="camera_fault 'STATUS_OK'"):
        emulator.robot.operate("camera_fault STATUS_OK")
    with pytest.raises(ConfigError, match=r"speed '2': expected a fraction in \(0, 1\]"):
        emulator.robot.operate("speed 2")
    assert "took the body lease" in emulator.robot.operate("take_lease")
    assert "STATUS_OK" in emulator.robot.operate("return_lease")
    assert math.isfinite(emulator.robot.speed_scale)
