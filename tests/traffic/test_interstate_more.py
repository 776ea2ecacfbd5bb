"""R_G4, R_I1, R_I3 and R_I4 (rules/interstate_more.stl) on hand-built situations, their constants at
their boundaries, and their predicates against slow references written here with plain loops.

Road: three lanes of 3.5 m (bounds 0, 3.5, 7, 10.5) unless a test says otherwise, dt = 0.1 s. Cars
are 4.5 m x 1.8 m; heading along the road, a car centred in lane 0 (y = 1.75) spans y in
[0.85, 2.65] and x in [x - 2.25, x + 2.25]. Scales, written out by hand: speed /69.44 m/s, lateral
/20 m, longitudinal /200 m, angle /pi. Robustness values in the comments are raw / scale.
"""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlkit.lang.compile import compile_formula
from stlkit.lang.registry import Context
from stlkit.testing import scenario_of
from stlkit.traffic.monitor import check
from stlkit.traffic.predicates import REGISTRY
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.traces import ego_trace
from stlkit.traffic.world import Road, Scenario, Traffic
from tests.examples import examples

DT = 0.1
RULES = load_rules()
PARAMS = RULES.param_values()
SPEED, LAT, LON, ANGLE = 69.44, 20.0, 200.0, math.pi
LANE0, LANE1, LANE2 = 1.75, 5.25, 8.75  # lane centres [m]
NEW_RULES = ("R_G4", "R_I1", "R_I3", "R_I4", "R_I5")
#: The new predicates of one vehicle and of two.
ONE = ("preserves_flow", "in_standstill", "reverses", "makes_u_turn", "in_leftmost_lane",
       "interstate_broad_enough", "close_to_left_bound", "close_to_right_bound")
TWO = ("close_to_vehicle_left", "close_to_vehicle_right")


def verdict(scenario, rule, ego=1, params=None):
    (v,) = check(scenario, RULES, ego=[ego], rule_names=[rule], params=params)
    return v


def car(x, y=LANE0, vx=20.0, **kw):
    return {"x": x, "y": y, "vx": vx, **kw}


def scene(*vehicles, T=None, lanes=(0.0, 3.5, 7.0, 10.5)):
    """The vehicles (the first, id 1, is the ego) over T samples, T the longest array given."""
    T = T or max(np.size(v) for veh in vehicles for v in veh.values())
    rows = {i: {k: np.broadcast_to(np.asarray(v, float), (T,)).copy() for k, v in veh.items()}
            for i, veh in enumerate(vehicles, start=1)}
    return scenario_of(rows, DT, lanes=lanes)


def moving(x0, v, T, y=LANE0):
    """A car at constant speed v [m/s] from x0 [m], T samples."""
    return car(x0 + v * DT * np.arange(T), y=y, vx=v)


def atom(formula, scenario, ego=0):
    """The robustness of `formula` at every sample, vehicle index `ego` as the ego."""
    trace = ego_trace(scenario, ego).trace
    return compile_formula(formula, DT, registry=REGISTRY, params=PARAMS, defs=RULES.defs)(trace)


def with_heading(heading, vx, vy, x=100.0, y=LANE0):
    """One vehicle whose heading is given apart from its velocity (an orientation, as CommonRoad has)."""
    heading = np.atleast_1d(np.asarray(heading, float))
    T = len(heading)
    full = lambda a: np.broadcast_to(np.asarray(a, float), (1, T)).copy()
    traffic = Traffic.from_dense(DT, np.array([1]), np.ones((1, T), bool), np.array([4.5]), np.array([1.8]),
                                 x=full(x), y=full(y), vx=full(vx), vy=full(vy), ax=full(0.0), ay=full(0.0),
                                 heading=full(heading))
    return Scenario(Road((0.0, 3.5, 7.0, 10.5), 0.0, 500.0), traffic, {"format": "test"})


def pair(threshold, eps):
    """Two samples: a hair below the threshold and a hair above it."""
    return np.array([threshold - eps, threshold + eps])


def assert_flips(rho, below_holds):
    rho = np.asarray(rho, float)
    assert rho.shape == (2,)
    assert (rho[0] > 0 > rho[1]) if below_holds else (rho[0] < 0 < rho[1]), rho


# --------------------------------------------------------------------- the rule files


def test_the_default_rules_and_rule_book_stay_as_they_were():
    assert RULES.default_rules() == ["R_G1", "R_I6", "R_I2"]
    assert RULES.rulebook().name == "interstate"
    assert [r for rank in RULES.rulebook().ranks for r in rank] == ["R_G1", "R_I6", "R_I2"]
    assert set(NEW_RULES) <= set(RULES.rules)


