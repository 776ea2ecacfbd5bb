"""Every number a traffic predicate uses, at its boundary: the sign flips exactly there.

Each rule param (its value read from the built-in rule files, rules/interstate.stl and
rules/optional.stl) and each robustness scale of stlkit/traffic/predicates.py gets a test that
evaluates a predicate, or the built-in rule, a hair below and a hair above the threshold and
asserts that the sign flips there, plus hand-computed robustness values that depend on the scale
(a 10 m gap is 10/200). Nothing here compares a constant with its literal: change a number in a
rule file or a scale and one of these fails.

Road: three lanes of 3.5 m (bounds 0, 3.5, 7, 10.5). Cars are 4.5 m x 1.8 m; heading along the
road, a car centred in lane 0 (y = 1.75) spans y in [0.85, 2.65] and x in [x - 2.25, x + 2.25].
Every scene is evaluated through the public path: `check` for the rules, and `compile_formula`
with the traffic registry and `load_rules().param_values()` for single predicates.
"""

import math

import numpy as np
import pytest

from stlkit.lang.compile import compile_formula
from stlkit.testing import scenario_of
from stlkit.traffic.monitor import check
from stlkit.traffic.predicates import REGISTRY
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.traces import ego_trace
from stlkit.traffic.world import Sign

DT = 0.1
RULES = load_rules()
PARAMS = RULES.param_values()
LANE0, LANE1 = 1.75, 5.25  # lane centres [m]
EPS = 0.01  # how far below and above a threshold the two samples lie, in the threshold's unit

# The scales, written out by hand: a robustness of r [unit] is r / scale.
M200 = 200.0  # [m] longitudinal
M20 = 20.0  # [m] lateral
MS = 69.44  # [m/s] speed
MS2 = 10.5  # [m/s²] acceleration


def car(x, y=LANE0, vx=20.0, **kw):
    return {"x": x, "y": y, "vx": vx, **kw}


def scene(vehicles, signs=()):
    """The vehicles (the first is the ego) over T samples, T the longest array given."""
    T = max(np.size(v) for veh in vehicles for v in veh.values())
    rows = {i: {k: np.broadcast_to(np.asarray(v, float), (T,)).copy() for k, v in veh.items()}
            for i, veh in enumerate(vehicles, start=1)}
    return scenario_of(rows, DT, signs=signs)


def atom(formula, *vehicles, signs=()):
    """The robustness of `formula` at every sample, the first vehicle as the ego."""
    trace = ego_trace(scene(vehicles, signs), 0).trace
    return compile_formula(formula, DT, registry=REGISTRY, params=PARAMS, defs=RULES.defs)(trace)


def body(rule, *vehicles, signs=()):
    """The rule's body at every sample (its verdict's trace), the first vehicle as the ego."""
    (v,) = check(scene(vehicles, signs), RULES, ego=[1], rule_names=[rule])
    return v.trace


def pair(threshold, eps=EPS):
    """Two samples: a hair below the threshold and a hair above it."""
    return np.array([threshold - eps, threshold + eps])


def assert_flips(rho, below_holds):
    """rho of [below, above]: the sign flips between the two samples, on the side said."""
    rho = np.asarray(rho, float)
    assert rho.shape == (2,)
    if below_holds:
        assert rho[0] > 0 > rho[1], rho
    else:
        assert rho[0] < 0 < rho[1], rho


# --------------------------------------------------------------------------- longitudinal (200 m)


def test_in_front_of_flips_where_the_boxes_touch_and_is_scaled_by_200_m():
    # The leader's rear at the ego's front ± 1 cm: rear(b) - front(a) = ±0.01 m.
    rho = atom("exists x: in_front_of(ego, x)", car(0.0), car(4.5 + pair(0.0)))
    assert_flips(rho, below_holds=False)
    np.testing.assert_allclose(rho, [-EPS / M200, EPS / M200])
    # A 10 m gap is 10/200; 300 m is clipped to 1.
    assert atom("exists x: in_front_of(ego, x)", car(0.0), car(14.5))[0] == pytest.approx(10 / M200)
    assert atom("exists x: in_front_of(ego, x)", car(0.0), car(304.5))[0] == 1.0


