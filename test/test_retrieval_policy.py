"""ReMoBotPolicy against a brute-force reading of shared/ReMoBot.md.

The reference below is written from the spec only, in plain loops: cosine
distances one row at a time, the optimal transport as a linear programme
(HiGHS) or, where the problem is small enough, as the equivalent assignment
problem on replicated points (scipy's linear_sum_assignment), DTW as a
double loop, and the action score as the sum in the spec.

Genuine ties come from exact duplicates (copied episodes and rows, rows
scaled by 2): the reference gives equal inputs equal values, then breaks ties
by the spec's order. Values of different inputs that agree to ~1e-9 (a
"near tie") could be ordered either way by rounding; such decisions are
counted, skipped, and must stay rare.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import numpy as np
import pytest
import scipy.sparse as sp
from scipy.optimize import linear_sum_assignment, linprog

from remobot_ros.errors import ConfigError, DatasetError, PolicyError
from remobot_ros.primitives import NUM_PRIMITIVES, Primitive
from remobot_ros.retrieval import (
    VARIANTS,
    PolicyConfig,
    ReMoBotPolicy,
    RetrievalDataset,
)

NEAR = 1e-9  # relative gap under which two values of different inputs count as a near tie


# --------------------------------------------------------------------------- reference


def ref_ot(cost: np.ndarray) -> float:
    """Exact OT between uniform distributions, for a (t, j) cost matrix."""
    t, j = cost.shape
    units = math.lcm(t, j)
    if units <= 240:
        # with masses in units of 1/lcm, the optimal plan is integral: an assignment
        # between t points copied lcm/t times and j points copied lcm/j times
        big = cost[np.ix_(np.repeat(np.arange(t), units // t), np.repeat(np.arange(j), units // j))]
        r, c = linear_sum_assignment(big)
        return float(big[r, c].sum() / units)
    rows = sp.kron(sp.eye(t), np.ones((1, j)))
    cols = sp.kron(np.ones((1, t)), sp.eye(j))
    res = linprog(
        cost.ravel(),
        A_eq=sp.vstack([rows, cols]).tocsr(),
        b_eq=np.concatenate([np.full(t, 1 / t), np.full(j, 1 / j)]),
        bounds=(0, None),
        method="highs",
    )
    assert res.status == 0, res.message
    return float(res.fun)


def ref_dtw(cost: np.ndarray) -> float:
    """Symmetric (Sakoe-Chiba) DTW normalised by t + j, as remobot_ros documents it."""
    t, j = cost.shape
    g = [[math.inf] * j for _ in range(t)]
    for p in range(t):
        for q in range(j):
            c = float(cost[p, q])
            if p == 0 and q == 0:
                g[p][q] = 2 * c
                continue
            options = []
            if p > 0:
                options.append(g[p - 1][q] + c)
            if q > 0:
                options.append(g[p][q - 1] + c)
            if p > 0 and q > 0:
                options.append(g[p - 1][q - 1] + 2 * c)
            g[p][q] = min(options)
    return g[t - 1][j - 1] / (t + j)


def near_tie(values: list[float], keys: list[bytes]) -> bool:
    """True when two values from different inputs agree to NEAR (relative)."""
    for a in range(len(values)):
        for b in range(a + 1, len(values)):
            if keys[a] == keys[b]:
                continue
            scale = max(abs(values[a]), abs(values[b]), 1e-300)
            if abs(values[a] - values[b]) <= NEAR * scale:
                return True
    return False


def distribution_key(points: np.ndarray) -> bytes:
    """Equal for two point lists exactly when their uniform distributions are equal."""
    counts = Counter(p.tobytes() for p in points)
    g = math.gcd(*counts.values())
    return repr(sorted((k, c // g) for k, c in counts.items())).encode()


@dataclass
class RefDecision:
    g_rows: list[int]
    cos: list[float]
    w: dict[int, float] = field(default_factory=dict)  # G index -> W
    a: list[int] = field(default_factory=list)  # G indices
    scores: dict[int, int] = field(default_factory=dict)
    winner_row: int = -1
    ambiguous: bool = False


def reference_decide(
    feats: np.ndarray,
    acts: np.ndarray,
    eps: np.ndarray,
    history: np.ndarray,
    executed: list[int],
    *,
    k: int,
    l: int,  # noqa: E741
    metric: str = "ot",
    trajectory_filter: bool = True,
    action_score: bool = True,
    state_only: bool = False,
) -> RefDecision:
    """ReMoBot.md, literally. history: (t, D) float32 p[1..t]; executed: b[1..t-1]."""
    n = feats.shape[0]
    t = history.shape[0]
    p = history[-1].astype(np.float64)
    # step 1: cosine distance per row; rows of equal direction get equal values
    by_direction: dict[bytes, float] = {}
    cos, dir_keys = [], []
    for r in range(n):
        s = feats[r].astype(np.float64)
        key = (s / np.linalg.norm(s)).tobytes()
        if key not in by_direction:
            by_direction[key] = 1.0 - float(np.dot(p, s)) / (np.linalg.norm(p) * np.linalg.norm(s))
        cos.append(by_direction[key])
        dir_keys.append(key)
    order = sorted(range(n), key=lambda r: (cos[r], r))
    g_rows = order[:k]
    out = RefDecision(g_rows=g_rows, cos=[cos[r] for r in g_rows])
    edge = order[: k + 1]
    out.ambiguous |= near_tie([cos[r] for r in edge], [dir_keys[r] for r in edge])
    if state_only:
        out.winner_row = g_rows[0]
        return out

    # step 2: (e, j) of each member and its prefix (rows of an episode are contiguous)
    def prefix(r: int) -> list[int]:
        return [q for q in range(r + 1) if eps[q] == eps[r]]

    prefixes = [prefix(r) for r in g_rows]

    # step 3: W for every member; equal prefixes get equal values
    if trajectory_filter:
        by_prefix: dict[bytes, float] = {}
        keys = []
        for i, rows in enumerate(prefixes):
            key = distribution_key(feats[rows]) if metric == "ot" else feats[rows].tobytes()
            keys.append(key)
            if key not in by_prefix:
                expert = feats[rows].astype(np.float64)
                cost = np.zeros((t, len(rows)))
                for a_ in range(t):  # one robot state against every expert state
                    cost[a_] = np.linalg.norm(history[a_].astype(np.float64) - expert, axis=1)
                by_prefix[key] = ref_ot(cost) if metric == "ot" else ref_dtw(cost)
            out.w[i] = by_prefix[key]
        out.a = sorted(range(len(g_rows)), key=lambda i: (out.w[i], i))[:l]
        out.ambiguous |= near_tie([out.w[i] for i in out.w], keys)
    else:
        out.a = list(range(len(g_rows)))

    # step 4: action score, ties to A's order
    if not action_score:
        out.winner_row = g_rows[out.a[0]]
        return out
    best, winner = -1, out.a[0]
    for i in out.a:
        rows = prefixes[i]
        j = len(rows)  # 1-based step of the member
        score = 0
        for kk in range(1, t):  # k = 1..t-1
            idx = j - t + kk  # 1-based index into the episode
            if idx >= 1 and acts[rows[idx - 1]] == executed[kk - 1]:
                score += 1
        out.scores[i] = score
        if score > best:
            best, winner = score, i
    out.winner_row = g_rows[winner]
    return out


# --------------------------------------------------------------------------- data


def make_dataset(rng: np.random.Generator, *, dim: int, episodes: int, max_len: int):
    """Random-walk demonstrations with imbalanced actions and exact duplicates.

    Returns (features (N, D) float32, actions (N,), episode ids (N,)).
    """
    feats, acts, eps = [], [], []
    weights = rng.dirichlet(np.full(NUM_PRIMITIVES, 0.3))  # a few actions dominate
    start = rng.normal(size=dim)
    for e in range(episodes):
        m = int(rng.integers(1, max_len + 1))
        roll = rng.random()
        if e > 0 and roll < 0.2:  # a copied episode (or a prefix of one), maybe other actions
            src = int(rng.integers(0, e))
            f = feats[src][: max(1, m)].copy()
            a = acts[src][: len(f)].copy()
            if rng.random() < 0.5:
                a = rng.choice(NUM_PRIMITIVES, size=len(f), p=weights)
        else:
            f = (start + np.cumsum(rng.normal(scale=0.3, size=(m, dim)), axis=0)).astype(np.float32)
            if roll < 0.35 and m > 2:  # the robot stood still: a repeated frame
                i = int(rng.integers(0, m - 1))
                f[i + 1] = f[i]
            if roll > 0.9:  # a state scaled by 2: same direction, same cosine distance
                i = int(rng.integers(0, m))
                f[i] = f[i] * 2
            a = rng.choice(NUM_PRIMITIVES, size=m, p=weights)
            # runs of repeated actions, as primitives usually come
            for i in range(1, m):
                if rng.random() < 0.5:
                    a[i] = a[i - 1]
        feats.append(f)
        acts.append(np.asarray(a))
        eps.append(np.full(len(f), 100 + 7 * e))  # ids need not be 0..E-1
    return (
        np.concatenate(feats).astype(np.float32),
        np.concatenate(acts).astype(np.int64),
        np.concatenate(eps),
    )


def robot_features(rng: np.random.Generator, feats: np.ndarray, eps: np.ndarray, steps: int):
    """(steps, D) float32 frames: a demonstration followed at some speed, with noise,
    sometimes landing exactly on a dataset state (exact cosine ties with duplicates)."""
    src = eps[int(rng.integers(0, len(eps)))]
    rows = np.flatnonzero(eps == src)
    speed = rng.uniform(0.5, 1.5)
    noise = rng.uniform(0.0, 0.5)
    out = np.empty((steps, feats.shape[1]), dtype=np.float32)
    for i in range(steps):
        r = rows[min(int(i * speed), len(rows) - 1)]
        if rng.random() < 0.15:
            out[i] = feats[r]
        elif rng.random() < 0.05:
            out[i] = feats[int(rng.integers(0, len(feats)))]
        else:
            out[i] = feats[r] + rng.normal(scale=noise + 1e-3, size=feats.shape[1])
    return out


# Scenario: (seed, D, episodes, max episode length, robot steps, rollouts, k, l)
SCENARIOS = [
    (1, 384, 8, 30, 60, 2, 10, 5),
    (2, 64, 12, 20, 40, 3, 10, 5),
    (3, 8, 10, 12, 30, 3, 10, 5),
    (4, 3, 15, 10, 25, 3, 10, 5),
    (5, 2, 6, 8, 20, 3, 5, 3),
    (6, 16, 1, 4, 12, 2, 10, 5),  # fewer states than K
    (7, 384, 20, 45, 50, 1, 10, 5),  # paper-sized
    (8, 32, 25, 6, 20, 4, 5, 3),
    (9, 128, 5, 25, 60, 2, 3, 1),
]


def run_against_reference(scenario, **variant):
    """Roll the policy out and compare every decision. Returns (compared, ambiguous)."""
    seed, dim, n_eps, max_len, steps, rollouts, k, l = scenario  # noqa: E741
    rng = np.random.default_rng(seed)
    feats, acts, eps = make_dataset(rng, dim=dim, episodes=n_eps, max_len=max_len)
    ds = RetrievalDataset.from_arrays(feats, acts, eps)
    policy = ReMoBotPolicy(ds, k=k, l=l, **variant)
    compared = ambiguous = 0
    for _ in range(rollouts):
        frames = robot_features(rng, feats, eps, steps)
        policy.reset()
        for t in range(1, steps + 1):
            executed = list(policy.executed_actions)
            action = policy.act(frames[t - 1])
            ref = reference_decide(feats, acts, eps, frames[:t], executed, k=k, l=l, **variant)
            if ref.ambiguous:
                ambiguous += 1
                continue
            compared += 1
            got = policy.explain()
            where = f"scenario {scenario} t={t} variant {variant}"
            assert got.t == t == policy.history_length
            assert [c.row for c in got.candidates] == ref.g_rows, where
            np.testing.assert_allclose(
                [c.cosine_distance for c in got.candidates],
                ref.cos,
                rtol=0,
                atol=1e-9,
                err_msg=where,
            )
            assert got.row == ref.winner_row, where
            assert action == int(acts[ref.winner_row]) == got.action, where
            assert [c.in_a for c in got.candidates] == [
                i in set(ref.a) and not variant.get("state_only", False)
                for i in range(len(ref.g_rows))
            ], where
            for i, c in enumerate(got.candidates):
                if c.w is not None:
                    assert c.w == pytest.approx(ref.w[i], rel=1e-7, abs=1e-9), where
                elif ref.w:  # skipped by the lower bound: it must be outside A
                    assert i not in ref.a, where
                if c.score is not None:
                    assert c.score == ref.scores[i], where
            # a member of A always has its W, and a scored member is in A
            assert all(c.w is not None for c in got.candidates if c.in_a and ref.w), where
    return compared, ambiguous


def test_policy_matches_reference_on_random_decisions():
    compared = ambiguous = 0
    for scenario in SCENARIOS:
        c, a = run_against_reference(scenario)
        compared += c
        ambiguous += a
    assert compared >= 500
    assert ambiguous <= 0.02 * (compared + ambiguous)


@pytest.mark.parametrize("name", sorted(set(VARIANTS) - {"remobot"}))
def test_ablation_variants_match_reference(name):
    compared = ambiguous = 0
    for scenario in SCENARIOS[1:6]:
        c, a = run_against_reference(scenario, **VARIANTS[name])
        compared += c
        ambiguous += a
    assert compared >= 100
    assert ambiguous <= 0.02 * (compared + ambiguous)


# --------------------------------------------------------------------------- behaviour


@pytest.fixture
def tiny():
    rng = np.random.default_rng(0)
    feats, acts, eps = make_dataset(rng, dim=6, episodes=4, max_len=8)
    return RetrievalDataset.from_arrays(feats, acts, eps, encoder_id="toy")


def test_exact_duplicate_ties_go_to_lower_row():
    # two identical episodes with different actions: the earlier rows must win every tie
    f = np.random.default_rng(3).normal(size=(5, 4)).astype(np.float32)
    ds = RetrievalDataset.from_arrays(
        np.concatenate([f, f]),
        [0] * 5 + [1] * 5,
        [0] * 5 + [1] * 5,
    )
    for variant in VARIANTS.values():
        policy = ReMoBotPolicy(ds, k=4, l=2, **variant)
        for i in range(5):
            assert policy.act(f[i]) == 0
            x = policy.explain()
            assert x.episode == 0
            assert [c.row for c in x.candidates[:2]] == [i, i + 5]


def test_action_score_breaks_visual_ambiguity():
    # two demos share frames f1, f2; only the second started with a grasp (from frame g)
    rng = np.random.default_rng(4)
    f = rng.normal(size=(4, 5)).astype(np.float32)  # f0, f1, f2, g
    grasp, fwd, rel = Primitive.GRASP, Primitive.BODY_FORWARD, Primitive.RELEASE
    ds = RetrievalDataset.from_arrays(
        f[[0, 1, 2, 3, 1, 2]], [fwd, fwd, fwd, grasp, rel, rel], [0, 0, 0, 1, 1, 1]
    )
    expected = {  # variant -> action at f1 after grasping at g
        "remobot": rel,  # W prefers episode 1 (its prefix {g, f1} is the history)
        "no_traj": rel,  # the score alone: b = [grasp] matches episode 1
        "no_traj_no_action": fwd,  # G's first: row 1 (the tie goes to the lower row)
        "state_only": fwd,
    }
    kwargs = {**VARIANTS, "no_traj_no_action": {"trajectory_filter": False, "action_score": False}}
    for name, want in expected.items():
        policy = ReMoBotPolicy(ds, k=2, l=1, **kwargs[name])
        assert policy.act(f[3]) == grasp, name
        assert policy.act(f[1]) == want, name
        x = policy.explain()
        assert [c.row for c in x.candidates] == [1, 4], name
        assert [c.score for c in x.candidates] == (
            [0, 1] if name == "no_traj" else [None, None]
        ) or name == "remobot", name


def test_explain_and_history(tiny):
    policy = ReMoBotPolicy(tiny, k=6, l=3)
    with pytest.raises(PolicyError, match="act"):
        policy.explain()
    f = tiny.features
    for i in range(4):
        policy.act(f[i] + 0.01)
    assert policy.history_length == 4
    x = policy.explain()
    assert x.t == 4
    assert len(x.candidates) == 6
    assert sum(c.in_a for c in x.candidates) == 3
    assert sum(c.winner for c in x.candidates) == 1
    assert x.winner.in_a
    assert x.winner.row == x.row
    assert x.action_name == Primitive(x.action).wire_name
    d = x.to_dict()
    import json

    assert json.loads(json.dumps(d))["candidates"][0]["rank"] == 0
    text = x.format()
    assert "<- chosen" in text
    assert x.action_name in text
    assert "t=4" in text
    policy.reset()
    assert policy.history_length == 0
    with pytest.raises(PolicyError):
        policy.explain()


def test_feature_errors(tiny):
    policy = ReMoBotPolicy(tiny, k=3, l=2)
    with pytest.raises(DatasetError, match=r"got 5, expected \(6,\)"):
        policy.act(np.ones(5))
    with pytest.raises(DatasetError, match="shape"):
        policy.act(np.ones((1, 6)))
    bad = np.ones(6)
    bad[2] = np.nan
    with pytest.raises(DatasetError, match="index 2"):
        policy.act(bad)
    with pytest.raises(DatasetError, match="all zeros"):
        policy.act(np.zeros(6))
    with pytest.raises(DatasetError, match="real numbers"):
        policy.act(np.array(["a"] * 6))
    assert policy.history_length == 0  # rejected frames leave no trace
    policy.act(tiny.features[0])
    assert policy.history_length == 1


def test_config_validation_and_variants(tiny):
    with pytest.raises(ConfigError, match="k must be an integer >= 1"):
        PolicyConfig(k=0)
    with pytest.raises(ConfigError, match="l must be <= k"):
        PolicyConfig(k=3, l=4)
    with pytest.raises(ConfigError, match="metric"):
        PolicyConfig(metric="cosine")
    with pytest.raises(ConfigError, match="true or false"):
        PolicyConfig(state_only="yes")
    assert set(VARIANTS) == {"remobot", "dtw", "no_traj", "no_action", "state_only"}
    for name, kwargs in VARIANTS.items():
        cfg = PolicyConfig(k=4, l=2, **kwargs)
        policy = ReMoBotPolicy.from_config(tiny, cfg)
        assert policy.config == cfg, name
    with pytest.raises(DatasetError, match="RetrievalDataset"):
        ReMoBotPolicy(tiny.features)  # type: ignore[arg-type]


def test_long_histories_grow_buffers(tiny):
    # past the initial buffer sizes (64 rows), with the episode caches kept
    rng = np.random.default_rng(5)
    policy = ReMoBotPolicy(tiny, k=4, l=2)
    reference = ReMoBotPolicy(tiny, k=4, l=2)
    frames = tiny.features[rng.integers(0, tiny.num_states, size=150)]
    frames = frames + rng.normal(scale=0.05, size=frames.shape)
    for i, f in enumerate(frames):
        a = policy.act(f)
        if i % 50 == 49:  # a fresh policy replaying the same history must agree
            reference.reset()
            for g in frames[: i + 1]:
                b = reference.act(g)
            assert a == b
            assert policy.explain().to_dict() == reference.explain().to_dict()
    assert policy.history_length == 150


def test_policy_config_makes_flags_and_parameters():
    import argparse

    from remobot_ros.config import add_arguments, from_mapping, from_namespace, to_dict

    parser = argparse.ArgumentParser()
    add_arguments(parser, PolicyConfig)
    cfg = from_namespace(PolicyConfig, parser.parse_args(["--k", "5", "--no-action-score"]))
    assert cfg == PolicyConfig(k=5, action_score=False)
    assert "trajectory distance" in parser.format_help()
    assert from_mapping(PolicyConfig, to_dict(cfg)) == cfg
    with pytest.raises(ConfigError, match="unknown PolicyConfig field"):
        from_mapping(PolicyConfig, {"K": 3})
