"""The parameters a node's ROS arguments give it, read the way rcl reads them, for the
backends without rcl (dds, inproc).

Within ``--ros-args ... [--]``: ``-p NAME:=VALUE`` / ``--param NAME:=VALUE`` (the value
parsed as YAML, as rcl does) and ``--params-file FILE`` (a ROS 2 parameter file: the
entries under ``/**``, ``NODE`` or ``/NS/NODE``, each with ``ros__parameters``). Later
arguments win, so ``ros2 launch`` (which passes a parameter file per ``parameters``
entry) and ``ros2 run ... --ros-args -p use_sim_time:=true`` mean on dds and inproc what
they mean on rclpy. ``-r FROM:=TO`` / ``--remap FROM:=TO`` (or ``NODE:FROM:=TO``, for the
node ``NODE`` only) are the remapping rules, in order: ``__node:=NAME`` (``__name``) and
``__ns:=/NS`` rename the node, the others map a topic name to another, as rcl does (see
:class:`RemapRule`). Other ROS arguments (log levels, enclaves) are returned in ``ignored``
for the caller to report.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import yaml

from remobot_ros.errors import ConfigError


@dataclass(frozen=True)
class RemapRule:
    """One ``-r [NODE:]FROM:=TO``; ``node`` "" applies to every node of the process."""

    node: str
    source: str
    target: str

    def applies_to(self, node_name: str) -> bool:
        return not self.node or self.node == node_name


@dataclass
class RosArguments:
    """What :func:`parse_ros_args` found: ``parameters`` name -> value, the remapping
    ``rules`` in order, and the arguments it does not apply (``--log-level`` ...)."""

    parameters: dict[str, Any] = field(default_factory=dict)
    rules: list[RemapRule] = field(default_factory=list)
    ignored: list[str] = field(default_factory=list)


def _remap_rule(token: str, value: str) -> RemapRule:
    match, sep, target = value.partition(":=")
    node, _, source = match.rpartition(":") if ":" in match else ("", "", match)
    if not sep or not source or not target:
        raise ConfigError(
            f"ROS argument {token} {value!r}: expected FROM:=TO (or NODE:FROM:=TO), "
            "e.g. -r camera/image:=/spot/camera/image or -r __node:=policy2"
        )
    return RemapRule(node=node, source=source, target=target)


def _node_keys(node_name: str, namespace: str) -> tuple[str, ...]:
    ns = namespace.rstrip("/")
    return ("/**", "**", node_name, f"/{node_name}", f"{ns}/{node_name}")


def read_params_file(path: str | Path, *, node_name: str, namespace: str = "/") -> dict[str, Any]:
    """The parameters a ROS 2 parameter file gives ``namespace/node_name`` (wildcard entry
    first, the node's own after it).

    Raises:
        ConfigError: the file cannot be read or is not a parameter file.
    """
    try:
        data = yaml.safe_load(Path(path).read_text(encoding="utf-8"))
    except (OSError, yaml.YAMLError) as exc:
        raise ConfigError(f"parameter file {str(path)!r}: {exc}") from None
    if not isinstance(data, dict):
        raise ConfigError(f"parameter file {str(path)!r}: expected a mapping of node names")
    found: dict[str, Any] = {}
    for key in _node_keys(node_name, namespace):
        entry = data.get(key)
        if entry is None:
            continue
        params = entry.get("ros__parameters") if isinstance(entry, dict) else None
        if not isinstance(params, dict):
            raise ConfigError(
                f"parameter file {str(path)!r}: {key!r} has no ros__parameters mapping"
            )
        found.update(_dotted(params))
    return found


def _dotted(params: dict[str, Any], prefix: str = "") -> dict[str, Any]:
    """Nested mappings of a parameter file as dotted names (``remobot: {k: 3}`` is
    ``remobot.k``), as rcl reads them."""
    out: dict[str, Any] = {}
    for key, value in params.items():
        if isinstance(value, dict):
            out.update(_dotted(value, f"{prefix}{key}."))
        else:
            out[f"{prefix}{key}"] = value
    return out


def parse_ros_args(
    args: Sequence[str] | None, *, node_name: str, namespace: str = "/"
) -> RosArguments:
    """The parameters (and the arguments not applied) of ``args``, a full argv or just the
    ROS arguments (see :func:`remobot_ros.middleware.select.split_ros_args`).

    Raises:
        ConfigError: a ``-p`` without ``NAME:=VALUE``, an option without its value, or an
            unreadable parameter file.
    """
    out = RosArguments()
    tokens = list(args or [])
    inside, i = False, 0
    while i < len(tokens):
        token = tokens[i]
        i += 1
        if token == "--ros-args":
            inside = True
            continue
        if not inside:
            continue
        if token == "--":
            inside = False
        elif token in ("-r", "--remap"):
            if i >= len(tokens):
                raise ConfigError(f"ROS argument {token} needs a value")
            out.rules.append(_remap_rule(token, tokens[i]))
            i += 1
        elif token in ("-p", "--param", "--params-file"):
            if i >= len(tokens):
                raise ConfigError(f"ROS argument {token} needs a value")
            value = tokens[i]
            i += 1
            if token == "--params-file":
                out.parameters.update(
                    read_params_file(value, node_name=node_name, namespace=namespace)
                )
                continue
            name, sep, text = value.partition(":=")
            if not sep or not name:
                raise ConfigError(f"ROS argument {token} {value!r}: expected NAME:=VALUE")
            out.parameters[name] = yaml.safe_load(text) if text else ""
        else:
            out.ignored.append(token)
    return out
