"""Validated configuration dataclasses, and the flags and parameters made from them.

Each component has one ``@dataclass(frozen=True, kw_only=True)`` config whose fields are
declared with :func:`option` (a help text, and optionally a range, the allowed names,
whether a running node takes a change, former names) and whose ``__post_init__`` calls
:func:`validate`. Configs compose: a field declared with :func:`group` holds another
config dataclass (``steps: StepSizes``), and a field declared with :func:`groups` holds
an :class:`OptionGroups`, one config per name a registry lists (the methods' options).
From that single definition this module makes

* the flat list of :class:`Setting` s, one per scalar field, named by its dotted path
  (``remobot.k``, ``steps.body_yaw_deg``): :func:`settings`;
* command-line flags, ``--remobot.k`` and its former names (``--k``):
  :func:`add_arguments` / :func:`from_namespace`;
* ROS 2 parameters of the same dotted names (nested YAML in parameter files): the
  rclpy backend declares them with descriptors made from the settings, the dds backend
  answers the read-only parameter services from them, :func:`from_parameters` reads
  them back;
* loading from a mapping, nested or dotted, such as a parameter YAML or a results
  file (:func:`from_mapping`), and back (:func:`to_dict`, :func:`flat`).

Field metadata (:func:`option`): ``help``; ``minimum`` / ``maximum`` (an inclusive range,
declared as the parameter's range); ``choices`` (the allowed strings, or a function that
returns them: a registry's names); ``runtime`` (a running node can take a change of this
field; every other parameter is read-only); ``aliases`` (former flat names, still
accepted by flags, mappings and ROS parameters).

Supported scalar types: ``bool``, ``int``, ``float``, ``str`` and ``X | None`` of those.
``None`` defaults become ``""`` (str), ``-1`` (int) or ``nan`` (float) as ROS
parameters, because ROS parameters have no null.
"""

from __future__ import annotations

import argparse
import dataclasses
import functools
import logging
import math
import types
import typing
from collections.abc import Callable, Iterator, Mapping, Sequence
from types import MappingProxyType
from typing import Any, TypeVar

from remobot_ros.errors import ConfigError

T = TypeVar("T")
G = TypeVar("G", bound="OptionGroups")
_SCALARS = (bool, int, float, str)
#: separates a group's name from its fields' names in flags and parameter names
SEPARATOR = "."
Choices = Sequence[str] | Callable[[], Sequence[str]]


def option(
    default: Any,
    help: str,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    choices: Choices | None = None,
    runtime: bool = False,
    aliases: Sequence[str] = (),
    **kwargs: Any,
) -> Any:
    """A config field with a help text (shown in ``--help`` and parameter descriptions).

    Args:
        minimum, maximum: the inclusive range of a number (:func:`validate`).
        choices: the allowed strings, or a function returning them (a registry).
        runtime: a running node applies a change of this field (``ros2 param set``);
            otherwise the ROS parameter is read-only.
        aliases: former flat names of the field (whole dotted paths from the top-level
            config), accepted wherever the name is.
    """
    meta = {
        "help": help,
        "minimum": minimum,
        "maximum": maximum,
        "choices": choices,
        "runtime": runtime,
        "aliases": tuple(aliases),
    }
    return dataclasses.field(default=default, metadata={**meta, **kwargs})


def group(cls: type, help: str = "", *, runtime: bool = False) -> Any:
    """A field holding the config dataclass ``cls`` (default: ``cls()``); its settings are
    named ``<field>.<name>`` (``runtime``: a running node takes a change of any of them)."""
    meta = {"help": help, "group": True, "runtime": runtime}
    return dataclasses.field(default_factory=cls, metadata=meta)


def groups(cls: type[OptionGroups], help: str = "", *, runtime: bool = False) -> Any:
    """A field holding an :class:`OptionGroups` ``cls``; its settings are named
    ``<group>.<name>`` (the field's own name is not part of them; ``runtime`` as for
    :func:`group`)."""
    meta = {"help": help, "groups": True, "runtime": runtime}
    return dataclasses.field(default_factory=cls, metadata=meta)


