"""highway-env's frame (y down, lane 0 leftmost) into stlkit's (y left, lane 0 rightmost)."""

import numpy as np
import pytest

from stlkit.envs.highway_frame import road_frame, signs_of, to_road_frame, vehicle_rows
from tests.envs.conftest import highway


def test_the_road_is_mirrored_about_its_right_edge():
    env = highway("highway-v0", lanes_count=3)
    env.reset(seed=0)
    frame = road_frame(env.unwrapped.road, signs_of((300.0, 600.0)), speed_limit=25.0)
    road = frame.road
    # highway-env lanes have centres y = 0, 4, 8 and width 4: the right edge is at y = 10.
    assert frame.y0 == 10.0 and road.lane_bounds == (0.0, 4.0, 8.0, 12.0)
    assert (road.x_min, road.x_max) == (0.0, 10000.0) and road.speed_limit == 25.0
    assert [(s.kind, s.x) for s in road.signs] == [("no_overtaking", 300.0), ("no_overtaking_end", 600.0)]
    # highway-env lane 0 (y = 0, its leftmost) is stlkit lane 2 (the leftmost of three); lane 2 the rightmost.
    for hw_lane, y_hw in enumerate((0.0, 4.0, 8.0)):
        y = to_road_frame(np.array([0.0]), np.array([y_hw]), 0.0, 0.0, 0.0, frame.y0)["y"]
        assert road.lane_of(y)[0] == frame.lane(hw_lane) == 2 - hw_lane


def test_a_vehicle_turning_to_its_left_has_a_positive_heading_and_moves_to_positive_y():
    # In highway-env a driver's left is -y, so steering left makes the heading negative.
    c = to_road_frame(np.array([5.0]), np.array([8.0]), np.array([-0.1]), np.array([20.0]), np.array([2.0]), 10.0)
    assert c["x"][0] == 5.0 and c["y"][0] == 2.0
    assert c["heading"][0] == pytest.approx(0.1)
    assert c["vx"][0] == pytest.approx(20 * np.cos(0.1)) and c["vy"][0] == pytest.approx(20 * np.sin(0.1))
    assert c["ax"][0] == pytest.approx(2 * np.cos(0.1)) and c["ay"][0] == pytest.approx(2 * np.sin(0.1))


def test_a_lane_change_to_the_left_in_highway_env_raises_the_stlkit_lane():
    env = highway(lanes_count=3, vehicles_count=0)
    env.reset(seed=0)
    u = env.unwrapped
    frame = road_frame(u.road)
    lanes = []
    for action in (0, 1, 1, 0, 1, 1):  # LANE_LEFT, IDLE, IDLE, ...
        env.step(action)
        rows = vehicle_rows([u.vehicle])
        y = frame.snapshot(np.array([1]), rows).y
        lanes.append(int(frame.road.lane_of(y)[0]))
        assert frame.lane(u.vehicle.lane_index[2]) == lanes[-1]
    assert lanes[0] >= 0 and lanes[-1] == min(lanes[0] + 2, 2) and sorted(lanes) == lanes


@pytest.mark.parametrize("name", ["merge-v0", "roundabout-v0", "two-way-v0"])
def test_roads_that_are_not_one_straight_carriageway_are_refused(name):
    env = highway(name)
    env.reset(seed=0)
    with pytest.raises(ValueError, match="RuleMonitor needs"):
        road_frame(env.unwrapped.road)


def test_signs_are_given_as_stlkit_check_takes_them():
    assert [(s.kind, s.x) for s in signs_of(250)] == [("no_overtaking", 250.0)]
    assert len(signs_of([(100, 200), 400])) == 3
    with pytest.raises(ValueError, match="after the sign"):
        signs_of((200, 100))
