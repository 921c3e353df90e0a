"""Why the policy chose what it chose: the record of one decision.

:meth:`ReMoBotPolicy.explain` returns an :class:`Explanation` of the latest
decision. The policy keeps only a few small arrays per decision and builds the
dataclasses when someone asks, so explanations cost nothing when unread.

Steps are the dataset's 0-based ``steps`` (ReMoBot.md's j is ``step + 1``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass
from typing import Any

from remobot_ros.primitives import Primitive


@dataclass(frozen=True, kw_only=True)
class Candidate:
    """One member of G, the K states nearest to the current frame.

    Attributes:
        rank: position in G (0 = nearest; ties by lower row).
        episode: the demonstration's episode id.
        step: 0-based step of the state within its episode.
        row: global row of the state in the dataset.
        action: the expert's primitive id at that state (what choosing it executes).
        cosine_distance: 1 - cosine similarity to the current frame.
        w: trajectory distance W (OT or DTW) to the robot's history; None when not
            computed (no trajectory filter, state-only, or skipped because a
            certified lower bound showed it could not enter A).
        score: action-consistency score; None when not computed (not in A, or
            no action score / state-only).
        in_a: whether the candidate is in A, the L kept by the trajectory filter
            (without the filter A is all of G; state-only has no A).
        winner: whether this candidate's action was executed.
    """

    rank: int
    episode: int
    step: int
    row: int
    action: int
    cosine_distance: float
    w: float | None
    score: int | None
    in_a: bool
    winner: bool

    @property
    def action_name(self) -> str:
        return Primitive(self.action).wire_name


@dataclass(frozen=True, kw_only=True)
class Explanation:
    """One decision of :class:`~remobot_ros.retrieval.ReMoBotPolicy`.

    Attributes:
        t: 1-based decision time (history length including the current frame).
        episode, step, row: the winning demonstration state.
        action: the primitive id executed; ``action_name`` its wire name.
        variant: the policy settings in words, e.g. ``"ot k=10 l=5"``.
        candidates: G in rank order.
    """

    t: int
    episode: int
    step: int
    row: int
    action: int
    action_name: str
    variant: str
    candidates: tuple[Candidate, ...]

    @property
    def winner(self) -> Candidate:
        """The candidate whose action was executed."""
        return next(c for c in self.candidates if c.winner)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (candidates as a list of dicts, with action names)."""
        out = asdict(self)
        out["candidates"] = [{**asdict(c), "action_name": c.action_name} for c in self.candidates]
        return out

    def format(self) -> str:
        """A plain-text table for logs and terminals."""
        lines = [
            f"t={self.t} [{self.variant}] -> {self.action_name} "
            f"(episode {self.episode}, step {self.step}, row {self.row})",
            f"{'rank':>4} {'episode':>8} {'step':>5} {'row':>7} {'cos_dist':>10} "
            f"{'W':>10} {'score':>5}  A  action",
        ]
        for c in self.candidates:
            w = "-" if c.w is None or math.isnan(c.w) else f"{c.w:.4f}"
            score = "-" if c.score is None else str(c.score)
            mark = "*" if c.in_a else " "
            win = "  <- chosen" if c.winner else ""
            lines.append(
                f"{c.rank:>4} {c.episode:>8} {c.step:>5} {c.row:>7} {c.cosine_distance:>10.6f} "
                f"{w:>10} {score:>5}  {mark}  {c.action_name}{win}"
            )
        return "\n".join(lines)
