"""Foresight as a number: the AUC against all pairs and hand-worked cases, the episode bootstrap's
counts, the event's window on a hand-built episode, and (slow) one driven episode against the monitor."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlkit.learning.foresight import (
    Steps,
    auc,
    auc_from_counts,
    interval,
    label_window,
    measure_rules,
    paired_auc,
    table,
    tied_counts,
    within_table,
)
from tests.examples import examples

# --------------------------------------------------------------------------- the AUC


def auc_all_pairs(scores, labels):
    """The definition, pair by pair: a positive above a negative counts 1, a tie ½."""
    pos = [s for s, y in zip(scores, labels) if y]
    neg = [s for s, y in zip(scores, labels) if not y]
    if not pos or not neg:
        return math.nan
    wins = sum(1.0 if p > n else 0.5 if p == n else 0.0 for p in pos for n in neg)
    return wins / (len(pos) * len(neg))


# Scores from a few levels, so that ties are common.
samples = st.lists(st.tuples(st.integers(-3, 3).map(float) | st.floats(-1e3, 1e3), st.booleans()),
                   min_size=1, max_size=40)


@settings(max_examples=examples(200))
@given(samples)
def test_auc_equals_the_all_pairs_count(pairs):
    scores, labels = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
    want = auc_all_pairs(scores, labels)
    got = auc(scores, labels)
    if math.isnan(want):
        assert math.isnan(got)
    else:
        assert got == pytest.approx(want, abs=1e-12)


@settings(max_examples=examples(100))
@given(samples, st.lists(st.integers(0, 3), min_size=40, max_size=40), st.integers(0, 2**32 - 1))
def test_resample_counts_equal_repeating_the_episodes(pairs, episode_of, seed):
    """An episode drawn k times weighs k: the AUC of counts c is that of the episodes repeated c times."""
    scores, labels = np.array([p[0] for p in pairs]), np.array([p[1] for p in pairs])
    groups = np.array(episode_of[:len(pairs)])
    c = np.random.default_rng(seed).integers(0, 4, 4).astype(float)  # (E,) how often each episode is drawn
    P, N = tied_counts(scores, labels, groups, 4)
    got = auc_from_counts(c @ P, c @ N)
    rows = np.concatenate([np.tile(np.flatnonzero(groups == e), int(c[e])) for e in range(4)]).astype(int)
    want = auc_all_pairs(scores[rows], labels[rows])
    if math.isnan(want):
        assert math.isnan(got)
    else:
        assert got == pytest.approx(want, abs=1e-12)


def test_hand_worked_cases():
    y = np.array([False, False, True, True])
    assert auc(np.array([0.1, 0.2, 0.8, 0.9]), y) == 1.0  # every positive above every negative
    assert auc(np.array([0.9, 0.8, 0.2, 0.1]), y) == 0.0  # reversed
    assert auc(np.full(4, 7.0), y) == 0.5  # all tied
    # positives 2 and 3, negatives 1 and 3: 2>1 (1), 2<3 (0), 3>1 (1), 3=3 (½) -> 2.5 / 4
    assert auc(np.array([1.0, 3.0, 2.0, 3.0]), y) == 0.625
    assert math.isnan(auc(np.array([1.0, 2.0]), np.array([True, True])))  # no negatives
    with pytest.raises(ValueError):
        auc(np.array([np.nan, 1.0]), np.array([True, False]))


def test_paired_bootstrap_intervals_hold_the_estimate_and_the_difference_pairs():
    """Two episodes, each with a positive and a negative: the critic ranks them right, the baseline ties."""
    labels = np.array([True, False, True, False])
    groups = np.array([0, 0, 1, 1])
    scores = {"critic": np.array([2.0, 1.0, 4.0, 3.0]), "baseline": np.zeros(4)}
    out = paired_auc(scores, labels, groups, 2, np.random.default_rng(0), resamples=200)
    assert out["critic"]["auc"] == 0.75  # across episodes: 2 < 3, the rest right
    assert out["baseline"]["auc"] == 0.5
    assert out["difference"]["value"] == 0.25
    assert out["critic"]["within_episode"] == 1.0 and out["baseline"]["within_episode"] == 0.5
    # within one episode the critic is perfect: a resample of one episode twice gives 1, of both 0.75
    assert set(np.round(out["critic"]["ci"], 6)) <= {0.75, 1.0}
    assert out["baseline"]["ci"] == (0.5, 0.5)
    assert set(np.round(out["difference"]["ci"], 6)) <= {0.25, 0.5}
    assert out["undefined_resamples"] == 0


def test_interval_leaves_out_undefined_resamples():
    assert interval(np.array([np.nan, 0.2, 0.4, np.nan])) == pytest.approx((0.205, 0.395))
    assert all(math.isnan(v) for v in interval(np.array([np.nan])))


# --------------------------------------------------------------------------- the event


def test_label_window_on_a_hand_built_episode():
    """101 samples (10 s), the rule broken at samples 60..62 only; H = 20 samples, a 50-sample window.

    Instant i looks at samples i+21 .. i+70. It sees 60..62 when i+21 <= 62 and i+70 >= 60, i.e.
    i in [-10, 41]; it is kept when i+70 <= 100, i.e. i <= 30.
    """
    rho = np.full(101, 0.3)
    rho[60:63] = -0.01
    instants = np.arange(0, 101, 5)  # every planning instant, 0.5 s apart
    label, kept = label_window(rho, instants, horizon=20, window=50)
    assert instants[kept].tolist() == [0, 5, 10, 15, 20, 25, 30]  # the window of 35 would end at 105
    assert label[kept].all()  # all of them see sample 60
    rho2 = np.full(101, 0.3)
    rho2[20] = -0.5  # broken at sample 20 only: inside every kept instant's horizon, never in its window
    label2, _ = label_window(rho2, instants, horizon=20, window=50)
    assert not label2.any()
    first, last = np.full(101, 0.3), np.full(101, 0.3)
    first[21] = last[71] = -0.1  # the sample after t + H of instant 0, and the one after its t + H + 5 s
    assert label_window(first, np.array([0, 1]), 20, 50)[0].tolist() == [True, False]  # 21 = t + H of instant 1
    assert label_window(last, np.array([0, 1]), 20, 50)[0].tolist() == [False, True]  # 71 = t + H + 5 s of instant 1
    # instant 30 sees 51..100, the last sample of the episode; instant 31 would need sample 101
    _, kept = label_window(last, np.array([29, 30, 31]), horizon=20, window=50)
    assert kept.tolist() == [True, True, False]


def test_label_window_of_a_short_episode_keeps_nothing():
    label, kept = label_window(np.full(30, -1.0), np.array([0, 5]), horizon=20, window=50)
    assert not kept.any() and not label.any()


def test_measure_rules_pools_the_kept_instants_and_prints_a_row_per_rule():
    def steps(k, v, c, y):
        n = len(v)
        rules = ("R_G1", "R_I6", "R_I2")
        return Steps(f"e{k}", "held_out", "goal", 10.0, np.arange(n) * 5, {r: np.array(v, float) for r in rules},
                     {r: np.array(c, float) for r in rules}, {r: np.array(y, bool) for r in rules}, n + 4)

    eps = [steps(0, [5.0, 1.0], [0.0, 100.0], [False, True]), steps(1, [4.0, 0.0], [0.0, 0.0], [False, True]),
           steps(2, [], [], [])]  # the last has no kept instant and leaves the bootstrap
    out = measure_rules(eps, np.random.default_rng(1), resamples=100)
    e = out["R_I6"]
    assert (e["positives"], e["negatives"], e["episodes"], e["positive_episodes"]) == (2, 2, 2, 2)
    assert e["critic"]["auc"] == 1.0  # -V: the low values are the positives
    assert e["baseline"]["auc"] == 0.75  # one positive costed, one tied with both negatives
    assert e["critic_where_baseline_zero"] == {"instants": 3, "positives": 1, "auc": 1.0}
    assert e["target"] == {"critic_auc_at_least": 0.85, "met": True}
    assert e["clock"]["auc"] == 1.0 and e["clock"]["within_episode"] == 1.0  # both positives come later
    lines = table(out).splitlines()
    assert len(lines) == 4 and lines[2].startswith("R_I6") and "1.000" in lines[2] and "0.750" in lines[2]
    assert within_table(out).splitlines()[2].split() == ["R_I6", "1.000", "0.750", "1.000"]


# --------------------------------------------------------------------------- one episode, driven


@pytest.mark.slow
def test_driven_episode_labels_are_the_monitors():
    """Truck and sign (zone 60 m ahead): the labels come from what `stlkit check` says of the episode,
    the baseline's cost from its plans, V from the shipped critics."""
    from stlkit.learning.experiment import SHIPPED, load_critics
    from stlkit.learning.foresight import drive
    from stlkit.planner.plan import baseline
    from stlkit.planner.sim import EnvConfig, ReplayEnv, rollout
    from stlkit.planner.truck_and_sign import truck_and_sign
    from stlkit.traffic.monitor import check

    critics = {r: c.critic for r, c in load_critics({r: SHIPPED / r for r in ("R_I2", "R_I6", "R_G1")}).items()}
    s = truck_and_sign(zone_ahead=60.0)
    e = drive(baseline(), s, critics, "truck", "truck_and_sign")
    env = ReplayEnv([s], baseline(), EnvConfig())
    rollout(env, options={"scenario": 0})
    trace = {v.rule: v.trace for v in check(env.episode(), ego=[env.ego_id], rule_names=["R_G1", "R_I6", "R_I2"])}
    T = len(trace["R_I6"])
    assert e.planned == math.ceil((T - 1) / 5) and e.instants.tolist() == list(range(0, T - 70, 5))
    for r in ("R_G1", "R_I6", "R_I2"):
        want, _ = label_window(trace[r], e.instants, 20, 50)
        assert e.label[r].tolist() == want.tolist()
        assert np.isfinite(e.value[r]).all() and (e.cost[r] >= 0).all()
    assert e.label["R_I6"].any()  # the baseline breaks R_I6 here
