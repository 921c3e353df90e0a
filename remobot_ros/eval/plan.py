"""Every run of the paper's tables, as one plan: ``remobot eval paper``.

The paper's simulation results are a main table (every method on every task) and three
sweeps of ReMoBot (K x L, the number of demonstrations, the variations). :func:`paper_plan`
lists their runs once each (a sweep's cell at the paper's settings *is* the main table's
ReMoBot run, so it appears once, under every table that shows it), in the order given;
:func:`run_state` says how far each run is from the trials it records, and
:func:`plan_table` draws the plan with an estimate of the time left, from the wall time of
the trials already run (trials of a task and method take alike; otherwise of the task).

Nothing here runs a trial: the CLI runs the plan's unfinished runs one after another
with :func:`remobot_ros.eval.runner.evaluate` (each resumable), then writes the reports.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from statistics import mean
from typing import Any

from remobot_ros.errors import ConfigError
from remobot_ros.eval import records
from remobot_ros.eval.config import EvalConfig
from remobot_ros.eval.report import markdown
from remobot_ros.eval.sweeps import KINDS, sweep_configs
from remobot_ros.policies import REFERENCE_METHOD, title
from remobot_ros.tasks import get_task

#: the tables of a plan, in the paper's order: the main table, then ReMoBot's sweeps
TABLES: tuple[str, ...] = ("main", *(f"sweep-{k}" for k in KINDS))


@dataclass(frozen=True)
class PlannedRun:
    """One run of the plan and the tables that show it (``main``, ``sweep-kl``, ...)."""

    config: EvalConfig
    tables: tuple[str, ...]

    @property
    def run_dir(self) -> Path:
        return Path(self.config.out) / self.config.run_name


@dataclass(frozen=True)
class RunState:
    """How far a run is: ``done`` of ``total`` trials, and the wall seconds of each done one."""

    done: int
    total: int
    wall_s: tuple[float, ...] = ()

    @property
    def complete(self) -> bool:
        return self.done >= self.total

    @property
    def status(self) -> str:
        if self.complete:
            return "done"
        return "partial" if self.done else "to run"


def paper_plan(
    base: EvalConfig,
    *,
    tasks: Sequence[str],
    methods: Sequence[str],
    tables: Sequence[str] = TABLES,
) -> list[PlannedRun]:
    """The runs of ``tables`` (see :data:`TABLES`) for ``tasks``: the main table's
    ``methods`` and the sweeps of ``base``'s settings with the reference method, each
    run once (by its folder), in table order then task order.

    Raises:
        ConfigError: an unknown table name, or no task or method.
    """
    unknown = [t for t in tables if t not in TABLES]
    if unknown:
        raise ConfigError(f"unknown table {unknown[0]!r}: expected some of {', '.join(TABLES)}")
    if not tasks or (not methods and "main" in tables):
        raise ConfigError("a plan needs at least one task and, for the main table, one method")
    found: dict[str, tuple[EvalConfig, list[str]]] = {}
    for table in tables:
        if table == "main":
            configs = [replace(base, task=t, method=m) for t in tasks for m in methods]
        else:
            reference = replace(base, method=REFERENCE_METHOD)
            configs = sweep_configs(table.removeprefix("sweep-"), reference, tasks=list(tasks))
        for config in configs:
            key = config.run_name
            if key not in found:
                found[key] = (config, [])
            if table not in found[key][1]:
                found[key][1].append(table)
    return [PlannedRun(config, tuple(names)) for config, names in found.values()]


def run_state(run: PlannedRun) -> RunState:
    """The trials ``run`` has finished (without error) of those it asks for."""
    path = run.run_dir / "trials.jsonl"
    trials = records.read_jsonl(path) if path.exists() else []
    total = run.config.trials
    good = {
        int(t["index"]): t
        for t in trials
        if t.get("error") is None and isinstance(t.get("index"), int) and t["index"] < total
    }
    walls = tuple(
        float(t["wall_s"]) for t in good.values() if isinstance(t.get("wall_s"), int | float)
    )
    return RunState(done=len(good), total=total, wall_s=walls)


def _estimates(plan: Sequence[PlannedRun], states: Sequence[RunState]) -> list[float | None]:
    """Seconds per trial for each run: its own trials', else its task and method's in the
    plan, else its task's (None: nothing of the task has run)."""
    by_pair: dict[tuple[str, str], list[float]] = {}
    by_task: dict[str, list[float]] = {}
    for run, state in zip(plan, states, strict=True):
        by_pair.setdefault((run.config.task, run.config.method), []).extend(state.wall_s)
        by_task.setdefault(run.config.task, []).extend(state.wall_s)
    out: list[float | None] = []
    for run, state in zip(plan, states, strict=True):
        for pool in (
            state.wall_s,
            by_pair[run.config.task, run.config.method],
            by_task[run.config.task],
        ):
            if pool:
                out.append(mean(pool))
                break
        else:
            out.append(None)
    return out


def _setting(config: EvalConfig) -> str:
    options: Any = config.method_options
    parts = [config.variation, f"{config.demos} demo{'' if config.demos == 1 else 's'}"]
    if hasattr(options, "k") and hasattr(options, "l"):
        parts.append(f"K={options.k} L={options.l}")
    if config.encoder != "thumbnail":
        parts.append(f"encoder {config.encoder}")
    return ", ".join(parts)


def _hours(seconds: float) -> str:
    return f"{seconds / 3600:.1f} h" if seconds >= 3600 else f"{seconds / 60:.0f} min"


def plan_table(plan: Sequence[PlannedRun], *, workers: int = 1) -> tuple[str, dict[str, Any]]:
    """The plan as markdown (one row per run) and its totals, JSON-ready: runs done,
    partial and to run, trials left, and the estimated time left with ``workers``
    trials at a time (None where a task has no trial yet to time)."""
    states = [run_state(r) for r in plan]
    estimates = _estimates(plan, states)
    rows, left_s, unknown, trials_left = [], 0.0, 0, 0
    for i, (run, state, per_trial) in enumerate(zip(plan, states, estimates, strict=True), 1):
        left = state.total - min(state.done, state.total)
        trials_left += left
        if left and per_trial is None:
            unknown += 1
        elif left and per_trial is not None:
            left_s += left * per_trial
        rows.append(
            [
                str(i),
                ", ".join(run.tables),
                get_task(run.config.task).title,
                title(run.config.method),
                _setting(run.config),
                f"{state.done}/{state.total}",
                state.status,
            ]
        )
    header = ["#", "tables", "task", "method", "setting", "trials", "state"]
    totals = {
        "runs": len(plan),
        "done": sum(s.complete for s in states),
        "partial": sum(bool(s.done) and not s.complete for s in states),
        "to_run": sum(not s.done for s in states),
        "trials_left": trials_left,
        "estimated_s": None if unknown else round(left_s / max(1, workers), 1),
    }
    line = (
        f"{totals['done']} of {totals['runs']} runs done, {totals['partial']} partial, "
        f"{totals['to_run']} to run; {trials_left} trials left"
    )
    if trials_left:
        line += (
            f", about {_hours(left_s / max(1, workers))} with {workers} at a time"
            if not unknown
            else f" (time unknown: {unknown} runs of tasks with no trial yet)"
        )
    return markdown(header, rows) + "\n\n" + line, totals
