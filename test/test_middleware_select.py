"""Choosing a backend: flag, REMOBOT_MIDDLEWARE, default, auto (rclpy absent here)."""

from __future__ import annotations

import argparse
import importlib.metadata
import subprocess
import sys
import textwrap
import threading

import pytest

from remobot_ros.errors import ConfigError, MissingDependencyError
from remobot_ros.middleware import (
    BACKENDS,
    ENV_VAR,
    add_middleware_argument,
    choose_backend,
    open_backend,
    rclpy_importable,
    split_ros_args,
)
from remobot_ros.middleware import select as select_mod
from remobot_ros.middleware.inproc import Bus, InprocContext


@pytest.fixture
def no_env(monkeypatch):
    monkeypatch.delenv(ENV_VAR, raising=False)


def test_backends_listed_once():
    assert BACKENDS == ("rclpy", "dds", "inproc")


@pytest.mark.parametrize("value", ["bogus", "ros2", "rclcpp", "dds,inproc"])
def test_bad_env_value_names_the_choices(monkeypatch, value):
    monkeypatch.setenv(ENV_VAR, value)
    with pytest.raises(ConfigError) as err:
        choose_backend()
    message = str(err.value)
    assert repr(value) in message
    assert ENV_VAR in message
    for name in (*BACKENDS, "auto"):
        assert name in message
    with pytest.raises(ConfigError, match=ENV_VAR):
        open_backend(node_name="n")


def test_bad_flag_value_names_the_choices(no_env):
    with pytest.raises(ConfigError, match=r"'zmq' \(from the middleware flag\).*rclpy, dds"):
        choose_backend("zmq")


def test_precedence_flag_env_default(monkeypatch, no_env):
    assert choose_backend(default="inproc") == "inproc"
    monkeypatch.setenv(ENV_VAR, " DDS ")
    assert choose_backend(default="inproc") == "dds"  # env beats the caller's default
    assert choose_backend("inproc") == "inproc"  # the flag beats env
    monkeypatch.setenv(ENV_VAR, "")
    assert choose_backend(default="inproc") == "inproc"  # empty = unset


def test_auto_without_rclpy_is_dds(monkeypatch, no_env):
    monkeypatch.setattr(select_mod, "available", lambda name: name != "rclpy")
    assert choose_backend() == "dds"
    assert choose_backend("auto") == "dds"
    monkeypatch.setenv(ENV_VAR, "auto")
    assert choose_backend(default="inproc") == "dds"  # explicit auto beats a default


def test_auto_with_rclpy_importable_is_rclpy(monkeypatch, no_env):
    monkeypatch.setattr(select_mod, "available", lambda name: True)
    assert choose_backend() == "rclpy"


def test_type_check_sources_stay_out_of_the_runtime_env():
    # .ci/check_rclpy_types.sh installs rclpy-intellisense into build/, never the venv
    with pytest.raises(importlib.metadata.PackageNotFoundError):
        importlib.metadata.distribution("rclpy-intellisense")


def test_stub_rclpy_without_c_extension_counts_as_absent(tmp_path, monkeypatch, no_env):
    """A package named rclpy whose import fails (sources without _rclpy_pybind11)."""
    pkg = tmp_path / "rclpy"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("from rclpy.impl import _rclpy_pybind11  # noqa\n")
    (pkg / "impl").mkdir()
    (pkg / "impl" / "__init__.py").write_text("")
    monkeypatch.syspath_prepend(str(tmp_path))
    real = {name: mod for name, mod in sys.modules.items() if name.split(".")[0] == "rclpy"}
    for name in real:
        del sys.modules[name]
    try:
        assert not rclpy_importable()
        assert choose_backend() == "dds"
    finally:  # the stub's rclpy.impl would shadow the real one for the later tests
        for name in [n for n in sys.modules if n.split(".")[0] == "rclpy"]:
            del sys.modules[name]
        sys.modules.update(real)


def test_forcing_rclpy_when_absent_says_what_to_do(monkeypatch):
    monkeypatch.setattr(select_mod, "available", lambda name: name != "rclpy")
    monkeypatch.setenv(ENV_VAR, "rclpy")
    with pytest.raises(MissingDependencyError, match=r"setup\.bash.*REMOBOT_MIDDLEWARE=dds"):
        open_backend(node_name="n")


