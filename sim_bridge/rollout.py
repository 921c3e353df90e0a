"""Expert episodes: run them, measure them, record the successful ones as bags.

``run_episode(env, expert, seed=...)`` plays one episode to its end;
``record_demos(task=..., count=..., out=...)`` tries seeds in order and writes a
bag (DESIGN.md layout, via :class:`remobot_ros.bags.DemoWriter`) for each
success until ``count`` bags exist. Time stamps are simulated, so a recording is
reproducible: step ``k``'s image at ``t_k = START + k * period``, its command at
``t_k + 1 ms`` and its acknowledgement at ``t_k + 0.9 * period``; the frame
after the last primitive closes the bag.
"""

from __future__ import annotations

import logging
import shutil
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from remobot_ros.errors import ConfigError
from remobot_ros.primitives import Primitive
from sim_bridge.config import SimConfig
from sim_bridge.env import SimEnv, make_env
from sim_bridge.experts import make_expert

log = logging.getLogger(__name__)
START_NS = 1_000_000_000
COMMAND_DELAY_NS = 1_000_000


@dataclass
class Episode:
    """One finished episode: its actions, per-step infos and (optionally) frames.

    ``frames``: (T + 1) body camera images, (H, W, 3) uint8 each, when kept.
    """

    task: str
    variation: str
    seed: int
    actions: list[str] = field(default_factory=list)
    infos: list[dict[str, Any]] = field(default_factory=list)
    frames: list[np.ndarray] = field(default_factory=list)
    wall_s: float = 0.0

    @property
    def success(self) -> bool:
        return bool(self.infos and self.infos[-1]["success"])

    @property
    def length(self) -> int:
        return len(self.actions)

    def summary(self) -> dict[str, Any]:
        last = self.infos[-1] if self.infos else {}
        return {
            "seed": self.seed,
            "success": self.success,
            "steps": self.length,
            "stages": last.get("stages", {}),
            "cloth_ok": last.get("cloth_ok", True),
            "grasps": self.actions.count(Primitive.GRASP.wire_name),
            "noops": sum(1 for i in self.infos if i["noop"]),
            "wall_s": round(self.wall_s, 2),
        }


def run_episode(
    env: SimEnv,
    *,
    seed: int,
    keep_frames: bool = False,
    on_step: Callable[[int, dict[str, Any]], None] | None = None,
) -> Episode:
    """Play the task's scripted expert from ``env.reset(seed=seed)`` to the episode's end."""
    start = time.perf_counter()
    obs, info = env.reset(seed=seed)
    expert = make_expert(env.task)
    expert.reset(env)
    episode = Episode(task=env.task, variation=env.variation, seed=seed)
    if keep_frames:
        episode.frames.append(obs)
    done = False
    while not done:
        primitive = expert.act(env)
        obs, _reward, terminated, truncated, info = env.step(primitive)
        episode.actions.append(primitive.wire_name)
        episode.infos.append(info)
        if keep_frames:
            episode.frames.append(obs)
        if on_step is not None:
            on_step(len(episode.actions), info)
        done = terminated or truncated
    episode.wall_s = time.perf_counter() - start
    return episode


def write_bag(episode: Episode, bag_dir: Path, *, config: SimConfig) -> None:
    """Write ``episode`` (with frames) as one demonstration bag at ``bag_dir``."""
    from remobot_ros.bags import DemoWriter, EpisodeFacts

    period = round(config.primitive_period_s * 1e9)
    facts = EpisodeFacts(
        task=episode.task,
        seed=episode.seed,
        source="scripted",
        variation=episode.variation,
        success=None,
        extra={"steps": episode.length, "simulator": "sim_bridge", "period_ns": period},
    )
    with DemoWriter(bag_dir, facts=facts) as writer:
        for k, name in enumerate(episode.actions):
            t0 = START_NS + k * period
            writer.write_image(episode.frames[k], t0)
            writer.write_command(name, t0 + COMMAND_DELAY_NS)
            writer.write_executed(name, t0 + int(0.9 * period))
        writer.write_image(episode.frames[-1], START_NS + episode.length * period)
        writer.set_success(episode.success)


def record_demos(
    *,
    task: str,
    count: int,
    out: str | Path,
    variation: str = "default",
    config: SimConfig | None = None,
    start_seed: int = 0,
    max_tries: int | None = None,
    overwrite: bool = False,
) -> list[dict[str, Any]]:
    """Record ``count`` successful expert demonstrations of ``task`` into ``out``.

    Seeds are tried in order from ``start_seed``; failures are skipped (and
    listed). Bags are named ``<task>_seed<NNNN>``. Returns one summary per tried
    seed (``recorded`` says which were written).
    """
    if count < 1:
        raise ConfigError(f"count must be >= 1, got {count!r}")
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    config = config if config is not None else SimConfig()
    env = make_env(task, variation=variation, config=config)
    tries = max_tries if max_tries is not None else 3 * count
    summaries: list[dict[str, Any]] = []
    recorded = 0
    try:
        for seed in range(start_seed, start_seed + tries):
            if recorded >= count:
                break
            bag_dir = out / f"{task}_seed{seed:04d}"
            if bag_dir.exists():
                if not overwrite:
                    log.info("%s exists; kept", bag_dir)
                    recorded += 1
                    summaries.append({"seed": seed, "recorded": True, "kept": True})
                    continue
                shutil.rmtree(bag_dir)
            episode = run_episode(env, seed=seed, keep_frames=True)
            summary = {**episode.summary(), "recorded": episode.success}
            if episode.success:
                write_bag(episode, bag_dir, config=config)
                recorded += 1
            log.info("%s seed %d: %s", task, seed, summary)
            summaries.append(summary)
    finally:
        env.close()
    if recorded < count:
        log.warning("recorded %d of %d demonstrations in %d tries", recorded, count, tries)
    return summaries


def evaluate_expert(
    *, task: str, seeds: int, variation: str = "default", start_seed: int = 0,
    config: SimConfig | None = None,
) -> dict[str, Any]:  # fmt: skip
    """Success rate and lengths of the expert over ``seeds`` episodes (no frames rendered)."""
    config = config if config is not None else SimConfig(render_observations=False)
    env = make_env(task, variation=variation, config=config)
    episodes = []
    try:
        for seed in range(start_seed, start_seed + seeds):
            episode = run_episode(env, seed=seed)
            log.info("%s/%s seed %d: %s", task, variation, seed, episode.summary())
            episodes.append(episode.summary())
    finally:
        env.close()
    lengths = [e["steps"] for e in episodes if e["success"]]
    return {
        "task": task,
        "variation": variation,
        "seeds": seeds,
        "start_seed": start_seed,
        "successes": sum(e["success"] for e in episodes),
        "success_rate": sum(e["success"] for e in episodes) / max(1, seeds),
        "mean_length": float(np.mean(lengths)) if lengths else None,
        "std_length": float(np.std(lengths)) if lengths else None,
        "episodes": episodes,
    }
