"""Encoder cost per 640x480 frame: dinov2-small (CPU) next to the thumbnail baseline.

No pretrained weights exist here, so the DINOv2 model is a randomly initialised
ViT-S/14 with the real ``facebook/dinov2-small`` architecture (hidden 384, 12
layers, 6 heads, MLP ratio 4, 37x37 position grid): the same compute as the real
weights. It is saved to a temporary folder and loaded through the encoder's own
loading path. Times include the resize and normalisation of full 640x480 frames.

    python bench/encoder.py [--repeats 7] [--threads 2]

Prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import tempfile
import time
from collections.abc import Callable
from functools import partial
from typing import Any

import numpy as np

from remobot_ros.encoders.thumbnail import ThumbnailEncoder
from remobot_ros.topics import CAMERA_HEIGHT, CAMERA_WIDTH

SIZES = ((224, 168), (224, 224))
BATCHES = (1, 8)


def round_robin(
    cases: dict[str, tuple[Callable[[], object], int]], *, repeats: int
) -> dict[str, dict[str, float]]:
    """Median and best wall time per frame of each ``(fn, frames)`` case.

    Each case is warmed up once, then the cases take turns ``repeats`` times, so
    load from other processes on the shared machine spreads over all of them.
    """
    for fn, _ in cases.values():
        fn()
    times: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(repeats):
        for name, (fn, frames) in cases.items():
            start = time.perf_counter()
            fn()
            times[name].append((time.perf_counter() - start) * 1000.0 / frames)
    return {
        name: {"median_ms": round(statistics.median(t), 3), "min_ms": round(min(t), 3)}
        for name, t in times.items()
    }


def save_random_vits14(folder: str) -> None:
    """A randomly initialised DINOv2 ViT-S/14 (dinov2-small's architecture) in ``folder``."""
    import torch
    import transformers

    torch.manual_seed(0)
    config = transformers.Dinov2Config(
        hidden_size=384,
        num_hidden_layers=12,
        num_attention_heads=6,
        mlp_ratio=4,
        patch_size=14,
        image_size=518,
        layerscale_value=1.0,
    )
    transformers.Dinov2Model(config).save_pretrained(folder)


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed runs per setting")
    parser.add_argument("--threads", type=int, default=2, help="torch intra-op threads")
    args = parser.parse_args()
    os.environ.setdefault("HF_HUB_OFFLINE", "1")

    from remobot_ros.encoders.dinov2 import Dinov2Encoder

    rng = np.random.default_rng(0)
    images = rng.integers(
        0, 256, size=(max(BATCHES), CAMERA_HEIGHT, CAMERA_WIDTH, 3), dtype=np.uint8
    )
    thumbnail = ThumbnailEncoder()
    cases: dict[str, tuple[Callable[[], object], int]] = {
        f"thumbnail/{b}": (partial(thumbnail.encode, images[:b]), b) for b in BATCHES
    }
    # timings run inside the block: safetensors weights may be memory-mapped from the folder
    with tempfile.TemporaryDirectory(prefix="bench-dinov2-") as folder:
        save_random_vits14(folder)
        encoders = {
            f"{w}x{h}": Dinov2Encoder(
                path=folder, width=w, height=h, batch_size=max(BATCHES), threads=args.threads
            )
            for w, h in SIZES
        }
        for size, enc in encoders.items():
            for b in BATCHES:
                cases[f"{size}/{b}"] = (partial(enc.encode, images[:b]), b)
                cases[f"{size}/{b}/preprocess"] = (partial(enc.preprocess, images[:b]), b)
        timing = round_robin(cases, repeats=args.repeats)
    results: list[dict[str, Any]] = []
    for size, enc in encoders.items():
        w, h = (int(v) for v in size.split("x"))
        for b in BATCHES:
            t = timing[f"{size}/{b}"]
            results.append(
                {
                    "encoder": enc.id,
                    "input": size,
                    "patches": (w // 14) * (h // 14),
                    "batch": b,
                    **t,
                    "preprocess_median_ms": timing[f"{size}/{b}/preprocess"]["median_ms"],
                    "x_thumbnail": round(t["median_ms"] / timing[f"thumbnail/{b}"]["median_ms"], 1),
                }
            )
    baseline = {f"batch{b}": timing[f"thumbnail/{b}"] for b in BATCHES}
    import torch

    by = {(r["input"], r["batch"]): r["median_ms"] for r in results}
    report = {
        "bench": "encoder",
        "frame": f"{CAMERA_WIDTH}x{CAMERA_HEIGHT}",
        "threads": torch.get_num_threads(),
        "torch": torch.__version__,
        "python": platform.python_version(),
        "repeats": args.repeats,
        "baseline_thumbnail-32x24": baseline,
        "dinov2_vits14_random_weights": results,
        "ratio_224x168_over_224x224": {
            f"batch{b}": round(by[("224x168", b)] / by[("224x224", b)], 2) for b in BATCHES
        },
    }
    print(json.dumps(report, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
