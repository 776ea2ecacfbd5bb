"""The small pieces: snapshots and the bounded history, the rule-book reward, the window evaluator."""

import numpy as np
import pytest

from stlkit.envs.rulebook_reward import RulebookReward
from stlkit.envs.snapshots import History, Snapshot, stack, to_traffic
from stlkit.envs.window_rules import WindowRules
from stlkit.traffic.monitor import check
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.world import Road, Scenario


def snap(ids, x):
    ids, x = np.asarray(ids), np.asarray(x, float)
    z = np.zeros(len(ids))
    return Snapshot(ids, x, z + 2.0, z + 20.0, z, z, z, z, z + 4.5, z + 1.8)


def test_stack_makes_dense_rows_by_id_with_nan_where_absent():
    d = stack([snap([1, 3], [0, 10]), snap([1, 2, 3], [2, 5, 12])], t0=4)
    assert d.ids.tolist() == [1, 2, 3] and d.t0 == 4
    assert d.present.tolist() == [[True, True], [False, True], [True, True]]
    assert np.isnan(d.x[1, 0]) and d.x[2].tolist() == [10.0, 12.0]


def test_the_history_keeps_the_last_capacity_snapshots_and_counts_all():
    h = History(3)
    for k in range(5):
        h.push(snap([1], [k]))
    w = h.window()
    assert len(h) == 3 and h.count == 5 and w.t0 == 2 and w.x[0].tolist() == [2.0, 3.0, 4.0]
    with pytest.raises(ValueError):
        History(0)


def test_the_rulebook_reward_weighs_ranks_geometrically():
    rules = load_rules()
    book = RulebookReward.of(rules, ["R_G1", "R_I2", "R_I6", "R_G3"])
    assert book.book.ranks == (("R_G1",), ("R_I6",), ("R_I2",), ("R_G3",))  # unranked rules last
    rho = {"R_G1": -0.01, "R_I6": -0.1, "R_I2": 0.5, "R_G3": np.nan}
    np.testing.assert_allclose(book.scores(rho), [0.01, 0.1, 0.0, 0.0])
    assert book.cost(rho) == pytest.approx(1000 * 0.01 + 100 * 0.1)
    assert book.reward({"R_G1": 0.2, "R_I6": 0.0, "R_I2": 1.0, "R_G3": 0.3}) == 0.0
    assert RulebookReward.of(rules, ["R_G3", "R_G2"]).book.ranks == (("R_G3", "R_G2"),)


def test_the_window_evaluator_equals_the_check_on_the_whole_trace():
    """Judged at each newest sample on only `capacity` samples, R_G1 (which looks back 3 s) gives
    what `stlkit check` gives on the whole episode."""
    rng = np.random.default_rng(4)
    T, dt = 40, 0.25
    snaps = []
    for k in range(T):  # the ego behind two cars; one of them cuts in and out of its lane
        x = np.array([10.0 * k * dt, 8 + 9.0 * k * dt, 30 + 8.0 * k * dt])
        s = snap([1, 2, 3], x)
        y = np.array([2.0, 2.0 + 3.0 * np.sin(k / 5.0), 5.5 + rng.normal(0, 0.3)])
        snaps.append(Snapshot(s.ids, s.x, y, s.vx, s.vy, s.ax, s.ay, np.array([0.0, np.cos(k / 5) * 0.2, 0.0]),
                              s.length, s.width))
    rules = load_rules()
    names = ["R_G1", "R_I2", "R_I6"]
    w = WindowRules(rules, names, dt)
    assert w.capacity == round(3.0 / dt) + 2 and w.exact
    road = Road((0.0, 3.5, 7.0), 0.0, 1000.0)
    h = History(w.capacity)
    got = {n: [] for n in names}
    for s in snaps:
        h.push(s)
        for n, v in w(h.window(), 0, road).items():
            got[n].append(v)
    full = check(Scenario(road, to_traffic(snaps, dt)), rules, ego=[1], rule_names=names)
    for v in full:
        np.testing.assert_allclose(got[v.rule], v.trace, atol=1e-12, err_msg=v.rule)
    assert min(got["R_G1"]) < 0
