"""Exact OT and DTW of the trajectory filter: properties on small seeded inputs."""

from __future__ import annotations

import itertools
import math
import os
import subprocess
import sys

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linprog

from remobot_ros.retrieval import content, dtw, transport


def lp_value(cost: np.ndarray, weights: np.ndarray) -> float:
    """The transport LP (rows 1/t, columns ``weights``) solved by HiGHS."""
    t, j = cost.shape
    rows = sp.kron(sp.eye(t), np.ones((1, j)))
    cols = sp.kron(np.ones((1, t)), sp.eye(j))
    res = linprog(
        cost.ravel(),
        A_eq=sp.vstack([rows, cols]).tocsr(),
        b_eq=np.concatenate([np.full(t, 1 / t), weights]),
        bounds=(0, None),
        method="highs",
    )
    assert res.status == 0
    return float(res.fun)


def random_sets(rng: np.random.Generator):
    t, j, d = (int(x) for x in rng.integers(1, [13, 13, 9]))
    return rng.normal(size=(t, d)), rng.normal(size=(j, d)) * rng.uniform(0.2, 3)


def test_plan_marginals_sign_and_value_match_the_lp():
    rng = np.random.default_rng(0)
    for _ in range(120):
        x, y = random_sets(rng)
        cost = transport.euclidean_costs(x, y)
        t, j = cost.shape
        masses = None
        if rng.random() < 0.5:
            masses = rng.integers(1, 4, size=j) / 1.0
            masses /= masses.sum()
        plan, value = transport.transport_plan(cost, masses)
        want_cols = np.full(j, 1 / j) if masses is None else masses
        assert plan.shape == (t, j)
        assert (plan >= 0).all()
        np.testing.assert_allclose(plan.sum(axis=1), 1 / t, atol=1e-12)
        np.testing.assert_allclose(plan.sum(axis=0), want_cols, atol=1e-12)
        assert value == pytest.approx(float((plan * cost).sum()), rel=1e-12)
        assert value == pytest.approx(lp_value(cost, want_cols), rel=1e-9, abs=1e-12)
        assert transport.transport_cost(cost, masses) == value


def test_a_set_against_itself_costs_zero_and_distinct_sets_do_not():
    rng = np.random.default_rng(1)
    for _ in range(40):
        x, y = random_sets(rng)
        assert transport.wasserstein(x, x) <= 1e-12
        assert transport.wasserstein(x[rng.permutation(len(x))], x) <= 1e-12
        if not np.array_equal(x, y):
            assert transport.wasserstein(x, y) > 0


def test_symmetry_and_triangle_inequality():
    rng = np.random.default_rng(2)
    for _ in range(60):
        d = int(rng.integers(1, 6))
        x, y, z = (rng.normal(size=(int(rng.integers(1, 9)), d)) for _ in range(3))
        wxy, wyx = transport.wasserstein(x, y), transport.wasserstein(y, x)
        assert wxy == pytest.approx(wyx, rel=1e-12)
        assert transport.wasserstein(x, z) <= wxy + transport.wasserstein(y, z) + 1e-12


def test_equal_sizes_is_an_assignment():
    # with t == j the optimum is the mean cost of the best matching
    rng = np.random.default_rng(3)
    for n in range(1, 7):
        x, y = rng.normal(size=(n, 3)), rng.normal(size=(n, 3))
        cost = transport.euclidean_costs(x, y)
        best = min(
            sum(cost[i, p[i]] for i in range(n)) / n for p in itertools.permutations(range(n))
        )
        assert transport.wasserstein(x, y) == pytest.approx(best, rel=1e-12)


def test_merged_duplicates_give_the_same_cost():
    rng = np.random.default_rng(4)
    for _ in range(30):
        x, y = random_sets(rng)
        reps = rng.integers(1, 4, size=len(y))
        expanded = np.repeat(y, reps, axis=0)
        full = transport.wasserstein(x, expanded)
        merged = transport.transport_cost(transport.euclidean_costs(x, y), reps / reps.sum())
        assert merged == pytest.approx(full, rel=1e-12, abs=1e-14)


def test_dual_lower_bound_is_below_the_cost():
    rng = np.random.default_rng(5)
    for _ in range(80):
        x, y = random_sets(rng)
        cost = transport.euclidean_costs(x, y)
        bound = transport.dual_lower_bound(cost)
        assert 0 <= bound <= transport.transport_cost(cost) * (1 + 1e-12)
    # and is exact when one side is a single point
    x = rng.normal(size=(5, 3))
    cost = transport.euclidean_costs(x, x[:1])
    assert transport.dual_lower_bound(cost) == pytest.approx(transport.transport_cost(cost))


def test_warm_lower_bound_holds_for_any_start_and_is_tight_at_the_optimum():
    rng = np.random.default_rng(10)
    for _ in range(60):
        x, y = random_sets(rng)
        cost = transport.euclidean_costs(x, y)
        masses = rng.integers(1, 4, size=len(y)) / 1.0
        masses /= masses.sum()
        w, u = transport.solve_uniform(np.ascontiguousarray(cost), masses)
        for start in (None, rng.normal(size=len(x)), rng.normal(size=max(1, len(x) - 2))):
            assert transport.warm_lower_bound(cost, masses, start) <= w * (1 + 1e-12) + 1e-12
        if u is not None:  # the optimal potentials give the optimum back
            assert transport.warm_lower_bound(cost, masses, u) == pytest.approx(w, rel=1e-9)
            # and those of the problem with one robot state fewer bound it from below
            if len(x) > 2:
                _, u_prev = transport.solve_uniform(np.ascontiguousarray(cost[:-1]), masses)
                bound = transport.warm_lower_bound(cost, masses, u_prev)
                assert bound <= w * (1 + 1e-12)


