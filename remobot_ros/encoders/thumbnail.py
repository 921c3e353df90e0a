"""A weight-free encoder: a normalised, area-averaged thumbnail of the frame.

It serves where pretrained weights are absent (CI, this repository's shipped
results). A 640x480 frame becomes a 32x24 RGB thumbnail (each value the mean of
a 20x20 pixel block), normalised with ImageNet's mean and std like the DINOv2
input, and flattened: 2,304 features. Centring matters for cosine retrieval:
raw pixel vectors are all positive and nearly parallel.
"""

from __future__ import annotations

import numpy as np

from remobot_ros.encoders import check_images
from remobot_ros.errors import EncoderError

IMAGENET_MEAN = np.array([0.485, 0.456, 0.406], dtype=np.float32)
IMAGENET_STD = np.array([0.229, 0.224, 0.225], dtype=np.float32)


def _bin_edges(size: int, bins: int) -> np.ndarray:
    """Start index of each of ``bins`` near-equal bins over ``size`` pixels."""
    return (np.arange(bins) * size) // bins


def area_resize(images: np.ndarray, *, width: int, height: int) -> np.ndarray:
    """Area-average (B, H, W, 3) uint8 frames to (B, height, width, 3) float32 in [0, 1].

    Every output pixel is the mean of its block of input pixels; blocks differ by
    at most one pixel in size when H or W is not a multiple of the output size.
    Upsampling is refused.
    """
    b, h, w, _ = images.shape
    if height > h or width > w:
        raise EncoderError(f"thumbnail {width}x{height} is larger than the frame {w}x{h}")
    x: np.ndarray = images.astype(np.float32)
    if h % height == 0 and w % width == 0:
        x = x.reshape(b, height, h // height, width, w // width, 3).mean(axis=(2, 4))
    else:
        rows, cols = _bin_edges(h, height), _bin_edges(w, width)
        counts_r = np.diff(np.append(rows, h)).astype(np.float32)
        counts_c = np.diff(np.append(cols, w)).astype(np.float32)
        x = np.add.reduceat(x, rows, axis=1) / counts_r[None, :, None, None]
        x = np.add.reduceat(x, cols, axis=2) / counts_c[None, None, :, None]
    return x / 255.0


class ThumbnailEncoder:
    """Thumbnail features: (B, H, W, 3) uint8 -> (B, 3 * width * height) float32."""

    def __init__(self, *, width: int = 32, height: int = 24) -> None:
        sizes_ok = all(
            isinstance(v, int) and not isinstance(v, bool) and v > 0 for v in (width, height)
        )
        if not sizes_ok:
            raise EncoderError(
                f"thumbnail width and height must be positive ints, got {width!r}x{height!r}"
            )
        self.width = width
        self.height = height
        self.id = f"thumbnail-{width}x{height}"
        self.dim = 3 * width * height

    def encode(self, images: np.ndarray) -> np.ndarray:
        """(B, H, W, 3) or (H, W, 3) uint8 RGB -> (B, dim) float32."""
        batch = check_images(images)
        x = area_resize(batch, width=self.width, height=self.height)
        x = (x - IMAGENET_MEAN) / IMAGENET_STD
        return np.ascontiguousarray(x.reshape(len(batch), -1), dtype=np.float32)
