"""One episode of a policy in an environment, and what names an environment factory: the
pieces the runner and the trial workers (:mod:`remobot_ros.eval.executors`) share.

(They live here, below both, so neither imports the other for them.)
"""

from __future__ import annotations

import importlib
import time
from collections.abc import Callable
from typing import Any, TypeVar, overload

import numpy as np

from remobot_ros.errors import ConfigError
from remobot_ros.primitives import parse_primitive


def resolve(spec: str | Callable[..., Any]) -> Callable[..., Any]:
    """A callable from ``"module:attr"`` (or the callable itself)."""
    if callable(spec):
        return spec
    module, _, attr = str(spec).partition(":")
    if not module or not attr:
        raise ConfigError(f"expected 'module:function', got {spec!r}")
    try:
        return getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as exc:
        raise ConfigError(f"cannot load {spec!r}: {exc}") from exc


#: the attribute that marks an environment factory as :func:`fresh_process_per_trial`
FRESH_PROCESS_ATTR = "remobot_fresh_process_per_trial"
_Factory = TypeVar("_Factory", bound=Callable[..., Any])


@overload
def fresh_process_per_trial(factory: _Factory, *, preload: tuple[str, ...] = ()) -> _Factory: ...


@overload
def fresh_process_per_trial(
    factory: None = None, *, preload: tuple[str, ...] = ()
) -> Callable[[_Factory], _Factory]: ...


def fresh_process_per_trial(
    factory: _Factory | None = None, *, preload: tuple[str, ...] = ()
) -> _Factory | Callable[[_Factory], _Factory]:
    """Mark an environment factory whose episodes carry state from one to the next
    within a process: the executors then run each of its trials in a process of its own
    (:mod:`remobot_ros.eval.executors`), so a trial does the same wherever and after
    whatever it runs (the PyBullet simulator: sim_bridge/env.py says why).

    ``preload``: modules the fork server of those processes imports before it forks any
    (``@fresh_process_per_trial(preload=("pybullet",))``): imports each trial would pay
    again, and whose banners would print once per trial. Only modules that hold no
    episode's state at import: the processes fork from that state.
    """
    if isinstance(preload, str):
        raise TypeError(f"fresh_process_per_trial(preload=...) takes a tuple, got {preload!r}")
    names = tuple(preload)
    for name in names:
        if not isinstance(name, str) or not name or name.startswith("."):
            raise TypeError(
                f"fresh_process_per_trial(preload=...) takes absolute module names, got {name!r}"
            )

    def mark(f: _Factory) -> _Factory:
        setattr(f, FRESH_PROCESS_ATTR, names)
        return f

    return mark if factory is None else mark(factory)


def needs_fresh_process(spec: str | Callable[..., Any]) -> bool:
    """Whether the factory named by ``spec`` is marked :func:`fresh_process_per_trial`."""
    return getattr(resolve(spec), FRESH_PROCESS_ATTR, None) is not None


def fresh_process_preload(spec: str | Callable[..., Any]) -> tuple[str, ...]:
    """The modules the factory named by ``spec`` asks the fork server to import (its
    :func:`fresh_process_per_trial` ``preload``; empty when unmarked)."""
    return tuple(getattr(resolve(spec), FRESH_PROCESS_ATTR, None) or ())


def run_episode(
    env: Any,
    policy: Any,
    encoder: Any,
    *,
    seed: int,
    max_steps: int,
    stages: tuple[str, ...],
    on_step: Callable[[int, np.ndarray, dict[str, Any], str | None], None] | None = None,
) -> dict[str, Any]:
    """One episode: encode each frame, act, step, until terminated or truncated.

    ``on_step(step, obs, info, primitive)`` sees each state: step 0 after the reset
    (primitive None), then each primitive's wire name with the state it led to
    (``remobot eval replay`` draws them).

    Returns:
        ``{"seed", "stages" {name: bool}, "success", "steps", "terminated",
        "truncated", "actions" [wire names], "wall_s"}``. A stage counts once reached.

    Raises:
        ConfigError: the environment reports stages other than ``stages``.
    """
    start = time.perf_counter()
    policy.reset()
    obs, info = env.reset(seed=seed)
    reached = dict.fromkeys(stages, False)

    def merge(info: dict[str, Any]) -> None:
        got = info.get("stages", {})
        if set(got) != set(stages):
            raise ConfigError(f"environment stages {sorted(got)} differ from the task's {stages}")
        for name in stages:
            reached[name] = reached[name] or bool(got[name])

    merge(info)
    if on_step is not None:
        on_step(0, obs, info, None)
    actions: list[str] = []
    terminated = truncated = False
    while not (terminated or truncated):
        if len(actions) >= max_steps:
            truncated = True
            break
        feature = encoder.encode(np.asarray(obs)[None])[0]
        action = parse_primitive(policy.act(feature))
        obs, _reward, terminated, truncated, info = env.step(int(action))
        terminated, truncated = bool(terminated), bool(truncated)
        actions.append(action.wire_name)
        merge(info)
        if on_step is not None:
            on_step(len(actions), obs, info, action.wire_name)
    success = bool(info.get("success", False)) or reached[stages[-1]]
    reached[stages[-1]] = success
    return {
        "seed": int(seed),
        "stages": reached,
        "success": success,
        "steps": len(actions),
        "terminated": terminated,
        "truncated": truncated,
        "actions": actions,
        "wall_s": round(time.perf_counter() - start, 4),
    }
