"""The toy world: the expert succeeds, stages are cumulative, grasping is invisible."""

from __future__ import annotations

import numpy as np
import pytest

from remobot_ros.errors import ConfigError, UnknownPrimitiveError
from remobot_ros.eval.toy import FRAME_SHAPE, ToyEnv, expert_episode, make_env
from remobot_ros.primitives import Primitive
from remobot_ros.tasks import TASK_NAMES, TASKS, VARIATIONS


@pytest.mark.parametrize("task", TASK_NAMES)
@pytest.mark.parametrize("variation", VARIATIONS)
def test_expert_succeeds_with_cumulative_stages(task, variation):
    for seed in range(6):
        env = make_env(task, variation=variation)
        obs, info = env.reset(seed=seed)
        assert obs.shape == FRAME_SHAPE
        assert obs.dtype == np.uint8
        assert list(info["stages"]) == list(TASKS[task].stages)
        assert not info["success"]
        done = False
        while not done:
            obs, reward, terminated, truncated, info = env.step(env.expert_action())
            values = list(info["stages"].values())
            assert values == sorted(values, reverse=True)  # True... then False...
            done = terminated or truncated
        assert terminated
        assert info["success"]
        assert reward == 1.0


def test_grasp_and_release_are_invisible():
    for task in ("table_uncover", "curtain_open"):
        frames, actions = expert_episode(task, seed=3)
        for wanted in (Primitive.GRASP, Primitive.RELEASE):
            hits = np.flatnonzero(actions == int(wanted))
            for j in hits:  # the frame after the gripper action equals the one before it
                assert np.array_equal(frames[j], frames[j + 1])
        assert len(np.flatnonzero(actions == int(Primitive.GRASP))) == 1


def test_episodes_are_deterministic_and_seed_dependent():
    a, _ = expert_episode("gap_cover", seed=11)
    b, _ = expert_episode("gap_cover", seed=11)
    c, _ = expert_episode("gap_cover", seed=12)
    assert np.array_equal(a, b)
    assert a.shape != c.shape or not np.array_equal(a, c)


def test_truncation_and_errors():
    env = ToyEnv("table_uncover", max_steps=3)
    env.reset(seed=0)
    flags = [env.step("arm_up")[3] for _ in range(3)]
    assert flags == [False, False, True]
    with pytest.raises(UnknownPrimitiveError):
        env.step("jump")
    with pytest.raises(ConfigError, match="before reset"):
        ToyEnv("gap_cover").step(0)
    with pytest.raises(ConfigError, match="unknown variation"):
        ToyEnv("gap_cover", variation="wet")


def test_variations_change_the_frames():
    frames = {v: make_env("table_uncover", variation=v).reset(seed=5)[0] for v in VARIATIONS}
    for v in ("size", "material"):
        assert not np.array_equal(frames[v], frames["default"])
