"""The action vocabulary: ids, names, parsing, step sizes."""

from __future__ import annotations

import math

import pytest

from remobot_ros.errors import ConfigError, RemobotError, UnknownPrimitiveError
from remobot_ros.primitives import (
    NUM_PRIMITIVES,
    PRIMITIVE_NAMES,
    Primitive,
    StepSizes,
    parse_primitive,
)

DESIGN_NAMES = [
    "body_forward", "body_backward", "body_left", "body_right", "body_turn_left",
    "body_turn_right", "arm_forward", "arm_backward", "arm_left", "arm_right", "arm_up",
    "arm_down", "grasp", "release",
]  # fmt: skip


def test_vocabulary_is_designs_fourteen_names_with_stable_ids():
    assert list(PRIMITIVE_NAMES) == DESIGN_NAMES
    assert NUM_PRIMITIVES == 14
    assert [int(p) for p in Primitive] == list(range(14))


@pytest.mark.parametrize("name", DESIGN_NAMES)
def test_parse_round_trips_names_and_ids(name):
    p = parse_primitive(name)
    assert p.wire_name == name
    assert str(p) == name
    assert parse_primitive(int(p)) is p
    assert parse_primitive(p) is p
    assert parse_primitive(f"  {name}\n") is p


def test_body_arm_gripper_partition():
    kinds = [(p.is_body, p.is_arm, p.is_gripper) for p in Primitive]
    assert all(sum(k) == 1 for k in kinds)
    assert sum(k[0] for k in kinds) == 6
    assert sum(k[1] for k in kinds) == 6
    assert sum(k[2] for k in kinds) == 2


@pytest.mark.parametrize(
    ("value", "match"),
    [
        ("fly", r"unknown primitive 'fly'.*body_forward"),
        ("BODY_FORWARD", r"did you mean 'body_forward'"),
        ("", r"unknown primitive ''"),
        (14, r"unknown primitive id 14: expected 0\.\.13"),
        (-1, r"unknown primitive id -1"),
        (True, r"got bool"),
        (1.0, r"got float"),
        (None, r"got NoneType"),
    ],
)
def test_parse_errors_name_the_value(value, match):
    with pytest.raises(UnknownPrimitiveError, match=match) as info:
        parse_primitive(value)
    assert isinstance(info.value, RemobotError)
    assert isinstance(info.value, ValueError)


def test_step_sizes_deltas_follow_rep103():
    s = StepSizes()
    assert s.body_delta(Primitive.BODY_FORWARD) == (0.10, 0.0, 0.0)
    assert s.body_delta(Primitive.BODY_LEFT) == (0.0, 0.10, 0.0)
    assert s.body_delta(Primitive.BODY_TURN_LEFT)[2] == pytest.approx(math.radians(10))
    assert s.body_delta(Primitive.BODY_TURN_RIGHT)[2] == pytest.approx(-math.radians(10))
    assert s.arm_delta(Primitive.ARM_UP) == (0.0, 0.0, 0.05)
    assert s.arm_delta(Primitive.ARM_RIGHT) == (0.0, -0.05, 0.0)
    # opposite primitives cancel
    pairs = [("body_forward", "body_backward"), ("body_left", "body_right"),
             ("body_turn_left", "body_turn_right")]  # fmt: skip
    for a, b in pairs:
        da, db = s.body_delta(parse_primitive(a)), s.body_delta(parse_primitive(b))
        assert [x + y for x, y in zip(da, db, strict=True)] == [0.0, 0.0, 0.0]
    with pytest.raises(UnknownPrimitiveError, match="not a body primitive"):
        s.body_delta(Primitive.GRASP)
    with pytest.raises(UnknownPrimitiveError, match="not an arm primitive"):
        s.arm_delta(Primitive.BODY_FORWARD)


@pytest.mark.parametrize("bad", [0.0, -0.1, math.nan, math.inf, "0.1"])
def test_step_sizes_validated(bad):
    with pytest.raises(ConfigError, match=r"StepSizes\.body_translation_m must be"):
        StepSizes(body_translation_m=bad)
