"""The claims of the paper's ablation and efficiency sections, checked against the runs.

Each :class:`Claim` names the cells it compares and how; :func:`claims_table` reads the
runs under a results root and gives, per claim and task, the counts, Fisher's exact
test (two-sided) and a verdict:

* ``reproduced``: the claimed order holds, and a claimed *drop* is significant
  (p < :data:`ALPHA`); a claimed *absence of difference* has every p >= :data:`ALPHA`;
  a claimed *threshold* is reached;
* ``not significant``: a claimed drop goes the claimed way, but p >= :data:`ALPHA`
  (40 trials cannot tell the two apart);
* ``not reproduced``: a tie or the other way round, a significant difference where the
  paper claims none, or a threshold missed;
* ``no runs``: a cell the claim needs has not been run (its command is in the page).

A claim holds overall where every task reproduces it. Cells of unfinished runs are
marked † (their verdict may still change). The paper's own figures are in the claim's
text, so a reader sees both.

The claims are about the method, so every cell is read on one encoder (default the
thumbnail, the main table's): a run of another encoder at the same cell (the encoders
sweep's ``--encoder byol``) is not mixed in, and two runs at one cell are an error.

The verdicts are computed, never written by hand: ``<!-- remobot:claims -->`` (and
``:human-model``) in a page is filled by ``remobot eval report --into``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from remobot_ros.encoders import DEFAULT_ENCODER
from remobot_ros.errors import ConfigError
from remobot_ros.eval.config import result_config
from remobot_ros.eval.report import (
    PARTIAL_MARK,
    Count,
    collect,
    final_count,
    markdown,
    partial,
    rate,
)
from remobot_ros.eval.stats import ALPHA, fisher_p
from remobot_ros.policies import REFERENCE_METHOD, title
from remobot_ros.tasks import TASK_NAMES, get_task

REPRODUCED = "reproduced"
NOT_SIGNIFICANT = "not significant"
NOT_REPRODUCED = "not reproduced"
NO_RUNS = "no runs"

#: a run's settings that name a cell: (method, variation, k, l, demos)
Cell = tuple[str, str, int, int, int]


@dataclass(frozen=True)
class Verdict:
    """One claim on one task: its verdict and the cell's text (counts, p-values)."""

    verdict: str
    text: str
    partial: bool = False


@dataclass(frozen=True, kw_only=True)
class Claim:
    """A claim of the paper, checked per task by ``check(lookup, task)``.

    ``lookup(cell)`` gives the run of a cell on the task (None when not run).
    """

    text: str
    check: Callable[[Callable[[Cell], dict[str, Any] | None], str], Verdict]


def _cell(
    method: str = REFERENCE_METHOD,
    *,
    variation: str = "default",
    k: int = 10,
    l: int = 5,  # noqa: E741 - the paper's L
    demos: int = 20,
) -> Cell:
    """A cell: the paper's settings (K=10, L=5, 20 demonstrations, default) but those given."""
    return (method, variation, k, l, demos)


def _count_text(count: Count, run: dict[str, Any]) -> str:
    return f"{count[0]}/{count[1]}{PARTIAL_MARK if partial(run) else ''}"


def _p_text(p: float) -> str:
    return f"p {p:.2g}"


def drop(ablated: Cell) -> Callable[..., Verdict]:
    """The claim "the full method beats ``ablated``": reproduced when it does, with
    p < ALPHA."""

    def check(lookup: Callable[[Cell], dict[str, Any] | None], task: str) -> Verdict:
        full, other = lookup(_cell()), lookup(ablated)
        if full is None or other is None:
            return Verdict(NO_RUNS, "-")
        a, b = final_count(full), final_count(other)
        p = fisher_p(*a, *b)
        text = f"{_count_text(a, full)} vs {_count_text(b, other)}, {_p_text(p)}"
        if rate(a) <= rate(b):
            verdict = NOT_REPRODUCED
        else:
            verdict = REPRODUCED if p < ALPHA else NOT_SIGNIFICANT
        return Verdict(verdict, text, partial(full) or partial(other))

    return check


def best_of(cells: Sequence[Cell]) -> Callable[..., Verdict]:
    """The claim "the first of ``cells`` is the best of them": reproduced when no other
    has a higher rate (ties allowed, as the paper's underline); the p-values of the first
    against each other are shown."""

    def check(lookup: Callable[[Cell], dict[str, Any] | None], task: str) -> Verdict:
        runs = [lookup(c) for c in cells]
        if any(r is None for r in runs):
            return Verdict(NO_RUNS, "-")
        found = [r for r in runs if r is not None]
        counts = [final_count(r) for r in found]
        first = counts[0]
        parts = [f"K={cells[0][2]},L={cells[0][3]} {_count_text(first, found[0])}"]
        for c, count, run in zip(cells[1:], counts[1:], found[1:], strict=True):
            p = fisher_p(*first, *count)
            parts.append(f"K={c[2]},L={c[3]} {_count_text(count, run)} ({_p_text(p)})")
        best = all(rate(first) >= rate(c) for c in counts[1:])
        return Verdict(
            REPRODUCED if best else NOT_REPRODUCED, "; ".join(parts), any(map(partial, found))
        )

    return check


def at_least(threshold: float, *, demos: Mapping[str, int]) -> Callable[..., Verdict]:
    """The claim "ReMoBot reaches ``threshold`` with ``demos[task]`` demonstrations"."""

    def check(lookup: Callable[[Cell], dict[str, Any] | None], task: str) -> Verdict:
        run = lookup(_cell(demos=demos[task]))
        if run is None:
            return Verdict(NO_RUNS, "-")
        count = final_count(run)
        text = f"{demos[task]} demos: {_count_text(count, run)} ({rate(count):.0%})"
        verdict = REPRODUCED if rate(count) >= threshold else NOT_REPRODUCED
        return Verdict(verdict, text, partial(run))

    return check