# --------------------------------------------------------------------------- safe distance: t_react, a_min


def test_safe_distance_at_equal_speeds_is_the_reaction_distance():
    # v_a = v_b = 20 m/s: the braking terms cancel and d_safe = 20 m/s * t_react = 8 m.
    rho = atom("exists x: keeps_safe_distance_prec(ego, x)", car(0.0), car(4.5 + pair(8.0)))
    assert_flips(rho, below_holds=False)
    # A 10 m gap keeps (10 - 8)/200.
    assert atom("exists x: keeps_safe_distance_prec(ego, x)", car(0.0), car(14.5))[0] == pytest.approx(2 / M200)
    # At 30 m/s, 12 m.
    rho30 = atom("exists x: keeps_safe_distance_prec(ego, x)", car(0.0, vx=30.0), car(4.5 + pair(12.0), vx=30.0))
    assert_flips(rho30, below_holds=False)


def test_safe_distance_with_a_faster_leader_reads_the_braking_of_a_min():
    # v_a = 20, v_b = 22: d_safe = 20²/21 - 22²/21 + 20 * 0.4 = -4 + 8 = 4 m.
    rho = atom("exists x: keeps_safe_distance_prec(ego, x)", car(0.0), car(4.5 + pair(4.0), vx=22.0))
    assert_flips(rho, below_holds=False)
    np.testing.assert_allclose(rho, [-EPS / M200, EPS / M200], atol=1e-12)
    # A standing leader: d_safe = 20²/21 + 8 = 27.048 m.
    rho0 = atom("exists x: keeps_safe_distance_prec(ego, x)", car(0.0), car(4.5 + pair(400 / 21 + 8), vx=0.0))
    assert_flips(rho0, below_holds=False)


def test_r_g1_is_broken_exactly_below_the_safe_distance():
    # The same 4 m, through the rule: the gap 4 m ± 1 cm at two samples, the leader in the lane
    # ahead (no cut-in), so the body is keeps_safe_distance_prec, ±0.01/200.
    trace = body("R_G1", car(np.array([0.0, 2.0])), car(np.array([4.5 + 4.0 - EPS, 6.5 + 4.0 + EPS]), vx=22.0))
    assert_flips(trace, below_holds=False)
    np.testing.assert_allclose(trace, [-EPS / M200, EPS / M200], atol=1e-12)


# --------------------------------------------------------------------------- no-overtaking zone: detection_range


SIGN = (Sign("no_overtaking", 200.0),)  # zone from 200 - 50 = 150 m to the end of the road (500 m)


def test_the_zone_starts_detection_range_before_the_sign():
    rho = atom("no_overtaking_sign(ego)", car(pair(150.0)), signs=SIGN)
    assert_flips(rho, below_holds=False)
    # 10 m inside the zone: min(160 - 150, 500 - 160)/200.
    assert atom("no_overtaking_sign(ego)", car(160.0), signs=SIGN)[0] == pytest.approx(10 / M200)
    # No sign: no zone (-inf, clipped).
    assert atom("no_overtaking_sign(ego)", car(160.0))[0] == -1.0


def test_the_zone_ends_at_its_end_sign():
    signs = (Sign("no_overtaking", 200.0), Sign("no_overtaking_end", 300.0))
    rho = atom("no_overtaking_sign(ego)", car(pair(300.0)), signs=signs)
    assert_flips(rho, below_holds=True)
    assert atom("no_overtaking_sign(ego)", car(290.0), signs=signs)[0] == pytest.approx(10 / M200)