def test_the_file_alone_brings_what_it_needs_and_checks_its_own_rules():
    alone = load_rules(RULES.origin["R_G4"])
    assert alone.default_rules() == list(NEW_RULES)
    assert "speed_limit" in alone.params and "in_congestion" in alone.defs  # from its includes


def test_params_are_the_papers_in_si_units():
    assert PARAMS["dv_flow"] == 15.0 and PARAMS["v_standstill"] == 0.01 and PARAMS["u_turn"] == 1.57
    assert PARAMS["min_interstate_width"] == 7.0
    assert PARAMS["d_lane_border"] == 0.2 and PARAMS["d_vehicle_side"] == 0.5
    assert RULES.params["dv_flow"].unit == "m/s" and RULES.params["u_turn"].unit == "rad"


# --------------------------------------------------------------------- R_G4


def test_r_g4_holds_near_the_limit():
    # Alone at 25 m/s: preserves_flow = 25 - (36.11 - 15) = 3.89; nobody ahead, so no excuse is needed.
    v = verdict(scene(moving(0.0, 25.0, 20)), "R_G4")
    assert v.satisfied and v.robustness == pytest.approx(3.89 / SPEED)


def test_r_g4_is_broken_by_dawdling_with_a_free_lane():
    # Alone at 20 m/s: 20 - 21.11 = -1.11.
    v = verdict(scene(moving(0.0, 20.0, 20)), "R_G4")
    assert not v.satisfied and v.robustness == pytest.approx(-1.11 / SPEED)
    assert v.first_violation_frame == 0


def test_r_g4_a_slow_leader_in_the_lane_is_a_reason():
    # Ego and leader at 15 m/s, 30 m bumper to bumper in lane 0. slow_leading_vehicle =
    # min(in_same_lane 2.65/20, in_front_of 30/200, !preserves_flow(leader) 6.11/69.44) = 6.11/69.44;
    # body = max(slow_leading_vehicle, preserves_flow(ego) = -6.11/69.44).
    v = verdict(scene(moving(0.0, 15.0, 20), moving(34.5, 15.0, 20)), "R_G4")
    assert v.satisfied and v.robustness == pytest.approx(6.11 / SPEED)


def test_r_g4_a_slow_vehicle_in_another_lane_is_no_reason():
    # The car ahead in lane 1: in_same_lane = min(7 - 0.85, 2.65 - 3.5)/20 = -0.85/20 makes the excuse
    # fail, and the body max(-0.85/20, preserves_flow = -6.11/69.44) reads the nearer of the two.
    v = verdict(scene(moving(0.0, 15.0, 20), moving(34.5, 15.0, 20, y=LANE1)), "R_G4")
    assert not v.satisfied and v.robustness == pytest.approx(-0.85 / LAT)


def test_r_g4_boundary_pins_dv_flow_and_the_speed_limit():
    # Threshold speed_limit - dv_flow = 21.11 m/s; with the limit at 120 km/h, 33.33 - 15 = 18.33 m/s.
    assert_flips(verdict(scene(car(0.0, vx=pair(21.11, 0.01))), "R_G4").trace, below_holds=False)
    limit = 120 / 3.6
    trace = verdict(scene(car(0.0, vx=pair(limit - 15.0, 0.01))), "R_G4", params={"speed_limit": limit}).trace
    assert_flips(trace, below_holds=False)


# --------------------------------------------------------------------- R_I1


def test_r_i1_holds_while_moving():
    v = verdict(scene(moving(0.0, 10.0, 10)), "R_I1")
    assert v.satisfied and v.robustness == pytest.approx((10.0 - 0.01) / SPEED)


def test_r_i1_is_broken_by_stopping_on_a_free_road():
    # Nobody around: the antecedent is +inf, the body is !in_standstill = (0 - 0.01) / 69.44.
    v = verdict(scene(car(100.0, vx=0.0), T=10), "R_I1")
    assert not v.satisfied and v.robustness == pytest.approx(-0.01 / SPEED)


def test_r_i1_a_standing_vehicle_ahead_is_a_reason():
    # Both stand, 5 m apart: exist_standing_leading_vehicle = min(2.65/20, 5/200, 0.01/69.44).
    v = verdict(scene(car(100.0, vx=0.0), car(109.5, vx=0.0), T=10), "R_I1")
    assert v.satisfied and v.robustness == pytest.approx(0.01 / SPEED)