class OptionGroups:
    """One config per name that a registry lists, as an immutable mapping.

    Subclasses say which names and config classes there are in :meth:`group_types`,
    at call time: a registration made later is seen by every config made after it.
    ``OptionGroups(vinn={"k": 5})`` makes the missing groups at their defaults; a
    group is read as an attribute (``opts.vinn.k``) or an item (``opts["vinn"]``).
    """

    __slots__ = ("_groups",)
    _groups: Mapping[str, Any]

    @classmethod
    def group_types(cls) -> Mapping[str, type]:
        """Group name -> config dataclass."""
        raise NotImplementedError

    def __init__(self, **given: Any) -> None:
        types_ = self.group_types()
        unknown = sorted(set(given) - set(types_))
        if unknown:
            raise ConfigError(
                f"unknown option group(s) {', '.join(map(repr, unknown))}: expected some of "
                f"{', '.join(types_)}"
            )
        made: dict[str, Any] = {}
        for name, cls in types_.items():
            value = given.get(name)
            if value is None:
                value = cls()
            elif isinstance(value, Mapping):
                value = from_mapping(cls, value)
            elif not isinstance(value, cls):
                raise ConfigError(f"option group {name!r} must be a {cls.__name__}, got {value!r}")
            made[name] = value
        object.__setattr__(self, "_groups", MappingProxyType(made))

    def __getattr__(self, name: str) -> Any:
        if name.startswith("_"):
            raise AttributeError(name)
        try:
            return self._groups[name]
        except KeyError:
            raise AttributeError(f"{type(self).__name__} has no group {name!r}") from None

    def __setattr__(self, name: str, value: Any) -> None:
        raise dataclasses.FrozenInstanceError(f"cannot assign to {type(self).__name__}.{name}")

    def __getitem__(self, name: str) -> Any:
        return self._groups[name]

    def __iter__(self) -> Iterator[str]:
        return iter(self._groups)

    def __contains__(self, name: object) -> bool:
        return name in self._groups

    def items(self) -> Iterator[tuple[str, Any]]:
        return iter(self._groups.items())

    def replace(self: G, **changes: Any) -> G:
        """A copy with the groups in ``changes`` replaced."""
        return type(self)(**{**self._groups, **changes})

    def __eq__(self, other: object) -> bool:
        return (
            isinstance(other, OptionGroups)
            and type(other) is type(self)
            and (dict(self._groups) == dict(other._groups))
        )

    def __hash__(self) -> int:
        return hash(tuple(self._groups.items()))

    def __repr__(self) -> str:
        inner = ", ".join(f"{k}={v!r}" for k, v in self._groups.items())
        return f"{type(self).__name__}({inner})"

    def __reduce__(self) -> tuple[Any, ...]:  # spawned workers receive configs by pickle
        return _rebuild_groups, (type(self), dict(self._groups))


def _rebuild_groups(cls: type[OptionGroups], given: dict[str, Any]) -> OptionGroups:
    return cls(**given)


@dataclasses.dataclass(frozen=True)
class Setting:
    """One scalar field of a config, where ever it is nested: what its flag, its ROS
    parameter and its documentation are made from (see :func:`settings`)."""

    name: str  # the dotted path from the top-level config, e.g. "remobot.k"
    kind: type  # bool, int, float or str
    optional: bool  # the field may be None
    default: Any  # the dataclass default (None stays None; see ros_default)
    description: str
    minimum: float | None = None
    maximum: float | None = None
    choices: tuple[str, ...] = ()
    read_only: bool = True
    aliases: tuple[str, ...] = ()

    @property
    def ros_default(self) -> Any:
        """The default as a ROS parameter value (None -> its stand-in, module doc)."""
        return ros_value(self.kind, self.default)

    @property
    def flag(self) -> str:
        """``--remobot.k``, ``--max-steps``: the field names with ``-`` for ``_``."""
        return "--" + self.name.replace("_", "-")


def _choices(field: dataclasses.Field[Any]) -> tuple[str, ...]:
    choices = field.metadata.get("choices")
    if choices is None:
        return ()
    return tuple(choices() if callable(choices) else choices)


