"""Dynamic time warping, the trajectory metric of the paper's ``dtw`` ablation.

Definition used here (ReMoBot.md leaves the DTW form open): the symmetric
DTW of Sakoe and Chiba (1978) with the Euclidean ground cost C[p, q] between
robot state p and expert state q, normalised by t + j:

    g[1, 1] = 2 C[1, 1]
    g[p, q] = min(g[p-1, q] + C[p, q], g[p-1, q-1] + 2 C[p, q], g[p, q-1] + C[p, q])
    DTW = g[t, j] / (t + j)

Every warping path's weights add up to t + j, so the value is a weighted mean
of ground costs along the best path and candidates with different prefix
lengths j compare on one scale, as the OT cost (a mean) does. Unnormalised DTW
would favour short prefixes simply for having fewer terms.

g[p, ·] depends only on p[1..p] and the expert prefix, so one table row per
robot step serves every prefix length j of an episode; the policy extends an
episode's table by one row per decision (:func:`next_row`).
"""

from __future__ import annotations

import numpy as np


def next_row(previous: np.ndarray | None, cost_row: np.ndarray) -> np.ndarray:
    """The next row of the accumulated-cost table g.

    Args:
        previous: (m,) float64 row g[p-1, :], or None for the first robot step.
        cost_row: (m,) float64 ground costs C[p, :].

    Returns:
        (m,) float64 row g[p, :].
    """
    c = cost_row.tolist()
    m = len(c)
    out = [0.0] * m
    if previous is None:
        acc = 2.0 * c[0]
        out[0] = acc
        for q in range(1, m):
            acc = acc + c[q]
            out[q] = acc
    else:
        prev = previous.tolist()
        left = prev[0] + c[0]
        out[0] = left
        for q in range(1, m):
            cq = c[q]
            left = min(prev[q] + cq, prev[q - 1] + 2.0 * cq, left + cq)
            out[q] = left
    return np.array(out, dtype=np.float64)


def dtw_table(cost: np.ndarray) -> np.ndarray:
    """The whole (t, m) accumulated-cost table for a (t, m) cost matrix."""
    rows: list[np.ndarray] = []
    for p in range(cost.shape[0]):
        rows.append(next_row(rows[-1] if rows else None, np.asarray(cost[p], dtype=np.float64)))
    return np.stack(rows)


def dtw_distance(cost: np.ndarray) -> float:
    """Normalised symmetric DTW (module doc) for a (t, j) ground-cost matrix."""
    t, j = cost.shape
    return float(dtw_table(cost)[t - 1, j - 1] / (t + j))
