"""Table Uncover: approach a covered table, grasp the sheet's near edge, pull it off.

Success (the paper): the folded sheet's edge crosses the table's centre, read
here as "no cloth node lies over the table within ``CENTRE_RADIUS_M`` of its
centre" (nodes are closer together than that, so a sheet still covering the
centre always has a node there).
"""

from __future__ import annotations

import math

import numpy as np

from sim_bridge.cloth import ClothMaterial, ClothPanel
from sim_bridge.robot import BasePose
from sim_bridge.scenes.base import Scene, heading_error
from sim_bridge.variations import EpisodeParams
from sim_bridge.world import World

TABLE_HALF_M = 0.35
TABLE_HEIGHT_M = 0.32
CLOTH_SIZE_M = 0.80
CENTRE_RADIUS_M = 0.12
APPROACH_RADIUS_M = 0.95
TABLE_RGBA = (0.55, 0.33, 0.16, 1.0)
RUG_RGBA = (0.35, 0.62, 0.35, 1.0)


class TableUncover(Scene):
    task = "table_uncover"
    material = ClothMaterial(rgba=(0.12, 0.32, 0.85, 1.0))
    distance_m = 1.7
    near_x = -TABLE_HALF_M
    centre_y = 0.0

    def build(self, world: World, params: EpisodeParams, *, resolution: int) -> None:
        self.params = params
        world.add_box(
            half_extents=(TABLE_HALF_M, TABLE_HALF_M, TABLE_HEIGHT_M / 2),
            position=(0.0, 0.0, TABLE_HEIGHT_M / 2),
            rgba=TABLE_RGBA,
        )
        # a flat rug under the table: a landmark for the camera, not an obstacle
        world.add_box(
            half_extents=(0.9, 0.9, 0.002),
            position=(0.0, 0.0, 0.002),
            rgba=RUG_RGBA,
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
                position=(0.0, 0.0, TABLE_HEIGHT_M + 0.03),
                orientation=(0.0, 0.0, 0.0, 1.0),
                material=params.material,
            )
        ]

    def grasp_point(self) -> np.ndarray:
        """Where the expert grasps: the sheet's near edge over the table, (3,) world."""
        return np.array([self.near_x + 0.06, self.centre_y, TABLE_HEIGHT_M + 0.02])

    def covers_centre(self, nodes: np.ndarray) -> bool:
        """Some node lies over the table near its centre."""
        d = np.hypot(nodes[:, 0], nodes[:, 1] - self.centre_y)
        over = (d < CENTRE_RADIUS_M) & (nodes[:, 2] < TABLE_HEIGHT_M + 0.15)
        return bool(over.any())

    def stages_now(
        self, pose: BasePose, nodes: list[np.ndarray], *, holding: bool
    ) -> dict[str, bool]:
        near = math.hypot(pose.x - self.near_x, pose.y - self.centre_y)
        facing = abs(heading_error(pose)) <= math.radians(25.0)
        return {
            "approach": near <= APPROACH_RADIUS_M and facing,
            "grasp": holding,
            "uncover": not self.covers_centre(nodes[0]),
        }
