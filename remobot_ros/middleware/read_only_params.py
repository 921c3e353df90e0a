"""What a node's parameter services answer when its parameters are its config, read-only.

On the dds backend a node's settings are read once, into a frozen config dataclass,
from its command-line flags (there is no ROS parameter system to read them from). The
node still answers ROS 2's parameter services, so ``ros2 param list/get/describe/dump``
work as on any node: the parameters are the config's fields with the values the node
runs with, described with their help text and marked read-only. ``ros2 param set``
(and ``load``, ``delete``) is refused with a reason naming what to do instead.

The rules follow rclpy's parameter services: ``list`` with no prefixes and depth 0
(recursive) gives every name; unknown names get type ``PARAMETER_NOT_SET``. This
module is pure (the DDS services are :mod:`~remobot_ros.middleware.dds_params`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from remobot_ros import config as config_mod

# rcl_interfaces/msg/ParameterType
PARAMETER_NOT_SET = 0
PARAMETER_BOOL = 1
PARAMETER_INTEGER = 2
PARAMETER_DOUBLE = 3
PARAMETER_STRING = 4
#: python scalar type -> ParameterType
TYPE_IDS: dict[type, int] = {
    bool: PARAMETER_BOOL,
    int: PARAMETER_INTEGER,
    float: PARAMETER_DOUBLE,
    str: PARAMETER_STRING,
}
#: rcl_interfaces/srv/ListParameters DEPTH_RECURSIVE
DEPTH_RECURSIVE = 0
SEPARATOR = "."
#: what the None stand-ins mean, for the descriptors of optional fields
_NONE_NOTE = {str: "'' means unset", int: "-1 means unset", float: "nan means unset"}
#: the integer bounds of a parameter with a one-sided range
INT64_MIN, INT64_MAX = -(2**63), 2**63 - 1


def constraint_notes(spec: config_mod.Setting) -> list[str]:
    """What a descriptor's ``additional_constraints`` says of ``spec`` on every backend:
    its choices, its former names, what an optional field's stand-in for None means."""
    notes = []
    if spec.choices:
        notes.append(f"one of: {', '.join(spec.choices)}")
    if spec.aliases:
        notes.append(f"formerly {', '.join(spec.aliases)}")
    if spec.optional and spec.kind in _NONE_NOTE:
        notes.append(_NONE_NOTE[spec.kind])
    return notes


def value_range(spec: config_mod.Setting) -> tuple[int, int] | tuple[float, float] | None:
    """``(from, to)`` of an int or float setting with a minimum or maximum, as ROS's
    ``IntegerRange`` / ``FloatingPointRange`` hold it (a one-sided range runs to the
    int64 limit or infinity); None for no bounds or another type."""
    if spec.minimum is None and spec.maximum is None:
        return None
    if spec.kind is int:
        return (
            INT64_MIN if spec.minimum is None else int(spec.minimum),
            INT64_MAX if spec.maximum is None else int(spec.maximum),
        )
    if spec.kind is float:
        return (
            -math.inf if spec.minimum is None else float(spec.minimum),
            math.inf if spec.maximum is None else float(spec.maximum),
        )
    return None


@dataclass(frozen=True)
class Parameter:
    """One parameter: ``value`` is a bool, int, float or str (ROS has no null)."""

    name: str
    type_id: int
    value: Any
    description: str
    additional_constraints: str = ""
    #: ``(from, to)`` for an int or float with bounds (:func:`value_range`)
    value_range: tuple[int, int] | tuple[float, float] | None = None


