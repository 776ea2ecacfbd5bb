"""The interstate rules on hand-built situations, with robustness worked out by hand.

Road: three lanes of 3.5 m (bounds 0, 3.5, 7, 10.5), dt = 0.1 s; cars 4.5 m x 1.8 m, so a car
centred in lane 0 (y = 1.75) and heading along the road spans y in [0.85, 2.65]; a car with a
heading occupies the bounding box of its rotated rectangle. Scales: longitudinal /200 m, lateral /20 m,
speed /69.44 m/s.
"""

import numpy as np
import pytest

from stlkit.testing import scenario_of
from stlkit.traffic.monitor import check
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.world import Sign, extents

DT = 0.1
RULES = load_rules()


def verdict(scenario, rule, ego=1):
    (v,) = check(scenario, RULES, ego=[ego], rule_names=[rule])
    return v


def t_axis(T):
    return np.arange(T) * DT


def quintic(share):
    share = np.clip(share, 0.0, 1.0)
    return 10 * share ** 3 - 15 * share ** 4 + 6 * share ** 5


def lane_change(t, t0, duration, y0, y1):
    """y and vy of a smooth lane change from y0 to y1 over [t0, t0 + duration]."""
    s = np.clip((t - t0) / duration, 0, 1)
    ds = np.where((t > t0) & (t < t0 + duration), (30 * s ** 2 - 60 * s ** 3 + 30 * s ** 4) / duration, 0.0)
    return y0 + (y1 - y0) * quintic(s), (y1 - y0) * ds


# --------------------------------------------------------------------- R_G1


def test_tailgater_that_falls_back():
    # Ego at 20 m/s, leader at 22 m/s, 1 m bumper to bumper at t = 0: the gap g = 1 + 2t grows.
    # d_safe = 20²/21 - 22²/21 + 20 * 0.4 = 4 m. No cut-in: !O(...) = single_lane(leader) = 0.85/20.
    # Body = max(-min(0.1325, g/200, 0.0425), (g - 4)/200) = max(-g/200, (g - 4)/200) for g < 8.5,
    # lowest at g = 2 (t = 0.5 s): -0.01; violated while g < 4, i.e. samples 0..14.
    T = 40
    t = t_axis(T)
    sc = scenario_of({1: {"x": 20 * t, "y": 1.75, "vx": 20.0},
                      2: {"x": 5.5 + 22 * t, "y": 1.75, "vx": 22.0}}, DT)
    v = verdict(sc, "R_G1")
    assert v.robustness == pytest.approx(-0.01)
    assert v.first_violation_frame == 0
    np.testing.assert_array_equal(np.flatnonzero(v.trace < 0), np.arange(15))
    g = 1 + 2 * t
    np.testing.assert_allclose(v.trace[:40], np.maximum(-g / 200, (g - 4) / 200)[:40], atol=1e-12)


def cut_in_scene(ego_brakes: bool):
    """A car changes from lane 1 into the ego's lane 0 with 3 m to spare, both at 20 m/s."""
    T = 80
    t = t_axis(T)
    y, vy = lane_change(t, 1.0, 3.0, 5.25, 1.75)
    # Its box is the bounding box of the car rotated by its heading: half width hy.
    _, hy = extents(4.5, 1.8, np.arctan2(vy, 20.0))
    entered = int(np.flatnonzero(y - hy < 3.5)[0])  # first sample its box overlaps lane 0
    v_ego = np.full(T, 20.0)
    if ego_brakes:  # the ego falls back within the 3 s the cut-in grants it: to 15 m/s within 1 s
        v_ego = np.where(t > entered * DT, np.maximum(15.0, 20.0 - 5.0 * (t - entered * DT)), 20.0)
    x_ego = np.concatenate([[0.0], np.cumsum(v_ego[:-1]) * DT])
    sc = scenario_of({1: {"x": x_ego, "y": 1.75, "vx": v_ego},
                      2: {"x": 7.5 + 20 * t, "y": y, "vx": 20.0, "vy": vy}}, DT)
    return sc, entered


def test_cut_in_recovered_within_3_s_is_excused():
    sc, entered = cut_in_scene(ego_brakes=True)
    v = verdict(sc, "R_G1")
    assert v.satisfied, v.first_violation_frame


def test_cut_in_not_recovered_is_violated_once_3_s_have_passed():
    # The cut-in starts at `entered`; O[0, 3 s] still sees it up to entered + 30 samples.
    sc, entered = cut_in_scene(ego_brakes=False)
    v = verdict(sc, "R_G1")
    assert v.first_violation_frame == entered + 31
    # From then on: gap 3 m, d_safe = 20 * 0.4 = 8 m. The body max(-min(same lane, in front 3/200,
    # no recent cut-in), keeps_safe_distance -5/200) is decided by the antecedent: -3/200.
    assert v.robustness == pytest.approx(-3 / 200)


# --------------------------------------------------------------------- R_I2


def test_passing_a_slower_car_on_its_right_is_violated():
    # The ego (lane 0, 30 m/s) passes a car in lane 1 at 25 m/s; r = 10.25 - 5t is the car's lead.
    # left_of = min(1.7/20, (4.5 - |r|)/200); faster = 5/69.44; no queue, so the body is
    # -min(left_of, faster), lowest at r = 0 (t = 2.05 s, between samples: at t = 2.0 |r| = 0.25).
    T = 50
    t = t_axis(T)
    sc = scenario_of({1: {"x": 30 * t, "y": 1.75, "vx": 30.0},
                      2: {"x": 10.25 + 25 * t, "y": 5.25, "vx": 25.0}}, DT)
    v = verdict(sc, "R_I2")
    assert v.first_violation_frame == 12  # |r| < 4.5 from t = 1.2 s
    assert v.robustness == pytest.approx(-(4.5 - 0.25) / 200)


