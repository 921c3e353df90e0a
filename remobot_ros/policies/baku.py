"""BAKU (Haldar et al., "BAKU: An Efficient Transformer for Multi-Task Policy Learning",
2024) on the run's features, for discrete primitives: a baseline of the paper.

The paper's configuration: the last ``h = 5`` observations ``s_{t-h+1..t}`` go through a
causal transformer trunk, and an action head predicts a chunk of ``h`` actions
``a_t..a_{t+h-1}``; only the chunk's first action is executed. BAKU's head is a Gaussian
mixture over continuous actions; our actions are discrete primitives, so the head here
is a categorical distribution (``NUM_PRIMITIVES`` logits) per chunk step.

* Input: the run's (D,) features, standardised with the demonstrations' mean and
  standard deviation, projected to ``width`` and given a learned position embedding.
  At the start of an episode the window is padded by repeating its first feature.
* Trunk: ``layers`` pre-norm transformer layers (``heads`` heads, feed-forward
  ``4 * width``, GELU), causal: position ``p`` sees positions ``<= p`` only.
* Head: from every position's output, an MLP to ``h`` x ``NUM_PRIMITIVES`` logits, the
  chunk starting at that position's time step (BAKU's action chunking at every step).
* Training: cross-entropy over all chunk steps of all real (not padded) positions;
  targets past the episode's end are masked. AdamW, seeded (torch and numpy),
  deterministic algorithms; the checkpoint is cached (:mod:`.checkpoints`).
* Acting: greedy (argmax) on the first chunk step of the last position; the history is
  cleared by ``reset()``.
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from remobot_ros.config import option, validate
from remobot_ros.errors import ConfigError, DatasetError
from remobot_ros.policies.checkpoints import (
    EpochProgress,
    cached_training,
    content_digest,
    training_key,
)
from remobot_ros.policies.registry import MethodSpec
from remobot_ros.policies.vinn import _as_feature
from remobot_ros.primitives import NUM_PRIMITIVES

#: bump when the training or the network changes (old checkpoints are then retrained)
VERSION = 1


@dataclass(frozen=True, kw_only=True)
class BakuOptions:
    """BAKU's options (the ``baku`` group: ``--baku.history``, ``baku.epochs``, ...)."""

    history: int = option(
        5, "BAKU: observations in the window and actions per chunk (the paper's h)", minimum=1
    )
    width: int = option(64, "BAKU: transformer width (a multiple of heads)", minimum=4)
    layers: int = option(2, "BAKU: transformer layers", minimum=1)
    heads: int = option(4, "BAKU: attention heads", minimum=1)
    dropout: float = option(0.1, "BAKU: dropout in the trunk, in [0, 1)")
    epochs: int = option(60, "BAKU: training epochs", minimum=1)
    batch_size: int = option(64, "BAKU: windows per mini-batch", minimum=1)
    lr: float = option(1e-3, "BAKU: AdamW learning rate, > 0")
    weight_decay: float = option(1e-4, "BAKU: AdamW weight decay, >= 0")

    def __post_init__(self) -> None:
        validate(self)
        if self.width % self.heads:
            raise ConfigError(
                f"BakuOptions.width must be a multiple of heads, got width={self.width!r} "
                f"heads={self.heads!r}"
            )
        if not (math.isfinite(self.dropout) and 0.0 <= self.dropout < 1.0):
            raise ConfigError(f"BakuOptions.dropout must be in [0, 1), got {self.dropout!r}")
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"BakuOptions.lr must be > 0, got {self.lr!r}")
        if not (math.isfinite(self.weight_decay) and self.weight_decay >= 0):
            raise ConfigError(f"BakuOptions.weight_decay must be >= 0, got {self.weight_decay!r}")


# --- data ------------------------------------------------------------------------------
def chunk_windows(episodes: np.ndarray, history: int) -> tuple[np.ndarray, ...]:
    """The training windows of every row, in row order.

    Args:
        episodes: (N,) episode ids; an episode's rows are contiguous and in order.
        history: ``h``, the window length and the chunk length.

    Returns:
        ``inputs`` (N, h) row indices of each window (the row last; padded at an
        episode's start with its first row), ``real`` (N, h) bool (position not
        padding), ``targets`` (N, h, h) row indices of each position's chunk of actions
        and ``valid`` (N, h, h) bool (a real position and a target within its episode).
    """
    ep = np.asarray(episodes, dtype=np.int64)
    n = len(ep)
    row = np.arange(n)
    boundary = np.r_[True, ep[1:] != ep[:-1]]
    start = np.maximum.accumulate(np.where(boundary, row, 0))
    end_mark = np.r_[ep[1:] != ep[:-1], True]
    end = np.minimum.accumulate(np.where(end_mark, row, n)[::-1])[::-1]
    offsets = np.arange(history) - (history - 1)  # -(h-1) .. 0
    times = row[:, None] + offsets[None, :]  # (N, h) the time of each position
    real = times >= start[:, None]
    inputs = np.maximum(times, start[:, None])
    targets = inputs[:, :, None] + np.arange(history)[None, None, :]
    valid = real[:, :, None] & (targets <= end[:, None, None])
    return inputs, real, np.minimum(targets, end[:, None, None]), valid


