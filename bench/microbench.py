"""What the micro-benchmarks share: per-call timing and their ``--repeats``/``--rounds``.

Imported by the scripts beside it (``python bench/NAME.py`` puts ``bench/`` first on
``sys.path``).
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable


def per_call_us(fn: Callable[[], object], repeats: int, rounds: int) -> float:
    """Microseconds per call of ``fn``: ``repeats`` calls per round, the best of ``rounds``."""
    best = float("inf")
    for _ in range(rounds):
        start = time.perf_counter()
        for _ in range(repeats):
            fn()
        best = min(best, (time.perf_counter() - start) / repeats)
    return best * 1e6


def parse_repeats(doc: str | None, argv: list[str] | None) -> argparse.Namespace:
    """``--repeats`` (calls per round, 2000) and ``--rounds`` (5), both >= 1."""
    parser = argparse.ArgumentParser(description=(doc or "").split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=2000, help="calls per round")
    parser.add_argument("--rounds", type=int, default=5, help="rounds (the best counts)")
    args = parser.parse_args(argv)
    if args.repeats < 1 or args.rounds < 1:
        parser.error(f"--repeats and --rounds must be >= 1, got {args.repeats}, {args.rounds}")
    return args
