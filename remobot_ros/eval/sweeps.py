"""The paper's sweeps: demonstrations, K x L, and the simulator variations.

Each sweep is a list of ordinary runs (one :class:`EvalConfig` each, so every cell
is resumable on its own) plus a table in the paper's form and, for the
demonstrations, the data-efficiency figure:

* ``demos``: ReMoBot with 1, 5, 10, 15, 20 demonstrations (the first n by seed);
* ``kl``: K in {10, 5} x L in {5, 3}, in the paper's column order; bold = not
  significantly different from K=10, L=5;
* ``variations``: default, size, material, position (demonstrations always from the
  default setting); bold = not significantly different from default;
* ``encoders``: ReMoBot on the thumbnail and on a BYOL encoder trained here on the
  demonstrations' frames (``--encoder byol``), on the default, material and position
  variations; bold = not significantly different from the thumbnail.

Files: the runs under ``<out>/<task>/<method>/...``, the sweep's table, JSON and
figure under ``<out>/sweeps/<kind>.{md,json,png}`` (``<kind>-<demo set>.*`` for a
demonstration set other than ``scripted``).
"""

from __future__ import annotations

from dataclasses import replace
from pathlib import Path
from typing import Any

from remobot_ros.demo_sets import DEFAULT_DEMO_SET
from remobot_ros.encoders import DEFAULT_ENCODER
from remobot_ros.errors import ConfigError
from remobot_ros.eval import records
from remobot_ros.eval.config import RETRIEVAL_GROUP, SWEEP_KINDS, EvalConfig
from remobot_ros.eval.report import (
    PARTIAL_NOTE,
    cell,
    figure_note,
    final_count,
    markdown,
    partial,
    rate,
    similar_to,
)
from remobot_ros.tasks import TASKS, VARIATIONS

SWEEP_DEMOS: tuple[int, ...] = (1, 5, 10, 15, 20)
SWEEP_KL: tuple[tuple[int, int], ...] = ((10, 5), (10, 3), (5, 5), (5, 3))
SWEEP_VARIATIONS: tuple[str, ...] = VARIATIONS
#: the encoders sweep: the reference encoder first, on these variations
SWEEP_ENCODERS: tuple[str, ...] = (DEFAULT_ENCODER, "byol")
SWEEP_ENCODER_VARIATIONS: tuple[str, ...] = ("default", "material", "position")
KINDS: tuple[str, ...] = SWEEP_KINDS


def with_kl(config: EvalConfig, k: int, l: int) -> EvalConfig:  # noqa: E741 - the paper's L
    """``config`` with ReMoBot's K and L (the ``remobot`` option group) replaced."""
    group = config.options[RETRIEVAL_GROUP]
    retrieval = replace(group, k=k, l=l)
    return replace(config, options=config.options.replace(**{RETRIEVAL_GROUP: retrieval}))


def sweep_configs(kind: str, base: EvalConfig, *, tasks: list[str]) -> list[EvalConfig]:
    """The runs of a sweep, task by task, each a copy of ``base`` with one change."""
    if kind not in KINDS:
        raise ConfigError(f"unknown sweep {kind!r}: expected one of {', '.join(KINDS)}")
    out = []
    for task in tasks:
        t = replace(base, task=task)
        if kind == "demos":
            out += [replace(t, demos=n) for n in SWEEP_DEMOS]
        elif kind == "kl":
            out += [with_kl(t, k, size) for k, size in SWEEP_KL]
        elif kind == "encoders":
            out += [
                replace(t, variation=v, encoder=e)
                for v in SWEEP_ENCODER_VARIATIONS
                for e in SWEEP_ENCODERS
            ]
        else:
            out += [replace(t, variation=v) for v in SWEEP_VARIATIONS]
    return out


def _demos_column(n: int) -> str:
    return f"{n} demo" if n == 1 else f"{n} demos"


def _column(kind: str, config: dict[str, Any]) -> str:
    if kind == "demos":
        return _demos_column(config["demos"])
    if kind == "kl":
        return f"K={config['k']}, L={config['l']}"
    if kind == "encoders":
        return f"{str(config['variation']).capitalize()}, {config.get('encoder', DEFAULT_ENCODER)}"
    return str(config["variation"]).capitalize()


