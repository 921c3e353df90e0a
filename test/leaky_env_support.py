"""A toy environment that carries state from episode to episode within a process, as
PyBullet does (sim_bridge/env.py), for the tests of ``fresh_process_per_trial``
(test_eval_harness, test_eval_ray). Spawned workers import it by name.
"""

from __future__ import annotations

from remobot_ros.eval.episodes import fresh_process_per_trial
from remobot_ros.eval.toy import ToyEnv
from remobot_ros.primitives import Primitive, parse_primitive

#: toy envs made in this process
MADE_HERE: list[int] = []


def _leaky(task: str, variation: str) -> ToyEnv:
    """The first env a process makes is the toy's own; every later one turns body moves
    into ``release`` (a leaked state), so its episode differs."""
    MADE_HERE.append(1)
    env = ToyEnv(task, variation=variation)
    if len(MADE_HERE) > 1:
        original = env.step

        def step(primitive):  # type: ignore[no-untyped-def]
            action = parse_primitive(primitive)
            return original(Primitive.RELEASE if action.is_body else action)

        env.step = step  # type: ignore[method-assign]
    return env


def leaky_env(task: str, variation: str = "default") -> ToyEnv:
    return _leaky(task, variation)


@fresh_process_per_trial
def fresh_leaky_env(task: str, variation: str = "default") -> ToyEnv:
    return _leaky(task, variation)


@fresh_process_per_trial(preload=("preload_probe_support",))
def fresh_probed_env(task: str, variation: str = "default") -> ToyEnv:
    """The plain toy, after the import its fork server is asked to do once."""
    import preload_probe_support  # noqa: F401  (as the simulator imports pybullet)

    return ToyEnv(task, variation=variation)


@fresh_process_per_trial
def fresh_unprobed_env(task: str, variation: str = "default") -> ToyEnv:
    """The same without ``preload``: each trial's process imports the module itself."""
    import preload_probe_support  # noqa: F401

    return ToyEnv(task, variation=variation)
