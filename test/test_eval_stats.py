"""Fisher's exact test against an independent hypergeometric computation."""

from __future__ import annotations

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from remobot_ros.errors import ConfigError
from remobot_ros.eval.stats import fisher_p, similar, wilson_interval


def fisher_reference(a: int, n1: int, c: int, n2: int) -> float:
    """Two-sided p: the total probability of tables no more likely than the observed one."""
    successes = a + c
    total = n1 + n2

    def prob(x: int) -> float:
        return math.comb(n1, x) * math.comb(n2, successes - x) / math.comb(total, successes)

    observed = prob(a)
    lo, hi = max(0, successes - n2), min(n1, successes)
    return min(1.0, sum(prob(x) for x in range(lo, hi + 1) if prob(x) <= observed * (1 + 1e-7)))


def test_fisher_known_tables():
    # Fisher's tea tasting: 3 of 4 right on both sides; p = 34/70
    assert fisher_p(3, 4, 1, 4) == pytest.approx(34 / 70)
    # the paper's simulation table: BAKU 38/40 is "not significantly different" from 36/40,
    # BC 5/40 is
    assert similar(38, 40, 36, 40)
    assert not similar(5, 40, 36, 40)
    assert fisher_p(40, 40, 40, 40) == pytest.approx(1.0)


@settings(max_examples=80, deadline=None)
@given(
    n1=st.integers(1, 40),
    n2=st.integers(1, 40),
    fa=st.floats(0, 1),
    fc=st.floats(0, 1),
)
def test_fisher_matches_reference(n1, n2, fa, fc):
    a, c = round(fa * n1), round(fc * n2)
    assert fisher_p(a, n1, c, n2) == pytest.approx(fisher_reference(a, n1, c, n2), rel=1e-6)
    assert fisher_p(a, n1, c, n2) == pytest.approx(fisher_p(c, n2, a, n1), rel=1e-9)


def test_wilson_interval_properties():
    for s, n in [(0, 10), (3, 10), (36, 40), (40, 40)]:
        lo, hi = wilson_interval(s, n)
        assert 0.0 <= lo <= s / n <= hi <= 1.0
        mirror = wilson_interval(n - s, n)
        assert lo == pytest.approx(1 - mirror[1])
        assert hi == pytest.approx(1 - mirror[0])
    # narrower with more trials at the same rate
    assert wilson_interval(30, 40)[1] - wilson_interval(30, 40)[0] < (
        wilson_interval(3, 4)[1] - wilson_interval(3, 4)[0]
    )


def test_bad_counts_are_refused():
    with pytest.raises(ConfigError, match="successes"):
        fisher_p(5, 4, 1, 4)
    with pytest.raises(ConfigError, match="total"):
        wilson_interval(0, 0)