def test_r_i1_congestion_is_a_reason():
    # Three cars ahead at 2 m/s (10, 20, 30 m ahead and drawing away): in_congestion =
    # min(2.65/20, gap/200, (2.78 - 2)/69.44) = 0.78/69.44 at every sample; nobody ahead stands.
    T = 5
    ahead = [moving(100.0 + 4.5 + gap, 2.0, T) for gap in (10.0, 20.0, 30.0)]
    v = verdict(scene(car(100.0, vx=0.0), *ahead, T=T), "R_I1")
    assert v.satisfied and v.robustness == pytest.approx(0.78 / SPEED)
    assert not verdict(scene(car(100.0, vx=0.0), *ahead[:2], T=T), "R_I1").satisfied  # two are no congestion


def test_r_i1_boundary_pins_v_standstill():
    assert_flips(verdict(scene(car(100.0, vx=pair(0.01, 0.001))), "R_I1").trace, below_holds=False)


# --------------------------------------------------------------------- R_I3


def test_r_i3_holds_driving_forward():
    # !reverses = 20.01/69.44 = 0.288; !makes_u_turn = 1.57/pi = 0.4997 (the heading part decides).
    v = verdict(scene(moving(0.0, 20.0, 10)), "R_I3")
    assert v.satisfied and v.robustness == pytest.approx(20.01 / SPEED)


def test_r_i3_is_broken_by_reversing():
    # vx = -2 m/s: reverses = -0.01 + 2 = 1.99; its heading (pi) also reads as a U-turn, decided by
    # the speed part (2 - 0.01) of makes_u_turn: both give -1.99/69.44.
    v = verdict(scene(moving(100.0, -2.0, 10)), "R_I3")
    assert not v.satisfied and v.robustness == pytest.approx(-1.99 / SPEED)


def test_r_i3_is_broken_by_a_u_turn_without_reversing():
    # Heading 2.0 rad while moving sideways at 3 m/s (vx = 0): makes_u_turn =
    # min((2.0 - 1.57)/pi, (3 - 0.01)/69.44) = 2.99/69.44; !reverses = 0.01/69.44.
    v = verdict(with_heading(np.full(5, 2.0), vx=0.0, vy=3.0), "R_I3")
    assert not v.satisfied and v.robustness == pytest.approx(-2.99 / SPEED)
    np.testing.assert_allclose(atom("reverses(ego)", with_heading(np.full(5, 2.0), 0.0, 3.0)), -0.01 / SPEED)


def test_r_i3_boundary_pins_u_turn_and_the_wrap_of_the_heading():
    assert_flips(atom("makes_u_turn(ego)", with_heading(pair(1.57, 0.01), 0.0, 10.0)), below_holds=False)
    assert_flips(atom("makes_u_turn(ego)", with_heading(-pair(1.57, 0.01), 0.0, 10.0)), below_holds=False)
    # 2 pi - 1 is -1 rad: no U-turn; -(2 pi - 2) is 2 rad: a U-turn.
    rho = atom("makes_u_turn(ego)", with_heading([2 * np.pi - 1.0, -(2 * np.pi - 2.0)], 0.0, 10.0))
    np.testing.assert_allclose(rho, [(1.0 - 1.57) / ANGLE, (2.0 - 1.57) / ANGLE])


def test_r_i3_boundary_pins_v_standstill_for_reversing_and_a_standing_vehicle_turns_nothing():
    # vx = -0.009 is no reversing, vx = -0.011 is: reverses = -0.01 - vx.
    assert_flips(atom("reverses(ego)", scene(car(100.0, vx=-pair(0.01, 0.001)))), below_holds=False)
    # Standing with heading pi (highD's -0.0): no U-turn, by the speed part (0 - 0.01)/69.44.
    np.testing.assert_allclose(atom("makes_u_turn(ego)", with_heading([np.pi, -np.pi], 0.0, 0.0)), -0.01 / SPEED)


# --------------------------------------------------------------------- R_I4


def queue(y, T=5, v=2.0, x_ego=100.0):
    """Three cars ahead at v [m/s] (slow-moving traffic) 20, 40, 60 m ahead of an ego at x_ego, in lane y."""
    return [moving(x_ego + 4.5 + gap, v, T, y=y) for gap in (20.0, 40.0, 60.0)]


