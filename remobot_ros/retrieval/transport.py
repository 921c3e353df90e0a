"""Exact optimal transport between two uniform empirical distributions.

ReMoBot.md step 3 compares the robot's history p[1..t] with an expert prefix
s[e,1..j] by the exact OT cost between the uniform distributions on the two
sets, with the Euclidean distance as ground cost (the Wasserstein-1 distance).
Given the (t, j) cost matrix C, that is the linear programme

    min sum_pq c_pq C_pq  s.t.  sum_q c_pq = 1/t,  sum_p c_pq = 1/j,  c >= 0.

It is solved exactly by POT's network simplex (``ot.lp.emd``; C++), imported
on first use: ``import ot`` imports torch when torch is installed, which takes
seconds, so :func:`load_solver` sets ``POT_BACKEND_DISABLE_PYTORCH=1`` first
unless the variable is already set (POT then needs ~1 s instead of 5-25 s
here). One-row or one-column problems have the closed form ``mean(C)``.

:func:`dual_lower_bound` gives a cheap certified lower bound of the cost from
two feasible dual solutions; the policy uses it to skip solves whose result
could not enter its top-L set.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from typing import Any

import numpy as np

from remobot_ros.optional import require

#: POT's environment switch that keeps ``import ot`` from importing torch.
POT_DISABLE_TORCH = "POT_BACKEND_DISABLE_PYTORCH"
_MAX_ITER = 10_000_000

_Solver = Callable[[np.ndarray, np.ndarray], tuple[np.ndarray, float, np.ndarray]]
_solver: _Solver | None = None


def load_solver() -> _Solver:
    """Import POT (once) and return ``solve(cost, weights) -> (plan, value, u)``.

    ``cost`` (t, j) C-contiguous float64; rows carry mass 1/t, columns ``weights``;
    ``u`` (t,) are optimal dual potentials of the rows.
    Uses the compiled network simplex ``ot.lp.emd_wrap.emd_c`` directly (it skips
    ~0.1 ms of argument handling per call); if a POT version lacks it, falls back
    to the public ``ot.lp.emd``.

    Raises:
        MissingDependencyError: POT is not installed.
    """
    global _solver  # noqa: PLW0603 - one lazily imported solver per process
    if _solver is not None:
        return _solver
    if POT_DISABLE_TORCH not in os.environ:
        os.environ[POT_DISABLE_TORCH] = "1"
    ot: Any = require("ot", purpose="the exact optimal transport of ReMoBot's trajectory filter")
    emd_c = getattr(getattr(getattr(ot, "lp", None), "emd_wrap", None), "emd_c", None)

    if emd_c is not None:

        def solve(cost: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
            a = np.full(cost.shape[0], 1.0 / cost.shape[0])
            b = weights * (a.sum() / weights.sum())  # equal masses, as the C++ code wants
            plan, value, u, _v, code = emd_c(a, b, cost, _MAX_ITER, 1)
            if code != 1:  # 1 = optimal; anything else is a solver failure
                raise RuntimeError(
                    f"POT network simplex ended with result code {code}: "
                    f"{ot.lp.emd_wrap.check_result(code)}"
                )
            return plan, float(value), u

    else:  # pragma: no cover - only on POT versions without the private wrapper

        def solve(cost: np.ndarray, weights: np.ndarray) -> tuple[np.ndarray, float, np.ndarray]:
            a = np.full(cost.shape[0], 1.0 / cost.shape[0])
            plan, log = ot.lp.emd(a, weights, cost, numItermax=_MAX_ITER, log=True)
            return np.asarray(plan), float(log["cost"]), np.asarray(log["u"])

    _solver = solve
    return solve


def _checked(cost: np.ndarray, weights: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    cost = np.ascontiguousarray(cost, dtype=np.float64)
    if cost.ndim != 2 or cost.shape[0] == 0 or cost.shape[1] == 0:
        raise ValueError(f"cost must be a non-empty (t, j) matrix, got shape {cost.shape}")
    j = cost.shape[1]
    if weights is None:
        return cost, np.full(j, 1.0 / j)
    weights = np.asarray(weights, dtype=np.float64)
    if weights.shape != (j,) or (weights <= 0).any() or abs(weights.sum() - 1.0) > 1e-9:
        raise ValueError(f"weights must be ({j},) positive numbers summing to 1")
    return cost, weights


def transport_plan(cost: np.ndarray, weights: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Optimal plan and cost from the uniform distribution on t points to j points.

    Args:
        cost: (t, j) non-negative ground costs C[p, q].
        weights: (j,) masses of the j points (sum 1); None for uniform 1/j. The
            policy passes duplicate points merged, with their multiplicities as
            mass, so equal distributions give bit-equal results.

    Returns:
        ``(plan, value)``: plan (t, j) float64 with rows summing to 1/t and columns
        to ``weights``; value = sum(plan * cost), the exact optimum (up to rounding).
    """
    cost, weights = _checked(cost, weights)
    t, j = cost.shape
    if t == 1:
        return weights[None, :].copy(), float(cost[0] @ weights)
    if j == 1:
        return np.full((t, 1), 1.0 / t), float(cost[:, 0].mean())
    plan, value, _ = load_solver()(cost, weights)
    return plan, value


