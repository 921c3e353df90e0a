"""BYOL: an encoder trained here, self-supervised, on the demonstrations' frames.

VINN (Pari et al. 2021) pre-trains its ResNet-50 with BYOL (Grill et al. 2020) on the
demonstration frames and retrieves neighbours in that embedding. This is the same
recipe scaled to these machines (CPU, ~900 frames, minutes):

* input: the frame downscaled by the thumbnail encoder (``width`` x ``height``, area
  averaged, ImageNet-normalised), the frames a ``FRAMES`` method sees;
* network: four 3x3 stride-2 convolutions (``channels``, 2x, 4x, 4x; GroupNorm, ReLU),
  flattened (the positions of gripper and cloth matter here, so no global pooling),
  a linear layer to the ``dim``-d embedding; a projector (MLP, BatchNorm) to 64-d and,
  on the online branch only, a predictor of the same shape;
* views: two augmentations of each frame, written here in torch: a random resized crop
  (area ``crop_scale``..1, aspect 3/4..4/3) plus a shift of up to ``shift`` of the
  frame, and a colour jitter (brightness, contrast, saturation by up to ``jitter``,
  applied to 80 % of the views);
* loss: BYOL's normalised MSE ``2 - 2 cos(q(online(v1)), sg(target(v2)))``, both ways
  round; Adam; the target is the online network's exponential moving average, its
  rate rising from ``ema`` to 1 over the training (cosine).

The encoder's features are the online embedding (``dim``), in eval mode under
``torch.no_grad``: deterministic. Training is seeded (initialisation, batch order,
augmentations) and runs with deterministic algorithms: the same frames, options and
seed give the same weights. :func:`train_checkpoint` caches the weights with
:mod:`remobot_ros.policies.checkpoints` (method ``byol``), so ``vinn_byol`` and
``--encoder byol`` share one checkpoint when their options agree.

The registered encoder ``byol`` takes ``checkpoint`` (the file :func:`train_checkpoint`
wrote); its id is ``byol-<the file's SHA-256, 16 hex>``, so datasets, runs and their
resume checks tell weights apart. torch is imported only inside functions.
"""

from __future__ import annotations

import hashlib
import itertools
import math
import os
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

import numpy as np

from remobot_ros.config import option, to_dict, validate
from remobot_ros.encoders import check_images
from remobot_ros.encoders.thumbnail import IMAGENET_MEAN, IMAGENET_STD, ThumbnailEncoder
from remobot_ros.errors import ConfigError, DatasetError, EncoderError

#: Registry id prefix; the method name of its checkpoints.
ENCODER_NAME = "byol"
#: Bump when the network or the training changes (it is part of the checkpoint key).
VERSION = 1
PROJECTION_DIM = 64
HIDDEN_DIM = 256
HOW_TO_TRAIN = (
    "train one with `remobot eval --method vinn_byol` or `--encoder byol` (the weights go "
    "to <out>/checkpoints/byol-*.pt), or remobot_ros.encoders.byol.train_checkpoint"
)


@dataclass(frozen=True, kw_only=True)
class ByolOptions:
    """BYOL's training options (what the checkpoint's key is made of, with the frames)."""

    width: int = option(64, "BYOL: width of the frames it is trained on and sees", minimum=8)
    height: int = option(48, "BYOL: height of the frames it is trained on and sees", minimum=8)
    dim: int = option(128, "BYOL: embedding size (the features)", minimum=1)
    channels: int = option(16, "BYOL: channels of the first convolution", minimum=1)
    epochs: int = option(12, "BYOL: training epochs", minimum=1)
    batch_size: int = option(64, "BYOL: frames per batch", minimum=2)
    lr: float = option(1e-3, "BYOL: Adam learning rate, > 0")
    ema: float = option(0.99, "BYOL: first target EMA rate, in [0, 1)", minimum=0.0)
    crop_scale: float = option(
        0.6, "BYOL: random resized crop, smallest area fraction in (0, 1]", minimum=0.05
    )
    shift: float = option(0.06, "BYOL: largest extra shift, a fraction of the frame", minimum=0)
    jitter: float = option(0.4, "BYOL: colour jitter strength, in [0, 1)", minimum=0.0)

    def __post_init__(self) -> None:
        validate(self)
        check_byol_options(self)


