"""What every node's ``main()`` does: flags, backend, config, spin, clean shutdown.

::

    def main(argv=None) -> int:
        return run_node(
            node_name="policy_node", description=__doc__, config_cls=PolicyNodeConfig,
            make_node=PolicyNode, argv=argv,
        )

``--help`` is answered before any middleware is imported, so it works in a colcon
install tree without rclpy or cyclonedds. ROS arguments (``--ros-args ... [--]``) are
passed to the rclpy backend untouched; the other flags are the config dataclass's
(:func:`remobot_ros.config.add_arguments`) plus ``--middleware``, ``--namespace`` and
``--log-level``. Precedence: dataclass defaults < ROS parameters < flags.

Shutdown follows the jazzy demos: Ctrl-C (``KeyboardInterrupt``; SIGTERM is treated
alike) or an external shutdown ends ``spin``; then the node's ``close()`` runs and the
context shuts down.
"""

from __future__ import annotations

import argparse
import logging
import signal
import sys
import threading
from collections.abc import Callable, Sequence
from typing import Any, Protocol

from remobot_ros import config as config_mod
from remobot_ros.errors import RemobotError
from remobot_ros.middleware import add_middleware_argument, open_backend, split_ros_args

LOG_LEVELS: tuple[str, ...] = ("debug", "info", "warning", "error")


class Node(Protocol):
    """What :func:`run_node` needs from a node object."""

    def close(self) -> None: ...


def build_parser(
    *,
    node_name: str,
    description: str,
    config_cls: type,
    extra: Callable[[argparse.ArgumentParser], None] | None = None,
) -> argparse.ArgumentParser:
    """The node's argument parser (also used by docs and tests)."""
    parser = argparse.ArgumentParser(
        prog=node_name,
        description=description.strip().splitlines()[0].replace("``", "")
        if description.strip()
        else None,
        epilog="ROS 2: parameters of the same names are accepted after --ros-args "
        "(e.g. --ros-args -p max_steps:=40).",
    )
    add_middleware_argument(parser)
    parser.add_argument("--namespace", default="", help="node namespace (default: root)")
    parser.add_argument(
        "--log-level", choices=LOG_LEVELS, default="info", help="logging level (default: info)"
    )
    if extra is not None:
        extra(parser)
    config_mod.add_arguments(parser, config_cls)
    return parser


def watch_config(ctx: Any, config: Any, node: Any) -> None:
    """Let the node take run-time changes of its ``runtime`` fields (``ros2 param set``) with
    its ``apply_config(new_config)``.

    Raises:
        TypeError: the config has run-time fields but the node no ``apply_config``.
    """
    if not config_mod.runtime_fields(type(config)):
        return
    apply = getattr(node, "apply_config", None)
    if apply is None:
        raise TypeError(
            f"{type(node).__name__} has no apply_config, but {type(config).__name__} marks "
            f"fields as runtime: {', '.join(config_mod.runtime_fields(type(config)))}"
        )
    ctx.watch_config(config, apply)


def _interrupt(signum: int, frame: object) -> None:
    raise KeyboardInterrupt


def _terminate_like_ctrl_c() -> None:
    """SIGTERM (what ``ros2 launch`` sends after SIGINT, or ``kill``) ends the node as
    Ctrl-C does, so ``close()`` runs (the recorder closes its bag). rclpy, once
    initialised, installs its own handlers for both signals."""
    if threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGTERM, _interrupt)


def run_node(
    *,
    node_name: str,
    description: str,
    config_cls: type,
    make_node: Callable[[Any, Any], Node],
    argv: Sequence[str] | None = None,
    extra: Callable[[argparse.ArgumentParser], None] | None = None,
    default_middleware: str | None = None,
) -> int:
    """Parse flags, open the backend, build the node from its config, spin until stopped.

    Args:
        make_node: ``make_node(ctx, config) -> node``; the node creates its
            publishers, subscriptions and timers on ``ctx`` and has ``close()``.
        extra: adds node-specific flags that are not config fields.

    Returns:
        The process exit status: 0 after a clean stop, 2 on a configuration error.
    """
    own, ros_args = split_ros_args(list(sys.argv[1:] if argv is None else argv))
    parser = build_parser(
        node_name=node_name, description=description, config_cls=config_cls, extra=extra
    )
    args = parser.parse_args(own)  # --help exits here, before any middleware import
    logging.basicConfig(
        level=getattr(logging, args.log_level.upper()),
        format="[%(levelname)s] [%(name)s]: %(message)s",
    )
    _terminate_like_ctrl_c()
    try:
        ctx = open_backend(
            args.middleware,
            node_name=node_name,
            namespace=args.namespace,
            default=default_middleware,
            ros_args=ros_args or None,
        )
    except RemobotError as exc:
        print(f"{node_name}: error: {exc}", file=sys.stderr)
        return 2
    try:
        with ctx:
            node: Node | None = None
            try:
                if ctx.ignored_ros_args:  # dds, inproc: no rcl to apply them
                    ctx.logger.warning(
                        f"ROS arguments not applied on the {ctx.backend} backend: "
                        f"{' '.join(ctx.ignored_ros_args)} (only -p, --params-file and -r are)"
                    )
                config = ctx.load_config(config_cls, cli=args)
                node = make_node(ctx, config)
                watch_config(ctx, config, node)
                ctx.spin()
            finally:
                if node is not None:
                    node.close()
    except KeyboardInterrupt:
        pass
    except RemobotError as exc:
        print(f"{node_name}: error: {exc}", file=sys.stderr)
        return 2
    return 0
