"""Diffusion Policy (Chi et al., "Diffusion Policy: Visuomotor Policy Learning via Action
Diffusion", 2023) on RGB frames, for discrete primitives: a baseline of the paper, which
ran it with "RGB-only observations following the Diffusion Policy framework".

Observation: the last ``obs_horizon`` frames (2, as Diffusion Policy; at an episode's
start its first frame stands in for the missing ones), each the ``width`` x ``height``
thumbnail ``act()`` is given (:data:`~remobot_ros.policies.FRAMES`). A small CNN (three
stride-2 3x3 convolutions with GroupNorm, which Diffusion Policy puts in place of
BatchNorm, then a linear layer) embeds each frame; the frames' embeddings, concatenated,
condition the denoiser. The CNN is trained end to end with it, from random weights.

Action: a chunk of ``horizon`` primitives (the demonstration's action at this frame and
the next ``horizon - 1``, its last one repeated past the episode's end), each primitive a
one-hot vector scaled to {-1, 1}: a (horizon, C) array, C the number of primitives. The
denoiser is an MLP on the noisy chunk, the observation embedding and a sinusoidal
embedding of the diffusion timestep, trained under a DDPM schedule
(``diffusers.DDPMScheduler``, squared-cosine betas, ``train_steps`` steps, samples
clipped to [-1, 1]) with a mean squared error. It predicts the clean chunk
(``prediction="sample"``, one of the two parameterisations Diffusion Policy's code
offers) by default: with ~700 rows and the few epochs two cores allow, the noise
(``"epsilon"``, Diffusion Policy's default) is learnt far more slowly (a constant chunk,
300 Adam steps: loss 0.75 against 0.0002). Training augments the frames with a random
shift of up to ``shift`` pixels (Diffusion Policy's random crop).

Acting: Gaussian noise denoised in ``sample_steps`` steps (DDIM by default, or DDPM),
the chunk's first row decoded to the nearest primitive's vector (for one-hot vectors in
{-1, 1} that is the largest entry; ties to the lower id) and executed; the policy
replans at every step (receding horizon, one step executed).

Seeding: the weights' initialisation, batch order, noise and timesteps follow the
training seed. The sampling noise comes from one ``torch.Generator`` per policy, seeded
at the first ``act()`` after ``reset()`` from the training seed and a digest of that
first frame: an episode's actions depend only on the seed and what the episode shows,
not on how many episodes the policy ran before (a trial worker runs several, in no fixed
order, and ``remobot eval replay`` runs one trial with a fresh policy).

Training runs once where a run is prepared and is cached by
:mod:`remobot_ros.policies.checkpoints` (``<out>/checkpoints/diffusion-<key>.npz``);
what is pickled to the trial workers is the weights as numpy arrays. torch and
diffusers are imported when a policy trains or acts, never with this module
(``pip install 'remobot_ros[diffusion]'``).
"""

from __future__ import annotations

import contextlib
import hashlib
import math
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from remobot_ros.config import option, validate
from remobot_ros.errors import ConfigError, DatasetError
from remobot_ros.optional import require
from remobot_ros.policies.checkpoints import (
    EpochProgress,
    cached_training,
    content_digest,
    training_key,
)
from remobot_ros.policies.registry import FRAMES, MethodSpec
from remobot_ros.primitives import NUM_PRIMITIVES, parse_primitive

#: the training's version in the checkpoint key: bump it on any change to the training
VERSION = 1
SAMPLERS = ("ddim", "ddpm")
#: what the denoiser predicts (diffusers' ``prediction_type``): the clean chunk or the noise
PREDICTIONS = ("sample", "epsilon")
#: the CNN's channels, one stride-2 3x3 convolution each (small: it trains on 2 cores)
CHANNELS = (8, 16, 32)
#: width of the timestep's sinusoidal embedding
TIME_DIM = 32
_PURPOSE = "the diffusion method (Diffusion Policy)"


