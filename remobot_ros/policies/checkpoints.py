"""Trained weights of the learned methods, cached so that an evaluation trains once.

A method that trains for minutes (BAKU, Diffusion Policy, VINN's BYOL encoder) calls
:func:`cached_training`: the checkpoint is keyed by what the training depends on, so a
second run on the same demonstrations and options loads it instead of training:

* the method's name and its training code's ``version`` (bump it when the training
  changes),
* the demonstrations' content: a SHA-256 over the arrays the method trains on (the
  features or frames, actions, episode ids and steps), which follows the bags'
  digests, the demonstrations used and the encoder,
* the options (every field, as JSON) and the seed.

Files live in ``cache_dir`` (an evaluation passes ``<out>/checkpoints/``) as
``<method>-<key[:16]>.<suffix>`` with a ``.json`` beside it saying what the key was
made of (bags, episodes, options, seed, training time); both are written atomically,
so a crash leaves no half-written checkpoint. ``cache_dir=None`` trains every time.

:class:`EpochProgress` is the progress line a training shows (``progress=True``).
"""

from __future__ import annotations

import hashlib
import json
import logging
import os
import time
from collections.abc import Callable, Mapping
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from remobot_ros.atomic import atomic_path, write_json
from remobot_ros.config import to_dict
from remobot_ros.errors import ConfigError
from remobot_ros.progress import ProgressLine

log = logging.getLogger(__name__)
T = TypeVar("T")


def content_digest(*arrays: np.ndarray) -> str:
    """SHA-256 (hex) over the arrays' dtypes, shapes and bytes, in order."""
    h = hashlib.sha256()
    for a in arrays:
        arr = np.ascontiguousarray(a)
        h.update(f"{arr.dtype.str}{arr.shape}".encode())
        h.update(arr.tobytes())
    return h.hexdigest()


def training_key(
    method: str,
    *,
    version: int,
    data: str,
    options: Any,
    seed: int,
) -> tuple[str, dict[str, Any]]:
    """The cache key (hex SHA-256) and the JSON-ready description it was made of.

    Args:
        method: the registered method's name.
        version: the method's training version (bump on any change to the training).
        data: :func:`content_digest` of what the method trains on.
        options: the method's options dataclass (or a mapping).
        seed: the training seed.
    """
    opts = dict(options) if isinstance(options, Mapping) else to_dict(options)
    made_of = {
        "method": method,
        "version": int(version),
        "data_sha256": data,
        "options": opts,
        "seed": int(seed),
    }
    key = hashlib.sha256(json.dumps(made_of, sort_keys=True, default=str).encode()).hexdigest()
    return key, made_of


def cached_training(
    cache_dir: str | os.PathLike[str] | None,
    *,
    method: str,
    key: str,
    made_of: Mapping[str, Any],
    fit: Callable[[], T],
    save: Callable[[T, Path], None],
    load: Callable[[Path], T],
    suffix: str = "pt",
    provenance: Mapping[str, Any] | None = None,
) -> tuple[T, Path | None, bool]:
    """Load the checkpoint of ``key`` from ``cache_dir``, or ``fit()`` and save it.

    Args:
        cache_dir: the cache folder (created on demand); None: always ``fit()``.
        method, key, made_of: from :func:`training_key`.
        fit: trains and returns the trained object.
        save: writes the trained object to the (temporary) path it is given.
        load: reads a trained object back from a path ``save`` wrote.
        suffix: the checkpoint file's suffix.
        provenance: extra JSON-ready facts for the sidecar (e.g. the bags' digests).

    Returns:
        ``(trained, checkpoint path or None, loaded)``; ``loaded`` is True when nothing
        was trained.

    Raises:
        ConfigError: ``cache_dir`` exists and is not a folder.
    """
    if cache_dir is None:
        return fit(), None, False
    folder = Path(cache_dir)
    if folder.exists() and not folder.is_dir():
        raise ConfigError(f"checkpoint cache {str(folder)!r} is not a folder")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / f"{method}-{key[:16]}.{suffix.lstrip('.')}"
    if path.is_file():
        try:
            trained = load(path)
        except Exception as exc:  # a damaged file is retrained, not fatal
            log.warning("checkpoint %s unreadable (%s): training again", path, exc)
        else:
            log.info("loaded %s checkpoint %s", method, path)
            return trained, path, True
    start = time.monotonic()
    trained = fit()
    seconds = time.monotonic() - start
    with atomic_path(path) as tmp:
        save(trained, tmp)
    sidecar = {
        **dict(made_of),
        "key": key,
        "train_seconds": round(seconds, 2),
        **({"provenance": dict(provenance)} if provenance else {}),
    }
    write_json(path.with_suffix(".json"), sidecar)
    log.info("trained %s in %.1f s, checkpoint %s", method, seconds, path)
    return trained, path, False


class EpochProgress:
    """``[method] epoch 12/60 loss 0.412 (35 s)`` on stderr, one line per update when
    stderr is not a terminal (then at most every ``every`` epochs)."""

    def __init__(self, label: str, total: int, *, enabled: bool = True, every: int = 10) -> None:
        self.label, self.total, self.every = label, int(total), max(1, int(every))
        self.line = ProgressLine(enabled=enabled)
        self._start = time.monotonic()

    def update(self, epoch: int, loss: float) -> None:
        """After epoch ``epoch`` (1-based) with mean loss ``loss``."""
        if not self.line.tty and epoch % self.every and epoch != self.total:
            return
        elapsed = time.monotonic() - self._start
        self.line.show(
            f"[{self.label}] epoch {epoch}/{self.total} loss {loss:.4f} ({elapsed:.0f} s)"
        )

    def close(self) -> None:
        """End the line (a newline on a terminal)."""
        self.line.end()
