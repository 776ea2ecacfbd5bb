"""CommonRoad scenarios in and out: the carriageway, the curvilinear frame, signs, round trips, errors."""

from __future__ import annotations

import warnings

import numpy as np
import pytest

pytest.importorskip("commonroad")

from stlkit.errors import DataError, UsageError  # noqa: E402
from stlkit.traffic.commonroad import read_commonroad, write_commonroad  # noqa: E402
from stlkit.traffic.curvilinear import Frame  # noqa: E402
from stlkit.traffic.world import CHANNELS, Road, Scenario, Sign, Traffic  # noqa: E402
from tests.traffic.commonroad_build import LANE, Builder, bent_copy, circle  # noqa: E402


@pytest.fixture(scope="module")
def generated():
    """8 s of generated highD-like traffic, both directions."""
    from stlkit.traffic.generator import GeneratorConfig
    from tests.recordings import SHORT_WARM_UP, generated

    return generated(GeneratorConfig(duration=8.0, seed=3, slow_trucks=0.5, warm_up=SHORT_WARM_UP), 1)


def straight_file(tmp_path, dt=0.1):
    """Two lanes from x = 0 to 200 and two cars, as a reader of today gives them by hand."""
    b = Builder(dt=dt)
    b.road(0.0, 200.0, 2, step=50.0)
    t = np.arange(4)
    b.vehicle(7, 2, np.c_[10 + 3.0 * t, np.full(4, 1.5)], np.full(4, 0.1), np.full(4, 30.0), np.full(4, 0.5))
    b.vehicle(3, 0, np.c_[50 + 2.5 * t, np.full(4, 5.0)], np.zeros(4), np.full(4, 25.0), np.zeros(4),
              length=12.0, width=2.5, kind="truck", v_lat=np.full(4, 0.2))
    return b.write(tmp_path / "straight.xml")


def test_a_straight_scenario_is_the_traffic_computed_by_hand(tmp_path):
    [sc] = read_commonroad(straight_file(tmp_path))
    assert sc.road == Road((0.0, LANE, 2 * LANE), 0.0, 200.0)
    t = sc.traffic
    assert t.dt == 0.1 and list(t.ids) == [3, 7] and list(t.start) == [0, 2] and list(t.count) == [4, 4]
    assert list(t.vehicle_class) == ["Truck", "Car"]
    np.testing.assert_allclose(t.length, [12.0, 4.5])
    np.testing.assert_allclose(t.width, [2.5, 1.8])
    k = np.arange(4)
    expect = {"x": np.r_[50 + 2.5 * k, 10 + 3.0 * k], "y": np.r_[np.full(4, 5.0), np.full(4, 1.5)],
              "vx": np.r_[np.full(4, 25.0), np.full(4, 30 * np.cos(0.1))],
              "vy": np.r_[np.full(4, 0.2), np.full(4, 30 * np.sin(0.1))],
              "ax": np.r_[np.zeros(4), np.full(4, 0.5 * np.cos(0.1))],
              "ay": np.r_[np.zeros(4), np.full(4, 0.5 * np.sin(0.1))],
              "heading": np.r_[np.zeros(4), np.full(4, 0.1)]}
    for name, want in expect.items():
        np.testing.assert_allclose(getattr(t, name), want, rtol=0, atol=1e-12, err_msg=name)
    assert sc.source["format"] == "commonroad" and sc.source["direction"] == 1
    assert sc.source["commonroad"]["lane_types"] == [["mainCarriageWay"], ["mainCarriageWay"]]


