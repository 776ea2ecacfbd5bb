"""The rule cost against the monitor: every candidate judged as `stlkit check` would judge the joined trajectory."""

from dataclasses import replace

import numpy as np
import pytest

from stlkit.planner.lattice import FrenetState, PlannerConfig, sample
from stlkit.planner.rules_cost import RuleCost, past_reach, rule_body
from stlkit.traffic.monitor import check
from stlkit.traffic.rulebook import rank_scores
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.world import Dense, Road, Scenario, Sign, Traffic

CFG = PlannerConfig(level=0)
DT, H = CFG.dt, CFG.steps
ROAD = Road((0.0, 3.75, 7.5, 11.25), 0.0, 2000.0, (Sign("no_overtaking", 1090.0),))
HIST = 40  # samples of ego history, more than R_G1 needs
EGO_ID = 99
RULES = load_rules()


def scene():
    """The ego at 25 m/s in the middle lane, its past at constant speed; four vehicles over [-HIST, H].

    Vehicle 1 cut in front of the ego 1.5 s ago (the O[0, t_c] of R_G1 forgives it), vehicle 2 is
    slow ahead in the right lane, vehicle 3 drives beside on the left, vehicle 4 enters late.
    """
    t = np.arange(-HIST, H + 1) * DT  # (T,) [s]
    T = len(t)
    ego = FrenetState(1000.0, 25.0, 0.0, ROAD.centres[1])
    share = np.clip((t + 2.5) / 2.0, 0.0, 1.0)
    cut = ROAD.centres[2] + (ROAD.centres[1] - ROAD.centres[2]) * (10 * share**3 - 15 * share**4 + 6 * share**5)
    x = np.vstack([1000.0 + 12.0 + 24.0 * t, 1000.0 + 30.0 + 18.0 * t, 1000.0 + 2.0 + 26.0 * t, 1000.0 + 40.0 + 20.0 * t])
    y = np.vstack([cut, np.full(T, ROAD.centres[0]), np.full(T, ROAD.centres[2]), np.full(T, ROAD.centres[1])])
    vy = np.vstack([np.gradient(cut, DT), np.zeros((3, T))])
    vx = np.gradient(x, DT, axis=1)
    present = np.ones((4, T), dtype=bool)
    present[3, : HIST + 8] = False
    nan = np.where(present, 1.0, np.nan)
    others = Dense(ids=np.arange(1, 5), t0=0, x=x * nan, y=y * nan, vx=vx * nan, vy=vy * nan, ax=0 * nan, ay=0 * nan,
                   heading=np.arctan2(vy, vx) * nan, length=np.array([4.5, 12.0, 4.8, 4.5]),
                   width=np.array([1.8, 2.5, 1.9, 1.8]), present=present)
    past = t[:HIST]
    history = {"x": ego.s + ego.s_d * past, "y": np.full(HIST, ego.d), "vx": np.full(HIST, ego.s_d),
               "vy": np.zeros(HIST), "heading": np.zeros(HIST)}
    return ego, history, others


def joined_scenario(history, others: Dense, c, b: int) -> Scenario:
    """The other vehicles and the ego driving its history and then candidate b, as one recording."""
    ego = {"x": c.x[b], "y": c.y[b], "vx": c.s_d[b], "vy": c.d_d[b], "heading": c.heading[b], "ax": c.s_dd[b],
           "ay": c.d_dd[b]}
    hist = {**history, "ax": np.zeros(HIST), "ay": np.zeros(HIST)}
    rows = {n: np.vstack([getattr(others, n), np.concatenate([hist[n], ego[n]])[None]])
            for n in ("x", "y", "vx", "vy", "ax", "ay", "heading")}
    present = np.vstack([others.present, np.ones((1, HIST + H + 1), dtype=bool)])
    traffic = Traffic.from_dense(DT, np.append(others.ids, EGO_ID), present, np.append(others.length, CFG.length),
                                 np.append(others.width, CFG.width), **rows)
    return Scenario(ROAD, traffic, {"format": "test"})


def columns_from(d: Dense, start: int) -> Dense:
    return replace(d, **{n: getattr(d, n)[:, start:] for n in ("x", "y", "vx", "vy", "ax", "ay", "heading", "present")})


@pytest.fixture(scope="module")
def fan():
    ego, history, others = scene()
    c = sample(ego, ROAD, CFG, desired_speed=30.0)
    return c, history, others


def test_rule_cost_equals_the_monitor_on_the_joined_trajectory(fan):
    c, history, others = fan
    cost = RuleCost.compile(DT, RULES, radius=None)  # every vehicle the monitor would see
    ev = cost.evaluate(c, history, others, ROAD)
    for b in np.linspace(0, len(c) - 1, 7).round().astype(int):  # a few candidates, one by one
        verdicts = check(joined_scenario(history, others, c, b), RULES, ego=[EGO_ID], rule_names=cost.names)
        for v in verdicts:
            horizon = v.trace[HIST + 1:]  # samples 1..H of the candidate
            np.testing.assert_allclose(ev.robustness[v.rule][b], horizon, atol=1e-12, err_msg=f"{v.rule}, candidate {b}")
            assert ev.violation[v.rule][b] == pytest.approx(max(0.0, -horizon.min()))
    assert any(ev.violation[r].max() > 0 for r in cost.names), "the scene should break some rule somewhere"


