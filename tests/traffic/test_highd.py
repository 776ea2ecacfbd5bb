"""highD I/O: round trips, the road-frame transform, the derived columns, and every validation error."""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from stlkit.errors import DataError, StlError
from stlkit.traffic.highd import lay_out, read_recording, recording_tables, write_recording
from stlkit.traffic.world import Road, Scenario, Traffic
from tests.examples import examples
from tests.traffic.fixtures import highd_tables, set_cell, straight_scenarios, write_highd

NAMES = ("tracks", "tracksMeta", "recordingMeta")


def files(tracks: Path) -> dict[str, str]:
    return {n: tracks.with_name(tracks.name.replace("tracks", n)).read_text() for n in NAMES}


def values(tracks: Path) -> dict[str, pd.DataFrame]:
    return {n: pd.read_csv(tracks.with_name(tracks.name.replace("tracks", n)), dtype={"month": str}) for n in NAMES}


# --- round trips -------------------------------------------------------------------------------

def test_read_then_write_keeps_every_value(tmp_path):
    original = write_highd(tmp_path / "in")
    copy = tmp_path / "out" / "01_tracks.csv"
    write_recording(read_recording(original), copy)
    for n in NAMES:
        pd.testing.assert_frame_equal(values(copy)[n], values(original)[n], check_exact=True)
    assert files(copy) == files(original)  # written the way highD writes it, so byte for byte too


def test_read_then_write_keeps_values_with_more_decimals(tmp_path):
    t = highd_tables()
    t["tracks"]["x"] += 0.001  # three decimals
    t["tracks"]["thw"] = 0.1234
    folder = tmp_path / "in"
    folder.mkdir()
    for n, df in t.items():
        df.to_csv(folder / f"01_{n}.csv", index=False, float_format="%.4f", lineterminator="\n")
    copy = tmp_path / "out" / "01_tracks.csv"
    write_recording(read_recording(folder / "01_tracks.csv"), copy)
    for n in NAMES:
        pd.testing.assert_frame_equal(values(copy)[n], values(folder / "01_tracks.csv")[n], check_exact=True)


def test_generated_write_read_write_is_byte_identical(tmp_path):
    first, second = tmp_path / "a" / "03_tracks.csv", tmp_path / "b" / "03_tracks.csv"
    scenarios = straight_scenarios(seed=1)
    write_recording(scenarios, first)
    read = read_recording(first)
    write_recording(read, second)
    assert files(second) == files(first)
    for s, r in zip(scenarios, read):  # what was read is what was written, to the file's 0.01 m
        np.testing.assert_array_equal(r.traffic.ids, s.traffic.ids)
        np.testing.assert_array_equal(r.traffic.start, s.traffic.start)
        np.testing.assert_allclose(r.traffic.x, s.traffic.x, atol=0.0076)  # x, width each rounded
        np.testing.assert_allclose(r.traffic.y, s.traffic.y, atol=0.0076)
        np.testing.assert_allclose(r.traffic.vx, s.traffic.vx, atol=0.0051)
        assert r.road.num_lanes == s.road.num_lanes and (r.road.x_min, r.road.x_max) == (0.0, 420.0)
        np.testing.assert_allclose(r.road.bounds, s.road.bounds, atol=0.011)


def test_derived_columns_of_a_written_file_are_those_its_trajectories_give(tmp_path):
    path = tmp_path / "01_tracks.csv"
    write_recording(straight_scenarios(seed=2), path)
    read = read_recording(path)
    kept, computed = recording_tables(read), recording_tables(read, recompute=True)
    for a, b in zip(kept[:3], computed[:3]):
        pd.testing.assert_frame_equal(a, b, check_exact=True)