def _field_type(cls: type, field: dataclasses.Field[Any]) -> tuple[type, bool]:
    """(type, optional?) of a config field: a scalar type, a config dataclass or an
    :class:`OptionGroups` subclass."""
    hint = typing.get_type_hints(cls)[field.name]
    optional = False
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        args = [a for a in typing.get_args(hint) if a is not type(None)]
        optional = len(args) < len(typing.get_args(hint))
        if len(args) != 1:
            raise TypeError(f"{cls.__name__}.{field.name}: unsupported type {hint!r}")
        hint = args[0]
    nested = isinstance(hint, type) and (
        dataclasses.is_dataclass(hint) or issubclass(hint, OptionGroups)
    )
    if hint not in _SCALARS and not nested:
        raise TypeError(f"{cls.__name__}.{field.name}: unsupported type {hint!r}")
    return hint, optional


def fields(cls: type) -> list[dataclasses.Field[Any]]:
    """The top-level config fields of ``cls`` (a dataclass type), in declaration order."""
    if not dataclasses.is_dataclass(cls):
        raise TypeError(f"{cls!r} is not a dataclass")
    return [f for f in dataclasses.fields(cls) if f.init]


def _children(cls: type) -> list[tuple[str, type, dataclasses.Field[Any] | None]]:
    """(path part, type, field) of each direct child of ``cls``: its fields, or for an
    :class:`OptionGroups` its groups (field None)."""
    if issubclass(cls, OptionGroups):
        return [(name, t, None) for name, t in cls.group_types().items()]
    return [(f.name, _field_type(cls, f)[0], f) for f in fields(cls)]


def settings(cls: type) -> list[Setting]:
    """Every scalar field of ``cls`` and of the configs nested in it, in declaration order.

    Raises:
        TypeError: two fields with one dotted name (a group named like a field).
    """
    out: list[Setting] = []
    _collect(cls, "", out, runtime=False)
    seen: set[str] = set()
    for s in out:
        for name in (s.name, *s.aliases):
            if name in seen:
                raise TypeError(f"{cls.__name__}: two settings are named {name!r}")
            seen.add(name)
    return out


def _collect(cls: type, prefix: str, out: list[Setting], *, runtime: bool) -> None:
    for part, kind, field in _children(cls):
        if field is None or field.metadata.get("group") or field.metadata.get("groups"):
            inline = field is not None and field.metadata.get("groups")
            inherit = runtime or (field is not None and field.metadata.get("runtime", False))
            sub = prefix if inline else f"{prefix}{part}{SEPARATOR}"
            _collect(kind, sub, out, runtime=inherit)
            continue
        _, optional = _field_type(cls, field)
        meta = field.metadata
        out.append(
            Setting(
                name=prefix + part,
                kind=kind,
                optional=optional,
                default=None if field.default is dataclasses.MISSING else field.default,
                description=meta.get("help", ""),
                minimum=meta.get("minimum"),
                maximum=meta.get("maximum"),
                choices=_choices(field),
                read_only=not (runtime or meta.get("runtime", False)),
                aliases=tuple(a for a in meta.get("aliases", ()) if a != prefix + part),
            )
        )


def validate(config: Any) -> None:
    """Check ``config``'s own fields against their declared range and choices, and that a
    group holds its config class (nested configs validate themselves when made).

    Raises:
        ConfigError: naming the field, the value and what was expected (a NaN is outside
            every range; an unknown name lists the known ones).
    """
    cls = type(config)
    for f in fields(cls):
        value = getattr(config, f.name)
        if f.metadata.get("group") or f.metadata.get("groups"):
            kind = _field_type(cls, f)[0]
            if not isinstance(value, kind):
                raise ConfigError(
                    f"{cls.__name__}.{f.name} must be a {kind.__name__}, got {value!r}"
                )
            continue
        names = _choices(f)
        if names and value is not None and value not in names:
            label = f.metadata.get("label") or f.name.replace("_", " ")
            raise ConfigError(f"unknown {label} {value!r}: expected one of {', '.join(names)}")
        lo, hi = f.metadata.get("minimum"), f.metadata.get("maximum")
        if value is None or (lo is None and hi is None):
            continue
        if not ((lo is None or value >= lo) and (hi is None or value <= hi)):
            want = (
                f"within {lo}..{hi}"
                if lo is not None and hi is not None
                else (f">= {lo}" if lo is not None else f"<= {hi}")
            )
            raise ConfigError(f"{cls.__name__}.{f.name} must be {want}, got {value!r}")


