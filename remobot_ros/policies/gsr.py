"""GSR (Yin et al., "Offline Imitation Learning Through Graph Search and Retrieval",
2024) on the run's features: a baseline of the paper.

The paper: GSR "organizes the dataset into a graph and performs graph search to estimate
the values of different behaviors. A retrieval procedure is then applied to identify the
best behavior for each state, followed by behavior cloning to learn that behavior ...
cloned via an MLP". Here, on the demonstration rows:

1. **Graph.** A node per demonstration row (state). Each row ``i`` has its own
   transition, with its action, to the next row of its episode; an episode's last row
   leads to the goal (every demonstration is a success). States are *linked* when
   their features are near: each row's ``neighbours`` nearest rows (Euclidean distance
   on the features), kept where the distance is at most a threshold chosen from the
   data, ``link_scale`` times the median distance between consecutive rows of an
   episode (one typical step); links are made symmetric. A linked state is treated as
   the same state: from ``i`` the robot may take any linked row's transition.
2. **Graph search.** ``d(i)``, the fewest steps from ``i`` to the goal, solves
   ``d(i) = 1 + min over j in {i} + links(i) of d(next(j))`` (``d(goal) = 0``): a
   breadth-first search backwards from the goal (unit costs, so it is Dijkstra's
   order). The value is ``gamma ** d(i)``.
3. **Retrieval.** The best behaviour of ``i`` is the action of the row ``j`` among
   ``{i} + links(i)`` whose successor has the best value (fewest steps); ties keep
   ``i``'s own action, then the nearest row, then the lower row.
4. **Cloning.** :class:`~remobot_ros.policies.bc.BCPolicy` (an MLP, as the paper says)
   is trained on the features and these relabelled actions.

The graph and the relabelling are plain numpy; the checkpoint is cached
(:mod:`.checkpoints`) though it trains in seconds, so every learned method behaves alike.
"""

from __future__ import annotations

import json
import math
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from remobot_ros.config import option, validate
from remobot_ros.errors import ConfigError, DatasetError
from remobot_ros.policies.bc import BCPolicy
from remobot_ros.policies.checkpoints import (
    EpochProgress,
    cached_training,
    content_digest,
    training_key,
)
from remobot_ros.policies.registry import MethodSpec

#: bump when the graph, the relabelling or the cloning changes
VERSION = 1
#: the goal node's index in :func:`steps_to_goal`'s successor arrays
GOAL = -1


