"""Properties the interstate rules must have on any traffic (hypothesis over scenarios)."""

from dataclasses import replace

import numpy as np
from hypothesis import assume, given
from hypothesis import strategies as st

from stlkit.lang.compile import compile_open
from stlkit.lang.parser import parse_formula
from stlkit.testing import scenario_of, scenarios
from stlkit.traffic.monitor import check
from stlkit.traffic.predicates import REGISTRY
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.traces import ego_trace
from stlkit.traffic.world import Road, Sign, Traffic

RULES = load_rules()
NAMES = ["R_G1", "R_I2", "R_I6"]


def traces(sc, ego=1, rules=NAMES):
    return {v.rule: v.trace for v in check(sc, RULES, ego=[ego], rule_names=rules)}


def shifted(sc, dx):
    tr = sc.traffic
    road = sc.road
    moved = Road(road.lane_bounds, road.x_min + dx, road.x_max + dx, tuple(Sign(s.kind, s.x + dx) for s in road.signs))
    return replace(sc, road=moved, traffic=replace(tr, x=tr.x + dx))


signs = st.lists(st.builds(Sign, st.just("no_overtaking"), st.floats(0, 600)), max_size=2)


@given(scenarios(max_vehicles=4, max_length=15), st.sampled_from([-250.0, -3.5, 0.75, 1000.0]), signs)
def test_shifting_everything_along_the_road_changes_nothing(sc, dx, placed):
    sc = replace(sc, road=sc.road.with_signs(tuple(placed)))
    before, after = traces(sc), traces(shifted(sc, dx))
    for rule in NAMES:
        np.testing.assert_allclose(after[rule], before[rule], atol=1e-9)


@given(st.integers(5, 30), st.floats(0.5, 40), st.floats(5, 40), st.floats(5, 40), st.floats(0, 30),
       st.sampled_from([0, 1]))
def test_a_larger_gap_never_turns_r_g1_from_kept_to_broken(T, gap, v_ego, v_lead, more, lead_lane):
    # The leader stays ahead (its rear before the ego's front at every sample); moving it further
    # ahead raises keeps_safe_distance_prec and leaves every other predicate's verdict as it was.
    t = np.arange(T) * 0.1
    assume(gap + (v_lead - v_ego) * t[-1] > 0.5)

    def scene(extra):
        return scenario_of({1: {"x": v_ego * t, "y": 1.75, "vx": v_ego},
                            2: {"x": 4.5 + gap + extra + v_lead * t, "y": 1.75 + 3.5 * lead_lane * 0.3,
                                "vx": v_lead}}, 0.1)

    near, far = traces(scene(0.0), rules=["R_G1"])["R_G1"], traces(scene(more), rules=["R_G1"])["R_G1"]
    assert not np.any((near >= 0) & (far < 0))


@given(scenarios(max_vehicles=5, max_length=20), signs)
def test_an_ego_always_in_lane_0_keeps_r_i6(sc, placed):
    tr = sc.traffic
    k = tr.index_of(1)
    rows = slice(tr.offsets[k], tr.offsets[k + 1])
    y = tr.y.copy()
    y[rows] = 1.75  # the ego (1.8 m wide) keeps to the middle of lane 0 ([0, 3.5])
    sc = replace(sc, road=sc.road.with_signs(tuple(placed)), traffic=replace(tr, y=y))
    assert np.all(traces(sc, rules=["R_I6"])["R_I6"] >= 0)


def without(sc, vehicle_id):
    tr = sc.traffic
    d = tr.window(0, tr.num_samples)
    keep = d.ids != vehicle_id
    traffic = Traffic.from_dense(tr.dt, d.ids[keep], d.present[keep], d.length[keep], d.width[keep],
                                 tr.vehicle_class[keep], **{c: getattr(d, c)[keep] for c in
                                                            ("x", "y", "vx", "vy", "ax", "ay", "heading")})
    return replace(sc, traffic=traffic)


LEFT_OF = compile_open(parse_formula("left_of(x, ego)"), 0.2, ("x",), registry=REGISTRY, params={})


@given(scenarios(max_vehicles=5, max_length=20, min_speed=17.0), st.data())
def test_removing_a_vehicle_never_beside_the_ego_keeps_r_i2(sc, data):
    # Without queues (every vehicle faster than 16.67 m/s) the exceptions of R_I2 never apply, so
    # its verdict at each frame depends only on the vehicles beside the ego.
    et = ego_trace(sc, sc.traffic.index_of(1))
    assume(len(et.other_ids) > 0)
    beside = np.broadcast_to(LEFT_OF(et.trace), et.trace.present.shape)
    never = [int(i) for i, row, here in zip(et.other_ids, beside, et.trace.present) if np.all(row[here] < 0)]
    assume(never)
    gone = data.draw(st.sampled_from(never))
    before = traces(sc, rules=["R_I2"])["R_I2"] >= 0
    after = traces(without(sc, gone), rules=["R_I2"])["R_I2"] >= 0
    np.testing.assert_array_equal(after, before)
