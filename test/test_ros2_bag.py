"""``ros2 bag`` (Jazzy's rosbag2, MCAP storage) with the project's bags and nodes:

* ``ros2 bag info`` reads every shipped demonstration, with the counts our reader finds;
* ``ros2 bag play`` of a shipped demonstration into the recorder node (on the bag's time,
  ``--clock-topics-all`` + ``use_sim_time``) gives a bag that builds the same dataset rows;
* ``ros2 bag record`` of a live simulated episode (bridge and policy on simulated time)
  is read by ``remobot bags info``, built by ``remobot dataset build``, and given to the
  policy node as its dataset it replays the recorded episode step for step.
"""

from __future__ import annotations

import json
import re
import subprocess
import sys
import time
from collections import Counter
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
import pytest
from ros2_support import requires_ros2, start, stop

from remobot_ros.bags import (
    find_bags,
    iter_messages,
    read_demonstration,
    read_facts,
    read_metadata,
)
from remobot_ros.bags.dataset import build_dataset
from remobot_ros.encoders import get_encoder
from remobot_ros.primitives import Primitive

pytestmark = requires_ros2

ROOT = Path(__file__).resolve().parents[1]
SHIPPED = sorted(b for task in sorted((ROOT / "bags").iterdir()) for b in find_bags(task))
TASK = "table_uncover"
TIMEOUT_S = 150.0


def _remobot(*args: str, env: dict[str, str]) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "remobot_ros.cli", *args],
        env=env, capture_output=True, text=True, timeout=300,
    )  # fmt: skip


def _info(bag: Path, env: dict[str, str]) -> tuple[Path, subprocess.CompletedProcess[str]]:
    out = subprocess.run(["ros2", "bag", "info", str(bag)], env=env, capture_output=True,
                         text=True, timeout=60)  # fmt: skip
    return bag, out


def test_ros2_bag_info_reads_every_shipped_bag(ros2_env):
    assert len(SHIPPED) >= 60
    with ThreadPoolExecutor(max_workers=2) as pool:
        results = list(pool.map(lambda b: _info(b, ros2_env), SHIPPED))
    for bag, out in results:
        assert out.returncode == 0, f"{bag}: {out.stderr}"
        assert "Storage id:        mcap" in out.stdout
        counts = Counter(m.topic for m in iter_messages(bag))
        listed = dict(re.findall(r"Topic: (\S+) \| Type: \S+ \| Count: (\d+)", out.stdout))
        assert {t: int(n) for t, n in listed.items()} == dict(counts), bag
        assert f"Messages:          {sum(counts.values())}" in out.stdout


def _dataset_rows(bag: Path):
    return build_dataset([bag], encoder=get_encoder("thumbnail"), include_failed=True)


#: the shipped bags offer their images best effort (a camera's QoS); the recorder takes
#: images reliably (every frame of a lockstep episode counts): play them reliably
RELIABLE_IMAGES = """\
/body_camera/image:
  reliability: reliable
  history: keep_last
  depth: 5
"""


def test_ros2_bag_play_into_the_recorder_builds_the_same_rows(ros2_env, tmp_path):
    # the shortest shipped demonstration, played in real time: the recorder stamps a
    # command with its clock (the player's /clock) when it handles it, so a recorder that
    # lags the playback by the 0.5 s between frames would pair it with the next frame
    shipped = min(SHIPPED, key=lambda b: read_metadata(b)["message_count"])
    overrides = tmp_path / "qos.yaml"
    overrides.write_text(RELIABLE_IMAGES)
    out_dir = tmp_path / "recorded"
    log = tmp_path / "recorder.log"
    recorder = start(
        ["ros2", "run", "remobot_ros", "recorder", "--ros-args", "-p", "use_sim_time:=true",
         "-p", f"out_dir:={out_dir}", "-p", "source:=scripted"],
        env=ros2_env, cwd=tmp_path, log=log,
    )  # fmt: skip
    try:
        pub = ["ros2", "topic", "pub", "--once", "-w", "1", "/remobot/recorder",
               "std_msgs/msg/String"]  # fmt: skip
        started = subprocess.run([*pub, "{data: start}"], env=ros2_env, capture_output=True,
                                 text=True, timeout=60)  # fmt: skip
        assert started.returncode == 0, started.stderr
        deadline = time.monotonic() + 20
        while "recording" not in log.read_text() and time.monotonic() < deadline:
            time.sleep(0.1)
        play = subprocess.run(
            ["ros2", "bag", "play", str(shipped), "--clock-topics-all",
             "--delay", "1", "--disable-keyboard-controls",
             "--qos-profile-overrides-path", str(overrides)],
            env=ros2_env, capture_output=True, text=True, timeout=120,
        )  # fmt: skip
        assert play.returncode == 0, play.stderr
        stopped = subprocess.run([*pub, "{data: stop}"], env=ros2_env, capture_output=True,
                                 text=True, timeout=60)  # fmt: skip
        assert stopped.returncode == 0, stopped.stderr
        while "wrote" not in log.read_text() and time.monotonic() < deadline + 60:
            time.sleep(0.1)
    finally:
        stop([recorder])
    (bag,) = find_bags(out_dir)
    original, recorded = read_demonstration(shipped), read_demonstration(bag)
    assert recorded.dropped_commands == 0
    np.testing.assert_array_equal(recorded.actions, original.actions)
    np.testing.assert_array_equal(recorded.image_stamps_ns, original.image_stamps_ns)
    np.testing.assert_array_equal(recorded.frames, original.frames)
    a, b = _dataset_rows(shipped), _dataset_rows(bag)
    np.testing.assert_array_equal(b.features, a.features)
    np.testing.assert_array_equal(b.actions, a.actions)
    np.testing.assert_array_equal(b.steps, a.steps)


