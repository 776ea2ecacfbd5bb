"""A plain trajectory CSV, with the road in a JSON sidecar, for trajectories from other sources.

`NAME.csv` has one row per vehicle and sample, already in the road frame of DESIGN §3 (x along the
driving direction, y to its left, the vehicle's centre); `NAME.road.json` beside it holds the road
and the sample period. One file pair is one Scenario. Numbers are written in their shortest exact
form, so writing what was read repeats the files byte for byte and loses nothing.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pandas as pd

from stlkit.errors import DataError
from stlkit.traffic.files import replacing, write_text
from stlkit.traffic.tables import read_table, require, row_number, vehicle_rows
from stlkit.traffic.world import CHANNELS, LANE_TYPES, SIGN_KINDS, Road, Scenario, Sign, Traffic

__all__ = ["COLUMNS", "BOX_COLUMNS", "SIDECAR_KEYS", "sidecar_path", "read_plain", "write_plain"]

#: The columns, in order: sample index, vehicle id, road-frame kinematics
#: ([m], [m/s], [m/s²], [rad]), then the vehicle's size [m] and class, the same on all its rows.
#: Any further columns are the data's own (numbers, or empty for "not recorded"); rules read them
#: as signals of the vehicle, and writing keeps them.
COLUMNS = {"frame": "int", "id": "int", **{c: "float" for c in CHANNELS}, "length": "float", "width": "float",
           "class": "text"}
#: Optional columns: a row's recorded axis-aligned box [m] along x and along y, for data that records
#: boxes rather than headings (highD); without them a vehicle occupies the box around its
#: length × width rectangle at its heading.
BOX_COLUMNS = ("box_length", "box_width")
#: The sidecar's keys; the first three are required.
SIDECAR_KEYS = ("dt", "lane_bounds", "x_range", "speed_limit", "signs", "source", "lane_types")
#: Scenario.source entries that describe where a scenario was read from, not what it is.
_LOCAL = ("format", "csv_path", "tracks_path", "highd")


def sidecar_path(csv_path: str | Path) -> Path:
    """The road file that belongs to a trajectory file: NAME.csv -> NAME.road.json."""
    path = Path(csv_path)
    return path.with_name(f"{path.stem}.road.json")


def read_plain(csv_path: str | Path) -> Scenario:
    """Read a trajectory CSV and its road sidecar into a Scenario; `DataError` for any flaw."""
    path = Path(csv_path)
    if not path.is_file():
        raise DataError("no such file", file=str(path))
    road, dt, source = _read_sidecar(sidecar_path(path), path)
    df = read_table(path, COLUMNS, keys=("frame", "id"), extra=True)
    keys = ("frame", "id")
    frame, y, length, width = (df[c].to_numpy() for c in ("frame", "y", "length", "width"))
    lo, hi = road.lane_bounds[0], road.lane_bounds[-1]
    require(path, df, keys, [
        ("frame", frame < 0, lambda i: "frames are sample indices from 0"),
        ("y", (y < lo) | (y > hi), lambda i: f"the centre y = {y[i]:.2f} m lies outside every lane "
                                             f"({lo:.2f} m to {hi:.2f} m)"),
        ("length", length <= 0, lambda i: "expected a positive length [m]"),
        ("width", width <= 0, lambda i: "expected a positive width [m]")])
    order, offsets = vehicle_rows(path, df, keys)
    first = np.repeat(order[offsets[:-1]], np.diff(offsets))  # (R,) file row of each vehicle's first row
    checks = []
    for c in ("length", "width", "class"):
        a = df[c].to_numpy()
        bad = np.zeros(len(df), dtype=bool)
        bad[order] = a[order] != a[first]
        ref = np.empty(len(df), dtype=np.int64)
        ref[order] = first
        checks.append((c, bad, lambda i, a=a, c=c, ref=ref: f"{_show(a[i])} differs from {_show(a[ref[i]])} in row "
                                                            f"{row_number(df, ref[i])}, the first row of id {df['id'].iat[i]}; a "
                                                            f"vehicle's {c} is the same on all its rows"))
    require(path, df, keys, checks)
    box = _box(path, df, keys)

    df = df.iloc[order]
    starts = offsets[:-1]
    traffic = Traffic(dt=dt, ids=df["id"].to_numpy()[starts], start=df["frame"].to_numpy()[starts], offsets=offsets,
                      length=df["length"].to_numpy()[starts], width=df["width"].to_numpy()[starts],
                      vehicle_class=df["class"].to_numpy(dtype=object)[starts],
                      columns={c: df[c].to_numpy(dtype=float) for c in df.columns
                               if c not in COLUMNS and c not in BOX_COLUMNS},
                      box=None if box is None else box[order], **{c: df[c].to_numpy() for c in CHANNELS})
    return Scenario(road, traffic, {**source, "format": "plain", "csv_path": str(path)})


def write_plain(scenario: Scenario, csv_path: str | Path) -> None:
    """Write a Scenario as a trajectory CSV and its road sidecar, rows sorted by (id, frame).

    Vehicles without samples are left out; `source` entries go into the sidecar's "source",
    except those that say where the scenario was read from.
    """
    path = Path(csv_path)
    t, road = scenario.traffic, scenario.road
    k = t.row_vehicle
    order = np.lexsort((t.row_sample, t.ids[k]))
    df = pd.DataFrame({"frame": t.row_sample, "id": t.ids[k], **{c: getattr(t, c) for c in CHANNELS},
                       "length": t.length[k], "width": t.width[k],
                       "class": np.asarray(t.vehicle_class, dtype=object)[k], **t.columns,
                       **({} if t.box is None else dict(zip(BOX_COLUMNS, t.box.T)))}).iloc[order]
    doc = {"dt": float(t.dt), "lane_bounds": [float(b) for b in road.lane_bounds],
           "x_range": [float(road.x_min), float(road.x_max)],
           "speed_limit": None if road.speed_limit is None else float(road.speed_limit),
           "signs": [{"kind": s.kind, "x": float(s.x)} for s in road.signs],
           **({"lane_types": list(road.lane_types)} if road.lane_types else {}),
           "source": {key: v for key, v in scenario.source.items() if key not in _LOCAL}}
    path.parent.mkdir(parents=True, exist_ok=True)
    text = json.dumps(doc, indent=2, default=_jsonable) + "\n"  # before anything is written: it may refuse
    with replacing(path) as tmp:
        df.to_csv(tmp, index=False, lineterminator="\n")
    write_text(sidecar_path(path), text)


def _box(path: Path, df: pd.DataFrame, keys: tuple[str, ...]) -> np.ndarray | None:
    """The recorded boxes (R, 2) [m] in file row order, or None when the file has no box columns."""
    given = [c for c in BOX_COLUMNS if c in df.columns]
    if not given:
        return None
    if len(given) == 1:
        missing = next(c for c in BOX_COLUMNS if c not in df.columns)
        raise DataError(f"column {given[0]!r} needs {missing!r} beside it: a recorded box has both sizes",
                        file=str(path), line=1)
    box = df[list(BOX_COLUMNS)].to_numpy(dtype=float)  # (R, 2)
    require(path, df, keys, [(c, ~(box[:, i] > 0), lambda r: "expected a positive box size [m]")
                             for i, c in enumerate(BOX_COLUMNS)])
    return box


def _show(value: Any) -> str:
    return repr(value.item() if isinstance(value, np.generic) else value)


def _jsonable(value: Any) -> Any:
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return value.tolist()
    raise TypeError(f"cannot write {type(value).__name__} into the road sidecar")


def _read_sidecar(path: Path, csv: Path) -> tuple[Road, float, dict[str, Any]]:
    """The road, the sample period [s] and the free-form source of a sidecar file."""
    if not path.is_file():
        raise DataError(f"missing file: the road of {csv.name} belongs in {path.name} beside it", file=str(path))
    try:
        text = path.read_text(encoding="utf-8-sig")
    except UnicodeDecodeError as err:
        raise DataError(f"not UTF-8 text (byte 0x{err.object[err.start]:02x} at offset {err.start}); expected "
                        "a JSON road description", file=str(path)) from None
    if not text.strip():
        raise DataError("the file is empty", file=str(path))
    try:
        doc = json.loads(text)
    except json.JSONDecodeError as err:
        raise DataError(f"not valid JSON: {err.msg}", file=str(path), line=err.lineno, column=err.colno,
                        text=text) from None
    except RecursionError:
        raise DataError("the JSON nests too deeply to be a road description", file=str(path)) from None

    def fail(message: str) -> DataError:
        return DataError(message, file=str(path))

    if not isinstance(doc, dict):
        raise fail("expected a JSON object")
    unknown = [k for k in doc if k not in SIDECAR_KEYS]
    missing = [k for k in SIDECAR_KEYS[:3] if k not in doc]
    if unknown or missing:
        raise fail("; ".join(([f"missing key(s) {', '.join(map(repr, missing))}"] if missing else []) +
                             ([f"unknown key(s) {', '.join(map(repr, unknown))}"] if unknown else [])) +
                   f" (the keys are {', '.join(SIDECAR_KEYS)})")
    dt, bounds, x_range = doc["dt"], doc["lane_bounds"], doc["x_range"]
    limit, signs, source = doc.get("speed_limit"), doc.get("signs", []), doc.get("source", {})
    if not (_is_number(dt) and dt > 0):
        raise fail(f"key 'dt': expected a positive number [s], got {dt!r}")
    if not (isinstance(bounds, list) and len(bounds) >= 2 and all(map(_is_number, bounds))
            and all(a < b for a, b in zip(bounds, bounds[1:]))):
        raise fail(f"key 'lane_bounds': expected at least two increasing numbers [m], got {bounds!r}")
    if not (isinstance(x_range, list) and len(x_range) == 2 and all(map(_is_number, x_range))
            and x_range[0] < x_range[1]):
        raise fail(f"key 'x_range': expected [x_min, x_max] with x_min < x_max [m], got {x_range!r}")
    if not (limit is None or (_is_number(limit) and limit > 0)):
        raise fail(f"key 'speed_limit': expected a positive number [m/s] or null, got {limit!r}")
    if not isinstance(signs, list):
        raise fail(f"key 'signs': expected a list, got {signs!r}")
    for k, s in enumerate(signs):
        if not (isinstance(s, dict) and set(s) == {"kind", "x"} and s["kind"] in SIGN_KINDS and _is_number(s["x"])):
            raise fail(f"key 'signs', item {k}: expected {{\"kind\": one of {', '.join(SIGN_KINDS)}, \"x\": a number "
                       f"[m]}}, got {s!r}")
    if not isinstance(source, dict):
        raise fail(f"key 'source': expected an object, got {source!r}")
    if not isinstance(source.get("recording_meta", {}), dict):
        raise fail(f"key 'source', 'recording_meta': expected an object, got {source['recording_meta']!r}")
    types = doc.get("lane_types", [])
    if not (isinstance(types, list) and all(t in LANE_TYPES for t in types) and len(types) in (0, len(bounds) - 1)):
        raise fail(f"key 'lane_types': expected one of {', '.join(LANE_TYPES)} for each of the {len(bounds) - 1} "
                   f"lanes, got {types!r}")
    road = Road(tuple(float(b) for b in bounds), float(x_range[0]), float(x_range[1]),
                tuple(Sign(s["kind"], float(s["x"])) for s in signs), None if limit is None else float(limit),
                tuple(types))
    return road, float(dt), source


def _is_number(v: Any) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
