"""Small recordings to test the readers and writers with.

`highd_tables` is a four-vehicle recording in the published highD layout, with derived columns
that are merely plausible (a reader must keep them, not judge them); `write_highd` writes it with
pandas as a highD tool would. `straight_scenarios` builds the two directions of a recording in the
road frame, as the generator or the planner would.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from stlkit.traffic.highd import RECORDING_META, TRACKS, TRACKS_META
from stlkit.traffic.world import Road, Scenario, Traffic

UPPER = "8.51;12.59;16.43"
LOWER = "21.00;24.96;28.80"
SECTION = (0.0, 420.0)  # [m] image x of the section, as the sight distances below tell it

#: id, class, drivingDirection, first frame, frames, x at the first frame, xVelocity, y, width, height
VEHICLES = [(1, "Car", 2, 1, 10, 10.00, 30.00, 25.90, 4.50, 2.00),
            (2, "Truck", 2, 3, 10, 40.00, 25.00, 21.75, 16.00, 2.50),
            (3, "Car", 1, 1, 8, 400.00, -32.00, 9.60, 4.20, 1.90),
            (4, "Car", 1, 5, 8, 380.00, -28.00, 13.50, 4.80, 2.00)]


def highd_tables() -> dict[str, pd.DataFrame]:
    """The three tables of recording 01, keyed "tracks", "tracksMeta" and "recordingMeta"."""
    rows, meta = [], []
    for vid, cls, d, f0, n, x0, xv, y, w, h in VEHICLES:
        k = np.arange(n)
        x = np.round(x0 + xv * k / 25, 2)
        front = SECTION[1] - (x + w) if d == 2 else x - SECTION[0]
        back = x - SECTION[0] if d == 2 else SECTION[1] - (x + w)
        rows.append(pd.DataFrame({
            "frame": f0 + k, "id": vid, "x": x, "y": y, "width": w, "height": h, "xVelocity": xv,
            "yVelocity": np.round(0.01 * k, 2), "xAcceleration": 0.3, "yAcceleration": -0.02,
            "frontSightDistance": np.round(front, 2), "backSightDistance": np.round(back, 2),
            "dhw": 12.34 if vid == 1 else 0.0, "thw": 0.41 if vid == 1 else 0.0, "ttc": 2.5 if vid == 1 else 0.0,
            "precedingXVelocity": 25.0 if vid == 1 else 0.0, "precedingId": 2 if vid == 1 else 0,
            "followingId": 1 if vid == 2 else 0, "leftPrecedingId": 0, "leftAlongsideId": 0, "leftFollowingId": 0,
            "rightPrecedingId": 0, "rightAlongsideId": 0, "rightFollowingId": 0,
            "laneId": {1: 6, 2: 5, 3: 2, 4: 3}[vid]}))
        meta.append({"id": vid, "width": w, "height": h, "initialFrame": f0, "finalFrame": f0 + n - 1, "numFrames": n,
                     "class": cls, "drivingDirection": d, "traveledDistance": round(abs(xv) * (n - 1) / 25, 2),
                     "minXVelocity": abs(xv), "maxXVelocity": abs(xv), "meanXVelocity": abs(xv),
                     "minDHW": 12.34 if vid == 1 else -1.0, "minTHW": 0.41 if vid == 1 else -1.0,
                     "minTTC": 2.5 if vid == 1 else -1.0, "numLaneChanges": 0})
    tracks = pd.concat(rows, ignore_index=True)[list(TRACKS)]
    tracks_meta = pd.DataFrame(meta)[list(TRACKS_META)]
    recording = pd.DataFrame([{
        "id": 1, "frameRate": 25, "locationId": 2, "speedLimit": -1.0, "month": "09.2017", "weekDay": "Tue",
        "startTime": "08:38", "duration": 0.48, "totalDrivenDistance": float(tracks_meta["traveledDistance"].sum()),
        "totalDrivenTime": 1.44, "numVehicles": 4, "numCars": 3, "numTrucks": 1,
        "upperLaneMarkings": UPPER, "lowerLaneMarkings": LOWER}])[list(RECORDING_META)]
    return {"tracks": tracks, "tracksMeta": tracks_meta, "recordingMeta": recording}


def write_highd(folder: Path, tables: dict[str, pd.DataFrame] | None = None, nn: str = "01") -> Path:
    """Write the tables as NN_tracks.csv, NN_tracksMeta.csv, NN_recordingMeta.csv; the tracks path."""
    tables = highd_tables() if tables is None else tables
    folder.mkdir(parents=True, exist_ok=True)
    for name, df in tables.items():
        df.to_csv(folder / f"{nn}_{name}.csv", index=False, float_format="%.2f", lineterminator="\n")
    return folder / f"{nn}_tracks.csv"


def straight_traffic(rng: np.random.Generator, lanes: np.ndarray, n: int, T: int, first_id: int,
                     dt: float = 0.04, x_range: tuple[float, float] = (0.0, 420.0)) -> Traffic:
    """`n` vehicles on straight lines along lane centres `lanes` [m], entering at random samples."""
    enter = rng.integers(0, max(T // 2, 1), n)
    stay = rng.integers(1, T // 2 + 2, n)
    t = np.arange(T)
    present = (t >= enter[:, None]) & (t < np.minimum(enter + stay, T)[:, None])  # (n, T)
    v = rng.uniform(20.0, 38.0, n)  # [m/s]
    x0 = x_range[0] + rng.uniform(0, 0.3, n) * (x_range[1] - x_range[0])  # (n,) [m] where each enters
    x = x0[:, None] + v[:, None] * (t - enter[:, None]) * dt
    y = np.repeat(lanes[rng.integers(0, len(lanes), n)][:, None], T, axis=1) + rng.normal(0, 0.2, (n, 1))
    vy = np.full((n, T), 0.0)
    truck = rng.random(n) < 0.2
    return Traffic.from_dense(dt, np.arange(first_id, first_id + n), present,
                              length=np.where(truck, rng.uniform(12, 18, n), rng.uniform(3.8, 5.2, n)),
                              width=np.where(truck, 2.5, rng.uniform(1.7, 2.1, n)),
                              vehicle_class=np.where(truck, "Truck", "Car"),
                              x=x, y=y, vx=np.repeat(v[:, None], T, axis=1), vy=vy, ax=np.zeros((n, T)),
                              ay=np.zeros((n, T)), heading=np.zeros((n, T)))


def straight_scenarios(seed: int = 0, n: int = 12, T: int = 200, lanes: int = 3) -> list[Scenario]:
    """Both directions of a synthetic recording, with sources as the generator would give them."""
    rng = np.random.default_rng(seed)
    widths = rng.uniform(3.6, 4.0, lanes)
    road = Road(tuple(np.r_[0.0, np.cumsum(widths)]), 0.0, 420.0, speed_limit=None)
    out = []
    for d in (1, 2):
        traffic = straight_traffic(rng, road.centres, n, T, first_id=1 + (d - 1) * n)
        out.append(Scenario(road, traffic, {"direction": d, "recording_meta": {"locationId": 7}}))
    return out


def set_cell(path: Path, line: int, column: str, text: str) -> None:
    """Replace one cell of a CSV file (line 1 is the header)."""
    lines = path.read_text().split("\n")
    k = lines[0].split(",").index(column)
    cells = lines[line - 1].split(",")
    cells[k] = text
    lines[line - 1] = ",".join(cells)
    path.write_text("\n".join(lines))
