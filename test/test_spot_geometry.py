"""Spot goal geometry against brute-force homogeneous matrices (REP 103 frames)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from remobot_ros.errors import ConfigError
from remobot_ros.primitives import Primitive, StepSizes
from remobot_ros.spot.geometry import (
    Pose2,
    Pose3,
    arm_goal,
    body_goal,
    compose,
    compose2,
    heading,
    inverse,
    rotate,
    wrap_angle,
    yaw_quat,
)

RNG_SEED = 20261213


def random_quat(rng: np.random.Generator) -> tuple[float, float, float, float]:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    return tuple(float(v) for v in q)


def random_pose(rng: np.random.Generator, *, tilt: float = math.pi) -> Pose3:
    """A pose with any yaw and roll/pitch up to ``tilt`` rad."""
    roll, pitch = rng.uniform(-tilt, tilt, size=2)
    yaw = rng.uniform(-math.pi, math.pi)
    matrix = rot_z(yaw) @ rot_y(pitch) @ rot_x(roll)
    return Pose3(tuple(float(v) for v in rng.uniform(-5, 5, size=3)), matrix_to_quat(matrix))


def rot_x(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def quat_to_matrix(q) -> np.ndarray:
    """Reference conversion, written out from the unit-quaternion rotation formula."""
    w, x, y, z = q
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def matrix_to_quat(m: np.ndarray) -> tuple[float, float, float, float]:
    """Via the eigenvector of the 4x4 K matrix (Bar-Itzhack), a method unlike the code's."""
    k = (
        np.array(
            [
                [
                    m[0, 0] - m[1, 1] - m[2, 2],
                    m[1, 0] + m[0, 1],
                    m[2, 0] + m[0, 2],
                    m[2, 1] - m[1, 2],
                ],
                [
                    m[1, 0] + m[0, 1],
                    m[1, 1] - m[0, 0] - m[2, 2],
                    m[2, 1] + m[1, 2],
                    m[0, 2] - m[2, 0],
                ],
                [
                    m[2, 0] + m[0, 2],
                    m[2, 1] + m[1, 2],
                    m[2, 2] - m[0, 0] - m[1, 1],
                    m[1, 0] - m[0, 1],
                ],
                [
                    m[2, 1] - m[1, 2],
                    m[0, 2] - m[2, 0],
                    m[1, 0] - m[0, 1],
                    m[0, 0] + m[1, 1] + m[2, 2],
                ],
            ]
        )
        / 3.0
    )
    values, vectors = np.linalg.eigh(k)
    x, y, z, w = vectors[:, np.argmax(values)]
    return (float(w), float(x), float(y), float(z))


def homogeneous(pose: Pose3) -> np.ndarray:
    t = np.eye(4)
    t[:3, :3] = quat_to_matrix(pose.rotation)
    t[:3, 3] = pose.position
    return t


def se2_matrix(p: Pose2) -> np.ndarray:
    c, s = math.cos(p.yaw), math.sin(p.yaw)
    return np.array([[c, -s, p.x], [s, c, p.y], [0, 0, 1]])


def assert_pose_matrix(pose: Pose3, expected: np.ndarray) -> None:
    np.testing.assert_allclose(homogeneous(pose), expected, atol=1e-9)


def test_reference_conversions_agree():
    rng = np.random.default_rng(RNG_SEED)
    for _ in range(50):
        q = random_quat(rng)
        back = matrix_to_quat(quat_to_matrix(q))
        assert abs(abs(np.dot(q, back)) - 1.0) < 1e-9  # same rotation up to sign


def test_rotate_matches_matrix():
    rng = np.random.default_rng(RNG_SEED + 1)
    for _ in range(100):
        q = random_quat(rng)
        v = rng.normal(size=3)
        np.testing.assert_allclose(rotate(q, tuple(v)), quat_to_matrix(q) @ v, atol=1e-12)


def test_compose_and_inverse_match_homogeneous_matrices():
    rng = np.random.default_rng(RNG_SEED + 2)
    for _ in range(100):
        a, b = random_pose(rng), random_pose(rng)
        assert_pose_matrix(compose(a, b), homogeneous(a) @ homogeneous(b))
        assert_pose_matrix(inverse(a), np.linalg.inv(homogeneous(a)))


def test_heading_is_the_yaw_of_the_projected_x_axis():
    rng = np.random.default_rng(RNG_SEED + 3)
    for _ in range(100):
        pose = random_pose(rng, tilt=1.2)
        x_axis = quat_to_matrix(pose.rotation)[:, 0]
        assert heading(pose) == pytest.approx(math.atan2(x_axis[1], x_axis[0]), abs=1e-12)
    # REP 103: positive yaw turns left (x towards y)
    assert heading(Pose3((0, 0, 0), yaw_quat(0.5))) == pytest.approx(0.5)


