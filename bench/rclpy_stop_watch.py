"""What the stop-signal watch costs the rclpy backend's ``spin_once``.

    python bench/rclpy_stop_watch.py [--repeats 2000] [--rounds 5]

Needs ROS 2 Jazzy sourced. Prints one JSON object. In one process, Cyclone on loopback
only, one ``RclpyContext`` with three idle ``std_msgs/String`` subscriptions:

* ``idle_spin_us``: ``spin_once(0)`` with nothing to take, microseconds per call, best of
  ``--rounds``; ``plain`` is ``rclpy.spin_once(node, timeout_sec=0)`` (the baseline),
  ``watched`` is ``RclpyContext.spin_once(0)`` (Python's wakeup fd pointed at the
  watch and back, one non-blocking read);
* ``message_us``: one message published and taken per call, the same two ways.
"""

from __future__ import annotations

import json
import os
import sys
from typing import Any

from microbench import parse_repeats, per_call_us


def main(argv: list[str] | None = None) -> int:
    args = parse_repeats(__doc__, argv)

    from remobot_ros.middleware.loopback import loopback_env

    os.environ.update(loopback_env())  # before the first participant
    os.environ["RMW_IMPLEMENTATION"] = os.environ.get("RMW_IMPLEMENTATION", "rmw_cyclonedds_cpp")
    try:
        import rclpy
    except ImportError:
        print("bench/rclpy_stop_watch.py: needs ROS 2 Jazzy sourced (rclpy)", file=sys.stderr)
        return 2
    from remobot_ros.middleware import String
    from remobot_ros.middleware.rclpy_backend import RclpyContext

    ctx = RclpyContext(node_name="bench_rclpy_stop_watch")
    try:
        for i in range(3):
            ctx.create_subscription(f"bench/idle{i}", "string", lambda _msg: None)
        got: list[Any] = []
        ctx.create_subscription("bench/msg", "string", got.append)
        pub = ctx.create_publisher("bench/msg", "string")
        if not ctx.spin_until(lambda: pub.get_subscription_count() > 0, timeout_s=10.0):
            print("bench/rclpy_stop_watch.py: the subscription never matched", file=sys.stderr)
            return 1
        msg = String(data="x" * 32)

        def taken(spin: Any) -> Any:
            def one() -> None:
                before = len(got)
                pub.publish(msg)
                while len(got) == before:
                    spin()

            return one

        result = {
            "repeats": args.repeats,
            "rounds": args.rounds,
            "idle_spin_us": {
                "plain": per_call_us(
                    lambda: rclpy.spin_once(ctx.node, timeout_sec=0.0), args.repeats, args.rounds
                ),
                "watched": per_call_us(lambda: ctx.spin_once(0.0), args.repeats, args.rounds),
            },
            "message_us": {
                "plain": per_call_us(
                    taken(lambda: rclpy.spin_once(ctx.node, timeout_sec=0.01)),
                    args.repeats // 4 or 1,
                    args.rounds,
                ),
                "watched": per_call_us(
                    taken(lambda: ctx.spin_once(0.01)), args.repeats // 4 or 1, args.rounds
                ),
            },
        }
    finally:
        ctx.shutdown()
    for part in ("idle_spin_us", "message_us"):
        cell = result[part]
        assert isinstance(cell, dict)
        cell["added"] = cell["watched"] - cell["plain"]
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
