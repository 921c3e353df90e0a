"""msg_adapters.image: Image fields <-> RGB arrays, on tiny hand-made messages."""

from __future__ import annotations

import array
from types import SimpleNamespace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from msg_adapters import CHANNELS, image_from_rgb, image_to_rgb, rgb_to_image_fields
from remobot_ros.errors import ImageConversionError

CONTAINERS = {
    "bytes": bytes,
    "bytearray": bytearray,
    "memoryview": lambda b: memoryview(bytes(b)),
    "array": lambda b: array.array("B", b),
    "numpy": lambda b: np.frombuffer(bytes(b), dtype=np.uint8).copy(),
}


def make_rgb(height: int = 3, width: int = 5, seed: int = 0) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, 256, (height, width, 3), dtype=np.uint8)


def make_msg(rgb: np.ndarray, encoding: str, *, pad: int = 0, container: str = "bytes"):
    """An Image-like message encoding ``rgb``, each row padded with ``pad`` bytes of 0xEE."""
    fields = rgb_to_image_fields(rgb, encoding)
    rows = np.asarray(fields["data"]).reshape(fields["height"], fields["step"])
    padded = np.concatenate([rows, np.full((rows.shape[0], pad), 0xEE, np.uint8)], axis=1)
    fields["step"] += pad
    fields["data"] = CONTAINERS[container](padded.tobytes())
    return SimpleNamespace(**fields)


def reference_rgb(msg) -> np.ndarray:
    """Brute force: decode pixel by pixel from the raw bytes."""
    raw = bytes(np.asarray(memoryview(msg.data) if not isinstance(msg.data, bytes) else msg.data))
    c = CHANNELS[msg.encoding]
    out = np.zeros((msg.height, msg.width, 3), np.uint8)
    for y in range(msg.height):
        for x in range(msg.width):
            px = raw[y * msg.step + x * c : y * msg.step + x * c + c]
            if msg.encoding in ("rgb8", "rgba8"):
                out[y, x] = px[0], px[1], px[2]
            elif msg.encoding in ("bgr8", "bgra8"):
                out[y, x] = px[2], px[1], px[0]
            else:
                out[y, x] = px[0], px[0], px[0]
    return out


@pytest.mark.parametrize("container", sorted(CONTAINERS))
@pytest.mark.parametrize("encoding", ["rgb8", "bgr8", "rgba8", "bgra8"])
@pytest.mark.parametrize("pad", [0, 3])
def test_colour_round_trip(encoding: str, container: str, pad: int) -> None:
    rgb = make_rgb(4, 6, seed=len(encoding) + pad)
    msg = make_msg(rgb, encoding, pad=pad, container=container)
    out = image_to_rgb(msg)
    assert out.shape == (4, 6, 3)
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out, rgb)
    np.testing.assert_array_equal(out, reference_rgb(msg))


def test_mono8_is_grey_mean() -> None:
    rgb = make_rgb(3, 4, seed=1)
    msg = make_msg(rgb, "mono8", pad=2)
    out = image_to_rgb(msg)
    grey = np.rint(rgb.astype(np.float32).mean(axis=2)).astype(np.uint8)
    np.testing.assert_array_equal(out, np.repeat(grey[:, :, None], 3, axis=2))
    np.testing.assert_array_equal(out, reference_rgb(msg))


@pytest.mark.parametrize("pad", [0, 5])
def test_rgb8_is_a_view(pad: int) -> None:
    rgb = make_rgb(3, 4, seed=2)
    msg = make_msg(rgb, "rgb8", pad=pad, container="numpy")
    out = image_to_rgb(msg)
    assert np.shares_memory(out, msg.data)
    copied = image_to_rgb(msg, copy=True)
    assert not np.shares_memory(copied, msg.data)
    assert copied.flags.c_contiguous
    assert copied.flags.writeable


def test_bgr8_result_is_contiguous_copy() -> None:
    msg = make_msg(make_rgb(), "bgr8", container="numpy")
    out = image_to_rgb(msg)
    assert out.flags.c_contiguous
    assert not np.shares_memory(out, msg.data)


