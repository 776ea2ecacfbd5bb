"""Cost terms, the lexicographic rule-book selection and the fallback."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlkit.planner import collision, feasibility
from stlkit.planner.collision import Obstacles
from stlkit.planner.cost import (
    Acceleration,
    CallableTerm,
    GoalProgress,
    Heading,
    Jerk,
    LaneCentreOffset,
    SpeedDeviation,
    evaluate,
    select,
    standard_terms,
    value_term,
)
from stlkit.planner.lattice import FrenetState, PlannerConfig, sample
from stlkit.traffic.world import Road
from tests.examples import examples

ROAD = Road((0.0, 3.75, 7.5, 11.25), 0.0, 1000.0)
CFG = PlannerConfig(level=1)
STATE = FrenetState(100.0, 25.0, 0.0, ROAD.centres[1])


def integral(values, dt):
    return np.array([np.trapezoid(row, dx=dt) for row in values])


def test_standard_terms_match_their_definitions():
    c = sample(STATE, ROAD, CFG)
    dt = CFG.dt
    np.testing.assert_allclose(Acceleration()(c), integral(c.s_dd**2 + c.d_dd**2, dt))
    np.testing.assert_allclose(Jerk()(c), integral(c.s_ddd**2 + c.d_ddd**2, dt))
    np.testing.assert_allclose(SpeedDeviation(30.0)(c), integral((c.v - 30.0) ** 2, dt))
    np.testing.assert_allclose(Heading()(c), integral(c.heading**2, dt))
    nearest = np.array([min((d - ROAD.centres) ** 2) for d in c.d[:, -1]])
    np.testing.assert_allclose(LaneCentreOffset(ROAD.centres)(c), nearest)
    np.testing.assert_allclose(GoalProgress(150.0)(c), np.maximum(150.0 - c.s[:, -1], 0.0))


def test_lane_keeping_at_the_desired_speed_costs_nothing():
    c = sample(STATE, ROAD, CFG)
    keep = np.flatnonzero((c.target_speed == 25.0) & (c.target_d == ROAD.centres[1]))
    parts = evaluate(c, standard_terms(ROAD, desired_speed=25.0))
    assert all(np.allclose(v[keep], 0.0) for v in parts.values())


def test_breakdown_is_weighted_and_sums_to_the_total():
    c = sample(STATE, ROAD, CFG)
    terms = standard_terms(ROAD, 28.0, goal=300.0, weights={"jerk": 0.5}) + [value_term(lambda c: c.s[:, -1], 2.0)]
    ok = np.ones(len(c), dtype=bool)
    sel = select(c, terms, ok, ~ok, ROAD, CFG)
    np.testing.assert_allclose(sel.breakdown["jerk"], 0.5 * Jerk()(c))
    np.testing.assert_allclose(sel.breakdown["value"], -2.0 * c.s[:, -1])
    np.testing.assert_allclose(sel.total, sum(sel.breakdown.values()))
    assert sel.index == int(np.argmin(sel.total))
    assert sel.cost == {name: v[sel.index] for name, v in sel.breakdown.items()}
    np.testing.assert_array_equal(sel.trajectory.d[0], c.d[sel.index])


def test_term_errors():
    c = sample(STATE, ROAD, CFG)
    with pytest.raises(ValueError, match="shape"):
        evaluate(c, [CallableTerm("bad", 1.0, lambda c: np.zeros(3))])
    with pytest.raises(ValueError, match="unique"):
        evaluate(c, [Jerk(), Jerk()])
    with pytest.raises(ValueError, match="unknown"):
        standard_terms(ROAD, 25.0, weights={"comfort": 1.0})


masks = st.integers(0, 2**32 - 1)


def with_costs(cost):
    """32 candidates whose `target_speed` field carries the given cost, read back by the term `by_label`."""
    c = sample(STATE, ROAD, PlannerConfig(level=0)).take(np.arange(len(cost)))
    return replace(c, target_speed=np.asarray(cost, dtype=float))


by_label = CallableTerm("c", 1.0, lambda c: c.target_speed)


@given(masks, masks, st.integers(0, 3), st.integers(0, 2**16))
def test_selection_is_valid_and_lexicographically_least(feasible_bits, free_bits, K, seed):
    rng = np.random.default_rng(seed)
    cost = rng.integers(0, 4, 32).astype(float)  # many ties, so tie-breaking is exercised
    c = with_costs(cost)
    feasible = (feasible_bits >> np.arange(32)) & 1 == 1
    colliding = (free_bits >> np.arange(32)) & 1 == 0
    violations = rng.integers(0, 3, (32, K)) * 0.25
    sel = select(c, [by_label], feasible, colliding, ROAD, CFG, violations=violations if K else None)
    valid = feasible & ~colliding
    if not valid.any():
        assert sel.fallback and sel.index == -1
        return
    assert not sel.fallback and valid[sel.index]
    keys = [tuple(violations[b]) + (cost[b],) for b in np.flatnonzero(valid)]
    assert tuple(violations[sel.index]) + (cost[sel.index],) == min(keys)


def test_rule_violations_outrank_cost_within_tolerance():
    c = with_costs([3.0, 2.0, 1.0, 0.0])  # cheapest is the last
    ok, no = np.ones(4, bool), np.zeros(4, bool)
    assert select(c, [by_label], ok, no, ROAD, CFG).index == 3
    violations = np.array([[0.0, 0.3], [0.0, 0.1], [0.0, 0.1 + 1e-9], [0.2, 0.0]])
    assert select(c, [by_label], ok, no, ROAD, CFG, violations=violations).index == 2  # 1 and 2 tie on rank 2
    assert select(c, [by_label], ok, no, ROAD, CFG, violations=violations, tolerance=0.0).index == 1
    with pytest.raises(ValueError, match="shape"):
        select(c, [by_label], ok, no, ROAD, CFG, violations=np.zeros((3, 1)))


def test_violations_may_be_computed_for_the_valid_candidates_only():
    c = with_costs([3.0, 2.0, 1.0, 0.0])
    table = {3.0: [0.0], 2.0: [0.0], 1.0: [0.5], 0.0: [0.0]}  # by the cost label, for whichever rows are asked
    seen = []

    def rules(sub):
        seen.append(len(sub))
        return np.array([table[v] for v in sub.target_speed])

    colliding = np.array([False, False, False, True])
    assert select(c, [by_label], np.ones(4, bool), colliding, ROAD, CFG, violations=rules).index == 1
    assert seen == [3]


def test_fallback_when_everything_collides():
    c = sample(STATE, ROAD, CFG)
    wall = Obstacles.constant_velocity([108.0], [ROAD.centres[1]], [0.0], [0.0], [10.0], [11.25], CFG.times)
    hit = collision.check(c, wall, CFG)
    assert hit.colliding.all()
    sel = select(c, standard_terms(ROAD, 25.0), feasibility.check(c, ROAD, CFG).feasible, hit.colliding, ROAD, CFG)
    assert sel.fallback and sel.index == -1 and not sel.valid.any()
    assert np.isinf(sel.total).all()
    assert len(sel.trajectory) == 1 and set(sel.cost) == {"acceleration", "jerk", "speed", "lane_offset", "heading"}
    np.testing.assert_allclose(sel.trajectory.s_dd[0, 0], -CFG.fallback_deceleration)
    np.testing.assert_allclose(sel.trajectory.d[0, -1], ROAD.centres[1])


scenes = st.fixed_dictionaries({
    "v": st.floats(5, 35), "d": st.sampled_from(list(ROAD.centres)), "seed": st.integers(0, 2**16),
    "n": st.integers(1, 12),
})


@settings(max_examples=examples(40))
@given(scenes)
def test_planner_never_picks_an_infeasible_or_colliding_candidate(scene):
    rng = np.random.default_rng(scene["seed"])
    state = FrenetState(0.0, scene["v"], 0.0, scene["d"])
    c = sample(state, ROAD, CFG)
    n = scene["n"]
    others = Obstacles.constant_velocity(rng.uniform(-40, 80, n), rng.choice(ROAD.centres, n), rng.uniform(0, 35, n),
                                         np.zeros(n), rng.uniform(4, 18, n), np.full(n, 2.0), CFG.times)
    feasible = feasibility.check(c, ROAD, CFG).feasible
    colliding = collision.check(c, others, CFG, margin=0.3).colliding
    sel = select(c, standard_terms(ROAD, 30.0, goal=500.0), feasible, colliding, ROAD, CFG)
    if sel.fallback:
        assert not (feasible & ~colliding).any()
    else:
        assert feasible[sel.index] and not colliding[sel.index]
        assert sel.total[sel.index] == np.min(sel.total)