def test_r_i6_is_broken_from_detection_range_before_the_sign():
    # The ego in lane 1, 1 cm before and after the zone's start (0.2 m/s: 2 cm per sample).
    trace = body("R_I6", car(pair(150.0), y=LANE1, vx=0.2), signs=SIGN)
    assert_flips(trace, below_holds=True)
    # The body max(-no_overtaking_sign, in_rightmost_lane): just inside, the zone's -0.01/200 ...
    np.testing.assert_allclose(trace, [EPS / M200, -EPS / M200], atol=1e-12)
    # ... and deeper inside, in lane 1: in_rightmost_lane = -(4.35 - 3.5)/20.
    assert body("R_I6", car(160.0, y=LANE1), signs=SIGN)[0] == pytest.approx(-0.85 / M20)


# --------------------------------------------------------------------------- lateral (20 m)


def test_in_rightmost_lane_flips_at_the_lane_bound_and_is_scaled_by_20_m():
    # The car's right edge at 3.5 m ± 1 cm (y = 4.4 ± 0.01).
    rho = atom("in_rightmost_lane(ego)", car(0.0, y=pair(3.5 + 0.9)))
    assert_flips(rho, below_holds=True)
    np.testing.assert_allclose(rho, [EPS / M20, -EPS / M20], atol=1e-12)
    # Off centre, the nearer of the two bounds decides: at y = 1.0, min(3.5 - 0.1, 1.9 - 0) = 1.9;
    # at y = 2.5, min(3.5 - 1.6, 3.4 - 0) = 1.9.
    assert atom("in_rightmost_lane(ego)", car(0.0, y=1.0))[0] == pytest.approx(1.9 / M20)
    assert atom("in_rightmost_lane(ego)", car(0.0, y=2.5))[0] == pytest.approx(1.9 / M20)
    # Left of the road's right edge entirely: minus the gap.
    assert atom("in_rightmost_lane(ego)", car(0.0, y=-1.0))[0] == pytest.approx(-0.1 / M20)


def test_in_same_lane_flips_where_the_boxes_enter_a_shared_lane():
    # The other car's right edge at 3.5 m ± 1 cm: it reaches into the ego's lane 0, or does not.
    rho = atom("exists x: in_same_lane(ego, x)", car(0.0), car(0.0, y=pair(3.5 + 0.9)))
    assert_flips(rho, below_holds=True)
    # Reaching 1 cm into lane 0, it must move 1 cm to leave it (the other direction is 2.65 m):
    # min(2.65, 0.01). One lane apart, each is 0.85 m away from the other's lane.
    assert rho[0] == pytest.approx(EPS / M20)
    assert rho[1] == pytest.approx(-0.85 / M20)
    # Both centred in lane 0: 2.65/20 either way.
    assert atom("exists x: in_same_lane(ego, x)", car(0.0), car(30.0))[0] == pytest.approx(2.65 / M20)


def test_in_same_lane_is_the_smaller_of_the_two_distances():
    # The ego straddles lanes 0 and 1 (y = 3.6: y in [2.7, 4.5]); the other is centred in lane 0.
    # dist(ego, lane 0) = min(3.5 - 2.7, 4.5 - 0) = 0.8; dist(other, lanes 0-1) = min(7 - 0.85, 2.65) = 2.65.
    assert atom("exists x: in_same_lane(ego, x)", car(0.0, y=3.6), car(20.0))[0] == pytest.approx(0.8 / M20)
    assert atom("exists x: in_same_lane(x, ego)", car(0.0, y=3.6), car(20.0))[0] == pytest.approx(0.8 / M20)


def test_single_lane_flips_at_the_bounds_of_the_centre_lane():
    # Right edge at 3.5 ± 1 cm with the centre in lane 1 (y = 4.4 ± 0.01): inside lane 1 once past it.
    rho = atom("single_lane(ego)", car(0.0, y=pair(3.5 + 0.9)))
    assert_flips(rho, below_holds=False)
    np.testing.assert_allclose(rho, [-EPS / M20, EPS / M20], atol=1e-12)
    # Left edge at 3.5 ± 1 cm, centre in lane 0 (y = 2.6 ± 0.01).
    assert_flips(atom("single_lane(ego)", car(0.0, y=pair(3.5 - 0.9))), below_holds=True)
    # Off centre in lane 0: y = 1.0 is min(3.5 - 1.9, 0.1 - 0) = 0.1 inside; y = 2.5, min(1.6, 1.6).
    assert atom("single_lane(ego)", car(0.0, y=1.0))[0] == pytest.approx(0.1 / M20)
    assert atom("single_lane(ego)", car(0.0, y=3.0))[0] == pytest.approx(-0.4 / M20)


