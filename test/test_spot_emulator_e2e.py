"""Acceptance: policy_node -> spot_executor (real bosdyn-client) -> spot_emulator, over DDS.

Three OS processes on Cyclone DDS (loopback, the suite's domain): ``policy_node`` on the
shipped Table Uncover demonstrations decides on the body camera frames that
``spot_executor`` fetches from the emulated robot's image service and publishes; the
executor runs each primitive as robot commands over gRPC/TLS (login, time sync,
lease keep-alive, power on, stand, feedback polling); ``spot_emulator`` moves the
simulator's world and reports the stages on ``remobot/episode``. The episode, on the
seed of a shipped demonstration, must succeed with the demonstration's primitives:
``sim_bridge`` replays that demonstration step for step (test_nodes_e2e.py), so a
different primitive here would be a difference between the emulated robot and the
simulator's bridge (docs/spot.md says which there are). No process logs the password,
though all three run at ``--log-level debug``.
"""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from spot_emulator_support import (
    SECRET,
    USER,
    EmulatorProcess,
    crash_report,
    interrupt,
    start_node,
)

from remobot_ros.bags import find_bags, read_demonstration, read_facts
from remobot_ros.primitives import Primitive

TASK = "table_uncover"
ROOT = Path(__file__).resolve().parents[1]
EPISODE_TIMEOUT_S = 180.0


def _demonstration() -> tuple[Path, int, list[str]]:
    folder = ROOT / "bags" / TASK
    for bag in find_bags(folder):
        facts, status = read_facts(bag)
        if facts is not None and facts.success and status == "complete":
            actions = [Primitive(int(a)).wire_name for a in read_demonstration(bag).actions]
            return folder, facts.seed, actions
    pytest.fail(f"no successful shipped demonstration in {folder}")


class _Watcher:
    """The episode statuses, commands and acknowledgements, with when each arrived."""

    def __init__(self, ctx) -> None:
        from remobot_ros.episode import EpisodeStatus
        from remobot_ros.qos import EPISODE_HISTORY_QOS
        from remobot_ros.topics import COMMAND_TOPIC, EPISODE_TOPIC, EXECUTED_TOPIC

        self.ctx = ctx
        self.statuses: list[EpisodeStatus] = []
        self.commands: list[str] = []
        self.executed: list[str] = []
        self._sent_at: list[float] = []
        self._acked_at: list[float] = []
        ctx.create_subscription(
            EPISODE_TOPIC,
            "string",
            lambda m: self.statuses.append(EpisodeStatus.from_json(m.data)),
            qos=EPISODE_HISTORY_QOS,
        )
        ctx.create_subscription(COMMAND_TOPIC, "string", self._on_command)
        ctx.create_subscription(EXECUTED_TOPIC, "string", self._on_executed)

    def _on_command(self, msg) -> None:
        self.commands.append(msg.data)
        self._sent_at.append(time.monotonic())

    def _on_executed(self, msg) -> None:
        self.executed.append(msg.data)
        self._acked_at.append(time.monotonic())

    def slowest_step(self) -> str:
        """The step that waited longest from its command to its acknowledgement."""
        waits = [b - a for a, b in zip(self._sent_at, self._acked_at, strict=False)]
        if not waits:
            return "none acknowledged"
        i = max(range(len(waits)), key=waits.__getitem__)
        return f"step {i + 1}, {waits[i]:.1f} s"


def test_policy_executor_and_emulator_uncover_the_table_over_dds(tmp_path):
    from remobot_ros.middleware.dds import DdsContext
    from remobot_ros.nodes.policy_loop import PolicyNodeConfig
    from remobot_ros.nodes.policy_node import load_parts

    demos, seed, demonstrated = _demonstration()
    load_parts(PolicyNodeConfig(dataset=str(demos)))  # the dataset cache, so the node starts fast
    ctx = DdsContext(node_name="e2e_watcher", domain_id=int(os.environ["ROS_DOMAIN_ID"]))
    watcher = _Watcher(ctx)
    statuses, commands, executed = watcher.statuses, watcher.commands, watcher.executed
    emulator = EmulatorProcess(
        tmp_path, extra=("--task", TASK, "--seed", str(seed), "--log-level", "debug")
    ).start()
    env = {**os.environ, "BOSDYN_CLIENT_USERNAME": USER, "BOSDYN_CLIENT_PASSWORD": SECRET}
    logs = {"spot_executor": tmp_path / "spot_executor.log", "policy_node": tmp_path / "policy.log"}
    procs = [
        start_node(
            "remobot_ros.nodes.spot_executor",
            [
                "--hostname",
                "127.0.0.1",
                "--port",
                str(emulator.port),
                "--ca-file",
                str(emulator.ca_file),
            ],
            env,
            logs["spot_executor"],
        ),
        start_node(
            "remobot_ros.nodes.policy_node", ["--dataset", str(demos)], env, logs["policy_node"]
        ),
    ]
    started = time.monotonic()
    try:
        while time.monotonic() - started < EPISODE_TIMEOUT_S:
            assert all(p.poll() is None for p in procs), logs["spot_executor"].read_text()[-3000:]
            ctx.spin_once(0.1)
            if statuses and statuses[-1].done:
                break
        ctx.spin_once(1.0)  # the last acknowledgement
    finally:
        codes = interrupt(procs)
        emulator_code = emulator.stop()
        ctx.shutdown()
    took = time.monotonic() - started
    text = {name: path.read_text(errors="replace") for name, path in logs.items()}
    text["spot_emulator"] = emulator.log()
    tail = "\n".join(f"== {k}\n{crash_report(v, chars=2500)}" for k, v in text.items())
    episode = [s for s in statuses if s.episode == statuses[-1].episode]
    assert episode, tail
    assert episode[-1].done, tail
    last = episode[-1]
    assert last.success, tail
    assert last.stages == {"approach": True, "grasp": True, "uncover": True}
    moved = [s.primitive for s in episode if s.step > 0]
    slow = watcher.slowest_step()
    print(f"\nepisode of seed {seed}: {last.step} steps in {took:.0f} s; slowest command to "
          f"acknowledgement: {slow}; demonstration {len(demonstrated)} steps; same primitives: "
          f"{moved == demonstrated}")  # fmt: skip
    warnings = [
        line for name in ("policy_node", "spot_executor") for line in text[name].splitlines()
        if "WARNING" in line or "ERROR" in line
    ]  # fmt: skip
    assert moved == demonstrated, (moved, demonstrated, slow, warnings[-20:])  # = sim_bridge's
    assert commands[: len(demonstrated)] == demonstrated
    assert executed == demonstrated  # each acknowledged once, in order
    for name, body in text.items():
        assert SECRET not in body, f"{name} logged the password"
        assert "Traceback" not in body, f"{name}: {body[-3000:]}"
    assert "holding the body lease of 127.0.0.1" in text["spot_executor"]
    assert codes == [0, 0], tail
    assert emulator_code == 0, tail
