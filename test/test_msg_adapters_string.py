"""msg_adapters.string: std_msgs/String <-> Primitive."""

from __future__ import annotations

from types import SimpleNamespace

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from msg_adapters import primitive_to_string_data, string_from_primitive, string_to_primitive
from remobot_ros.errors import UnknownPrimitiveError
from remobot_ros.primitives import PRIMITIVE_NAMES, Primitive


@pytest.mark.parametrize("primitive", list(Primitive))
def test_round_trip_every_primitive(primitive: Primitive) -> None:
    msg = string_from_primitive(primitive, SimpleNamespace)
    assert msg.data == PRIMITIVE_NAMES[int(primitive)]
    assert string_to_primitive(msg) is primitive
    assert primitive_to_string_data(int(primitive)) == msg.data
    assert primitive_to_string_data(msg.data) == msg.data


@pytest.mark.parametrize(
    ("data", "match"),
    [
        ("fly", r"unknown primitive 'fly'"),
        ("BODY_FORWARD", r"did you mean 'body_forward'"),
        (3, r"String.data must be a primitive name \(str\), got int 3"),
        (b"grasp", r"got bytes"),
    ],
)
def test_bad_data_raises_vocabulary_error(data, match: str) -> None:
    with pytest.raises(UnknownPrimitiveError, match=match):
        string_to_primitive(SimpleNamespace(data=data))


def test_missing_data_field() -> None:
    with pytest.raises(UnknownPrimitiveError, match=r"has no 'data' field"):
        string_to_primitive(object())


def test_unknown_id_to_data() -> None:
    with pytest.raises(UnknownPrimitiveError, match=r"unknown primitive id 99"):
        primitive_to_string_data(99)


@settings(max_examples=300, deadline=None, derandomize=True)
@given(
    data=st.one_of(
        st.text(max_size=20),
        st.sampled_from(PRIMITIVE_NAMES),
        st.sampled_from([f" {n}\n" for n in PRIMITIVE_NAMES]),
        st.integers(),
        st.none(),
        st.binary(max_size=8),
    )
)
def test_any_data_gives_primitive_or_vocabulary_error(data) -> None:
    try:
        primitive = string_to_primitive(SimpleNamespace(data=data))
    except UnknownPrimitiveError:
        assert not (isinstance(data, str) and data.strip() in PRIMITIVE_NAMES)
        return
    assert isinstance(data, str)
    assert primitive.wire_name == data.strip()