def coerce(setting: Setting, value: Any, *, owner: str = "") -> Any:
    """``value`` (a string from a flag, a YAML or JSON scalar) as ``setting``'s type.

    Raises:
        ConfigError: a value of the wrong type, naming ``owner.setting``.
    """
    name, kind = f"{owner}.{setting.name}" if owner else setting.name, setting.kind
    if value is None:
        if setting.optional:
            return None
        raise ConfigError(f"{name} must be a {kind.__name__}, got None")
    if kind is bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in ("true", "false", "1", "0", "yes", "no"):
            return value.lower() in ("true", "1", "yes")
        raise ConfigError(f"{name} must be true or false, got {value!r}")
    if kind is int:
        try:
            if isinstance(value, bool) or not isinstance(value, int | str | float):
                raise ValueError
            as_float = float(value)
            if not as_float.is_integer():
                raise ValueError
        except (ValueError, OverflowError):
            raise ConfigError(f"{name} must be an integer, got {value!r}") from None
        return int(as_float)
    if kind is float:
        try:
            if isinstance(value, bool):
                raise TypeError
            return float(value)
        except (TypeError, ValueError):
            raise ConfigError(f"{name} must be a number, got {value!r}") from None
    if not isinstance(value, str):
        raise ConfigError(f"{name} must be a string, got {value!r}")
    return value


def _flatten(values: Mapping[str, Any], prefix: str, out: dict[str, Any]) -> None:
    for key, value in values.items():
        if isinstance(value, Mapping):
            _flatten(value, f"{prefix}{key}{SEPARATOR}", out)
        else:
            out[prefix + str(key)] = value


def canonical(cls: type, values: Mapping[str, Any]) -> dict[str, Any]:
    """``values`` (nested mappings, dotted names or former names) as dotted name -> value.

    Raises:
        ConfigError: an unknown name (the known ones are listed), or a name given both
            as itself and under a former name.
    """
    flat: dict[str, Any] = {}
    _flatten(values, "", flat)
    known = settings(cls)
    alias_of = {a: s.name for s in known for a in s.aliases}
    out: dict[str, Any] = {}
    unknown = []
    for key, value in flat.items():
        name = alias_of.get(key, key)
        if name in out:
            raise ConfigError(f"{cls.__name__}: {name!r} is given twice (also as {key!r})")
        out[name] = value
        if name not in {s.name for s in known}:
            unknown.append(key)
    if unknown:
        raise ConfigError(
            f"unknown {cls.__name__} field(s) {', '.join(map(repr, sorted(unknown)))}: "
            f"expected some of {', '.join(s.name for s in known)}"
        )
    return out


def from_mapping(cls: type[T], values: Mapping[str, Any]) -> T:
    """Build ``cls`` from a mapping (nested as YAML, or dotted names, or former names),
    coercing each value; unknown keys are refused by name."""
    flat = canonical(cls, values)
    by_name = {s.name: s for s in settings(cls)}
    coerced = {n: coerce(by_name[n], v, owner=cls.__name__) for n, v in flat.items()}
    return typing.cast(T, _build(cls, "", coerced))


def _build(cls: type, prefix: str, values: Mapping[str, Any]) -> Any:
    return cls(**_kwargs(cls, prefix, values))


def _kwargs(cls: type, prefix: str, values: Mapping[str, Any]) -> dict[str, Any]:
    """The constructor arguments of ``cls`` from dotted name -> value (below ``prefix``)."""
    kwargs: dict[str, Any] = {}
    for part, kind, field in _children(cls):
        nested = field is None or field.metadata.get("group") or field.metadata.get("groups")
        if nested:
            inline = field is not None and field.metadata.get("groups")
            sub = prefix if inline else f"{prefix}{part}{SEPARATOR}"
            if inline or any(k.startswith(sub) for k in values):
                kwargs[part] = _build(kind, sub, values)
        elif prefix + part in values:
            kwargs[part] = values[prefix + part]
    return kwargs