def test_a_changed_trajectory_gets_derived_columns_computed(tmp_path):
    read = read_recording(write_highd(tmp_path))
    s2 = read[1]
    moved = dataclasses.replace(s2.traffic, x=s2.traffic.x + 0.5)
    tables = recording_tables([read[0], dataclasses.replace(s2, traffic=moved)])
    rows = tables.tracks.set_index(["id", "frame"])
    # The file's own (made-up) columns have vehicle 2 ahead of vehicle 1 in its lane; recomputed,
    # vehicle 2 drives in the lane to its left (laneId 5 against 6), wholly ahead.
    assert rows.loc[(1, 3), "dhw"] == 0 and rows.loc[(1, 3), "precedingId"] == 0
    assert rows.loc[(1, 3), "leftPrecedingId"] == 2 and rows.loc[(2, 3), "rightFollowingId"] == 1
    assert rows.loc[(1, 1), "frontSightDistance"] == 420 - (10.5 + 4.5)
    assert tables.tracks_meta.set_index("id").loc[1, "minDHW"] == -1  # the file says 12.34
    # Direction 1 is as read, so it keeps the file's columns, which say nothing of vehicle 4 beside vehicle 3.
    assert rows.loc[(3, 5), "leftPrecedingId"] == 0
    again = recording_tables(read, recompute=True).tracks.set_index(["id", "frame"])
    assert again.loc[(3, 5), "leftPrecedingId"] == 4


def test_one_direction_writes_and_reads_alone(tmp_path):
    only = [s for s in read_recording(write_highd(tmp_path / "in")) if s.source["direction"] == 2]
    path = tmp_path / "out" / "01_tracks.csv"
    write_recording(only, path)
    again = read_recording(path)
    assert [s.source["direction"] for s in again] == [2]
    meta = values(path)["recordingMeta"]
    assert meta["numVehicles"].iat[0] == 2 and meta["upperLaneMarkings"].iat[0] == "8.51;12.59;16.43"


# --- the road frame -----------------------------------------------------------------------------

def test_direction_2_centre_and_lanes(tmp_path):
    s = read_recording(write_highd(tmp_path))[1]
    assert s.source["direction"] == 2
    assert s.road.lane_bounds == (0.0, 3.84, 7.8)  # 28.80 - (28.80, 24.96, 21.00)
    t = s.traffic
    k = t.index_of(1)  # x = 10, y = 25.90, width 4.50, height 2.00, xVelocity 30 at frame 1
    r = t.offsets[k]
    assert t.start[k] == 0 and t.dt == pytest.approx(0.04)
    assert t.x[r] == pytest.approx(12.25) and t.y[r] == pytest.approx(28.80 - 26.90)
    assert s.road.lane_of(t.y[r]) == 0  # the bottom lane is the rightmost lane of direction 2
    assert t.vx[r] == 30.0 and t.vy[r + 1] == pytest.approx(-0.01)  # y pointed down, road y to the left
    assert t.length[k] == 4.5 and t.width[k] == 2.0 and t.vehicle_class[k] == "Car"
    assert s.road.lane_of(t.y[t.offsets[t.index_of(2)]]) == 1


def test_direction_1_is_mirrored(tmp_path):
    s = read_recording(write_highd(tmp_path))[0]
    assert s.source["direction"] == 1
    assert s.road.lane_bounds == (0.0, 4.08, 7.92)  # (8.51, 12.59, 16.43) - 8.51
    t = s.traffic
    k = t.index_of(3)  # x = 400, y = 9.60, width 4.20, height 1.90, xVelocity -32 at frame 1
    r = t.offsets[k]
    assert t.x[r] == pytest.approx(420.0 - 402.1)  # the section [0, 420] maps onto itself
    assert t.x[r + 1] > t.x[r] and t.vx[r] == 32.0 and t.heading[r] == pytest.approx(0.0, abs=1e-3)
    assert t.y[r] == pytest.approx(10.55 - 8.51)
    assert t.ax[r] == -0.3 and t.vy[r + 1] == pytest.approx(0.01)  # mirrored along x only
    assert s.road.lane_of(t.y[r]) == 0  # the top lane is the rightmost lane of direction 1
    assert s.road.lane_of(t.y[t.offsets[t.index_of(4)]]) == 1
    assert t.start[t.index_of(4)] == 4  # initialFrame 5


def test_source_holds_the_recording(tmp_path):
    path = write_highd(tmp_path)
    s = read_recording(path)[0]
    src = s.source
    assert src["format"] == "highd" and src["direction"] == 1 and src["recording_id"] == 1
    assert src["tracks_path"] == str(path)
    assert src["recording_meta"]["month"] == "09.2017" and src["recording_meta"]["speedLimit"] == -1.0
    assert src["recording_meta"]["upperLaneMarkings"] == "8.51;12.59;16.43"
    h = src["highd"]
    assert h["upper_markings"] == [8.51, 12.59, 16.43] and h["x_range"] == [0.0, 420.0]
    assert (h["x_ref"], h["y_ref"]) == (420.0, 8.51) and h["directions"] == [1, 2]
    np.testing.assert_array_equal(h["tracks_meta"]["minDHW"], [-1.0, -1.0])
    assert s.road.speed_limit is None


