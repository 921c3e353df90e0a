"""ROS arguments and use_sim_time where there is no rcl (dds, inproc): ``-p`` and
``--params-file`` as rcl reads them, the node clock on ``/clock``, timers on it."""

from __future__ import annotations

import time
from dataclasses import dataclass

import pytest

from remobot_ros import config
from remobot_ros.errors import ConfigError
from remobot_ros.middleware import Clock, Time, open_backend
from remobot_ros.middleware.inproc import Bus
from remobot_ros.middleware.ros_args import parse_ros_args
from remobot_ros.topics import CLOCK_TOPIC


def test_parameters_from_flags_and_files_later_wins(tmp_path):
    params = tmp_path / "p.yaml"
    params.write_text(
        "/**:\n  ros__parameters:\n    k: 4\n    use_sim_time: true\n"
        "policy_node:\n  ros__parameters:\n    k: 6\n    method: dtw\n"
        "other_node:\n  ros__parameters:\n    k: 99\n"
    )
    args = ["prog", "--flag", "--ros-args", "-p", "k:=3", "--params-file", str(params),
            "-r", "a:=b", "--", "--not-ros", "--ros-args", "--param", "bags:=''"]  # fmt: skip
    got = parse_ros_args(args, node_name="policy_node")
    assert got.parameters == {"k": 6, "use_sim_time": True, "method": "dtw", "bags": ""}
    assert got.ignored == []  # -r is a remapping rule (test_middleware_remap.py)
    assert [(r.source, r.target) for r in got.rules] == [("a", "b")]
    ns = parse_ros_args(["--ros-args", "--params-file", str(params)], node_name="x")
    assert ns.parameters == {"k": 4, "use_sim_time": True}  # the wildcard only
    with pytest.raises(ConfigError, match=r"-p 'k=3': expected NAME:=VALUE"):
        parse_ros_args(["--ros-args", "-p", "k=3"], node_name="n")
    with pytest.raises(ConfigError, match=r"--params-file needs a value"):
        parse_ros_args(["--ros-args", "--params-file"], node_name="n")
    with pytest.raises(ConfigError, match=r"parameter file .*missing.yaml"):
        parse_ros_args(["--ros-args", "--params-file", str(tmp_path / "missing.yaml")],
                       node_name="n")  # fmt: skip


@dataclass(frozen=True, kw_only=True)
class _Config:
    k: int = config.option(10, "K", minimum=1)
    method: str = config.option("remobot", "method")

    def __post_init__(self) -> None:
        config.validate(self)


def test_a_node_on_inproc_takes_its_ros_parameters_below_the_flags():
    ros_args = ["--ros-args", "-p", "k:=3", "-p", "method:=dtw"]
    ctx = open_backend("inproc", node_name="n", bus=Bus(), ros_args=ros_args)
    assert ctx.load_config(_Config) == _Config(k=3, method="dtw")
    assert ctx.load_config(_Config, overrides={"k": 5}).k == 5  # flags win
    bad = open_backend("inproc", node_name="m", bus=Bus(), ros_args=["--ros-args", "-p", "k:=0"])
    with pytest.raises(ConfigError, match=r"_Config\.k must be >= 1, got 0"):
        bad.load_config(_Config)


@pytest.mark.parametrize("backend", ["inproc", "dds"])
def test_use_sim_time_the_clock_and_timers_follow_clock(backend):
    bus = Bus()
    sim = ["--ros-args", "-p", "use_sim_time:=true"]
    node = open_backend(backend, node_name="sim_node", bus=bus, ros_args=sim)
    source = open_backend(backend, node_name="clock_source", bus=bus)
    try:
        assert node.use_sim_time
        assert not source.use_sim_time
        assert node.now_ns() == 0  # before the first /clock, as in ROS 2
        ticks: list[int] = []
        steady: list[int] = []
        node.create_timer(1.0, lambda: ticks.append(node.now_ns()))  # 1 s of simulated time
        node.create_timer(0.05, lambda: steady.append(1), steady=True)
        clock = source.create_publisher(CLOCK_TOPIC, "clock")
        deadline = time.monotonic() + 10
        sim_ns = 0
        while time.monotonic() < deadline and len(ticks) < 3:
            sim_ns += 250_000_000  # 0.25 s of simulated time per message
            clock.publish(Clock(clock=Time.from_ns(sim_ns)))
            node.spin_until(lambda: node.now_ns() == sim_ns, timeout_s=2)  # noqa: B023
            for _ in range(3):
                node.spin_once(0.0)
        assert node.now_ns() == sim_ns
        assert ticks[:3] == [1_000_000_000, 2_000_000_000, 3_000_000_000]
        node.spin_until(lambda: bool(steady), timeout_s=2)
        assert steady  # the steady timer runs on the wall clock, whatever /clock says
        assert source.now_ns() > 1_600_000_000 * 10**9  # no use_sim_time: system time
    finally:
        node.shutdown()
        source.shutdown()
