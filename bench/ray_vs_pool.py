"""Recorded runs' trials again, on Ray: are the primitives the same, trial by trial?

The baseline is the run as recorded (``trials.jsonl``, made with the local process
pool); the same configuration runs again as Ray tasks into a fresh folder, and
every trial's primitives, stages and success are compared. Prints one JSON object
(the trials compared, the identical ones, the first difference, the wall times).

    python bench/ray_vs_pool.py results/sim/table_uncover/remobot/default-k10-l5-d20-s0 \\
        [--address HOST:6379 | --local-cpus 2] [--out out/ray_vs_pool] [--trials N]
    python bench/ray_vs_pool.py results/sim-human/table_uncover/*/default-*   # a task's table

Without ``--address`` it starts a private Ray instance on this machine that stays
on loopback (Ray's single-machine mode, no dashboard, no usage stats) and stops it
at the end.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import sys
import time

from remobot_ros.eval import records
from remobot_ros.eval.config import NON_RESULT_FIELDS, EvalConfig, result_config
from remobot_ros.eval.replay import load_run
from remobot_ros.eval.runner import demo_identity, evaluate

LOOPBACK_ENV = {"RAY_ENABLE_WINDOWS_OR_OSX_CLUSTER": "0", "RAY_USAGE_STATS_ENABLED": "0"}


def _compare(run_path: str, args: argparse.Namespace) -> dict:
    """Run ``run_path``'s configuration on Ray; compare trial by trial with the record."""
    header, recorded = load_run(run_path)
    fields = {
        k: v for k, v in result_config(header["config"]).items() if k not in NON_RESULT_FIELDS
    }
    # every recorded trial: run.json keeps the count the run was first made with (a run
    # grown from 20 to 40 trials says 20 there)
    fields["trials"] = args.trials if args.trials is not None else max(recorded, default=-1) + 1
    config = EvalConfig(
        **fields,
        bags=header.get("session", {}).get("bags", "bags"),
        out=args.out,
        executor="ray",
        address=args.address,
    )
    start = time.perf_counter()
    run = evaluate(config, progress=True)
    wall = time.perf_counter() - start
    on_ray = {int(t["index"]): t for t in run.trials}
    compared, identical, differences = 0, 0, []
    for index in sorted(on_ray):
        if index not in recorded:
            continue
        compared += 1
        a, b = recorded[index], on_ray[index]
        same = (a["actions"], a["stages"], a["success"]) == (
            b["actions"],
            b["stages"],
            b["success"],
        )
        identical += same
        if not same:
            differences.append(index)
    return {
        "run": str(run_path),
        "ray_run": str(run.out_dir),
        "same_demonstrations": demo_identity(header["demonstrations"])
        == demo_identity(run.header["demonstrations"]),
        "trials_compared": compared,
        "identical": identical,
        "differing_trials": differences,
        "errors": [e["error"] for e in run.errors],
        "successes_recorded": sum(bool(recorded[i]["success"]) for i in on_ray if i in recorded),
        "successes_on_ray": sum(bool(t["success"]) for t in on_ray.values()),
        "ray_wall_s": round(wall, 1),
        "recorded_trial_wall_s_sum": round(
            sum(float(recorded[i]["wall_s"]) for i in on_ray if i in recorded), 1
        ),
        "ray_trial_wall_s_sum": round(sum(float(t["wall_s"]) for t in on_ray.values()), 1),
        "recorded_git": header.get("git"),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("runs", nargs="+", help="run folders recorded with the process pool")
    parser.add_argument("--address", default="", help="an existing Ray cluster")
    parser.add_argument("--local-cpus", type=int, default=2, help="CPUs of the private instance")
    parser.add_argument("--out", default="out/ray_vs_pool", help="results root of the Ray runs")
    parser.add_argument("--trials", type=int, default=None, help="the first N trials only")
    args = parser.parse_args(argv)

    started = False
    if not args.address:
        os.environ.update(LOOPBACK_ENV)  # before Ray is imported
        import ray

        ray.init(
            num_cpus=args.local_cpus,
            include_dashboard=False,
            _node_ip_address="127.0.0.1",
            log_to_driver=False,
        )
        started = True
    try:
        runs = [_compare(path, args) for path in args.runs]
    finally:
        if started:
            import ray

            ray.shutdown()
    import ray

    compared = sum(r["trials_compared"] for r in runs)
    identical = sum(r["identical"] for r in runs)
    errors = sum(len(r["errors"]) for r in runs)
    print(
        json.dumps(
            {
                "runs": runs,
                "trials_compared": compared,
                "identical": identical,
                "runs_identical": sum(
                    r["trials_compared"] > 0 and r["identical"] == r["trials_compared"]
                    for r in runs
                ),
                "ray": ray.__version__,
                "address": args.address or f"private local instance, {args.local_cpus} CPUs",
                "python": platform.python_version(),
                "load_average_at_end": os.getloadavg()[0],
                "git": records.git_commit(),
            },
            indent=1,
        )
    )
    return 0 if compared and identical == compared and not errors else 1


if __name__ == "__main__":
    sys.exit(main())
