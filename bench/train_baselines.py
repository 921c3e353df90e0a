"""Training time of every registered method that trains, against BC in the same run;
prints JSON.

On the shipped demonstrations (``bags/<task>/``, the scripted set by default), each
method gets what it observes as an evaluation gives it (``remobot_ros.eval.runner``:
``observed_encoder`` then ``load_demos``): the thumbnail features for ``FEATURES``
methods (the default run encoder), the downscaled frames for ``FRAMES``, and for
``TRAINED_ENCODER`` its encoder trained first (that training is timed as
``encoder_seconds`` and counted in ``seconds``). Nothing is cached: every method trains.
Loading and encoding the demonstrations is not timed (``load_seconds``).

    python bench/train_baselines.py [--methods bc,baku,gsr] [--task table_uncover]
        [--demo-set scripted] [--bags bags] [--threads 2] [--seed 0]

One JSON object: per method its seconds, the ratio to BC's and whether it trains in
under 15 minutes.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import tempfile
import time
from typing import Any

from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.runner import load_demos, observed_encoder
from remobot_ros.policies import PolicyRecipe, get_method, method_names, parse_methods

BASELINE = "bc"
LIMIT_S = 15 * 60


def training_methods(text: str | None) -> list[str]:
    """The methods asked for (default: every registered one that trains), BC first."""
    names = parse_methods(text) if text else list(method_names())
    chosen = [n for n in names if get_method(n).trains or get_method(n).fit_encoder is not None]
    return [BASELINE, *[n for n in chosen if n != BASELINE]]


def time_training(config: EvalConfig) -> dict[str, Any]:
    """Prepare and train ``config.method`` on the run's demonstrations, timed."""
    spec = get_method(config.method)
    start = time.perf_counter()
    choice = observed_encoder(config)
    encoder_s = time.perf_counter() - start
    start = time.perf_counter()
    demos = load_demos(config, encoder=choice.create())
    load_s = time.perf_counter() - start
    start = time.perf_counter()
    recipe = PolicyRecipe(spec, demos, config.method_options, seed=config.seed, cache_dir=None)
    train_s = time.perf_counter() - start
    described = recipe.describe()
    return {
        "method": spec.name,
        "observes": spec.observes,
        "rows": len(demos.features),
        "dim": int(demos.features.shape[1]),
        "encoder": choice.name,
        "seconds": round(encoder_s + train_s, 2),
        "encoder_seconds": round(encoder_s, 2),
        "load_seconds": round(load_s, 2),
        "train_loss_first_last": described.get("train_loss_first_last"),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--methods", default=None, help="comma-separated (default: all)")
    parser.add_argument("--task", default="table_uncover")
    parser.add_argument("--demo-set", default="scripted")
    parser.add_argument("--bags", default="bags")
    parser.add_argument("--demos", type=int, default=20)
    parser.add_argument("--threads", type=int, default=2, help="torch threads")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for method in training_methods(args.methods):
            config = EvalConfig(
                task=args.task,
                method=method,
                demo_set=args.demo_set,
                bags=args.bags,
                demos=args.demos,
                seed=args.seed,
                out=os.path.join(tmp, method),
            )
            results.append(time_training(config))
    bc_s = results[0]["seconds"]
    for row in results:
        row["ratio_to_bc"] = round(row["seconds"] / bc_s, 1) if bc_s > 0 else None
        row["under_15_min"] = "yes" if row["seconds"] < LIMIT_S else "no"
    report = {
        "task": args.task,
        "demo_set": args.demo_set,
        "demos": args.demos,
        "seed": args.seed,
        "torch_threads": args.threads,
        "cpus": os.cpu_count(),
        "python": platform.python_version(),
        "results": results,
    }
    print(json.dumps(report, indent=1))


if __name__ == "__main__":
    main()
