"""Read and write highD recordings: `NN_tracks.csv` with `NN_tracksMeta.csv` and `NN_recordingMeta.csv`.

highD describes both carriageways in one image frame: x [m] to the right, y [m] downwards, the
bounding box by its upper-left corner, `width` along x (the vehicle's length) and `height` across
it. Direction 1 drives towards -x on the upper lanes, direction 2 towards +x on the lower ones.
Each direction becomes a `Scenario` in its own road frame (DESIGN §3): x along the driving
direction, y to its left, lane 0 the rightmost, which is the outermost lane of each carriageway.
With sx = -1 for direction 1 and +1 for direction 2, and sy = -sx:

    x_road = sx * (x + width / 2 - x_ref)       y_road = sy * (y + height / 2 - y_ref)
    vx = sx * xVelocity, ax = sx * xAcceleration, vy = sy * yVelocity, ay = sy * yAcceleration

where y_ref is the outer marking of the direction's carriageway and x_ref is 0 for direction 2 and
x0 + x1 for direction 1, so that both road frames span the section [x0, x1] of the image.

The derived columns (laneId, neighbour ids, dhw, thw, ttc, sight distances, the tracksMeta
statistics, the recordingMeta totals) are kept from the file while the trajectories stay as read,
so reading and writing a file keeps every value; for anything else they are computed from the
trajectories as written. Numbers are written with a fixed number of decimals per column (highD's
two, or more where a file read had more), so a write of what was read repeats the file.

A row's box is what a drone records: the axis-aligned box around the vehicle, which during a lane
change is the box around its rotated rectangle (`Traffic.box`); tracksMeta's width and height are
the vehicle's length and width. Traffic from another source is written with the box around its
length × width rectangle at its heading.
"""

from __future__ import annotations

import hashlib
import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from stlkit.errors import DataError
from stlkit.lang.allocator import release_free_memory
from stlkit.traffic.files import replacing
from stlkit.traffic.tables import read_table, require, vehicle_rows
from stlkit.traffic.world import CHANNELS, Road, Scenario, Traffic, rotated_extents

__all__ = ["NEIGHBOURS", "KINEMATICS", "DERIVED_TRACKS", "TRACKS", "DERIVED_META", "TRACKS_META", "META_SIGNALS",
           "RECORDING_META", "RECORDING_DEFAULTS", "DECIMALS", "UPPER_EDGE", "MEDIAN", "AGAINST", "Layout",
           "lay_out", "RecordingPaths", "recording_paths", "read_recording", "RecordingTables",
           "recording_tables", "write_recording"]

# ---------------------------------------------------------------------------------------------
# The published columns, in order, with their kinds.

NEIGHBOURS = ("precedingId", "followingId", "leftPrecedingId", "leftAlongsideId", "leftFollowingId",
              "rightPrecedingId", "rightAlongsideId", "rightFollowingId")
KINEMATICS = ("x", "y", "width", "height", "xVelocity", "yVelocity", "xAcceleration", "yAcceleration")
#: The tracks columns computed from the trajectories.
DERIVED_TRACKS = ("frontSightDistance", "backSightDistance", "dhw", "thw", "ttc", "precedingXVelocity",
                  *NEIGHBOURS, "laneId")
TRACKS = {"frame": "int", "id": "int", **{c: "float" for c in KINEMATICS},
          **{c: "float" for c in DERIVED_TRACKS[:6]}, **{c: "int" for c in NEIGHBOURS}, "laneId": "int"}
#: The tracksMeta columns computed from the trajectories.
DERIVED_META = ("traveledDistance", "minXVelocity", "maxXVelocity", "meanXVelocity", "minDHW", "minTHW",
                "minTTC", "numLaneChanges")
TRACKS_META = {"id": "int", "width": "float", "height": "float", "initialFrame": "int", "finalFrame": "int",
               "numFrames": "int", "class": "text", "drivingDirection": "int",
               **{c: "float" for c in DERIVED_META[:-1]}, "numLaneChanges": "int"}
#: The tracksMeta columns that rules may read as signals of each vehicle (constant over its samples).
META_SIGNALS = ("initialFrame", "finalFrame", "numFrames", "drivingDirection", *DERIVED_META)
RECORDING_META = {"id": "int", "frameRate": "int", "locationId": "int", "speedLimit": "float", "month": "text",
                  "weekDay": "text", "startTime": "text", "duration": "float", "totalDrivenDistance": "float",
                  "totalDrivenTime": "float", "numVehicles": "int", "numCars": "int", "numTrucks": "int",
                  "upperLaneMarkings": "text", "lowerLaneMarkings": "text"}
#: recordingMeta values for a scenario that does not say (its `source["recording_meta"]` may).
RECORDING_DEFAULTS = {"locationId": 0, "speedLimit": -1.0, "month": "01.2020", "weekDay": "Mon",
                      "startTime": "00:00"}

DECIMALS = 2  # highD's precision: 0.01 m, 0.01 m/s, 0.01 s
UPPER_EDGE = 8.0  # [m] image y of the outer edge of the upper carriageway
MEDIAN = 4.5  # [m] between the inner markings of the two carriageways
AGAINST = 0.5  # [m/s] mean speed against its drivingDirection that gives a vehicle away (not noise at standstill)
MAX_SPEED = 100.0  # [m/s] no road vehicle drives faster (360 km/h); a larger velocity is a broken cell
MAX_ACCELERATION = 100.0  # [m/s²] about 10 g; a larger one is a broken cell

