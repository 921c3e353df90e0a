"""Demonstration bags: rosbag2 directories with MCAP storage (DESIGN.md).

::

    with DemoWriter(bag_dir, facts=EpisodeFacts(task="table_uncover", seed=3)) as w:
        w.write_image(rgb, stamp_ns)
        w.write_command("body_forward", stamp_ns)
    demo = read_demonstration(bag_dir)       # frames (M, H, W, 3), actions (M,)
    ds = load_or_build_dataset(task_dir, encoder="thumbnail")

``rosbags`` is imported when a bag is opened, not when this package is imported.
"""

from __future__ import annotations

from remobot_ros.bags.dataset import build_dataset, find_bags, load_or_build_dataset
from remobot_ros.bags.facts import SOURCES, STATUSES, EpisodeFacts
from remobot_ros.bags.reader import (
    BagMessage,
    Demonstration,
    iter_messages,
    pair_commands,
    read_demonstration,
    read_facts,
    read_metadata,
)
from remobot_ros.bags.repair import repair_bag
from remobot_ros.bags.writer import DemoWriter

__all__ = [
    "SOURCES",
    "STATUSES",
    "BagMessage",
    "DemoWriter",
    "Demonstration",
    "EpisodeFacts",
    "build_dataset",
    "find_bags",
    "iter_messages",
    "load_or_build_dataset",
    "pair_commands",
    "read_demonstration",
    "read_facts",
    "read_metadata",
    "repair_bag",
]
