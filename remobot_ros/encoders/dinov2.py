"""The paper's encoder: DINOv2 ViT-S/14, frozen, CLS token -> 384 features.

Model: ``facebook/dinov2-small`` loaded with Hugging Face ``transformers``
(``Dinov2Model``) from a local folder (``path=``) or from the Hugging Face hub
cache. The feature is the CLS token of the last hidden state after the final
layer norm, which is exactly ``Dinov2Model(...).pooler_output`` (checked by the
tests against the model's own modules). The model is in eval mode, its
parameters are frozen and every forward pass runs under ``torch.inference_mode``.

Input size: a 640x480 camera frame is resized as a whole to 224x168
(width x height; both multiples of the 14-pixel patch, and exactly 4:3, so the
frame is scaled by 0.35 without distortion). Nothing is cropped: the gripper and
the cloth often sit at the frame edges, and Hugging Face's default DINOv2
preprocessing (shortest edge to 256, centre crop 224x224) would cut a third of
the frame's width away. DINOv2 interpolates its position embeddings (bicubic,
from its 37x37 grid) to the 16x12 patch grid. 224x168 has 192 patches where
224x224 has 256, so it is also about a quarter cheaper. Other sizes are an
option (``width``/``height``, positive multiples of 14); a frame of another
aspect ratio is stretched to the requested size.

Resize method: ``torch.nn.functional.interpolate(mode="bilinear",
antialias=True, align_corners=False)`` on float RGB in [0, 1] (the same filter
as PIL's bilinear ``resize`` when shrinking), then ImageNet mean/std
normalisation. Each image is resized on its own, so a batch call and one call per
image see the same pixels.

The encoder id is ``"dinov2-small"`` at the default 224x168 and
``"dinov2-small@<width>x<height>"`` otherwise; datasets store the id, so a change
of input size rebuilds their feature caches.

torch and transformers are imported only when an encoder is created.
"""

from __future__ import annotations

import dataclasses
import os
import re
from pathlib import Path
from typing import Any

import numpy as np

from remobot_ros.config import option
from remobot_ros.encoders import check_images
from remobot_ros.errors import ConfigError, EncoderError, WeightsNotFoundError
from remobot_ros.optional import require

#: Hugging Face hub id of the paper's weights.
MODEL_ID = "facebook/dinov2-small"
#: Registry id (the default input size adds nothing to it).
ENCODER_ID = "dinov2-small"
PATCH_SIZE = 14
DEFAULT_WIDTH = 224
DEFAULT_HEIGHT = 168
IMAGENET_MEAN = (0.485, 0.456, 0.406)
IMAGENET_STD = (0.229, 0.224, 0.225)
#: Files a local folder needs: the config and one of the weight formats.
CONFIG_FILE = "config.json"
WEIGHT_FILES = ("model.safetensors", "model.safetensors.index.json", "pytorch_model.bin")

_DEVICE = re.compile(r"^(cpu|auto|cuda(:\d+)?)$")
_TRUE = ("1", "true", "yes", "on")


@dataclasses.dataclass(kw_only=True)
class Dinov2Options:
    """Options of :class:`Dinov2Encoder` (keyword-only, validated)."""

    path: str | None = option(
        None, "local folder with config.json and model.safetensors (instead of the hub cache)"
    )
    cache_dir: str | None = option(
        None, "Hugging Face hub cache folder (default: HF_HUB_CACHE, or HF_HOME/hub)"
    )
    offline: bool = option(
        False, "never contact the hub, use only local files (HF_HUB_OFFLINE=1 does the same)"
    )
    width: int = option(DEFAULT_WIDTH, "model input width in pixels, a multiple of 14")
    height: int = option(DEFAULT_HEIGHT, "model input height in pixels, a multiple of 14")
    batch_size: int = option(16, "frames per forward pass")
    threads: int | None = option(
        None, "torch intra-op threads (process-wide setting); None keeps torch's choice"
    )
    device: str = option("cpu", "torch device: cpu, cuda, cuda:N, or auto (cuda when available)")

    def __post_init__(self) -> None:
        for name in ("width", "height"):
            value = getattr(self, name)
            if not _is_int(value) or value <= 0 or value % PATCH_SIZE:
                raise ConfigError(
                    f"Dinov2Options.{name} must be a positive multiple of {PATCH_SIZE} "
                    f"(the ViT-S/14 patch size), got {value!r}"
                )
        if not _is_int(self.batch_size) or self.batch_size <= 0:
            raise ConfigError(
                f"Dinov2Options.batch_size must be a positive integer, got {self.batch_size!r}"
            )
        if self.threads is not None and (not _is_int(self.threads) or self.threads <= 0):
            raise ConfigError(
                f"Dinov2Options.threads must be a positive integer or None, got {self.threads!r}"
            )
        if not isinstance(self.device, str) or not _DEVICE.match(self.device):
            raise ConfigError(
                f"Dinov2Options.device must be 'cpu', 'cuda', 'cuda:N' or 'auto', "
                f"got {self.device!r}"
            )
        if self.path is not None and not self.path:
            raise ConfigError("Dinov2Options.path must be a folder or None, got ''")

    @property
    def encoder_id(self) -> str:
        """``"dinov2-small"``, plus ``@WxH`` when the input size is not the default."""
        if (self.width, self.height) == (DEFAULT_WIDTH, DEFAULT_HEIGHT):
            return ENCODER_ID
        return f"{ENCODER_ID}@{self.width}x{self.height}"


