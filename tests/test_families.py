"""The scenario families: each member is what its parameters say (determinism, ranges, consistent
channels, a clear start, the sign, the cut-in, the braking and the left lane as drawn), it can be
written as a recording and driven by `--replace`, and one cheap episode per rule behaves as checked by hand."""

import json
import math

import numpy as np
import pytest

from stlkit.learning import families as F
from stlkit.learning.evaluation import drive
from stlkit.learning.families import FAMILIES, RANGES, as_recording, families, family, others_touch
from stlkit.planner.lattice import PlannerConfig
from stlkit.planner.plan import baseline
from stlkit.planner.replace import replaced
from stlkit.planner.truck_and_sign import truck_and_sign
from stlkit.traffic.highd import read_recording, write_recording
from stlkit.traffic.rulefiles import builtin_params
from stlkit.traffic.world import CHANNELS, EGO_LENGTH, EGO_WIDTH, Sign, Traffic

P = builtin_params()
N = 30  # members per family in the range checks
MEMBERS = {name: family(name, N, 11) for name in FAMILIES}


def dense(member):
    tr = member.scenario.scenario.traffic
    return tr.window(0, tr.num_samples)


def within(value, bounds, tol=1e-9):
    return bounds[0] - tol <= value <= bounds[1] + tol


def centre(lane):
    return (lane + 0.5) * 3.75


# --------------------------------------------------------------------------- determinism


@pytest.mark.parametrize("name", FAMILIES)
def test_a_member_depends_only_on_family_seed_and_index(name):
    a, b = family(name, 4, 3), family(name, 2, 3)
    again = family(name, 4, 3)
    for m, n in zip(a, again):
        assert m.params == n.params and m.scenario.ego == n.scenario.ego
        for c in CHANNELS:
            assert np.array_equal(getattr(m.scenario.scenario.traffic, c), getattr(n.scenario.scenario.traffic, c))
    for m, n in zip(a[:2], b):  # member i is the same whatever the count
        assert m.params == n.params
        assert np.array_equal(m.scenario.scenario.traffic.x, n.scenario.scenario.traffic.x)
    assert family(name, 1, 4)[0].params != a[0].params  # another seed, another member
    assert [m.index for m in a] == [0, 1, 2, 3]


def test_families_are_the_families_one_after_the_other():
    both = families(2, 5, names=["cut_in", "slow_left_free"])
    assert [(m.family, m.index) for m in both] == [("cut_in", 0), ("cut_in", 1), ("slow_left_free", 0),
                                                   ("slow_left_free", 1)]
    assert both[2].params == family("slow_left_free", 2, 5)[0].params
    assert len(families(1, 0)) == len(FAMILIES)
    assert set(FAMILIES.values()) == {"R_G1", "R_I2", "R_I6"}


def test_bad_arguments_are_refused():
    from stlkit.errors import UsageError

    for args in (("nope", 1, 0), ("cut_in", -1, 0), ("cut_in", 1, -2), ("cut_in", 1.5, 0)):
        with pytest.raises(UsageError):
            family(*args)


# --------------------------------------------------------------------------- every member


@pytest.mark.parametrize("name", FAMILIES)
def test_members_are_well_formed(name):
    for m in MEMBERS[name]:
        s = m.scenario
        road, tr = s.scenario.road, s.scenario.traffic
        assert (m.family, m.rule) == (name, FAMILIES[name])
        assert json.loads(json.dumps(m.params)) == m.params  # JSON-ready
        assert s.scenario.source == {"format": "hand-built", "family": name, "index": m.index, **m.params}
        assert road.num_lanes in (2, 3) and np.allclose(np.diff(road.bounds), 3.75) and road.bounds[0] == 0
        assert road.x_min == 0 and road.x_max >= 1500
        assert tr.dt == pytest.approx(0.1) and tr.num_samples * tr.dt >= 40 + 8  # an episode and an 8 s horizon
        assert (tr.start == 0).all() and (tr.count == tr.num_samples).all()  # present throughout
        half = tr.length[tr.row_vehicle] / 2
        assert (tr.x - half >= road.x_min).all() and (tr.x + half <= road.x_max).all()  # on the road throughout
        assert ((tr.y > road.bounds[0]) & (tr.y < road.bounds[-1])).all()
        e = s.ego
        assert (e.length, e.width) == (EGO_LENGTH, EGO_WIDTH) and e.y == centre(e.lane) and s.t0 == 0
        assert s.goal_x == pytest.approx(e.x + 350.0, abs=1e-9)
        if name == "truck_and_sign":
            assert road.signs == (Sign("no_overtaking", s.sign_x),)
        else:
            assert road.signs == () and s.sign_x == math.inf


