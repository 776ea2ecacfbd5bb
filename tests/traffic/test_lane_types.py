"""Lane types (access ramps, the main carriageway) and R_I5 on hand-built situations.

Road: three lanes of 3.5 m (bounds 0, 3.5, 7, 10.5), lane 0 an access ramp; dt = 0.1 s; cars of
4.5 m × 1.8 m, so a car centred in lane 0 (y = 1.75) spans y in [0.85, 2.65]. Lateral scale 20 m.
"""

import json

import numpy as np
import pytest

from stlkit.errors import DataError
from stlkit.lang.compile import compile_formula
from stlkit.traffic.commonroad import lane_types
from stlkit.traffic.monitor import check
from stlkit.traffic.plaincsv import read_plain, write_plain
from stlkit.traffic.predicates import REGISTRY
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.strategies import scenario_of
from stlkit.traffic.traces import ego_trace
from stlkit.traffic.world import Road, Scenario

RULES = load_rules()
RAMP = ("accessRamp", "mainCarriageWay", "mainCarriageWay")
T = 60
t = np.arange(T) * 0.1  # [s]


def with_ramp(scenario, types=RAMP) -> Scenario:
    r = scenario.road
    return Scenario(Road(r.lane_bounds, r.x_min, r.x_max, r.signs, r.speed_limit, types), scenario.traffic,
                    scenario.source)


def entering(ego_y, ramp_x0=30.0):
    """Vehicle 2 on the ramp ramp_x0 ahead of the ego enters lane 1 after 3 s; the ego drives ego_y."""
    return scenario_of({1: {"x": 25.0 * t, "y": ego_y, "vx": 25.0},
                        2: {"x": ramp_x0 + 20.0 * t, "y": np.where(t < 3, 1.75, 5.25), "vx": 20.0}}, 0.1)


def r_i5(scenario):
    (v,) = check(scenario, RULES, ego=[1], rule_names=["R_I5"])
    return v


def test_moving_into_the_right_lane_in_front_of_an_entering_vehicle_breaks_r_i5():
    v = r_i5(with_ramp(entering(np.where(t < 2, 8.75, 5.25))))
    assert v.verdict == "violated"
    # Before the move the ego (lane 2, y in [7.85, 9.65]) is min(7 - 7.85, 9.65 - 3.5) = -0.85 m
    # from lane 1, which it will reach: !(!right_lane & F right_lane) = max(right_lane, -F right_lane)
    # = -0.85 m / 20 m.
    assert v.robustness == pytest.approx(-0.85 / 20)


def test_staying_left_of_an_entering_vehicle_keeps_r_i5():
    assert r_i5(with_ramp(entering(np.full(T, 8.75)))).verdict == "satisfied"


def test_an_entering_vehicle_behind_the_ego_does_not_matter():
    assert r_i5(with_ramp(entering(np.where(t < 2, 8.75, 5.25), ramp_x0=-40.0))).verdict == "satisfied"


def test_a_road_without_lane_types_has_no_ramp_and_r_i5_holds():
    v = r_i5(entering(np.where(t < 2, 8.75, 5.25)))
    assert v.verdict == "satisfied" and v.robustness == 1.0


@pytest.mark.parametrize("name, y, raw", [
    ("on_access_ramp", 1.75, min(3.5 - 0.85, 2.65 - 0.0)),  # centred on the ramp
    ("on_access_ramp", 5.25, max(min(3.5 - 4.35, 6.15 - 0.0), -np.inf)),  # in lane 1: 0.85 m from the ramp
    ("on_main_carriageway", 1.75, min(7.0 - 0.85, 2.65 - 3.5)),  # nearest main lane is lane 1
    ("on_main_carriageway", 8.75, min(10.5 - 7.85, 9.65 - 7.0)),
    ("main_carriageway_right_lane", 8.75, min(7.0 - 7.85, 9.65 - 3.5)),
    ("main_carriageway_right_lane", 5.25, min(7.0 - 4.35, 6.15 - 3.5)),
])
def test_the_lane_type_predicates_by_hand(name, y, raw):
    sc = with_ramp(scenario_of({1: {"x": np.zeros(3), "y": y, "vx": 20.0}}, 0.1))
    rho = compile_formula(f"{name}(ego)", 0.1, registry=REGISTRY)(ego_trace(sc, 0).trace)
    np.testing.assert_allclose(rho, np.clip(raw / 20.0, -1, 1))


def test_on_a_road_without_lane_types_every_lane_is_main_carriageway_and_none_a_ramp():
    sc = scenario_of({1: {"x": np.zeros(3), "y": 1.75, "vx": 20.0}}, 0.1)
    trace = ego_trace(sc, 0).trace
    assert (compile_formula("on_access_ramp(ego)", 0.1, registry=REGISTRY)(trace) == -1.0).all()
    np.testing.assert_allclose(compile_formula("main_carriageway_right_lane(ego)", 0.1, registry=REGISTRY)(trace),
                               2.65 / 20)


def test_lane_types_must_name_every_lane_with_a_known_kind():
    with pytest.raises(DataError, match="lane types must be one of .* for each of the 3 lanes"):
        Road((0.0, 3.5, 7.0, 10.5), 0.0, 100.0, lane_types=("accessRamp", "mainCarriageWay"))
    with pytest.raises(DataError, match="got \\['ramp', "):
        Road((0.0, 3.5, 7.0, 10.5), 0.0, 100.0, lane_types=("ramp", "mainCarriageWay", "mainCarriageWay"))


def test_the_plain_sidecar_carries_lane_types(tmp_path):
    sc = with_ramp(entering(np.full(T, 8.75)))
    write_plain(sc, tmp_path / "a.csv")
    assert read_plain(tmp_path / "a.csv").road.lane_types == RAMP
    doc = json.loads((tmp_path / "a.road.json").read_text())
    doc["lane_types"] = ["accessRamp"]
    (tmp_path / "a.road.json").write_text(json.dumps(doc))
    with pytest.raises(DataError, match="key 'lane_types': expected one of .* for each of the 3 lanes"):
        read_plain(tmp_path / "a.csv")


def test_a_commonroad_lane_is_a_ramp_or_shoulder_where_any_of_its_lanelets_is_one():
    assert lane_types([("accessRamp", "mainCarriageWay"), ("mainCarriageWay",), (), ("shoulder",)]) == \
        ("accessRamp", "mainCarriageWay", "mainCarriageWay", "shoulder")


def test_lane_types_travel_through_commonroad(tmp_path):
    pytest.importorskip("commonroad")
    from stlkit.traffic.commonroad import read_commonroad, write_commonroad

    sc = with_ramp(entering(np.full(T, 8.75)))
    sc = Scenario(sc.road, sc.traffic, {"direction": 1})
    write_commonroad([sc], tmp_path / "ramp.xml")
    (back,) = read_commonroad(tmp_path / "ramp.xml")
    assert back.road.lane_types == RAMP