def test_the_section_falls_back_to_the_vehicles_extent(tmp_path):
    t = highd_tables()
    t["tracks"][["frontSightDistance", "backSightDistance"]] = 0.0
    s = read_recording(write_highd(tmp_path, t))[1]
    assert (s.road.x_min, s.road.x_max) == (10.0, 404.2)  # min x; max x + width (vehicle 3 at 400, 4.2 long)


def test_speed_limit_and_meta_fields_pass_through(tmp_path):
    t = highd_tables()
    t["recordingMeta"]["speedLimit"] = 33.33
    read = read_recording(write_highd(tmp_path / "in", t))
    assert read[0].road.speed_limit == 33.33
    out = tmp_path / "out" / "01_tracks.csv"
    write_recording(read, out)
    assert values(out)["recordingMeta"]["speedLimit"].iat[0] == 33.33


# --- derived columns, computed -------------------------------------------------------------------

LANE = 3.75


def one_frame(direction: int, cars: list[tuple[int, int, float, float]]) -> Scenario:
    """Cars (id, lane, x [m], vx [m/s]) of length 4 m at one sample, on a 3-lane road."""
    road = Road((0.0, LANE, 2 * LANE, 3 * LANE), 0.0, 420.0)
    n = len(cars)
    ids, lane, x, v = (np.array(c) for c in zip(*cars))
    traffic = Traffic(dt=0.04, ids=ids, start=np.full(n, 5), offsets=np.arange(n + 1), x=x.astype(float),
                      y=road.centres[lane], vx=v.astype(float), vy=np.zeros(n), ax=np.zeros(n), ay=np.zeros(n),
                      heading=np.zeros(n), length=np.full(n, 4.0), width=np.full(n, 2.0),
                      vehicle_class=np.array(["Car"] * n, dtype=object))
    return Scenario(road, traffic, {"direction": direction})


@pytest.mark.parametrize("direction", [1, 2])
def test_neighbours_gaps_and_times_by_hand(direction):
    cars = [(1, 1, 100.0, 30.0),  # ego, middle lane
            (2, 1, 130.0, 25.0),  # ahead in its lane, slower
            (3, 2, 102.0, 33.0),  # left, overlapping the ego
            (4, 2, 150.0, 30.0),  # left, ahead
            (5, 2, 60.0, 30.0),  # left, behind
            (6, 0, 96.0, 30.0),  # right, touching the ego's rear: following, not alongside
            (7, 1, 80.0, 20.0)]  # behind in its lane, slower: no ttc
    tracks = recording_tables([one_frame(direction, cars)]).tracks.set_index("id")
    ego = tracks.loc[1]
    assert (ego.precedingId, ego.followingId) == (2, 7)
    assert (ego.leftPrecedingId, ego.leftAlongsideId, ego.leftFollowingId) == (4, 3, 5)
    assert (ego.rightPrecedingId, ego.rightAlongsideId, ego.rightFollowingId) == (0, 0, 6)
    assert ego.dhw == 26.0 and ego.thw == pytest.approx(26 / 30, abs=0.005)
    assert ego.ttc == pytest.approx(26 / 5, abs=0.005)
    assert ego.precedingXVelocity == (25.0 if direction == 2 else -25.0)  # highD's sign of x
    assert ego.frontSightDistance == 420 - 102 and ego.backSightDistance == 98
    assert tracks.loc[3].rightAlongsideId == 1 and tracks.loc[6].leftFollowingId == 7
    assert tracks.loc[6].leftPrecedingId == 1 and tracks.loc[7].ttc == 0 and tracks.loc[7].precedingId == 1
    # laneId counts the markings above the centre: direction 1 has the top lanes 2, 3, 4 and
    # direction 2 the lanes 6, 7, 8 below the median, both numbered from their rightmost lane.
    lanes = {1: {0: 2, 1: 3, 2: 4}, 2: {0: 8, 1: 7, 2: 6}}[direction]
    assert tracks.loc[[1, 3, 6], "laneId"].tolist() == [lanes[1], lanes[2], lanes[0]]
    assert tracks.loc[2].dhw == 0 and tracks.loc[2].thw == 0 and tracks.loc[2].ttc == 0