@pytest.mark.parametrize("name", FAMILIES)
def test_channels_agree(name):
    """Accelerations held over each interval, integrated exactly: differences match to rounding."""
    for m in MEMBERS[name][:10]:
        d = dense(m)
        scale = np.abs(d.x).max()
        assert np.abs(np.diff(d.vx) - d.ax[:, :-1] * 0.1).max() < 1e-12 * scale
        assert np.abs(np.diff(d.vy) - d.ay[:, :-1] * 0.1).max() < 1e-12 * scale
        assert np.abs(np.diff(d.x) - (d.vx[:, :-1] + d.vx[:, 1:]) / 2 * 0.1).max() < 1e-12 * scale
        assert np.abs(np.diff(d.y) - (d.vy[:, :-1] + d.vy[:, 1:]) / 2 * 0.1).max() < 1e-12 * scale
        assert np.array_equal(d.heading, np.arctan2(d.vy, d.vx))
        assert (d.vx >= -1e-9).all()


@pytest.mark.parametrize("name", FAMILIES)
def test_the_start_is_clear_and_the_others_never_touch(name):
    """No box within 2 s of the ego's were it to keep its speed (computed here, box against box), and
    no two others' boxes within 1 m along the road while they overlap across it, ever."""
    for m in MEMBERS[name]:
        e, d = m.scenario.ego, dense(m)
        t = np.arange(21) * 0.1
        ex = e.x + e.speed * t
        meet = ((np.abs(d.x[:, :21] - ex) < (d.length[:, None] + e.length) / 2)
                & (np.abs(d.y[:, :21] - e.y) < (d.width[:, None] + e.width) / 2))
        assert not meet.any()
        assert not others_touch(m.scenario.scenario.traffic)


def test_others_touch_sees_two_boxes_meet():
    T = 5
    x = np.array([np.arange(T) * 1.0, np.full(T, 9.0)])  # the first ends 1 m behind the second
    y = np.zeros((2, T))

    def traffic(x, y):
        z = np.zeros((2, T))
        return Traffic.from_dense(0.1, np.array([1, 2]), np.ones((2, T), bool), np.array([4.0, 4.0]),
                                  np.array([2.0, 2.0]), x=x, y=y, vx=z, vy=z, ax=z, ay=z, heading=z)

    assert not others_touch(traffic(x, y), margin=0.99)
    assert others_touch(traffic(x, y), margin=1.01)
    assert not others_touch(traffic(x, y + np.array([[0.0], [2.01]])), margin=5.0)  # side by side


# --------------------------------------------------------------------------- each family as drawn


def test_truck_and_sign_places_truck_ego_and_zone_as_drawn():
    r = RANGES["truck_and_sign"]
    for m in MEMBERS["truck_and_sign"]:
        p, s, d = m.params, m.scenario, dense(m)
        assert within(p["truck_length_m"], r["truck_length_m"]) and within(p["truck_speed_mps"], r["truck_speed_mps"])
        assert within(p["zone_ahead_m"], r["zone_ahead_m"])
        assert within(p["ego_offset_m"], (-10.0, p["truck_length_m"] / 2))
        assert within(p["ego_speed_mps"] - p["truck_speed_mps"], r["faster_mps"])
        assert d.length[0] == p["truck_length_m"] and np.allclose(d.vx, p["truck_speed_mps"])
        assert np.allclose(d.y, centre(0)) and s.ego.lane == 1 and s.ego.speed == p["ego_speed_mps"]
        front, rear = s.ego.x + EGO_LENGTH / 2, d.x[0, 0] - d.length[0] / 2
        assert front - rear == pytest.approx(p["ego_offset_m"], abs=1e-9)
        zone_start = s.sign_x - P["detection_range"]
        assert zone_start - s.ego.x == pytest.approx(p["zone_ahead_m"], abs=1e-9)


