"""``policy_node``: ReMoBot on the body camera (``ros2 run remobot_ros policy_node``).

Subscribes ``body_camera/image``, ``remobot/executed``, ``remobot/reset`` and
``remobot/episode``; publishes one primitive name per decision on ``remobot/command``
(and, with ``debug_image``, ``remobot/debug_image``). The step protocol is
:class:`~remobot_ros.nodes.policy_loop.PolicyLoop`; this module loads the parts
(encoder, retrieval dataset, policy) and is the glue.

Bad images (an unknown encoding, a short buffer) are logged and skipped. A reset
request starts a new history; an episode status with ``done`` stops deciding until
the next reset. Each decision's explanation is logged at debug level.

When the executor dies, the node logs it (its command topic lost the subscriber, no
acknowledgement came) and keeps running; when a new executor starts (a new ``session``
on ``remobot/episode``) it starts a new history and decides on the new frames.
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from msg_adapters import image_from_rgb, image_to_rgb
from remobot_ros.config import flat, to_dict
from remobot_ros.episode import EpisodeStatus
from remobot_ros.errors import ConfigError, DatasetError, RemobotError
from remobot_ros.middleware import (
    DEFAULT_QOS,
    SENSOR_DATA_QOS,
    Context,
    Header,
    Image,
    String,
    Time,
)
from remobot_ros.nodes.policy_loop import Decision, PolicyLoop, PolicyNodeConfig
from remobot_ros.nodes.runtime import run_node
from remobot_ros.policies import DemoSet, PolicyRecipe, get_method
from remobot_ros.qos import EPISODE_QOS, OFFERED_QOS
from remobot_ros.quoting import clip
from remobot_ros.resources import task_bags_dir
from remobot_ros.topics import (
    COMMAND_TOPIC,
    DEBUG_IMAGE_TOPIC,
    EPISODE_TOPIC,
    EXECUTED_TOPIC,
    IMAGE_TOPIC,
    RESET_TOPIC,
)

NODE_NAME = "policy_node"
#: period of the protocol's timer (acknowledgement timeout, settle mode)
POLL_PERIOD_S = 0.05


@dataclass
class PolicyParts:
    """What a policy node runs: the encoder, the dataset, the policy, and the bag folder
    of the dataset's demonstrations (for the debug view; None if unknown)."""

    encoder: Any
    dataset: Any
    policy: Any
    bag_dir: Path | None


#: where, under the cache folder, the node keeps the encoders it trains (``byol``)
CHECKPOINTS_FOLDER = "checkpoints"
#: the seed of what the node trains (an evaluation's default ``--seed``, so a node and a
#: run on the same demonstrations make the same weights)
TRAINING_SEED = 0


def trains_encoder(config: PolicyNodeConfig) -> bool:
    """Whether the node's encoder is trained on the demonstrations' frames first (a
    ``TRAINED_ENCODER`` method such as ``vinn_byol``, or ``encoder:=byol``)."""
    from remobot_ros.encoders import encoder_fit

    spec = get_method(config.method)
    choice = spec.encoder(config.method_options, config.encoder)
    return spec.fit_encoder is not None or (
        encoder_fit(choice.name) is not None and not choice.options
    )


def make_encoder(
    config: PolicyNodeConfig, *, bag_dir: Path | None = None, progress: bool = False
) -> Any:
    """The encoder the node's method observes through (its ``encoder``, or for a method
    that observes frames their thumbnail). One trained on the demonstrations' frames
    (:func:`trains_encoder`) is trained here on the frames of the bags in ``bag_dir``,
    or loaded from ``<cache_dir>/checkpoints/`` where it was trained before.

    Raises:
        ConfigError: such an encoder without a bag folder to train it on.
    """
    spec = get_method(config.method)
    choice = spec.encoder(config.method_options, config.encoder)
    if trains_encoder(config):
        if bag_dir is None:
            raise ConfigError(
                f"method {config.method!r} with encoder {config.encoder!r} trains its encoder "
                "on the demonstrations' frames: give a bag folder (dataset:=<folder> or the "
                "task's bags), not a .npz dataset"
            )
        choice = _trained_choice(config, bag_dir, progress=progress)
    if choice.name.startswith("dinov2"):
        return choice.create(path=config.weights or None, offline=config.offline)
    return choice.create()