@pytest.mark.parametrize("bigendian", [0, 1, True, False])
def test_is_bigendian_is_ignored_for_8_bit(bigendian) -> None:
    rgb = make_rgb()
    msg = make_msg(rgb, "rgb8")
    msg.is_bigendian = bigendian
    np.testing.assert_array_equal(image_to_rgb(msg), rgb)


def test_rgb_to_image_fields_bytes_and_factory() -> None:
    rgb = make_rgb(2, 3)
    fields = rgb_to_image_fields(rgb, "bgr8", as_bytes=True)
    assert isinstance(fields["data"], bytes)
    assert fields["step"] == 9
    assert fields["data"][:3] == bytes(rgb[0, 0, ::-1])
    msg = image_from_rgb(rgb, SimpleNamespace, encoding="rgba8", header="h")
    assert msg.header == "h"
    assert msg.step == 12
    np.testing.assert_array_equal(image_to_rgb(msg), rgb)


def _good(**overrides):
    fields = rgb_to_image_fields(make_rgb(2, 3), "rgb8", as_bytes=True)
    fields.update(overrides)
    return SimpleNamespace(**fields)


@pytest.mark.parametrize(
    ("overrides", "match"),
    [
        ({"data": b"\x00" * 17}, r"Image.data has 17 bytes: expected height \* step = 2 \* 9 = 18"),
        ({"data": b"\x00" * 19}, r"expected height \* step"),
        ({"step": 8, "data": b"\x00" * 16}, r"Image.step 8 is smaller than a row.*= 9"),
        ({"height": 0, "data": b""}, r"Image.height must be > 0, got 0"),
        ({"width": 0}, r"Image.width must be > 0"),
        ({"width": 2.0}, r"Image.width must be an integer"),
        ({"encoding": "16UC1"}, r"Image.encoding '16UC1' is not supported: expected one of rgb8"),
        ({"encoding": "32FC1"}, r"'32FC1' is not supported"),
        ({"encoding": "RGB8"}, r"'RGB8' is not supported"),
        ({"encoding": None}, r"None is not supported"),
        ({"is_bigendian": 2}, r"Image.is_bigendian must be 0 or 1, got 2"),
        ({"data": np.zeros(18, np.int16)}, r"Image.data must hold uint8, got a int16 array"),
        ({"data": array.array("H", [0] * 9)}, r"array\('B'\)"),
        ({"data": "x" * 18}, r"Image.data must be bytes"),
        ({"data": [300] * 18}, r"integers 0..255"),
    ],
)
def test_bad_fields_raise_named_errors(overrides, match: str) -> None:
    with pytest.raises(ImageConversionError, match=match):
        image_to_rgb(_good(**overrides))


def test_missing_field_is_named() -> None:
    with pytest.raises(ImageConversionError, match=r"Image.step is missing"):
        image_to_rgb(SimpleNamespace(height=1, width=1, encoding="rgb8", is_bigendian=0, data=b""))


def test_list_data_accepted() -> None:
    rgb = make_rgb(1, 2)
    msg = _good(height=1, width=2, step=6, data=[int(v) for v in rgb.reshape(-1)])
    np.testing.assert_array_equal(image_to_rgb(msg), rgb)


@pytest.mark.parametrize(
    ("rgb", "match"),
    [
        (np.zeros((2, 2), np.uint8), r"shape \(H, W, 3\)"),
        (np.zeros((2, 2, 4), np.uint8), r"got \(2, 2, 4\)"),
        (np.zeros((0, 2, 3), np.uint8), r"H, W > 0"),
        (np.zeros((2, 2, 3), np.float32), r"must be uint8, got float32"),
        ([[[0, 0, 0]]], r"numpy array"),
    ],
)
def test_rgb_to_image_fields_rejects_bad_arrays(rgb, match: str) -> None:
    with pytest.raises(ImageConversionError, match=match):
        rgb_to_image_fields(rgb)


def test_unknown_output_encoding() -> None:
    with pytest.raises(ImageConversionError, match=r"encoding 'yuv422' is not supported"):
        rgb_to_image_fields(make_rgb(), "yuv422")