def takes_any_name(cls: type[T]) -> type[T]:
    """Class decorator: ``cls(**kwargs)`` also takes settings of nested configs by their
    dotted or former names (``EvalConfig(k=3, vinn_k=5)``, ``DemoConfig(k=3, l=5)``),
    merged into the groups that hold them, which then validate them as always; and an
    instance reads them by their former names too (``config.k``, as before nesting).

    Raises (from the constructor):
        ConfigError: an unknown name (the known ones are listed).
    """
    init = cls.__init__
    own = {f.name for f in fields(cls)}

    @functools.wraps(init)
    def init_any_name(self: Any, **kwargs: Any) -> None:
        extra = {k: kwargs.pop(k) for k in list(kwargs) if k not in own}
        if extra:
            values: dict[str, Any] = {}
            for part, _kind, field in _children(cls):
                if part not in kwargs:
                    continue
                if field is not None and (
                    field.metadata.get("group") or field.metadata.get("groups")
                ):
                    inline = field.metadata.get("groups")
                    _collect_values(kwargs.pop(part), "" if inline else part + SEPARATOR, values)
            values.update(canonical(cls, extra))
            kwargs.update(_kwargs(cls, "", values))
        init(self, **kwargs)

    def former_attribute(self: Any, name: str) -> Any:
        if not name.startswith("_"):
            target = {a: s.name for s in settings(cls) for a in s.aliases}.get(name)
            if target is not None:
                return flat(self)[target]
        raise AttributeError(f"{cls.__name__!r} object has no attribute {name!r}")

    cls.__init__ = init_any_name  # type: ignore[method-assign]
    cls.__getattr__ = former_attribute  # type: ignore[attr-defined]
    return cls


_log = logging.getLogger(__name__)


def _warn_former(option_string: str | None, flag: str) -> None:
    if option_string is not None and option_string != flag and option_string != "--no-" + flag[2:]:
        _log.warning("%s is the former name of %s; it still works", option_string, flag)


class _StoreSetting(argparse.Action):
    """Stores the value; a former flag name (``--k``) is taken with a warning naming the new
    one (``--remobot.k``), as a former ROS parameter name is."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        _warn_former(option_string, self.option_strings[0])
        setattr(namespace, self.dest, values)


class _SwitchSetting(argparse.BooleanOptionalAction):
    """``--flag`` / ``--no-flag``, with :class:`_StoreSetting`'s warning for former names."""

    def __call__(
        self,
        parser: argparse.ArgumentParser,
        namespace: argparse.Namespace,
        values: Any,
        option_string: str | None = None,
    ) -> None:
        _warn_former(option_string, self.option_strings[0])
        super().__call__(parser, namespace, values, option_string)


def add_arguments(parser: argparse.ArgumentParser, cls: type) -> None:
    """Add one flag per setting of ``cls`` (``max_steps`` -> ``--max-steps``,
    ``remobot.k`` -> ``--remobot.k``), and its former names as aliases (``--k``, taken
    with a warning naming the new flag).

    Flags default to ``None`` (meaning "keep the dataclass default"), so
    :func:`given_values` can tell what the user actually set.
    """
    group_ = parser.add_argument_group(cls.__name__)
    for s in settings(cls):
        help_text = s.description
        if s.choices:
            help_text += f" (one of: {', '.join(s.choices)})"
        help_text += f" (default: {s.default!r})"
        flags = [s.flag, *("--" + a.replace("_", "-") for a in s.aliases)]
        if s.kind is bool:
            group_.add_argument(
                *flags,
                dest=s.name,
                default=None,
                action=_SwitchSetting,
                help=help_text,
            )
        else:
            metavar = s.kind.__name__.upper()
            group_.add_argument(
                *flags,
                dest=s.name,
                default=None,
                type=str,
                metavar=metavar,
                help=help_text,
                action=_StoreSetting,
            )