def _decimals(a: np.ndarray) -> int:
    """The fewest decimals, at least DECIMALS, that write every value of `a` back unchanged."""
    a = np.asarray(a, dtype=float)
    for d in range(DECIMALS, 10):
        scaled = a * 10.0 ** d
        if np.all(np.abs(scaled - np.rint(scaled)) <= 1e-9 * np.maximum(1.0, np.abs(scaled))):
            return d
    return 10


# ---------------------------------------------------------------------------------------------
# Where the carriageways lie in the image frame.

@dataclass(frozen=True)
class Layout:
    """Both carriageways in highD's image frame: the lane markings and the section's ends."""

    upper: tuple[float, ...]  # (L1 + 1,) image y [m] of direction 1's markings, increasing
    lower: tuple[float, ...]  # (L2 + 1,) image y [m] of direction 2's markings, increasing
    x_range: tuple[float, float]  # image x [m] of the section's start and end

    @property
    def markings(self) -> np.ndarray:
        """All markings sorted by y, shape (L1 + L2 + 2,) [m]: laneId = 1 + how many lie above a centre."""
        return np.sort(np.r_[self.upper, self.lower])

    def lanes(self, direction: int) -> tuple[float, float]:
        """Image y [m] of the outer edges of a direction's carriageway, top first."""
        m = self.upper if direction == 1 else self.lower
        return m[0], m[-1]

    def refs(self, direction: int) -> tuple[float, float, float, float]:
        """(sx, x_ref, sy, y_ref) of the road frame of a direction (see the module docstring)."""
        if direction == 1:
            return -1.0, self.x_range[0] + self.x_range[1], 1.0, self.upper[0]
        return 1.0, 0.0, -1.0, self.lower[-1]

    def road(self, direction: int, speed_limit: float | None = None) -> Road:
        """The road of a direction in its own frame: lane 0 (the outermost lane) starts at y = 0."""
        m = np.asarray(self.upper if direction == 1 else self.lower)
        bounds = m - m[0] if direction == 1 else m[-1] - m[::-1]
        # Rounded to 1e-9 m so that 28.80 - 21.00 reads as 7.8, not 7.800000000000001.
        return Road(tuple(np.round(bounds, 9).tolist()), float(self.x_range[0]), float(self.x_range[1]),
                    speed_limit=speed_limit)


def lay_out(roads: Mapping[int, Road]) -> Layout:
    """Place the roads of directions 1 and 2 (either may be missing) in highD's image frame.

    Direction 1's lanes lie on top, their outer edge at y = UPPER_EDGE; below them a median of
    MEDIAN m; then direction 2's lanes, whose lane 0 is the bottom one. Lane widths are the roads';
    a missing direction gets the other's lanes, since a highD file always describes both
    carriageways. The section is the union of the roads' x ranges. Everything is rounded to
    0.01 m, the precision it is written with, so that a reader finds exactly this layout.
    """
    if not roads:
        raise DataError("no road to lay out")
    b1 = (roads.get(1) or roads[2]).bounds  # (L1 + 1,) [m]
    b2 = (roads.get(2) or roads[1]).bounds
    upper = UPPER_EDGE + (b1 - b1[0])
    lower = upper[-1] + MEDIAN + (b2[-1] - b2[::-1])
    x0, x1 = min(r.x_min for r in roads.values()), max(r.x_max for r in roads.values())
    return Layout(tuple(np.round(upper, 2).tolist()), tuple(np.round(lower, 2).tolist()),
                  (round(float(x0), 2), round(float(x1), 2)))


# ---------------------------------------------------------------------------------------------
# Reading.

class RecordingPaths(NamedTuple):
    tracks: Path
    tracks_meta: Path
    recording_meta: Path


def recording_paths(tracks_path: str | Path) -> RecordingPaths:
    """The three files of the recording whose tracks file is `tracks_path` (named NN_tracks.csv)."""
    path = Path(tracks_path)
    if not path.name.endswith("_tracks.csv"):
        raise DataError("expected a highD tracks file named NN_tracks.csv", file=str(path))
    stem = path.name[: -len("_tracks.csv")]
    return RecordingPaths(path, path.with_name(f"{stem}_tracksMeta.csv"), path.with_name(f"{stem}_recordingMeta.csv"))