@dataclass(frozen=True, kw_only=True)
class DiffusionOptions:
    """Diffusion Policy's options (the ``diffusion`` group: ``--diffusion.epochs``)."""

    width: int = option(32, "Diffusion: width of the frames it sees", minimum=8, maximum=256)
    height: int = option(24, "Diffusion: height of the frames it sees", minimum=8, maximum=256)
    obs_horizon: int = option(2, "Diffusion: frames observed (the latest)", minimum=1, maximum=8)
    horizon: int = option(
        4, "Diffusion: primitives predicted per step (the first is executed)", minimum=1, maximum=16
    )
    epochs: int = option(20, "Diffusion: training epochs", minimum=1)
    batch_size: int = option(32, "Diffusion: mini-batch size", minimum=1)
    lr: float = option(1e-3, "Diffusion: AdamW learning rate, > 0")
    hidden: int = option(256, "Diffusion: hidden units of the denoiser MLP", minimum=8)
    embed: int = option(64, "Diffusion: embedding of one frame by the CNN", minimum=4)
    train_steps: int = option(
        100, "Diffusion: diffusion timesteps of the DDPM schedule", minimum=2, maximum=1000
    )
    sample_steps: int = option(
        10, "Diffusion: denoising steps per decision (<= train_steps)", minimum=1, maximum=1000
    )
    sampler: str = option("ddim", "Diffusion: the sampling scheduler", choices=SAMPLERS)
    prediction: str = option(
        "sample",
        "Diffusion: what the denoiser predicts, the clean chunk or the noise",
        choices=PREDICTIONS,
    )
    shift: int = option(
        1, "Diffusion: random shift of the training frames, pixels (0: none)", minimum=0, maximum=8
    )

    def __post_init__(self) -> None:
        validate(self)
        if not (math.isfinite(self.lr) and self.lr > 0):
            raise ConfigError(f"DiffusionOptions.lr must be > 0, got {self.lr!r}")
        if self.sample_steps > self.train_steps:
            raise ConfigError(
                f"DiffusionOptions.sample_steps ({self.sample_steps}) must be at most "
                f"train_steps ({self.train_steps})"
            )


@dataclass(frozen=True)
class DiffusionWeights:
    """What training returns (pickled to the trial workers: numpy only).

    Attributes:
        state: the network's ``state_dict`` as float32 numpy arrays.
        losses: mean training loss of each epoch.
        seed: the training seed (it also seeds the sampling noise).
        checkpoint: the checkpoint's file name (no folder), None when not cached.
        loaded: True when the weights came from the cache (nothing was trained).
    """

    state: dict[str, np.ndarray]
    losses: tuple[float, ...]
    seed: int = 0
    checkpoint: str | None = None
    loaded: bool = False

    def describe(self) -> dict[str, Any]:
        """What identifies the training in ``run.json`` (the same trained or loaded)."""
        return {
            "checkpoint": self.checkpoint,
            "train_loss_first_last": [self.losses[0], self.losses[-1]],
        }


# --- data ------------------------------------------------------------------------------
def frames_of(features: np.ndarray, options: DiffusionOptions) -> np.ndarray:
    """(N, height * width * 3) thumbnail features -> (N, 3, height, width) float32.

    Raises:
        DatasetError: the rows are not thumbnails of the options' size.
    """
    x = np.asarray(features, dtype=np.float32)
    dim = 3 * options.width * options.height
    if x.ndim != 2 or x.shape[1] != dim:
        raise DatasetError(
            f"diffusion observes {options.width}x{options.height} thumbnails ({dim} values a "
            f"frame), got rows of shape {x.shape[1:]}"
        )
    return np.ascontiguousarray(
        x.reshape(len(x), options.height, options.width, 3).transpose(0, 3, 1, 2)
    )


def windows(
    episodes: np.ndarray, *, obs_horizon: int, horizon: int
) -> tuple[np.ndarray, np.ndarray]:
    """Row indices of each row's observation and action windows.

    Args:
        episodes: (N,) episode ids; an episode's rows contiguous and in order.

    Returns:
        ``obs`` (N, obs_horizon): the row and the ones before it, oldest first, the
        episode's first row repeated before its start; ``act`` (N, horizon): the row and
        the ones after it, the episode's last row repeated past its end.

    Raises:
        DatasetError: an episode's rows are not contiguous.
    """
    ep = np.asarray(episodes)
    n = len(ep)
    change = np.flatnonzero(np.diff(ep)) + 1
    starts = np.concatenate([[0], change])
    if len(starts) != len(np.unique(ep)):
        raise DatasetError("each episode's rows must be contiguous (DemoSet's layout)")
    ends = np.concatenate([change, [n]])
    lengths = ends - starts
    start = np.repeat(starts, lengths)
    end = np.repeat(ends, lengths)
    rows = np.arange(n)
    obs = np.maximum(rows[:, None] - np.arange(obs_horizon - 1, -1, -1)[None], start[:, None])
    act = np.minimum(rows[:, None] + np.arange(horizon)[None], end[:, None] - 1)
    return obs, act