def test_meta_statistics_by_hand():
    # Vehicle 1 drives 10 samples at 20 m/s in lane 0 and changes to lane 1 at sample 5, behind
    # vehicle 2 (30 m/s, 40 m ahead); vehicle 2 has no leader.
    T = 10
    t = np.arange(T) * 0.04
    road = Road((0.0, LANE, 2 * LANE), 0.0, 420.0)
    x = np.stack([100 + 20 * t, 140 + 30 * t])
    y = np.stack([np.where(np.arange(T) < 5, road.centres[0], road.centres[1]), np.full(T, road.centres[1])])
    traffic = Traffic.from_dense(0.04, np.array([1, 2]), np.ones((2, T), bool), np.array([4.0, 4.0]),
                                 np.array([2.0, 2.0]), x=x, y=y, vx=np.array([[20.0] * T, [30.0] * T]),
                                 vy=np.zeros((2, T)), ax=np.zeros((2, T)), ay=np.zeros((2, T)),
                                 heading=np.zeros((2, T)))
    tables = recording_tables([Scenario(road, traffic, {"direction": 2})])
    meta = tables.tracks_meta.set_index("id")
    assert meta.loc[1, "numLaneChanges"] == 1 and meta.loc[2, "numLaneChanges"] == 0
    assert meta.loc[1, "traveledDistance"] == pytest.approx(20 * 9 * 0.04, abs=0.01)
    assert meta.loc[1, "minDHW"] == pytest.approx(40 - 4 + 10 * 0.04 * 5, abs=0.01)  # at sample 5
    assert meta.loc[1, "minTHW"] == pytest.approx(38.0 / 20, abs=0.01) and meta.loc[1, "minTTC"] == -1
    assert meta.loc[2, ["minDHW", "minTHW", "minTTC"]].tolist() == [-1, -1, -1]
    assert meta.loc[1, ["minXVelocity", "maxXVelocity", "meanXVelocity"]].tolist() == [20, 20, 20]
    rec = tables.recording_meta.iloc[0]
    assert (rec.numVehicles, rec.numCars, rec.numTrucks) == (2, 2, 0)
    assert rec.duration == 0.4 and rec.totalDrivenTime == 0.8 and rec.frameRate == 25
    assert rec.upperLaneMarkings == "8.00;11.75;15.50"  # the missing direction mirrors the present one
    assert rec.lowerLaneMarkings == "20.00;23.75;27.50"


def test_lay_out_puts_direction_1_on_top():
    road = Road((0.0, 3.5, 7.25), -10.0, 400.0)
    layout = lay_out({1: road, 2: Road((0.0, 4.0), 0.0, 410.0)})
    assert layout.upper == (8.0, 11.5, 15.25) and layout.lower == (19.75, 23.75)
    assert layout.x_range == (-10.0, 410.0)
    assert layout.road(1).lane_bounds == road.lane_bounds


# A reference for the neighbour columns, one row at a time.
def reference_neighbours(tracks: pd.DataFrame, direction: int) -> pd.DataFrame:
    sx = 1 if direction == 2 else -1
    s = sx * (tracks.x + tracks.width / 2)
    # Bumpers in whole millimetres: the files hold 0.01 m, and touching boxes must compare equal
    # (in floats 5.38 + 4.0 may exceed 9.38 by 1e-15).
    front, rear = ((s + tracks.width / 2) * 1000).round(), ((s - tracks.width / 2) * 1000).round()
    out = []
    for i in range(len(tracks)):
        same_frame = tracks.frame == tracks.frame.iat[i]
        row = {}
        mine = same_frame & (tracks.laneId == tracks.laneId.iat[i]) & (tracks.index != i)
        ahead, behind = mine & (s > s.iat[i]), mine & (s < s.iat[i])
        row["precedingId"] = tracks.id[ahead].loc[s[ahead].idxmin()] if ahead.any() else 0
        row["followingId"] = tracks.id[behind].loc[s[behind].idxmax()] if behind.any() else 0
        for side, step in (("left", -sx), ("right", sx)):
            there = same_frame & (tracks.laneId == tracks.laneId.iat[i] + step)
            pre = there & (rear >= front.iat[i])
            fol = there & (front <= rear.iat[i])
            along = there & (rear < front.iat[i]) & (front > rear.iat[i])
            row[f"{side}PrecedingId"] = tracks.id[pre].loc[rear[pre].idxmin()] if pre.any() else 0
            row[f"{side}AlongsideId"] = tracks.id[along].loc[rear[along].idxmax()] if along.any() else 0
            row[f"{side}FollowingId"] = tracks.id[fol].loc[front[fol].idxmax()] if fol.any() else 0
        out.append(row)
    return pd.DataFrame(out, index=tracks.index)


