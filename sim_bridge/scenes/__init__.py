"""The three task scenes: objects, cloth, start pose and stage checks.

A :class:`~sim_bridge.scenes.base.Scene` builds its objects in a world, tells
where the robot starts, and reports which of its task's stages
(``remobot_ros.tasks.TASKS[task].stages``) hold right now; the environment makes
them cumulative. ``make_scene(task)`` picks the class.
"""

from __future__ import annotations

from remobot_ros.tasks import get_task
from sim_bridge.scenes.base import Scene
from sim_bridge.scenes.curtain_open import CurtainOpen
from sim_bridge.scenes.gap_cover import GapCover
from sim_bridge.scenes.table_uncover import TableUncover

SCENES: dict[str, type[Scene]] = {
    "table_uncover": TableUncover,
    "gap_cover": GapCover,
    "curtain_open": CurtainOpen,
}


def make_scene(task: str) -> Scene:
    """A fresh scene for ``task`` (raises ConfigError for an unknown task)."""
    get_task(task)
    return SCENES[task]()


__all__ = ["SCENES", "Scene", "make_scene"]