def sweep_table(kind: str, results: list[dict[str, Any]]) -> str:
    """The sweep's markdown table (see the module doc for bold and the layout)."""
    by_task: dict[str, dict[str, tuple[int, int]]] = {}
    unfinished: set[tuple[str, str]] = set()
    for r in results:
        task, column = r["config"]["task"], _column(kind, r["config"])
        by_task.setdefault(task, {})[column] = final_count(r)
        if partial(r):
            unfinished.add((task, column))
    if kind == "demos":
        columns = [_demos_column(n) for n in SWEEP_DEMOS]
        reference = None
    elif kind == "kl":
        columns = [f"K={k}, L={size}" for k, size in SWEEP_KL]
        reference = columns[0]
    elif kind == "encoders":
        return _encoders_table(by_task, unfinished)
    else:
        # the paper's row order: the changed settings, then the default
        reference = SWEEP_VARIATIONS[0].capitalize()
        columns = [v.capitalize() for v in SWEEP_VARIATIONS[1:]] + [reference]
    tasks = [t for t in TASKS if t in by_task]
    grid = {
        t: {
            c: cell(
                by_task[t][c],
                bold=reference is not None
                and (c == reference or similar_to(by_task[t][c], by_task[t].get(reference))),
                underline=rate(by_task[t][c]) == max(rate(v) for v in by_task[t].values()),
                incomplete=(t, c) in unfinished,
            )
            for c in columns
            if c in by_task[t]
        }
        for t in tasks
    }
    if kind == "variations":  # the paper's layout: variations as rows, tasks as columns
        present = [c for c in columns if any(c in grid[t] for t in tasks)]
        rows = [[c] + [grid[t].get(c, "-") for t in tasks] for c in present]
        return markdown(["Variation", *(TASKS[t].title for t in tasks)], rows)
    rows = [[TASKS[t].title] + [grid[t].get(c, "-") for c in columns] for t in tasks]
    return markdown(["Task", *columns], rows)


def _encoders_table(
    by_task: dict[str, dict[str, tuple[int, int]]], unfinished: set[tuple[str, str]]
) -> str:
    """Rows: task and variation; columns: the encoders (bold: not significantly different
    from the thumbnail of the same task and variation; underline: the row's best)."""
    rows = []
    for t in (t for t in TASKS if t in by_task):
        for v in SWEEP_ENCODER_VARIATIONS:
            keys = [f"{v.capitalize()}, {e}" for e in SWEEP_ENCODERS]
            counts = [by_task[t].get(k) for k in keys]
            if all(c is None for c in counts):
                continue
            best = max(rate(c) for c in counts if c is not None)
            row = [TASKS[t].title, v.capitalize()]
            for i, (key, count) in enumerate(zip(keys, counts, strict=True)):
                if count is None:
                    row.append("-")
                    continue
                bold = i == 0 or similar_to(count, counts[0])
                row.append(
                    cell(
                        count,
                        bold=bold,
                        underline=rate(count) == best,
                        incomplete=(t, key) in unfinished,
                    )
                )
            rows.append(row)
    return markdown(["Task", "Variation", *SWEEP_ENCODERS], rows)


def write_sweep_report(
    kind: str, results: list[dict[str, Any]], out: str | Path, *, demo_set: str = DEFAULT_DEMO_SET
) -> Path:
    """Write ``<out>/sweeps/<kind>.md`` and ``.json`` (and ``.png`` for demos); the name
    ends in ``-<demo_set>`` for a set other than ``scripted``."""
    folder = Path(out) / "sweeps"
    name = kind if demo_set == DEFAULT_DEMO_SET else f"{kind}-{demo_set}"
    table = sweep_table(kind, results)
    if any(partial(r) for r in results):
        table += "\n\n" + PARTIAL_NOTE
    records.write_text_atomic(folder / f"{name}.md", table + "\n")
    cells = [
        {"config": r["config"], "success": list(final_count(r)), "complete": r.get("complete")}
        for r in results
    ]
    records.write_json_atomic(
        folder / f"{name}.json", {"kind": kind, "demo_set": demo_set, "cells": cells}
    )
    if kind == "demos":
        from remobot_ros.eval.plots import plot_data_efficiency, try_figure

        curves: dict[str, list[tuple[int, int, int]]] = {}
        for r in results:
            s, n = final_count(r)
            curves.setdefault(r["config"]["task"], []).append((r["config"]["demos"], s, n))
        failure = try_figure(plot_data_efficiency, curves, folder / f"{name}.png")
        if failure is not None:
            table += "\n\n" + figure_note(f"{name}.png", failure)
            records.write_text_atomic(folder / f"{name}.md", table + "\n")
    return folder / f"{name}.md"


def run_sweep(
    kind: str,
    base: EvalConfig,
    *,
    tasks: list[str],
    env_factory: Any = None,
    progress: bool = True,
) -> list[dict[str, Any]]:
    """Run (or resume) every cell of a sweep, then write its report; returns the results."""
    from remobot_ros.eval.runner import evaluate, load_demos

    results = []
    demos_cache: dict[str, Any] = {}
    for config in sweep_configs(kind, base, tasks=tasks):
        if config.task not in demos_cache:  # load the most demonstrations a sweep needs once
            most = max(SWEEP_DEMOS) if kind == "demos" else config.demos
            demos_cache[config.task] = load_demos(replace(config, demos=most))
        # a cell on another encoder (the encoders sweep) encodes its own demonstrations
        # (a trained encoder is trained first, where the run is prepared)
        demos = demos_cache[config.task] if config.encoder == base.encoder else None
        run = evaluate(config, env_factory=env_factory, demos=demos, progress=progress)
        results.append(records.read_json(run.out_dir / "result.json"))
    write_sweep_report(kind, results, base.out, demo_set=base.demo_set)
    return results
