"""The baseline planner in the closed loop: valid choices, exact best-first rule costing, critics, and its blind spot."""

from dataclasses import replace

import numpy as np
import pytest

from stlkit.planner import collision, feasibility
from stlkit.planner.collision import Obstacles
from stlkit.planner.lattice import PlannerConfig
from stlkit.planner.plan import Planner, baseline
from stlkit.planner.rules_cost import RuleCost
from stlkit.planner.sim import EnvConfig, ReplayEnv, rollout
from stlkit.planner.truck_and_sign import truck_and_sign
from stlkit.traffic.generator import GeneratorConfig
from stlkit.traffic.rulebook import best, compare
from tests.recordings import generated


@pytest.fixture(scope="module")
def traffic():
    """A minute of dense generated traffic with slow trucks, both directions."""
    return generated(GeneratorConfig(duration=60.0, seed=5, density=20.0, slow_trucks=0.5), 1)


@pytest.fixture(scope="module")
def situations(traffic):
    """Situations met along two baseline episodes."""
    env = ReplayEnv(traffic, baseline(), EnvConfig(time_limit=12.0))
    found = []
    for seed in (1, 2):
        env.reset(seed=seed)
        done = False
        while not done:
            found.append(env.situation())
            done = any(env.step(None)[2:4])
    return found


def test_the_planner_never_picks_an_infeasible_or_colliding_candidate(traffic):
    env = ReplayEnv(traffic, baseline(), EnvConfig(time_limit=15.0))
    cfg = env.planner.config
    steps = 0
    for seed in range(3):
        env.reset(seed=seed)
        done = False
        while not done:  # the env driven with explicit actions: the plans' trajectories
            situation = env.situation()
            plan = env.planner.plan(situation)
            c = plan.candidates
            feasible = feasibility.check(c, situation.road, cfg).feasible
            colliding = collision.check(c, Obstacles.from_dense(situation.future()), cfg, margin=0.5).colliding
            if plan.selection.fallback:
                assert not (feasible & ~colliding).any()
            else:
                i = plan.selection.index
                assert feasible[i] and not colliding[i]
                np.testing.assert_array_equal(plan.trajectory.x, c.x[i:i + 1])
            _, _, terminated, truncated, info = env.step(plan.trajectory)
            assert not info["collision"]
            done = terminated or truncated
            steps += 1
    assert steps > 30


@pytest.mark.parametrize("rulebook_mode", [False, True])
def test_best_first_rule_costing_chooses_what_costing_every_candidate_chooses(situations, rulebook_mode):
    lazy = baseline(rulebook_mode=rulebook_mode)
    eager = replace(lazy, chunk=1 << 30)
    skipped = 0
    for s in situations:
        a, b = lazy.plan(s), eager.plan(s)
        assert a.selection.index == b.selection.index
        assert a.selection.total[a.selection.index] == pytest.approx(b.selection.total[b.selection.index])
        skipped += int(b.costed.sum() - a.costed.sum())
    assert skipped > 0  # the bound did save work


def test_rulebook_mode_picks_a_candidate_no_valid_one_beats(situations):
    planner = baseline(rulebook_mode=True)
    for s in situations[::3]:
        plan = planner.plan(s)
        if plan.selection.fallback:
            continue
        valid = np.flatnonzero(plan.selection.valid)
        scores = planner.rules.evaluate(plan.candidates.take(valid), s.history, s.others, s.road).scores
        chosen = plan.rules.scores[0]
        assert not (compare(scores, chosen, tol=1e-6) < 0).any()


def test_critics_are_value_terms_and_any_number_of_them_plug_in(situations):
    s = situations[0]
    seen = []

    def left(c, situation):  # V grows towards the left of the road
        seen.append(situation)
        return c.y[:, -1]

    def flat(c, situation):
        return np.zeros(len(c))

    plain = Planner(PlannerConfig()).plan(s)
    plan = Planner(PlannerConfig(), critics=[(left, 50.0), (flat, 1.0)]).plan(s)
    assert seen and seen[0] is s
    costed = plan.costed
    np.testing.assert_allclose(plan.selection.breakdown["value_0"][costed], -50.0 * plan.candidates.y[costed, -1])
    np.testing.assert_array_equal(plan.selection.breakdown["value_1"][costed], 0.0)
    assert plan.trajectory.y[0, -1] > plain.trajectory.y[0, -1]



def _stops(c, situation):
    """A critic that values a standstill: V falls with the speed at the candidate's end."""
    return -c.s_d[:, -1]