def test_left_of_flips_at_right_of_a_equal_to_left_of_b():
    # x's right edge at the ego's left edge (2.65 m) ± 1 cm: y = 3.55 ± 0.01.
    rho = atom("exists x: left_of(x, ego)", car(0.0), car(0.0, y=pair(2.65 + 0.9)))
    assert_flips(rho, below_holds=False)
    np.testing.assert_allclose(rho, [-EPS / M20, EPS / M20], atol=1e-12)
    # One lane to the left, level: min(4.35 - 2.65 [lat], 4.5 [lon], 4.5 [lon]) = min(1.7/20, 4.5/200).
    assert atom("exists x: left_of(x, ego)", car(0.0), car(0.0, y=LANE1))[0] == pytest.approx(4.5 / M200)
    # 2 m ahead: the ego's front and x's rear overlap by 2.5 m.
    assert atom("exists x: left_of(x, ego)", car(0.0), car(2.0, y=LANE1))[0] == pytest.approx(2.5 / M200)
    # Two lanes to the left and level: the overlap 4.5/200 = 0.0225 is less than 5.2/20 = 0.26.
    assert atom("exists x: left_of(x, ego)", car(0.0), car(0.0, y=8.75))[0] == pytest.approx(4.5 / M200)
    # The lateral part decides when x is barely left: right(x) - left(ego) = 0.1 m.
    assert atom("exists x: left_of(x, ego)", car(0.0), car(0.0, y=3.65))[0] == pytest.approx(0.1 / M20)
    # On the right it is not left of the ego (0.85 - 6.15), nor in the same lane (2.65 - 0.9 - 2.65).
    assert atom("exists x: left_of(x, ego)", car(0.0, y=LANE1), car(0.0))[0] == pytest.approx(-5.3 / M20)
    assert atom("exists x: left_of(x, ego)", car(0.0), car(0.0, y=2.0))[0] == pytest.approx(-1.55 / M20)


@pytest.mark.parametrize("ahead", [1, -1])
def test_left_of_flips_where_the_boxes_stop_overlapping_along_the_road(ahead):
    # x one lane to the left, 4.5 m ± 1 cm ahead of or behind the ego: its box leaves the ego's.
    rho = atom("exists x: left_of(x, ego)", car(0.0), car(ahead * pair(4.5), y=LANE1))
    assert_flips(rho, below_holds=True)
    np.testing.assert_allclose(rho, [EPS / M200, -EPS / M200], atol=1e-12)


# --------------------------------------------------------------------------- cut-in: lateral and angle (π)


def rotated_hy(vx, vy, length=4.5, width=1.8):
    th = math.atan2(vy, vx)
    return length / 2 * abs(math.sin(th)) + width / 2 * abs(math.cos(th))


def test_cut_in_is_decided_by_the_heading_scaled_by_pi():
    # x (centre y = 3.6, heading atan2(-1, 20): drifting right) straddles lanes 0 and 1, towards
    # the ego centred in lane 0. Its box is that of the rotated car: half width hy.
    # -single_lane(x) = -(right(x) - 3.5)/20, in_same_lane = (3.5 - right(x))/20: both
    # (3.5 - 3.6 + hy)/20 = 0.0456; towards the ego = min((3.6 - 1.75)/20, |θ|/π) = |θ|/π = 0.0159.
    th = math.atan2(1.0, 20.0)
    assert 3.5 - 3.6 + rotated_hy(20.0, -1.0) > M20 * th / math.pi  # the heading is the least
    rho = atom("exists x: cut_in(x, ego)", car(0.0), car(10.0, y=3.6, vy=-1.0))
    assert rho[0] == pytest.approx(th / math.pi)
    # The heading's sign decides: drifting right (towards the ego) cuts in, drifting left does not.
    rho = atom("exists x: cut_in(x, ego)", car(0.0), car(10.0, y=3.6, vy=-pair(0.0, 0.05)))
    assert_flips(rho, below_holds=False)
    np.testing.assert_allclose(rho, [-math.atan2(0.05, 20) / math.pi, math.atan2(0.05, 20) / math.pi], atol=1e-9)


