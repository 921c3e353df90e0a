"""The paper's simulation figures, as data, and our runs beside them.

:data:`PAPER_SIMULATION` holds the successes out of 40 of the paper's two simulation
tables (the ablations' table and the baselines' table; Isaac Sim, teleoperated
demonstrations, DINOv2 features), under our method names. The paper's VINN trained a
BYOL encoder of its own, so its figures stand beside ``vinn_byol``; our ``vinn`` (VINN's
vote over the run's features) is not in the paper.

:func:`versus_paper_table` is the ``versus-paper`` block of
:mod:`remobot_ros.eval.docs_tables`: per task and method ``ours · paper``, and whether
the two differ (Fisher's exact test, two-sided, p < 0.05: ▲ ours higher, ▼ lower).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from remobot_ros.eval.report import (
    PARTIAL_MARK,
    _index,
    _order,
    final_count,
    markdown,
    partial,
)
from remobot_ros.eval.stats import fisher_p
from remobot_ros.policies import method_names, title
from remobot_ros.tasks import TASK_NAMES, get_task

#: trials per cell of the paper's simulation tables
PAPER_TRIALS = 40
#: task -> method -> successes of 40 (the paper's Tables of simulation results)
PAPER_SIMULATION: Mapping[str, Mapping[str, int]] = {
    "table_uncover": {
        "remobot": 36,
        "dtw": 28,
        "no_traj": 27,
        "no_action": 26,
        "state_only": 30,
        "vinn_byol": 0,
        "diffusion": 0,
        "gsr": 6,
        "baku": 38,
        "bc": 5,
    },
    "gap_cover": {
        "remobot": 31,
        "dtw": 15,
        "no_traj": 21,
        "no_action": 18,
        "state_only": 17,
        "vinn_byol": 0,
        "diffusion": 0,
        "gsr": 0,
        "baku": 33,
        "bc": 15,
    },
    "curtain_open": {
        "remobot": 32,
        "dtw": 21,
        "no_traj": 23,
        "no_action": 21,
        "state_only": 26,
        "vinn_byol": 0,
        "diffusion": 15,
        "gsr": 12,
        "baku": 13,
        "bc": 16,
    },
}
#: the legend under a ``versus-paper`` table
VERSUS_NOTE = (
    "Each cell: ours · the paper's (40 trials each). ▲/▼: ours significantly higher/lower "
    "than the paper's (Fisher's exact test, two-sided, p < 0.05); no mark: not "
    "significantly different. -: no run here, or the paper has no such cell (our VINN "
    "votes over our features; the paper's VINN used a BYOL encoder, its figures stand "
    "beside VINN (BYOL))."
)


def paper_count(task: str, method: str) -> tuple[int, int] | None:
    """The paper's (successes, trials) of ``method`` on ``task``, or None."""
    found = PAPER_SIMULATION.get(task, {}).get(method)
    return None if found is None else (found, PAPER_TRIALS)


def versus_cell(
    ours: tuple[int, int] | None, paper: tuple[int, int] | None, *, incomplete: bool
) -> str:
    """``40/40 · 36/40 ▲`` (see :data:`VERSUS_NOTE`)."""
    left = "-" if ours is None else f"{ours[0]}/{ours[1]}{PARTIAL_MARK if incomplete else ''}"
    right = "-" if paper is None else f"{paper[0]}/{paper[1]}"
    text = f"{left} · {right}"
    if ours is not None and paper is not None and ours[1] and fisher_p(*ours, *paper) < 0.05:
        text += " ▲" if ours[0] / ours[1] > paper[0] / paper[1] else " ▼"
    return text


def versus_paper_table(results: Sequence[dict[str, Any]]) -> str:
    """Tasks x methods (those with runs, in the registry's order): ours · the paper's."""
    table = _index(results)
    tasks = _order({t for t, _ in table} | set(PAPER_SIMULATION), TASK_NAMES)
    methods = _order({m for _, m in table}, method_names())
    rows = []
    for t in tasks:
        row = [get_task(t).title]
        for m in methods:
            run = table.get((t, m))
            ours = None if run is None else final_count(run)
            row.append(
                versus_cell(ours, paper_count(t, m), incomplete=run is not None and partial(run))
            )
        rows.append(row)
    return markdown(["Task", *(title(m) for m in methods)], rows) + "\n\n" + VERSUS_NOTE