def read_recording(tracks_path: str | Path) -> list[Scenario]:
    """Read a highD recording into one Scenario per driving direction present, direction 1 first.

    Raises `DataError` for any file that is missing or malformed; nothing is returned then.
    """
    paths = recording_paths(tracks_path)
    if not paths.tracks.is_file():
        raise DataError("no such file", file=str(paths.tracks))
    for p in paths[1:]:
        if not p.is_file():
            raise DataError(f"missing file: a highD recording needs {p.name} beside {paths.tracks.name}", file=str(p))
    meta, decimals, upper, lower = _read_recording_meta(paths.recording_meta)
    vm = read_table(paths.tracks_meta, TRACKS_META, keys=("id",))
    tr = read_table(paths.tracks, TRACKS, keys=("frame", "id"))
    require(paths.tracks_meta, vm, ("id",), [
        ("id", vm["id"].to_numpy() < 1, lambda i: "ids start at 1"),
        ("width", vm["width"].to_numpy() <= 0, lambda i: "expected a positive length [m]"),
        ("height", vm["height"].to_numpy() <= 0, lambda i: "expected a positive width [m]"),
        ("drivingDirection", ~vm["drivingDirection"].isin([1, 2]).to_numpy(), lambda i: "expected 1 or 2")])
    require(paths.tracks, tr, ("frame", "id"), [
        ("frame", tr["frame"].to_numpy() < 1, lambda i: "frames start at 1"),
        ("id", tr["id"].to_numpy() < 1, lambda i: "ids start at 1"),
        *_motion_checks(tr)])
    order, offsets = vehicle_rows(paths.tracks, tr, ("frame", "id"))
    m = _align_meta(paths, tr, vm, order, offsets)
    _check_meta(paths, tr, vm, m, order, offsets, upper, lower)
    for df, table in ((tr, TRACKS), (vm, TRACKS_META)):
        decimals.update({c: max(decimals.get(c, 0), _decimals(df[c].to_numpy()))
                         for c, kind in table.items() if kind == "float"})

    # From here on rows are sorted by (id, frame) and vehicles by id.
    if not np.array_equal(order, np.arange(len(order))):
        tr = tr.iloc[order]
    cols = {c: tr[c].to_numpy() for c in TRACKS}  # (R,) each
    del tr
    vm = vm.iloc[m]
    count = np.diff(offsets)  # (N,)
    direction = vm["drivingDirection"].to_numpy()  # (N,)
    row_direction = np.repeat(direction, count)  # (R,)
    layout = Layout(upper, lower, _section(cols, row_direction))
    present = [d for d in (1, 2) if (direction == d).any()]
    speed = None if meta["speedLimit"] <= 0 else float(meta["speedLimit"])  # highD writes -1 for none; 0 is none too
    by_direction = _split(cols, row_direction, present)
    del cols
    scenarios = []
    for d in present:  # one pass per driving direction; its columns let go once it is built
        c = by_direction.pop(0)
        v = vm[direction == d]
        columns = {k: np.asarray(c[k], dtype=float) for k in DERIVED_TRACKS}  # (R,) each: rules read them as signals
        # As recorded, for writing back: the whole numbers through their float copy where it holds them exactly.
        tracks = {k: a if c[k].dtype.kind == "f" or (np.abs(c[k]) < 2.0 ** 53).all() else c[k]
                  for k, a in columns.items()}
        traffic = replace(_traffic(c, v, layout, d, 1.0 / meta["frameRate"]), columns=columns,
                          vehicle_columns={k: v[k].to_numpy(dtype=float) for k in META_SIGNALS})
        sx, x_ref, sy, y_ref = layout.refs(d)
        highd = {"upper_markings": list(layout.upper), "lower_markings": list(layout.lower),
                 "x_range": list(layout.x_range), "x_ref": x_ref, "y_ref": y_ref, "directions": present,
                 "decimals": dict(decimals), "fingerprint": _fingerprint(traffic),
                 "tracks": tracks, "tracks_meta": {k: v[k].to_numpy() for k in DERIVED_META}}
        source = {"format": "highd", "direction": d, "recording_id": meta["id"], "tracks_path": str(paths.tracks),
                  "recording_meta": dict(meta), "highd": highd}
        scenarios.append(Scenario(layout.road(d, speed), traffic, source))
        del c
    release_free_memory()  # what parsing and splitting freed between the arrays kept
    return scenarios


def _split(cols: dict[str, np.ndarray], row_direction: np.ndarray, present: list[int]) -> list[dict[str, np.ndarray]]:
    """The columns (R,) of each driving direction present, taken out of `cols` one column at a time,
    so that a large recording is held about once rather than twice while it is split."""
    if len(present) == 1:
        return [dict(cols)]
    rows = [row_direction == d for d in present]
    out: list[dict[str, np.ndarray]] = [{} for _ in present]
    for k in list(cols):  # a loop over the file's columns
        a = cols.pop(k)
        for part, r in zip(out, rows):
            part[k] = a[r]
        del a
    return out


def _traffic(c: Mapping[str, np.ndarray], vm: pd.DataFrame, layout: Layout, direction: int, dt: float) -> Traffic:
    """The road-frame traffic of one direction from its tracks columns (R,), sorted by (id, frame),
    and its tracksMeta rows (N,), sorted by id."""
    sx, x_ref, sy, y_ref = layout.refs(direction)
    vx, vy = sx * c["xVelocity"], sy * c["yVelocity"]
    count = vm["numFrames"].to_numpy()
    return Traffic(dt=dt, ids=vm["id"].to_numpy(), start=vm["initialFrame"].to_numpy() - 1,  # sample 0 is frame 1
                   offsets=np.r_[0, np.cumsum(count)].astype(np.int64),
                   x=sx * (c["x"] + c["width"] / 2 - x_ref), y=sy * (c["y"] + c["height"] / 2 - y_ref), vx=vx, vy=vy,
                   ax=sx * c["xAcceleration"], ay=sy * c["yAcceleration"], heading=np.arctan2(vy, vx),
                   length=vm["width"].to_numpy(), width=vm["height"].to_numpy(),
                   vehicle_class=vm["class"].to_numpy(dtype=object), box=np.stack([c["width"], c["height"]], axis=1))


