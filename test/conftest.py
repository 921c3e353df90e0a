"""Suite-wide settings: no test talks to anything but loopback, nor downloads weights."""

from __future__ import annotations

import os
import signal

import pytest
from skip_gate import SkipGate

from remobot_ros.middleware.loopback import loopback_env, run_domain_id
from remobot_ros.resources import CACHE_ENV_VAR


def pytest_configure(config: pytest.Config) -> None:
    """The skip allow-list (skip_gate.py): a skip for another reason fails the run."""
    config.pluginmanager.register(SkipGate(), "remobot_skip_gate")


def _worker_domain_id() -> int | None:
    """The domain of a pytest-xdist worker (``gw0``, ``gw1``, ...): consecutive from its
    controller's pid, so the workers of one run never share a domain (their nodes would
    see each other's); None outside xdist (the process's own, ``run_domain_id``)."""
    worker = os.environ.get("PYTEST_XDIST_WORKER", "")
    if worker.startswith("gw") and worker[2:].isdigit():
        return run_domain_id(seed=os.getppid() + int(worker[2:]))
    return None


@pytest.fixture(autouse=True, scope="session")
def _loopback_only_and_offline(tmp_path_factory):
    """Pin Cyclone DDS to ``lo`` (multicast off, peer 127.0.0.1, a per-worker domain) for this
    process and every child it starts, keep Hugging Face offline, and give the run its
    own cache folder (dataset caches; never the user's ~/.cache)."""
    saved = dict(os.environ)
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        # a suite started in the background by a script inherits Ctrl-C ignored, and so
        # would every node it starts (Python keeps an ignored SIGINT ignored): the tests
        # stop their nodes with Ctrl-C, as a user does
        signal.signal(signal.SIGINT, signal.default_int_handler)
    os.environ.update(loopback_env(domain_id=_worker_domain_id()))
    os.environ["HF_HUB_OFFLINE"] = "1"
    os.environ[CACHE_ENV_VAR] = str(tmp_path_factory.mktemp("remobot_cache"))
    os.environ.setdefault("MPLBACKEND", "Agg")
    yield
    os.environ.clear()
    os.environ.update(saved)


@pytest.fixture(scope="session")
def ros2_workspace(tmp_path_factory):
    """A colcon workspace of this checkout built on the sourced ROS 2 (once per run)."""
    from ros2_support import build_workspace

    return build_workspace(tmp_path_factory.mktemp("ros2_ws"))


@pytest.fixture(scope="session")
def ros2_env(ros2_workspace, _loopback_only_and_offline):
    """The environment with that workspace's install/setup.bash sourced (the README's
    steps), on loopback in the run's domain."""
    from ros2_support import sourced_env

    return sourced_env(ros2_workspace / "install" / "setup.bash")


@pytest.fixture(scope="module")
def one_torch_thread():
    """torch on one thread for the module's tests (the learned baselines train in them;
    two threads on a busy two-core machine wait on each other), restored after."""
    import torch

    before = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(before)
