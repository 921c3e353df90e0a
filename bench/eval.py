"""Evaluation harness costs on the toy world; prints JSON.

* per-decision time of every method (``act``) on 20 toy demonstrations, against
  State Only (the cheapest retrieval) measured in the same run;
* BC training time on a simulator-sized dataset (700 rows x 2304 features);
* trial throughput with 2 spawned workers against serial, same trials;
* the same 2 workers with one fresh process per trial (the simulator's executors,
  ``fresh_process_per_trial``): from the fork server, and spawned, against the reused
  workers of the line above.

Usage: ``python bench/eval.py [--trials 8]``.
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time

import numpy as np

from remobot_ros.encoders import get_encoder
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.episodes import fresh_process_per_trial
from remobot_ros.eval.runner import evaluate, method_recipe
from remobot_ros.eval.toy import build_demos, make_env
from remobot_ros.policies import method_names
from remobot_ros.policies.bc import BCPolicy


def decision_times(demos, *, repeats: int, out_dir: str) -> dict[str, float]:
    """Mean ms per ``act`` over episodes replaying the demonstrations' frames (the
    learned methods' checkpoints go under ``out_dir``, not the repository's results/)."""
    out = {}
    for method in method_names():
        config = EvalConfig(
            task="table_uncover", method=method, env="toy", bc_epochs=20, out=out_dir
        )
        policy = method_recipe(config, demos).build()
        feats = demos.features[: 40 * repeats]
        policy.reset()
        start = time.perf_counter()
        for i, f in enumerate(feats):
            if i % 40 == 0:
                policy.reset()  # episodes of at most 40 decisions
            policy.act(f)
        out[method] = 1e3 * (time.perf_counter() - start) / len(feats)
    return out


@fresh_process_per_trial
def fresh_toy_env(task: str, variation: str = "default"):
    """The toy world, marked for one process per trial (what the simulator gets)."""
    return make_env(task, variation)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--trials", type=int, default=8)
    args = parser.parse_args()
    demos = build_demos("table_uncover", encoder=get_encoder("thumbnail"), n_demos=20)
    with tempfile.TemporaryDirectory() as tmp:
        times = decision_times(demos, repeats=3, out_dir=tmp)

    rng = np.random.default_rng(0)
    x = rng.standard_normal((700, 2304)).astype(np.float32)
    y = rng.integers(0, 14, size=700)
    start = time.perf_counter()
    BCPolicy.fit(x, y, seed=0)
    bc_train_s = time.perf_counter() - start

    walls: dict = {}
    with tempfile.TemporaryDirectory() as tmp:

        def timed(key, out: str, workers: int, **kw) -> None:
            """Wall time of ``args.trials`` ReMoBot toy trials into ``walls[key]``."""
            config = EvalConfig(
                task="table_uncover",
                method="remobot",
                env="toy",
                trials=args.trials,
                out=f"{tmp}/{out}",
                workers=workers,
            )
            start = time.perf_counter()
            evaluate(config, demos=demos, progress=False, **kw)
            walls[key] = time.perf_counter() - start

        for workers in (1, 2):
            timed(workers, f"w{workers}", workers)
        import multiprocessing

        from remobot_ros.eval import executors

        forkserver_context = executors._fresh_context
        for name in ("forkserver", "spawn"):
            if name == "spawn":  # what a fresh process per trial costs without the fork server
                executors._fresh_context = lambda _payload: multiprocessing.get_context("spawn")
            timed(name, f"fresh-{name}", 2, env_factory=fresh_toy_env)
        executors._fresh_context = forkserver_context
    print(
        json.dumps(
            {
                "decision_ms": {k: round(v, 3) for k, v in times.items()},
                "decision_vs_state_only": {
                    k: round(v / times["state_only"], 2) for k, v in times.items()
                },
                "demo_rows": len(demos.features),
                "bc_train_s_700x2304_60_epochs": round(bc_train_s, 2),
                "trials": args.trials,
                "serial_s": round(walls[1], 2),
                "two_workers_s": round(walls[2], 2),
                "speedup_two_workers": round(walls[1] / walls[2], 2),
                "two_workers_fresh_process_per_trial_s": {
                    "forkserver": round(walls["forkserver"], 2),
                    "spawn": round(walls["spawn"], 2),
                },
            },
            indent=2,
        )
    )


if __name__ == "__main__":
    main()
