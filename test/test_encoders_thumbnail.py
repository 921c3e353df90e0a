"""The weight-free thumbnail encoder against a brute-force block-mean reference."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from remobot_ros.encoders import Encoder, get_encoder
from remobot_ros.encoders.thumbnail import (
    IMAGENET_MEAN,
    IMAGENET_STD,
    ThumbnailEncoder,
    area_resize,
)
from remobot_ros.errors import EncoderError


def block_mean_reference(images: np.ndarray, *, width: int, height: int) -> np.ndarray:
    """Loop over output pixels; pixel (i, j) averages rows floor(i*H/height) ..
    floor((i+1)*H/height) - 1 and the same for columns. (B, height, width, 3) float64."""
    b, h, w, _ = images.shape
    out = np.zeros((b, height, width, 3))
    for i in range(height):
        r0, r1 = i * h // height, (i + 1) * h // height
        for j in range(width):
            c0, c1 = j * w // width, (j + 1) * w // width
            block = images[:, r0:r1, c0:c1, :].astype(np.float64)
            out[:, i, j, :] = block.sum(axis=(1, 2)) / ((r1 - r0) * (c1 - c0))
    return out / 255.0


def random_frames(rng: np.random.Generator, b: int, h: int, w: int) -> np.ndarray:
    return rng.integers(0, 256, size=(b, h, w, 3), dtype=np.uint8)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(
    h=st.integers(1, 37),
    w=st.integers(1, 37),
    data=st.data(),
)
def test_area_resize_matches_brute_force(h: int, w: int, data: st.DataObject) -> None:
    height = data.draw(st.integers(1, h), label="height")
    width = data.draw(st.integers(1, w), label="width")
    seed = data.draw(st.integers(0, 2**32 - 1), label="seed")
    images = random_frames(np.random.default_rng(seed), 2, h, w)
    got = area_resize(images, width=width, height=height)
    assert got.shape == (2, height, width, 3)
    assert got.dtype == np.float32
    np.testing.assert_allclose(
        got, block_mean_reference(images, width=width, height=height), rtol=0, atol=1e-6
    )


@pytest.mark.parametrize(("h", "w"), [(480, 640), (481, 643), (479, 650), (24, 32)])
def test_encode_camera_sizes(h: int, w: int) -> None:
    images = random_frames(np.random.default_rng(h * w), 3, h, w)
    enc = ThumbnailEncoder()
    feats = enc.encode(images)
    assert enc.id == "thumbnail-32x24"
    assert enc.dim == 2304
    assert feats.shape == (3, 2304)
    assert feats.dtype == np.float32
    reference = block_mean_reference(images, width=32, height=24)
    expected = ((reference - IMAGENET_MEAN) / IMAGENET_STD).reshape(3, -1)
    np.testing.assert_allclose(feats, expected, rtol=0, atol=1e-5)


def test_constant_frame_gives_normalised_colour() -> None:
    colour = np.array([10, 128, 250], dtype=np.uint8)
    frame = np.broadcast_to(colour, (480, 640, 3)).copy()
    feats = ThumbnailEncoder(width=8, height=6).encode(frame)
    assert feats.shape == (1, 8 * 6 * 3)
    per_pixel = feats.reshape(6, 8, 3)
    expected = (colour / 255.0 - IMAGENET_MEAN) / IMAGENET_STD
    np.testing.assert_allclose(per_pixel, np.broadcast_to(expected, (6, 8, 3)), atol=1e-6)


def test_batch_equals_one_by_one() -> None:
    images = random_frames(np.random.default_rng(3), 5, 61, 83)
    enc = get_encoder("thumbnail", width=10, height=7)
    assert isinstance(enc, Encoder)
    assert enc.id == "thumbnail-10x7"
    singles = np.concatenate([enc.encode(image) for image in images])
    np.testing.assert_array_equal(enc.encode(images), singles)


def test_upsampling_refused() -> None:
    with pytest.raises(EncoderError, match=r"thumbnail 32x24 is larger than the frame 16x24"):
        ThumbnailEncoder().encode(np.zeros((1, 24, 16, 3), dtype=np.uint8))


@pytest.mark.parametrize(
    ("width", "height"), [(0, 24), (32, -1), (2.5, 24), (True, 24), (32, "24"), (32, None)]
)
def test_bad_size(width: object, height: object) -> None:
    with pytest.raises(EncoderError, match="thumbnail width and height must be positive ints"):
        ThumbnailEncoder(width=width, height=height)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("images", "match"),
    [
        (np.zeros((1, 48, 64, 3), dtype=np.float64), "must be uint8 RGB, got dtype float64"),
        (np.zeros((1, 48, 64), dtype=np.uint8), r"must be \(B, H, W, 3\)"),
        (np.zeros((1, 48, 64, 1), dtype=np.uint8), r"got shape \(1, 48, 64, 1\)"),
        (np.zeros((0, 48, 64, 3), dtype=np.uint8), "must be non-empty"),
        (np.zeros((1, 48, 0, 3), dtype=np.uint8), "must be non-empty"),
    ],
)
def test_bad_images(images: np.ndarray, match: str) -> None:
    with pytest.raises(EncoderError, match=match):
        ThumbnailEncoder(width=4, height=3).encode(images)


def test_unknown_encoder() -> None:
    with pytest.raises(EncoderError, match=r"unknown encoder 'nope'.*thumbnail"):
        get_encoder("nope")