def test_the_generalised_truck_and_sign_keeps_its_default():
    s = truck_and_sign()
    tr = s.scenario.traffic
    assert s.scenario.road.lane_bounds == (0.0, 3.75, 7.5) and tr.length[0] == 22.0 and tr.vx[0] == 20.0
    assert s.ego.x + EGO_LENGTH / 2 == pytest.approx(tr.x[0] - 11.0) and s.ego.speed == 20.0
    assert s.sign_x - 50.0 - s.ego.x == pytest.approx(60.0)
    t = truck_and_sign(30.0, truck_length=15.0, truck_speed=18.0, ego_offset=4.0, ego_speed=21.0, lanes=3)
    tt = t.scenario.traffic
    assert t.scenario.road.num_lanes == 3 and tt.length[0] == 15.0 and (tt.vx == 18.0).all()
    assert t.ego.x + EGO_LENGTH / 2 - (tt.x[0] - 7.5) == pytest.approx(4.0) and t.ego.speed == 21.0


def test_the_cut_in_ends_in_the_ego_lane_at_the_drawn_gap():
    r = RANGES["cut_in"]
    for m in MEMBERS["cut_in"]:
        p, e, d = m.params, m.scenario.ego, dense(m)
        for key in ("ego_speed_mps", "slower_by_mps", "change_start_s", "change_duration_s", "end_gap_m"):
            assert within(p[key], r[key]), key
        assert within(p["lane1_cars"], r["lane1_cars"]) and within(p["lane1_speed_mps"] - p["ego_speed_mps"],
                                                                    r["lane1_faster_mps"])
        assert all(within(g, r["lane1_gaps_m"]) for g in p["lane1_gaps_m"])
        k0 = round(p["change_start_s"] / 0.1)
        k1 = k0 + round(p["change_duration_s"] / 0.1)
        y, vx = d.y[0], d.vx[0]
        assert e.lane == 0 and e.speed == p["ego_speed_mps"]
        assert np.allclose(vx, p["car_speed_mps"]) and p["car_speed_mps"] == pytest.approx(e.speed - p["slower_by_mps"])
        assert np.allclose(y[:k0 + 1], centre(1), atol=1e-12) and np.allclose(y[k1:], centre(0), atol=1e-9)
        assert np.all(np.diff(y[k0:k1 + 1]) < 0)  # moving right the whole change
        assert np.allclose(d.vy[0, k1:], 0.0, atol=1e-12)
        t1 = k1 * 0.1
        gap = (d.x[0, k1] - d.length[0] / 2) - (e.x + e.speed * t1 + EGO_LENGTH / 2)
        assert gap == pytest.approx(p["end_gap_m"], abs=1e-9)
        assert d.y.shape[0] - 1 == p["lane1_cars"] and np.allclose(d.y[1:], centre(1))
        assert np.allclose(d.vx[1:], p["lane1_speed_mps"]) and within(p["lane1_lead_m"], r["lane1_lead_m"])
        assert np.allclose(np.diff(d.x[1:, 0]) - 4.5, p["lane1_gaps_m"])
        front = d.x[-1, k1] + d.length[-1] / 2  # the line's front car, when the car has left lane 1
        assert (d.x[0, k1] - d.length[0] / 2) - front == pytest.approx(F.CLEARANCE + p["lane1_lead_m"], abs=1e-9)


def test_the_braking_leader_reaches_its_speed_at_its_deceleration():
    r = RANGES["hard_braking"]
    for m in MEMBERS["hard_braking"]:
        p, e, d = m.params, m.scenario.ego, dense(m)
        for key in ("ego_speed_mps", "leader_gap_m", "brake_start_s", "deceleration_mps2", "final_speed_mps"):
            assert within(p[key], r[key]), key
        assert e.lane == (0 if p["lanes"] == 2 else 1) and np.allclose(d.y[0], e.y)
        assert (d.x[0, 0] - d.length[0] / 2) - (e.x + EGO_LENGTH / 2) == pytest.approx(p["leader_gap_m"], abs=1e-9)
        vx, ax = d.vx[0], d.ax[0]
        b, v0, vf = p["deceleration_mps2"], p["ego_speed_mps"], p["final_speed_mps"]
        kb = round(p["brake_start_s"] / 0.1)
        assert np.allclose(vx[:kb + 1], v0) and vx[kb + 1] < v0
        assert vx[-1] == pytest.approx(vf, abs=1e-9) and vx.min() >= vf - 1e-9
        assert ax.min() == pytest.approx(-b) and (ax <= 0).all()
        assert (ax == -b).sum() == math.floor((v0 - vf) / (b * 0.1) + 1e-9)  # all but the last interval at b
        stop = kb + math.ceil((v0 - vf) / (b * 0.1) - 1e-9)
        assert np.allclose(vx[stop:], vf, atol=1e-9)  # and holding it
        lanes = set(np.round(d.y[1:, 0] / 3.75 - 0.5).astype(int).tolist())
        assert lanes <= {e.lane - 1, e.lane + 1} and sum(p["adjacent_cars"]) == d.x.shape[0] - 1
        assert p["adjacent_lanes"] == [k for k in (e.lane - 1, e.lane + 1) if 0 <= k < p["lanes"]]
        for lane, n, v, off in zip(p["adjacent_lanes"], p["adjacent_cars"], p["adjacent_speeds_mps"],
                                   p["adjacent_offsets_m"]):
            rows = np.isclose(d.y[:, 0], centre(lane))
            assert rows.sum() == n and within(n, r["adjacent_cars"]) and np.allclose(d.vx[rows], v)
            assert within(v - v0, r["adjacent_faster_mps"]) and within(off, r["adjacent_offset_m"])
            if n:
                assert d.x[rows, 0].min() - e.x == pytest.approx(off, abs=1e-9)


