"""VINN with BYOL: VINN's own recipe, a baseline of the paper.

VINN (Pari et al. 2021) does not retrieve in a frozen ImageNet encoder: it first trains
its encoder with BYOL on the demonstration frames, then acts by the kernel-weighted
vote of the nearest demonstration states in that embedding. Here:

1. ``fit_encoder``: BYOL (:mod:`remobot_ros.encoders.byol`) on the run's demonstration
   frames, downscaled to ``width`` x ``height`` (``TRAINED_ENCODER``), trained once
   where a run is prepared and cached in ``<out>/checkpoints/byol-<key>.pt``; the run's
   encoder becomes ``byol`` with that checkpoint (the workers, the replay and the
   policy node make it from the same file);
2. the policy: :class:`~remobot_ros.policies.vinn.VINNPolicy` over the demonstrations'
   BYOL features (``k`` neighbours, weights ``exp(-d / temperature)``), for the
   discrete primitives: the neighbours vote for their primitive instead of averaging
   their continuous actions.

The options are BYOL's (``vinn_byol.epochs``, ``vinn_byol.dim``, ...) and VINN's
(``vinn_byol.k``, ``vinn_byol.temperature``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from remobot_ros.config import option, validate
from remobot_ros.encoders.byol import ByolOptions, byol_options, check_byol_options
from remobot_ros.errors import ConfigError
from remobot_ros.policies.registry import TRAINED_ENCODER, EncoderChoice, MethodSpec
from remobot_ros.policies.vinn import VINNPolicy


@dataclass(frozen=True, kw_only=True)
class VinnByolOptions(ByolOptions):
    """VINN (BYOL)'s options (the ``vinn_byol`` group): BYOL's training options and
    VINN's vote (``--vinn_byol.k``, ``--vinn_byol.epochs``)."""

    k: int = option(10, "VINN (BYOL): neighbours in the vote", minimum=1)
    temperature: float = option(1.0, "VINN (BYOL): kernel exp(-d / temperature), > 0")

    def __post_init__(self) -> None:
        validate(self)
        check_byol_options(self)
        if not (math.isfinite(self.temperature) and self.temperature > 0):
            raise ConfigError(f"VinnByolOptions.temperature must be > 0, got {self.temperature!r}")


def fit_encoder(
    frames: Any,
    options: VinnByolOptions,
    *,
    seed: int,
    cache_dir: Any,
    progress: bool = False,
) -> EncoderChoice:
    """BYOL on the demonstrations' frames (``frames``: a DemoSet of ``width`` x ``height``
    thumbnails), cached in ``cache_dir``; the trained encoder's choice."""
    from remobot_ros.encoders.byol import train_checkpoint

    path = train_checkpoint(
        frames, byol_options(options), seed=seed, cache_dir=cache_dir, progress=progress
    )
    return EncoderChoice("byol", (("checkpoint", str(path)),))


def make(demos: Any, options: VinnByolOptions, trained: Any = None) -> VINNPolicy:
    """VINN over the demonstrations' BYOL features (``demos.features``: (N, dim))."""
    return VINNPolicy(demos.features, demos.actions, k=options.k, temperature=options.temperature)


SPEC = MethodSpec(
    name="vinn_byol",
    title="VINN (BYOL)",
    options="vinn_byol",
    config=VinnByolOptions,
    make=make,
    observes=TRAINED_ENCODER,
    fit_encoder=fit_encoder,
    summary="VINN's recipe: a BYOL encoder trained on the frames, then the k-NN vote",
)
