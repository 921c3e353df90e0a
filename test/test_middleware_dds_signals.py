"""Ctrl-C during a take from a Cyclone DDS reader stops the node; it does not crash it.

cyclonedds-python builds each taken sample's ``SampleInfo`` in Python from inside its C
``take``; a ``KeyboardInterrupt`` raised there made the binding release a NULL and the
process die of SIGSEGV (an emulator stopped with Ctrl-C as its peers left, in CI). The
child here makes that moment certain instead of rare: a profile hook raises the signal
as the first ``SampleInfo`` is being built, inside the take, and the node spins on.
"""

from __future__ import annotations

import signal
import textwrap
import threading

import pytest
from signal_in_take_support import run_child

#: a node with one sample waiting; the signal is raised as its SampleInfo is built
CHILD = textwrap.dedent(
    """
    import signal, sys
    from cyclonedds.internal import SampleInfo
    from signal_in_take_support import one_message_waiting, raise_when_entered
    from remobot_ros.middleware.dds import DdsContext
    from remobot_ros.nodes.runtime import _terminate_like_ctrl_c

    _terminate_like_ctrl_c()  # SIGTERM ends a node as Ctrl-C does (run_node's handler)
    ctx = DdsContext(node_name="signal_in_take")
    ctx.create_subscription("chatter", "string", lambda _msg: None)
    one_message_waiting(ctx)
    raised = raise_when_entered(SampleInfo.__init__.__code__, getattr(signal, sys.argv[1]))
    ctx.spin()  # returns on Ctrl-C, as for any node
    sys.setprofile(None)
    print(f"stopped cleanly; signal raised while building a SampleInfo: {bool(raised)}")
    ctx.shutdown()
    """
)


@pytest.mark.parametrize("signame", ["SIGINT", "SIGTERM"])
def test_a_stop_signal_inside_a_take_stops_the_spin_instead_of_crashing(tmp_path, signame):
    code, out = run_child(tmp_path, CHILD, signame)
    assert code == 0, f"exit {code} (-11: SIGSEGV):\n{out[-3000:]}"
    assert "signal raised while building a SampleInfo: True" in out, out[-3000:]


class _Reader:
    """A stand-in reader whose ``take`` receives ``signum`` midway (as a peer's last
    samples and a Ctrl-C can arrive together) and notes which handler was installed."""

    def __init__(self, signum: int) -> None:
        self.signum = signum
        self.handler_during: object = None
        self.returned = False

    def take(self, N: int) -> list[str]:  # noqa: N803 (cyclonedds' keyword)
        self.handler_during = signal.getsignal(self.signum)
        signal.raise_signal(self.signum)
        self.returned = True
        return ["sample"] * min(N, 2)


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_take_delivers_a_held_signal_to_the_handler_that_was_there_once_the_take_is_done(
    signum,
):
    from remobot_ros.middleware.dds_take import take

    reader = _Reader(signum)
    calls: list[bool] = []  # per call of the node's handler: had the take returned?

    def handler(_sig, _frame):
        calls.append(reader.returned)

    previous = signal.signal(signum, handler)
    try:
        samples = take(reader, 5)
        assert signal.getsignal(signum) is handler  # put back after the take
    finally:
        signal.signal(signum, previous)
    assert samples == ["sample", "sample"]
    assert reader.handler_during is not handler  # held back during it
    assert calls == [True]  # delivered once, after the binding's call returned


def test_take_off_the_main_thread_is_the_plain_call():
    from remobot_ros.middleware.dds_take import take

    seen: dict[str, object] = {}

    class Reader:
        def take(self, N: int) -> list[int]:  # noqa: N803
            seen["handler"] = signal.getsignal(signal.SIGINT)
            return list(range(N))

    worker = threading.Thread(target=lambda: seen.update(samples=take(Reader(), 3)))
    worker.start()
    worker.join(10)
    assert seen["samples"] == [0, 1, 2]
    assert seen["handler"] is signal.getsignal(signal.SIGINT)  # nothing swapped