# in_slow_moving_traffic(ego) = min(in_same_lane >= 1.9/20, in_front_of >= 20/200, (8.33 - 2)/69.44)
SLOW_MOVING = (8.33 - 2.0) / SPEED


def test_r_i4_leftmost_lane_keeps_left():
    # Centred in lane 2: close_to_left_bound = (0.2 - |10.5 - 9.65|)/20 = -0.0325, nobody beside;
    # the rest of the formula is larger (width 10.5 >= 7: broad enough by 3.5/20).
    v = verdict(scene(moving(100.0, 2.0, 5, y=LANE2), *queue(LANE2)), "R_I4")
    assert not v.satisfied and v.robustness == pytest.approx(-0.65 / LAT)
    # Its left side 0.1 m from the bound: close_to_left_bound = single_lane = 0.1/20.
    v = verdict(scene(moving(100.0, 2.0, 5, y=10.4 - 0.9), *queue(LANE2)), "R_I4")
    assert v.satisfied and v.robustness == pytest.approx(0.1 / LAT)


def test_r_i4_other_lanes_keep_right():
    # Centred in lane 1: close_to_right_bound = (0.2 - 0.85)/20 = -0.0325.
    v = verdict(scene(moving(100.0, 2.0, 5, y=LANE1), *queue(LANE1)), "R_I4")
    assert not v.satisfied and v.robustness == pytest.approx(-0.65 / LAT)
    v = verdict(scene(moving(100.0, 2.0, 5, y=3.6 + 0.9), *queue(LANE1)), "R_I4")
    assert v.satisfied and v.robustness == pytest.approx(0.1 / LAT)


def test_r_i4_up_to_the_vehicle_beside_is_right_enough():
    # Centred in lane 1 (right side 4.35) beside a car whose left side is at 4.05: close_to_vehicle_right =
    # min((0.5 - 0.3)/20, (2.25 + 2.25 - 0)/200) = 0.2/20.
    beside = moving(100.0, 2.0, 5, y=4.05 - 0.9)
    v = verdict(scene(moving(100.0, 2.0, 5, y=LANE1), *queue(LANE1), beside), "R_I4")
    assert v.satisfied and v.robustness == pytest.approx(0.2 / LAT)


def test_r_i4_a_narrow_carriageway_keeps_right_in_the_rightmost_lane():
    # Two lanes of 3.25 m: 6.5 < 7 m. Centred in lane 0 (right side 0.725): drives_rightmost = -0.525/20,
    # but the implication !broad -> ... reads max(broad, ...) = max(-0.5/20, -0.525/20).
    lanes = (0.0, 3.25, 6.5)
    v = verdict(scene(moving(100.0, 2.0, 5, y=1.625), *queue(1.625), lanes=lanes), "R_I4")
    assert not v.satisfied and v.robustness == pytest.approx(-0.5 / LAT)
    # Right side 0.1 m from the road's edge: close_to_right_bound = single_lane = 0.1/20.
    v = verdict(scene(moving(100.0, 2.0, 5, y=1.0), *queue(1.625), lanes=lanes), "R_I4")
    assert v.satisfied and v.robustness == pytest.approx(0.1 / LAT)
    # In the left lane at its right edge: in_rightmost_lane = -(3.35 - 3.25)/20 = -0.1/20.
    v = verdict(scene(moving(100.0, 2.0, 5, y=3.35 + 0.9), *queue(4.875), lanes=lanes), "R_I4")
    assert not v.satisfied and v.robustness == pytest.approx(-0.1 / LAT)


def test_r_i4_asks_nothing_in_free_flow():
    # The cars ahead at 20 m/s: in_slow_moving_traffic = (8.33 - 20)/69.44 decides, negated.
    v = verdict(scene(moving(100.0, 20.0, 5, y=LANE1), *queue(LANE1, v=20.0, x_ego=100.0)), "R_I4")
    assert v.satisfied and v.robustness == pytest.approx((20.0 - 8.33) / SPEED)