@pytest.mark.parametrize("kept", [HIST, 30, 5, 0])  # samples of history: all, what R_G1 needs, less, none
def test_one_state_of_the_history_per_cycle_gives_the_joined_trace_s_values(fan, kept):
    """Evaluating the history once for all chunks of candidates changes no value of any candidate."""
    c, history, others = fan
    short = {n: v[HIST - kept:] for n, v in history.items()} if kept else {}
    around = columns_from(others, HIST - kept)
    cost = RuleCost.compile(DT, RULES, radius=None)
    assert all(cost.shares.values())
    joined = cost.evaluate(c, short, around, ROAD)
    state = cost.history_state(c, short, around, ROAD)
    for chunk in (np.arange(0, len(c), 3), np.arange(1, len(c), 3), np.arange(2, len(c), 3)):
        part = cost.evaluate(c.take(chunk), short, around, ROAD, state=state)
        for n in cost.names:
            np.testing.assert_array_equal(part.robustness[n], joined.robustness[n][chunk], err_msg=n)
            np.testing.assert_array_equal(part.violation[n], joined.violation[n][chunk])
    assert (joined.violation["R_G1"] > 0).any() or kept == HIST


def test_cost_is_the_weighted_sum_and_scores_follow_the_rule_book(fan):
    c, history, others = fan
    cost = RuleCost.compile(DT, RULES, weights={"R_I6": 5.0})
    ev = cost.evaluate(c, history, others, ROAD)
    expected = sum(cost.weights[n] * ev.violation[n] for n in cost.names)
    np.testing.assert_allclose(ev.cost, expected)
    assert cost.weights["R_I6"] == 5.0
    book = RULES.rulebook()
    np.testing.assert_allclose(ev.scores, rank_scores(book, {n: -ev.violation[n] for n in book.rules}))
    assert [r for rank in book.ranks for r in rank] == ["R_G1", "R_I6", "R_I2"]


def test_leaving_out_far_vehicles_changes_no_violation(fan):
    c, history, others = fan
    far = replace(others, x=others.x + np.array([0.0, 400.0, -300.0, 0.0])[:, None])  # two of them far away
    near = RuleCost.compile(DT, RULES)
    assert list(near.nearby(c, far)) == [0, 3]
    every = replace(near, radius=None)
    a, b = near.evaluate(c, history, far, ROAD), every.evaluate(c, history, far, ROAD)
    for n in near.names:
        np.testing.assert_array_equal(a.violation[n], b.violation[n])


def test_history_is_trimmed_to_what_the_past_operators_reach(fan):
    c, history, others = fan
    assert past_reach(rule_body(RULES, "R_G1"), RULES, DT) == 31  # O[0, 3 s] and one P
    assert past_reach(rule_body(RULES, "R_I6"), RULES, DT) == 0
    cost = RuleCost.compile(DT, RULES)
    assert cost.history_needed() == 30
    full = cost.evaluate(c, history, others, ROAD)
    k = cost.history_needed()
    short = cost.evaluate(c, {n: v[-k:] for n, v in history.items()}, columns_from(others, HIST - k), ROAD)
    for n in cost.names:
        np.testing.assert_array_equal(full.robustness[n], short.robustness[n])
    # Without its history the ego forgets that vehicle 1 cut in 1.5 s ago and blames itself for the gap.
    blind = cost.evaluate(c, {}, columns_from(others, HIST), ROAD)
    assert (blind.violation["R_G1"] > full.violation["R_G1"]).any()


def test_the_ego_s_rotated_box_matters_only_where_it_turns(fan):
    c, history, others = fan
    rotated = RuleCost.compile(DT, RULES, names=["R_I6"]).evaluate(c, history, others, ROAD)
    aligned = RuleCost.compile(DT, RULES, names=["R_I6"], rotated=False).evaluate(c, history, others, ROAD)
    straight = np.abs(c.heading[:, 1:]).max(axis=1) < 1e-12  # (B,) lane keeping
    assert straight.any() and (~straight).any()
    rho, flat = rotated.robustness["R_I6"], aligned.robustness["R_I6"]
    np.testing.assert_array_equal(rho[straight], flat[straight])
    assert (rho[~straight] != flat[~straight]).any()


def test_mean_aggregate_prefers_ending_a_violation_sooner(fan):
    c, history, others = fan
    worst = RuleCost.compile(DT, RULES, names=["R_I6"]).evaluate(c, history, others, ROAD)
    mean = RuleCost.compile(DT, RULES, names=["R_I6"], aggregate="mean").evaluate(c, history, others, ROAD)
    rho = worst.robustness["R_I6"]
    np.testing.assert_allclose(mean.violation["R_I6"], np.maximum(0.0, -rho).mean(axis=1))
    assert (mean.violation["R_I6"] <= worst.violation["R_I6"] + 1e-12).all()
    with pytest.raises(ValueError, match="aggregate"):
        RuleCost.compile(DT, RULES, aggregate="sum")
