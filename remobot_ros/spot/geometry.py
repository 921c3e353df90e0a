"""Rigid transforms for the executor's goals, in plain Python (no SDK, no numpy needed).

Conventions follow REP 103 and the Boston Dynamics frame tree: x forward, y left,
z up, positive yaw turns left; quaternions are ``(w, x, y, z)``. ``a_T_b`` is the
pose of frame ``b`` in frame ``a``; :func:`compose` gives ``a_T_c = a_T_b * b_T_c``.

:func:`body_goal` and :func:`arm_goal` are the only robot-specific functions: the
target of a body step (SE(2) in odom) and of an arm step (SE(3) in odom or body).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from remobot_ros.errors import ConfigError

Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]


@dataclass(frozen=True)
class Pose2:
    """An SE(2) pose: position (m) and heading ``yaw`` (rad, in (-pi, pi])."""

    x: float
    y: float
    yaw: float


@dataclass(frozen=True)
class Pose3:
    """An SE(3) pose: ``position`` (m) and unit quaternion ``rotation`` (w, x, y, z)."""

    position: Vec3
    rotation: Quat = (1.0, 0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        values = (*self.position, *self.rotation)
        if len(self.position) != 3 or len(self.rotation) != 4:
            raise ConfigError(f"Pose3 needs 3 position and 4 quaternion values, got {self!r}")
        if not all(math.isfinite(v) for v in values):
            raise ConfigError(f"Pose3 values must be finite, got {self!r}")
        norm = math.sqrt(sum(q * q for q in self.rotation))
        if abs(norm - 1.0) > 1e-3:
            raise ConfigError(f"Pose3 rotation must be a unit quaternion, got norm {norm:.6f}")


def wrap_angle(angle: float) -> float:
    """``angle`` (rad) wrapped into (-pi, pi]."""
    wrapped = math.remainder(angle, math.tau)
    return math.pi if wrapped == -math.pi else wrapped


def quat_multiply(a: Quat, b: Quat) -> Quat:
    """Hamilton product ``a * b`` (rotation ``b`` first, then ``a``)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return (
        aw * bw - ax * bx - ay * by - az * bz,
        aw * bx + ax * bw + ay * bz - az * by,
        aw * by - ax * bz + ay * bw + az * bx,
        aw * bz + ax * by - ay * bx + az * bw,
    )


def quat_conjugate(q: Quat) -> Quat:
    return (q[0], -q[1], -q[2], -q[3])


def quat_normalize(q: Quat) -> Quat:
    norm = math.sqrt(sum(v * v for v in q))
    if norm == 0:
        raise ConfigError("a zero quaternion is not a rotation")
    return (q[0] / norm, q[1] / norm, q[2] / norm, q[3] / norm)


def rotate(q: Quat, v: Vec3) -> Vec3:
    """The vector ``v`` rotated by the unit quaternion ``q``."""
    _, x, y, z = quat_multiply(quat_multiply(q, (0.0, *v)), quat_conjugate(q))
    return (x, y, z)


def yaw_quat(yaw: float) -> Quat:
    """The rotation by ``yaw`` (rad) about +z."""
    return (math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2))


def compose(a_t_b: Pose3, b_t_c: Pose3) -> Pose3:
    """``a_T_c = a_T_b * b_T_c``."""
    moved = rotate(a_t_b.rotation, b_t_c.position)
    position = tuple(p + m for p, m in zip(a_t_b.position, moved, strict=True))
    rotation = quat_normalize(quat_multiply(a_t_b.rotation, b_t_c.rotation))
    return Pose3(position, rotation)  # type: ignore[arg-type]


def inverse(a_t_b: Pose3) -> Pose3:
    """``b_T_a``."""
    conj = quat_conjugate(a_t_b.rotation)
    back = rotate(conj, a_t_b.position)
    return Pose3((-back[0], -back[1], -back[2]), conj)


def heading(pose: Pose3) -> float:
    """Yaw (rad) of the pose's x axis projected onto the horizontal plane."""
    fx, fy, _ = rotate(pose.rotation, (1.0, 0.0, 0.0))
    return math.atan2(fy, fx)


def planar(pose: Pose3) -> Pose2:
    """The SE(2) pose under ``pose``: its x, y and :func:`heading`."""
    return Pose2(pose.position[0], pose.position[1], heading(pose))


def compose2(a_t_b: Pose2, b_t_c: Pose2) -> Pose2:
    """``a_T_c = a_T_b * b_T_c`` in SE(2)."""
    c, s = math.cos(a_t_b.yaw), math.sin(a_t_b.yaw)
    return Pose2(
        a_t_b.x + c * b_t_c.x - s * b_t_c.y,
        a_t_b.y + s * b_t_c.x + c * b_t_c.y,
        wrap_angle(a_t_b.yaw + b_t_c.yaw),
    )


def body_goal(odom_t_body: Pose3, delta: tuple[float, float, float]) -> Pose2:
    """Target of a body step in odom: the current planar pose composed with the step.

    Args:
        odom_t_body: the body pose in odom now.
        delta: ``(dx, dy, dyaw)`` in the (gravity-aligned) body frame, m, m, rad
            (:meth:`StepSizes.body_delta`).
    """
    dx, dy, dyaw = delta
    return compose2(planar(odom_t_body), Pose2(dx, dy, dyaw))


def arm_goal(
    odom_t_body: Pose3, body_t_hand: Pose3, delta: Vec3, *, root_frame: str = "odom"
) -> Pose3:
    """Target hand pose of an arm step: the hand moved by ``delta`` along the body axes.

    The hand keeps its orientation. The target is expressed in ``root_frame``:
    ``"body"`` gives ``body_T_hand'`` (moves with the body), ``"odom"`` gives
    ``odom_T_hand' = odom_T_body * body_T_hand'`` (fixed in the world).

    Args:
        odom_t_body: the body pose in odom now.
        body_t_hand: the hand pose in the body frame now.
        delta: ``(dx, dy, dz)`` in the body frame, m (:meth:`StepSizes.arm_delta`).
    """
    position = tuple(p + d for p, d in zip(body_t_hand.position, delta, strict=True))
    target = Pose3(position, body_t_hand.rotation)  # type: ignore[arg-type]
    if root_frame == "body":
        return target
    if root_frame == "odom":
        return compose(odom_t_body, target)
    raise ConfigError(f"arm root frame must be 'odom' or 'body', got {root_frame!r}")


def distance(a: Pose3, b: Pose3) -> float:
    """Euclidean distance between the positions of two poses, m."""
    return math.dist(a.position, b.position)