def transport_cost(cost: np.ndarray, weights: np.ndarray | None = None) -> float:
    """The optimum of :func:`transport_plan` only (same arguments)."""
    cost, weights = _checked(cost, weights)
    if cost.shape[0] == 1:
        return float(cost[0] @ weights)
    return solve_uniform(cost, weights)[0]


def solve_uniform(cost: np.ndarray, weights: np.ndarray) -> tuple[float, np.ndarray | None]:
    """The policy's fast path: ``(W, u)`` without argument checks.

    Args:
        cost: (t, j) C-contiguous float64 ground costs.
        weights: (j,) float64 column masses summing to 1.

    Returns:
        The optimum and (t,) optimal row potentials, or None for the closed forms
        of one-row and one-column problems.
    """
    if cost.shape[0] == 1:
        return float(cost[0] @ weights), None
    if cost.shape[1] == 1:
        return float(cost[:, 0].mean()), None
    _, value, u = load_solver()(cost, weights)
    return value, u


def euclidean_costs(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Pairwise Euclidean distances, computed pair by pair (no |x|^2+|y|^2-2xy).

    Each entry depends only on its two rows, so equal inputs give bit-equal costs
    and a point's distance to itself is exactly 0.

    Args:
        x: (t, D) and y: (j, D) real arrays.

    Returns:
        (t, j) float64.
    """
    from scipy.spatial.distance import cdist

    return cdist(np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64))


def wasserstein(x: np.ndarray, y: np.ndarray) -> float:
    """W1 between the uniform distributions on the rows of ``x`` (t, D) and ``y`` (j, D)."""
    return transport_cost(euclidean_costs(x, y))


def dual_lower_bound(cost: np.ndarray, weights: np.ndarray | None = None) -> float:
    """A lower bound of :func:`transport_cost` from two feasible dual solutions.

    Row reduction ``u_p = min_q C_pq`` then ``v_q = min_p (C_pq - u_p)`` satisfies
    ``u_p + v_q <= C_pq``, so by LP duality ``mean(u) + <weights, v> <= W``; the
    same with columns first gives a second bound; the larger is returned. Costs
    O(t j), far less than the simplex.

    Args:
        cost: (t, j) ground costs; weights: (j,) column masses or None (uniform).
    """
    j = cost.shape[1]
    if weights is None:
        weights = np.full(j, 1.0 / j)
    u = cost.min(axis=1)
    v = (cost - u[:, None]).min(axis=0)
    by_rows = float(u.mean() + v @ weights)
    v2 = cost.min(axis=0)
    u2 = (cost - v2[None, :]).min(axis=1)
    return max(by_rows, float(v2 @ weights + u2.mean()))


def warm_lower_bound(cost: np.ndarray, weights: np.ndarray, u0: np.ndarray | None) -> float:
    """A lower bound of the cost from row potentials of a related problem.

    Any ``u0`` works: ``v = min_p (C - u0)`` (columns) makes ``(u0, v)`` feasible
    and ``u = min_q (C - v)`` (rows) improves it, so ``mean(u) + <weights, v> <= W``
    by LP duality. Potentials of a nearby problem (the same episode at the
    previous robot step, or another candidate of this step) give a bound within
    a fraction of a percent of W, typically.

    Args:
        cost: (t, j) ground costs; weights: (j,) column masses.
        u0: (t0,) potentials with t0 <= t (the missing rows start at 0), or None
            for the plain row reduction.
    """
    t = cost.shape[0]
    if u0 is None:
        start = cost.min(axis=1)
    elif len(u0) < t:
        start = np.concatenate([u0, np.zeros(t - len(u0))])
    else:
        start = u0[:t]
    v = (cost - start[:, None]).min(axis=0)
    u = (cost - v[None, :]).min(axis=1)
    return float(u.mean() + v @ weights)