def test_the_frame_of_an_arc_gives_its_polar_coordinates():
    radius, phi = 600.0, np.linspace(0, 0.6, 181)  # a vertex every 2 m
    frame = Frame.along(np.c_[radius * np.sin(phi), radius - radius * np.cos(phi)])
    rng = np.random.default_rng(1)
    s, d = rng.uniform(20, 340, 500), rng.uniform(-8, 12, 500)
    xy = np.c_[(radius - d) * np.sin(s / radius), radius - (radius - d) * np.cos(s / radius)]
    got_s, got_d, angle, valid = frame.project(xy)
    assert valid.all()
    np.testing.assert_allclose(got_s, s, atol=0.01)
    np.testing.assert_allclose(got_d, d, atol=0.002)
    np.testing.assert_allclose(angle, s / radius, atol=0.002)
    back, _ = frame.place(got_s, got_d)
    np.testing.assert_allclose(back, xy, atol=1e-9)
    assert not frame.project(np.array([[-60.0, 0.0]]))[3][0]  # before the line and its extension


@pytest.mark.slow  # end to end: a recording through commonroad-io's files
@pytest.mark.parametrize("radius", [500.0])
def test_a_curved_copy_gives_the_same_verdicts_and_robustness(tmp_path, generated, radius):
    from stlkit.traffic.monitor import check

    straight = generated[1]
    [flat] = read_commonroad(bent_copy(straight, tmp_path / "flat.xml", None))
    [bent] = read_commonroad(bent_copy(straight, tmp_path / "bent.xml", radius))
    assert bent.road.num_lanes == flat.road.num_lanes
    np.testing.assert_allclose(bent.road.bounds, flat.road.bounds, atol=1e-6)
    for name in ("x", "y", "vx", "heading"):
        assert np.abs(getattr(bent.traffic, name) - getattr(flat.traffic, name)).max() < 0.05, name
    egos = [int(i) for i in flat.traffic.ids[::3]]
    a = {(v.ego, v.rule): v for v in check(flat, ego=egos, rule_names=["R_G1", "R_I2"])}
    b = {(v.ego, v.rule): v for v in check(bent, ego=egos, rule_names=["R_G1", "R_I2"])}
    assert a.keys() == b.keys()
    worst = 0.0
    for key in a:
        assert a[key].verdict == b[key].verdict, key
        ra, rb = a[key].robustness, b[key].robustness
        worst = max(worst, abs(ra - rb) / max(abs(ra), 1e-3))
    print(f"curved (R = {radius:g} m) against straight: largest relative robustness difference {worst:.2e}")
    assert worst < 0.01


@pytest.mark.slow  # end to end: highD and commonroad-io files, there and back
def test_highd_to_commonroad_and_back_keeps_every_state(tmp_path, generated):
    from stlkit.traffic.highd import read_recording, write_recording

    write_recording(generated, tmp_path / "01_tracks.csv")
    highd = read_recording(tmp_path / "01_tracks.csv")
    write_commonroad(highd, tmp_path / "rec.xml")
    back = read_commonroad(tmp_path / "rec.xml")
    assert [s.source["direction"] for s in back] == [1, 2]
    for a, b in zip(highd, back):
        assert a.road.lane_bounds == b.road.lane_bounds and (a.road.x_min, a.road.x_max) == (b.road.x_min,
                                                                                              b.road.x_max)
        ta, tb = a.traffic, b.traffic
        assert np.array_equal(ta.ids, tb.ids) and np.array_equal(ta.start, tb.start)
        assert np.array_equal(ta.offsets, tb.offsets) and list(ta.vehicle_class) == list(tb.vehicle_class)
        for name in ("x", "y", "vx", "vy", "ax", "ay"):
            assert np.abs(getattr(ta, name) - getattr(tb, name)).max() < 1e-5, name
        np.testing.assert_array_equal(ta.length, tb.length)
    write_recording(back, tmp_path / "02_tracks.csv")
    again = read_recording(tmp_path / "02_tracks.csv")
    for a, b in zip(highd, again):  # highD's 0.01: a recorded box may differ by one step (docs/commonroad.md)
        for name in CHANNELS:
            assert np.abs(getattr(a.traffic, name) - getattr(b.traffic, name)).max() <= 0.0051, name
        assert np.abs(a.traffic.box - b.traffic.box).max() <= 0.0101


