"""``remobot eval``: evaluation runs, sweeps and reports.

::

    remobot eval --task table_uncover --method remobot --trials 40 --demos 20 --seed 0
    remobot eval --task all --method all --workers 0 --out results/sim   # the full table
    remobot eval --task table_uncover --method remobot --smoke           # CI: two trials
    remobot eval sweep --kind demos --task all --out results/sim
    remobot eval report results/sim --variation default --demos 20
    remobot eval replay results/sim/table_uncover/bc/default-k10-l5-d20-s0   # 1st failure
    remobot eval --task all --method remobot --demo-set human-model --out results/sim-human
    remobot eval --task all --method all --executor ray --address HEAD:6379 --out results/sim
    remobot eval paper --demo-set human-model --out results/sim-human --dry-run  # the plan
    remobot eval paper --demo-set human-model --out results/sim-human           # every table

``--task`` and ``--method`` take one name, a comma-separated list or ``all``.
Every run is resumable: rerun the same command after a crash.
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
from dataclasses import replace
from typing import Any

from remobot_ros import config as cfg


def _add_run_flags(parser: argparse.ArgumentParser) -> None:
    from remobot_ros.eval.config import EvalConfig

    cfg.add_arguments(parser, EvalConfig)
    parser.add_argument("--no-progress", action="store_true", help="no progress bar on stderr")
    parser.add_argument("--no-plot", action="store_true", help="skip the PNG figures")


def register(subparsers: Any) -> None:
    from remobot_ros.demo_sets import DEMO_SET_NAMES
    from remobot_ros.eval.config import SWEEP_KINDS
    from remobot_ros.eval.plan import TABLES

    parser = subparsers.add_parser(
        "eval",
        help="evaluate methods in the simulator (or the toy world): tables, sweeps, plots",
        description=__doc__,
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    _add_run_flags(parser)
    parser.add_argument(
        "--smoke",
        action="store_true",
        help="smoke test: 2 trials (unless --trials), serial, every demonstration up to 20 "
        "(unless --demos), into a temporary folder (unless --out); fails when a trial errors",
    )
    parser.set_defaults(func=_run)
    sub = parser.add_subparsers(dest="eval_command", metavar="SUBCOMMAND")

    sweep = sub.add_parser("sweep", help="the paper's sweeps: demos, kl, variations")
    sweep.add_argument("--kind", required=True, choices=SWEEP_KINDS)
    _add_run_flags(sweep)
    sweep.set_defaults(func=_sweep)

    paper = sub.add_parser(
        "paper",
        help="every table of the paper: the main table and the sweeps, planned, then run",
        description="Lists every run of the paper's tables (main table: --method, default "
        "all; sweeps: ReMoBot's kl, demos, variations) with how far each is, and the time "
        "left estimated from the trials already run; then runs the unfinished ones, one "
        "after another (each resumable: rerun after a crash), and writes the reports.",
    )
    paper.add_argument(
        "--tables",
        default=",".join(TABLES),
        help=f"comma-separated, in the order to run (default: {','.join(TABLES)})",
    )
    paper.add_argument("--dry-run", action="store_true", help="show the plan, run nothing")
    paper.add_argument(
        "--into",
        action="append",
        default=[],
        metavar="PAGE.md",
        help="when done, fill the <!-- remobot:NAME --> blocks of this page (repeatable)",
    )
    _add_run_flags(paper)
    paper.set_defaults(func=_paper)

    report = sub.add_parser("report", help="tables, JSON and plots from finished runs")
    report.add_argument("root", help="results root (the --out of the runs)")
    for name in ("variation", "demos", "k", "l", "seed", "encoder"):
        report.add_argument(f"--{name}", default=None, help=f"only runs with this {name}")
    report.add_argument(
        "--demo-set",
        default=None,
        choices=DEMO_SET_NAMES,
        help="only runs on this demonstration set (needed when the root holds several)",
    )
    report.add_argument("--no-plot", action="store_true", help="skip the PNG figure")
    report.add_argument(
        "--into",
        action="append",
        default=[],
        metavar="PAGE.md",
        help="also fill the <!-- remobot:NAME --> blocks of a markdown page with the tables "
        "(the main tables use --variation/--demos/--k/--l/--seed, default "
        "the paper's); repeat for several pages",
    )
    report.set_defaults(func=_report)

    replay = sub.add_parser(
        "replay",
        help="run one trial of a finished run again and draw it (GIF, filmstrip PNG)",
        description="Replays trial N (default: the run's first failure) with the run's "
        "method and demonstrations, writes episode.gif, filmstrip.png and replay.json, "
        "and says whether the replay repeated the recorded primitives.",
    )
    replay.add_argument("run", help="a run folder: <out>/<task>/<method>/<variation>-k..")
    replay.add_argument(
        "--trial", type=int, default=None, help="trial index (default: the 1st failure)"
    )
    replay.add_argument("--out", default=None, help="folder (default: out/replay/<run>-trialNNN)")
    replay.add_argument("--bags", default=None, help="root of the bags (default: the run's)")
    replay.add_argument("--panel-width", type=int, default=320, help="picture width in the GIF")
    replay.add_argument("--quiet", action="store_true", help="no line per step")
    replay.set_defaults(func=_replay)


def _lists(args: argparse.Namespace) -> tuple[list[str], list[str]]:
    from remobot_ros.policies import REFERENCE_METHOD, parse_methods
    from remobot_ros.tasks import TASK_NAMES, get_task

    tasks_text = getattr(args, "task", None) or TASK_NAMES[0]
    tasks = (
        list(TASK_NAMES)
        if tasks_text == "all"
        else [get_task(t.strip()).name for t in tasks_text.split(",") if t.strip()]
    )
    methods = parse_methods(getattr(args, "method", None) or REFERENCE_METHOD)
    return tasks, methods


def _configs(args: argparse.Namespace, **overrides: Any) -> list[Any]:
    from remobot_ros.eval.config import EvalConfig

    tasks, methods = _lists(args)
    return [
        cfg.from_namespace(EvalConfig, args, task=t, method=m, **overrides)
        for t in tasks
        for m in methods
    ]


def _run(args: argparse.Namespace) -> int:
    from remobot_ros.eval import records
    from remobot_ros.eval.report import run_table, write_report
    from remobot_ros.eval.runner import evaluate, load_all_demos

    overrides: dict[str, Any] = {}
    if args.smoke:
        overrides["workers"] = 1
        if args.trials is None:
            overrides["trials"] = 2
        if args.out is None:
            overrides["out"] = tempfile.mkdtemp(prefix="remobot-smoke-")
    configs = _configs(args, **overrides)
    results, failed = [], 0
    for given in configs:
        config, demos = given, None
        if args.smoke and args.demos is None:  # every demonstration there, at most 20
            demos = load_all_demos(given)
            config = replace(given, demos=min(given.demos, len(demos.episode_ids)))
        run = evaluate(config, demos=demos, progress=not args.no_progress)
        failed += len(run.errors)
        result = records.read_json(run.out_dir / "result.json")
        result["path"] = str(run.out_dir)
        results.append(result)
        print(run_table(result))
        print(f"-> {run.out_dir}")
    if len(results) > 1:
        path = write_report(results, configs[0].out, plot=not args.no_plot)
        print(f"report: {path}")
    if failed:
        print(f"remobot eval: {failed} trial(s) raised; rerun to retry them", file=sys.stderr)
        return 1
    return 0


def _paper(args: argparse.Namespace) -> int:
    from remobot_ros.eval import records
    from remobot_ros.eval.docs_tables import fill_file
    from remobot_ros.eval.plan import paper_plan, plan_table, run_state
    from remobot_ros.eval.report import write_report
    from remobot_ros.eval.runner import evaluate
    from remobot_ros.eval.sweeps import write_sweep_report

    if getattr(args, "method", None) is None:
        args.method = "all"
    tasks = _lists(args)[0] if args.task else None
    if tasks is None:
        args.task = "all"
        tasks = _lists(args)[0]
    methods = _lists(args)[1]
    base = _configs(args)[0]
    tables = [t.strip() for t in args.tables.split(",") if t.strip()]
    plan = paper_plan(base, tasks=tasks, methods=methods, tables=tables)
    workers = base.workers if base.workers > 0 else (os.cpu_count() or 1)
    text, totals = plan_table(plan, workers=workers)
    print(text)
    if not totals["done"] and not totals["partial"]:
        print(
            f"remobot eval paper: no run of this plan is recorded under {base.out}/ yet; if "
            "earlier runs are in another folder, pass it as --out to resume them (this "
            "repository keeps its own in results/sim, and results/sim-human for "
            "--demo-set human-model)",
            file=sys.stderr,
        )
    if args.dry_run:
        return 0
    failed = 0
    todo = [run for run in plan if not run_state(run).complete]
    for i, run in enumerate(todo, 1):
        print(f"[{i}/{len(todo)}] {run.run_dir}", flush=True)
        result = evaluate(run.config, progress=not args.no_progress)
        failed += len(result.errors)
    by_table: dict[str, list[dict[str, Any]]] = {}
    for run in plan:
        path = run.run_dir / "result.json"
        if path.exists():
            result = records.read_json(path)
            result["path"] = str(run.run_dir)
            for table in run.tables:
                by_table.setdefault(table, []).append(result)
    if "main" in by_table:
        print(f"report: {write_report(by_table['main'], base.out, plot=not args.no_plot)}")
    for table, results in by_table.items():
        if table != "main":
            kind = table.removeprefix("sweep-")
            path = write_sweep_report(kind, results, base.out, demo_set=base.demo_set)
            print(f"sweep {kind}: {path}")
    for page in args.into:
        changed = fill_file(page, base.out, {"demo_set": base.demo_set})
        print(f"{page}: {'tables updated' if changed else 'tables already current'}")
    if failed:
        print(f"remobot eval paper: {failed} trial(s) raised; rerun to retry them", file=sys.stderr)
        return 1
    return 0


def _sweep(args: argparse.Namespace) -> int:
    from remobot_ros.eval.sweeps import run_sweep

    tasks, methods = _lists(args)
    if len(methods) != 1:
        print("remobot eval sweep: give one --method", file=sys.stderr)
        return 2
    base = _configs(args)[0]
    results = run_sweep(args.kind, base, tasks=tasks, progress=not args.no_progress)
    failed = sum(len(r.get("errors", [])) for r in results)
    name = args.kind if base.demo_set == "scripted" else f"{args.kind}-{base.demo_set}"
    print(f"sweep {args.kind}: {len(results)} runs; report in {base.out}/sweeps/{name}.md")
    return 1 if failed else 0


def _report(args: argparse.Namespace) -> int:
    from remobot_ros.eval.config import result_config
    from remobot_ros.eval.report import collect, write_report

    filters: dict[str, Any] = {}
    for name in ("variation", "encoder", "demo_set"):
        filters[name] = getattr(args, name)
    for name in ("demos", "k", "l", "seed"):
        value = getattr(args, name)
        filters[name] = None if value is None else int(value)
    results = collect(args.root, **filters)
    if not results:
        print(f"remobot eval report: no result.json under {args.root}", file=sys.stderr)
        return 2
    sets = sorted({result_config(r["config"])["demo_set"] for r in results})
    if len(sets) > 1:
        print(
            f"remobot eval report: {args.root} holds runs of the demonstration sets "
            f"{', '.join(sets)}: choose one with --demo-set",
            file=sys.stderr,
        )
        return 2
    if filters["encoder"] is None and _several_per_cell(results):
        # runs on another encoder (the encoders sweep) beside the thumbnail's: the tables
        # are the thumbnail's unless --encoder says otherwise
        from remobot_ros.encoders import DEFAULT_ENCODER

        filters["encoder"] = DEFAULT_ENCODER
        results = collect(args.root, **filters) or results
    if not any(
        v for k, v in filters.items() if k not in ("demo_set", "encoder")
    ) and _several_per_cell(results):
        from remobot_ros.eval.docs_tables import MAIN

        results = collect(args.root, **MAIN, demo_set=filters["demo_set"])
        chosen = ", ".join(f"{k} {v}" for k, v in MAIN.items())
        print(
            f"remobot eval report: several runs per task and method under {args.root} "
            f"(sweeps): the tables show the paper's settings ({chosen}); choose others with "
            "--variation, --demos, --k, --l, --seed",
            file=sys.stderr,
        )
        if not results:
            print("remobot eval report: no run has those settings", file=sys.stderr)
            return 2
        filters = {**MAIN, "demo_set": filters["demo_set"]}
    path = write_report(results, args.root, plot=not args.no_plot)
    print(path.read_text(encoding="utf-8"))
    if args.into:
        from remobot_ros.eval.docs_tables import fill_file

        settings = {k: v for k, v in filters.items() if v is not None and k != "encoder"}
        for page in args.into:
            changed = fill_file(page, args.root, settings)
            print(f"{page}: {'tables updated' if changed else 'tables already current'}")
    return 0


def _replay(args: argparse.Namespace) -> int:
    from remobot_ros.eval.replay import replay_trial

    result = replay_trial(
        args.run,
        args.trial,
        out=args.out,
        bags=args.bags,
        panel_width=args.panel_width,
        progress=None if args.quiet else print,
    )
    r = result.recorded
    verdict = "success" if result.replayed["success"] else "no success"
    print(
        f"trial {r['index']} (seed {r['seed']}): {verdict} after {result.replayed['steps']} steps; "
        f"wrote {result.gif}, {result.filmstrip}, {result.out_dir / 'replay.json'}"
    )
    if not result.same_policy:
        print(
            "note: the method trained again and its training differs from the run's "
            "(checkpoint or losses): the replay acts with other weights",
            file=sys.stderr,
        )
    if result.reproduced:
        print("the replay repeated the recorded primitives exactly")
        return 0
    print(
        f"the replay differs from the recorded trial from step {result.first_difference} on "
        "(the code changed since the run? replay.json has both)",
        file=sys.stderr,
    )
    return 1


def _several_per_cell(results: list[dict[str, Any]]) -> bool:
    keys = [(r["config"]["task"], r["config"]["method"]) for r in results]
    return len(set(keys)) < len(keys)
