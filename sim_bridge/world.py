"""The PyBullet world: one DIRECT client with a deformable-body solver, a floor and boxes.

Each :class:`World` owns its own physics client, so several environments can live
in one process. ``reset()`` empties the client (``resetSimulation`` with the
deformable world) and episodes are rebuilt (``saveState`` would not restore soft
bodies). The same actions then give bit-identical episodes in a fresh process; within
one process PyBullet carries state across episodes, even across clients (a Curtain
Open material or position episode after another one of that task differs), which is
why evaluations run each trial in a process of its own (sim_bridge/env.py).
"""

from __future__ import annotations

import contextlib
import math
from collections.abc import Callable

from remobot_ros.optional import require

FLOOR_RGBA = (0.78, 0.78, 0.74, 1.0)


class World:
    """A PyBullet client plus the rigid obstacles the robot's body must not enter.

    Attributes:
        p: the ``pybullet`` module.
        client: this world's physics client id.
        dt: physics time step, s.
        obstacles: body ids of rigid obstacles (tables, posts); moves into them are no-ops.
    """

    def __init__(self, *, physics_hz: int) -> None:
        self.p = require("pybullet", purpose="the simulator")
        self.client = self.p.connect(self.p.DIRECT)
        self.dt = 1.0 / physics_hz
        self.obstacles: list[int] = []
        self.time_s = 0.0

    def reset(self) -> None:
        """Empty the world and add the floor."""
        p = self.p
        p.resetSimulation(p.RESET_USE_DEFORMABLE_WORLD, physicsClientId=self.client)
        p.setGravity(0.0, 0.0, -9.81, physicsClientId=self.client)
        p.setTimeStep(self.dt, physicsClientId=self.client)
        p.setPhysicsEngineParameter(deterministicOverlappingPairs=1, physicsClientId=self.client)
        self.obstacles = []
        self.time_s = 0.0
        self.add_box(
            half_extents=(8.0, 8.0, 0.01),
            position=(0.0, 0.0, -0.01),
            rgba=FLOOR_RGBA,
            obstacle=False,
        )

    def add_box(
        self,
        *,
        half_extents: tuple[float, float, float],
        position: tuple[float, float, float],
        rgba: tuple[float, float, float, float],
        yaw: float = 0.0,
        obstacle: bool = True,
        collide: bool = True,
    ) -> int:
        """A static box; ``obstacle`` boxes block the robot's body; returns its body id."""
        p = self.p
        col = (
            p.createCollisionShape(
                p.GEOM_BOX, halfExtents=half_extents, physicsClientId=self.client
            )
            if collide
            else -1
        )
        vis = p.createVisualShape(
            p.GEOM_BOX, halfExtents=half_extents, rgbaColor=list(rgba), physicsClientId=self.client
        )
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=position,
            baseOrientation=p.getQuaternionFromEuler((0.0, 0.0, yaw)),
            physicsClientId=self.client,
        )
        if obstacle and collide:
            self.obstacles.append(body)
        return body

    def add_cylinder(
        self,
        *,
        radius: float,
        length: float,
        position: tuple[float, float, float],
        rgba: tuple[float, float, float, float],
        axis: str = "z",
        obstacle: bool = True,
    ) -> int:
        """A static cylinder along world ``axis`` ("x", "y" or "z"); returns its body id."""
        p = self.p
        euler = {"z": (0.0, 0.0, 0.0), "y": (math.pi / 2, 0.0, 0.0), "x": (0.0, math.pi / 2, 0.0)}
        orn = p.getQuaternionFromEuler(euler[axis])
        col = p.createCollisionShape(
            p.GEOM_CYLINDER, radius=radius, height=length, physicsClientId=self.client
        )
        vis = p.createVisualShape(
            p.GEOM_CYLINDER,
            radius=radius,
            length=length,
            rgbaColor=list(rgba),
            physicsClientId=self.client,
        )
        body = p.createMultiBody(
            baseMass=0.0,
            baseCollisionShapeIndex=col,
            baseVisualShapeIndex=vis,
            basePosition=position,
            baseOrientation=orn,
            physicsClientId=self.client,
        )
        if obstacle:
            self.obstacles.append(body)
        return body

    def step(
        self,
        n: int,
        before_each: Callable[[float], None] | None = None,
        *,
        first: int = 1,
        last: int | None = None,
    ) -> None:
        """Advance ``n`` physics steps; ``before_each(fraction)`` runs before each (1/n .. 1).

        ``first``/``last`` (1-based, inclusive) run only steps ``first..last`` of the
        ``n``, so a motion can be run in pieces with the same fractions.
        """
        for k in range(first, (n if last is None else last) + 1):
            if before_each is not None:
                before_each(k / n)
            self.p.stepSimulation(physicsClientId=self.client)
            self.time_s += self.dt

    def close(self) -> None:
        if self.client >= 0:
            with contextlib.suppress(Exception):  # the server is already gone
                self.p.disconnect(physicsClientId=self.client)
            self.client = -1