def test_open_backend_inproc(monkeypatch):
    monkeypatch.setenv(ENV_VAR, "inproc")
    bus = Bus()
    with open_backend(node_name="policy_node", namespace="r1", bus=bus) as ctx:
        assert isinstance(ctx, InprocContext)
        assert ctx.backend == "inproc"
        assert ctx.bus is bus
        assert ctx.namespace == "/r1"


def test_middleware_flag(no_env):
    parser = argparse.ArgumentParser()
    add_middleware_argument(parser)
    assert parser.parse_args([]).middleware is None
    assert parser.parse_args(["--middleware", "dds"]).middleware == "dds"
    with pytest.raises(SystemExit):
        parser.parse_args(["--middleware", "corba"])


@pytest.mark.parametrize(
    ("argv", "own", "ros"),
    [
        ([], [], []),
        (["--k", "3"], ["--k", "3"], []),
        (
            ["--k", "3", "--ros-args", "-p", "k:=4", "-r", "a:=b"],
            ["--k", "3"],
            ["--ros-args", "-p", "k:=4", "-r", "a:=b"],
        ),
        (["--ros-args", "-p", "k:=4", "--", "--seed", "1"], ["--seed", "1"], None),
    ],
)
def test_split_ros_args(argv, own, ros):
    got_own, got_ros = split_ros_args(argv)
    assert got_own == own
    assert got_ros == (ros if ros is not None else ["--ros-args", "-p", "k:=4", "--"])


def test_importing_the_package_imports_no_backend():
    code = textwrap.dedent(
        """
        import sys
        import remobot_ros.middleware
        from remobot_ros.middleware import choose_backend
        loaded = sorted(m for m in sys.modules if m.split('.')[0] in ('cyclonedds', 'rclpy'))
        assert not loaded, loaded
        assert 'torch' not in sys.modules
        """
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert out.returncode == 0, out.stderr


@pytest.mark.parametrize("backend", ["inproc", "dds"])
def test_ros_arguments_outside_rclpy_apply_their_parameters_and_keep_the_rest(backend):
    """``--ros-args`` (what ``ros2 launch`` adds) reach every backend: dds and inproc take
    ``-p`` and ``-r`` (as rcl does) and keep what they cannot apply (``--log-level``) for
    the node to report."""
    args = ["--ros-args", "-p", "max_steps:=40", "-r", "__ns:=/robot1", "--log-level",
            "debug", "--"]  # fmt: skip
    ctx = open_backend(backend, node_name="args_probe", ros_args=args)
    try:
        assert ctx.ros_parameters == {"max_steps": 40}
        assert ctx.namespace == "/robot1"
        assert ctx.ignored_ros_args == ["--log-level", "debug"]
    finally:
        ctx.shutdown()
    quiet = open_backend(backend, node_name="args_probe_quiet", ros_args=["--ros-args", "--"])
    try:
        assert quiet.ignored_ros_args == []
    finally:
        quiet.shutdown()


def test_a_node_names_the_ros_arguments_it_cannot_apply():
    """A node on inproc started with ``--log-level`` (which only rcl applies; ``-p`` and
    ``-r`` it applies) says so at start, naming the argument, and keeps running."""
    proc = subprocess.Popen(
        [
            *(sys.executable, "-m", "remobot_ros.nodes.recorder", "--middleware", "inproc"),
            *("--ros-args", "-p", "task:=gap_cover", "-r", "__ns:=/robot1"),
            *("--log-level", "debug"),
        ],
        stderr=subprocess.PIPE,
        text=True,
    )
    watchdog = threading.Timer(60.0, proc.kill)  # no warning: the read below ends anyway
    watchdog.start()
    try:
        line = proc.stderr.readline()
        while line and "ROS arguments" not in line:
            line = proc.stderr.readline()
        assert "not applied on the inproc backend: --log-level debug" in line
        assert "__ns" not in line  # applied
        assert proc.poll() is None, "the node stopped after the warning"
    finally:
        watchdog.cancel()
        proc.terminate()
        proc.wait(timeout=10)