def _read_recording_meta(path: Path) -> tuple[dict[str, Any], dict[str, int], tuple[float, ...], tuple[float, ...]]:
    """The recordingMeta fields (month, weekDay, startTime and the markings as text), the decimals of
    its float fields, and the upper and lower lane markings."""
    df = read_table(path, RECORDING_META)
    if len(df) != 1:
        raise DataError(f"expected one data row, found {len(df)}", file=str(path))
    require(path, df, (), [("frameRate", df["frameRate"].to_numpy() <= 0, lambda i: "expected a positive rate [Hz]")])
    cast = {"int": int, "float": float, "text": str}
    meta = {c: cast[kind](df[c].iat[0]) for c, kind in RECORDING_META.items()}
    decimals = {c: _decimals(df[c].to_numpy()) for c, kind in RECORDING_META.items() if kind == "float"}
    marks = {}
    for c in ("upperLaneMarkings", "lowerLaneMarkings"):
        text = meta[c]
        try:
            m = tuple(float(v) for v in text.split(";"))
        except ValueError:
            m = ()
        problem = (f"expected ';'-separated numbers, got {text!r}" if not m or not np.all(np.isfinite(m)) else
                   f"expected at least two markings, got {text!r}" if len(m) < 2 else
                   f"expected increasing markings, got {text!r}" if np.any(np.diff(m) <= 0) else None)
        require(path, df, (), [(c, np.array([problem is not None]), lambda i: problem)])
        marks[c] = m
    upper, lower = marks["upperLaneMarkings"], marks["lowerLaneMarkings"]
    require(path, df, (), [("lowerLaneMarkings", np.array([lower[0] < upper[-1]]),
                            lambda i: f"the lower lanes start at y = {lower[0]} m, above the end of the upper lanes "
                                      f"at {upper[-1]} m")])
    return meta, decimals, upper, lower


def _motion_checks(tr: pd.DataFrame) -> list:
    """Checks of the tracks rows (R,) whose velocity or acceleration no road vehicle reaches."""
    def check(c: str, limit: float, problem: str, unit: str):
        a = tr[c].to_numpy()
        return c, np.abs(a) > limit, lambda i: f"{a[i]} is {problem}; expected at most {limit:g} {unit}"
    return [*(check(c, MAX_SPEED, "faster than any road vehicle", "m/s") for c in ("xVelocity", "yVelocity")),
            *(check(c, MAX_ACCELERATION, "beyond any road vehicle", "m/s²") for c in ("xAcceleration", "yAcceleration"))]


def _align_meta(paths: RecordingPaths, tr: pd.DataFrame, vm: pd.DataFrame, order: np.ndarray,
                offsets: np.ndarray) -> np.ndarray:
    """Check that tracks and tracksMeta hold the same ids, once each in tracksMeta.

    Returns the tracksMeta rows in vehicle order (N,): vehicle k is row m[k] of tracksMeta.
    """
    tid, mid = tr["id"].to_numpy(), vm["id"].to_numpy()
    m = np.argsort(mid, kind="stable")
    dup = np.zeros(len(vm), dtype=bool)
    dup[m[1:][mid[m][1:] == mid[m][:-1]]] = True
    require(paths.tracks_meta, vm, ("id",), [("id", dup, lambda i: f"id {mid[i]} has more than one row")])
    require(paths.tracks, tr, ("frame", "id"), [
        ("id", ~np.isin(tid, mid), lambda i: f"id {tid[i]} has no row in {paths.tracks_meta.name}")])
    ids = tid[order[offsets[:-1]]]  # (N,) sorted
    require(paths.tracks_meta, vm, ("id",), [
        ("id", ~np.isin(mid, ids), lambda i: f"id {mid[i]} has no rows in {paths.tracks.name}")])
    return m


def _check_meta(paths: RecordingPaths, tr: pd.DataFrame, vm: pd.DataFrame, m: np.ndarray, order: np.ndarray,
                offsets: np.ndarray, upper: tuple[float, ...], lower: tuple[float, ...]) -> None:
    """Check that each vehicle's tracksMeta row agrees with its tracks and that it drives in a lane."""
    frame = tr["frame"].to_numpy()
    count = np.diff(offsets)
    on_meta = np.empty(len(vm), dtype=np.int64)  # vehicle index of each tracksMeta row
    on_meta[m] = np.arange(len(m))
    first, last = frame[order[offsets[:-1]]][on_meta], frame[order[offsets[1:] - 1]][on_meta]
    mean_v = (np.add.reduceat(tr["xVelocity"].to_numpy()[order], offsets[:-1]) / count)[on_meta]
    n = count[on_meta]
    mid, ini, fin, num, dd = (vm[c].to_numpy() for c in ("id", "initialFrame", "finalFrame", "numFrames",
                                                           "drivingDirection"))
    name = paths.tracks.name
    require(paths.tracks_meta, vm, ("id",), [
        ("initialFrame", ini != first, lambda i: f"{ini[i]} disagrees with {name}, where id {mid[i]} first appears "
                                                 f"in frame {first[i]}"),
        ("finalFrame", fin != last, lambda i: f"{fin[i]} disagrees with {name}, where id {mid[i]} last appears in "
                                              f"frame {last[i]}"),
        ("numFrames", num != n, lambda i: f"{num[i]} disagrees with the {n[i]} rows of id {mid[i]} in {name}"),
        ("drivingDirection", ((dd == 1) & (mean_v > AGAINST)) | ((dd == 2) & (mean_v < -AGAINST)),
         lambda i: f"{dd[i]} drives towards {'-x' if dd[i] == 1 else '+x'}, but id {mid[i]} moves towards "
                   f"{'+x' if mean_v[i] > 0 else '-x'} in {name} (mean xVelocity {mean_v[i]:.2f} m/s)")])
    veh = np.empty(len(tr), dtype=np.int64)  # tracksMeta row of each tracks row
    veh[order] = np.repeat(m, count)
    # A row's box may differ from the vehicle's size in tracksMeta: a drone records the box around the
    # vehicle's rotated rectangle, which grows while the vehicle changes lanes.
    w, h, y = tr["width"].to_numpy(), tr["height"].to_numpy(), tr["y"].to_numpy()
    d = dd[veh]
    yc = y + h / 2
    lo, hi = np.where(d == 1, upper[0], lower[0]), np.where(d == 1, upper[-1], lower[-1])
    require(paths.tracks, tr, ("frame", "id"), [
        ("width", w <= 0, lambda i: "expected a positive box length [m]"),
        ("height", h <= 0, lambda i: "expected a positive box width [m]"),
        ("y", (yc < lo) | (yc > hi), lambda i: f"the centre y + height/2 = {yc[i]:.2f} m lies outside every lane of "
                                                f"driving direction {d[i]} ({lo[i]:.2f} m to {hi[i]:.2f} m)")])