def action_vectors(actions: np.ndarray) -> np.ndarray:
    """(N,) primitive ids -> (N, C) float32 one-hot vectors scaled to {-1, 1}."""
    return (2.0 * np.eye(NUM_PRIMITIVES, dtype=np.float32)[np.asarray(actions)] - 1.0).astype(
        np.float32
    )


def _shifted(obs: np.ndarray, rng: np.random.Generator, shift: int) -> np.ndarray:
    """(B, K, 3, H, W) -> the same, each sample moved by up to ``shift`` pixels (edges
    repeated), the same offset for its K frames."""
    if shift == 0:
        return obs
    h, w = obs.shape[-2:]
    pad = np.pad(obs, ((0, 0), (0, 0), (0, 0), (shift, shift), (shift, shift)), mode="edge")
    offsets = rng.integers(0, 2 * shift + 1, size=(len(obs), 2))
    return np.stack(
        [p[..., dy : dy + h, dx : dx + w] for p, (dy, dx) in zip(pad, offsets, strict=True)]
    )


# --- the network (torch, imported lazily) ----------------------------------------------
def _network(options: DiffusionOptions) -> Any:
    """The CNN, the timestep MLP and the denoiser, as one ``torch.nn.ModuleDict``."""
    torch = require("torch", purpose=_PURPOSE)
    nn = torch.nn
    layers: list[Any] = []
    channels = 3
    for out in CHANNELS:
        layers += [
            nn.Conv2d(channels, out, 3, stride=2, padding=1),
            nn.GroupNorm(8, out),
            nn.Mish(),
        ]
        channels = out
    convs = nn.Sequential(*layers, nn.Flatten())
    with torch.no_grad():
        flat = int(convs(torch.zeros(1, 3, options.height, options.width)).shape[1])
    width = options.horizon * NUM_PRIMITIVES
    cond = options.obs_horizon * options.embed + 2 * TIME_DIM
    return nn.ModuleDict(
        {
            "encoder": nn.Sequential(
                convs, nn.Linear(flat, options.embed), nn.LayerNorm(options.embed)
            ),
            "time": nn.Sequential(
                nn.Linear(TIME_DIM, 2 * TIME_DIM), nn.Mish(), nn.Linear(2 * TIME_DIM, 2 * TIME_DIM)
            ),
            "denoiser": nn.Sequential(
                nn.Linear(width + cond, options.hidden),
                nn.Mish(),
                nn.Linear(options.hidden, options.hidden),
                nn.Mish(),
                nn.Linear(options.hidden, options.hidden),
                nn.Mish(),
                nn.Linear(options.hidden, width),
            ),
        }
    )


def _time_features(torch: Any, t: Any) -> Any:
    """(B,) timesteps -> (B, TIME_DIM) sinusoidal features."""
    half = TIME_DIM // 2
    freqs = torch.exp(-math.log(10_000.0) * torch.arange(half, dtype=torch.float32) / (half - 1))
    angles = t.float()[:, None] * freqs[None]
    return torch.cat([angles.sin(), angles.cos()], dim=1)


def _denoise(torch: Any, net: Any, noisy: Any, t: Any, cond: Any) -> Any:
    """The denoiser's estimate of the clean chunk or of the noise: ``noisy``
    (B, horizon * C), ``t`` (B,) timesteps, ``cond`` (B, obs_horizon * embed)
    -> (B, horizon * C)."""
    time = net["time"](_time_features(torch, t))
    return net["denoiser"](torch.cat([noisy, cond, time], dim=1))


def _schedulers(options: DiffusionOptions) -> tuple[Any, Any]:
    """(the DDPM training scheduler, the sampling scheduler with its timesteps set)."""
    diffusers = require("diffusers", purpose=_PURPOSE)
    ddpm = diffusers.DDPMScheduler(
        num_train_timesteps=options.train_steps,
        beta_schedule="squaredcos_cap_v2",
        clip_sample=True,
        prediction_type=options.prediction,
    )
    cls = diffusers.DDIMScheduler if options.sampler == "ddim" else diffusers.DDPMScheduler
    sampler = cls.from_config(ddpm.config)
    sampler.set_timesteps(options.sample_steps)
    return ddpm, sampler