def check_byol_options(options: Any) -> None:
    """The checks beyond ranges, for :class:`ByolOptions` and the configs that extend it.

    Raises:
        ConfigError: naming the field, its value and what was expected.
    """
    name = type(options).__name__
    if not (math.isfinite(options.lr) and options.lr > 0):
        raise ConfigError(f"{name}.lr must be > 0, got {options.lr!r}")
    if not 0.0 <= options.ema < 1.0:
        raise ConfigError(f"{name}.ema must be in [0, 1), got {options.ema!r}")
    if not 0.0 < options.crop_scale <= 1.0:
        raise ConfigError(f"{name}.crop_scale must be in (0, 1], got {options.crop_scale!r}")
    if not 0.0 <= options.shift <= 0.5:
        raise ConfigError(f"{name}.shift must be in [0, 0.5], got {options.shift!r}")
    if not 0.0 <= options.jitter < 1.0:
        raise ConfigError(f"{name}.jitter must be in [0, 1), got {options.jitter!r}")


def byol_options(options: Any) -> ByolOptions:
    """The :class:`ByolOptions` part of a config that extends it (e.g. ``vinn_byol``'s)."""
    return ByolOptions(**{f.name: getattr(options, f.name) for f in fields(ByolOptions)})


# --- the network ------------------------------------------------------------------------
def _backbone(options: Any) -> Any:
    """(B, 3, height, width) -> (B, dim): four stride-2 convolutions, flatten, linear."""
    from torch import nn

    c = int(options.channels)
    widths = [3, c, 2 * c, 4 * c, 4 * c]
    layers: list[Any] = []
    h, w = int(options.height), int(options.width)
    for cin, cout in itertools.pairwise(widths):
        layers += [
            nn.Conv2d(cin, cout, 3, stride=2, padding=1),
            nn.GroupNorm(min(8, cout), cout),
            nn.ReLU(),
        ]
        h, w = (h + 1) // 2, (w + 1) // 2
    layers += [nn.Flatten(), nn.Linear(widths[-1] * h * w, int(options.dim))]
    return nn.Sequential(*layers)


def _mlp(din: int) -> Any:
    from torch import nn

    return nn.Sequential(
        nn.Linear(din, HIDDEN_DIM),
        nn.BatchNorm1d(HIDDEN_DIM),
        nn.ReLU(),
        nn.Linear(HIDDEN_DIM, PROJECTION_DIM),
    )


def _as_images(features: np.ndarray, options: Any) -> Any:
    """Thumbnail features (N, height * width * 3), HWC order -> (N, 3, height, width)."""
    import torch

    n = len(features)
    x = np.asarray(features, dtype=np.float32).reshape(n, options.height, options.width, 3)
    return torch.from_numpy(np.ascontiguousarray(x.transpose(0, 3, 1, 2)))