def test_signs_and_the_speed_limit_are_written_and_read(tmp_path):
    road = Road((0.0, 3.75, 7.5), 0.0, 400.0, (Sign("no_overtaking", 120.0), Sign("no_overtaking_end", 300.0)), 27.78)
    t = Traffic.from_dense(0.2, np.array([1]), np.ones((1, 3), bool), np.array([4.0]), np.array([1.8]),
                           x=np.array([[10.0, 16.0, 22.0]]), y=np.full((1, 3), 2.0), vx=np.full((1, 3), 30.0),
                           vy=np.zeros((1, 3)), ax=np.zeros((1, 3)), ay=np.zeros((1, 3)),
                           heading=np.zeros((1, 3)))
    write_commonroad([Scenario(road, t, {"direction": 1})], tmp_path / "signs.xml")
    [back] = read_commonroad(tmp_path / "signs.xml")
    assert back.road.signs == road.signs and back.road.speed_limit == pytest.approx(27.78)
    assert back.source["recording_meta"]["speedLimit"] == pytest.approx(27.78)
    with pytest.raises(UsageError, match="already exists"):
        write_commonroad([Scenario(road, t, {})], tmp_path / "signs.xml")


def test_german_signs_on_lanelets_set_zones_and_limit(tmp_path):
    b = Builder()
    b.lanelet(1, [[0, 0], [100, 0]], [[0, LANE], [100, LANE]], successor=[2])
    b.lanelet(2, [[100, 0], [300, 0]], [[100, LANE], [300, LANE]], predecessor=[1], successor=[3])
    b.lanelet(3, [[300, 0], [500, 0]], [[300, LANE], [500, LANE]], predecessor=[2])
    b.sign(50, "NO_OVERTAKING_START", {2}, [100.0, -1.0])
    b.sign(51, "NO_OVERTAKING_END", {3}, [300.0, -1.0])
    b.sign(52, "MAX_SPEED", {1}, [0.0, -1.0], [33.33])
    b.sign(53, "MAX_SPEED", {3}, [300.0, -1.0], [22.22])
    b.vehicle(9, 0, np.c_[[20.0, 23.0], [1.5, 1.5]], [0.0, 0.0], [30.0, 30.0], [0.0, 0.0])
    [sc] = read_commonroad(b.write(tmp_path / "g.xml"))
    assert sc.road.signs == (Sign("no_overtaking", 100.0), Sign("no_overtaking_end", 300.0))
    assert sc.road.speed_limit == pytest.approx(22.22)  # the strictest
    assert sc.source["commonroad"]["speed_limits"] == [[0.0, pytest.approx(33.33)], [300.0, pytest.approx(22.22)]]
    assert sc.source["commonroad"]["reference_lanelets"] == [1, 2, 3]


def test_an_access_ramp_is_a_lane_of_its_own_type(tmp_path):
    b = Builder()
    b.road(0.0, 300.0, 2, first_id=10, step=100.0)
    b.lanelet(5, [[100, -3.0], [200, -3.0]], [[100, 0], [200, 0]], types=("accessRamp",), adjacent_left=10,
              adjacent_left_same_direction=True)
    b.vehicle(1, 0, np.c_[[120.0, 121.0], [-1.5, -1.4]], [0.0, 0.0], [20.0, 20.0], [0.0, 0.0])
    [sc] = read_commonroad(b.write(tmp_path / "ramp.xml"))
    assert sc.road.num_lanes == 3
    np.testing.assert_allclose(sc.road.bounds, [-3.0, 0.0, LANE, 2 * LANE])
    assert sc.source["commonroad"]["lane_types"][0] == ["accessRamp"]
    assert sc.source["commonroad"]["reference_lane"] == 1
    assert sc.road.lane_of(sc.traffic.y)[0] == 0