def _trained_choice(config: PolicyNodeConfig, bag_dir: Path, *, progress: bool) -> Any:
    """Train (or load) the node's encoder on the frames of ``bag_dir`` (seed
    :data:`TRAINING_SEED`), as an evaluation's ``observed_encoder`` does."""
    import logging

    from remobot_ros.bags import load_or_build_dataset
    from remobot_ros.resources import cache_dir

    def frames(choice: Any) -> DemoSet:
        data = load_or_build_dataset(
            bag_dir, encoder=choice.create(), progress=progress, cache_root=config.cache_dir or None
        )
        return DemoSet.from_dataset(data)

    folder = cache_dir(config.cache_dir or None) / CHECKPOINTS_FOLDER
    logging.getLogger(__name__).info(
        "training the encoder of %s on the frames of %s (or loading it from %s)",
        config.method,
        bag_dir,
        folder,
    )
    return get_method(config.method).prepare_encoder(
        config.method_options,
        config.encoder,
        frames=frames,
        seed=TRAINING_SEED,
        cache_dir=folder,
        progress=progress,
    )


def load_parts(
    config: PolicyNodeConfig, *, encoder: Any = None, progress: bool = False
) -> PolicyParts:
    """Load (or build) the retrieval dataset, the encoder and the policy of ``config``.

    ``dataset`` may be a ``.npz`` written by the dataset builder, a folder of bags
    (built on first use and cached in the user cache folder, or ``cache_dir``), or
    empty: the bags of ``task`` under ``bags`` (relative: the working directory, then
    the shipped demonstrations in the package's share directory). Any registered method
    runs (``method``); one that trains trains here, on the dataset; one whose encoder is
    trained on the frames (``vinn_byol``, ``encoder:=byol``) trains that first, on the
    bags' frames (:func:`make_encoder`).

    Raises:
        DatasetError: no dataset, or one made with another encoder.
    """
    from remobot_ros.bags import load_or_build_dataset
    from remobot_ros.retrieval import RetrievalDataset

    source = Path(config.dataset).expanduser() if config.dataset else None
    if source is not None and source.suffix == ".npz":
        encoder = make_encoder(config) if encoder is None else encoder
        dataset = RetrievalDataset.load(source)
        bag_dir: Path | None = source.parent
        if dataset.encoder_id != encoder.id:
            raise DatasetError(
                f"dataset {str(source)!r} was built with encoder {dataset.encoder_id!r}, "
                f"but the node uses {encoder.id!r}: pass --encoder or rebuild the dataset"
            )
    else:
        bag_dir = (
            task_bags_dir(config.bags, config.task, config.demo_set) if source is None else source
        )
        if not bag_dir.is_dir():
            raise DatasetError(f"dataset {str(bag_dir)!r} is neither a .npz file nor a folder")
        if encoder is None:
            encoder = make_encoder(config, bag_dir=bag_dir, progress=progress)
        dataset = load_or_build_dataset(
            bag_dir, encoder=encoder, progress=progress, cache_root=config.cache_dir or None
        )
    return PolicyParts(
        encoder=encoder,
        dataset=dataset,
        policy=make_policy(dataset, config, progress=progress),
        bag_dir=bag_dir,
    )


def make_policy(dataset: Any, config: PolicyNodeConfig, *, progress: bool = False) -> Any:
    """A fresh policy of the node's method and options over ``dataset`` (a method that
    trains is trained here, seed 0, or loads what it trained before on the same data and
    options from ``<cache_dir>/checkpoints/``: BAKU or Diffusion Policy start in seconds
    the second time)."""
    from remobot_ros.resources import cache_dir

    demos = DemoSet.from_dataset(dataset)
    return PolicyRecipe(
        config.method,
        demos,
        config.method_options,
        seed=0,
        cache_dir=cache_dir(config.cache_dir or None) / CHECKPOINTS_FOLDER,
        progress=progress,
    ).build()


