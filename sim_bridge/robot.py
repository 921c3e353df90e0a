"""The Spot-like robot: a kinematic base, a 6-DoF arm moved by IK, a gripper and a camera.

The base is not walked: a body primitive moves it along a smooth (cosine-eased)
path over the primitive's duration, one small teleport per physics step, so the
cloth sees contact speeds of a walking robot. Arm primitives move the gripper
tip by a fixed displacement in the body frame (IK for the end pose, joints
interpolated on the way). The gripper keeps a fixed orientation in the body
frame (pointing forward and down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from importlib import resources

import numpy as np

from sim_bridge.world import World

URDF = "spot_like.urdf"
BODY_HEIGHT_M = 0.52  #: height of the body centre above the floor
ARM_JOINTS = ("sh0", "sh1", "el0", "el1", "wr0", "wr1")
FINGER_JOINTS = ("finger_left_joint", "finger_right_joint")
TIP_LINK = "gripper_tip"
GRIPPER_LINK = "gripper"
#: gripper tip pose when the arm is ready (body frame, m)
READY_TIP = (0.80, 0.0, -0.05)
#: the gripper's pitch below the body's x axis, rad (a fixed orientation in the body frame)
TIP_PITCH = math.radians(70.0)
#: the tip must stay inside this body-frame box, m: ((xmin, xmax), (ymin, ymax), (zmin, zmax))
WORKSPACE = ((0.45, 1.05), (-0.45, 0.45), (-0.45, 0.45))
IK_TOLERANCE_M = 0.01
#: body camera pose in the body frame: position (m) and downward pitch (rad)
CAMERA_POSITION = (0.46, 0.0, 0.07)
CAMERA_PITCH = math.radians(28.0)


def urdf_path() -> str:
    """Filesystem path of the robot's URDF (shipped in ``sim_bridge/assets``)."""
    return str(resources.files("sim_bridge") / "assets" / URDF)