@st.composite
def lanes_of_cars(draw):
    """One sample of cars in 3 lanes, never overlapping within a lane."""
    cars = []
    for lane in range(3):
        x = draw(st.floats(0, 50))
        for _ in range(draw(st.integers(0, 4))):
            length = draw(st.sampled_from([4.0, 4.5, 12.0]))
            cars.append((lane, x + length / 2, length, draw(st.floats(15, 35))))
            x += length + draw(st.floats(0.1, 30))
    return cars, draw(st.sampled_from([1, 2]))


@given(lanes_of_cars())
@example(([(1, 2.0, 4.0, 15.0), (1, 11.375, 12.0, 15.0), (2, 3.375, 4.0, 15.0)], 2))  # touching bumpers
def test_neighbours_match_the_reference(case):
    cars, direction = case
    if not cars:
        return
    road = Road((0.0, LANE, 2 * LANE, 3 * LANE), 0.0, 420.0)
    n = len(cars)
    lane, x, length, v = (np.array(c) for c in zip(*cars))
    traffic = Traffic(dt=0.04, ids=np.arange(1, n + 1), start=np.zeros(n, int), offsets=np.arange(n + 1), x=x,
                      y=road.centres[lane.astype(int)], vx=v, vy=np.zeros(n), ax=np.zeros(n), ay=np.zeros(n),
                      heading=np.zeros(n), length=length, width=np.full(n, 2.0),
                      vehicle_class=np.array(["Car"] * n, dtype=object))
    tracks = recording_tables([Scenario(road, traffic, {"direction": direction})]).tracks
    want = reference_neighbours(tracks, direction)
    pd.testing.assert_frame_equal(tracks[want.columns], want, check_dtype=False)


@settings(max_examples=examples(20))  # each example writes and reads files
@given(st.integers(0, 2**32 - 1), st.integers(1, 8), st.integers(2, 60), st.sampled_from([2, 3]))
def test_write_read_write_is_byte_identical_for_any_traffic(tmp_path_factory, seed, n, T, lanes):
    folder = tmp_path_factory.mktemp("rt")
    first, second = folder / "a" / "01_tracks.csv", folder / "b" / "01_tracks.csv"
    write_recording(straight_scenarios(seed, n, T, lanes), first)
    write_recording(read_recording(first), second)
    assert files(second) == files(first)


def test_writing_refuses_what_highd_cannot_hold(tmp_path):
    a, b = straight_scenarios()
    with pytest.raises(ValueError, match="at most one scenario per driving direction"):
        write_recording([a, a], tmp_path / "01_tracks.csv")
    with pytest.raises(ValueError, match="unique across the driving directions"):
        write_recording([a, dataclasses.replace(b, traffic=a.traffic)], tmp_path / "01_tracks.csv")
    off = dataclasses.replace(a.traffic, y=a.traffic.y + 20)
    with pytest.raises(ValueError, match="outside every lane of driving direction 1"):
        write_recording([dataclasses.replace(a, traffic=off)], tmp_path / "01_tracks.csv")
    fast = dataclasses.replace(a.traffic, vx=np.where(np.arange(len(a.traffic.vx)) == 3, 101.0, a.traffic.vx))
    with pytest.raises(ValueError, match="moves beyond any road vehicle"):
        write_recording([dataclasses.replace(a, traffic=fast)], tmp_path / "01_tracks.csv")
    with pytest.raises(ValueError, match="whole frame rate"):
        write_recording([dataclasses.replace(a, traffic=dataclasses.replace(a.traffic, dt=0.03))],
                        tmp_path / "01_tracks.csv")


# --- validation ---------------------------------------------------------------------------------

