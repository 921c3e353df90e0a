"""One primitive at a time: the executor's command gate and its busy policies."""

from __future__ import annotations

import threading

import pytest

from remobot_ros.errors import ConfigError
from remobot_ros.primitives import Primitive
from remobot_ros.spot import CommandGate, Verdict


def test_drop_policy_runs_one_and_rejects_while_busy():
    gate = CommandGate(busy_policy="drop")
    first = gate.offer("body_forward")
    assert first.verdict is Verdict.RUN
    assert first.primitive is Primitive.BODY_FORWARD
    second = gate.offer("arm_up")
    assert second.verdict is Verdict.REJECTED
    assert "busy executing body_forward" in second.reason
    assert gate.finish() is None
    assert gate.running is None
    assert gate.offer("arm_up").verdict is Verdict.RUN
    assert gate.counts == {"accepted": 2, "unknown": 0, "busy": 1, "replaced": 0}


def test_queue_one_keeps_only_the_newest_waiting_command():
    gate = CommandGate(busy_policy="queue_one")
    assert gate.offer("grasp").verdict is Verdict.RUN
    assert gate.offer("arm_up").verdict is Verdict.QUEUED
    replaced = gate.offer("arm_down")
    assert replaced.verdict is Verdict.QUEUED
    assert "replaces the waiting arm_up" in replaced.reason
    assert gate.finish() is Primitive.ARM_DOWN
    assert gate.running is Primitive.ARM_DOWN
    assert gate.waiting is None
    assert gate.finish() is None
    assert gate.counts["replaced"] == 1


def test_unknown_commands_are_rejected_with_the_vocabulary():
    gate = CommandGate()
    for data in ("BODY_FORWARD", "fly", "", 3):
        admission = gate.offer(data)
        assert admission.verdict is Verdict.REJECTED
        assert admission.primitive is None
        assert "expected one of body_forward" in admission.reason
    assert gate.running is None
    assert gate.counts["unknown"] == 4


def test_bad_policy_is_a_config_error():
    with pytest.raises(ConfigError, match="'lifo'"):
        CommandGate(busy_policy="lifo")


def test_concurrent_offers_start_exactly_one():
    gate = CommandGate(busy_policy="drop")
    verdicts: list[Verdict] = []
    barrier = threading.Barrier(8)

    def offer():
        barrier.wait()
        verdicts.append(gate.offer("body_left").verdict)

    threads = [threading.Thread(target=offer) for _ in range(8)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert verdicts.count(Verdict.RUN) == 1
    assert verdicts.count(Verdict.REJECTED) == 7