class ReadOnlyParameters:
    """The answers of the parameter services of node ``node`` for ``params``.

    Args:
        params: the parameters, in the order ``list`` gives them
            (:meth:`from_config` makes them from a config dataclass).
        node: the node's fully qualified name (for the refusal messages).
        backend: the backend's name (for the refusal messages).
    """

    def __init__(self, params: list[Parameter], *, node: str, backend: str) -> None:
        self.node = node
        self.backend = backend
        self._params = {p.name: p for p in params}

    @classmethod
    def from_config(cls, config: Any, *, node: str, backend: str) -> ReadOnlyParameters:
        """One parameter per setting of ``config`` (a config dataclass instance, nested
        settings by their dotted names), with the value the node runs with, the field's
        help as its description, its range, and as its additional constraints its choices,
        its former names and, for an optional field, what ROS's stand-in for None means
        (``'' means unset``): the descriptor rclpy declares, all read-only."""
        values = config_mod.ros_values(config)
        params = [
            Parameter(
                name=s.name,
                type_id=TYPE_IDS[s.kind],
                value=values[s.name],
                description=s.description,
                additional_constraints="; ".join(constraint_notes(s)),
                value_range=value_range(s),
            )
            for s in config_mod.settings(type(config))
        ]
        return cls(params, node=node, backend=backend)

    @property
    def names(self) -> list[str]:
        return list(self._params)

    def __getitem__(self, name: str) -> Parameter:
        return self._params[name]

    def list_names(self, prefixes: list[str], depth: int) -> tuple[list[str], list[str]]:
        """``(names, prefixes)`` as ``ListParameters`` answers: names under any of
        ``prefixes`` (all when empty) at most ``depth`` levels below it (0: any)."""

        def shallow(rest: str) -> bool:
            return depth == DEPTH_RECURSIVE or rest.count(SEPARATOR) < depth

        names = []
        for name in self._params:
            if prefixes:
                hit = any(
                    name == p or (name.startswith(p + SEPARATOR) and shallow(name[len(p) + 1 :]))
                    for p in prefixes
                )
            else:
                hit = shallow(name)
            if hit:
                names.append(name)
        found: list[str] = []
        for name in names:
            prefix = name.rpartition(SEPARATOR)[0]
            if prefix and prefix not in found:
                found.append(prefix)
        return names, found

    def get(self, names: list[str]) -> list[tuple[int, Any]]:
        """``(type id, value)`` per name; ``(PARAMETER_NOT_SET, None)`` for unknown names."""
        out = []
        for name in names:
            param = self._params.get(name)
            out.append((PARAMETER_NOT_SET, None) if param is None else (param.type_id, param.value))
        return out

    def types(self, names: list[str]) -> list[int]:
        return [self._params[n].type_id if n in self._params else PARAMETER_NOT_SET for n in names]

    def describe(self, names: list[str]) -> list[Parameter]:
        """Descriptors (all read-only); an unknown name gets an empty, unset one."""
        return [
            self._params.get(
                n, Parameter(name=n, type_id=PARAMETER_NOT_SET, value=None, description="")
            )
            for n in names
        ]

    def refuse(self, name: str, type_id: int, value: Any) -> str:
        """The reason a set of ``name`` to ``value`` is refused (every set is)."""
        param = self._params.get(name)
        if param is None:
            return (
                f"parameter {name!r} is not declared on {self.node}: "
                f"it has {', '.join(self._params) or 'no parameters'}"
            )
        flag = "--" + name.replace("_", "-")
        if param.type_id == PARAMETER_BOOL:
            flag = flag if type_id != PARAMETER_BOOL or value else "--no-" + flag[2:]
        else:
            flag = f"{flag} {_format(type_id, value)}"
        return (
            f"parameter {name!r} is read-only on the {self.backend} backend: the node read its "
            f"settings once at start-up; restart it with {flag} (or run it on the rclpy "
            "backend)"
        )


def _format(type_id: int, value: Any) -> str:
    if type_id == PARAMETER_BOOL:
        return "true" if value else "false"
    if type_id == PARAMETER_DOUBLE and isinstance(value, float) and math.isnan(value):
        return "nan"
    if value is None:  # not set, or an array (no config field is one)
        return "<value>"
    return str(value)