def test_euclidean_costs_are_pairwise_and_exact_on_equal_points():
    rng = np.random.default_rng(6)
    x = rng.normal(size=(4, 7)).astype(np.float32)
    cost = transport.euclidean_costs(x, np.concatenate([x, x]))
    assert (np.diag(cost[:, :4]) == 0).all()
    np.testing.assert_array_equal(cost[:, :4], cost[:, 4:])
    for i, k in itertools.product(range(4), range(4)):
        want = math.dist(x[i].astype(float), x[k].astype(float))
        assert cost[i, k] == pytest.approx(want, rel=1e-12)


def test_bad_cost_shapes_are_rejected():
    with pytest.raises(ValueError, match="non-empty"):
        transport.transport_cost(np.zeros((0, 3)))
    with pytest.raises(ValueError, match="weights"):
        transport.transport_cost(np.ones((2, 3)), np.array([0.5, 0.5]))


# --------------------------------------------------------------------------- DTW


def dtw_by_paths(cost: np.ndarray) -> float:
    """Normalised symmetric DTW by enumerating every warping path (tiny inputs only)."""
    t, j = cost.shape
    best = math.inf

    def walk(p: int, q: int, acc: float) -> None:
        nonlocal best
        if (p, q) == (t - 1, j - 1):
            best = min(best, acc)
            return
        if p + 1 < t:
            walk(p + 1, q, acc + cost[p + 1, q])
        if q + 1 < j:
            walk(p, q + 1, acc + cost[p, q + 1])
        if p + 1 < t and q + 1 < j:
            walk(p + 1, q + 1, acc + 2 * cost[p + 1, q + 1])

    walk(0, 0, 2 * cost[0, 0])
    return best / (t + j)


def test_dtw_is_the_best_warping_path():
    rng = np.random.default_rng(7)
    for _ in range(60):
        t, j = (int(v) for v in rng.integers(1, 6, size=2))
        cost = transport.euclidean_costs(rng.normal(size=(t, 2)), rng.normal(size=(j, 2)))
        assert dtw.dtw_distance(cost) == pytest.approx(dtw_by_paths(cost), rel=1e-12)


def test_dtw_rows_serve_every_prefix_and_self_distance_is_zero():
    rng = np.random.default_rng(8)
    x, y = rng.normal(size=(6, 3)), rng.normal(size=(9, 3))
    cost = transport.euclidean_costs(x, y)
    table = dtw.dtw_table(cost)
    for t in range(1, 7):
        for j in range(1, 10):
            assert table[t - 1, j - 1] / (t + j) == dtw.dtw_distance(cost[:t, :j])
    assert dtw.dtw_distance(transport.euclidean_costs(x, x)) == 0.0


# --------------------------------------------------------------------------- imports


def test_importing_the_core_imports_neither_torch_nor_pot():
    code = (
        "import sys, remobot_ros.retrieval; "
        "bad = [m for m in ('torch', 'ot') if m in sys.modules]; "
        "assert not bad, bad"
    )
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120)


def test_an_ot_policy_loads_pot_without_torch():
    code = (
        "import sys, numpy as np\n"
        "from remobot_ros.retrieval import RetrievalDataset, ReMoBotPolicy\n"
        "ds = RetrievalDataset.from_arrays(np.eye(3, dtype=np.float32), [0, 1, 2], [0, 0, 1])\n"
        "p = ReMoBotPolicy(ds, k=3, l=2)\n"
        "p.act(np.ones(3)); p.act(np.ones(3))\n"
        "assert 'ot' in sys.modules\n"
        "assert 'torch' not in sys.modules, 'POT imported torch'\n"
    )
    env = {k: v for k, v in os.environ.items() if k != transport.POT_DISABLE_TORCH}
    subprocess.run([sys.executable, "-c", code], check=True, timeout=120, env=env)


# --------------------------------------------------------------------------- content numbers


def _check_numbers(rows: np.ndarray, numbers: np.ndarray) -> None:
    for a, b in itertools.combinations(range(len(rows)), 2):
        assert (numbers[a] == numbers[b]) == bool((rows[a] == rows[b]).all()), (a, b)


def test_content_numbers_are_equal_exactly_for_equal_rows():
    rng = np.random.default_rng(9)
    base = rng.integers(-2, 3, size=(12, 4)).astype(np.float32)  # small ints: many repeats
    rows = np.concatenate([base, base[::3], -np.zeros((2, 4), np.float32), np.zeros((1, 4))])
    rows = rows.astype(np.float32)
    _check_numbers(rows, content.content_numbers(rows))


def test_content_numbers_survive_hash_collisions(monkeypatch):
    # with every multiplier 1 the hash is the sum of the bit patterns: permuted rows collide
    monkeypatch.setattr(content, "_multipliers", lambda dim: np.ones(dim, dtype=np.uint64))
    rows = np.array([[1, 2, 3], [3, 2, 1], [2, 1, 3], [1, 2, 3], [3, 2, 1]], dtype=np.float32)
    numbers = content.content_numbers(rows)
    _check_numbers(rows, numbers)
    assert len(set(numbers.tolist())) == 3