def error(tracks: Path) -> DataError:
    with pytest.raises(DataError) as info:
        read_recording(tracks)
    assert isinstance(info.value, StlError)
    return info.value


TR = "01_tracks.csv"
TM = "01_tracksMeta.csv"
RM = "01_recordingMeta.csv"
ORDER = ("frame, id, x, y, width, height, xVelocity, yVelocity, xAcceleration, yAcceleration, frontSightDistance, "
         "backSightDistance, dhw, thw, ttc, precedingXVelocity, precedingId, followingId, leftPrecedingId, "
         "leftAlongsideId, leftFollowingId, rightPrecedingId, rightAlongsideId, rightFollowingId, laneId")


@pytest.mark.parametrize("file, line, column, text, message", [
    (TR, 6, "xVelocity", "abc", "row 6 (frame 5, id 1): column 'xVelocity': expected a number, got 'abc'"),
    (TR, 2, "dhw", "NaN", "row 2 (frame 1, id 1): column 'dhw': expected a number, got 'NaN'"),
    (TR, 3, "y", "inf", "row 3 (frame 2, id 1): column 'y': expected a finite number, got 'inf'"),
    (TR, 4, "ttc", "", "row 4 (frame 3, id 1): column 'ttc': missing value"),
    (TR, 5, "laneId", "2.5", "row 5 (frame 4, id 1): column 'laneId': expected a whole number, got '2.5'"),
    (TR, 7, "id", "x1", "row 7 (frame 6, id x1): column 'id': expected a whole number, got 'x1'"),
    (TR, 2, "frame", "0", "row 2 (frame 0, id 1): column 'frame': frames start at 1"),
    (TR, 4, "y", "18.00", "row 4 (frame 3, id 1): column 'y': the centre y + height/2 = 19.00 m lies outside every "
                          "lane of driving direction 2 (21.00 m to 28.80 m)"),
    (TR, 6, "xVelocity", "1e9", "row 6 (frame 5, id 1): column 'xVelocity': 1000000000.0 is faster than any road "
                                "vehicle; expected at most 100 m/s"),
    (TR, 6, "yVelocity", "-100.01", "row 6 (frame 5, id 1): column 'yVelocity': -100.01 is faster than any road "
                                    "vehicle; expected at most 100 m/s"),
    (TR, 7, "xAcceleration", "250", "row 7 (frame 6, id 1): column 'xAcceleration': 250.0 is beyond any road "
                                    "vehicle; expected at most 100 m/s²"),
    (TR, 22, "width", "0", "row 22 (frame 1, id 3): column 'width': expected a positive box length [m]"),
    (TR, 31, "height", "-2.10", "row 31 (frame 6, id 4): column 'height': expected a positive box width [m]"),
    (TM, 3, "initialFrame", "4", f"row 3 (id 2): column 'initialFrame': 4 disagrees with {TR}, where id 2 first "
                                 f"appears in frame 3"),
    (TM, 4, "finalFrame", "9", f"row 4 (id 3): column 'finalFrame': 9 disagrees with {TR}, where id 3 last appears "
                               f"in frame 8"),
    (TM, 5, "numFrames", "7", f"row 5 (id 4): column 'numFrames': 7 disagrees with the 8 rows of id 4 in {TR}"),
    (TM, 2, "drivingDirection", "1", f"row 2 (id 1): column 'drivingDirection': 1 drives towards -x, but id 1 moves "
                                     f"towards +x in {TR} (mean xVelocity 30.00 m/s)"),
    (TM, 2, "drivingDirection", "3", "row 2 (id 1): column 'drivingDirection': expected 1 or 2"),
    (TM, 3, "width", "-1", "row 3 (id 2): column 'width': expected a positive length [m]"),
    (TM, 2, "class", "", "row 2 (id 1): column 'class': missing value"),
    (TM, 5, "id", "3", "row 5 (id 3): column 'id': id 3 has more than one row"),
    (RM, 2, "frameRate", "x", "row 2: column 'frameRate': expected a whole number, got 'x'"),
    (RM, 2, "upperLaneMarkings", "8.51;x", "row 2: column 'upperLaneMarkings': expected ';'-separated numbers, "
                                           "got '8.51;x'"),
    (RM, 2, "lowerLaneMarkings", "21.00", "row 2: column 'lowerLaneMarkings': expected at least two markings, got "
                                          "'21.00'"),
    (RM, 2, "upperLaneMarkings", "8.51;16.43;12.59", "row 2: column 'upperLaneMarkings': expected increasing "
                                                     "markings, got '8.51;16.43;12.59'"),
    (RM, 2, "lowerLaneMarkings", "15.00;24.96;28.80", "row 2: column 'lowerLaneMarkings': the lower lanes start at "
                                                      "y = 15.0 m, above the end of the upper lanes at 16.43 m"),
])
def test_a_bad_cell_is_named(tmp_path, file, line, column, text, message):
    tracks = write_highd(tmp_path)
    set_cell(tmp_path / file, line, column, text)
    err = error(tracks)
    assert err.message == message
    assert err.file == str(tmp_path / file) and str(err) == f"{tmp_path / file}: {message}"