def given_values(cls: type, namespace: argparse.Namespace) -> dict[str, Any]:
    """The settings of ``cls`` the user set on the command line: dotted name -> value."""
    return {
        s.name: getattr(namespace, s.name)
        for s in settings(cls)
        if getattr(namespace, s.name, None) is not None
    }


def from_namespace(cls: type[T], namespace: argparse.Namespace, **overrides: Any) -> T:
    """Build ``cls`` from parsed flags (only those the user gave) plus ``overrides``
    (dotted or former names)."""
    values = given_values(cls, namespace)
    values.update(canonical(cls, overrides))
    return from_mapping(cls, values)


def to_flags(config: Any) -> list[str]:
    """The command line that :func:`add_arguments` and :func:`from_namespace` read back as
    ``config`` (every setting but those that are None: ``--remobot.k 10``, ``--no-offline``)."""
    out: list[str] = []
    kinds = {s.name: s for s in settings(type(config))}
    for name, value in flat(config).items():
        flag = kinds[name].flag
        if isinstance(value, bool):
            out.append(flag if value else "--no-" + flag[2:])
        elif value is not None:
            out += [flag, str(value)]
    return out


def ros_value(kind: type, value: Any) -> Any:
    """``value`` as a ROS parameter value of a ``kind`` field (None -> its stand-in)."""
    if value is not None:
        return float(value) if kind is float else value
    return {str: "", int: -1, float: math.nan, bool: False}[kind]


def from_parameters(cls: type[T], get: Callable[[str], Any]) -> T:
    """Build ``cls`` from ``get(dotted name) -> value`` (e.g. rclpy parameter values).

    ROS's stand-ins for None (see module doc) map back to None for optional fields.
    """
    values = {}
    for s in settings(cls):
        value = get(s.name)
        if s.optional and (
            (s.kind is str and value == "")
            or (s.kind is int and value == -1)
            or (s.kind is float and isinstance(value, float) and math.isnan(value))
        ):
            value = None
        values[s.name] = value
    return from_mapping(cls, values)


def flat(config: Any) -> dict[str, Any]:
    """Every setting of ``config`` (an instance): dotted name -> value."""
    out: dict[str, Any] = {}
    _collect_values(config, "", out)
    return out


def _collect_values(obj: Any, prefix: str, out: dict[str, Any]) -> None:
    for part, _kind, field in _children(type(obj)):
        value = obj[part] if isinstance(obj, OptionGroups) else getattr(obj, part)
        if field is None or field.metadata.get("group") or field.metadata.get("groups"):
            inline = field is not None and field.metadata.get("groups")
            _collect_values(value, prefix if inline else f"{prefix}{part}{SEPARATOR}", out)
        else:
            out[prefix + part] = value


def to_dict(config: Any) -> dict[str, Any]:
    """A JSON-ready nested dict of a config (for results files, bag metadata, YAML)."""
    out: dict[str, Any] = {}
    for name, value in flat(config).items():
        *parents, last = name.split(SEPARATOR)
        node = out
        for p in parents:
            node = node.setdefault(p, {})
        node[last] = value
    return out


def ros_values(config: Any) -> dict[str, Any]:
    """Every setting of ``config`` as a ROS parameter value: dotted name -> value (None
    as ROS's stand-in, see the module doc)."""
    kinds = {s.name: s.kind for s in settings(type(config))}
    return {name: ros_value(kinds[name], v) for name, v in flat(config).items()}


def runtime_fields(cls: type) -> list[str]:
    """The settings of ``cls`` a running node can take a change of (dotted names)."""
    return [s.name for s in settings(cls) if not s.read_only]


def former_names(cls: type, values: Mapping[str, Any]) -> dict[str, str]:
    """Former name -> dotted name, for each key of ``values`` that is a former name of a
    setting of ``cls`` (so a caller can say that a name changed)."""
    alias_of = {a: s.name for s in settings(cls) for a in s.aliases}
    return {k: alias_of[k] for k in values if k in alias_of}