def no_difference(variations: Sequence[str]) -> Callable[..., Verdict]:
    """The claim "no variation differs significantly from the default"."""

    def check(lookup: Callable[[Cell], dict[str, Any] | None], task: str) -> Verdict:
        default = lookup(_cell())
        runs = {v: lookup(_cell(variation=v)) for v in variations}
        if default is None or any(r is None for r in runs.values()):
            return Verdict(NO_RUNS, "-")
        ref = final_count(default)
        parts, significant = [], False
        for v, run in runs.items():
            assert run is not None
            count = final_count(run)
            p = fisher_p(*count, *ref)
            significant |= p < ALPHA
            parts.append(f"{v} {_count_text(count, run)} ({_p_text(p)})")
        text = f"default {_count_text(ref, default)}; " + "; ".join(parts)
        verdict = NOT_REPRODUCED if significant else REPRODUCED
        unfinished = partial(default) or any(partial(r) for r in runs.values() if r is not None)
        return Verdict(verdict, text, unfinished)

    return check


CLAIMS: tuple[Claim, ...] = (
    Claim(
        text="Without trajectory similarity success drops on every task "
        "(paper: 36→27, 31→21, 32→23 of 40)",
        check=drop(_cell("no_traj")),
    ),
    Claim(
        text="Without action similarity success drops on every task (paper: 36→26, 31→18, 32→21)",
        check=drop(_cell("no_action")),
    ),
    Claim(
        text="State Only underperforms the full method (paper: 30, 17, 26 of 40)",
        check=drop(_cell("state_only")),
    ),
    Claim(
        text="Optimal transport beats DTW on every task (paper: DTW 28, 15, 21 of 40)",
        check=drop(_cell("dtw")),
    ),
    Claim(
        text="K=10, L=5 is the best of the four K x L cells "
        "(paper: 36, 31, 32 against at most 32, 30, 27)",
        check=best_of([_cell(), _cell(l=3), _cell(k=5), _cell(k=5, l=3)]),
    ),
    Claim(
        text="Data efficiency: about 80 % on Table Uncover with 15 demonstrations, above "
        "75 % on the others with 20 (checked: at least 75 %)",
        check=at_least(0.75, demos={"table_uncover": 15, "gap_cover": 20, "curtain_open": 20}),
    ),
    Claim(
        text="No variation (size, material, position) differs significantly from the "
        "default (paper: on the real robot, Fisher p >= 0.05; here in simulation)",
        check=no_difference(("size", "material", "position")),
    ),
)


def _lookup_table(runs: Sequence[dict[str, Any]]) -> dict[tuple[str, Cell], dict[str, Any]]:
    """``{(task, cell): run}``.

    Raises:
        ConfigError: two runs at one cell (say, of two encoders or demonstration sets):
            which one a claim is about would be a guess.
    """
    table: dict[tuple[str, Cell], dict[str, Any]] = {}
    for r in runs:
        c = result_config(r["config"])
        cell = (c["method"], c["variation"], int(c["k"]), int(c["l"]), int(c["demos"]))
        other = table.setdefault((c["task"], cell), r)
        if other is not r:
            raise ConfigError(
                f"two runs for one claims cell ({c['task']}, method {cell[0]}, {cell[1]}, "
                f"K={cell[2]} L={cell[3]}, {cell[4]} demos): {other.get('path')} and "
                f"{r.get('path')}; pick one with the encoder or demonstration set filter"
            )
    return table


def _overall(verdicts: Sequence[Verdict]) -> str:
    kinds = {v.verdict for v in verdicts}
    if kinds == {REPRODUCED}:
        return REPRODUCED
    if NO_RUNS in kinds:
        done = sum(v.verdict != NO_RUNS for v in verdicts)
        return f"{NO_RUNS} yet ({done} of {len(verdicts)} tasks run)"
    held = sum(v.verdict == REPRODUCED for v in verdicts)
    return f"{NOT_REPRODUCED} ({held} of {len(verdicts)} tasks)"


def claims_table(
    root: str | Path,
    *,
    seed: int = 0,
    demo_set: str | None = None,
    encoder: str = DEFAULT_ENCODER,
    tasks: Sequence[str] = TASK_NAMES,
) -> str:
    """The claims x tasks table (markdown) from the runs under ``root`` on ``encoder``
    (module doc).

    Raises:
        ConfigError: two runs at one cell (another demonstration set under ``root``:
            give ``demo_set``).
    """
    runs = collect(root, seed=seed, demo_set=demo_set, encoder=encoder)
    table = _lookup_table(runs)
    rows, any_partial = [], False

    def lookup(task: str) -> Callable[[Cell], dict[str, Any] | None]:
        return lambda cell: table.get((task, cell))

    for claim in CLAIMS:
        verdicts = [claim.check(lookup(t), t) for t in tasks]
        any_partial |= any(v.partial for v in verdicts)
        cells = [f"{v.verdict}: {v.text}" if v.verdict != NO_RUNS else NO_RUNS for v in verdicts]
        rows.append([claim.text, *cells, _overall(verdicts)])
    text = markdown(["Claim", *(get_task(t).title for t in tasks), "Overall"], rows)
    text += (
        f"\n\nFisher's exact test, two-sided, against {title(REFERENCE_METHOD)} ("
        f"K=10, L=5, 20 demonstrations, default variation); "
        f"a drop is {REPRODUCED} at p < {ALPHA}."
    )
    if any_partial:
        text += f" {PARTIAL_MARK}: a run not finished; its verdict may change."
    return text


__all__ = ["CLAIMS", "Claim", "Verdict", "claims_table"]