def _section(c: Mapping[str, np.ndarray], direction: np.ndarray) -> tuple[float, float]:
    """The section's image x range [m] as the sight distances tell it, from each row (R,).

    The front sight distance runs from the front bumper to the section's end in the driving
    direction, the back sight distance from the rear bumper to its start; both are in the file
    at 0.01 m, so the median over rows recovers the ends. Where that fails (when the section would
    hold fewer than half of the vehicle centres, say) the section is the extent of the vehicles.
    """
    x, w, front, back = c["x"], c["width"], c["frontSightDistance"], c["backSightDistance"]
    east = direction == 2
    x0 = float(np.round(np.median(np.where(east, x - back, x - front)), 2))
    x1 = float(np.round(np.median(np.where(east, x + w + front, x + w + back)), 2))
    centre = x + w / 2
    if not (x1 > x0 and np.mean((centre >= x0) & (centre <= x1)) >= 0.5):
        x0, x1 = float(np.floor(np.min(x) * 100) / 100), float(np.ceil(np.max(x + w) * 100) / 100)
    return x0, x1


def _fingerprint(t: Traffic) -> str:
    """A digest of everything a highD file records about the traffic, to tell whether it changed."""
    h = hashlib.blake2b(digest_size=16)
    h.update(np.float64(t.dt).tobytes())
    box = () if t.box is None else (t.box,)
    for a in (t.ids, t.start, t.offsets, t.length, t.width, *(getattr(t, c) for c in CHANNELS), *box):
        h.update(np.ascontiguousarray(a))
    h.update("\0".join(map(str, t.vehicle_class)).encode())
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------
# The derived columns, computed from the trajectories as they are written.