def retrieved(explanation: Any) -> tuple[int, int] | None:
    """(episode, step) of the demonstration state a decision came from, for a policy whose
    explanation says so (ReMoBot and its ablations); None for the others."""
    episode, step = getattr(explanation, "episode", None), getattr(explanation, "step", None)
    return None if episode is None or step is None else (int(episode), int(step))


class PolicyNode:
    """The policy node's entities around a :class:`PolicyLoop`.

    Args:
        ctx: the node's middleware context.
        config: the node settings.
        parts: preloaded parts (tests, the demo); default: :func:`load_parts`.
    """

    def __init__(
        self, ctx: Context, config: PolicyNodeConfig, *, parts: PolicyParts | None = None
    ) -> None:
        self.ctx = ctx
        self.config = config
        self.log = ctx.logger
        # publisher first: discovery runs while the dataset loads
        self.command_pub = ctx.create_publisher(
            COMMAND_TOPIC, "string", qos=OFFERED_QOS[COMMAND_TOPIC]
        )
        self.debug_pub = (
            ctx.create_publisher(DEBUG_IMAGE_TOPIC, "image", qos=SENSOR_DATA_QOS)
            if config.debug_image
            else None
        )
        if parts is None and trains_encoder(config):
            self.log.info(
                f"method {config.method} with encoder {config.encoder}: training the encoder "
                "on the demonstrations' frames (minutes; an epoch line on stderr), or loading "
                "it from the cache folder's checkpoints/"
            )
        self.parts = load_parts(config, progress=trains_encoder(config)) if parts is None else parts
        self.loop = PolicyLoop(encoder=self.parts.encoder, policy=self.parts.policy, config=config)
        self.last_decision: Decision | None = None
        self._next_policy: Any = None  # set by apply_config, taken at the next reset
        self.bad_images = 0
        self.skipped_for_subscriber = 0  # frames and timer ticks skipped: nobody subscribed
        self._subscriber_seen = False
        self._episode = -1  # newest episode index seen on remobot/episode
        self._session: str | None = None  # the executor's session (it changes on a restart)
        self._reset_from = -1  # episodes up to this one were reset away
        self._had_subscriber = False
        self._warned: set[str] = set()
        self._frames = None
        if config.debug_image:
            from remobot_ros.bags.frames import DemoFrames

            self._frames = DemoFrames(
                self.parts.bag_dir, self.parts.dataset.provenance.get("episode_bags", [])
            )
        ctx.create_subscription(IMAGE_TOPIC, "image", self.on_image, qos=SENSOR_DATA_QOS)
        ctx.create_subscription(EXECUTED_TOPIC, "string", self.on_executed, qos=DEFAULT_QOS)
        ctx.create_subscription(RESET_TOPIC, "string", self.on_reset, qos=DEFAULT_QOS)
        ctx.create_subscription(EPISODE_TOPIC, "string", self.on_episode, qos=EPISODE_QOS)
        ctx.create_timer(POLL_PERIOD_S, self.on_timer)
        ds = self.parts.dataset
        self.log.info(
            f"{NODE_NAME} ready: {ds.num_states} states from {ds.num_episodes} demonstrations, "
            f"encoder {self.parts.encoder.id}, method {config.method} "
            f"({_options_text(config)}), max_steps {config.max_steps or 'none'}"
        )

    @property
    def done(self) -> bool:
        return self.loop.done

    # -- callbacks ------------------------------------------------------------------
    def on_image(self, msg: Image) -> None:
        if not self._command_heard():
            return
        try:
            rgb = image_to_rgb(msg)
            stamp_ns = msg.header.stamp.to_ns()
            decision = self.loop.on_frame(rgb, stamp_ns, self.ctx.now_ns())
        except RemobotError as exc:
            self.bad_images += 1
            self._warn_once(f"skipped a bad image ({self.bad_images} so far): {exc}")
            return
        if decision is not None:
            self._act(decision)

    def on_executed(self, msg: String) -> None:
        decision = self.loop.on_executed(None, self.ctx.now_ns())
        if decision is not None and self._command_heard():
            self._act(decision)
        if self.loop.done and self.config.max_steps and self.loop.steps >= self.config.max_steps:
            self.log.info(f"max_steps ({self.config.max_steps}) reached: no more decisions")

    def on_reset(self, msg: String) -> None:
        if self._next_policy is not None:
            self.parts.policy, self._next_policy = self._next_policy, None
            self.loop.policy = self.parts.policy
        self.loop.reset(self.ctx.now_ns())
        self.last_decision = None
        # the episode known now is over: its status may still arrive, after this request
        self._reset_from = max(self._reset_from, self._episode)
        self.log.info("reset: new episode, empty history")

    def on_episode(self, msg: String) -> None:
        try:
            status = EpisodeStatus.from_json(msg.data)
        except ConfigError as exc:
            self._warn_once(f"ignored an episode status: {exc}")
            return
        if status.session != self._session:
            if self._session is not None:  # a new bridge: its episodes count from 0 again
                self.log.warning(
                    f"the executor restarted (session {clip(status.session)}): episode "
                    f"{status.episode} step {status.step}, starting a new history"
                )
                # decide on the new executor's frames (stamped from its status on)
                self.loop.reset(status.frame_stamp_ns or self.ctx.now_ns())
                self.last_decision = None
                self._episode = -1
                self._reset_from = -1
            self._session = status.session
        if status.episode < self._episode or status.episode <= self._reset_from:
            return  # an older episode's status (or one reset away), delivered late
        self._episode = status.episode
        if status.frame_stamp_ns and not status.done:
            decision = self.loop.announce(status.frame_stamp_ns, self.ctx.now_ns())
            if decision is not None and self._command_heard():
                self._act(decision)
        if status.done and not self.loop.done:
            self.loop.stop()
            self.log.info(
                f"episode {status.episode} done at step {status.step}: "
                f"{'success' if status.success else 'no success'} ({status.stages_text()}); "
                "waiting for remobot/reset"
            )

    def on_timer(self) -> None:
        if not self._command_heard():
            return
        decision = self.loop.poll(self.ctx.now_ns())
        if decision is not None:
            self._act(decision)

    def close(self) -> None:
        """Nothing to release beyond the context's entities."""

    def apply_config(self, config: PolicyNodeConfig) -> None:
        """A run-time parameter change (``ros2 param set``). The step protocol's settings
        apply at once; the method and its options from the next episode (the policy of
        the running one keeps its history).

        Raises:
            ConfigError: a method that observes through another encoder than the one the
                dataset was made with (the change is refused: restart the node with it).
        """
        old, changed = self.config, _changed(self.config, config)
        if (config.method, config.method_options) != (old.method, old.method_options):
            wanted, current = _encoder_plan(config), _encoder_plan(old)
            if wanted != current:
                trained = " trained on these options" if len(wanted) > 1 else ""
                raise ConfigError(
                    f"method {config.method!r} observes through encoder {wanted[0].name} "
                    f"{dict(wanted[0].options)}{trained}, the node's dataset was made with "
                    f"{self.parts.encoder.id}: restart the node with method:={config.method}"
                )
            self._next_policy = make_policy(self.parts.dataset, config)
        self.config = config
        self.loop.config = config
        later = {n for n in changed if n == "method" or n.split(".")[0] in config.options}
        self.log.info(
            f"parameters set: {', '.join(f'{n}={v!r}' for n, v in changed.items())}"
            + (f" ({', '.join(sorted(later))} from the next episode)" if later else "")
        )

    # -- internals ------------------------------------------------------------------
    def _act(self, decision: Decision) -> None:
        self.last_decision = decision
        self.command_pub.publish(String(data=decision.primitive.wire_name))
        explain = getattr(self.parts.policy, "explain", None)
        explanation = explain() if callable(explain) else None
        source = retrieved(explanation)
        where = "" if source is None else f" (demonstration {source[0]}, step {source[1]})"
        self.log.info(f"decision {decision.step}: {decision.primitive.wire_name}{where}")
        if explanation is not None:
            text = explanation.format() if hasattr(explanation, "format") else explanation
            self.log.debug(f"{text}")
        if self.debug_pub is not None and decision.frame is not None and source is not None:
            self._publish_debug(decision.frame, decision, explanation)

    def _publish_debug(self, rgb: np.ndarray, decision: Decision, explanation: Any) -> None:
        from remobot_ros.pictures import compose_debug_view

        assert self._frames is not None
        assert self.debug_pub is not None
        demo_frame = self._frames.frame(explanation.episode, explanation.step)
        lines = [
            f"decision {decision.step}: {decision.primitive.wire_name}",
            f"left: now; right: demonstration {explanation.episode}, step {explanation.step} "
            f"[{explanation.variant}]",
        ]
        view = compose_debug_view(np.asarray(rgb), demo_frame, lines)
        header = Header(stamp=Time.from_ns(decision.frame_stamp_ns), frame_id="debug")
        self.debug_pub.publish(image_from_rgb(view, Image, header=header))

    def _command_heard(self) -> bool:
        """Whether a command published now reaches someone (see ``wait_for_subscriber``).

        A command published before the executor's subscription is matched is lost, and
        the policy would have put it into its history. Until a subscriber appears the node
        decides nothing; the frame it skips comes again (the sim bridge resends it while
        idle, a camera streams).
        """
        subscribed = self.command_pub.get_subscription_count() > 0
        if subscribed != self._had_subscriber:
            if subscribed and (self.skipped_for_subscriber or self._subscriber_seen):
                self.log.info(f"{COMMAND_TOPIC} has a subscriber: deciding")
            elif not subscribed:
                self.log.warning(
                    f"{COMMAND_TOPIC} lost its subscriber (the executor stopped?): waiting "
                    "for one to appear"
                )
            self._had_subscriber = subscribed
        if not self.config.wait_for_subscriber or subscribed:
            self._subscriber_seen = True
            return True
        self.skipped_for_subscriber += 1
        self._warn_once(
            f"no subscriber on {COMMAND_TOPIC} yet (is the executor or sim_bridge running, on "
            "the same ROS_DOMAIN_ID?): not deciding until one appears; set "
            "wait_for_subscriber:=false to decide anyway"
        )
        return False

    def _warn_once(self, text: str) -> None:
        """Warn the first time a kind of problem happens, then log at debug level."""
        key = text.split(":", 1)[-1][:60]
        if key in self._warned:
            self.log.debug(text)
        else:
            self._warned.add(key)
            self.log.warning(text)


def _encoder_plan(config: PolicyNodeConfig) -> tuple[Any, ...]:
    """What the node's encoder is made from: the method's choice and, for a method that
    trains its encoder (``vinn_byol``), the method and all its options (a change there
    would train another; ``encoder:=byol`` trains with its defaults, whatever the method)."""
    spec = get_method(config.method)
    choice = spec.encoder(config.method_options, config.encoder)
    if spec.fit_encoder is None:
        return (choice,)
    return (choice, config.method, to_dict(config.method_options))


def _changed(old: Any, new: Any) -> dict[str, Any]:
    """The settings of two configs of one class that differ: dotted name -> new value."""
    before = flat(old)
    return {k: v for k, v in flat(new).items() if before[k] != v}


def _options_text(config: PolicyNodeConfig) -> str:
    """``k=10, l=5``: the method's options, for the log."""
    return ", ".join(f"{k}={v!r}" for k, v in to_dict(config.method_options).items())


def main(argv: Sequence[str] | None = None) -> int:
    return run_node(
        node_name=NODE_NAME,
        description=__doc__ or "",
        config_cls=PolicyNodeConfig,
        make_node=PolicyNode,
        argv=argv,
    )


if __name__ == "__main__":
    sys.exit(main())
