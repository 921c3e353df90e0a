"""Config dataclasses -> CLI flags, ROS parameters and mappings, from one definition."""

from __future__ import annotations

import argparse
import math
from dataclasses import dataclass

import pytest

from remobot_ros.config import (
    Setting,
    add_arguments,
    from_mapping,
    from_namespace,
    from_parameters,
    option,
    runtime_fields,
    settings,
    to_dict,
    validate,
)
from remobot_ros.errors import ConfigError


@dataclass(frozen=True, kw_only=True)
class DemoConfig:
    k: int = option(10, "top-K similar states")
    rate_hz: float = option(15.0, "loop rate")
    encoder: str = option("thumbnail", "encoder id")
    lockstep: bool = option(True, "wait for executed")
    dataset: str | None = option(None, "dataset path")
    max_steps: int | None = option(None, "step limit")

    def __post_init__(self) -> None:
        if self.k < 1:
            raise ConfigError(f"DemoConfig.k must be >= 1, got {self.k!r}")


def parse(argv):
    parser = argparse.ArgumentParser()
    add_arguments(parser, DemoConfig)
    return from_namespace(DemoConfig, parser.parse_args(argv))


def test_flags_default_to_the_dataclass_defaults():
    assert parse([]) == DemoConfig()


def test_flags_set_and_coerce_each_type():
    cfg = parse(["--k", "5", "--rate-hz", "2.5", "--encoder", "dinov2-small",
                 "--no-lockstep", "--dataset", "x.npz", "--max-steps", "40"])  # fmt: skip
    assert cfg == DemoConfig(
        k=5, rate_hz=2.5, encoder="dinov2-small", lockstep=False, dataset="x.npz", max_steps=40
    )


def test_validation_runs_for_flags():
    with pytest.raises(ConfigError, match=r"DemoConfig\.k must be >= 1, got 0"):
        parse(["--k", "0"])
    with pytest.raises(ConfigError, match=r"DemoConfig\.k must be an integer, got '2\.5'"):
        parse(["--k", "2.5"])


def test_help_lists_every_field_with_its_help():
    parser = argparse.ArgumentParser()
    add_arguments(parser, DemoConfig)
    text = parser.format_help()
    for flag, words in [("--k", "top-K"), ("--rate-hz", "loop rate"), ("--max-steps", "step")]:
        assert flag in text
        assert words in text


def test_mapping_rejects_unknown_and_badly_typed_keys():
    assert from_mapping(DemoConfig, {"k": 3}).k == 3
    with pytest.raises(ConfigError, match=r"unknown DemoConfig field\(s\) 'kk'"):
        from_mapping(DemoConfig, {"kk": 3})
    with pytest.raises(ConfigError, match=r"DemoConfig\.lockstep must be true or false"):
        from_mapping(DemoConfig, {"lockstep": "maybe"})
    with pytest.raises(ConfigError, match=r"DemoConfig\.rate_hz must be a number"):
        from_mapping(DemoConfig, {"rate_hz": "fast"})
    with pytest.raises(ConfigError, match=r"DemoConfig\.k must be a int, got None"):
        from_mapping(DemoConfig, {"k": None})


def test_ros_parameters_round_trip_none_defaults():
    specs = {spec.name: spec for spec in settings(DemoConfig)}
    assert list(specs) == list(to_dict(DemoConfig()))
    assert specs["dataset"].ros_default == ""
    assert specs["max_steps"].ros_default == -1
    declared = {name: spec.ros_default for name, spec in specs.items()} | {"k": 7}  # k:=7 given
    cfg = from_parameters(DemoConfig, declared.__getitem__)
    assert cfg == DemoConfig(k=7)


@dataclass(frozen=True, kw_only=True)
class RangedConfig:
    k: int = option(10, "neighbours", minimum=1, runtime=True)
    gain: float = option(0.5, "a gain", minimum=0.0, maximum=1.0)
    name: str = option("x", "a name", runtime=True)

    def __post_init__(self) -> None:
        validate(self)


def test_ranges_are_checked_and_become_parameter_ranges():
    assert RangedConfig(k=1, gain=1.0).gain == 1.0
    with pytest.raises(ConfigError, match=r"RangedConfig\.k must be >= 1, got 0"):
        RangedConfig(k=0)
    with pytest.raises(ConfigError, match=r"RangedConfig\.gain must be within 0\.0\.\.1\.0, got 2"):
        from_mapping(RangedConfig, {"gain": 2})
    with pytest.raises(ConfigError, match=r"gain must be within .* got nan"):
        RangedConfig(gain=math.nan)
    assert settings(RangedConfig) == [
        Setting("k", int, False, 10, "neighbours", 1, None, read_only=False),
        Setting("gain", float, False, 0.5, "a gain", 0.0, 1.0, read_only=True),
        Setting("name", str, False, "x", "a name", None, None, read_only=False),
    ]
    assert runtime_fields(RangedConfig) == ["k", "name"]


def test_to_dict_is_json_ready():
    d = to_dict(DemoConfig())
    assert d == {"k": 10, "rate_hz": 15.0, "encoder": "thumbnail", "lockstep": True,
                 "dataset": None, "max_steps": None}  # fmt: skip
    assert not math.isnan(d["rate_hz"])


@dataclass(frozen=True, kw_only=True)
class _Renamed:
    speed: float = option(1.0, "speed", aliases=("old_speed",))
    armed: bool = option(False, "armed", aliases=("old_armed",))


def _parse_renamed(argv):
    parser = argparse.ArgumentParser()
    add_arguments(parser, _Renamed)
    return from_namespace(_Renamed, parser.parse_args(argv))


def test_former_flag_names_work_with_a_warning_naming_the_new_one(caplog):
    with caplog.at_level("WARNING", logger="remobot_ros.config"):
        cfg = _parse_renamed(["--old-speed", "2.5", "--old-armed"])
    assert cfg == _Renamed(speed=2.5, armed=True)
    text = caplog.text
    assert "--old-speed is the former name of --speed" in text
    assert "--old-armed is the former name of --armed" in text
    caplog.clear()
    with caplog.at_level("WARNING", logger="remobot_ros.config"):
        assert _parse_renamed(["--speed", "3", "--no-armed"]) == _Renamed(speed=3.0)
    assert caplog.text == ""