@pytest.mark.parametrize("rulebook_mode", [False, True])
def test_a_value_budget_bounds_what_the_critics_buy_by_the_other_terms(situations, rulebook_mode):
    """The choice with critics costs, by every term but theirs, at most the budget more than the
    choice without them; among those candidates the critics decide, and only those are valued;
    no budget: they decide alone."""
    budget, weight = 40.0, 1e4
    plain = baseline(rulebook_mode=rulebook_mode)
    unbounded = replace(plain, critics=[(_stops, weight)])
    bounded = replace(unbounded, value_budget=budget)
    slower = 0
    for s in situations[::4]:
        without, free, held = plain.plan(s), unbounded.plan(s), bounded.plan(s)
        if without.selection.fallback:
            continue
        valid, parts = held.selection.valid, held.selection.breakdown
        assert np.isfinite(parts["rules"][valid]).all()  # the budget needs every valid candidate's rule cost
        other = sum(v for n, v in parts.items() if n != "value_0")  # (B,) the cost without the critic
        ref = without.selection.index
        assert other[ref] == pytest.approx(without.selection.total[ref])
        if rulebook_mode:  # the rule book still comes first
            assert (held.rules.scores[0] <= without.rules.scores[0] + 1e-6).all()
        within = valid & (other <= other[ref] + budget)
        assert within[held.selection.index]
        # The critic is asked about the candidates within the budget, and about no other.
        np.testing.assert_array_equal(held.costed, within)
        np.testing.assert_array_equal(np.isfinite(parts["value_0"]), within)
        np.testing.assert_allclose(parts["value_0"][within], -weight * _stops(held.candidates, s)[within])
        speed = held.candidates.s_d[:, -1]
        assert speed[held.selection.index] == pytest.approx(speed[within].min()) or rulebook_mode
        assert free.trajectory.s_d[0, -1] <= held.trajectory.s_d[0, -1] + 1e-9
        slower += free.trajectory.s_d[0, -1] < held.trajectory.s_d[0, -1] - 1.0
    assert slower  # unbounded, the critic slowed the ego further than the budget lets it


def test_valuing_only_the_candidates_within_the_budget_chooses_as_valuing_every_one(situations):
    """The reference values every valid candidate, as the planner did before it valued only those
    within the budget, and applies the budget and the rule book to the totals by hand."""
    budget, weight = 40.0, 1e4
    for rulebook_mode in (False, True):
        held_planner = replace(baseline(rulebook_mode=rulebook_mode), critics=[(_stops, weight)], value_budget=budget)
        compared = 0
        for s in situations[::3]:
            held = held_planner.plan(s)
            if held.selection.fallback:
                continue
            idx = np.flatnonzero(held.selection.valid)  # (V,)
            pool = held.candidates.take(idx)
            rules = held_planner.rules.evaluate(pool, s.history, s.others, s.road)
            parts = held.selection.breakdown
            plain = sum(v[idx] for n, v in parts.items() if n not in ("value_0", "rules")) + rules.cost  # (V,)
            ranks = rules.scores if rulebook_mode else None
            without = best(ranks, plain, held_planner.tolerance)
            within = plain <= plain[without] + budget
            total = plain - weight * _stops(pool, s)  # every valid candidate valued
            pick = best(ranks, total, held_planner.tolerance, allowed=within)
            assert idx[pick] == held.selection.index
            compared += 1
        assert compared > 3


@pytest.mark.parametrize("budget", [-1.0, float("nan"), float("inf")])
def test_a_value_budget_is_a_finite_cost_of_0_or_more(budget):
    with pytest.raises(ValueError, match="value_budget must be a finite cost"):
        replace(baseline(), value_budget=budget)


def test_the_baseline_cannot_keep_R_I6_when_the_sign_comes_into_its_horizon_too_late():
    """The limitation a critic must remove: a 2 s horizon sees the no-overtaking zone only once
    the ego is beside the truck, too late to get back to the right lane, although falling back
    behind the truck at the start would have kept the rule."""
    truck = truck_and_sign()
    config = EnvConfig(time_limit=20.0)
    env = ReplayEnv(truck, baseline(), config)
    result = rollout(env, seed=0)
    assert result.termination == "goal"
    assert not any(info["collision"] or info["fallback"] for info in result.infos)
    rho = env.robustness["R_I6"]
    assert rho.min() < 0, "the baseline was expected to break R_I6"

    env.reset(seed=0)  # at the start the zone is out of sight: no candidate breaks R_I6
    only_r_i6 = Planner(PlannerConfig(), rules=RuleCost.compile(0.1, names=["R_I6"]), chunk=1 << 30)
    first = only_r_i6.plan(env.situation())
    assert first.costed.sum() == first.selection.valid.sum() > 0
    assert (first.selection.breakdown["rules"][first.costed] == 0).all()

    patient = ReplayEnv(truck, Planner(PlannerConfig(), desired_speed=15.0, rules=env.planner.rules), config)
    rollout(patient, seed=0)
    assert patient.robustness["R_I6"].min() >= 0  # keeping the rule was possible


def test_with_nothing_valid_the_planner_brakes_in_lane_and_says_so(situations):
    s = situations[0]
    f = s.others
    here = {n: np.vstack([getattr(f, n), np.full((1, f.x.shape[1]), v)])
            for n, v in (("x", s.state.s), ("y", s.state.d), ("vx", 0.0), ("vy", 0.0), ("ax", 0.0), ("ay", 0.0),
                         ("heading", 0.0))}
    blocked = replace(f, ids=np.append(f.ids, -1), length=np.append(f.length, 10.0), width=np.append(f.width, 2.0),
                      present=np.vstack([f.present, np.ones((1, f.x.shape[1]), dtype=bool)]), **here)
    plan = baseline().plan(replace(s, others=blocked))  # a standing car where the ego is now
    assert plan.selection.fallback and plan.selection.index == -1 and not plan.selection.valid.any()
    assert plan.trajectory.v[0, -1] < s.state.s_d and "rules" in plan.selection.cost and plan.rules is not None