def test_r_i4_boundaries_pin_the_width_and_the_two_distances():
    one = lambda y=LANE0: scene(car(100.0, y=y), T=2)
    rho = [atom("interstate_broad_enough(ego)", scene(car(100.0), T=1, lanes=(0.0, 3.5, w)))[0]
           for w in pair(7.0, 0.01)]
    assert_flips(rho, below_holds=False)
    assert_flips(atom("close_to_left_bound(ego)", one(y=pair(3.5 - 0.9 - 0.2, 0.01))), below_holds=False)
    assert_flips(atom("close_to_right_bound(ego)", one(y=pair(0.9 + 0.2, 0.01))), below_holds=True)
    # A car beside on the left whose right side is 0.5 m -+ 0.01 from the ego's left side (2.65).
    beside = car(100.0, y=2.65 + pair(0.5, 0.01) + 0.9)
    assert_flips(atom("exists x: close_to_vehicle_left(ego, x)", scene(car(100.0), beside)), below_holds=True)
    beside = car(100.0, y=LANE1 - 0.9 - pair(0.5, 0.01) - 0.9)
    assert_flips(atom("exists x: close_to_vehicle_right(ego, x)", scene(car(100.0, y=LANE1), beside)),
                 below_holds=True)


def test_new_predicates_are_nan_where_a_vehicle_is_absent():
    present = np.array([True, True, False])
    sc = scene(car(100.0), car(100.0, y=LANE1, present=present), T=3)
    trace = ego_trace(sc, 0).trace
    ctx = Context(trace, PARAMS)
    a, b = trace.view(None, 1), trace.view(1, 1)
    for name in ("close_to_vehicle_left", "close_to_vehicle_right"):
        out = REGISTRY.predicates[name].fn(ctx, a, b)
        assert out.shape == (1, 3) and np.isnan(out[0, 2]) and np.isfinite(out[0, :2]).all()
    for name in ONE:
        out = REGISTRY.predicates[name].fn(ctx, b)
        assert np.isnan(out[0, 2]) and np.isfinite(out[0, :2]).all(), name


# --------------------------------------------------------------------- slow references


def clip(v):
    return max(-1.0, min(1.0, v))


def half_extents(length, width, heading):
    c, s = abs(math.cos(heading)), abs(math.sin(heading))
    return 0.5 * (length * c + width * s), 0.5 * (length * s + width * c)


def centre_lane(bounds, y):
    lane = 0
    for i in range(len(bounds) - 1):
        if y >= bounds[i]:
            lane = i
    return lane


def reference_one(name, v, bounds, p):
    """One vehicle's predicate at one sample, from its plain numbers v = (x, y, vx, vy, heading, hx, hy)."""
    x, y, vx, vy, heading, hx, hy = v
    speed = math.sqrt(vx * vx + vy * vy)
    lo, hi = bounds[centre_lane(bounds, y)], bounds[centre_lane(bounds, y) + 1]
    if name == "preserves_flow":
        return clip((vx - (p["speed_limit"] - p["dv_flow"])) / SPEED)
    if name == "in_standstill":
        return clip((p["v_standstill"] - speed) / SPEED)
    if name == "reverses":
        return clip((-p["v_standstill"] - vx) / SPEED)
    if name == "makes_u_turn":
        turned = abs(math.remainder(heading, 2 * math.pi))
        return min(clip((turned - p["u_turn"]) / ANGLE), clip((speed - p["v_standstill"]) / SPEED))
    if name == "in_leftmost_lane":
        return clip(min(bounds[-1] - (y - hy), (y + hy) - bounds[-2]) / LAT)
    if name == "interstate_broad_enough":
        return clip((bounds[-1] - bounds[0] - p["min_interstate_width"]) / LAT)
    if name == "close_to_left_bound":
        return clip((p["d_lane_border"] - abs(hi - (y + hy))) / LAT)
    if name == "close_to_right_bound":
        return clip((p["d_lane_border"] - abs((y - hy) - lo)) / LAT)
    raise KeyError(name)


def reference_two(name, a, b, p):
    xa, ya, *_, hxa, hya = a
    xb, yb, *_, hxb, hyb = b
    if name == "close_to_vehicle_left":
        side = p["d_vehicle_side"] - abs((yb - hyb) - (ya + hya))
    else:
        side = p["d_vehicle_side"] - abs((ya - hya) - (yb + hyb))
    return min(clip(side / LAT), clip((hxa + hxb - abs(xa - xb)) / LON))


number = st.floats(-40.0, 40.0, allow_nan=False)