def test_merge_behind_blocks_the_ego_lane_and_has_a_platoon_beside():
    r = RANGES["merge_behind"]
    for m in MEMBERS["merge_behind"]:
        p, e, d = m.params, m.scenario.ego, dense(m)
        for key in ("ego_speed_mps", "slow_gap_m", "slow_speed_mps", "platoon_speed_mps", "platoon_offset_m"):
            assert within(p[key], r[key]), key
        assert within(p["platoon_cars"], r["platoon_cars"]) and all(within(g, r["platoon_gaps_m"])
                                                                    for g in p["platoon_gaps_m"])
        assert e.lane == 1 and np.allclose(d.y[0], centre(1)) and np.allclose(d.vx[0], p["slow_speed_mps"])
        assert (d.x[0, 0] - d.length[0] / 2) - (e.x + EGO_LENGTH / 2) == pytest.approx(p["slow_gap_m"], abs=1e-9)
        assert np.allclose(d.y[1:], centre(0)) and np.allclose(d.vx[1:], p["platoon_speed_mps"])
        assert d.x[1, 0] - e.x == pytest.approx(p["platoon_offset_m"], abs=1e-9)
        bumper = d.x[2:, 0] - d.x[1:-1, 0] - d.length[1:-1]
        assert np.allclose(bumper, p["platoon_gaps_m"])


@pytest.mark.parametrize("name", ["slow_left_queue", "slow_left_free"])
def test_the_left_lane_is_a_queue_or_flows_as_the_family_says(name):
    r = RANGES[name]
    for m in MEMBERS[name]:
        p, e, d = m.params, m.scenario.ego, dense(m)
        assert e.lane == 0 and within(p["ego_speed_mps"] - p["left_speed_mps"], r["faster_mps"])
        assert (d.y > 3.75).all() and np.allclose(d.vx, p["left_speed_mps"])  # all of them left of the ego
        if name == "slow_left_queue":
            assert P["v_slow_moving"] <= p["left_speed_mps"] < P["v_queue"]
            assert within(P["v_queue"] - p["left_speed_mps"], r["below_v_queue_mps"])
        else:
            assert p["left_speed_mps"] > P["v_queue"]
            assert within(p["left_speed_mps"] - P["v_queue"], r["above_v_queue_mps"])
        for lane, n, tail, gaps in zip(range(1, p["lanes"]), p["left_cars"], p["left_tail_ahead_m"], p["left_gaps_m"]):
            x = np.sort(d.x[np.isclose(d.y[:, 0], centre(lane)), 0])
            assert len(x) == n and n >= 4 and within(n, r["left_cars"])
            assert (x[0] - 2.25) - (e.x + EGO_LENGTH / 2) == pytest.approx(tail, abs=1e-9)
            assert np.allclose(np.diff(x) - 4.5, gaps) and all(within(g, r["left_gaps_m"]) for g in gaps)


# --------------------------------------------------------------------------- as a recording