def _is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def env_offline() -> bool:
    """True when ``HF_HUB_OFFLINE`` (or ``TRANSFORMERS_OFFLINE``) asks for offline mode."""
    return any(
        os.environ.get(name, "").strip().lower() in _TRUE
        for name in ("HF_HUB_OFFLINE", "TRANSFORMERS_OFFLINE")
    )


def missing_files(folder: Path) -> list[str]:
    """What ``folder`` lacks to be loadable: ``[]``, or names of the missing files."""
    missing = [] if (folder / CONFIG_FILE).is_file() else [CONFIG_FILE]
    if not any((folder / name).is_file() for name in WEIGHT_FILES):
        missing.append(WEIGHT_FILES[0])
    return missing


def _how_to_get_weights() -> str:
    return (
        f"Fetch them where there is network access: into the hub cache with "
        f"`hf download {MODEL_ID}` (older huggingface_hub: `huggingface-cli download "
        f"{MODEL_ID}`), then copy that cache here and point HF_HUB_CACHE or cache_dir at it; "
        f"or into a plain folder with `hf download {MODEL_ID} {CONFIG_FILE} {WEIGHT_FILES[0]} "
        f"--local-dir <folder>` and pass path=<folder>"
    )


class Dinov2Encoder:
    """DINOv2 ViT-S/14 CLS features: (B, H, W, 3) uint8 RGB -> (B, 384) float32.

    Options are those of :class:`Dinov2Options` (keyword-only), or a ready
    ``config``. ``dim`` is the checkpoint's hidden size (384 for dinov2-small).

    Raises:
        ConfigError: an option is out of range (named in the message).
        WeightsNotFoundError: the weights are not in ``path`` / the hub cache.
        MissingDependencyError: torch or transformers is not installed.
        EncoderError: the device is unavailable or the checkpoint is not DINOv2.
    """

    def __init__(self, config: Dinov2Options | None = None, **options: Any) -> None:
        if config is not None and options:
            raise ConfigError(f"pass either config or options, not both (got {sorted(options)})")
        if config is None:
            known = {f.name for f in dataclasses.fields(Dinov2Options)}
            unknown = sorted(set(options) - known)
            if unknown:
                raise ConfigError(
                    f"unknown dinov2-small option(s) {', '.join(map(repr, unknown))}: "
                    f"expected some of {', '.join(sorted(known))}"
                )
            config = Dinov2Options(**options)
        self.config = config
        self.id = config.encoder_id
        torch = require("torch", purpose="the dinov2-small encoder")
        transformers = require("transformers", purpose="the dinov2-small encoder")
        self._torch = torch
        if config.threads is not None:
            torch.set_num_threads(config.threads)
        self.device = _resolve_device(torch, config.device)
        model = _load_model(transformers, config)
        model = model.float().to(self.device).eval()
        model.requires_grad_(False)
        self._model = model
        self.dim = int(model.config.hidden_size)
        shape = (1, 3, 1, 1)
        self._mean = torch.tensor(IMAGENET_MEAN, dtype=torch.float32, device=self.device)
        self._mean = self._mean.reshape(shape)
        self._std = torch.tensor(IMAGENET_STD, dtype=torch.float32, device=self.device)
        self._std = self._std.reshape(shape)

    @property
    def model(self) -> Any:
        """The frozen ``transformers.Dinov2Model`` (eval mode)."""
        return self._model

    def preprocess(self, images: np.ndarray) -> Any:
        """(B, H, W, 3) or (H, W, 3) uint8 RGB -> (B, 3, height, width) float32 torch tensor.

        Resized (bilinear, antialiased) to the input size and ImageNet-normalised,
        on the encoder's device.
        """
        torch = self._torch
        batch = check_images(images)
        if not (batch.flags.c_contiguous and batch.flags.writeable):
            batch = np.array(batch, order="C")
        x = torch.from_numpy(batch).to(self.device).permute(0, 3, 1, 2)
        x = x.to(torch.float32) / 255.0
        size = (self.config.height, self.config.width)
        if tuple(x.shape[-2:]) != size:
            x = torch.nn.functional.interpolate(
                x, size=size, mode="bilinear", align_corners=False, antialias=True
            )
        return (x - self._mean) / self._std

    def encode(self, images: np.ndarray) -> np.ndarray:
        """(B, H, W, 3) or (H, W, 3) uint8 RGB -> (B, dim) float32, ``batch_size`` at a time."""
        batch = check_images(images)
        out = np.empty((len(batch), self.dim), dtype=np.float32)
        step = self.config.batch_size
        with self._torch.inference_mode():
            for start in range(0, len(batch), step):
                pixels = self.preprocess(batch[start : start + step])
                cls = self._model(pixel_values=pixels).pooler_output
                out[start : start + step] = cls.to(self._torch.float32).cpu().numpy()
        return out