def test_cut_in_from_the_right_moves_left():
    # Mirrored: x below the ego (ego in lane 1, x at y = 3.4 drifting left, vy > 0).
    th = math.atan2(1.0, 20.0)
    rho = atom("exists x: cut_in(x, ego)", car(0.0, y=LANE1), car(10.0, y=3.4, vy=1.0))
    assert rho[0] == pytest.approx(th / math.pi)
    rho = atom("exists x: cut_in(x, ego)", car(0.0, y=LANE1), car(10.0, y=3.4, vy=pair(0.0, 0.05)))
    assert_flips(rho, below_holds=False)


def test_cut_in_decided_by_the_lateral_offset():
    # A steep heading (vy = -10 at 20 m/s: 0.148 of π) and x's centre 0.3 m above the ego's: the
    # lateral part (3.4 - 3.1)/20 = 0.015 is the least. The ego sits high in lane 0 (y = 3.1, its
    # box [2.2, 4.0] reaching into lane 1).
    rho = atom("exists x: cut_in(x, ego)", car(0.0, y=3.1), car(10.0, y=3.4, vy=-10.0))
    hy = rotated_hy(20.0, -10.0)
    assert 3.5 - 3.4 + hy > 0.3 and math.atan2(10, 20) / math.pi > 0.3 / M20
    assert rho[0] == pytest.approx(0.3 / M20)


def test_a_car_within_its_lane_does_not_cut_in():
    # x centred in lane 1 drifting right, within its lane: single_lane(x) = (1.75 - hy)/20 > 0.
    # The ego straddles lanes 0 and 1 (y = 3.3: [2.4, 4.2]), so they share lane 1 by 0.7/20, and
    # x moves towards it: -single_lane(x) decides.
    rho = atom("exists x: cut_in(x, ego)", car(0.0, y=3.3), car(10.0, y=LANE1, vy=-0.5))
    hy = rotated_hy(20.0, -0.5)
    assert rho[0] == pytest.approx(-(1.75 - hy) / M20)
    # In lane 1 beside an ego in lane 0, not sharing its lane: in_same_lane = -(3.5 - 2.65)/20 decides.
    rho = atom("exists x: cut_in(x, ego)", car(0.0), car(10.0, y=LANE1, vy=-0.5))
    assert rho[0] == pytest.approx(-0.85 / M20)


# --------------------------------------------------------------------------- speed (69.44 m/s)


def test_drives_faster_flips_at_equal_speeds_and_is_scaled_by_69_44():
    rho = atom("exists x: drives_faster(ego, x)", car(0.0, vx=20.0 + pair(0.0)), car(30.0))
    assert_flips(rho, below_holds=False)
    assert atom("exists x: drives_faster(ego, x)", car(0.0, vx=25.0), car(30.0))[0] == pytest.approx(5 / MS)
    assert atom("exists x: drives_faster(ego, x)", car(0.0, vx=0.0), car(30.0, vx=100.0))[0] == -1.0


def test_slightly_higher_speed_ends_at_dv_slightly():
    # dv = 5.55 m/s ± 1 cm/s: still slightly faster below, too fast above.
    rho = atom("exists x: drives_with_slightly_higher_speed(ego, x)", car(0.0, vx=20.0 + pair(5.55)), car(30.0))
    assert_flips(rho, below_holds=True)
    np.testing.assert_allclose(rho, [EPS / MS, -EPS / MS], atol=1e-12)
    # And it needs to be faster at all: dv = 0 ± 1 cm/s.
    rho0 = atom("exists x: drives_with_slightly_higher_speed(ego, x)", car(0.0, vx=20.0 + pair(0.0)), car(30.0))
    assert_flips(rho0, below_holds=False)
    # dv = 2: min(2, 3.55)/69.44; dv = 4: min(4, 1.55)/69.44.
    assert atom("exists x: drives_with_slightly_higher_speed(ego, x)", car(0.0, vx=22.0), car(30.0))[0] == \
        pytest.approx(2 / MS)
    assert atom("exists x: drives_with_slightly_higher_speed(ego, x)", car(0.0, vx=24.0), car(30.0))[0] == \
        pytest.approx(1.55 / MS)