ENCODING_CHOICES = [*CHANNELS, "16UC1", "32FC1", "mono16", "bayer_rggb8", "", "rgb"]


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    height=st.integers(-2, 5),
    width=st.integers(-2, 5),
    encoding=st.sampled_from(ENCODING_CHOICES),
    step_delta=st.integers(-4, 4),
    length_delta=st.sampled_from([0, 0, 0, -1, 1, -7]),
    container=st.sampled_from(sorted(CONTAINERS)),
    bigendian=st.sampled_from([0, 1, 0, 2, -1]),
    seed=st.integers(0, 2**16),
)
def test_random_fields_give_valid_array_or_package_error(  # noqa: PLR0917 - hypothesis
    height, width, encoding, step_delta, length_delta, container, bigendian, seed
) -> None:
    channels = CHANNELS.get(encoding, 3)
    step = width * channels + step_delta
    size = max(0, height * step + length_delta)
    raw = np.random.default_rng(seed).integers(0, 256, size, dtype=np.uint8).tobytes()
    msg = SimpleNamespace(
        height=height,
        width=width,
        encoding=encoding,
        is_bigendian=bigendian,
        step=step,
        data=CONTAINERS[container](raw),
    )
    valid = (
        height > 0
        and width > 0
        and encoding in CHANNELS
        and bigendian in (0, 1)
        and step >= width * channels
        and size == height * step
    )
    try:
        out = image_to_rgb(msg)
    except ImageConversionError:
        assert not valid
        return
    assert valid
    assert out.shape == (height, width, 3)
    assert out.dtype == np.uint8
    np.testing.assert_array_equal(out, reference_rgb(msg))


@settings(max_examples=100, deadline=None, derandomize=True)
@given(
    height=st.integers(1, 6),
    width=st.integers(1, 6),
    encoding=st.sampled_from(["rgb8", "bgr8", "rgba8", "bgra8"]),
    seed=st.integers(0, 2**16),
)
def test_random_round_trip_is_exact(height, width, encoding, seed) -> None:
    rgb = make_rgb(height, width, seed)
    fields = rgb_to_image_fields(rgb, encoding)
    np.testing.assert_array_equal(image_to_rgb(SimpleNamespace(**fields)), rgb)


ANY_SCALAR = st.one_of(
    st.none(),
    st.booleans(),
    st.integers(-(2**70), 2**70),
    st.integers(-3, 40),
    st.floats(allow_nan=True),
    st.text(max_size=4),
    st.binary(max_size=4),
)
ANY_DATA = st.one_of(
    st.binary(max_size=64),
    st.lists(st.integers(-300, 300), max_size=64),
    st.lists(
        st.one_of(st.integers(0, 255), st.text(max_size=1), st.lists(st.integers(0, 9))), max_size=8
    ),
    st.builds(lambda b: np.frombuffer(b, np.uint8), st.binary(max_size=64)),
    st.builds(lambda b: np.frombuffer(b, np.int8), st.binary(max_size=64)),
    st.builds(lambda b: array.array("B", b), st.binary(max_size=64)),
    st.builds(memoryview, st.binary(max_size=64)),
    ANY_SCALAR,
)


@settings(max_examples=400, deadline=None, derandomize=True)
@given(
    height=ANY_SCALAR,
    width=ANY_SCALAR,
    encoding=st.one_of(st.sampled_from(ENCODING_CHOICES), ANY_SCALAR),
    bigendian=ANY_SCALAR,
    step=ANY_SCALAR,
    data=ANY_DATA,
)
def test_fields_of_any_type_give_array_or_package_error(  # noqa: PLR0917 - hypothesis
    height, width, encoding, bigendian, step, data
) -> None:
    msg = SimpleNamespace(
        height=height, width=width, encoding=encoding, is_bigendian=bigendian, step=step, data=data
    )
    try:
        out = image_to_rgb(msg)
    except ImageConversionError:
        return
    assert out.shape == (height, width, 3)
    assert out.dtype == np.uint8