@pytest.mark.parametrize("name", FAMILIES)
def test_as_recording_gives_the_start_back_to_replace(name, tmp_path):
    m = family(name, 1, 2)[0]
    e = m.scenario.ego
    rec, ego_id = as_recording(m)
    assert ego_id == F.EGO_ID and ego_id not in m.scenario.scenario.traffic.ids
    k = rec.traffic.index_of(ego_id)
    assert np.allclose(rec.traffic.vx[rec.traffic.offsets[k]:rec.traffic.offsets[k + 1]], e.speed)
    s = replaced(rec, ego_id, 43.0, 3.5, EGO_LENGTH, EGO_WIDTH)
    assert abs(s.ego.x - e.x) < 1e-9 and abs(s.ego.y - e.y) < 1e-9 and abs(s.ego.speed - e.speed) < 1e-9
    assert 0 <= s.goal_x - m.scenario.goal_x <= e.speed * 0.1 + 1e-9  # the record ends at the goal
    assert s.sign_x == m.scenario.sign_x and s.scenario.traffic.num_vehicles == m.scenario.scenario.traffic.num_vehicles
    path = tmp_path / "01_tracks.csv"
    write_recording([rec], path)
    back = read_recording(path)
    assert len(back) == 1
    s2 = replaced(back[0], ego_id, 43.0, 3.5, EGO_LENGTH, EGO_WIDTH)
    assert abs(s2.ego.x - e.x) < 0.011 and abs(s2.ego.y - e.y) < 0.011 and abs(s2.ego.speed - e.speed) < 0.011
    assert back[0].road.lane_bounds == rec.road.lane_bounds


# --------------------------------------------------------------------------- behaviour, checked by hand


def test_r_i6_level_with_a_22_m_truck_the_short_horizon_breaks_the_zone_30_m_ahead():
    """Level with the truck's rear at its speed, the ego reaches the zone in 1.5 s, too soon to finish
    passing 22 m of truck; the 2 s baseline goes on passing and breaks R_I6, the 8 s rule-book planner
    drops back behind the truck in time."""
    s = truck_and_sign(30.0, duration=50.0)
    assert drive(baseline(), s, 0, "baseline").violated["R_I6"]
    kept = drive(baseline(PlannerConfig(horizon=8.0), rulebook_mode=True), s, 0, "oracle")
    assert not kept.violated["R_I6"] and not kept.collision


def _one(monkeypatch, name, **fixed):
    """The family's member 0 with the named ranges pinned to one value."""
    ranges = dict(RANGES[name])
    ranges.update({k: (v, v) for k, v in fixed.items()})
    monkeypatch.setitem(RANGES, name, ranges)
    return family(name, 1, 0)[0]


def test_r_g1_a_slow_cut_in_beside_a_full_left_lane_needs_braking_before_it_shows(monkeypatch):
    """A car 10 m/s slower cuts in 8 s from now to end 6 m ahead of the ego (at 26 m/s), and a line
    of three cars beside the ego blocks lane 1. The safe distance then is (26² − 16²)/21 + 0.4·26 ≈
    30 m, and the ego's braking (about 3 m/s² at its power limit) cannot open it within the 3 s R_G1
    grants after a cut-in: the 3 s rule-book planner, which starts braking only once the cut-in shows
    in its horizon, breaks R_G1; the 8 s one slows down beforehand and keeps it. No one collides."""
    m = _one(monkeypatch, "cut_in", ego_speed_mps=26.0, slower_by_mps=10.0, change_start_s=8.0, change_duration_s=3.0,
             end_gap_m=6.0, lane1_cars=3, lane1_faster_mps=0.5, lane1_gaps_m=10.0, lane1_lead_m=1.0)
    short = drive(baseline(PlannerConfig(horizon=3.0), rulebook_mode=True), m.scenario, 0, "rulebook")
    assert short.violated["R_G1"] and not short.collision
    far = drive(baseline(PlannerConfig(horizon=8.0), rulebook_mode=True), m.scenario, 0, "oracle")
    assert not far.violated["R_G1"] and not far.collision


def test_r_i2_passing_a_flowing_left_lane_on_the_right_is_broken_by_the_baseline(monkeypatch):
    """The left lane flows at v_queue + 4 m/s with the ego 8 m/s faster behind it: the 2 s baseline
    keeps its speed towards the 30 m/s it wants and passes on the right, which R_I2 forbids outside
    queues; the 3 s rule-book planner slows to the left lane's speed before drawing level."""
    m = _one(monkeypatch, "slow_left_free", lanes=2, above_v_queue_mps=4.0, faster_mps=8.0, left_cars=5,
             left_gaps_m=40.0, left_tail_ahead_m=30.0)
    assert drive(baseline(), m.scenario, 0, "baseline").violated["R_I2"]
    kept = drive(baseline(PlannerConfig(horizon=3.0), rulebook_mode=True), m.scenario, 0, "rulebook")
    assert not kept.violated["R_I2"] and not kept.collision