def augment(x: Any, options: Any, generator: Any) -> Any:
    """One random view of each normalised frame: (B, 3, H, W) -> (B, 3, H, W).

    Random resized crop with shift (one affine resampling, border padding), then colour
    jitter on [0, 1] pixels for 80 % of the views, then the normalisation again."""
    import torch
    from torch.nn import functional

    b = x.shape[0]

    def uniform(lo: float, hi: float) -> Any:
        return lo + (hi - lo) * torch.rand(b, generator=generator)

    area = uniform(options.crop_scale, 1.0)
    log_ratio = uniform(math.log(3 / 4), math.log(4 / 3))
    sx = torch.sqrt(area * torch.exp(log_ratio)).clamp(max=1.0)
    sy = torch.sqrt(area / torch.exp(log_ratio)).clamp(max=1.0)
    tx = (1 - sx) * uniform(-1.0, 1.0) + uniform(-2 * options.shift, 2 * options.shift)
    ty = (1 - sy) * uniform(-1.0, 1.0) + uniform(-2 * options.shift, 2 * options.shift)
    theta = torch.zeros(b, 2, 3)
    theta[:, 0, 0], theta[:, 0, 2] = sx, tx
    theta[:, 1, 1], theta[:, 1, 2] = sy, ty
    grid = functional.affine_grid(theta, list(x.shape), align_corners=False)
    view = functional.grid_sample(
        x, grid, mode="bilinear", padding_mode="border", align_corners=False
    )
    mean = torch.tensor(IMAGENET_MEAN).view(1, 3, 1, 1)
    std = torch.tensor(IMAGENET_STD).view(1, 3, 1, 1)
    rgb = view * std + mean
    j = float(options.jitter)
    if j > 0:
        on = (torch.rand(b, generator=generator) < 0.8).float().view(b, 1, 1, 1)
        bright = uniform(1 - j, 1 + j).view(b, 1, 1, 1)
        contrast = uniform(1 - j, 1 + j).view(b, 1, 1, 1)
        saturation = uniform(1 - j, 1 + j).view(b, 1, 1, 1)
        jittered = rgb * bright
        level = jittered.mean(dim=(1, 2, 3), keepdim=True)
        jittered = (jittered - level) * contrast + level
        gray = (jittered * torch.tensor([0.299, 0.587, 0.114]).view(1, 3, 1, 1)).sum(
            dim=1, keepdim=True
        )
        jittered = (jittered - gray) * saturation + gray
        rgb = on * jittered.clamp(0.0, 1.0) + (1 - on) * rgb
    return (rgb - mean) / std


