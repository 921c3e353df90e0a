"""The pairing rule: each command takes the newest image stamped at or before it."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from remobot_ros.bags import DemoWriter, EpisodeFacts, pair_commands, read_demonstration
from remobot_ros.bags.synthetic import synthetic_frame


def brute_force_pairs(images: list[int], commands: list[int]) -> list[int]:
    out = []
    for c in commands:
        best = -1
        for i, s in enumerate(images):
            if s <= c and (best < 0 or s >= images[best]):
                best = i
        out.append(best)
    return out


def test_edge_cases() -> None:
    # equal stamp pairs; before the first image drops; several commands on one image
    assert pair_commands([10, 20, 30], [10, 5, 25, 25, 31]).tolist() == [0, -1, 1, 1, 2]
    # images recorded out of order: stamps decide, not recording order
    assert pair_commands([30, 10, 20], [15, 35]).tolist() == [1, 0]
    # equal image stamps: the one recorded last wins
    assert pair_commands([10, 10], [10]).tolist() == [1]
    assert pair_commands([], [1, 2]).tolist() == [-1, -1]
    assert pair_commands([1], []).tolist() == []


@settings(max_examples=200, deadline=None, derandomize=True)
@given(
    images=st.lists(st.integers(0, 50), max_size=12),
    commands=st.lists(st.integers(0, 50), max_size=12),
)
def test_matches_brute_force(images: list[int], commands: list[int]) -> None:
    assert pair_commands(images, commands).tolist() == brute_force_pairs(images, commands)


def test_bag_with_dropped_and_shared_commands(tmp_path) -> None:
    facts = EpisodeFacts(task="curtain_open", seed=2)
    f0, f1 = synthetic_frame(0, height=8, width=8), synthetic_frame(1, height=8, width=8)
    with DemoWriter(tmp_path / "b", facts=facts) as w:
        w.write_command("grasp", 50)  # no image yet: dropped
        w.write_image(f0, 100)
        w.write_command("arm_up", 100)  # same stamp as the image: paired with it
        w.write_command("arm_down", 150)  # also paired with image 0
        w.write_image(f1, 200)
        w.write_command("release", 260)
    demo = read_demonstration(tmp_path / "b")
    assert demo.dropped_commands == 1
    assert demo.num_images == 2
    assert demo.actions.tolist() == [10, 11, 13]
    assert demo.image_stamps_ns.tolist() == [100, 100, 200]
    assert demo.command_stamps_ns.tolist() == [100, 150, 260]
    np.testing.assert_array_equal(demo.frames, np.stack([f0, f0, f1]))


def test_bag_without_images(tmp_path) -> None:
    with DemoWriter(tmp_path / "b", facts=EpisodeFacts(task="gap_cover", seed=0)) as w:
        w.write_command("grasp", 5)
    demo = read_demonstration(tmp_path / "b")
    assert len(demo) == 0
    assert demo.dropped_commands == 1
    assert demo.frames.shape[0] == 0
