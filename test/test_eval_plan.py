"""``remobot eval paper``: the plan of every table's runs, each once, how far each is,
the time left, and the CLI running only what is unfinished (toy world)."""

from __future__ import annotations

from dataclasses import replace

import pytest

from remobot_ros.cli import main
from remobot_ros.errors import ConfigError
from remobot_ros.eval import records
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.plan import TABLES, paper_plan, plan_table, run_state
from remobot_ros.eval.sweeps import (
    SWEEP_DEMOS,
    SWEEP_ENCODER_VARIATIONS,
    SWEEP_ENCODERS,
    SWEEP_KL,
    SWEEP_VARIATIONS,
)

TASKS = ["table_uncover", "gap_cover"]


def _base(tmp_path, **kw):
    return EvalConfig(env="toy", out=str(tmp_path), trials=4, **kw)


def test_every_table_once_each_run_once(tmp_path):
    plan = paper_plan(_base(tmp_path), tasks=TASKS, methods=["remobot", "bc"])
    names = [r.run_dir for r in plan]
    assert len(names) == len(set(names))
    per_task_sweeps = (len(SWEEP_DEMOS) - 1) + (len(SWEEP_KL) - 1) + (len(SWEEP_VARIATIONS) - 1)
    # the encoders sweep's thumbnail cells are the variations sweep's runs
    per_task_sweeps += len(SWEEP_ENCODER_VARIATIONS) * (len(SWEEP_ENCODERS) - 1)
    assert len(plan) == len(TASKS) * (2 + per_task_sweeps)
    # the paper's-settings ReMoBot run is the main table's and every sweep's
    everywhere = [r for r in plan if r.tables == TABLES]
    assert [(r.config.task, r.config.method) for r in everywhere] == [(t, "remobot") for t in TASKS]
    assert {r.config.variation for r in everywhere} == {"default"}
    # the thumbnail's material and position cells are the variations sweep's runs
    two = [r for r in plan if r.tables == ("sweep-variations", "sweep-encoders")]
    assert sorted((r.config.task, r.config.variation) for r in two) == sorted(
        (t, v) for t in TASKS for v in SWEEP_ENCODER_VARIATIONS[1:]
    )
    assert {r.config.encoder for r in plan if r.tables == ("sweep-encoders",)} == {"byol"}
    # main table first, tasks in order; sweeps run ReMoBot only
    assert [(r.config.task, r.config.method) for r in plan[:4]] == [
        ("table_uncover", "remobot"),
        ("table_uncover", "bc"),
        ("gap_cover", "remobot"),
        ("gap_cover", "bc"),
    ]
    assert {r.config.method for r in plan[4:]} == {"remobot"}
    only_kl = paper_plan(_base(tmp_path), tasks=TASKS, methods=["bc"], tables=["sweep-kl"])
    assert [r.tables for r in only_kl] == [("sweep-kl",)] * (len(TASKS) * len(SWEEP_KL))


def test_bad_plans_refused(tmp_path):
    with pytest.raises(ConfigError, match="unknown table 'sweep-x'"):
        paper_plan(_base(tmp_path), tasks=TASKS, methods=["remobot"], tables=["sweep-x"])
    with pytest.raises(ConfigError, match="at least one task"):
        paper_plan(_base(tmp_path), tasks=[], methods=["remobot"])


def _trials(run, entries):
    path = run.run_dir / "trials.jsonl"
    path.parent.mkdir(parents=True, exist_ok=True)
    for e in entries:
        records.append_jsonl(path, e)


def test_state_counts_good_trials_within_the_run(tmp_path):
    run = paper_plan(_base(tmp_path), tasks=["gap_cover"], methods=["bc"], tables=["main"])[0]
    assert run_state(run).status == "to run"
    _trials(
        run,
        [
            {"index": 0, "wall_s": 10.0, "error": None},
            {"index": 1, "wall_s": 30.0, "error": None},
            {"index": 2, "wall_s": 99.0, "error": "boom"},  # failed: runs again
            {"index": 7, "wall_s": 99.0, "error": None},  # beyond trials=4
        ],
    )
    state = run_state(run)
    assert (state.done, state.total, state.status) == (2, 4, "partial")
    assert sorted(state.wall_s) == [10.0, 30.0]
    bigger = replace(run, config=replace(run.config, trials=2))
    assert run_state(bigger).complete


def test_time_left_from_the_trials_already_run(tmp_path):
    plan = paper_plan(
        _base(tmp_path), tasks=["gap_cover"], methods=["remobot", "bc"], tables=["main"]
    )
    _, totals = plan_table(plan)
    assert totals["estimated_s"] is None  # nothing of the task ran yet
    _trials(plan[0], [{"index": i, "wall_s": 20.0, "error": None} for i in range(4)])
    _trials(plan[1], [{"index": 0, "wall_s": 8.0, "error": None}])
    text, totals = plan_table(plan, workers=2)
    # bc: 3 trials left at its own 8 s each, over 2 workers
    assert totals == {
        "runs": 2, "done": 1, "partial": 1, "to_run": 0, "trials_left": 3, "estimated_s": 12.0,
    }  # fmt: skip
    assert "| 1 | main, sweep-demos, sweep-kl, sweep-variations |" not in text
    assert "| 2 | main | Gap Cover | BC | default, 20 demos | 1/4 | partial |" in text
    assert "1 of 2 runs done, 1 partial, 0 to run; 3 trials left, about 0 min" in text
    # a run of a method with no trials of its own is timed by its task's
    more = paper_plan(
        _base(tmp_path), tasks=["gap_cover"], methods=["remobot", "bc", "vinn"], tables=["main"]
    )
    _, totals = plan_table(more, workers=1)
    assert totals["estimated_s"] == pytest.approx(3 * 8.0 + 4 * (4 * 20.0 + 8.0) / 5)


def test_cli_dry_run_then_runs_only_what_is_unfinished(tmp_path, capsys):
    out = tmp_path / "res"
    argv = ["eval", "paper", "--env", "toy", "--task", "gap_cover", "--method", "remobot"]
    argv += [
        "--tables",
        "main",
        "--trials",
        "2",
        "--workers",
        "1",
        "--out",
        str(out),
        "--no-progress",
    ]
    assert main([*argv, "--dry-run"]) == 0
    said = capsys.readouterr()
    assert (
        "| 1 | main | Gap Cover | ReMoBot | default, 20 demos, K=10 L=5 | 0/2 | to run |"
        in said.out
    )
    assert f"no run of this plan is recorded under {out}/ yet" in said.err  # a wrong --out?
    assert not out.exists()
    assert main(argv) == 0
    said = capsys.readouterr()
    text = said.out
    assert "[1/1]" in text
    assert "no run of this plan" in said.err  # before it ran
    assert (out / "report.md").is_file()
    run = next(out.rglob("trials.jsonl"))
    assert len(records.read_jsonl(run)) == 2
    assert main(argv) == 0  # all done: nothing runs again
    said = capsys.readouterr()
    text = said.out
    assert "1 of 1 runs done" in text
    assert "no run of this plan" not in said.err
    assert "[1/1]" not in text
    assert len(records.read_jsonl(run)) == 2