def test_rows_are_lines_of_the_file_even_when_a_quoted_cell_spans_lines(tmp_path):
    """A quoted newline makes a data row two lines long: the rows after it are named by their line."""
    tracks = write_highd(tmp_path)
    meta = tmp_path / TM
    lines = meta.read_text().split("\n")
    k = lines[0].split(",").index("class")
    cells = lines[1].split(",")
    cells[k] = '"Car\nwith a note"'
    lines[1] = ",".join(cells)
    meta.write_text("\n".join(lines))
    set_cell(meta, 5, "width", "-1")  # file line 5 is data row 4 (id 3), after the two-line row of id 1
    assert error(tracks).message == "row 5 (id 3): column 'width': expected a positive length [m]"
    set_cell(meta, 5, "width", "x")
    assert error(tracks).message == "row 5 (id 3): column 'width': expected a number, got 'x'"


def test_a_vehicle_that_is_not_in_tracks_meta(tmp_path):
    t = highd_tables()
    t["tracksMeta"] = t["tracksMeta"][t["tracksMeta"].id != 4]
    err = error(write_highd(tmp_path, t))
    assert err.file == str(tmp_path / TR)
    assert err.message == f"row 30 (frame 5, id 4): column 'id': id 4 has no row in {TM}"


def test_a_tracks_meta_row_without_tracks(tmp_path):
    t = highd_tables()
    extra = t["tracksMeta"].iloc[[0]].assign(id=5)
    t["tracksMeta"] = pd.concat([t["tracksMeta"], extra], ignore_index=True)
    err = error(write_highd(tmp_path, t))
    assert err.file == str(tmp_path / TM) and err.message == f"row 6 (id 5): column 'id': id 5 has no rows in {TR}"


def test_a_duplicate_frame_and_id(tmp_path):
    t = highd_tables()
    t["tracks"] = pd.concat([t["tracks"], t["tracks"].iloc[[3]]], ignore_index=True)
    err = error(write_highd(tmp_path, t))
    assert err.message == "row 38 (frame 4, id 1): column 'frame': duplicate of row 5 (the same frame and id)"


def test_frames_that_are_not_consecutive(tmp_path):
    t = highd_tables()
    t["tracks"] = t["tracks"].drop(index=4)
    err = error(write_highd(tmp_path, t))
    assert err.message == ("row 6 (frame 6, id 1): column 'frame': the frames of id 1 jump from 4 to 6; an id's "
                           "frames must be consecutive")


@pytest.mark.parametrize("change, message", [
    (lambda df: df.drop(columns=["xVelocity"]), "row 1: missing column(s) 'xVelocity'"),
    (lambda df: df.assign(foo=1), "row 1: unexpected column(s) 'foo'"),
    (lambda df: df.drop(columns=["dhw", "ttc"]).assign(bar=0),
     "row 1: missing column(s) 'dhw', 'ttc'; unexpected column(s) 'bar'"),
    (lambda df: df[["frame", "id", "y", "x", *df.columns[4:]]],
     f"row 1: column 3 is 'y' where 'x' belongs; the columns must be in the order {ORDER}"),
])
def test_columns_are_checked_by_name_and_order(tmp_path, change, message):
    t = highd_tables()
    t["tracks"] = change(t["tracks"])
    err = error(write_highd(tmp_path, t))
    assert err.file == str(tmp_path / TR) and err.message == message