def test_compose2_matches_se2_matrices_and_wraps():
    rng = np.random.default_rng(RNG_SEED + 4)
    for _ in range(100):
        a = Pose2(*rng.uniform(-5, 5, size=2), rng.uniform(-math.pi, math.pi))
        b = Pose2(*rng.uniform(-1, 1, size=2), rng.uniform(-math.pi, math.pi))
        c = compose2(a, b)
        np.testing.assert_allclose(se2_matrix(c), se2_matrix(a) @ se2_matrix(b), atol=1e-12)
        assert -math.pi < c.yaw <= math.pi
    assert wrap_angle(math.pi) == math.pi
    assert wrap_angle(-math.pi) == math.pi
    assert wrap_angle(3 * math.pi / 2) == pytest.approx(-math.pi / 2)


@pytest.mark.parametrize("primitive", [p for p in Primitive if p.is_body])
def test_body_goal_is_the_flat_pose_composed_with_the_step(primitive):
    rng = np.random.default_rng(RNG_SEED + 5 + primitive.value)
    steps = StepSizes(body_translation_m=0.1, body_yaw_deg=10.0)
    dx, dy, dyaw = steps.body_delta(primitive)
    for _ in range(50):
        odom_t_body = random_pose(rng, tilt=0.3)  # a standing body pitches and rolls a little
        goal = body_goal(odom_t_body, (dx, dy, dyaw))
        # brute force: the goal's position is the body origin plus the step along the
        # horizontal projections of the body's x and y axes
        r = quat_to_matrix(odom_t_body.rotation)
        yaw = math.atan2(r[1, 0], r[0, 0])
        fwd = np.array([math.cos(yaw), math.sin(yaw)])
        left = np.array([-math.sin(yaw), math.cos(yaw)])
        expected = np.array(odom_t_body.position[:2]) + dx * fwd + dy * left
        np.testing.assert_allclose((goal.x, goal.y), expected, atol=1e-9)
        assert wrap_angle(goal.yaw - (yaw + dyaw)) == pytest.approx(0.0, abs=1e-9)
        step = math.hypot(goal.x - odom_t_body.position[0], goal.y - odom_t_body.position[1])
        assert step == pytest.approx(math.hypot(dx, dy), abs=1e-9)


def test_body_turn_left_is_positive_yaw_and_forward_is_body_x():
    steps = StepSizes()
    start = Pose3((1.0, 2.0, 0.5), yaw_quat(math.pi / 2))  # facing +y of odom
    fwd = body_goal(start, steps.body_delta(Primitive.BODY_FORWARD))
    assert (fwd.x, fwd.y) == pytest.approx((1.0, 2.1))
    left = body_goal(start, steps.body_delta(Primitive.BODY_LEFT))
    assert (left.x, left.y) == pytest.approx((0.9, 2.0))  # body +y is odom -x here
    turn = body_goal(start, steps.body_delta(Primitive.BODY_TURN_LEFT))
    assert turn.yaw == pytest.approx(math.pi / 2 + math.radians(10))


@pytest.mark.parametrize("primitive", [p for p in Primitive if p.is_arm])
def test_arm_goal_moves_the_hand_along_body_axes_keeping_orientation(primitive):
    rng = np.random.default_rng(RNG_SEED + 30 + primitive.value)
    delta = StepSizes().arm_delta(primitive)
    for _ in range(50):
        odom_t_body, body_t_hand = random_pose(rng, tilt=0.3), random_pose(rng)
        in_body = arm_goal(odom_t_body, body_t_hand, delta, root_frame="body")
        expected = homogeneous(body_t_hand)
        expected[:3, 3] += delta
        assert_pose_matrix(in_body, expected)
        in_odom = arm_goal(odom_t_body, body_t_hand, delta, root_frame="odom")
        assert_pose_matrix(in_odom, homogeneous(odom_t_body) @ expected)
        # seen from odom, the hand moved by the body-frame delta rotated into odom
        now = homogeneous(odom_t_body) @ homogeneous(body_t_hand)
        moved = homogeneous(in_odom)[:3, 3] - now[:3, 3]
        np.testing.assert_allclose(moved, quat_to_matrix(odom_t_body.rotation) @ delta, atol=1e-9)


def test_arm_goal_rejects_unknown_frame_and_pose_validates():
    pose = Pose3((0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="'vision'"):
        arm_goal(pose, pose, (0.0, 0.0, 0.05), root_frame="vision")
    with pytest.raises(ConfigError, match="unit quaternion"):
        Pose3((0.0, 0.0, 0.0), (2.0, 0.0, 0.0, 0.0))
    with pytest.raises(ConfigError, match="finite"):
        Pose3((math.nan, 0.0, 0.0))
