"""Gap Cover: grasp a sheet lying on one platform and drag it across a gap.

Two platforms stand side by side with a gap between them (the robot faces the
gap's middle at the start). The sheet lies on the left platform. Success (the
paper): one edge of the sheet fully passes the gap - every node of the sheet's
edge nearest the gap lies beyond the gap's far side.
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.cloth import ClothMaterial, ClothPanel
from sim_bridge.robot import BasePose
from sim_bridge.scenes.base import Scene, heading_error
from sim_bridge.variations import EpisodeParams
from sim_bridge.world import World

PLATFORM_DEPTH_M = 0.80
PLATFORM_WIDTH_M = 1.00
PLATFORM_HEIGHT_M = 0.30
GAP_M = 0.30
CLOTH_SIZE_M = 0.80
#: the sheet's edge nearest the gap starts this far from the gap
EDGE_CLEARANCE_M = 0.07
APPROACH_RADIUS_M = 0.95
#: world y of the sheet's edge nearest the gap at the start (grid row 0)
EDGE_Y_M = GAP_M / 2 + EDGE_CLEARANCE_M
LEFT_RGBA = (0.62, 0.66, 0.72, 1.0)
RIGHT_RGBA = (0.45, 0.50, 0.60, 1.0)
GAP_RGBA = (0.08, 0.08, 0.10, 1.0)


class GapCover(Scene):
    task = "gap_cover"
    material = ClothMaterial(rgba=(0.92, 0.35, 0.08, 1.0))
    distance_m = 1.7
    near_x = -PLATFORM_DEPTH_M / 2
    centre_y = 0.0

    def build(self, world: World, params: EpisodeParams, *, resolution: int) -> None:
        self.params = params
        half = (PLATFORM_DEPTH_M / 2, PLATFORM_WIDTH_M / 2, PLATFORM_HEIGHT_M / 2)
        offset = GAP_M / 2 + PLATFORM_WIDTH_M / 2
        world.add_box(
            half_extents=half, position=(0.0, offset, PLATFORM_HEIGHT_M / 2), rgba=LEFT_RGBA
        )
        world.add_box(
            half_extents=half, position=(0.0, -offset, PLATFORM_HEIGHT_M / 2), rgba=RIGHT_RGBA
        )
        world.add_box(  # the gap's floor, dark so the camera sees the gap
            half_extents=(PLATFORM_DEPTH_M / 2, GAP_M / 2, 0.002),
            position=(0.0, 0.0, 0.002),
            rgba=GAP_RGBA,
            obstacle=False,
            collide=False,
        )
        sx = CLOTH_SIZE_M * params.size_scale[0]
        sy = CLOTH_SIZE_M * params.size_scale[1]
        self.panels = [
            ClothPanel(
                world.p,
                client=world.client,
                nx=resolution,
                ny=max(resolution, round(resolution * params.size_scale[1])),
                size_x=sx,
                size_y=sy,
                position=(0.0, EDGE_Y_M + sy / 2, PLATFORM_HEIGHT_M + 0.03),
                orientation=(0.0, 0.0, 0.0, 1.0),
                material=params.material,
            )
        ]

    def grasp_point(self) -> np.ndarray:
        """The sheet's near edge, a little in from its corner at the gap: (3,) world."""
        return np.array([self.near_x + 0.06, EDGE_Y_M + 0.14, PLATFORM_HEIGHT_M + 0.02])

    def edge_nodes(self, nodes: np.ndarray) -> np.ndarray:
        """The sheet's edge that started nearest the gap (grid row 0): (nx, 3)."""
        nx = self.panels[0].nx
        return nodes[:nx]

    def covered(self, nodes: np.ndarray) -> bool:
        return bool(np.all(self.edge_nodes(nodes)[:, 1] < -GAP_M / 2))

    def stages_now(
        self, pose: BasePose, nodes: list[np.ndarray], *, holding: bool
    ) -> dict[str, bool]:
        g = self.grasp_point()
        near = math.hypot(pose.x - g[0], pose.y - g[1])
        facing = abs(heading_error(pose)) <= math.radians(25.0)
        return {
            "approach": near <= APPROACH_RADIUS_M and facing,
            "grasp": holding,
            "cover": self.covered(nodes[0]),
        }
