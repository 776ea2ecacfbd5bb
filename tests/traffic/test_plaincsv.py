"""The plain trajectory CSV and its road sidecar: exact round trips and every validation error."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from stlkit.errors import DataError
from stlkit.traffic.highd import read_recording, write_recording
from stlkit.traffic.plaincsv import read_plain, sidecar_path, write_plain
from stlkit.traffic.world import CHANNELS, Road, Scenario, Sign, Traffic
from tests.examples import examples
from tests.traffic.fixtures import set_cell, write_highd


def scenario() -> Scenario:
    """Three vehicles on a 3-lane road: ids 1 (samples 0-4), 2 (2-6) and 3, a truck (1-3)."""
    road = Road((0.0, 3.75, 7.5, 11.25), 0.0, 420.0, (Sign("no_overtaking", 120.5),), 33.33)
    count = np.array([5, 5, 3])
    k = np.repeat(np.arange(3), count)
    step = np.arange(len(k)) - np.repeat(np.r_[0, np.cumsum(count)[:-1]], count)
    v = np.array([30.1, 27.3, 23.9])[k]  # [m/s]
    traffic = Traffic(dt=0.04, ids=np.array([1, 2, 3]), start=np.array([0, 2, 1]), offsets=np.r_[0, np.cumsum(count)],
                      x=np.array([10.123456789, 55.5, 80.0])[k] + v * 0.04 * step, y=road.centres[[0, 1, 0]][k] + 0.1,
                      vx=v, vy=np.full(len(k), -0.05), ax=np.full(len(k), 0.25), ay=np.zeros(len(k)),
                      heading=np.full(len(k), -0.0017), length=np.array([4.5, 4.1, 16.0]),
                      width=np.array([1.9, 1.8, 2.5]), vehicle_class=np.array(["Car", "Car", "Truck"], dtype=object))
    return Scenario(road, traffic, {"direction": 2, "recording_meta": {"locationId": 7}})


def assert_same(a: Scenario, b: Scenario) -> None:
    """Equal traffic, road and source, vehicles compared by id."""
    assert a.road == b.road
    ka, kb = np.argsort(a.traffic.ids), np.argsort(b.traffic.ids)
    for name in ("ids", "start", "length", "width", "vehicle_class"):
        np.testing.assert_array_equal(getattr(a.traffic, name)[ka], getattr(b.traffic, name)[kb])
    assert a.traffic.dt == b.traffic.dt
    for k, j in zip(ka, kb):
        ra = slice(a.traffic.offsets[k], a.traffic.offsets[k + 1])
        rb = slice(b.traffic.offsets[j], b.traffic.offsets[j + 1])
        for c in CHANNELS:
            np.testing.assert_array_equal(getattr(a.traffic, c)[ra], getattr(b.traffic, c)[rb])


def test_write_then_read_is_exact(tmp_path):
    s = scenario()
    path = tmp_path / "trace.csv"
    write_plain(s, path)
    back = read_plain(path)
    assert_same(back, s)
    assert back.source == {"direction": 2, "recording_meta": {"locationId": 7}, "format": "plain",
                           "csv_path": str(path)}
    assert sidecar_path(path) == tmp_path / "trace.road.json"
    doc = json.loads(sidecar_path(path).read_text())
    assert doc["signs"] == [{"kind": "no_overtaking", "x": 120.5}] and doc["speed_limit"] == 33.33


def test_write_read_write_is_byte_identical(tmp_path):
    write_plain(scenario(), tmp_path / "a.csv")
    write_plain(read_plain(tmp_path / "a.csv"), tmp_path / "b.csv")
    assert (tmp_path / "a.csv").read_text() == (tmp_path / "b.csv").read_text()
    assert (tmp_path / "a.road.json").read_text() == (tmp_path / "b.road.json").read_text()


def test_the_columns_are_road_frame_rows(tmp_path):
    write_plain(scenario(), tmp_path / "a.csv")
    lines = (tmp_path / "a.csv").read_text().splitlines()
    assert lines[0] == "frame,id,x,y,vx,vy,ax,ay,heading,length,width,class"
    assert len(lines) == 1 + len(scenario().traffic.x)


def test_a_highd_direction_travels_through_the_plain_format(tmp_path):
    d2 = read_recording(write_highd(tmp_path / "highd"))[1]
    write_plain(d2, tmp_path / "d2.csv")
    plain = read_plain(tmp_path / "d2.csv")
    assert "highd" not in plain.source and plain.source["direction"] == 2
    assert plain.source["recording_meta"]["month"] == "09.2017"
    write_recording([plain], tmp_path / "again" / "01_tracks.csv")  # derived columns now computed
    again = read_recording(tmp_path / "again" / "01_tracks.csv")
    np.testing.assert_allclose(again[0].traffic.x, d2.traffic.x, atol=1e-9)


finite = st.floats(-1e6, 1e6, allow_nan=False, allow_infinity=False)


@st.composite
def traffics(draw):
    n = draw(st.integers(1, 4))
    counts = draw(st.lists(st.integers(1, 5), min_size=n, max_size=n))
    R = sum(counts)
    rows = {c: np.array(draw(st.lists(finite, min_size=R, max_size=R))) for c in CHANNELS}
    rows["y"] = np.array(draw(st.lists(st.floats(0, 7.5), min_size=R, max_size=R)))
    ids = np.array(draw(st.lists(st.integers(0, 10**6), min_size=n, max_size=n, unique=True)))
    return Traffic(dt=draw(st.sampled_from([0.04, 0.1, 1 / 3])), ids=ids,
                   start=np.array(draw(st.lists(st.integers(0, 10**5), min_size=n, max_size=n))),
                   offsets=np.r_[0, np.cumsum(counts)], length=np.array(draw(st.lists(st.floats(0.5, 20), min_size=n,
                                                                                      max_size=n))),
                   width=np.full(n, 1.8), vehicle_class=np.array(draw(st.lists(st.sampled_from(["Car", "Truck", "Bus"]),
                                                                               min_size=n, max_size=n)), dtype=object),
                   **rows)


@settings(max_examples=examples(40))  # each example writes and reads files
@given(traffics())
def test_any_traffic_round_trips_exactly(tmp_path_factory, traffic):
    folder = tmp_path_factory.mktemp("plain")
    s = Scenario(Road((0.0, 3.75, 7.5), -5.0, 500.0), traffic, {"direction": 1})
    write_plain(s, folder / "a.csv")
    back = read_plain(folder / "a.csv")
    assert_same(back, s)
    write_plain(back, folder / "b.csv")
    assert (folder / "a.csv").read_text() == (folder / "b.csv").read_text()


# --- validation ---------------------------------------------------------------------------------

def written(tmp_path: Path) -> Path:
    path = tmp_path / "trace.csv"
    write_plain(scenario(), path)
    return path


def error(path: Path) -> DataError:
    with pytest.raises(DataError) as info:
        read_plain(path)
    return info.value


def cell(path: Path, line: int, column: str) -> str:
    lines = path.read_text().split("\n")
    return lines[line - 1].split(",")[lines[0].split(",").index(column)]


@pytest.mark.parametrize("line, column, text, message", [
    (3, "vx", "fast", "column 'vx': expected a number, got 'fast'"),
    (3, "x", "nan", "column 'x': expected a number, got 'nan'"),
    (3, "ay", "-inf", "column 'ay': expected a finite number, got '-inf'"),
    (3, "heading", "", "column 'heading': missing value"),
    (3, "class", "", "column 'class': missing value"),
    (3, "y", "40", "column 'y': the centre y = 40.00 m lies outside every lane (0.00 m to 11.25 m)"),
    (3, "width", "0", "column 'width': expected a positive width [m]"),
])
def test_a_bad_cell_is_named(tmp_path, line, column, text, message):
    path = written(tmp_path)
    frame, vid = cell(path, line, "frame"), cell(path, line, "id")
    set_cell(path, line, column, text)
    err = error(path)
    assert err.file == str(path)
    assert err.message == f"row {line} (frame {frame}, id {vid}): {message}"


def test_a_size_that_changes_along_a_vehicle(tmp_path):
    path = written(tmp_path)
    frame, vid = cell(path, 4, "frame"), cell(path, 4, "id")
    assert cell(path, 2, "id") == vid
    set_cell(path, 4, "length", "9.5")
    assert error(path).message.startswith(f"row 4 (frame {frame}, id {vid}): column 'length': 9.5 differs from ")
    assert error(path).message.endswith(f"in row 2, the first row of id {vid}; a vehicle's length is the same on all "
                                        f"its rows")
    set_cell(path, 4, "length", cell(path, 2, "length"))
    set_cell(path, 5, "class", "Bus")
    assert "column 'class': 'Bus' differs from 'Car' in row 2" in error(path).message


def test_duplicates_gaps_and_frames(tmp_path):
    path = written(tmp_path)
    lines = path.read_text().split("\n")
    frame, vid = cell(path, 3, "frame"), cell(path, 3, "id")
    path.write_text("\n".join(lines[:4] + [lines[2]] + lines[4:]))
    assert error(path).message == f"row 5 (frame {frame}, id {vid}): column 'frame': duplicate of row 3 (the same " \
                                  f"frame and id)"
    path.write_text("\n".join(lines[:2] + lines[3:]))
    f1, f2 = cell(path, 2, "frame"), cell(path, 3, "frame")
    assert error(path).message == f"row 3 (frame {f2}, id {vid}): column 'frame': the frames of id {vid} jump " \
                                  f"from {f1} to {f2}; an id's frames must be consecutive"
    path.write_text("\n".join(lines))
    set_cell(path, 2, "frame", "-1")
    assert error(path).message == f"row 2 (frame -1, id {vid}): column 'frame': frames are sample indices from 0"
    set_cell(path, 2, "frame", "1.5")
    assert error(path).message == f"row 2 (id {vid}): column 'frame': expected a whole number, got '1.5'"


@pytest.mark.parametrize("header, message", [
    ("frame,id,x,y,vx,vy,ax,ay,heading,length,width", "row 1: missing column(s) 'class'"),
    ("frame,id,x,y,vx,vy,ax,ay,heading,length,width,class,x",
     "row 1: column 13 repeats the name 'x'; every column needs a name of its own"),
    ("id,frame,x,y,vx,vy,ax,ay,heading,length,width,class",
     "row 1: column 1 is 'id' where 'frame' belongs; the columns must be in the order frame, id, x, y, vx, vy, ax, "
     "ay, heading, length, width, class"),
])
def test_columns(tmp_path, header, message):
    path = written(tmp_path)
    lines = path.read_text().split("\n")
    path.write_text("\n".join([header] + lines[1:]))
    assert error(path).message == message


def test_empty_and_missing_files(tmp_path):
    path = written(tmp_path)
    text = path.read_text()
    path.write_text("")
    assert error(path).message == "the file is empty"
    path.write_text(text.split("\n")[0] + "\n")
    assert error(path).message == "the file has a header but no data rows"
    path.write_text(text)
    sidecar_path(path).unlink()
    err = error(path)
    assert err.file == str(tmp_path / "trace.road.json")
    assert err.message == "missing file: the road of trace.csv belongs in trace.road.json beside it"
    assert error(tmp_path / "none.csv").message == "no such file"


ROAD = {"dt": 0.04, "lane_bounds": [0.0, 3.75, 7.5, 11.25], "x_range": [0.0, 420.0]}


@pytest.mark.parametrize("doc, message", [
    ([1, 2], "expected a JSON object"),
    ({"dt": 0.04, "lane_bounds": [0, 3.75]}, "missing key(s) 'x_range' (the keys are dt, lane_bounds, x_range, "
                                             "speed_limit, signs, source, lane_types)"),
    ({**ROAD, "lanes": 3}, "unknown key(s) 'lanes' (the keys are dt, lane_bounds, x_range, speed_limit, signs, "
                           "source, lane_types)"),
    ({**ROAD, "dt": 0}, "key 'dt': expected a positive number [s], got 0"),
    ({**ROAD, "dt": "0.04"}, "key 'dt': expected a positive number [s], got '0.04'"),
    ({**ROAD, "lane_bounds": [0, 3.75, 3.0]},
     "key 'lane_bounds': expected at least two increasing numbers [m], got [0, 3.75, 3.0]"),
    ({**ROAD, "x_range": [420, 0]}, "key 'x_range': expected [x_min, x_max] with x_min < x_max [m], got [420, 0]"),
    ({**ROAD, "speed_limit": -3}, "key 'speed_limit': expected a positive number [m/s] or null, got -3"),
    ({**ROAD, "signs": [{"kind": "stop", "x": 3}]},
     "key 'signs', item 0: expected {\"kind\": one of no_overtaking, no_overtaking_end, \"x\": a number [m]}, "
     "got {'kind': 'stop', 'x': 3}"),
    ({**ROAD, "source": []}, "key 'source': expected an object, got []"),
])
def test_a_bad_sidecar_is_named(tmp_path, doc, message):
    path = written(tmp_path)
    sidecar_path(path).write_text(json.dumps(doc))
    err = error(path)
    assert err.file == str(sidecar_path(path)) and err.message == message


def test_sidecar_json_errors_point_at_the_text(tmp_path):
    path = written(tmp_path)
    sidecar_path(path).write_text('{"dt": 0.04,\n "lane_bounds": [0, 3.75,]}')
    err = error(path)
    assert (err.line, err.column) == (2, 26) and err.message.startswith("not valid JSON")
    assert str(err).endswith(' "lane_bounds": [0, 3.75,]}\n                         ^')
    sidecar_path(path).write_text("  \n")
    assert error(path).message == "the file is empty"