# --- the network (torch, imported lazily) ----------------------------------------------
def _network(dim: int, options: BakuOptions) -> Any:
    """The causal transformer: (B, h, D) standardised features -> (B, h, h, C) logits."""
    import torch
    from torch import nn

    class Net(nn.Module):
        def __init__(self) -> None:
            super().__init__()
            h, w = options.history, options.width
            self.history = h
            self.inp = nn.Linear(dim, w)
            self.pos = nn.Parameter(torch.randn(h, w) * 0.02)
            layer = nn.TransformerEncoderLayer(
                w,
                options.heads,
                4 * w,
                options.dropout,
                activation="gelu",
                batch_first=True,
                norm_first=True,
            )
            self.trunk = nn.TransformerEncoder(layer, options.layers, enable_nested_tensor=False)
            self.norm = nn.LayerNorm(w)
            self.head = nn.Sequential(nn.Linear(w, w), nn.GELU(), nn.Linear(w, h * NUM_PRIMITIVES))

        def forward(self, x: Any) -> Any:
            b, h, _ = x.shape
            z = self.inp(x) + self.pos[:h]
            causal = torch.triu(torch.full((h, h), float("-inf")), diagonal=1)
            z = self.trunk(z, mask=causal, is_causal=True)
            return self.head(self.norm(z)).view(b, h, self.history, NUM_PRIMITIVES)

    return Net()


@contextlib.contextmanager
def _deterministic() -> Iterator[None]:
    """``torch.use_deterministic_algorithms(True)`` for the block, restored after."""
    import torch

    before = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        yield
    finally:
        torch.use_deterministic_algorithms(before)


class BakuTrained:
    """What training returns (pickled to the trial workers: numpy only).

    Attributes:
        options: the :class:`BakuOptions` it was trained with.
        mean, scale: (D,) float32 feature standardisation.
        weights: the network's state (name -> float32 array).
        losses: mean masked cross-entropy per epoch.
        checkpoint: the checkpoint's file name (None: not cached).
        loaded: whether it was loaded from the cache rather than trained.
    """

    def __init__(
        self,
        *,
        options: BakuOptions,
        mean: np.ndarray,
        scale: np.ndarray,
        weights: dict[str, np.ndarray],
        losses: list[float],
        checkpoint: str | None = None,
        loaded: bool = False,
    ) -> None:
        self.options = options
        self.mean, self.scale = mean, scale
        self.weights = weights
        self.losses = [float(x) for x in losses]
        self.checkpoint = checkpoint
        self.loaded = loaded

    @property
    def dim(self) -> int:
        return int(self.mean.shape[0])

    def network(self) -> Any:
        """The torch module with these weights, in eval mode."""
        import torch

        net = _network(self.dim, self.options)
        net.load_state_dict({k: torch.from_numpy(v.copy()) for k, v in self.weights.items()})
        return net.eval()

    def describe(self) -> dict[str, Any]:
        """What identifies the training in run.json: the checkpoint and the losses."""
        return {
            "checkpoint": self.checkpoint,
            "train_loss_first_last": [self.losses[0], self.losses[-1]],
        }

    def save(self, path: Path) -> None:
        """One ``.npz`` (no pickles): the weights, the standardisation, the losses."""
        arrays: dict[str, Any] = {f"w.{k}": v for k, v in self.weights.items()}
        meta = json.dumps({"dim": self.dim, "losses": self.losses})
        with open(path, "wb") as fh:
            np.savez(fh, mean=self.mean, scale=self.scale, meta=np.array(meta), **arrays)

    @classmethod
    def load(cls, path: Path, options: BakuOptions) -> BakuTrained:
        with np.load(path, allow_pickle=False) as z:
            meta = json.loads(str(z["meta"]))
            weights = {k[2:]: z[k] for k in z.files if k.startswith("w.")}
            trained = cls(
                options=options,
                mean=z["mean"],
                scale=z["scale"],
                weights=weights,
                losses=meta["losses"],
            )
        trained.network()  # a file of another shape fails here, and is retrained
        return trained