@st.composite
def situations(draw):
    """2..4 vehicles over 1..5 samples, each present on one run of samples, at any position, velocity
    and heading (headings beyond +-pi included), on a road of 1..3 lanes of 2.5..4 m."""
    n, T = draw(st.integers(2, 4)), draw(st.integers(1, 5))
    widths = draw(st.lists(st.floats(2.5, 4.0), min_size=1, max_size=3))
    bounds = tuple(np.r_[0.0, np.cumsum(widths)])
    present = np.zeros((n, T), bool)
    for i in range(n):
        first = 0 if i == 0 else draw(st.integers(0, T - 1))
        present[i, first:draw(st.integers(first + 1, T))] = True
    present[0] = True  # the ego is present throughout
    arrays = {k: np.array(draw(st.lists(st.lists(number, min_size=T, max_size=T), min_size=n, max_size=n)))
              for k in ("x", "vx", "vy")}
    arrays["x"] = arrays["x"] * 5.0 + 100.0
    arrays["y"] = np.array(draw(st.lists(st.lists(st.floats(-2.0, bounds[-1] + 2.0), min_size=T, max_size=T),
                                         min_size=n, max_size=n)))
    arrays["heading"] = np.array(draw(st.lists(st.lists(st.floats(-7.0, 7.0), min_size=T, max_size=T),
                                               min_size=n, max_size=n)))
    length = np.array(draw(st.lists(st.floats(3.5, 16.0), min_size=n, max_size=n)))
    width = np.array(draw(st.lists(st.floats(1.6, 2.6), min_size=n, max_size=n)))
    traffic = Traffic.from_dense(DT, np.arange(1, n + 1), present, length, width, ax=np.zeros((n, T)),
                                 ay=np.zeros((n, T)), **arrays)
    return Scenario(Road(bounds, 0.0, 500.0), traffic, {"format": "test"}), arrays, length, width, present


@settings(max_examples=examples(60), deadline=None)
@given(situations())
def test_new_predicates_agree_with_slow_references(drawn):
    sc, arrays, length, width, present = drawn
    bounds = sc.road.lane_bounds
    trace = ego_trace(sc, 0).trace
    ctx = Context(trace, PARAMS)
    ego, others = trace.view(None, 1), trace.view(1, 1)
    n, T = present.shape

    def plain(i, t):
        hx, hy = half_extents(length[i], width[i], arrays["heading"][i, t])
        return tuple(float(arrays[k][i, t]) for k in ("x", "y", "vx", "vy", "heading")) + (hx, hy)

    for name in ONE:
        fast = REGISTRY.predicates[name].fn(ctx, others)  # (N - 1, T): every other vehicle
        for i in range(1, n):
            for t in range(T):
                want = reference_one(name, plain(i, t), bounds, PARAMS) if present[i, t] else math.nan
                np.testing.assert_allclose(fast[i - 1, t], want, atol=1e-12, err_msg=name)
        on_ego = REGISTRY.predicates[name].fn(ctx, ego)
        for t in range(T):
            np.testing.assert_allclose(np.ravel(on_ego)[t], reference_one(name, plain(0, t), bounds, PARAMS),
                                       atol=1e-12, err_msg=name)
    for name in TWO:
        fast = np.broadcast_to(REGISTRY.predicates[name].fn(ctx, ego, others), (n - 1, T))
        for i in range(1, n):
            for t in range(T):
                want = reference_two(name, plain(0, t), plain(i, t), PARAMS) if present[i, t] else math.nan
                np.testing.assert_allclose(fast[i - 1, t], want, atol=1e-12, err_msg=name)


@settings(max_examples=examples(25), deadline=None)
@given(situations())
def test_the_defs_agree_with_loops_over_the_vehicles(drawn):
    # slow_leading_vehicle and exist_standing_leading_vehicle: the max over the others present of the
    # min of in_same_lane, in_front_of and the speed condition, the predicates taken as they are.
    sc, _, _, _, present = drawn
    trace = ego_trace(sc, 0).trace
    ctx = Context(trace, PARAMS)
    ego, others = trace.view(None, 1), trace.view(1, 1)
    same = np.broadcast_to(REGISTRY.predicates["in_same_lane"].fn(ctx, ego, others), present[1:].shape)
    ahead = np.broadcast_to(REGISTRY.predicates["in_front_of"].fn(ctx, ego, others), present[1:].shape)
    for def_name, speed, negate in (("slow_leading_vehicle", "preserves_flow", True),
                                    ("exist_standing_leading_vehicle", "in_standstill", False)):
        cond = REGISTRY.predicates[speed].fn(ctx, others)
        got = atom(f"{def_name}(ego)", sc)
        for t in range(present.shape[1]):
            values = [min(same[i, t], ahead[i, t], -cond[i, t] if negate else cond[i, t])
                      for i in range(present.shape[0] - 1) if present[i + 1, t]]
            want = max(values) if values else -math.inf
            assert got[t] == pytest.approx(want, abs=1e-12), (def_name, t)
