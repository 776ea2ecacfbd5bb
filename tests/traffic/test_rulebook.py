"""The rule-book order: lexicographic over ranks of violation scores, a total preorder."""

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from stlkit.lang.program import RuleBook
from stlkit.traffic.rulebook import best, compare, rank_scores, violation
from stlkit.traffic.rulefiles import load_rules

scores = st.lists(st.sampled_from([0.0, 0.1, 0.25, 1.0]), min_size=3, max_size=3).map(np.array)


@given(scores)
def test_reflexive(a):
    assert compare(a, a) == 0


@given(scores, scores, scores)
def test_transitive(a, b, c):
    if compare(a, b) <= 0 and compare(b, c) <= 0:
        assert compare(a, c) <= 0


@given(scores, scores)
def test_agrees_with_lexicographic_order_and_is_antisymmetric(a, b):
    ta, tb = tuple(map(float, a)), tuple(map(float, b))
    expected = int(ta > tb) - int(ta < tb)
    assert compare(a, b) == expected == -compare(b, a)


@given(st.lists(scores, min_size=1, max_size=12), st.data())
def test_best_is_a_lexicographic_minimum_with_cost_as_tie_break(rows, data):
    s = np.array(rows)
    cost = np.array(data.draw(st.lists(st.integers(0, 3), min_size=len(rows), max_size=len(rows))), float)
    i = best(s, cost)
    key = min((tuple(r), c) for r, c in zip(rows, cost))
    assert (tuple(s[i]), cost[i]) == key


def test_batched_compare():
    a = np.array([[0, 1, 0], [0, 0, 0], [1, 0, 0]], float)
    b = np.array([[0, 0, 5], [0, 0, 0], [0.5, 9, 9]], float)
    np.testing.assert_array_equal(compare(a, b), [1, 0, 1])


def test_rank_scores_aggregate_equal_rules():
    book = RuleBook("b", (("A",), ("B", "C")))
    rho = {"A": np.array([0.2, -0.1]), "B": np.array([-0.3, 0.5]), "C": np.array([-0.2, -0.4])}
    np.testing.assert_allclose(rank_scores(book, rho), [[0.0, 0.5], [0.1, 0.4]])
    np.testing.assert_allclose(violation([-1, 0, 2]), [1, 0, 0])
    with pytest.raises(KeyError):
        rank_scores(book, {"A": np.zeros(2)})


def test_builtin_rule_book():
    assert load_rules().rulebook("interstate").ranks == (("R_G1",), ("R_I6",), ("R_I2",))
