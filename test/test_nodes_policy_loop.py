"""PolicyLoop, the step protocol: which frames trigger decisions, and when."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from remobot_ros.errors import ConfigError
from remobot_ros.nodes.policy_loop import Phase, PolicyLoop, PolicyNodeConfig
from remobot_ros.primitives import NUM_PRIMITIVES, Primitive

MS = 1_000_000
S = 1_000_000_000


class FakeEncoder:
    id = "fake"
    dim = 1

    def encode(self, images: np.ndarray) -> np.ndarray:
        return images.reshape(len(images), -1)[:, :1].astype(np.float32)


class FakePolicy:
    """Acts ``frame value % 14``; counts resets; remembers the features it saw."""

    def __init__(self) -> None:
        self.resets = 0
        self.seen: list[float] = []

    def reset(self) -> None:
        self.resets += 1
        self.seen.clear()

    def act(self, feature: np.ndarray) -> int:
        self.seen.append(float(feature[0]))
        return int(feature[0]) % NUM_PRIMITIVES


def frame(value: int) -> np.ndarray:
    return np.full((2, 3, 3), value, dtype=np.uint8)


def make(**options) -> tuple[PolicyLoop, FakePolicy]:
    policy = FakePolicy()
    return PolicyLoop(encoder=FakeEncoder(), policy=policy, config=PolicyNodeConfig(**options)), (
        policy
    )


def test_one_decision_per_acknowledged_primitive():
    loop, policy = make()
    first = loop.on_frame(frame(3), stamp_ns=1 * S, now_ns=1 * S)
    assert first is not None
    assert first.step == 1
    assert first.primitive is Primitive(3)
    assert loop.phase is Phase.WAITING_ACK
    # frames while the primitive runs (even newer ones) are not decided on
    assert loop.on_frame(frame(4), stamp_ns=2 * S, now_ns=2 * S) is None
    loop.on_executed(Primitive(3), now_ns=3 * S)
    # stamped before the acknowledgement (beyond the tolerance): the old world
    assert loop.on_frame(frame(5), stamp_ns=3 * S - 50 * MS, now_ns=3 * S + MS) is None
    second = loop.on_frame(frame(6), stamp_ns=3 * S + 10 * MS, now_ns=3 * S + 20 * MS)
    assert second is not None
    assert second.step == 2
    assert second.frame_stamp_ns == 3 * S + 10 * MS
    assert policy.seen == [3.0, 6.0]
    assert loop.skipped_frames == 2


def test_frames_just_before_the_acknowledgement_are_within_tolerance():
    loop, _ = make(stamp_tolerance_s=0.02)
    loop.on_frame(frame(1), stamp_ns=S, now_ns=S)
    loop.on_executed(None, now_ns=2 * S)
    assert loop.on_frame(frame(2), stamp_ns=2 * S - 10 * MS, now_ns=2 * S + MS) is not None


def test_max_steps_ends_after_the_last_acknowledgement():
    loop, _ = make(max_steps=2)
    t = S
    for _ in range(2):
        assert loop.on_frame(frame(1), stamp_ns=t, now_ns=t) is not None
        loop.on_executed(None, now_ns=t + 100 * MS)
        t += S
    assert loop.done
    assert loop.on_frame(frame(1), stamp_ns=t, now_ns=t) is None
    assert loop.poll(t + 10 * S) is None


def test_settle_mode_without_acknowledgements():
    loop, _ = make(wait_for_executed=False, settle_s=0.5)
    loop.on_frame(frame(1), stamp_ns=S, now_ns=S)
    # before the settle time nothing is accepted, even frames stamped later
    assert loop.on_frame(frame(2), stamp_ns=S + 300 * MS, now_ns=S + 300 * MS) is None
    # after it: only frames stamped at least settle_s after the command
    assert loop.on_frame(frame(3), stamp_ns=S + 400 * MS, now_ns=S + 600 * MS) is None
    got = loop.on_frame(frame(4), stamp_ns=S + 550 * MS, now_ns=S + 650 * MS)
    assert got is not None
    assert got.step == 2


def test_acknowledgement_timeout_falls_back_to_settle(caplog):
    loop, _ = make(ack_timeout_s=2.0, settle_s=0.5)
    loop.on_frame(frame(1), stamp_ns=S, now_ns=S)
    assert loop.on_frame(frame(2), stamp_ns=2 * S, now_ns=2 * S) is None  # waiting
    with caplog.at_level("WARNING"):
        got = loop.on_frame(frame(3), stamp_ns=3 * S + 100 * MS, now_ns=3 * S + 200 * MS)
    assert got is not None
    assert "no remobot/executed" in caplog.text


def test_a_step_slower_than_the_ack_timeout_still_gets_one_decision(caplog):
    """A step past ``ack_timeout_s`` (a loaded machine): the loop stops waiting for its
    acknowledgement, and an executor that sends no frame while a step runs (spot_executor,
    sim_bridge) still gets one decision, on the fresh frame after the late ack. A frame
    that shows the robot mid-step would be decided on at once: spot_executor drops those
    (test_spot_node.py)."""
    for mid_step_frame in (False, True):
        loop, policy = make(ack_timeout_s=15.0, settle_s=0.5)
        assert loop.on_frame(frame(1), stamp_ns=S, now_ns=S) is not None
        with caplog.at_level("WARNING"):
            assert loop.poll(17 * S) is None  # timed out; nothing new to decide on
        assert "no remobot/executed" in caplog.text
        if mid_step_frame:
            early = loop.on_frame(frame(5), stamp_ns=2 * S, now_ns=17 * S + MS)
            assert early is not None  # the second press the busy robot would drop
            continue
        assert loop.on_executed(Primitive(1), now_ns=18 * S) is None  # late; no command out
        fresh = loop.on_frame(frame(2), stamp_ns=18 * S + 50 * MS, now_ns=18 * S + 60 * MS)
        assert fresh is not None
        assert fresh.step == 2
        assert loop.on_frame(frame(3), stamp_ns=18 * S + 90 * MS, now_ns=18 * S + 99 * MS) is None
        assert policy.seen == [1.0, 2.0]


def test_safety_net_decides_on_a_frame_received_after_the_acknowledgement(caplog):
    """A lockstep executor's single fresh frame stamped 'too early' (another clock, or a
    busy process) is taken after settle_s instead of stalling the episode."""
    loop, policy = make(settle_s=0.5, stamp_tolerance_s=0.02)
    loop.on_frame(frame(1), stamp_ns=S, now_ns=S)
    loop.on_executed(None, now_ns=10 * S)  # the executor's clock runs 9 s behind
    # a resend of the frame already decided on is never taken
    assert loop.on_frame(frame(1), stamp_ns=S, now_ns=10 * S + MS) is None
    assert loop.on_frame(frame(7), stamp_ns=2 * S, now_ns=10 * S + 2 * MS) is None
    assert loop.poll(10 * S + 400 * MS) is None  # not before settle_s
    with caplog.at_level("WARNING"):
        late = loop.poll(10 * S + 600 * MS)
    assert late is not None
    assert late.frame_stamp_ns == 2 * S
    assert late.step == 2
    assert policy.seen == [1.0, 7.0]
    assert "clocks" in caplog.text


def test_a_fresh_frame_handled_before_its_acknowledgement_is_decided_on_at_the_ack():
    """The frame and the acknowledgement arrive on two topics; the node may handle the
    frame first. It is kept and decided on when the acknowledgement comes."""
    loop, policy = make(stamp_tolerance_s=0.02)
    loop.on_frame(frame(1), stamp_ns=S, now_ns=S)
    assert loop.on_frame(frame(2), stamp_ns=2 * S, now_ns=2 * S + 5 * MS) is None  # early
    got = loop.on_executed(None, now_ns=2 * S + 10 * MS)  # the ack came 10 ms after it
    assert got is not None
    assert got.frame_stamp_ns == 2 * S
    assert policy.seen == [1.0, 2.0]
    assert loop.on_frame(frame(2), stamp_ns=2 * S, now_ns=3 * S) is None  # its resend: no


def test_the_announced_frame_is_taken_whatever_the_clocks_say(caplog):
    """The acknowledgement was handled 300 ms after the frame was stamped (a busy node, or
    simulated time that flowed on): by the clock rule the frame is old. The executor's
    status names it as the frame of the new state, so it is decided on at once, with no
    safety-net warning; in any order of frame, acknowledgement and status."""
    orders = [
        ("frame", "executed", "announce"),
        ("frame", "announce", "executed"),
        ("announce", "frame", "executed"),
        ("executed", "frame", "announce"),
        ("executed", "announce", "frame"),
        ("announce", "executed", "frame"),
    ]
    for order in orders:
        loop, policy = make(stamp_tolerance_s=0.02, settle_s=0.5)
        loop.on_frame(frame(1), stamp_ns=S, now_ns=S)
        now, decided = 2 * S + 300 * MS, []
        for event in order:
            now += MS
            if event == "frame":
                got = loop.on_frame(frame(2), stamp_ns=2 * S, now_ns=now)
            elif event == "executed":
                got = loop.on_executed(None, now_ns=now)
            else:
                got = loop.announce(2 * S, now_ns=now)
            decided += [got] if got is not None else []
        assert [d.frame_stamp_ns for d in decided] == [2 * S], order
        assert policy.seen == [1.0, 2.0]
    assert "clocks" not in caplog.text
    loop, _ = make()
    loop.on_frame(frame(1), stamp_ns=S, now_ns=S)
    loop.on_executed(None, now_ns=3 * S)
    assert loop.announce(S, now_ns=3 * S) is None  # the frame decided on already: no


def test_reset_starts_a_new_history_and_skips_old_frames():
    loop, policy = make()
    loop.on_frame(frame(1), stamp_ns=S, now_ns=S)
    loop.reset(now_ns=5 * S)
    assert policy.resets == 2
    assert loop.steps == 0
    assert loop.phase is Phase.READY
    # an old-episode frame arriving late: skipped, and never taken by the safety net
    assert loop.on_frame(frame(2), stamp_ns=4 * S, now_ns=5 * S + MS) is None
    assert loop.poll(20 * S) is None
    first = loop.on_frame(frame(3), stamp_ns=6 * S, now_ns=6 * S)
    assert first is not None
    assert first.step == 1


def test_stop_and_config_validation():
    loop, _ = make()
    loop.stop()
    assert loop.done
    assert loop.on_frame(frame(1), stamp_ns=S, now_ns=S) is None
    with pytest.raises(ConfigError, match="k must be an integer >= 1"):
        PolicyNodeConfig(k=0)
    with pytest.raises(ConfigError, match="settle_s"):
        PolicyNodeConfig(settle_s=-1.0)


events = st.lists(
    st.one_of(
        st.tuples(st.just("frame"), st.integers(0, 3 * S)),  # stamp offset from now
        st.tuples(st.just("executed"), st.integers(0, 0)),
        st.tuples(st.just("poll"), st.integers(0, 0)),
        st.tuples(st.just("announce"), st.integers(0, 3 * S)),  # an executor's fresh frame
    ),
    max_size=40,
)


@settings(max_examples=150, deadline=None)
@given(events=events, steps=st.lists(st.integers(1, 2 * S), min_size=40, max_size=40))
def test_protocol_invariants(events, steps):
    """Over any event order: at most one decision per acknowledgement, decided frames
    strictly newer than the previous decided one, and (lockstep) every decision after
    the first follows an acknowledgement."""
    loop, _ = make(ack_timeout_s=1000.0, settle_s=0.5)
    now = S
    decided: list[int] = []
    acks_since_decision = 1
    for (kind, offset), dt in zip(events, steps, strict=False):
        now += dt
        if kind == "frame":
            got = loop.on_frame(frame(1), stamp_ns=now - offset, now_ns=now)
        elif kind == "executed":
            acks_since_decision += 1
            got = loop.on_executed(None, now_ns=now)
        elif kind == "announce":
            got = loop.announce(now - offset, now_ns=now)
        else:
            got = loop.poll(now)
        if got is not None:
            assert acks_since_decision >= 1
            assert not decided or got.frame_stamp_ns > decided[-1]
            decided.append(got.frame_stamp_ns)
            acks_since_decision = 0
    assert loop.steps == len(decided)