def _derive(c: Mapping[str, np.ndarray], direction: int, layout: Layout,
            offsets: np.ndarray) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The derived tracks columns (R,) and tracksMeta statistics (N,) of one driving direction.

    `c` holds the file columns of its rows, sorted by vehicle then frame; vehicle k owns rows
    offsets[k]:offsets[k+1]. Distances are bumper to bumper along the driving direction.
    """
    sx = -1.0 if direction == 1 else 1.0
    frame, ids, x, w, xv = c["frame"], c["id"], c["x"], c["width"], c["xVelocity"]
    lane = 1 + np.searchsorted(layout.markings, c["y"] + c["height"] / 2, side="left")  # (R,) highD laneId
    s = sx * (x + w / 2)  # (R,) [m] centre along the driving direction
    front, rear, v = s + w / 2, s - w / 2, sx * xv
    x0, x1 = layout.x_range
    begin, end = (x0, x1) if sx > 0 else (-x1, -x0)
    near = _neighbours(frame, lane, s, w, left=-int(sx))  # row index of each neighbour, -1 for none
    lead = near["precedingId"]
    has = lead >= 0
    j = np.where(has, lead, 0)
    dhw = np.where(has, rear[j] - front, 0.0)  # [m]
    moving, closing = has & (v > 0), has & (v > v[j])
    out = {"frontSightDistance": end - front, "backSightDistance": rear - begin, "dhw": dhw,
           "thw": np.where(moving, dhw / np.where(moving, v, 1.0), 0.0),  # [s]
           "ttc": np.where(closing, dhw / np.where(closing, v - v[j], 1.0), 0.0),  # [s]
           "precedingXVelocity": np.where(has, xv[j], 0.0),
           **{name: np.where(r >= 0, ids[np.maximum(r, 0)], 0) for name, r in near.items()}, "laneId": lane}

    starts, lasts = offsets[:-1], offsets[1:] - 1

    def least(a: np.ndarray, defined: np.ndarray) -> np.ndarray:
        m = np.minimum.reduceat(np.where(defined, a, np.inf), starts)
        return np.where(np.isfinite(m), m, -1.0)

    change = np.r_[False, lane[1:] != lane[:-1]]
    change[starts] = False
    stats = {"traveledDistance": np.abs(x[lasts] - x[starts]), "minXVelocity": np.minimum.reduceat(v, starts),
             "maxXVelocity": np.maximum.reduceat(v, starts),
             "meanXVelocity": np.add.reduceat(v, starts) / np.diff(offsets),
             "minDHW": least(dhw, has), "minTHW": least(out["thw"], moving), "minTTC": least(out["ttc"], closing),
             "numLaneChanges": np.add.reduceat(change.astype(np.int64), starts)}
    return out, stats


def _neighbours(frame: np.ndarray, lane: np.ndarray, s: np.ndarray, length: np.ndarray,
                left: int) -> dict[str, np.ndarray]:
    """For every row (R,), the row of each highD neighbour in the same frame, or -1.

    In the own lane the preceding and following vehicles are the nearest centres ahead and
    behind. In the lane to the left (laneId + `left`) and to the right, a vehicle is alongside
    when the two overlap along the road (touching is not overlapping; of several, the one furthest
    ahead), preceding when it lies wholly ahead (the nearest such) and following when wholly behind.
    """
    R = len(frame)
    if R == 0:
        return {name: np.zeros(0, dtype=np.int64) for name in NEIGHBOURS}
    group = frame.astype(np.int64) * (int(lane.max()) + 2) + lane  # (R,) one group per frame and lane
    lo = float(np.min(s - length))

    # Positions on an integer grid of 1 mm, so that equal bumpers compare equal: the written
    # values are multiples of 0.01 m (half lengths of 0.005 m), far from the grid's rounding edges.
    def grid(pos: np.ndarray) -> np.ndarray:
        return np.rint((pos - lo) * 1000.0).astype(np.int64)

    centre, front, rear = grid(s), grid(s + length / 2), grid(s - length / 2)
    span = int(max(centre.max(), front.max())) + 1

    # One integer key sorts by group, then by position.
    def key(g: np.ndarray, pos: np.ndarray) -> np.ndarray:
        return g * span + pos

    def pick(order: np.ndarray, p: np.ndarray, g: np.ndarray) -> np.ndarray:
        r = order[np.clip(p, 0, R - 1)]
        return np.where((p >= 0) & (p < R) & (group[r] == g), r, -1)

    by_centre = np.argsort(key(group, centre), kind="stable")
    rank = np.empty(R, dtype=np.int64)
    rank[by_centre] = np.arange(R)
    near = {"precedingId": pick(by_centre, rank + 1, group), "followingId": pick(by_centre, rank - 1, group)}
    k_rear, k_front = key(group, rear), key(group, front)
    by_rear, by_front = np.argsort(k_rear, kind="stable"), np.argsort(k_front, kind="stable")
    k_rear, k_front = k_rear[by_rear], k_front[by_front]
    for side, step in (("left", left), ("right", -left)):
        g = group + step
        p = np.searchsorted(k_rear, key(g, front), side="left")  # the first wholly ahead
        beside = pick(by_rear, p - 1, g)
        near[f"{side}PrecedingId"] = pick(by_rear, p, g)
        near[f"{side}AlongsideId"] = np.where((beside >= 0) & (front[beside] > rear), beside, -1)
        near[f"{side}FollowingId"] = pick(by_front, np.searchsorted(k_front, key(g, rear), side="right") - 1, g)
    return {name: near[name] for name in NEIGHBOURS}


# ---------------------------------------------------------------------------------------------
# Writing.

class RecordingTables(NamedTuple):
    """The three highD tables as written: float columns rounded to `decimals[column]` places."""

    tracks: pd.DataFrame
    tracks_meta: pd.DataFrame
    recording_meta: pd.DataFrame
    decimals: dict[str, int]


def recording_tables(scenarios: Sequence[Scenario], *, recompute: bool = False,
                     recording_id: int | None = None) -> RecordingTables:
    """The highD tables of at most one scenario per driving direction (`source["direction"]`).

    A scenario read from highD keeps the file's derived columns while its traffic and road are as
    read; any other scenario, or any with `recompute`, gets them computed from its trajectories as
    written (rounded to the file's precision). Vehicles without samples are left out.
    """
    scenarios = _ordered(scenarios)
    layout = _own_layout(scenarios)
    own = layout is not None
    layout = layout or lay_out({s.source["direction"]: s.road for s in scenarios})
    dec = {c: DECIMALS for table in (TRACKS, TRACKS_META, RECORDING_META) for c, k in table.items() if k == "float"}
    for s in scenarios:
        for c, d in s.source.get("highd", {}).get("decimals", {}).items():
            dec[c] = max(dec.get(c, DECIMALS), int(d))
    fps = round(1.0 / scenarios[0].traffic.dt)
    rows, vehicles, kept = [], [], []
    for s in scenarios:  # one per driving direction
        d, t = s.source["direction"], _occupied(s.traffic)
        c = _file_columns(s.road, t, d, layout, dec)
        h = s.source.get("highd", {})
        keep = own and not recompute and h.get("fingerprint") == _fingerprint(s.traffic)
        derived, stats = (h["tracks"], h["tracks_meta"]) if keep else _derive(c, d, layout, t.offsets)
        rows.append({**c, **derived})
        vehicles.append({"id": t.ids, "width": t.length, "height": t.width,
                         "initialFrame": t.start + 1, "finalFrame": t.end, "numFrames": t.count,
                         "class": np.asarray(t.vehicle_class, dtype=object), "drivingDirection": np.full(len(t.ids), d),
                         **stats})
        kept.append(keep)

    tracks = _table(TRACKS, rows, dec)
    tracks_meta = _table(TRACKS_META, vehicles, dec)
    meta = _recording_meta(scenarios, layout, own, fps, recording_id)
    h = scenarios[0].source.get("highd", {})
    whole = all(kept) and sorted(s.source["direction"] for s in scenarios) == sorted(h.get("directions", ())) and \
        len({s.source.get("tracks_path") for s in scenarios}) == 1
    if not whole:
        meta.update(duration=tracks_meta["finalFrame"].max() / fps,
                    totalDrivenDistance=tracks_meta["traveledDistance"].sum(),
                    totalDrivenTime=tracks_meta["numFrames"].sum() / fps, numVehicles=len(tracks_meta),
                    numCars=int((tracks_meta["class"] == "Car").sum()),
                    numTrucks=int((tracks_meta["class"] == "Truck").sum()))
    recording = _table(RECORDING_META, [{c: np.array([meta[c]]) for c in RECORDING_META}], dec)
    return RecordingTables(tracks.iloc[np.argsort(tracks["id"].to_numpy(), kind="stable")].reset_index(drop=True),
                           tracks_meta.sort_values("id", kind="stable").reset_index(drop=True), recording, dec)


def write_recording(scenarios: Sequence[Scenario], tracks_path: str | Path) -> None:
    """Write scenarios (at most one per driving direction) as the three files of a highD recording.

    The recording id is the NN of `tracks_path` (NN_tracks.csv) when it is a number.
    """
    paths = recording_paths(tracks_path)
    stem = paths.tracks.name[: -len("_tracks.csv")]
    try:
        tables = recording_tables(scenarios, recording_id=int(stem) if stem.isdigit() else None)
    except DataError as err:  # what cannot be written names the file it was meant for
        raise err.located(file=str(paths.tracks)) from None
    paths.tracks.parent.mkdir(parents=True, exist_ok=True)
    for df, path in zip(tables[:3], (paths.tracks, paths.tracks_meta, paths.recording_meta)):
        with replacing(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as f:
            f.writelines(_csv_text(df, tables.decimals))


#: Rows of a table formatted at a time: their cells as Python strings take some 60 bytes each.
ROWS = 1 << 15


def _csv_text(df: pd.DataFrame, decimals: Mapping[str, int]) -> Iterator[str]:
    """The CSV text of a table as highD writes it, in parts: floats with DECIMALS decimals
    (`decimals` names the columns that need more), missing values empty, lines ending in "\\n".

    It is the text of `DataFrame.to_csv(index=False, float_format=...)`, built ROWS rows at a
    time, column by column: pandas formats every float through a Python function of its own,
    which took 7 of the 8 s of writing a 17-minute recording. A table with a text cell or name
    that would need quoting (or an empty one) is left to pandas.
    """
    names = list(map(str, df.columns))
    arrays = [df[c].to_numpy() for c in df.columns]
    texts = [a.tolist() for a in arrays if a.dtype.kind not in "fiub"]
    if not all(n and not _QUOTED.search(n) for n in names) or \
            not all(isinstance(v, str) and v and not _QUOTED.search(v) for t in texts for v in t):
        yield _pandas_text(df, decimals)
        return
    forms = [f"%.{decimals.get(c, DECIMALS)}f".__mod__ for c in df.columns]
    yield ",".join(names) + "\n"
    for start in range(0, len(df), ROWS):  # a loop over blocks of rows, each formatted column by column
        columns = []
        for a, form in zip(arrays, forms):
            part = a[start:start + ROWS].tolist()
            if a.dtype.kind == "f":
                columns.append([form(v) if v == v else "" for v in part])  # v != v: NaN, written empty
            else:
                columns.append(list(map(str, part)))
        yield "".join(line + "\n" for line in map(",".join, zip(*columns)))


_QUOTED = re.compile(r'[,"\r\n]')  # a cell with one of these is written quoted


def _pandas_text(df: pd.DataFrame, decimals: Mapping[str, int]) -> str:
    """The same text through `DataFrame.to_csv`, which quotes what needs quoting."""
    out = df.copy()
    for c, d in decimals.items():
        if c in out and d != DECIMALS and out[c].dtype.kind == "f":
            out[c] = np.char.mod(f"%.{d}f", out[c].to_numpy())
    return out.to_csv(index=False, float_format=f"%.{DECIMALS}f", lineterminator="\n")


def _ordered(scenarios: Sequence[Scenario]) -> list[Scenario]:
    """The scenarios by driving direction, after checking that they make one recording."""
    scenarios = list(scenarios)
    if not scenarios:
        raise DataError("no scenario to write")
    directions = [s.source.get("direction") for s in scenarios]
    if any(d not in (1, 2) for d in directions) or len(set(directions)) != len(directions):
        raise DataError(f"expected at most one scenario per driving direction 1 or 2 "
                         f"(source['direction']), got {directions}")
    dts = {s.traffic.dt for s in scenarios}
    fps = 1.0 / scenarios[0].traffic.dt
    if len(dts) > 1 or abs(fps - round(fps)) > 1e-6 * fps:
        raise DataError(f"highD needs one whole frame rate, got dt = {sorted(dts)} s")
    ids = np.concatenate([s.traffic.ids for s in scenarios])
    if len(np.unique(ids)) != len(ids) or (ids < 1).any():
        raise DataError("vehicle ids must be unique across the driving directions and start at 1")
    if sum(s.traffic.count.sum() for s in scenarios) == 0:
        raise DataError("no vehicle has a sample to write")
    return sorted(scenarios, key=lambda s: s.source["direction"])


def _own_layout(scenarios: Sequence[Scenario]) -> Layout | None:
    """The layout of the file the scenarios were read from, if they all share it and fit it."""
    found = {(tuple(h["upper_markings"]), tuple(h["lower_markings"]), tuple(h["x_range"]))
             if (h := s.source.get("highd")) else None for s in scenarios}
    if len(found) != 1 or None in found:
        return None
    layout = Layout(*found.pop())
    for s in scenarios:
        road = layout.road(s.source["direction"])
        if (s.road.num_lanes != road.num_lanes or not np.allclose(s.road.bounds, road.bounds, rtol=0, atol=1e-9)
                or not np.allclose([s.road.x_min, s.road.x_max], layout.x_range, rtol=0, atol=1e-9)):
            return None
    return layout


def _occupied(t: Traffic) -> Traffic:
    """The traffic without vehicles that have no samples (a highD file cannot hold them)."""
    k = t.count > 0
    if k.all():
        return t
    return Traffic(dt=t.dt, ids=t.ids[k], start=t.start[k], offsets=np.r_[0, np.cumsum(t.count[k])].astype(np.int64),
                   length=t.length[k], width=t.width[k], vehicle_class=t.vehicle_class[k], box=t.box,
                   **{c: getattr(t, c) for c in CHANNELS})


def _file_columns(road: Road, t: Traffic, direction: int, layout: Layout,
                  dec: Mapping[str, int]) -> dict[str, np.ndarray]:
    """The frame, id and kinematic columns (R,) of a direction's rows, rounded as written."""
    sx, x_ref, sy, y_ref = layout.refs(direction)
    k = t.row_vehicle
    length, width = (t.box[:, 0], t.box[:, 1]) if t.box is not None else (
        2.0 * b for b in rotated_extents(t.length[k], t.width[k], np.cos(t.heading), np.sin(t.heading)))
    c = {"frame": t.row_sample + 1, "id": t.ids[k], "x": x_ref + sx * t.x - length / 2,
         "y": y_ref + sy * (t.y - road.lane_bounds[0]) - width / 2, "width": length, "height": width,
         "xVelocity": sx * t.vx, "yVelocity": sy * t.vy, "xAcceleration": sx * t.ax, "yAcceleration": sy * t.ay}
    c.update({name: np.round(c[name], dec[name]) + 0.0 for name in KINEMATICS})  # + 0.0 turns -0.0 into 0.0
    wild = np.flatnonzero((np.abs(t.vx) > MAX_SPEED) | (np.abs(t.vy) > MAX_SPEED)
                          | (np.abs(t.ax) > MAX_ACCELERATION) | (np.abs(t.ay) > MAX_ACCELERATION))
    if len(wild):  # no reader would load the file
        r = wild[0]
        raise DataError(f"vehicle {c['id'][r]} at sample {c['frame'][r] - 1} moves beyond any road vehicle "
                        f"(velocity ({t.vx[r]:.4g}, {t.vy[r]:.4g}) m/s, acceleration ({t.ax[r]:.4g}, {t.ay[r]:.4g}) "
                        f"m/s²; at most {MAX_SPEED:g} m/s and {MAX_ACCELERATION:g} m/s²)")
    yc = c["y"] + c["height"] / 2
    lo, hi = layout.lanes(direction)
    out = np.flatnonzero((yc < lo) | (yc > hi))
    if len(out):
        r = out[0]
        raise DataError(f"vehicle {c['id'][r]} at sample {c['frame'][r] - 1} lies outside every lane of driving "
                         f"direction {direction} (road y = {t.y[r]:.2f} m)")
    return c


def _table(columns: Mapping[str, str], parts: Sequence[Mapping[str, np.ndarray]],
           dec: Mapping[str, int]) -> pd.DataFrame:
    """One table from column blocks, floats rounded to their decimals and ints as int64."""
    data = {}
    for c, kind in columns.items():
        a = np.concatenate([np.asarray(p[c]) for p in parts])
        data[c] = (np.round(a.astype(float), dec[c]) + 0.0 if kind == "float" else
                   a.astype(np.int64) if kind == "int" else a.astype(object))
    return pd.DataFrame(data)


def _recording_meta(scenarios: Sequence[Scenario], layout: Layout, own: bool, fps: int,
                    recording_id: int | None) -> dict[str, Any]:
    """The recordingMeta fields: those the scenarios carry (the first direction's win), else defaults."""
    given: dict[str, Any] = {}
    for s in reversed(scenarios):
        given.update(s.source.get("recording_meta", {}))
    meta = {**RECORDING_DEFAULTS, **{k: v for k, v in given.items() if k in RECORDING_META}}
    meta["id"] = recording_id if recording_id is not None else int(given.get("id", scenarios[0].source.get(
        "recording_id", 1)))
    meta["frameRate"] = fps
    limits = [s.road.speed_limit for s in scenarios if s.road.speed_limit is not None]
    meta["speedLimit"] = float(limits[0]) if limits else float(meta["speedLimit"])
    for c, marks in (("upperLaneMarkings", layout.upper), ("lowerLaneMarkings", layout.lower)):
        text = str(given.get(c, ""))
        if not (own and _parses_to(text, marks)):
            d = _decimals(np.asarray(marks))
            text = ";".join(f"{m:.{d}f}" for m in marks)
        meta[c] = text
    return meta


def _parses_to(text: str, values: Sequence[float]) -> bool:
    try:
        return tuple(float(v) for v in text.split(";")) == tuple(values)
    except ValueError:
        return False
