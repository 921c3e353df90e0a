"""Decisions per second of the policy node's loop with the thumbnail encoder.

The policy node's work per step, without a network: convert the incoming
``sensor_msgs/Image`` (``msg_adapters.image_to_rgb``), encode it, decide
(``PolicyLoop.on_frame`` -> ``ReMoBotPolicy.act``) and acknowledge. Data: the shipped
Table Uncover demonstrations (the dataset the demo uses) and the frames of one of
them, replayed as the robot's observations. Baseline in the same run: the same frames
through conversion + encoding only (what any learned policy would also pay).

    python bench/policy_loop.py [--episodes 5]
"""

from __future__ import annotations

import argparse
import json
import platform
import time
from pathlib import Path

import numpy as np

from msg_adapters import image_to_rgb, rgb_to_image_fields
from remobot_ros.bags import find_bags, load_or_build_dataset, read_demonstration
from remobot_ros.encoders import get_encoder
from remobot_ros.middleware import Image
from remobot_ros.nodes.policy_loop import PolicyLoop, PolicyNodeConfig
from remobot_ros.retrieval import ReMoBotPolicy

ROOT = Path(__file__).resolve().parents[1]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--episodes", type=int, default=5, help="replayed episodes")
    parser.add_argument("--bags", default=str(ROOT / "bags" / "table_uncover"))
    args = parser.parse_args(argv)

    encoder = get_encoder("thumbnail")
    dataset = load_or_build_dataset(Path(args.bags), encoder=encoder)
    bags = find_bags(Path(args.bags))
    demo = read_demonstration(bags[-1])
    msgs = [Image(**rgb_to_image_fields(f, encoding="rgb8", as_bytes=True)) for f in demo.frames]
    policy = ReMoBotPolicy(dataset, k=10, l=5)
    loop = PolicyLoop(encoder=encoder, policy=policy, config=PolicyNodeConfig())

    def baseline() -> float:
        t0 = time.perf_counter()
        for msg in msgs:
            encoder.encode(image_to_rgb(msg)[None])
        return time.perf_counter() - t0

    def loop_run() -> float:
        loop.reset()
        now = 1_000
        t0 = time.perf_counter()
        for msg in msgs:
            decision = loop.on_frame(image_to_rgb(msg), stamp_ns=now + 1, now_ns=now + 1)
            assert decision is not None, "the loop must decide on every fresh frame"
            now += 10
            loop.on_executed(decision.primitive, now_ns=now)
            now += 10
        return time.perf_counter() - t0

    loop_run()  # warm-up (imports POT)
    base_s, loop_s = [], []
    for _ in range(args.episodes):
        base_s.append(baseline())
        loop_s.append(loop_run())
    n = len(msgs)
    result = {
        "bench": "policy_loop",
        "dataset": {
            "states": dataset.num_states,
            "episodes": dataset.num_episodes,
            "encoder": dataset.encoder_id,
        },
        "frames_per_episode": n,
        "episodes": args.episodes,
        "convert_encode_only_hz": round(n / float(np.median(base_s)), 1),
        "policy_loop_decisions_hz": round(n / float(np.median(loop_s)), 1),
        "policy_loop_ms_per_decision": round(1e3 * float(np.median(loop_s)) / n, 2),
        "decision_share_ms": round(
            1e3 * (float(np.median(loop_s)) - float(np.median(base_s))) / n, 2
        ),
        "python": platform.python_version(),
    }
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
