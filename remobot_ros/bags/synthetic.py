"""Small synthetic demonstrations for tests, benchmarks and docs.

Frames look vaguely like a rendered scene (smooth gradient, a moving coloured
block, mild seeded noise) so compression figures are neither those of noise nor
those of a blank image. No simulator is needed.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from remobot_ros.bags.facts import EpisodeFacts
from remobot_ros.bags.writer import DemoWriter
from remobot_ros.primitives import Primitive
from remobot_ros.topics import CAMERA_HEIGHT, CAMERA_WIDTH

#: Time between steps of a synthetic demonstration, ns (about one primitive).
STEP_NS = 400_000_000
START_NS = 1_700_000_000_000_000_000


def synthetic_frame(
    step: int, *, seed: int = 0, height: int = CAMERA_HEIGHT, width: int = CAMERA_WIDTH
) -> np.ndarray:
    """One (height, width, 3) uint8 RGB frame; deterministic in ``(step, seed)``."""
    rng = np.random.default_rng([seed, step])
    y = np.linspace(0.0, 1.0, height, dtype=np.float32)[:, None]
    x = np.linspace(0.0, 1.0, width, dtype=np.float32)[None, :]
    img = np.empty((height, width, 3), dtype=np.float32)
    img[:, :, 0] = 90 + 60 * y
    img[:, :, 1] = 110 + 40 * x
    img[:, :, 2] = 140 - 30 * y + 20 * x
    bh, bw = max(1, height // 4), max(1, width // 5)
    top = (height // 3 + 7 * step) % max(1, height - bh)
    left = (width // 4 + 11 * step + 13 * seed) % max(1, width - bw)
    img[top : top + bh, left : left + bw] = (200, 60 + (seed * 37) % 150, 50)
    img += rng.normal(0.0, 2.0, img.shape).astype(np.float32)
    return np.clip(np.rint(img), 0, 255).astype(np.uint8)


def write_synthetic_demo(
    bag_dir: str | os.PathLike[str],
    actions: Sequence[Primitive | str | int],
    *,
    facts: EpisodeFacts | None = None,
    seed: int = 0,
    height: int = CAMERA_HEIGHT,
    width: int = CAMERA_WIDTH,
    compress: bool = True,
    storage: str = "mcap",
    final_frame: bool = True,
) -> Path:
    """Record a demonstration of ``actions`` as the sim bridge would in lockstep.

    For step k: an image at ``START + k*STEP_NS``, the command 10 ms later and the
    executed acknowledgement 300 ms later; plus one final frame after the last step.

    Returns:
        ``bag_dir``.
    """
    facts = facts or EpisodeFacts(task="table_uncover", seed=seed, success=True)
    with DemoWriter(bag_dir, facts=facts, compress=compress, storage=storage) as writer:
        for k, action in enumerate(actions):
            stamp = START_NS + k * STEP_NS
            writer.write_image(synthetic_frame(k, seed=seed, height=height, width=width), stamp)
            writer.write_command(action, stamp + 10_000_000)
            writer.write_executed(action, stamp + 300_000_000)
        if final_frame:
            k = len(actions)
            frame = synthetic_frame(k, seed=seed, height=height, width=width)
            writer.write_image(frame, START_NS + k * STEP_NS)
    return Path(bag_dir)