def fit_byol(frames: np.ndarray, options: ByolOptions, *, seed: int, progress: bool) -> dict:
    """Train BYOL on thumbnail frames.

    Args:
        frames: (N, height * width * 3) float32, thumbnail features of ``options``' size.
        options: the training options.
        seed: seeds initialisation, batch order and augmentations.
        progress: an epoch progress line on stderr.

    Returns:
        The checkpoint: ``{"version", "options", "state_dict", "losses"}`` (the online
        backbone's weights as tensors, the mean loss of every epoch).

    Raises:
        DatasetError: frames of another size, or fewer than two.
    """
    import torch

    from remobot_ros.policies.checkpoints import EpochProgress

    expected = options.height * options.width * 3
    frames = np.asarray(frames, dtype=np.float32)
    if frames.ndim != 2 or frames.shape[1] != expected or len(frames) < 2:
        raise DatasetError(
            f"BYOL needs (N >= 2, {expected}) thumbnail frames of {options.width}x"
            f"{options.height}, got shape {frames.shape}"
        )
    was_deterministic = torch.are_deterministic_algorithms_enabled()
    torch.use_deterministic_algorithms(True)
    try:
        torch.manual_seed(seed)
        online = torch.nn.ModuleDict(
            {"backbone": _backbone(options), "projector": _mlp(options.dim)}
        )
        predictor = _mlp(PROJECTION_DIM)
        target = torch.nn.ModuleDict(
            {"backbone": _backbone(options), "projector": _mlp(options.dim)}
        )
        target.load_state_dict(online.state_dict())
        for p in target.parameters():
            p.requires_grad_(False)
        params = list(online.parameters()) + list(predictor.parameters())
        optimiser = torch.optim.Adam(params, lr=options.lr)
        generator = torch.Generator().manual_seed(int(seed))
        images = _as_images(frames, options)
        n = len(images)
        batch = min(int(options.batch_size), n)
        steps_per_epoch = max(1, n // batch)  # full batches only (BatchNorm)
        total_steps = steps_per_epoch * options.epochs
        line = EpochProgress(ENCODER_NAME, options.epochs, enabled=progress, every=5)
        losses: list[float] = []
        step = 0
        for epoch in range(options.epochs):
            order = torch.randperm(n, generator=generator)
            running = 0.0
            for i in range(steps_per_epoch):
                x = images[order[i * batch : (i + 1) * batch]]
                v1, v2 = augment(x, options, generator), augment(x, options, generator)
                both = torch.cat([v1, v2])
                q = predictor(online["projector"](online["backbone"](both)))
                with torch.no_grad():
                    z = target["projector"](target["backbone"](both))
                z = torch.cat([z[len(x) :], z[: len(x)]])  # v1 predicts v2's target and back
                cos = torch.nn.functional.cosine_similarity(q, z, dim=1)
                loss = (2 - 2 * cos).mean()
                optimiser.zero_grad()
                loss.backward()
                optimiser.step()
                step += 1
                tau = 1 - (1 - options.ema) * (math.cos(math.pi * step / total_steps) + 1) / 2
                with torch.no_grad():
                    for pt, po in zip(target.parameters(), online.parameters(), strict=True):
                        pt.mul_(tau).add_(po.detach(), alpha=1 - tau)
                    for bt, bo in zip(target.buffers(), online.buffers(), strict=True):
                        bt.copy_(bo)
                running += float(loss.detach())
            losses.append(running / steps_per_epoch)
            line.update(epoch + 1, losses[-1])
        line.close()
    finally:
        torch.use_deterministic_algorithms(was_deterministic)
    state = {k: v.detach().clone() for k, v in online["backbone"].state_dict().items()}
    return {
        "version": VERSION,
        "options": to_dict(options),
        "state_dict": state,
        "losses": losses,
    }


def save_checkpoint(checkpoint: dict, path: Path) -> None:
    import torch

    with open(path, "wb") as fh:
        torch.save(checkpoint, fh)


def load_checkpoint(path: str | os.PathLike[str]) -> dict:
    """Read a checkpoint :func:`fit_byol` made (tensors and plain values only).

    Raises:
        EncoderError: not such a file (the message says how to train one).
    """
    import torch

    file = Path(path)
    if not file.is_file():
        raise EncoderError(f"BYOL checkpoint {str(file)!r} does not exist: {HOW_TO_TRAIN}")
    try:
        checkpoint = torch.load(file, map_location="cpu", weights_only=True)
    except Exception as exc:
        raise EncoderError(f"BYOL checkpoint {str(file)!r} is unreadable: {exc}") from exc
    keys = {"version", "options", "state_dict", "losses"}
    if not isinstance(checkpoint, dict) or not keys <= set(checkpoint):
        raise EncoderError(
            f"{str(file)!r} is not a BYOL checkpoint (expected the keys {sorted(keys)})"
        )
    if checkpoint["version"] != VERSION:
        raise EncoderError(
            f"BYOL checkpoint {str(file)!r} has version {checkpoint['version']!r}, this code "
            f"reads {VERSION}: {HOW_TO_TRAIN}"
        )
    return checkpoint


def train_checkpoint(
    frames: Any,
    options: ByolOptions,
    *,
    seed: int,
    cache_dir: str | os.PathLike[str] | None,
    progress: bool = False,
) -> Path:
    """Train BYOL on the demonstrations' thumbnail frames, or load it from ``cache_dir``.

    Args:
        frames: a DemoSet whose features are the thumbnail of ``options``' size.
        options: BYOL's training options.
        seed: the training seed.
        cache_dir: the checkpoint folder (an evaluation's ``<out>/checkpoints/``).
        progress: show the epochs on stderr.

    Returns:
        The checkpoint file ``<cache_dir>/byol-<key16>.pt`` (the ``checkpoint`` option of
        the ``byol`` encoder).

    Raises:
        ConfigError: no ``cache_dir`` (the encoder is a file).
        DatasetError: frames of another encoder than the options' thumbnail.
    """
    from remobot_ros.policies.checkpoints import cached_training, content_digest, training_key

    if cache_dir is None:
        raise ConfigError("training the BYOL encoder needs a cache_dir: its weights are a file")
    wanted = ThumbnailEncoder(width=options.width, height=options.height).id
    if frames.encoder_id != wanted:
        raise DatasetError(
            f"BYOL trains on {wanted} frames, got frames encoded by {frames.encoder_id!r}"
        )
    data = content_digest(frames.features, frames.episodes, frames.steps)
    key, made_of = training_key(
        ENCODER_NAME, version=VERSION, data=data, options=options, seed=seed
    )
    facts = frames.provenance
    provenance = {k: facts[k] for k in ("bags", "episodes_used") if k in facts}
    _, path, _ = cached_training(
        cache_dir,
        method=ENCODER_NAME,
        key=key,
        made_of={**made_of, "rows": len(frames.features)},
        fit=lambda: fit_byol(frames.features, options, seed=seed, progress=progress),
        save=save_checkpoint,
        load=load_checkpoint,
        provenance=provenance or None,
    )
    assert path is not None
    return path


def fit_for_run(
    frames: Any,
    *,
    seed: int,
    cache_dir: Any,
    progress: bool,
    options: ByolOptions | None = None,
) -> dict[str, Any]:
    """The registry's hook (``--encoder byol`` for any method): train with ``options``
    (default: :class:`ByolOptions`' defaults) on ``frames("thumbnail", {width, height})``
    and return the encoder's options (``{"checkpoint": path}``)."""
    options = ByolOptions() if options is None else options
    demos = frames("thumbnail", {"width": options.width, "height": options.height})
    path = train_checkpoint(demos, options, seed=seed, cache_dir=cache_dir, progress=progress)
    return {"checkpoint": str(path)}


# --- the encoder ------------------------------------------------------------------------
class ByolEncoder:
    """The trained online backbone: (B, H, W, 3) uint8 -> (B, dim) float32.

    Args:
        checkpoint: the file :func:`train_checkpoint` wrote.

    Raises:
        EncoderError: no checkpoint given or a bad one (the message says how to train one).
    """

    def __init__(self, *, checkpoint: str | os.PathLike[str] | None = None) -> None:
        import torch

        if not checkpoint:
            raise EncoderError(
                "the byol encoder is trained on the demonstrations' frames and needs its "
                f"weights (checkpoint=<file>): {HOW_TO_TRAIN}"
            )
        self.path = Path(checkpoint)
        data = load_checkpoint(self.path)
        self.options = ByolOptions(**data["options"])
        self.losses = [float(v) for v in data["losses"]]
        self.thumbnail = ThumbnailEncoder(width=self.options.width, height=self.options.height)
        self.net = _backbone(self.options)
        self.net.load_state_dict(data["state_dict"])
        self.net.eval()
        for p in self.net.parameters():
            p.requires_grad_(False)
        digest = hashlib.sha256(self.path.read_bytes()).hexdigest()
        self.id = f"{ENCODER_NAME}-{digest[:16]}"
        self.dim = int(self.options.dim)
        self._torch = torch

    def encode(self, images: np.ndarray, *, batch_size: int = 64) -> np.ndarray:
        """(B, H, W, 3) or (H, W, 3) uint8 RGB -> (B, dim) float32."""
        batch = check_images(images)
        thumbs = self.thumbnail.encode(batch)
        out = []
        with self._torch.no_grad():
            for start in range(0, len(thumbs), batch_size):
                x = _as_images(thumbs[start : start + batch_size], self.options)
                out.append(self.net(x).numpy())
        return np.ascontiguousarray(np.concatenate(out), dtype=np.float32)

    def describe(self) -> dict[str, Any]:
        """Which weights: the checkpoint's file name and its first and last epoch's loss."""
        return {
            "checkpoint": self.path.name,
            "train_loss_first_last": [self.losses[0], self.losses[-1]],
        }