def queue_scene(ego_speed: float):
    """A congested left lane: six cars at 2 m/s, 10 m apart; the ego passes them in lane 0."""
    T = 50
    t = t_axis(T)
    vehicles = {1: {"x": 0.0 + ego_speed * t, "y": 1.75, "vx": ego_speed}}
    for i, x0 in enumerate([20, 30, 40, 50, 60, 70], start=2):
        vehicles[i] = {"x": x0 + 2.0 * t, "y": 5.25, "vx": 2.0}
    return scenario_of(vehicles, DT)


def test_passing_a_congested_left_lane_slowly_is_allowed():
    v = verdict(queue_scene(ego_speed=5.0), "R_I2")  # 3 m/s faster: within 5.55 m/s
    assert v.satisfied


def test_passing_a_congested_left_lane_fast_is_violated():
    # 13 m/s faster; the rear car of the queue (lead r = 20 - 13t) is beside the ego from t = 1.2 s.
    v = verdict(queue_scene(ego_speed=15.0), "R_I2")
    assert v.first_violation_frame == 12


# --------------------------------------------------------------------- R_I6

SIGN = (Sign("no_overtaking", 200.0),)  # zone [150, 500] with detection_range 50 m


def test_staying_right_through_a_no_overtaking_zone():
    T = 100
    t = t_axis(T)
    sc = scenario_of({1: {"x": 100 + 20 * t, "y": 1.75, "vx": 20.0}}, DT, signs=SIGN)
    v = verdict(sc, "R_I6")
    # Inside the zone the body is in_rightmost_lane = min(3.5 - 0.85, 2.65 - 0)/20 = 0.1325.
    assert v.robustness == pytest.approx(0.1325)


def test_leaving_the_left_lane_too_late():
    T = 100
    t = t_axis(T)
    y, vy = lane_change(t, 3.5, 3.0, 5.25, 1.75)  # starts at x = 170, 20 m inside the zone
    sc = scenario_of({1: {"x": 100 + 20 * t, "y": y, "vx": 20.0, "vy": vy}}, DT, signs=SIGN)
    v = verdict(sc, "R_I6")
    assert v.first_violation_frame == 26  # x = 150 at sample 25, where the body is exactly 0
    assert v.robustness == pytest.approx(-0.85 / 20)  # in lane 1: dist to lane 0 is -(4.35 - 3.5)


def test_no_sign_means_no_zone():
    T = 20
    t = t_axis(T)
    sc = scenario_of({1: {"x": 100 + 20 * t, "y": 5.25, "vx": 20.0}}, DT)
    assert verdict(sc, "R_I6").robustness == pytest.approx(1.0)


def test_explain_names_the_vehicle_and_the_predicate_values():
    T = 40
    t = t_axis(T)
    sc = scenario_of({1: {"x": 20 * t, "y": 1.75, "vx": 20.0},
                      2: {"x": 5.5 + 22 * t, "y": 1.75, "vx": 22.0},
                      3: {"x": 60 + 20 * t, "y": 8.75, "vx": 20.0}}, DT)
    (v,) = check(sc, RULES, ego=[1], rule_names=["R_G1"], explain=True)
    # The gap of 1 + 2t m [t in s] stays short of the safe distance of 4 m; the robustness is
    # max(-in_front_of, keeps_safe_distance_prec), lowest at t = 0.5 s, where both are 2 m / 200 m short.
    assert v.first_violation_frame == 0 and v.worst_frame == 5
    assert v.culprit["vehicle"] == 2 and v.culprit["frame"] == 5
    assert v.culprit["decided_by"] == "keeps_safe_distance_prec(ego, x)"
    p = v.culprit["atoms"]
    assert p["in_front_of(ego, x)"] == pytest.approx(2 / 200)
    assert p["keeps_safe_distance_prec(ego, x)"] == pytest.approx((2 - 4) / 200)
    assert p["in_same_lane(ego, x)"] == pytest.approx(0.1325)


# --------------------------------------------------------------------- R_G2 (optional)


def braking_scene(leader_braking: float | None):
    """The ego brakes at 4 m/s² from 25 m/s; a leader 40 m ahead brakes too (or there is none)."""
    T = 30
    t = t_axis(T)
    vehicles = {1: {"x": 25 * t - 2 * t ** 2, "y": 1.75, "vx": 25 - 4 * t}}
    if leader_braking is not None:
        vehicles[2] = {"x": 44.5 + 25 * t - leader_braking / 2 * t ** 2, "y": 1.75, "vx": 25 - leader_braking * t}
    return scenario_of(vehicles, DT)


def test_braking_with_nobody_ahead_is_unnecessary():
    # ax = -4 (np.gradient of vx, exact for a linear ramp): brakes_abruptly = (-2 + 4)/10.5.
    v = verdict(braking_scene(None), "R_G2")
    assert v.first_violation_frame == 0
    assert v.robustness == pytest.approx(-2 / 10.5)


def test_braking_with_the_leader_is_necessary():
    assert verdict(braking_scene(4.0), "R_G2").satisfied  # relative deceleration 0


def test_braking_much_harder_than_a_far_leader_is_unnecessary():
    # Leader 40 m ahead at 0.5 m/s²: the ego keeps a safe distance and brakes 3.5 m/s² harder.
    assert not verdict(braking_scene(0.5), "R_G2").satisfied
