"""An observed episode as an animated GIF: body camera beside the third-person view.

One GIF frame per state (the reset, then each primitive), captioned with the step,
the primitive just executed and the stages reached; the last frame is held longer
and says whether the task succeeded. Written atomically (temporary file + rename).
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from remobot_ros.errors import ConfigError
from remobot_ros.nodes.debug_view import LINE_HEIGHT, draw_lines
from remobot_ros.nodes.observer import StepRecord
from remobot_ros.optional import require
from remobot_ros.tasks import get_task

#: caption lines under the pictures
CAPTION_LINES = 2


def caption(record: StepRecord) -> list[str]:
    """The caption lines of one state."""
    s = record.status
    title = get_task(s.task).title
    what = "start" if s.primitive is None else s.primitive
    marks = "  ".join(f"[{'x' if ok else ' '}] {name}" for name, ok in s.stages.items())
    first = f"{title}  seed {s.seed}  step {s.step}/{s.max_steps}  {what}"
    if s.done:
        first += "  SUCCESS" if s.success else "  (no success)"
    elif s.noop:
        first += "  (no effect)"
    return [first, marks]


def compose_frame(record: StepRecord, *, panel_shape: tuple[int, int]) -> np.ndarray:
    """One GIF frame: (h + band, 2 * w, 3) uint8 RGB for panels of ``panel_shape`` (h, w).

    A missing picture is drawn as a dark grey panel.
    """
    h, w = panel_shape
    band = LINE_HEIGHT * CAPTION_LINES + 4
    canvas = np.zeros((h + band, 2 * w, 3), dtype=np.uint8)
    for i, picture in enumerate((record.body, record.external)):
        panel = canvas[:h, i * w : (i + 1) * w]
        if picture is None:
            panel[...] = 48
        else:
            ph, pw = min(h, picture.shape[0]), min(w, picture.shape[1])
            panel[:ph, :pw] = picture[:ph, :pw]
    draw_lines(canvas, caption(record), top=h)
    return canvas


def episode_frames(steps: Sequence[StepRecord]) -> list[np.ndarray]:
    """The GIF frames of an episode (panels sized after the first body picture)."""
    if not steps:
        raise ConfigError("no episode states were observed: nothing to animate")
    first = next((r.body for r in steps if r.body is not None), None)
    shape = (240, 320) if first is None else (first.shape[0], first.shape[1])
    return [compose_frame(r, panel_shape=shape) for r in steps]


def write_gif(
    frames: Sequence[np.ndarray],
    path: str | os.PathLike[str],
    *,
    frame_s: float = 0.5,
    last_frame_s: float = 2.5,
) -> Path:
    """Write ``frames`` ((H, W, 3) uint8 each) as a looping GIF at ``path``, atomically."""
    if not frames:
        raise ConfigError("write_gif needs at least one frame")
    pil = require("PIL.Image", purpose="writing the demo GIF")
    path = Path(path)
    images = [pil.fromarray(np.asarray(f)) for f in frames]
    durations = [round(frame_s * 1000)] * (len(images) - 1) + [round(last_frame_s * 1000)]
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        images[0].save(
            tmp,
            format="GIF",
            save_all=True,
            append_images=images[1:],
            duration=durations,
            loop=0,
        )
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def write_png(frame: np.ndarray, path: str | os.PathLike[str]) -> Path:
    """Write one (H, W, 3) uint8 frame as PNG at ``path``, atomically."""
    pil = require("PIL.Image", purpose="writing PNG frames")
    path = Path(path)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        pil.fromarray(np.asarray(frame)).save(tmp, format="PNG")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path
