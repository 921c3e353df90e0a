"""Ctrl-C while rclpy takes a message stops the node; it does not end it with an error.

rclpy's C++ take builds the Python message by calling its class; a ``KeyboardInterrupt``
raised in there comes out as pybind11's ``RuntimeError: Unable to convert call argument
to Python object``. ``RclpyContext.spin`` took that for the stop only once rclpy's signal
thread had shut the context down, which on a loaded machine it had not yet: a policy
node exited 1 at ``ros2 launch``'s Ctrl-C in CI. The child here makes the moment certain:
a profile hook raises the signal as the message is built, inside the take. In the
``late`` cases rclpy's handlers are uninstalled first, so the context is never shut
down: the limit of a signal thread that comes late.
"""

from __future__ import annotations

import signal
import textwrap
import threading

import pytest
from ros2_support import requires_ros2
from signal_in_take_support import run_child

from remobot_ros.middleware import ENV_VAR

pytestmark = requires_ros2

#: a node with one message waiting; the signal is raised as rclpy builds it
CHILD = textwrap.dedent(
    """
    import signal, sys
    from rclpy.signals import uninstall_signal_handlers
    from std_msgs.msg import String
    from signal_in_take_support import one_message_waiting, raise_when_entered
    from remobot_ros.middleware.rclpy_backend import RclpyContext
    from remobot_ros.nodes.runtime import _terminate_like_ctrl_c

    rclpys_thread, how = sys.argv[2], sys.argv[3]
    _terminate_like_ctrl_c()  # SIGTERM ends a node as Ctrl-C does (run_node's handler)
    ctx = RclpyContext(node_name="signal_in_take")
    if rclpys_thread == "late":
        uninstall_signal_handlers()
    got = []
    ctx.create_subscription("chatter", "string", got.append)
    one_message_waiting(ctx)
    raised = raise_when_entered(String.__init__.__code__, getattr(signal, sys.argv[1]))
    if how == "spin":
        ctx.spin()  # returns on Ctrl-C, as for any node
        ended = "returned"
    else:
        try:
            while True:
                ctx.spin_once(0.1)
        except KeyboardInterrupt:
            ended = "KeyboardInterrupt"
    sys.setprofile(None)
    print(f"{how} {ended}; taken {len(got)}; raised while building the message: {bool(raised)}")
    ctx.shutdown()
    """
)


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
@pytest.mark.parametrize(
    "case",
    [
        ("late", "spin", "returned"),
        ("installed", "spin", "returned"),
        ("late", "spin_once", "KeyboardInterrupt"),
    ],
    ids=lambda case: "-".join(case[:2]),
)
def test_a_stop_signal_inside_a_take_is_the_stop(tmp_path, monkeypatch, signame, case):
    rclpys_thread, how, ended = case
    monkeypatch.delenv(ENV_VAR, raising=False)
    code, out = run_child(tmp_path, CHILD, signame, rclpys_thread, how)
    assert code == 0, f"exit {code}:\n{out[-3000:]}"
    assert f"{how} {ended}; taken 0; raised while building the message: True" in out, out[-3000:]


@pytest.fixture
def rclpy_ctx(monkeypatch):
    import rclpy

    from remobot_ros.middleware.rclpy_backend import RclpyContext

    monkeypatch.delenv(ENV_VAR, raising=False)
    handler = signal.getsignal(signal.SIGINT)
    ctx = RclpyContext(node_name="signals_unit")
    yield ctx
    ctx.shutdown()
    rclpy.try_shutdown()
    signal.signal(signal.SIGINT, handler)


def test_an_error_of_a_callback_still_comes_out_of_spin(rclpy_ctx):
    """No stop signal came: the callback's error is the node's, not swallowed as a stop."""
    from remobot_ros.middleware import String

    def broken(_msg):
        raise ValueError("a bug in the callback")

    rclpy_ctx.create_subscription("broken", "string", broken)
    pub = rclpy_ctx.create_publisher("broken", "string")
    assert rclpy_ctx.spin_until(lambda: pub.get_subscription_count() > 0, timeout_s=20)
    pub.publish(String(data="x"))
    with pytest.raises(ValueError, match="a bug in the callback"):
        rclpy_ctx.spin()
    assert signal.set_wakeup_fd(-1) == -1  # the watch let go of the wakeup fd


def test_the_watch_reads_only_stop_signals_and_leaves_a_wakeup_fd_held_elsewhere():
    import socket

    from remobot_ros.middleware.rclpy_backend import StopSignals

    stops = StopSignals()
    previous = {sig: signal.signal(sig, lambda *_: None) for sig in (signal.SIGUSR1, signal.SIGINT)}
    try:
        with stops.watching():
            signal.raise_signal(signal.SIGUSR1)
        assert not stops.arrived()  # another signal is not a stop
        with stops.watching():
            signal.raise_signal(signal.SIGINT)
        assert stops.arrived()
        assert not stops.arrived()  # each arrival is told once
        signal.raise_signal(signal.SIGINT)  # outside a watch: not written
        assert not stops.arrived()
        theirs_r, theirs_w = socket.socketpair()
        theirs_w.setblocking(False)
        signal.set_wakeup_fd(theirs_w.fileno())
        try:
            with stops.watching():
                # swapping in theirs again returns theirs: the watch did not take it
                assert signal.set_wakeup_fd(theirs_w.fileno()) == theirs_w.fileno()
        finally:
            assert signal.set_wakeup_fd(-1) == theirs_w.fileno()  # theirs, still
            theirs_r.close()
            theirs_w.close()
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)
        stops.close()


def test_the_watch_off_the_main_thread_sets_nothing():
    from remobot_ros.middleware.rclpy_backend import StopSignals

    stops = StopSignals()
    errors: list[BaseException] = []

    def worker() -> None:
        try:
            with stops.watching():  # Python allows the wakeup fd on the main thread only
                pass
        except BaseException as exc:
            errors.append(exc)

    thread = threading.Thread(target=worker)
    thread.start()
    thread.join(10)
    assert errors == []
    assert signal.set_wakeup_fd(-1) == -1  # the main thread's is untouched
    assert stops.arrived() is False
    stops.close()