def _observe(ctx, procs, log: Path):
    from remobot_ros.nodes.observer import EpisodeObserver

    observer = EpisodeObserver(ctx, external=False)
    deadline = time.monotonic() + TIMEOUT_S
    while not observer.complete and time.monotonic() < deadline:
        assert all(p.poll() is None for p in procs), log.read_text()[-3000:]
        ctx.spin_once(0.1)
    assert observer.complete, log.read_text()[-3000:]
    return observer


@pytest.fixture
def observer_ctx(ros2_env, monkeypatch):
    """An rclpy node in this process, on the test's DDS domain, shut down after."""
    from remobot_ros.middleware import open_backend

    for key in ("CYCLONEDDS_URI", "ROS_DOMAIN_ID"):
        monkeypatch.setenv(key, ros2_env[key])
    ctx = open_backend("rclpy", node_name="bag_observer")
    yield ctx
    ctx.shutdown()


def test_ros2_bag_record_of_a_live_episode_builds_a_dataset_the_policy_replays(
    ros2_env, tmp_path, observer_ctx
):
    ctx = observer_ctx
    seed = 7  # not a shipped demonstration's
    folder = tmp_path / "live"
    folder.mkdir()
    bag = folder / "live_000"
    topics = ["/body_camera/image", "/remobot/command", "/remobot/executed", "/remobot/episode"]
    # --include-unpublished-topics: the bag subscribes to remobot/command as soon as the
    # bridge does, so it is there before the policy's first command
    record = ["ros2", "bag", "record", "-s", "mcap", "--use-sim-time",
              "--include-unpublished-topics", "-o", str(bag), *topics]  # fmt: skip
    sim = ["--ros-args", "-p", "use_sim_time:=true"]  # as the sim launch file runs them
    logs = {name: tmp_path / f"{name}.log" for name in ("record", "bridge", "policy")}
    procs = [
        start(record, env=ros2_env, cwd=tmp_path, log=logs["record"]),
        start(["ros2", "run", "remobot_ros", "sim_bridge", *sim, "-p", f"seed:={seed}"],
              env=ros2_env, cwd=tmp_path, log=logs["bridge"]),
    ]  # fmt: skip
    try:
        listening = {"/remobot/command": 2, "/body_camera/image": 1, "/remobot/executed": 1}
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and any(
            ctx.node.count_subscribers(t) < n for t, n in listening.items()
        ):
            ctx.spin_once(0.1)  # the bridge and the bag subscribed, the bag records it all
        procs.append(start(["ros2", "run", "remobot_ros", "policy_node", *sim], env=ros2_env,
                           cwd=tmp_path, log=logs["policy"]))  # fmt: skip
        live = _observe(ctx, procs, logs["policy"])
    finally:
        codes = stop(procs[::-1])
    stopped = dict(zip(("policy", "bridge", "record"), codes, strict=True))
    assert set(stopped.values()) == {0}, "\n".join(
        f"{name} exited {code}:\n{logs[name].read_text()[-2000:]}"
        for name, code in stopped.items()
        if code != 0
    )
    actions = [r.status.primitive for r in live.steps[1:]]

    info = _remobot("bags", "info", str(bag), env=ros2_env)
    assert info.returncode == 0, info.stderr
    assert "/remobot/command" in info.stdout
    assert str(len(actions)) in info.stdout
    assert read_facts(bag) == (None, "complete")  # a plain rosbag2 bag: no episode facts
    demo = read_demonstration(bag)
    why = f"dropped {demo.dropped_commands}, {demo.num_images} images"
    assert [Primitive(int(a)).wire_name for a in demo.actions] == actions, why
    assert demo.dropped_commands == 0
    built = _remobot("dataset", "build", str(folder), "--no-progress", env=ros2_env)
    assert built.returncode == 0, built.stderr
    assert f"{len(actions)} states, 1 episodes" in built.stdout

    # the policy node on that dataset, the bridge at the same seed: the episode again
    bridge_log, policy_log = tmp_path / "replay_bridge.log", tmp_path / "replay_policy.log"
    procs = [
        start(["ros2", "run", "remobot_ros", "sim_bridge", "--ros-args", "-p", f"seed:={seed}"],
              env=ros2_env, cwd=tmp_path, log=bridge_log),
        start(["ros2", "run", "remobot_ros", "policy_node", "--ros-args", "-p",
               f"dataset:={folder}"], env=ros2_env, cwd=tmp_path, log=policy_log),
    ]  # fmt: skip
    try:
        again = _observe(ctx, procs, policy_log)
    finally:
        stop(procs)
    assert [r.status.primitive for r in again.steps[1:]] == actions
    assert again.steps[-1].status.success == live.steps[-1].status.success
    assert f"{len(actions)} states from 1 demonstrations" in policy_log.read_text()
    assert json.loads(json.dumps(again.steps[-1].status.stages))  # a real status came back
