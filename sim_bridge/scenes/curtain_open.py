"""Curtain Open: push one panel of a two-panel curtain aside and walk through.

A hanger (two posts and a long rod) holds two cloth panels that meet in the
middle. Each panel's top row is anchored to a carriage - a light rigid bar that
slides along the rod on a prismatic joint, with a force-limited motor standing
in for the rings' friction - so a pushed panel really slides aside (a top edge welded to
the rod could not). Stages: approach (in front of the curtain), open (a passage
at least ``OPEN_WIDTH_M`` wide at body height) and pass (the base is
``PASS_MARGIN_M`` beyond the rod, between the posts).
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.cloth import ClothMaterial, ClothPanel
from sim_bridge.robot import BasePose
from sim_bridge.scenes.base import BODY_FRONT_M, Scene, heading_error
from sim_bridge.variations import EpisodeParams
from sim_bridge.world import World

POST_Y_M = 1.25
ROD_Z_M = 1.30
PANEL_WIDTH_M = 0.70
PANEL_HEIGHT_M = 1.05
#: the panels hang this far apart at the seam (slightly parted, as curtains hang)
SEAM_GAP_M = 0.06
#: a passage at least this wide at body height counts as open
OPEN_WIDTH_M = 0.30
OPEN_BAND_Z = (0.25, 0.75)
#: the passage is looked for within this distance of the hanger's centre line, m
OPEN_SPAN_M = 0.80
CARRIAGE_MASS_KG = 0.2
#: friction of the rings on the rod, N (a pushed panel slides; a hanging one stays)
RING_FRICTION_N = 0.5
#: the curtain's collision margin, m (thicker than the sheets': pushes do not slip through)
CURTAIN_MARGIN_M = 0.025
PASS_MARGIN_M = 0.5
APPROACH_DISTANCE_M = 1.15
POST_RGBA = (0.20, 0.20, 0.22, 1.0)
MAT_RGBA = (0.80, 0.72, 0.55, 1.0)
WALL_RGBA = (0.15, 0.60, 0.60, 1.0)


class CurtainOpen(Scene):
    task = "curtain_open"
    material = ClothMaterial(rgba=(0.55, 0.10, 0.14, 1.0), mass_kg=0.3)
    distance_m = 1.7
    near_x = 0.0
    centre_y = 0.0

    def build(self, world: World, params: EpisodeParams, *, resolution: int) -> None:
        self.params = params
        for side in (1.0, -1.0):
            world.add_cylinder(
                radius=0.03,
                length=ROD_Z_M + 0.05,
                position=(0.0, side * POST_Y_M, (ROD_Z_M + 0.05) / 2),
                rgba=POST_RGBA,
            )
        world.add_cylinder(
            radius=0.02,
            length=2 * POST_Y_M + 0.06,
            position=(0.0, 0.0, ROD_Z_M),
            rgba=POST_RGBA,
            axis="y",
        )
        world.add_box(  # a doormat beyond the curtain: a landmark once it opens
            half_extents=(0.5, 0.5, 0.002),
            position=(0.8, 0.0, 0.002),
            rgba=MAT_RGBA,
            obstacle=False,
            collide=False,
        )
        world.add_box(  # a teal wall far beyond: what the camera sees once through
            half_extents=(0.05, 1.5, 0.5),
            position=(3.2, 0.0, 0.5),
            rgba=WALL_RGBA,
            obstacle=False,
            collide=False,
        )
        width = PANEL_WIDTH_M * params.size_scale[1]
        height = PANEL_HEIGHT_M * params.size_scale[0]
        nx = resolution
        ny = max(4, round(resolution * PANEL_HEIGHT_M / PANEL_WIDTH_M))  # fixed by the size
        top = ROD_Z_M - 0.03
        # the grid's x runs along world y, its y along world z (rotations about x then z)
        orn = world.p.getQuaternionFromEuler((math.pi / 2, 0.0, math.pi / 2))
        p, c = world.p, world.client
        bar = p.createVisualShape(
            p.GEOM_BOX,
            halfExtents=(0.025, width / 2, 0.02),
            rgbaColor=list(POST_RGBA),
            physicsClientId=c,
        )
        self.panels = []
        self.carriages = []
        for side in (1.0, -1.0):
            centre = (0.0, side * (width / 2 + SEAM_GAP_M / 2), top)
            carriage = p.createMultiBody(  # a fixed base at the rod, the bar on a slider
                baseMass=0.0,
                basePosition=centre,
                linkMasses=[CARRIAGE_MASS_KG],
                linkCollisionShapeIndices=[-1],
                linkVisualShapeIndices=[bar],
                linkPositions=[(0.0, 0.0, 0.0)],
                linkOrientations=[(0.0, 0.0, 0.0, 1.0)],
                linkInertialFramePositions=[(0.0, 0.0, 0.0)],
                linkInertialFrameOrientations=[(0.0, 0.0, 0.0, 1.0)],
                linkParentIndices=[0],
                linkJointTypes=[p.JOINT_PRISMATIC],
                linkJointAxis=[(0.0, 1.0, 0.0)],
                physicsClientId=c,
            )
            # the rings' friction: a velocity motor holding still with a small force limit
            p.setJointMotorControl2(
                carriage, 0, p.VELOCITY_CONTROL, targetVelocity=0.0, force=RING_FRICTION_N,
                physicsClientId=c,
            )  # fmt: skip
            self.carriages.append(carriage)
            panel = ClothPanel(
                world.p,
                client=world.client,
                nx=nx,
                ny=ny,
                size_x=width,
                size_y=height,
                position=(0.0, side * (width / 2 + SEAM_GAP_M / 2), top - height / 2),
                orientation=orn,
                material=params.material,
                collision_margin=CURTAIN_MARGIN_M,
            )
            grid = panel.grid()
            row = int(np.argmax(grid[:, 0, 2]))  # the top row, whichever way the grid turned
            for i in range(nx):
                panel.pin(row * nx + i, carriage, link=0)
            self.panels.append(panel)

    def external_view(self) -> tuple[np.ndarray, np.ndarray]:
        target = np.array([-0.4, 0.0, 0.55])
        return target + np.array([-2.0, 3.3, 2.3]), target

    def opening(self, nodes: list[np.ndarray]) -> float:
        """Widest node-free interval across the hanger's middle at body height, m."""
        band = np.concatenate(nodes)
        lo, hi = OPEN_BAND_Z
        keep = (band[:, 2] >= lo) & (band[:, 2] <= hi) & (np.abs(band[:, 0] - self.near_x) <= 0.6)
        ys = np.sort(np.clip(band[keep, 1], -OPEN_SPAN_M, OPEN_SPAN_M))
        edges = np.concatenate([[-OPEN_SPAN_M], ys, [OPEN_SPAN_M]])
        return float(np.max(np.diff(edges)))

    def stages_now(
        self, pose: BasePose, nodes: list[np.ndarray], *, holding: bool
    ) -> dict[str, bool]:
        facing = abs(heading_error(pose)) <= math.radians(25.0)
        near = self.near_x - pose.x <= APPROACH_DISTANCE_M and abs(pose.y) < POST_Y_M
        return {
            "approach": near and facing,
            # opened by the arm: counted only while the body is still before the rod
            "open": pose.x + BODY_FRONT_M < self.near_x and self.opening(nodes) >= OPEN_WIDTH_M,
            "pass": pose.x >= self.near_x + PASS_MARGIN_M and abs(pose.y) < POST_Y_M,
        }
