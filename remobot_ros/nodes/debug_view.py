"""The policy node's debug picture: the current frame beside the retrieved demonstration frame.

::

    frames = DemoFrames(Path("bags/table_uncover"), dataset.provenance["episode_bags"])
    view = compose_debug_view(rgb, frames.frame(episode, step), ["t=3 -> arm_down", ...])

The demonstration frames are read from the bags the dataset was built from (the
dataset stores features only) and the last few demonstrations are kept in memory.
"""

from __future__ import annotations

import logging
from collections import OrderedDict
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from remobot_ros.errors import BagError
from remobot_ros.optional import require

log = logging.getLogger(__name__)

#: height of the caption band under the two pictures, pixels per text line
LINE_HEIGHT = 18


class DemoFrames:
    """Demonstration frames by (episode, step), read from bags and cached (LRU).

    Args:
        bag_dir: the folder holding the bags, or None (no frames available).
        episode_bags: bag directory names in episode-id order (a dataset's
            ``provenance["episode_bags"]``).
        capacity: demonstrations kept in memory (~1 MB per 640x480 frame).
    """

    def __init__(
        self, bag_dir: Path | None, episode_bags: Sequence[str], *, capacity: int = 4
    ) -> None:
        self.bag_dir = bag_dir
        self.episode_bags = list(episode_bags)
        self.capacity = max(1, capacity)
        self._cache: OrderedDict[int, np.ndarray] = OrderedDict()
        self._failed: set[int] = set()

    def frame(self, episode: int, step: int) -> np.ndarray | None:
        """(H, W, 3) uint8 RGB frame of ``episode`` at 0-based ``step``, or None if unavailable."""
        frames = self._frames(episode)
        if frames is None or not 0 <= step < len(frames):
            return None
        return frames[step]

    def _frames(self, episode: int) -> np.ndarray | None:
        if episode in self._cache:
            self._cache.move_to_end(episode)
            return self._cache[episode]
        if self.bag_dir is None or episode in self._failed:
            return None
        if not 0 <= episode < len(self.episode_bags):
            self._failed.add(episode)
            return None
        from remobot_ros.bags import read_demonstration

        path = self.bag_dir / self.episode_bags[episode]
        try:
            frames = read_demonstration(path).frames
        except (BagError, OSError) as exc:
            log.warning("debug view: cannot read demonstration %s: %s", path, exc)
            self._failed.add(episode)
            return None
        self._cache[episode] = frames
        while len(self._cache) > self.capacity:
            self._cache.popitem(last=False)
        return frames


def _fit(rgb: np.ndarray, height: int) -> np.ndarray:
    """``rgb`` scaled to ``height`` rows, aspect kept: (height, w', 3) uint8."""
    if rgb.shape[0] == height:
        return rgb
    pil = require("PIL.Image", purpose="the policy node's debug image")
    width = max(1, round(rgb.shape[1] * height / rgb.shape[0]))
    return np.asarray(pil.fromarray(rgb).resize((width, height), pil.Resampling.BILINEAR))


def draw_lines(canvas: np.ndarray, lines: Sequence[str], *, top: int, left: int = 6) -> None:
    """Write ``lines`` (white on the canvas) starting at row ``top``, in place.

    Args:
        canvas: (H, W, 3) uint8, modified in place.
    """
    pil = require("PIL.Image", purpose="captions on images")
    draw_mod = require("PIL.ImageDraw", purpose="captions on images")
    font_mod = require("PIL.ImageFont", purpose="captions on images")
    image = pil.fromarray(canvas)
    draw = draw_mod.Draw(image)
    font = font_mod.load_default(size=LINE_HEIGHT - 4)
    for i, text in enumerate(lines):
        draw.text((left, top + 2 + i * LINE_HEIGHT), text, fill=(255, 255, 255), font=font)
    canvas[...] = np.asarray(image)


def compose_debug_view(
    current: np.ndarray, retrieved: np.ndarray | None, lines: Sequence[str]
) -> np.ndarray:
    """The current frame (left) beside the retrieved frame (right), captioned below.

    Args:
        current: (H, W, 3) uint8 RGB, the frame the decision was made on.
        retrieved: (h, w, 3) uint8 RGB demonstration frame (scaled to H rows), or None
            (a grey panel).
        lines: caption text, e.g. the chosen action and the winner's episode/step.

    Returns:
        (H + LINE_HEIGHT * len(lines) + 4, W + W', 3) uint8 RGB.
    """
    height = current.shape[0]
    right = np.full_like(current, 96) if retrieved is None else _fit(np.asarray(retrieved), height)
    band = LINE_HEIGHT * len(lines) + 4
    canvas = np.zeros((height + band, current.shape[1] + right.shape[1], 3), dtype=np.uint8)
    canvas[:height, : current.shape[1]] = current
    canvas[:height, current.shape[1] :] = right
    draw_lines(canvas, lines, top=height)
    return canvas
