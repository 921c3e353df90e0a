"""Keep a markdown page's result tables equal to the runs: ``remobot eval report --into``.

A page marks where a table goes::

    <!-- remobot:success -->
    (replaced)
    <!-- /remobot:success -->

and :func:`fill` replaces what is between each pair with the table made from the runs
under a results root. Blocks:

* ``success``, ``stages``, ``pvalues``: the main tables of ``report.md`` (the runs with
  the chosen variation, K, L, demonstrations and seed; default: the paper's);
* ``sweep-demos``, ``sweep-kl``, ``sweep-variations``, ``sweep-encoders``: the sweeps'
  tables, from ReMoBot's runs with the other settings at the paper's values;
* ``versus-paper``: the main table's runs beside the paper's figures, ours · the
  paper's, with Fisher's test of the difference (:mod:`remobot_ros.eval.paper`);
* ``claims``: the paper's ablation and efficiency claims, each reproduced or not, with
  Fisher's p-values (:mod:`remobot_ros.eval.claims`).

A block name may end in ``:<demo set>`` (``<!-- remobot:success:human-model -->``): its
runs are that set's. They are looked for in the set's own results folder when the
root is a set's folder of the repository's layout (``results/sim`` for ``scripted``,
``results/sim-human`` for ``human-model``: ``DemoSetSpec.results``), else under the
root itself. So one page can show the tables of both sets, filled by one command.
Unqualified blocks are the ``scripted`` set's (every page had only those before);
``settings["demo_set"]`` says which set's folder ``root`` is (default: ``scripted``).

A block without runs says which command makes them. An unknown block name, or an
opening marker without its closing one, is an error naming it (nothing is written).
"""

from __future__ import annotations

import re
from collections.abc import Mapping
from pathlib import Path
from typing import Any

from remobot_ros.demo_sets import DEFAULT_DEMO_SET, get_demo_set
from remobot_ros.encoders import DEFAULT_ENCODER
from remobot_ros.errors import ConfigError
from remobot_ros.eval.report import (
    PARTIAL_NOTE,
    collect,
    partial,
    pvalue_table,
    stage_table,
    success_table,
)
from remobot_ros.eval.sweeps import (
    KINDS,
    SWEEP_DEMOS,
    SWEEP_ENCODER_VARIATIONS,
    SWEEP_ENCODERS,
    SWEEP_KL,
    SWEEP_VARIATIONS,
    sweep_table,
)
from remobot_ros.policies import REFERENCE_METHOD

#: the paper's settings: the main table's runs and every sweep's fixed values
MAIN = {"variation": "default", "k": 10, "l": 5, "demos": 20, "seed": 0, "encoder": DEFAULT_ENCODER}
_OPEN = re.compile(r"<!-- remobot:([a-z-]+(?::[a-z-]+)?) -->")


def set_root(root: Path, root_set: str, demo_set: str) -> Path:
    """Where the runs of ``demo_set`` are, given ``root`` holding those of ``root_set``."""
    own, other = Path(get_demo_set(root_set).results), Path(get_demo_set(demo_set).results)
    if demo_set != root_set and root.name == own.name:
        return root.parent / other.name
    return root


def _sweep_runs(root: Path, kind: str, settings: Mapping[str, Any]) -> list[dict[str, Any]]:
    fixed = {**settings, "method": REFERENCE_METHOD}
    if kind == "demos":
        fixed.pop("demos")
        runs = collect(root, **fixed)
        return [r for r in runs if r["config"]["demos"] in SWEEP_DEMOS]
    if kind == "kl":
        fixed.pop("k")
        fixed.pop("l")
        runs = collect(root, **fixed)
        return [r for r in runs if (r["config"]["k"], r["config"]["l"]) in SWEEP_KL]
    if kind == "encoders":
        fixed.pop("variation")
        fixed.pop("encoder")
        runs = collect(root, **fixed)
        return [
            r
            for r in runs
            if r["config"]["variation"] in SWEEP_ENCODER_VARIATIONS
            and r["config"].get("encoder", DEFAULT_ENCODER) in SWEEP_ENCODERS
        ]
    fixed.pop("variation")
    runs = collect(root, **fixed)
    return [r for r in runs if r["config"]["variation"] in SWEEP_VARIATIONS]


def block_text(name: str, root: str | Path, settings: Mapping[str, Any] | None = None) -> str:
    """The markdown of block ``name`` (see the module doc) from the runs under ``root``."""
    root = Path(root)
    settings = {**MAIN, **(settings or {})}
    root_set = settings.get("demo_set") or DEFAULT_DEMO_SET
    name, _, qualifier = name.partition(":")
    demo_set = qualifier or DEFAULT_DEMO_SET
    root = set_root(root, root_set, demo_set)
    settings["demo_set"] = demo_set
    flag = "" if demo_set == DEFAULT_DEMO_SET else f" --demo-set {demo_set}"
    if name in ("success", "stages", "pvalues"):
        runs = collect(root, **settings)
        if not runs:
            return f"*No runs yet*: `remobot eval --task all --method all{flag} --out {root}`."
        table = {"success": success_table, "stages": stage_table, "pvalues": pvalue_table}[name]
        text = table(runs)
    elif name.startswith("sweep-") and name[6:] in KINDS:
        kind = name[6:]
        runs = _sweep_runs(root, kind, settings)
        if not runs:
            return (
                f"*Not run yet*: `remobot eval sweep --kind {kind} --task all{flag} --out {root}`."
            )
        text = sweep_table(kind, runs)
    elif name == "versus-paper":
        from remobot_ros.eval.paper import versus_paper_table

        runs = collect(root, **settings)
        if not runs:
            return f"*No runs yet*: `remobot eval --task all --method all{flag} --out {root}`."
        text = versus_paper_table(runs)
    elif name == "claims":
        from remobot_ros.eval.claims import claims_table

        runs = []  # the claims table marks its own unfinished runs
        text = claims_table(
            root, seed=settings["seed"], demo_set=demo_set, encoder=settings["encoder"]
        )
    else:
        raise ConfigError(
            f"unknown results block {name!r}: expected success, stages, pvalues, "
            "sweep-demos, sweep-kl, sweep-variations, sweep-encoders, versus-paper or claims"
        )
    if any(partial(r) for r in runs):
        text += "\n\n" + PARTIAL_NOTE
    return text


def fill(text: str, root: str | Path, settings: Mapping[str, Any] | None = None) -> str:
    """``text`` with every marked block replaced by its table (see the module doc)."""
    out, pos = [], 0
    for match in _OPEN.finditer(text):
        if match.start() < pos:
            continue  # an opening marker inside a block being replaced
        name = match.group(1)
        close = f"<!-- /remobot:{name} -->"
        end = text.find(close, match.end())
        if end < 0:
            raise ConfigError(f"results block {name!r} has no closing marker {close!r}")
        out.append(text[pos : match.end()])
        out.append("\n" + block_text(name, root, settings) + "\n")
        pos = end
    out.append(text[pos:])
    return "".join(out)


def fill_file(
    path: str | Path, root: str | Path, settings: Mapping[str, Any] | None = None
) -> bool:
    """Fill the blocks of the page at ``path`` in place (atomically); True if it changed."""
    from remobot_ros.eval import records

    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"--into {path}: no such file")
    old = path.read_text(encoding="utf-8")
    new = fill(old, root, settings)
    if new != old:
        records.write_text_atomic(path, new)
    return new != old


__all__ = ["MAIN", "block_text", "fill", "fill_file"]
