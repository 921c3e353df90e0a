"""The method registry: every policy the evaluation, the CLI and the policy node can run.

A method is registered once, as a :class:`MethodSpec`:

* ``name`` (what ``--method`` and the ``method`` parameter take) and ``title`` (how
  tables and plots name it);
* ``options``, the name of its option group, and ``config``, that group's validated
  config dataclass: its fields become the flags ``--<options>.<field>`` and the ROS
  parameters ``<options>.<field>`` (methods of one family share a group: the five
  retrieval methods all take ``remobot.k`` and ``remobot.l``);
* ``make(demos, options, trained) -> Policy``: a fresh policy (called in every process
  that runs episodes);
* ``train(demos, options, *, seed, cache_dir, progress) -> trained`` (None: the method is
  training-free): run once, in the process that prepares a run; what it returns is
  pickled to the workers and handed to ``make``. Whatever identifies the training
  (a loss, a cache key) goes into the results through its ``describe()``, if it has one;
* ``describe(options, seed) -> dict``: the options as the results record them
  (default: every field, and the training seed of a method that trains);
* ``observes``: what ``act()`` is given, :data:`FEATURES` (the run's encoder's features
  of the frame), :data:`FRAMES` (the frame itself, downscaled by a thumbnail encoder
  of the size the options' ``width`` and ``height`` say) or :data:`TRAINED_ENCODER` (the
  features of an encoder the method trains on those downscaled frames first:
  ``fit_encoder(frames, options, *, seed, cache_dir, progress) -> EncoderChoice``, run
  once where a run is prepared, its choice handed to every process that runs episodes;
  VINN with BYOL is one).

The built-in methods are the table at the end of :mod:`remobot_ros.policies`; a method
added elsewhere calls :func:`register_method` (``CONTRIBUTING.md`` shows one).
Everything that lists methods (CLI choices, help, tables, the node's parameter) reads
the registry.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from remobot_ros.config import OptionGroups, option, to_dict
from remobot_ros.errors import ConfigError

#: ``act()`` gets the run encoder's (D,) features of the current frame
FEATURES = "features"
#: ``act()`` gets the frame, downscaled (the options' ``width`` x ``height``) and flattened
FRAMES = "frames"
#: ``act()`` gets the features of an encoder the method trains (``fit_encoder``)
TRAINED_ENCODER = "trained encoder"
OBSERVATIONS: tuple[str, ...] = (FEATURES, FRAMES, TRAINED_ENCODER)


@runtime_checkable
class Policy(Protocol):
    """What the episode loop needs from a policy (diffusion_policy's small interface)."""

    def reset(self) -> None:
        """Forget the episode's history."""
        ...

    def act(self, feature: np.ndarray) -> int:
        """``feature``: (D,) float32 (what the method observes) -> primitive id."""
        ...


@dataclass(frozen=True)
class EncoderChoice:
    """An encoder registry id and its options: what a method observes through (picklable:
    every process that runs episodes makes the same encoder from it)."""

    name: str
    options: tuple[tuple[str, Any], ...] = ()

    def create(self, **extra: Any) -> Any:
        """The encoder (``extra``: options that do not change its features, e.g. where
        DINOv2's weights are)."""
        from remobot_ros.encoders import get_encoder

        return get_encoder(self.name, **dict(self.options), **extra)


@dataclass(frozen=True, kw_only=True)
class MethodSpec:
    """One registered method (see the module doc)."""

    name: str
    title: str
    options: str
    config: type
    make: Callable[..., Policy]
    train: Callable[..., Any] | None = None
    describe: Callable[[Any, int], dict[str, Any]] | None = None
    observes: str = FEATURES
    #: what the method is, in a few words (``remobot eval --help``, docs)
    summary: str = field(default="")
    #: for :data:`TRAINED_ENCODER`: trains the encoder the method observes through
    fit_encoder: Callable[..., EncoderChoice] | None = None

    def __post_init__(self) -> None:
        if not self.name or not self.name.replace("_", "").isalnum() or not self.name.islower():
            raise ConfigError(f"a method name is lower-case letters, digits and _: {self.name!r}")
        if self.observes not in OBSERVATIONS:
            raise ConfigError(
                f"method {self.name!r} observes {self.observes!r}: expected one of "
                f"{', '.join(OBSERVATIONS)}"
            )
        if (self.observes == TRAINED_ENCODER) != (self.fit_encoder is not None):
            raise ConfigError(
                f"method {self.name!r}: a fit_encoder goes with observes={TRAINED_ENCODER!r} "
                f"and only with it (observes={self.observes!r})"
            )

    @property
    def trains(self) -> bool:
        """Whether the method trains on the demonstrations before acting."""
        return self.train is not None

    def encoder(self, options: Any, run_encoder: str) -> EncoderChoice:
        """The encoder whose output ``act()`` gets: the run's (:data:`FEATURES`), or for
        :data:`FRAMES` a thumbnail of the options' ``width`` x ``height`` (for
        :data:`TRAINED_ENCODER` that thumbnail is what its encoder is trained on:
        :meth:`prepare_encoder` gives the trained one)."""
        if self.observes in (FRAMES, TRAINED_ENCODER):
            size = (("width", int(options.width)), ("height", int(options.height)))
            return EncoderChoice("thumbnail", size)
        return EncoderChoice(run_encoder)

    def prepare_encoder(
        self,
        options: Any,
        run_encoder: str,
        *,
        frames: Callable[[EncoderChoice], Any],
        seed: int,
        cache_dir: Any = None,
        progress: bool = False,
    ) -> EncoderChoice:
        """The encoder ``act()`` observes through, trained first for
        :data:`TRAINED_ENCODER` (``frames(choice)`` returns the demonstrations encoded by
        ``choice``, the thumbnail of :meth:`encoder`), or when :meth:`encoder` is one
        the encoder registry trains on the frames (``--encoder byol``:
        :func:`remobot_ros.encoders.encoder_fit`); else :meth:`encoder`."""
        from remobot_ros.encoders import encoder_fit

        choice = self.encoder(options, run_encoder)
        if self.fit_encoder is not None:
            return self.fit_encoder(
                frames(choice), options, seed=seed, cache_dir=cache_dir, progress=progress
            )
        fit = encoder_fit(choice.name)
        if fit is None or choice.options:
            return choice
        trained = fit(
            lambda name, opts: frames(EncoderChoice(name, tuple(sorted(opts.items())))),
            seed=seed,
            cache_dir=cache_dir,
            progress=progress,
        )
        return EncoderChoice(choice.name, tuple(sorted(trained.items())))

    def recorded_options(self, options: Any, seed: int) -> dict[str, Any]:
        """The options as the results record them (module doc)."""
        if self.describe is not None:
            return self.describe(options, seed)
        out = to_dict(options)
        return {**out, "seed": seed} if self.trains else out


_METHODS: dict[str, MethodSpec] = {}
#: The method the others are tested against (Fisher's exact test), and the default.
REFERENCE_METHOD = "remobot"


def register_method(spec: MethodSpec, *, replace: bool = False) -> MethodSpec:
    """Add ``spec`` to the registry (``replace``: let it take the place of one of its name).

    Raises:
        ConfigError: the name is taken, or its option group is another's with another
            config class.
    """
    if spec.name in _METHODS and not replace:
        raise ConfigError(f"a method named {spec.name!r} is already registered")
    for other in _METHODS.values():
        if other.options == spec.options and other.config is not spec.config:
            raise ConfigError(
                f"method {spec.name!r}: option group {spec.options!r} belongs to "
                f"{other.name!r} with config {other.config.__name__}, not {spec.config.__name__}"
            )
    _METHODS[spec.name] = spec
    return spec


def unregister_method(name: str) -> None:
    """Remove a method added with :func:`register_method` (tests, notebooks)."""
    _METHODS.pop(name, None)


def method_names() -> tuple[str, ...]:
    """The registered methods, built-ins first, in registration order."""
    return tuple(_METHODS)


def get_method(name: str) -> MethodSpec:
    """The method registered as ``name``.

    Raises:
        ConfigError: ``unknown method 'x': expected one of ...`` (the same words as any
            config's ``method`` field says).
    """
    try:
        return _METHODS[name]
    except KeyError:
        raise ConfigError(
            f"unknown method {name!r}: expected one of {', '.join(_METHODS)}"
        ) from None


def title(name: str) -> str:
    """The title of method ``name`` in tables (the name itself if it is not registered:
    results of a method that is no longer there still print)."""
    spec = _METHODS.get(name)
    return spec.title if spec is not None else name


def option_groups() -> dict[str, type]:
    """Option group name -> config dataclass, over every registered method."""
    out: dict[str, type] = {}
    for spec in _METHODS.values():
        out.setdefault(spec.options, spec.config)
    return out


def parse_methods(text: str) -> list[str]:
    """``"all"`` or a comma-separated list of method names, validated, in order given.

    Raises:
        ConfigError: an unknown name (the registered ones are listed), or none at all.
    """
    if text.strip() == "all":
        return list(method_names())
    names = [t.strip() for t in text.split(",") if t.strip()]
    if not names:
        raise ConfigError(f"no method in {text!r}: expected 'all' or some of {method_names()}")
    for name in names:
        get_method(name)
    return names


class MethodOptions(OptionGroups):
    """Every registered method's options, one group per :attr:`MethodSpec.options`
    (``remobot``, ``vinn``, ``bc``, ...): a config holds them in a field declared with
    :func:`method_options` and gets flags ``--vinn.k`` and parameters ``vinn.k``."""

    @classmethod
    def group_types(cls) -> Mapping[str, type]:
        return option_groups()

    def of(self, method: str) -> Any:
        """The options of ``method`` (its group)."""
        return self[get_method(method).options]


def method_option(default: str | None = None, help: str = "", **kwargs: Any) -> Any:
    """The ``method`` field of a config: one of the registered names (validated by
    :func:`remobot_ros.config.validate`, with the words of :func:`get_method`)."""
    return option(
        REFERENCE_METHOD if default is None else default,
        help or "the method (remobot_ros.policies)",
        choices=method_names,
        **kwargs,
    )