@pytest.mark.parametrize("file", [TR, TM, RM])
def test_empty_files(tmp_path, file):
    tracks = write_highd(tmp_path)
    (tmp_path / file).write_text("")
    err = error(tracks)
    assert err.file == str(tmp_path / file) and err.message == "the file is empty"
    header = write_highd(tmp_path).with_name(file).read_text().split("\n")[0]
    (tmp_path / file).write_text(header + "\n")
    assert error(tracks).message == "the file has a header but no data rows"


@pytest.mark.parametrize("file", [TM, RM])
def test_a_missing_meta_file(tmp_path, file):
    tracks = write_highd(tmp_path)
    (tmp_path / file).unlink()
    err = error(tracks)
    assert err.file == str(tmp_path / file)
    assert err.message == f"missing file: a highD recording needs {file} beside {TR}"


def test_a_row_with_too_many_fields(tmp_path):
    tracks = write_highd(tmp_path)
    lines = tracks.read_text().split("\n")
    lines[9] += ",7"
    tracks.write_text("\n".join(lines))
    assert error(tracks).message == "row 10: expected 25 fields, found 26"


def test_a_recording_meta_with_two_rows(tmp_path):
    tracks = write_highd(tmp_path)
    meta = tmp_path / RM
    meta.write_text(meta.read_text() + meta.read_text().split("\n")[1] + "\n")
    assert error(tracks).message == "expected one data row, found 2"


def test_a_tracks_file_must_be_named_like_highd(tmp_path):
    path = tmp_path / "recording.csv"
    path.write_text("frame\n")
    with pytest.raises(DataError, match="expected a highD tracks file named NN_tracks.csv"):
        read_recording(path)


def test_trailing_blank_lines_are_ignored_but_inner_ones_are_not(tmp_path):
    tracks = write_highd(tmp_path)
    text = tracks.read_text()
    tracks.write_text(text + "\n\n")
    assert len(read_recording(tracks)) == 2
    lines = text.split("\n")
    tracks.write_text("\n".join(lines[:5] + [""] + lines[5:]))
    assert error(tracks).message == "row 6: column 'frame': missing value"


@pytest.mark.parametrize("limit", [-1.0, 0.0])
def test_a_speed_limit_of_none_or_zero_is_no_limit_and_round_trips_through_the_plain_csv(tmp_path, limit):
    from stlkit.traffic.plaincsv import read_plain, write_plain

    tables = highd_tables()
    tables["recordingMeta"]["speedLimit"] = limit
    for scenario in read_recording(write_highd(tmp_path, tables)):
        assert scenario.road.speed_limit is None
        path = tmp_path / f"direction{scenario.source['direction']}.csv"
        write_plain(scenario, path)  # what the project writes (an episode, a conversion) it reads
        assert read_plain(path).road.speed_limit is None


# --- the text of a table, built column by column ---------------------------------------------------

@settings(max_examples=examples(200), deadline=None)
@given(data=st.data(), rows=st.integers(0, 12))
def test_a_table_is_written_as_pandas_writes_it(data, rows):
    """Floats at the default decimals and at more (those without missing values, as written),
    whole numbers and text (with commas, quotes or nothing in it: then pandas writes it), exactly
    as `DataFrame.to_csv` with the float format writes them."""
    from stlkit.traffic.highd import _csv_text, _pandas_text

    floats = st.floats(-1e7, 1e7, allow_nan=False).map(lambda v: round(v, 2))
    table = {
        "frame": data.draw(st.lists(st.integers(-2**62, 2**62), min_size=rows, max_size=rows)),
        "x": data.draw(st.lists(floats | st.just(float("nan")) | st.just(-0.0), min_size=rows, max_size=rows)),
        "ttc": data.draw(st.lists(st.floats(-1e5, 1e5, allow_nan=False).map(lambda v: round(v, 3)),
                                  min_size=rows, max_size=rows)),
        "class": data.draw(st.lists(st.sampled_from(["Car", "Truck"]) | st.text(max_size=3), min_size=rows,
                                    max_size=rows)),
    }
    df = pd.DataFrame({k: pd.Series(v, dtype=object if k == "class" else None) for k, v in table.items()})
    df["x"] = df["x"].astype(float)
    df["ttc"] = df["ttc"].astype(float)
    decimals = {"x": 2, "ttc": 3}
    assert "".join(_csv_text(df, decimals)) == _pandas_text(df, decimals)
