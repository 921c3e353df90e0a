"""Frozen image encoders, in a small registry keyed by id.

An encoder turns RGB frames into feature rows::

    enc = get_encoder("thumbnail")
    feats = enc.encode(images)   # images: (B, H, W, 3) uint8 RGB -> (B, enc.dim) float32

``dinov2-small`` (the paper's encoder) imports torch and transformers only when it
is created; importing this package imports neither.

An encoder that is trained on the demonstrations' frames (``byol``) registers a ``fit``
with its factory: where a run is prepared (``remobot eval``, the policy node),
:func:`encoder_fit` says it must be trained first, and its ``fit`` returns the options
that create the trained one (``{"checkpoint": <file>}``). ``fit(frames, *, seed,
cache_dir, progress)`` gets ``frames(name, options)``: the run's demonstrations encoded
by the encoder registered as ``name`` with ``options`` (e.g. a thumbnail).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, Protocol, runtime_checkable

import numpy as np

from remobot_ros.errors import EncoderError


@runtime_checkable
class Encoder(Protocol):
    """What the policy and the dataset builder need from an encoder."""

    #: Registry id plus any option that changes the features, e.g. ``"thumbnail-32x24"``.
    id: str
    #: Feature dimension D.
    dim: int

    def encode(self, images: np.ndarray) -> np.ndarray:
        """``images``: (B, H, W, 3) uint8 RGB -> (B, D) float32 features."""
        ...


_REGISTRY: dict[str, Callable[..., Encoder]] = {}
_FITS: dict[str, Callable[..., dict[str, Any]]] = {}
#: The encoder used where none is named: weight-free, so it works on any machine.
DEFAULT_ENCODER = "thumbnail"


def register_encoder(
    name: str,
    factory: Callable[..., Encoder],
    *,
    fit: Callable[..., dict[str, Any]] | None = None,
) -> None:
    """Make ``get_encoder(name, **options)`` call ``factory(**options)``; ``fit``: the
    encoder is trained on the demonstrations' frames first (module doc)."""
    _REGISTRY[name] = factory
    if fit is None:
        _FITS.pop(name, None)
    else:
        _FITS[name] = fit


def encoder_fit(name: str) -> Callable[..., dict[str, Any]] | None:
    """The training hook of the encoder ``name`` (None: it needs no training)."""
    _register_builtins()
    return _FITS.get(name)


def encoder_names() -> tuple[str, ...]:
    """The registered encoder ids."""
    _register_builtins()
    return tuple(sorted(_REGISTRY))


def get_encoder(name: str, **options: Any) -> Encoder:
    """Create the encoder registered as ``name``.

    Raises:
        EncoderError: ``name`` is not registered (the message lists the ids).
    """
    _register_builtins()
    factory = _REGISTRY.get(name)
    if factory is None:
        raise EncoderError(
            f"unknown encoder {name!r}: expected one of {', '.join(sorted(_REGISTRY))}"
        )
    return factory(**options)


def encoder_option(help: str = "encoder id (remobot_ros.encoders)", **kwargs: Any) -> Any:
    """The ``encoder`` field of a config: a registered id, default :data:`DEFAULT_ENCODER`."""
    from remobot_ros.config import option

    return option(DEFAULT_ENCODER, help, choices=encoder_names, **kwargs)


def check_images(images: np.ndarray) -> np.ndarray:
    """Validate a batch of frames; a single (H, W, 3) frame becomes a batch of one.

    Returns:
        (B, H, W, 3) uint8 array (the input itself when it already is one).

    Raises:
        EncoderError: wrong rank, channel count, dtype or an empty batch.
    """
    images = np.asarray(images)
    if images.ndim == 3:
        images = images[None]
    if images.ndim != 4 or images.shape[-1] != 3:
        raise EncoderError(
            f"images must be (B, H, W, 3) or (H, W, 3) RGB, got shape {images.shape}"
        )
    if images.dtype != np.uint8:
        raise EncoderError(f"images must be uint8 RGB, got dtype {images.dtype}")
    if images.shape[0] == 0 or images.shape[1] == 0 or images.shape[2] == 0:
        raise EncoderError(f"images must be non-empty, got shape {images.shape}")
    return images


def _register_builtins() -> None:
    if "thumbnail" in _REGISTRY:
        return
    from remobot_ros.encoders.thumbnail import ThumbnailEncoder

    register_encoder("thumbnail", ThumbnailEncoder)
    from remobot_ros.encoders.dinov2 import Dinov2Encoder

    register_encoder("dinov2-small", Dinov2Encoder)
    from remobot_ros.encoders.byol import ByolEncoder, fit_for_run

    register_encoder("byol", ByolEncoder, fit=fit_for_run)


__all__ = [
    "DEFAULT_ENCODER",
    "Encoder",
    "check_images",
    "encoder_fit",
    "encoder_names",
    "encoder_option",
    "get_encoder",
    "register_encoder",
]
