"""What the Ctrl-C-safe take costs: ``dds_take.take`` against cyclonedds' plain ``take``.

    python bench/dds_take.py [--repeats 2000] [--rounds 5]

Prints one JSON object. In one process, Cyclone on loopback only, one node with a
publisher and a subscription on a ``std_msgs/String`` topic:

* ``take_one``: one sample written, then taken; ``plain`` calls
  ``DataReader.take`` (the baseline), ``held_back`` calls :func:`dds_take.take`
  (the handlers of SIGINT and SIGTERM swapped out and back); microseconds per take,
  the write excluded (timed alone and subtracted), best of ``--rounds``;
* ``idle_spin``: ``DdsContext.spin_once(0)`` over three subscriptions with nothing to
  take, microseconds per call, best of ``--rounds`` (the read-condition check that
  spares an idle spin the swap).
"""

from __future__ import annotations

import json
import os
import sys
import time
from typing import Any

from microbench import parse_repeats, per_call_us


def main(argv: list[str] | None = None) -> int:
    args = parse_repeats(__doc__, argv)

    from remobot_ros.middleware.loopback import loopback_env

    os.environ.update(loopback_env())  # before the first participant
    from remobot_ros.middleware import String
    from remobot_ros.middleware.dds import DdsContext
    from remobot_ros.middleware.dds_take import take

    ctx = DdsContext(node_name="bench_dds_take")
    try:
        pub = ctx.create_publisher("bench/take", "string")
        sub = ctx.create_subscription("bench/take", "string", lambda _msg: None)
        reader, msg = sub.reader, String(data="x" * 32)
        deadline = time.monotonic() + 10.0
        while pub.get_subscription_count() == 0 and time.monotonic() < deadline:
            time.sleep(0.01)

        def write_and(take_fn: Any) -> Any:
            def once() -> None:
                pub.publish(msg)
                if len(take_fn()) != 1:
                    raise RuntimeError("the sample written was not there to take")

            return once

        write_only = per_call_us(lambda: pub.publish(msg), args.repeats, args.rounds)
        reader.take(N=args.repeats * args.rounds + 16)  # drain what write_only wrote
        plain = per_call_us(write_and(lambda: reader.take(N=16)), args.repeats, args.rounds)
        held = per_call_us(write_and(lambda: take(reader, 16)), args.repeats, args.rounds)
        idle_ctx = DdsContext(node_name="bench_dds_take_idle")
        try:
            for name in ("bench/idle_a", "bench/idle_b", "bench/idle_c"):
                idle_ctx.create_subscription(name, "string", lambda _msg: None)
            idle = per_call_us(lambda: idle_ctx.spin_once(0.0), args.repeats, args.rounds)
        finally:
            idle_ctx.shutdown()
    finally:
        ctx.shutdown()
    result = {
        "benchmark": "dds_take",
        "cpu_count": os.cpu_count(),
        "repeats": args.repeats,
        "rounds": args.rounds,
        "write_us": round(write_only, 2),
        "take_one": {
            "plain_us": round(plain - write_only, 2),
            "held_back_us": round(held - write_only, 2),
            "added_us": round(held - plain, 2),
        },
        "idle_spin": {"subscriptions": 3, "spin_once_us": round(idle, 2)},
    }
    print(json.dumps(result, indent=2))
    return 0


if __name__ == "__main__":
    sys.exit(main())
