"""The best-continuation target: hand values, a reference that judges every candidate on its own, the goal."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlkit.learning.backup import BOOTSTRAP, backed_up, best_continuation, sample_rewards
from stlkit.planner.plan import rulebook_baseline
from stlkit.planner.rules_cost import RuleCost
from stlkit.planner.sim import EnvConfig, ReplayEnv
from stlkit.planner.truck_and_sign import truck_and_sign
from tests.examples import examples

GAMMA = 0.99


def test_sample_rewards_pay_only_a_violation():
    rho = np.array([[0.5, 0.0, -0.0001, -0.3, -2.0]])
    np.testing.assert_array_equal(sample_rewards(rho, "boolean"), [[0, 0, -1, -1, -1]])
    np.testing.assert_allclose(sample_rewards(rho, "violation"), [[0, 0, -0.001, -3.0, -10.0]])
    with pytest.raises(ValueError, match="boolean or violation"):
        sample_rewards(rho, "robustness")


@settings(max_examples=examples(60), deadline=None)
@given(st.integers(1, 4), st.integers(1, 6), st.data())
def test_backed_up_is_the_discounted_sum_then_the_bootstrap(B, K, data):
    floats = st.floats(-5, 5, allow_nan=False)
    rewards = np.array(data.draw(st.lists(st.lists(floats, min_size=K, max_size=K), min_size=B, max_size=B)))
    ends = data.draw(st.lists(st.integers(1, K + 1), min_size=B, max_size=B))  # first sample no longer alive
    alive = np.arange(1, K + 1)[None] < np.array(ends)[:, None]
    values = np.array(data.draw(st.lists(floats, min_size=B, max_size=B)))
    out = backed_up(rewards, alive, values, alive[:, -1], GAMMA)
    for b in range(B):  # the sum written out, sample by sample
        total, discount = 0.0, 1.0
        for k in range(K):
            if not alive[b, k]:
                break
            total += discount * rewards[b, k]
            discount *= GAMMA
        else:
            total += discount * values[b]
        assert out[b] == pytest.approx(total, abs=1e-9)


def planning_instant(zone_ahead: float, cycles: int, horizon: float = 3.0):
    """The truck-and-sign scenario after `cycles` planning cycles of the rule-book planner: its plan and situation."""
    env = ReplayEnv([truck_and_sign(zone_ahead=zone_ahead)], rulebook_baseline(horizon), EnvConfig(rules=("R_I6",)))
    env.reset(seed=0)
    for _ in range(cycles):
        env.step(None)
    situation = env.situation()
    return env.planner.plan(situation), situation


def reference(plan, situation, rules: RuleCost, values, K: int = BOOTSTRAP) -> float:
    """The best of the valid candidates, each judged on its own by the monitor's path (`RuleCost.along`) over
    the executed history joined to it, with a loop over its samples."""
    best = -np.inf
    history = situation.history
    h = len(history["x"]) if history else 0
    for b in np.flatnonzero(plan.selection.valid):
        c = plan.candidates.take([b])
        ego = {n: np.concatenate([np.asarray(history.get(n, []), float), getattr(c, f)[0]])
               for n, f in (("x", "x"), ("y", "y"), ("vx", "s_d"), ("vy", "d_d"), ("heading", "heading"))}
        rho = rules.along(ego, situation.others, situation.road, h + 1)["R_I6"]  # samples 1..H
        total, discount, ended = 0.0, 1.0, False
        for k in range(K):
            total += discount * (-1.0 if rho[k] < 0 else 0.0)
            discount *= GAMMA
            if c.x[0, k + 1] >= situation.goal_x:
                ended = True
                break
        if not ended:
            total += discount * values(c)[0]
        best = max(best, total)
    return best


@pytest.fixture(scope="module")
def rules():
    return RuleCost.compile(0.1, names=("R_I6",))


def constant(v):
    return lambda c, situation: np.full(len(c), float(v))


def test_a_candidate_that_keeps_the_rule_backs_up_the_bootstrap(rules):
    # The zone far ahead: every candidate keeps R_I6 for 2 s, so the target is γ^20 times the best value.
    plan, situation = planning_instant(200.0, 0)
    assert best_continuation(plan, situation, rules, "R_I6", constant(-4.0), "boolean", GAMMA) == \
        pytest.approx(GAMMA ** 20 * -4.0)


@pytest.mark.parametrize("zone_ahead, cycles", [(30.0, 6), (60.0, 8), (60.0, 12)])
def test_the_target_is_the_best_candidate_judged_on_its_own(rules, zone_ahead, cycles):
    # Beside the truck at the zone: some or all candidates break R_I6 within 2 s.
    plan, situation = planning_instant(zone_ahead, cycles, horizon=2.0)
    values = lambda c: -0.3 * c.y[:, BOOTSTRAP]  # noqa: E731  a value that prefers the right lane, within [-100, 0]
    got = best_continuation(plan, situation, rules, "R_I6", lambda c, s: values(c), "boolean", GAMMA)
    assert got == pytest.approx(reference(plan, situation, rules, values), abs=1e-9)
    assert got < 0  # the ego is in the left lane in the zone: no candidate leaves it at once


def test_a_candidate_that_reaches_the_goal_is_not_bootstrapped(rules):
    plan, situation = planning_instant(200.0, 0)
    ends = plan.candidates.x[plan.selection.valid, BOOTSTRAP]  # [m] where the valid candidates are after 2 s
    near = replace(situation, goal_x=float(np.median(ends)))  # half of them reach this goal
    reach = plan.candidates.x[plan.selection.valid][:, 1:BOOTSTRAP + 1].max(axis=1) >= near.goal_x
    assert reach.any() and not reach.all()
    # V = -50 everywhere: only a candidate that ends the episode within 2 s escapes it.
    assert best_continuation(plan, near, rules, "R_I6", constant(-50.0), "boolean", GAMMA) == 0.0
    far = best_continuation(plan, situation, rules, "R_I6", constant(-50.0), "boolean", GAMMA)
    assert far == pytest.approx(GAMMA ** 20 * -50.0)


def test_the_bootstrap_is_kept_within_the_range_of_the_target(rules):
    # No violation-only return is above 0, nor below the worst reward paid forever: -1/(1-γ) = -100 steps.
    plan, situation = planning_instant(200.0, 0)
    for v, expected in ((7.0, 0.0), (-1e6, -100.0), (-30.0, -30.0)):
        got = best_continuation(plan, situation, rules, "R_I6", constant(v), "boolean", GAMMA)
        assert got == pytest.approx(GAMMA ** 20 * expected)
    got = best_continuation(plan, situation, rules, "R_I6", constant(-1e6), "violation", GAMMA)
    assert got == pytest.approx(GAMMA ** 20 * -1000.0)