@pytest.mark.parametrize("name, threshold", [("has_congestion_velocity", 2.78),  # 10 km/h
                                             ("has_slow_moving_velocity", 8.33),  # 30 km/h
                                             ("has_queue_velocity", 16.67)])  # 60 km/h
def test_traffic_speeds_end_at_their_params(name, threshold):
    rho = atom(f"{name}(ego)", car(0.0, vx=pair(threshold)))
    assert_flips(rho, below_holds=True)
    np.testing.assert_allclose(rho, [EPS / MS, -EPS / MS], atol=1e-12)
    # At a standstill: the whole threshold, scaled.
    assert atom(f"{name}(ego)", car(0.0, vx=0.0))[0] == pytest.approx(threshold / MS)


def test_keeps_speed_limit_ends_at_130_km_h():
    rho = atom("keeps_speed_limit(ego)", car(0.0, vx=pair(36.11)))
    assert_flips(rho, below_holds=True)
    assert atom("keeps_speed_limit(ego)", car(0.0, vx=30.0))[0] == pytest.approx(6.11 / MS)


def test_r_g3_is_broken_above_the_speed_limit():
    trace = body("R_G3", car(np.array([0.0, 3.6]), vx=pair(36.11)))
    assert_flips(trace, below_holds=True)
    np.testing.assert_allclose(trace, [EPS / MS, -EPS / MS], atol=1e-12)


def queue_left(speed, ego_speed, n=4):
    """n cars in lane 1 at `speed`, 10 m apart from x = 0; the ego in lane 0 beside the last one."""
    return [car(0.0, vx=ego_speed)] + [car(10.0 * k, y=LANE1, vx=speed) for k in range(n)]


@pytest.mark.parametrize("queue", [2.0, 10.0, 16.0])
def test_r_i2_lets_the_ego_pass_a_queue_up_to_dv_slightly_faster(queue):
    # Beside the last car of a queue (three cars ahead of it in its lane), the ego may be faster
    # by up to 5.55 m/s. Body: max(-min(left_of, faster), min(in_queue..., slightly)) with the
    # traffic condition well above 0.01/69.44, so slightly decides: ±0.01/69.44.
    below = body("R_I2", *queue_left(queue, queue + 5.55 - EPS))
    above = body("R_I2", *queue_left(queue, queue + 5.55 + EPS))
    assert_flips([below[0], above[0]], below_holds=True)
    np.testing.assert_allclose([below[0], above[0]], [EPS / MS, -EPS / MS], atol=1e-12)


def test_r_i2_counts_a_queue_only_below_v_queue():
    # The left lane at 16.67 m/s ± 1 cm/s, the ego 3 m/s faster: a queue below, ordinary traffic
    # above, where passing it on the right breaks the rule. The condition has_queue_velocity decides.
    below = body("R_I2", *queue_left(16.67 - EPS, 16.67 - EPS + 3.0))
    above = body("R_I2", *queue_left(16.67 + EPS, 16.67 + EPS + 3.0))
    assert_flips([below[0], above[0]], below_holds=True)
    np.testing.assert_allclose([below[0], above[0]], [EPS / MS, -EPS / MS], atol=1e-12)


def test_r_i2_needs_three_slow_cars_ahead_of_the_one_beside():
    # Two ahead are not a queue: the ego 3 m/s faster than a slow left lane breaks the rule, by
    # min(left_of = 4.5/200, faster = 3/69.44).
    assert body("R_I2", *queue_left(2.0, 5.0, n=3))[0] == pytest.approx(-4.5 / M200)
    assert body("R_I2", *queue_left(2.0, 5.0, n=4))[0] > 0


