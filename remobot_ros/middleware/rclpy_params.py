"""ROS 2 parameters of a node's config dataclass on rclpy: descriptors and run-time changes.

Every setting (:func:`remobot_ros.config.settings`: a field, or a field of a nested
config, named by its dotted path such as ``remobot.k``) becomes a parameter declared
with a ``ParameterDescriptor`` (:func:`descriptor`): its type, the field's help as the
description, the field's range (``IntegerRange`` / ``FloatingPointRange``; one-sided
ranges run to the int64 limit or infinity), ``read_only`` unless the field is marked
``runtime`` (:func:`remobot_ros.config.option`), and in ``additional_constraints``, "; "
apart: its allowed names (``one of: ...``), its former names (``formerly k``), what an
optional field's stand-in for None means (``'' means unset``) and, when read-only,
``read-only: set it when the node starts`` (the dds backend describes the same, from the
same helpers in :mod:`~remobot_ros.middleware.read_only_params`). Values given by the
node's flags are declared with ``ignore_override``, so the parameters always equal the
config in force (``ros2 param get/dump`` tell the truth).

:class:`ConfigWatcher` is the ``add_on_set_parameters_callback``: a ``ros2 param set`` of
a field is validated through the same config dataclass (all the config's checks, not
only the range) and handed to the node's ``apply_config``; a value the config refuses,
or the node cannot take, is refused with the reason, and rclpy itself refuses read-only
fields and out-of-range values before the callback runs. Nothing is accepted and
ignored.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

from rcl_interfaces.msg import (
    FloatingPointRange,
    IntegerRange,
    ParameterDescriptor,
    ParameterType,
    SetParametersResult,
)

from remobot_ros import config as config_mod
from remobot_ros.errors import ConfigError
from remobot_ros.middleware.read_only_params import constraint_notes, value_range

_TYPES = {
    bool: ParameterType.PARAMETER_BOOL,
    int: ParameterType.PARAMETER_INTEGER,
    float: ParameterType.PARAMETER_DOUBLE,
    str: ParameterType.PARAMETER_STRING,
}


def descriptor(spec: config_mod.Setting) -> ParameterDescriptor:
    """The ``ParameterDescriptor`` of one setting."""
    desc = ParameterDescriptor(
        name=spec.name,
        type=_TYPES[spec.kind],
        description=spec.description,
        read_only=spec.read_only,
    )
    constraints = constraint_notes(spec)
    if spec.read_only:
        constraints.append("read-only: set it when the node starts")
    desc.additional_constraints = "; ".join(constraints)
    bounds = value_range(spec)
    if bounds is not None and spec.kind is int:
        desc.integer_range = [IntegerRange(from_value=bounds[0], to_value=bounds[1], step=0)]
    elif bounds is not None:
        desc.floating_point_range = [
            FloatingPointRange(from_value=bounds[0], to_value=bounds[1], step=0.0)
        ]
    return desc


def declare(node: Any, cls: type, given: Mapping[str, Any]) -> dict[str, Any]:
    """Declare one parameter per setting of ``cls`` on ``node``; returns the values read
    back, by dotted name.

    Settings in ``given`` (the node's flags, code overrides, a former name's value) are
    declared with that value and ``ignore_override``; the others take the dataclass
    default unless a ROS override (``-p``, a parameter file, a launch file) sets them.

    Raises:
        ConfigError: an override of a wrong type or out of range, naming the parameter.
    """
    from rclpy.exceptions import (
        InvalidParameterTypeException,
        InvalidParameterValueException,
    )

    values: dict[str, Any] = {}
    for spec in config_mod.settings(cls):
        value = (
            config_mod.ros_value(spec.kind, given[spec.name])
            if spec.name in given
            else spec.ros_default
        )
        try:
            param = node.declare_parameter(
                spec.name, value, descriptor(spec), ignore_override=spec.name in given
            )
        except (InvalidParameterTypeException, InvalidParameterValueException) as exc:
            raise ConfigError(
                f"parameter {spec.name!r} of {node.get_name()}: {exc} (expected a "
                f"{spec.kind.__name__}{_range_text(spec)}: {spec.description})"
            ) from None
        values[spec.name] = param.value
    return values


def _range_text(spec: config_mod.Setting) -> str:
    if spec.minimum is None and spec.maximum is None:
        return ""
    return f" within {spec.minimum}..{spec.maximum}"


class ConfigWatcher:
    """The node's ``on_set_parameters`` callback for the settings of ``config``'s class.

    Args:
        config: the config in force (what :meth:`Context.load_config` returned).
        apply: the node's ``apply_config(new_config)``; raises :class:`ConfigError`
            to refuse a change it cannot take.
    """

    def __init__(self, config: Any, apply: Callable[[Any], None]) -> None:
        self.config = config
        self.apply = apply
        self.cls = type(config)
        self.kinds = {s.name: s.kind for s in config_mod.settings(self.cls)}

    def __call__(self, parameters: list[Any]) -> SetParametersResult:
        changes = {p.name: p.value for p in parameters if p.name in self.kinds}
        if not changes:
            return SetParametersResult(successful=True)  # use_sim_time and the like
        current = config_mod.flat(self.config)

        def value(name: str) -> Any:
            if name in changes:
                return changes[name]
            return config_mod.ros_value(self.kinds[name], current[name])

        try:
            candidate = config_mod.from_parameters(self.cls, value)
            self.apply(candidate)
        except ConfigError as exc:
            return SetParametersResult(successful=False, reason=str(exc))
        self.config = candidate
        return SetParametersResult(successful=True)
