"""Unobserved operands (NaN) and the first sample of a vehicle: what decides, and what P reads."""

import numpy as np
import pytest

from stlkit.lang.compile import compile_formula
from stlkit.lang.registry import Trace
from stlkit.testing import scenario_of
from stlkit.traffic.monitor import check
from stlkit.traffic.rulefiles import load_rules

nan, inf = np.nan, np.inf


def rho(text, a, b):
    return compile_formula(text, 1.0)({"a": np.array(a, float), "b": np.array(b, float)})


@pytest.mark.parametrize("text, a, b, expected", [
    # a conjunction is violated by a violated operand, whatever the unobserved one is ...
    ("a > 0 & b > 0", [-2, 3, nan, nan], [nan, nan, -1, nan], [-2, nan, -1, nan]),
    # ... a disjunction is kept by a kept one, and an implication by a false antecedent
    ("a > 0 | b > 0", [2, -3, nan, 0], [nan, nan, 1, nan], [2, nan, 1, 0]),
    ("a > 0 -> b > 0", [-2, 3, nan, nan], [nan, nan, 1, -1], [2, nan, 1, nan]),
    ("a > 0 <-> b > 0", [-2, 2, nan], [nan, nan, nan], [nan, nan, nan]),
])
def test_an_operand_that_decides_is_not_overridden_by_an_unobserved_one(text, a, b, expected):
    np.testing.assert_array_equal(rho(text, a, b), expected)


def test_previous_reads_nothing_before_the_first_observed_sample():
    # P(a > 0): +inf at t = 0 and where the previous sample is unobserved but this one is observed.
    np.testing.assert_array_equal(rho("P(a > 0)", [1, nan, 3, 4, nan], [0] * 5), [inf, 1, inf, 3, 4])


def test_a_vehicle_is_judged_at_its_first_sample():
    # x appears at t = 1: the weak P makes `p & P !p` the value of p there, not NaN.
    others = {"v": np.array([[nan, -1.0, -1.0]])}
    out = compile_formula("forall x: x.v > 0 & P(x.v <= 0)", 1.0)(Trace({"u": np.zeros(3)}, others))
    np.testing.assert_array_equal(out, [inf, -1.0, -1.0])


def test_r_g1_flags_a_vehicle_that_appears_too_close_at_its_first_frame():
    t = np.arange(30) * 0.1
    present = np.arange(30) >= 10
    sc = scenario_of({1: {"x": 20 * t, "y": 1.75, "vx": 20.0},  # 3 m behind 2 at 20 m/s: 8 m are safe
                      2: {"x": 20 * t + 7.5, "y": 1.75, "vx": 20.0, "present": present}}, 0.1)
    (v,) = check(sc, load_rules(), ego=[1], rule_names=["R_G1"])
    assert v.first_violation_frame == 10
    # max(-in_front_of, keeps_safe_distance_prec) = max(-3 m, 3 m - 8 m) / 200 m
    assert v.robustness == pytest.approx(max(-3, 3 - 20 * 0.4) / 200)