@contextlib.contextmanager
def _deterministic(torch: Any, seed: int) -> Iterator[None]:
    """Deterministic kernels and a seeded global RNG (for the weights' initialisation),
    both as they were afterwards."""
    before = torch.are_deterministic_algorithms_enabled()
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        torch.use_deterministic_algorithms(True)
        try:
            yield
        finally:
            torch.use_deterministic_algorithms(before)


# --- training --------------------------------------------------------------------------
def fit(
    demos: Any, options: DiffusionOptions, *, seed: int = 0, progress: bool = False
) -> DiffusionWeights:
    """Train on a DemoSet of thumbnail rows (``features`` (N, 3 * width * height),
    ``actions`` (N,), ``episodes`` (N,)); deterministic for a seed.

    Raises:
        DatasetError: rows of another size, action ids out of range, episodes not contiguous.
    """
    torch = require("torch", purpose=_PURPOSE)
    frames = frames_of(demos.features, options)
    actions = np.asarray(demos.actions, dtype=np.int64)
    if actions.min() < 0 or actions.max() >= NUM_PRIMITIVES:
        raise DatasetError(
            f"action ids must be in 0..{NUM_PRIMITIVES - 1}, got {actions.min()}..{actions.max()}"
        )
    obs_idx, act_idx = windows(
        demos.episodes, obs_horizon=options.obs_horizon, horizon=options.horizon
    )
    targets = action_vectors(actions)[act_idx].reshape(len(actions), -1)
    ddpm, _ = _schedulers(options)
    rng = np.random.default_rng(seed)
    line = EpochProgress("diffusion", options.epochs, enabled=progress)
    losses: list[float] = []
    with _deterministic(torch, seed):
        net = _network(options)
        net.train()
        gen = torch.Generator().manual_seed(seed)
        opt = torch.optim.AdamW(net.parameters(), lr=options.lr, weight_decay=1e-6)
        for epoch in range(options.epochs):
            total = 0.0
            for batch in np.array_split(
                rng.permutation(len(actions)), max(1, math.ceil(len(actions) / options.batch_size))
            ):
                obs = torch.from_numpy(_shifted(frames[obs_idx[batch]], rng, options.shift))
                b = len(batch)
                emb = net["encoder"](obs.reshape(b * options.obs_horizon, *obs.shape[2:]))
                cond = emb.reshape(b, -1)
                target = torch.from_numpy(targets[batch])
                noise = torch.randn(target.shape, generator=gen)
                t = torch.randint(0, options.train_steps, (b,), generator=gen)
                noisy = ddpm.add_noise(target, noise, t)
                goal = target if options.prediction == "sample" else noise
                loss = torch.nn.functional.mse_loss(_denoise(torch, net, noisy, t, cond), goal)
                opt.zero_grad()
                loss.backward()
                opt.step()
                total += float(loss.item()) * b
            losses.append(total / len(actions))
            line.update(epoch + 1, losses[-1])
    line.close()
    state = {k: v.detach().numpy().copy() for k, v in net.state_dict().items()}
    return DiffusionWeights(state=state, losses=tuple(losses))


def _save(weights: DiffusionWeights, path: Path) -> None:
    """One ``.npz``: ``losses`` (epochs,) float64 and ``w/<name>`` per weight."""
    arrays: dict[str, Any] = {f"w/{k}": v for k, v in weights.state.items()}
    arrays["losses"] = np.asarray(weights.losses, dtype=np.float64)
    with open(path, "wb") as fh:  # a file object: savez adds no suffix to it
        np.savez(fh, **arrays)


def _load(path: Path) -> DiffusionWeights:
    with np.load(path, allow_pickle=False) as data:
        state = {k[2:]: data[k] for k in data.files if k.startswith("w/")}
        losses = tuple(float(v) for v in data["losses"])
    if not state or not losses:
        raise DatasetError(f"{path.name} holds no diffusion weights")
    return DiffusionWeights(state=state, losses=losses)


