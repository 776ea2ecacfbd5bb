"""The paired statistics, against hand computation and independent slow references."""

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stlkit.learning.stats import _z, binomial_tail, mcnemar, paired_difference, wilson


def test_mcnemar_by_hand():
    # b = 2, c = 5: 2 · P(X <= 2 | n = 7) = 2 · (1 + 7 + 21) / 128
    assert mcnemar(2, 5) == pytest.approx(2 * 29 / 128)
    assert mcnemar(5, 2) == mcnemar(2, 5)
    assert mcnemar(0, 0) == 1.0
    assert mcnemar(3, 3) == 1.0  # the two-sided p is capped at 1
    assert mcnemar(0, 6) == pytest.approx(2 / 64)  # 0.03125: six discordant pairs, all one way
    assert mcnemar(0, 5) == pytest.approx(2 / 32)  # 0.0625: five are not enough at 5 %


@given(st.integers(0, 40), st.integers(0, 40))
def test_mcnemar_against_a_two_sided_binomial_by_summing_the_extremes(b, c):
    n = b + c
    probability = [math.comb(n, i) / 2**n for i in range(n + 1)]
    observed = probability[b]
    slow = sum(p for p in probability if p <= observed * (1 + 1e-12))  # as extreme or more
    assert mcnemar(b, c) == pytest.approx(min(1.0, slow), rel=1e-9, abs=1e-15)


def test_binomial_tail_edges():
    assert binomial_tail(-1, 5) == 0.0
    assert binomial_tail(5, 5) == 1.0
    assert binomial_tail(0, 3) == pytest.approx(1 / 8)


def test_wilson_by_hand():
    assert _z(0.95) == pytest.approx(1.959963984540054, abs=1e-12)
    lo, hi = wilson(0, 20)
    assert lo == 0.0 and hi == pytest.approx(0.16113, abs=1e-5)  # z² / (n + z²)
    lo, hi = wilson(10, 20)
    assert lo == pytest.approx(0.29929, abs=1e-5) and hi == pytest.approx(0.70071, abs=1e-5)
    lo, hi = wilson(20, 20)
    assert hi == 1.0 and lo == pytest.approx(1 - 0.16113, abs=1e-5)
    assert all(math.isnan(v) for v in wilson(0, 0))


@given(st.integers(1, 500).flatmap(lambda n: st.tuples(st.integers(0, n), st.just(n))))
def test_wilson_holds_the_share_and_solves_the_score_equation(kn):
    k, n = kn
    lo, hi = wilson(k, n)
    p, z = k / n, _z(0.95)
    assert 0.0 <= lo <= p <= hi <= 1.0
    for bound in (lo, hi):  # an inner bound solves (p − q)² = z² q (1 − q) / n
        if 0.0 < bound < 1.0:
            assert (p - bound) ** 2 == pytest.approx(z * z * bound * (1 - bound) / n, rel=1e-6, abs=1e-12)


def test_paired_difference_of_identical_outcomes_is_zero():
    x = np.array([1, 0, 1, 1, 0], float)
    r = paired_difference(x, x)
    assert r["difference"] == 0.0 and r["ci"] == (0.0, 0.0)


def test_paired_difference_keeps_each_stratum_whole():
    # stratum 0 differs by +1 everywhere, stratum 1 by 0: every resample's mean is exactly 0.5
    a = np.array([1, 1, 0, 0], float)
    b = np.array([0, 0, 0, 0], float)
    r = paired_difference(a, b, strata=np.array([0, 0, 1, 1]), rng=np.random.default_rng(1))
    assert r["difference"] == 0.5 and r["ci"] == (0.5, 0.5)
    unstratified = paired_difference(a, b, rng=np.random.default_rng(1))
    assert unstratified["ci"][0] < 0.5 < unstratified["ci"][1]


def test_paired_difference_refuses_unpaired_outcomes():
    with pytest.raises(ValueError, match="paired outcomes"):
        paired_difference(np.zeros(3), np.zeros(4))