@dataclass(frozen=True, kw_only=True)
class GsrOptions:
    """GSR's options (the ``gsr`` group: ``--gsr.neighbours``, ``gsr.link_scale``, ...)."""

    neighbours: int = option(5, "GSR: nearest states considered for links", minimum=0)
    link_scale: float = option(
        0.5, "GSR: link threshold in median consecutive-step distances, >= 0"
    )
    gamma: float = option(0.99, "GSR: discount of the steps-to-goal value, in (0, 1]")
    hidden: int = option(128, "GSR: hidden units of the cloned MLP", minimum=1)
    epochs: int = option(60, "GSR: training epochs of the MLP", minimum=1)
    lr: float = option(1e-3, "GSR: Adam learning rate of the MLP, > 0")

    def __post_init__(self) -> None:
        validate(self)
        if not (math.isfinite(self.link_scale) and self.link_scale >= 0):
            raise ConfigError(f"GsrOptions.link_scale must be >= 0, got {self.link_scale!r}")
        if not (math.isfinite(self.gamma) and 0 < self.gamma <= 1):
            raise ConfigError(f"GsrOptions.gamma must be in (0, 1], got {self.gamma!r}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"GsrOptions.lr must be > 0, got {self.lr!r}")


# --- the graph -------------------------------------------------------------------------
def successors(episodes: np.ndarray) -> np.ndarray:
    """(N,) the row each row's own transition leads to: the next row of its episode, or
    :data:`GOAL` for an episode's last row."""
    ep = np.asarray(episodes, dtype=np.int64)
    nxt = np.arange(1, len(ep) + 1)
    last = np.r_[ep[1:] != ep[:-1], True]
    nxt[last] = GOAL
    return nxt


def _distances(features: np.ndarray) -> np.ndarray:
    """(N, N) float64 Euclidean distances between the rows of (N, D) features."""
    x = np.asarray(features, dtype=np.float64)
    sq = (x * x).sum(axis=1)
    d2 = sq[:, None] + sq[None, :] - 2.0 * (x @ x.T)
    np.fill_diagonal(d2, 0.0)
    return np.sqrt(np.maximum(d2, 0.0))


def link_threshold(dist: np.ndarray, episodes: np.ndarray, scale: float) -> float:
    """``scale`` times the median distance between consecutive rows of an episode (the
    median over the non-zero ones; 0 when every step is zero)."""
    nxt = successors(episodes)
    rows = np.flatnonzero(nxt != GOAL)
    steps = dist[rows, nxt[rows]]
    steps = steps[steps > 0]
    return float(scale * np.median(steps)) if len(steps) else 0.0


def links(dist: np.ndarray, *, neighbours: int, threshold: float) -> list[np.ndarray]:
    """Each row's linked rows (sorted, itself excluded): its ``neighbours`` nearest rows
    within ``threshold``, made symmetric.

    Args:
        dist: (N, N) distances.
    """
    n = len(dist)
    pairs: set[tuple[int, int]] = set()
    if neighbours > 0 and n > 1:
        for i in range(n):
            order = np.argsort(dist[i], kind="stable")
            near = [int(j) for j in order if j != i][:neighbours]
            for j in near:
                if dist[i, j] <= threshold:
                    pairs.add((min(i, j), max(i, j)))
    out: list[list[int]] = [[] for _ in range(n)]
    for i, j in sorted(pairs):
        out[i].append(j)
        out[j].append(i)
    return [np.array(sorted(o), dtype=np.int64) for o in out]


def steps_to_goal(successor: np.ndarray, linked: list[np.ndarray]) -> np.ndarray:
    """(N,) the fewest steps from each row to the goal (module doc, step 2): a backward
    breadth-first search from the goal; -1 where the goal cannot be reached.

    Args:
        successor: (N,) each row's own transition (:func:`successors`; :data:`GOAL`).
        linked: each row's linked rows (:func:`links`).
    """
    n = len(successor)
    # predecessors[t]: rows that can reach t in one step (t == n stands for the goal)
    predecessors: list[list[int]] = [[] for _ in range(n + 1)]
    for i in range(n):
        for j in (i, *linked[i].tolist()):
            t = int(successor[j])
            predecessors[n if t == GOAL else t].append(i)
    d = np.full(n + 1, -1, dtype=np.int64)
    d[n] = 0
    queue = deque([n])
    while queue:
        t = queue.popleft()
        for i in predecessors[t]:
            if d[i] < 0:
                d[i] = d[t] + 1
                queue.append(i)
    return d[:n]


def best_behaviour(
    successor: np.ndarray, linked: list[np.ndarray], d: np.ndarray, dist: np.ndarray
) -> np.ndarray:
    """(N,) for each row, the row whose action it takes (module doc, step 3)."""
    n = len(successor)

    def after(j: int) -> int:
        t = int(successor[j])
        return 0 if t == GOAL else int(d[t]) if d[t] >= 0 else n + 1

    chosen = np.arange(n)
    for i in range(n):
        candidates = [(after(i), 0, 0.0, i)]
        candidates += [(after(j), 1, float(dist[i, j]), j) for j in linked[i].tolist()]
        chosen[i] = min(candidates)[3]
    return chosen


@dataclass(frozen=True)
class Relabelled:
    """The graph search's result over N rows: ``actions`` (N,) the best behaviour's
    primitive id, ``source`` (N,) the row it came from, ``steps`` (N,) steps to the
    goal, ``values`` (N,) ``gamma ** steps``, the link ``threshold`` and ``links``."""

    actions: np.ndarray
    source: np.ndarray
    steps: np.ndarray
    values: np.ndarray
    threshold: float
    links: int


def relabel(
    features: np.ndarray, actions: np.ndarray, episodes: np.ndarray, options: GsrOptions
) -> Relabelled:
    """Steps 1-3 of the module doc on (N, D) features, (N,) actions, (N,) episode ids."""
    dist = _distances(features)
    threshold = link_threshold(dist, episodes, options.link_scale)
    linked = links(dist, neighbours=options.neighbours, threshold=threshold)
    nxt = successors(episodes)
    d = steps_to_goal(nxt, linked)
    source = best_behaviour(nxt, linked, d, dist)
    return Relabelled(
        actions=np.asarray(actions, dtype=np.int64)[source],
        source=source,
        steps=d,
        values=np.where(d >= 0, options.gamma ** d.astype(np.float64), 0.0),
        threshold=threshold,
        links=sum(len(x) for x in linked) // 2,
    )


# --- the trained policy ----------------------------------------------------------------
_BC_ARRAYS = ("mean", "scale", "w1", "b1", "w2", "b2")


class GsrTrained:
    """What training returns (numpy only: pickled to the trial workers).

    Attributes:
        policy: the cloned :class:`~remobot_ros.policies.bc.BCPolicy`.
        relabelled: (N,) the actions it was cloned on.
        steps: (N,) the graph's steps to the goal.
        threshold, links: the link threshold and the number of links.
        checkpoint: the checkpoint's file name (None: not cached).
        loaded: whether it was loaded from the cache rather than trained.
    """

    def __init__(
        self,
        *,
        policy: BCPolicy,
        relabelled: np.ndarray,
        steps: np.ndarray,
        threshold: float,
        links: int,
        checkpoint: str | None = None,
        loaded: bool = False,
    ) -> None:
        self.policy = policy
        self.relabelled, self.steps = relabelled, steps
        self.threshold, self.links = float(threshold), int(links)
        self.checkpoint = checkpoint
        self.loaded = loaded

    def describe(self) -> dict[str, Any]:
        """What identifies the training in run.json."""
        return {
            "checkpoint": self.checkpoint,
            "train_loss_first_last": [self.policy.losses[0], self.policy.losses[-1]],
            "links": self.links,
        }

    def save(self, path: Path) -> None:
        """One ``.npz`` (no pickles)."""
        arrays = {k: getattr(self.policy, k) for k in _BC_ARRAYS}
        meta = json.dumps(
            {"losses": self.policy.losses, "threshold": self.threshold, "links": self.links}
        )
        with open(path, "wb") as fh:
            np.savez(
                fh, relabelled=self.relabelled, steps=self.steps, meta=np.array(meta), **arrays
            )

    @classmethod
    def load(cls, path: Path) -> GsrTrained:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            policy = BCPolicy(**{k: z[k] for k in _BC_ARRAYS}, losses=meta["losses"])
            return cls(
                policy=policy,
                relabelled=z["relabelled"],
                steps=z["steps"],
                threshold=meta["threshold"],
                links=meta["links"],
            )


def fit(
    features: np.ndarray,
    actions: np.ndarray,
    episodes: np.ndarray,
    options: GsrOptions,
    *,
    seed: int = 0,
    progress: bool = False,
) -> GsrTrained:
    """Relabel (module doc) and clone; deterministic for a seed (``progress``: one line
    with the MLP's last loss when done).

    Raises:
        DatasetError: arrays of mismatched shapes.
    """
    x = np.asarray(features, dtype=np.float32)
    ep = np.asarray(episodes, dtype=np.int64)
    if x.ndim != 2 or len(x) == 0 or np.shape(actions) != (len(x),) or ep.shape != (len(x),):
        raise DatasetError(
            f"GSR needs (N, D) features, (N,) actions and (N,) episodes, got {x.shape}, "
            f"{np.shape(actions)}, {ep.shape}"
        )
    meter = EpochProgress("gsr", options.epochs, enabled=progress)
    graph = relabel(x, actions, ep, options)
    policy = BCPolicy.fit(
        x, graph.actions, hidden=options.hidden, epochs=options.epochs, lr=options.lr, seed=seed
    )
    meter.update(options.epochs, policy.losses[-1])
    meter.close()
    return GsrTrained(
        policy=policy,
        relabelled=graph.actions,
        steps=graph.steps,
        threshold=graph.threshold,
        links=graph.links,
    )


def train(
    demos: Any,
    options: GsrOptions,
    *,
    seed: int = 0,
    cache_dir: Any = None,
    progress: bool = False,
) -> GsrTrained:
    """Build the graph, relabel and clone, or load the checkpoint of the same data,
    options and seed from ``cache_dir``."""
    data = content_digest(demos.features, demos.actions, demos.episodes, demos.steps)
    key, made_of = training_key("gsr", version=VERSION, data=data, options=options, seed=seed)
    prov = getattr(demos, "provenance", {}) or {}
    trained, path, loaded = cached_training(
        cache_dir,
        method="gsr",
        key=key,
        made_of=made_of,
        fit=lambda: fit(
            demos.features, demos.actions, demos.episodes, options, seed=seed, progress=progress
        ),
        save=lambda t, p: t.save(p),
        load=GsrTrained.load,
        suffix="npz",
        provenance={k: prov[k] for k in ("bags", "episodes_used", "source") if k in prov},
    )
    trained.checkpoint = path.name if path is not None else None
    trained.loaded = loaded
    return trained


def make(demos: Any, options: GsrOptions, trained: GsrTrained) -> BCPolicy:
    """The cloned MLP (it has no memory to reset)."""
    return trained.policy


SPEC = MethodSpec(
    name="gsr",
    title="GSR",
    options="gsr",
    config=GsrOptions,
    make=make,
    train=train,
    summary="graph search over the demonstration states, best behaviours cloned by an MLP",
)