def train(
    demos: Any,
    options: DiffusionOptions,
    *,
    seed: int = 0,
    cache_dir: Any = None,
    progress: bool = False,
) -> DiffusionWeights:
    """Train (or load from ``cache_dir``) the policy's network; see the module doc."""
    data = content_digest(demos.features, demos.actions, demos.episodes, demos.steps)
    key, made_of = training_key("diffusion", version=VERSION, data=data, options=options, seed=seed)
    provenance = {
        "bags": demos.provenance.get("bags"),
        "episodes": demos.episode_ids,
        "encoder_id": demos.encoder_id,
        "rows": len(demos.actions),
    }
    weights, path, loaded = cached_training(
        cache_dir,
        method="diffusion",
        key=key,
        made_of=made_of,
        fit=lambda: fit(demos, options, seed=seed, progress=progress),
        save=_save,
        load=_load,
        suffix="npz",
        provenance=provenance,
    )
    name = path.name if path is not None else None
    return replace(weights, seed=int(seed), checkpoint=name, loaded=loaded)


# --- acting ----------------------------------------------------------------------------
class DiffusionPolicy:
    """Denoises a chunk of primitives from the latest frames (module doc).

    Args:
        weights: what :func:`train` returned.
        options: the options it was trained with.
        seed: the training seed (seeds the sampling noise with each episode's first frame).
    """

    def __init__(
        self, weights: DiffusionWeights, options: DiffusionOptions, *, seed: int = 0
    ) -> None:
        torch = require("torch", purpose=_PURPOSE)
        self.options, self.seed = options, int(seed)
        self._net = _network(options)
        try:
            self._net.load_state_dict(
                {k: torch.from_numpy(np.array(v)) for k, v in weights.state.items()}
            )
        except RuntimeError as exc:
            raise DatasetError(f"the diffusion weights do not fit these options: {exc}") from exc
        self._net.eval()
        _, self._sampler = _schedulers(options)
        self._dim = 3 * options.width * options.height
        self._history: list[Any] = []
        self._generator: Any = None
        self._last: dict[str, Any] = {}

    def reset(self) -> None:
        """Forget the episode's frames; the next frame seeds the sampling noise."""
        self._history = []
        self._generator = None
        self._last = {}

    def act(self, feature: np.ndarray) -> int:
        """``feature``: (3 * width * height,) thumbnail -> primitive id."""
        torch = require("torch")
        f = np.asarray(feature, dtype=np.float32).reshape(-1)
        if f.shape != (self._dim,):
            raise DatasetError(
                f"diffusion observes {self.options.width}x{self.options.height} thumbnails "
                f"({self._dim} values), got shape {np.shape(feature)}"
            )
        if self._generator is None:
            digest = hashlib.sha256(f"{self.seed}:".encode() + f.tobytes()).digest()
            self._generator = torch.Generator().manual_seed(
                int.from_bytes(digest[:8], "little") >> 1
            )
        frame = torch.from_numpy(frames_of(f[None], self.options))
        with torch.no_grad():
            emb = self._net["encoder"](frame)
            if not self._history:
                self._history = [emb] * self.options.obs_horizon
            self._history = [*self._history[1:], emb]
            cond = torch.cat(self._history, dim=1)
            x = torch.randn((1, self.options.horizon * NUM_PRIMITIVES), generator=self._generator)
            for t in self._sampler.timesteps:
                out = _denoise(torch, self._net, x, t.reshape(1), cond)
                x = self._sampler.step(out, t, x, generator=self._generator).prev_sample
        chunk = x.reshape(self.options.horizon, NUM_PRIMITIVES).numpy()
        ids = [int(np.argmax(row)) for row in chunk]
        names = [parse_primitive(i).wire_name for i in ids]
        self._last = {"action": names[0], "chunk": names}
        return ids[0]

    def explain(self) -> dict[str, Any]:
        """The last decision: ``action``, the primitive executed, and ``chunk``, the
        denoised chunk's primitives (the first is the one executed)."""
        return dict(self._last)


def make(demos: Any, options: DiffusionOptions, trained: DiffusionWeights) -> DiffusionPolicy:
    """A fresh policy with the trained weights (``demos`` are not needed to act)."""
    if trained is None:
        raise ConfigError("the diffusion method acts only after train(): got no weights")
    return DiffusionPolicy(trained, options, seed=trained.seed)


SPEC = MethodSpec(
    name="diffusion",
    title="Diffusion Policy",
    options="diffusion",
    config=DiffusionOptions,
    make=make,
    train=train,
    observes=FRAMES,
    summary="Diffusion Policy: a CNN on the last two frames and a denoiser of primitive chunks",
)