def test_two_directions_are_two_scenarios_and_static_obstacles_stand(tmp_path):
    b = Builder()
    b.road(0.0, 200.0, 2, first_id=10, step=100.0)
    b.lanelet(30, [[200, 12.0], [0, 12.0]], [[200, 8.5], [0, 8.5]])  # the other way, left of the first
    b.vehicle(1, 0, np.c_[[10.0, 13.0, 16.0], [1.7] * 3], [0.0] * 3, [30.0] * 3, [0.0] * 3)
    b.vehicle(2, 1, np.c_[[150.0, 147.0], [10.0, 10.0]], [np.pi, np.pi], [30.0, 30.0], [0.0, 0.0])
    b.static(3, [60.0, 5.0], 0.0)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        first, second = read_commonroad(b.write(tmp_path / "two.xml"))
    assert list(first.traffic.ids) == [1, 3] and list(second.traffic.ids) == [2]
    np.testing.assert_allclose(second.traffic.x, [-150.0, -147.0])  # s = p · t0 along -x
    np.testing.assert_allclose(second.traffic.y, [2.0, 2.0])
    np.testing.assert_allclose(second.traffic.vx, [30.0, 30.0])
    np.testing.assert_allclose(second.traffic.heading, [0.0, 0.0], atol=1e-12)
    k = first.traffic.index_of(3)
    assert first.traffic.count[k] == 3 and np.all(first.traffic.vx[first.traffic.offsets[k]:] == 0)


def test_a_circle_becomes_its_bounding_rectangle_with_a_warning(tmp_path):
    b = Builder()
    b.road(0.0, 100.0, 1)
    b.vehicle(4, 0, np.c_[[10.0, 11.0], [1.5, 1.5]], [0.0, 0.0], [10.0, 10.0], [0.0, 0.0], shape=circle(1.0))
    with pytest.warns(UserWarning, match="bounding rectangle"):
        [sc] = read_commonroad(b.write(tmp_path / "c.xml"))
    assert sc.traffic.length[0] == 2.0 and sc.traffic.width[0] == 2.0


# --------------------------------------------------------------------------- bad input


def _text(tmp_path, name, text):
    path = tmp_path / name
    path.write_text(text, encoding="utf-8")
    return str(path)


def test_bad_files_are_located_errors(tmp_path):
    good = open(straight_file(tmp_path), encoding="utf-8").read()
    cases = {
        "not XML": ("junk.xml", "this is not xml <", r"junk\.xml:1:\d+: not XML"),
        "root": ("root.xml", "<scenario/>", r"root element is <scenario>; expected <commonRoad>"),
        "version": ("old.xml", good.replace('commonRoadVersion="2020a"', 'commonRoadVersion="2018b"'),
                    "2020a and later"),
        "no lanelets": ("empty.xml", '<commonRoad timeStepSize="0.1" commonRoadVersion="2020a"/>',
                        "no <lanelet>"),
        "no trajectory": ("notraj.xml", good.replace(good[good.index("<trajectory>"):
                                                          good.index("</trajectory>") + 13], ""),
                          r"dynamic obstacle 7: expected a <trajectory>"),
    }
    for what, (name, text, message) in cases.items():
        with pytest.raises(DataError, match=message) as err:
            read_commonroad(_text(tmp_path, name, text))
        assert "\n" not in str(err.value), what
        assert name in str(err.value), what


def test_a_position_off_the_reference_line_names_obstacle_and_time_step(tmp_path):
    b = Builder()
    b.road(0.0, 100.0, 1)
    b.vehicle(8, 5, np.c_[[90.0, 140.0, 170.0], [1.5] * 3], [0.0] * 3, [30.0] * 3, [0.0] * 3)
    with pytest.raises(DataError, match=r"off\.xml: obstacle 8, time step 7: its position \(170\.00, 1\.50\) lies "
                                        r"outside the reference line's valid range"):
        read_commonroad(b.write(tmp_path / "off.xml"))


def test_without_commonroad_io_the_error_says_what_to_install(monkeypatch, tmp_path):
    import sys

    path = straight_file(tmp_path)
    for name in [m for m in sys.modules if m == "commonroad" or m.startswith("commonroad.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "commonroad", None)
    with pytest.raises(UsageError, match=r"pip install 'stlkit\[commonroad\]'"):
        read_commonroad(path)
    from stlkit.cli import main

    assert main(["check", path]) == 2