def _resolve_device(torch: Any, device: str) -> Any:
    if device == "auto":
        device = "cuda" if torch.cuda.is_available() else "cpu"
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            raise EncoderError(
                f"device {device!r} was asked for but torch {torch.__version__} sees no CUDA "
                f"device: use device='cpu' (or 'auto')"
            )
        index = int(device.split(":")[1]) if ":" in device else 0
        if index >= torch.cuda.device_count():
            raise EncoderError(
                f"device {device!r} does not exist: torch sees {torch.cuda.device_count()} "
                f"CUDA device(s)"
            )
    return torch.device(device)


def _load_model(transformers: Any, config: Dinov2Options) -> Any:
    """Load ``Dinov2Model`` from ``config.path`` or the hub cache, or raise a download hint."""
    if config.path is not None:
        folder = Path(config.path).expanduser()
        if not folder.is_dir():
            raise WeightsNotFoundError(
                f"DINOv2 weights folder {str(folder)!r} does not exist. {_how_to_get_weights()}"
            )
        missing = missing_files(folder)
        if missing:
            raise WeightsNotFoundError(
                f"DINOv2 weights folder {str(folder)!r} lacks {' and '.join(missing)} "
                f"(expected {CONFIG_FILE} and one of {', '.join(WEIGHT_FILES)}). "
                f"{_how_to_get_weights()}"
            )
        source, local_only, where = str(folder), True, f"folder {str(folder)!r}"
    else:
        local_only = config.offline or env_offline()
        source, where = MODEL_ID, f"the Hugging Face hub cache {_cache_dir(config)!r}"
    try:
        model = transformers.Dinov2Model.from_pretrained(
            source, cache_dir=config.cache_dir, local_files_only=local_only
        )
    except OSError as exc:
        mode = "offline, " if local_only else ""
        raise WeightsNotFoundError(
            f"DINOv2 weights {MODEL_ID!r} are not in {where} ({mode}{exc.__class__.__name__}: "
            f"{str(exc).splitlines()[0] if str(exc) else 'no detail'}). {_how_to_get_weights()}"
        ) from exc
    model_type = getattr(model.config, "model_type", None)
    if model_type != "dinov2":
        raise EncoderError(f"checkpoint {source!r} is a {model_type!r} model, expected 'dinov2'")
    return model


def _cache_dir(config: Dinov2Options) -> str:
    if config.cache_dir is not None:
        return config.cache_dir
    hub = require("huggingface_hub", purpose="locating the Hugging Face hub cache")
    return str(hub.constants.HF_HUB_CACHE)