def fit(
    features: np.ndarray,
    actions: np.ndarray,
    episodes: np.ndarray,
    options: BakuOptions,
    *,
    seed: int = 0,
    progress: bool = False,
) -> BakuTrained:
    """Train on (N, D) features, (N,) action ids and (N,) episode ids (module doc);
    the same seed gives the same weights.

    Raises:
        DatasetError: arrays of the wrong shapes, or action ids out of range.
    """
    import torch

    x = np.asarray(features, dtype=np.float32)
    y = np.asarray(actions, dtype=np.int64)
    ep = np.asarray(episodes, dtype=np.int64)
    if x.ndim != 2 or len(x) == 0 or y.shape != (len(x),) or ep.shape != (len(x),):
        raise DatasetError(
            f"BAKU needs (N, D) features, (N,) actions and (N,) episodes, got {x.shape}, "
            f"{y.shape}, {ep.shape}"
        )
    if y.min() < 0 or y.max() >= NUM_PRIMITIVES:
        raise DatasetError(
            f"action ids must be in 0..{NUM_PRIMITIVES - 1}, got {y.min()}..{y.max()}"
        )
    mean = x.mean(axis=0)
    scale = np.maximum(x.std(axis=0), 1e-6).astype(np.float32)
    xs = torch.from_numpy((x - mean) / scale)
    inputs, _, targets, valid = chunk_windows(ep, options.history)
    windows = torch.from_numpy(inputs)
    target_actions = torch.from_numpy(y[targets])
    mask = torch.from_numpy(valid.astype(np.float32))
    rng = np.random.default_rng(seed)
    torch.manual_seed(seed)
    meter = EpochProgress("baku", options.epochs, enabled=progress)
    losses: list[float] = []
    with _deterministic():
        net = _network(x.shape[1], options)
        opt = torch.optim.AdamW(net.parameters(), lr=options.lr, weight_decay=options.weight_decay)
        net.train()
        for epoch in range(options.epochs):
            order = torch.from_numpy(rng.permutation(len(x)))
            total, weight = 0.0, 0.0
            for start in range(0, len(x), options.batch_size):
                idx = order[start : start + options.batch_size]
                logits = net(xs[windows[idx]])
                ce = torch.nn.functional.cross_entropy(
                    logits.reshape(-1, NUM_PRIMITIVES),
                    target_actions[idx].reshape(-1),
                    reduction="none",
                )
                m = mask[idx].reshape(-1)
                loss = (ce * m).sum() / m.sum().clamp(min=1.0)
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float((ce.detach() * m).sum())
                weight += float(m.sum())
            losses.append(total / max(weight, 1.0))
            meter.update(epoch + 1, losses[-1])
        meter.close()
    weights = {k: v.detach().numpy().copy() for k, v in net.state_dict().items()}
    return BakuTrained(options=options, mean=mean, scale=scale, weights=weights, losses=losses)


class BakuPolicy:
    """Acts with the first action of the predicted chunk (module doc).

    Args:
        trained: what :func:`train` returned.
    """

    def __init__(self, trained: BakuTrained) -> None:
        self.trained = trained
        self.net = trained.network()
        self.history: list[np.ndarray] = []
        self._last: dict[str, Any] = {}

    def reset(self) -> None:
        """Forget the episode's observations."""
        self.history = []
        self._last = {}

    def window(self) -> np.ndarray:
        """(h, D) the standardised last ``h`` features, padded with the first."""
        h = self.trained.options.history
        recent = self.history[-h:]
        padded = [recent[0]] * (h - len(recent)) + recent
        return (np.stack(padded) - self.trained.mean) / self.trained.scale

    def act(self, feature: np.ndarray) -> int:
        """``feature``: (D,) -> primitive id (argmax of the chunk's first step)."""
        import torch

        self.history.append(_as_feature(feature, self.trained.dim))
        del self.history[: -self.trained.options.history]
        with torch.no_grad():
            logits = self.net(torch.from_numpy(self.window()[None].astype(np.float32)))
        first = logits[0, -1, 0].numpy()
        action = int(np.argmax(first))
        chunk = logits[0, -1].argmax(dim=-1).tolist()
        self._last = {"chunk": chunk, "action": action, "window": len(self.history)}
        return action

    def explain(self) -> dict[str, Any]:
        """The last decision: the predicted chunk (ids) and the executed action."""
        return dict(self._last)


def train(
    demos: Any,
    options: BakuOptions,
    *,
    seed: int = 0,
    cache_dir: Any = None,
    progress: bool = False,
) -> BakuTrained:
    """Train BAKU on the demonstrations, or load the checkpoint of the same data, options
    and seed from ``cache_dir``."""
    data = content_digest(demos.features, demos.actions, demos.episodes, demos.steps)
    key, made_of = training_key("baku", version=VERSION, data=data, options=options, seed=seed)
    trained, path, loaded = cached_training(
        cache_dir,
        method="baku",
        key=key,
        made_of=made_of,
        fit=lambda: fit(
            demos.features, demos.actions, demos.episodes, options, seed=seed, progress=progress
        ),
        save=lambda t, p: t.save(p),
        load=lambda p: BakuTrained.load(p, options),
        suffix="npz",
        provenance=_provenance(demos),
    )
    trained.checkpoint = path.name if path is not None else None
    trained.loaded = loaded
    return trained


def _provenance(demos: Any) -> dict[str, Any]:
    prov = getattr(demos, "provenance", {}) or {}
    keep = ("bags", "episode_bags", "episodes_used", "source", "task")
    return {k: prov[k] for k in keep if k in prov}


def make(demos: Any, options: BakuOptions, trained: BakuTrained) -> BakuPolicy:
    """A fresh policy with an empty history."""
    return BakuPolicy(trained)


SPEC = MethodSpec(
    name="baku",
    title="BAKU",
    options="baku",
    config=BakuOptions,
    make=make,
    train=train,
    summary="a causal transformer over the last 5 features predicting a chunk of 5 actions",
)