@dataclass(frozen=True)
class BasePose:
    """Planar base pose: x, y (m) and yaw (rad) in the world frame."""

    x: float
    y: float
    yaw: float

    def to_world(self, local: tuple[float, float, float]) -> np.ndarray:
        """A body-frame point (m) in the world frame: (3,) float64."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        lx, ly, lz = local
        return np.array([self.x + c * lx - s * ly, self.y + s * lx + c * ly, BODY_HEIGHT_M + lz])

    def to_body(self, world: np.ndarray) -> np.ndarray:
        """A world point in the body frame: (3,) float64."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        dx, dy = world[0] - self.x, world[1] - self.y
        return np.array([c * dx + s * dy, -s * dx + c * dy, world[2] - BODY_HEIGHT_M])

    def moved(self, dx: float, dy: float, dyaw: float, fraction: float = 1.0) -> BasePose:
        """This pose moved by a body-frame ``(dx, dy, dyaw)`` scaled by ``fraction``."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return BasePose(
            self.x + fraction * (c * dx - s * dy),
            self.y + fraction * (s * dx + c * dy),
            self.yaw + fraction * dyaw,
        )


def ease(fraction: float) -> float:
    """Cosine easing 0 -> 1: zero speed at both ends, smooth in between."""
    return 0.5 - 0.5 * math.cos(math.pi * fraction)


class Robot:
    """The robot in a :class:`World`. Poses are set kinematically; see the module doc."""

    def __init__(self, world: World, *, pose: BasePose) -> None:
        self.world = world
        p = world.p
        self._p, self._c = p, world.client
        self.body_id = p.loadURDF(
            urdf_path(),
            basePosition=(pose.x, pose.y, BODY_HEIGHT_M),
            baseOrientation=p.getQuaternionFromEuler((0.0, 0.0, pose.yaw)),
            useFixedBase=True,
            physicsClientId=self._c,
        )
        joints: dict[str, int] = {}
        links: dict[str, int] = {}
        for j in range(p.getNumJoints(self.body_id, physicsClientId=self._c)):
            info = p.getJointInfo(self.body_id, j, physicsClientId=self._c)
            joints[info[1].decode()] = j
            links[info[12].decode()] = j
        self.arm_joints = [joints[n] for n in ARM_JOINTS]
        self.finger_joints = [joints[n] for n in FINGER_JOINTS]
        self.movable = sorted(self.arm_joints + self.finger_joints)
        self.tip_link = links[TIP_LINK]
        self.gripper_link = links[GRIPPER_LINK]
        self.pose = pose
        self.fingers = 0.03  # open
        self.q = np.zeros(len(self.arm_joints))
        self.tip_target = np.array(READY_TIP, dtype=np.float64)
        q = self.solve_ik(self.tip_target)
        if q is None:
            raise RuntimeError("the ready pose of the arm has no IK solution")  # a URDF bug
        self.q = q
        self.apply(pose, self.q)

    # -- kinematics -----------------------------------------------------------------
    def tip_orientation(self, yaw: float) -> tuple[float, float, float, float]:
        return self._p.getQuaternionFromEuler((0.0, TIP_PITCH, yaw))

    def apply(self, pose: BasePose, q: np.ndarray, qdot: np.ndarray | None = None) -> None:
        """Put the base at ``pose`` and the arm at joint angles ``q`` moving at ``qdot``.

        ``qdot`` (rad/s, default zero) tells the contact solver how fast the links
        move, so the cloth is pushed rather than tunnelled through.
        """
        p = self._p
        p.resetBasePositionAndOrientation(
            self.body_id,
            (pose.x, pose.y, BODY_HEIGHT_M),
            p.getQuaternionFromEuler((0.0, 0.0, pose.yaw)),
            physicsClientId=self._c,
        )
        rates = np.zeros(len(q)) if qdot is None else qdot
        for j, v, w in zip(self.arm_joints, q, rates, strict=True):
            p.resetJointState(self.body_id, j, float(v), float(w), physicsClientId=self._c)
        for j in self.finger_joints:
            p.resetJointState(self.body_id, j, self.fingers, 0.0, physicsClientId=self._c)
        targets = [*(float(v) for v in q), self.fingers, self.fingers]
        p.setJointMotorControlArray(
            self.body_id,
            self.arm_joints + self.finger_joints,
            p.POSITION_CONTROL,
            targetPositions=targets,
            targetVelocities=[*(float(w) for w in rates), 0.0, 0.0],
            forces=[500.0] * len(targets),
            physicsClientId=self._c,
        )

    def tip_world(self) -> np.ndarray:
        """Gripper tip position in the world: (3,) float64."""
        state = self._p.getLinkState(
            self.body_id, self.tip_link, computeForwardKinematics=1, physicsClientId=self._c
        )
        return np.asarray(state[4], dtype=np.float64)

    def solve_ik(self, tip_body: np.ndarray) -> np.ndarray | None:
        """Joint angles putting the tip at body-frame ``tip_body`` (3,), or None if unreachable.

        Leaves the arm where it was. Unreachable: outside :data:`WORKSPACE`, or IK
        misses the target by more than :data:`IK_TOLERANCE_M`.
        """
        for k, (lo, hi) in enumerate(WORKSPACE):
            if not lo - 1e-9 <= tip_body[k] <= hi + 1e-9:
                return None
        p = self._p
        target = self.pose.to_world(tuple(tip_body))
        orn = self.tip_orientation(self.pose.yaw)
        saved = self.q.copy()
        solution = None
        for _ in range(3):  # re-seeding from the last solution tightens the fit
            full = p.calculateInverseKinematics(
                self.body_id,
                self.tip_link,
                target.tolist(),
                orn,
                maxNumIterations=100,
                residualThreshold=1e-5,
                physicsClientId=self._c,
            )
            index = {j: n for n, j in enumerate(self.movable)}
            q = np.array([full[index[j]] for j in self.arm_joints])
            for j, v in zip(self.arm_joints, q, strict=True):
                p.resetJointState(self.body_id, j, float(v), physicsClientId=self._c)
            if np.linalg.norm(self.tip_world() - target) <= IK_TOLERANCE_M:
                solution = q
                break
        for j, v in zip(self.arm_joints, saved, strict=True):
            p.resetJointState(self.body_id, j, float(v), physicsClientId=self._c)
        return solution

    # -- collision queries ----------------------------------------------------------
    def touches(self, bodies: list[int], *, pose: BasePose, q: np.ndarray) -> bool:
        """True if the robot at ``pose`` with arm ``q`` would overlap any of ``bodies``.

        Restores the current configuration afterwards.
        """
        if not bodies:
            return False
        p = self._p
        self.apply(pose, q)
        hit = any(
            p.getClosestPoints(self.body_id, other, 0.0, physicsClientId=self._c)
            for other in bodies
        )
        self.apply(self.pose, self.q)
        return hit

    # -- camera ---------------------------------------------------------------------
    def camera_pose(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Body camera (eye, target, up) in the world frame: three (3,) arrays."""
        eye = self.pose.to_world(CAMERA_POSITION)
        c, s = math.cos(self.pose.yaw), math.sin(self.pose.yaw)
        forward = np.array([c * math.cos(CAMERA_PITCH), s * math.cos(CAMERA_PITCH), 0.0])
        forward[2] = -math.sin(CAMERA_PITCH)
        up = np.array(
            [c * math.sin(CAMERA_PITCH), s * math.sin(CAMERA_PITCH), math.cos(CAMERA_PITCH)]
        )
        return eye, eye + forward, up

    def state_vector(self) -> np.ndarray:
        """Base pose, arm joints, tip target and fingers: (13,) float64 (for digests)."""
        return np.concatenate(
            [[self.pose.x, self.pose.y, self.pose.yaw], self.q, self.tip_target, [self.fingers]]
        )


def closest_nodes(nodes: np.ndarray, point: np.ndarray, radius: float) -> np.ndarray:
    """Indices of ``nodes`` (N, 3) within ``radius`` of ``point`` (3,), nearest first: (K,)."""
    d = np.linalg.norm(nodes - point[None, :], axis=1)
    inside = np.flatnonzero(d <= radius)
    return inside[np.argsort(d[inside], kind="stable")]
