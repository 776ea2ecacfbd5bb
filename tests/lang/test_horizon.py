"""How far a formula looks back and ahead, in samples of dt = 0.1 s, counted by hand."""

import math

import pytest

from stlkit.lang.horizon import future_reach, past_reach, shares_history
from stlkit.lang.parser import parse_formula
from stlkit.lang.registry import Registry
from stlkit.lang.semantics import Names

NAMES = Names(Registry())


@pytest.mark.parametrize("formula, past, future", [
    ("a > 0", 0, 0),
    ("O[0, 3](a > 0) & P(a > 0)", 30, 0),  # the longer of the two
    ("H[0.5, 1](P(a > 0))", 11, 0),  # windows and steps add up
    ("G[0, 2](H[0, 1](a > 0))", 10, 20),  # a future window keeps the past reach of its operand from t
    ("G[0.5, 2](H[0, 1](a > 0))", 5, 20),  # ... moved back by its near end
    ("F[1, 2](P(P(a > 0)))", 0, 20),  # two steps back lie inside the window's 10 samples ahead
    ("(a > 0) S[0, 1] X(b > 0)", 10, 1),
    ("(a > 0) U[0.3, 1] O[0, 0.5](b > 0)", 2, 10),
    ("X(O[0, 1](a > 0))", 9, 1),
    ("O(a > 0)", math.inf, 0),
    ("F(a > 0)", 0, math.inf),
])
def test_reach_by_hand(formula, past, future):
    f = parse_formula(formula)
    assert past_reach(f, 0.1, NAMES) == past and future_reach(f, 0.1, NAMES) == future


@pytest.mark.parametrize("formula, shares", [
    ("O[0, 3](a > 0) & P(a > 0)", True), ("G[0, 1](H[0, 1](a > 0))", True),
    ("O[0, 1](F[0, 1](a > 0))", False), ("P(X(a > 0))", False), ("(a > 0) S[0, 1] X(b > 0)", False),
])
def test_a_history_is_shared_where_no_past_operator_looks_ahead(formula, shares):
    assert shares_history(parse_formula(formula), 0.1, NAMES) is shares