@pytest.mark.parametrize("condition, threshold", [("in_congestion", 2.78), ("in_slow_moving_traffic", 8.33),
                                                  ("in_queue_of_vehicles", 16.67)])
def test_traffic_conditions_need_three_cars_ahead_below_their_speed(condition, threshold):
    # x, the last car of a queue of four in lane 1, 10 m apart; the three ahead at the threshold
    # ± 1 cm/s. Robustness: the third best of min(in_same_lane, in_front_of, speed part) over the others.
    for speed, holds in ((threshold - EPS, True), (threshold + EPS, False)):
        cars = [car(0.0)] + [car(10.0 * k, y=LANE1, vx=speed) for k in range(4)]
        rho = atom(f"exists x: {condition}(x) & left_of(x, ego)", *cars)[0]
        assert (rho > 0) == holds, (speed, rho)
        assert rho == pytest.approx(EPS / MS if holds else -EPS / MS)
    # 1 m/s below the threshold, the speed part 1/69.44 decides: the nearest of the three ahead
    # is 5.5/200 away (exists>=3 takes the third best), left_of is 4.5/200.
    cars = [car(0.0)] + [car(10.0 * k, y=LANE1, vx=threshold - 1.0) for k in range(4)]
    assert atom(f"exists x: {condition}(x) & left_of(x, ego)", *cars)[0] == pytest.approx(1 / MS)
    # The same speeds but only two cars ahead: the third best is the ego, not in lane 1.
    assert atom(f"exists x: {condition}(x) & left_of(x, ego)", *cars[:4])[0] < 0


# --------------------------------------------------------------------------- acceleration (10.5 m/s²)


def braking(a, T=3):
    """vx of a car braking at a [m/s²] from 25 m/s (np.gradient of vx: exactly a)."""
    return 25.0 + a * np.arange(T) * DT


def test_brakes_abruptly_beyond_a_abrupt_and_is_scaled_by_10_5():
    for a, holds in ((-2.0 - EPS, True), (-2.0 + EPS, False)):
        rho = atom("brakes_abruptly(ego)", car(0.0, vx=braking(a)))
        assert (rho > 0).all() == holds and (rho < 0).all() != holds, (a, rho)
        np.testing.assert_allclose(rho, EPS / MS2 if holds else -EPS / MS2, atol=1e-9)
    np.testing.assert_allclose(atom("brakes_abruptly(ego)", car(0.0, vx=braking(-4.0))), 2 / MS2)
    np.testing.assert_allclose(atom("brakes_abruptly(ego)", car(0.0, vx=braking(0.0))), -2 / MS2)


def test_brakes_abruptly_relative_to_the_leader():
    # The ego at -4 m/s², the leader at -2 ± 0.01 m/s²: relative -2 ∓ 0.01 against a_abrupt = -2.
    for lead, holds in ((-2.0 + EPS, True), (-2.0 - EPS, False)):
        rho = atom("exists x: brakes_abruptly_relative(ego, x)", car(0.0, vx=braking(-4.0)),
                   car(40.0, vx=braking(lead)))
        np.testing.assert_allclose(rho, EPS / MS2 if holds else -EPS / MS2, atol=1e-9)
    # Both braking at -4: the relative deceleration 0 is 2/10.5 short of abrupt.
    rho = atom("exists x: brakes_abruptly_relative(ego, x)", car(0.0, vx=braking(-4.0)), car(40.0, vx=braking(-4.0)))
    np.testing.assert_allclose(rho, -2 / MS2, atol=1e-9)


def test_r_g2_braking_with_nobody_ahead_is_unnecessary_beyond_a_abrupt():
    for a, holds in ((-2.0 + EPS, True), (-2.0 - EPS, False)):
        trace = body("R_G2", car(0.0, vx=braking(a)))
        np.testing.assert_allclose(trace, EPS / MS2 if holds else -EPS / MS2, atol=1e-9)
