"""The traffic world in the road frame: a straight carriageway and the vehicles on it.

The road frame has x [m] along the driving direction and y [m] to the left of it; lane 0 is the
rightmost lane. Every reader (highD, the plain CSV) and the traffic generator produce these
objects, and everything above them (predicates, planner, learning) consumes only these.

Vehicles are stored row-wise (one row per vehicle and sample, sorted by vehicle then sample)
rather than as dense [N, T] arrays: a 17-minute highD recording has ~1 000 vehicles over 22 500
frames, but each vehicle is on the road for only ~15 s, so a dense layout would be ~60x larger than
the data. `Traffic.window` cuts out the dense [N, T] arrays of a time window when they are needed.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field
from typing import Any, Mapping

import numpy as np

from stlkit.errors import DataError

__all__ = ["SIGN_KINDS", "LANE_TYPES", "EGO_LENGTH", "EGO_WIDTH", "CHANNELS", "extents", "rotated_extents", "Sign", "Road",
           "Dense", "Cut", "Traffic", "Scenario"]

SIGN_KINDS = ("no_overtaking", "no_overtaking_end")
#: The kinds of lane a road may have (CommonRoad's lanelet types of an interstate).
LANE_TYPES = ("mainCarriageWay", "accessRamp", "exitRamp", "shoulder")

#: The ego vehicle that the planner drives and that the experiments add to recorded traffic:
#: length × width [m] (CommonRoad's vehicle type 2, a BMW 320i, as in the paper).
EGO_LENGTH, EGO_WIDTH = 4.508, 1.61

#: The per-row kinematic channels of `Traffic`, in road-frame units.
CHANNELS = ("x", "y", "vx", "vy", "ax", "ay", "heading")


def extents(length, width, heading=None) -> tuple[np.ndarray, np.ndarray]:
    """Half extents [m] along x and y of a vehicle's axis-aligned bounding box.

    With no heading, the box is the recorded one (highD records axis-aligned boxes); with a
    heading θ, it is the bounding box of the rectangle rotated by θ.
    """
    if heading is None:
        return np.asarray(length) / 2.0, np.asarray(width) / 2.0
    return rotated_extents(length, width, np.cos(heading), np.sin(heading))


def rotated_extents(length, width, cos, sin) -> tuple[np.ndarray, np.ndarray]:
    """Half extents [m] along x and y of the box around a rectangle whose heading has this cos, sin."""
    c, s = np.abs(cos), np.abs(sin)
    return 0.5 * (length * c + width * s), 0.5 * (length * s + width * c)


@dataclass(frozen=True)
class Sign:
    """A traffic sign beside the road at road-frame position `x` [m]."""

    kind: str  # one of SIGN_KINDS
    x: float  # [m]

    def __post_init__(self) -> None:
        if self.kind not in SIGN_KINDS:
            raise DataError(f"unknown sign kind {self.kind!r}, expected one of {SIGN_KINDS}")


@dataclass(frozen=True)
class Road:
    """A straight multi-lane carriageway.

    `lane_bounds[i]` and `lane_bounds[i + 1]` are the right and left bound [m] of lane i, so the
    bounds increase strictly and there are len(lane_bounds) - 1 lanes.
    """

    lane_bounds: tuple[float, ...]  # (L + 1,) [m], increasing; lane i is [b[i], b[i+1]]
    x_min: float  # [m] start of the section
    x_max: float  # [m] end of the section
    signs: tuple[Sign, ...] = ()
    speed_limit: float | None = None  # [m/s], None when there is none
    #: What each lane is, one of LANE_TYPES per lane (CommonRoad's lanelet types); empty: every
    #: lane is main carriageway, as on highD's roads.
    lane_types: tuple[str, ...] = ()

    def __post_init__(self) -> None:
        b = np.asarray(self.lane_bounds, dtype=float)
        if b.ndim != 1 or len(b) < 2 or not np.all(np.diff(b) > 0):
            raise DataError(f"lane bounds must be at least two strictly increasing values, got {self.lane_bounds}")
        if self.lane_types and (len(self.lane_types) != len(b) - 1 or not set(self.lane_types) <= set(LANE_TYPES)):
            raise DataError(f"lane types must be one of {', '.join(LANE_TYPES)} for each of the {len(b) - 1} lanes, "
                            f"got {list(self.lane_types)}")
        if not self.x_max > self.x_min:
            raise DataError(f"road section must have x_max > x_min, got [{self.x_min}, {self.x_max}]")

    @property
    def num_lanes(self) -> int:
        return len(self.lane_bounds) - 1

    @property
    def bounds(self) -> np.ndarray:
        """Lane bounds as an array, shape (L + 1,) [m]."""
        return np.asarray(self.lane_bounds, dtype=float)

    def lanes_of_type(self, kind: str) -> np.ndarray:
        """The indices of the lanes of one kind (LANE_TYPES), in order; every lane is main carriageway
        on a road without lane types."""
        types = self.lane_types or ("mainCarriageWay",) * self.num_lanes
        return np.flatnonzero(np.asarray(types) == kind)

    @property
    def centres(self) -> np.ndarray:
        """Lane centre lines, shape (L,) [m]."""
        b = self.bounds
        return 0.5 * (b[:-1] + b[1:])

    def occupied_lanes(self, right: np.ndarray, left: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First and last lane whose open interval the lateral extent (right, left) [m] overlaps;
        first > last when it overlaps none (off the road)."""
        b = self.bounds
        first = np.maximum(np.searchsorted(b, right, side="right") - 1, 0)
        last = np.minimum(np.searchsorted(b, left, side="left") - 1, self.num_lanes - 1)
        return first, last

    def lane_of(self, y: np.ndarray) -> np.ndarray:
        """Index of the lane that contains each y [m]; -1 right of the road, L left of it."""
        return np.searchsorted(self.bounds, np.asarray(y, dtype=float), side="right") - 1

    def with_signs(self, signs: tuple[Sign, ...]) -> Road:
        return Road(self.lane_bounds, self.x_min, self.x_max, tuple(signs), self.speed_limit)


@dataclass(frozen=True)
class Dense:
    """Dense arrays of a set of vehicles over a time window; NaN where a vehicle is absent.

    Every channel has shape (N, T). `t0` is the sample index of column 0 in the `Traffic` it
    was cut from.
    """

    ids: np.ndarray  # (N,) int64
    t0: int
    x: np.ndarray  # (N, T) [m] centre
    y: np.ndarray  # (N, T) [m] centre
    vx: np.ndarray  # (N, T) [m/s]
    vy: np.ndarray  # (N, T) [m/s]
    ax: np.ndarray  # (N, T) [m/s²]
    ay: np.ndarray  # (N, T) [m/s²]
    heading: np.ndarray  # (N, T) [rad]
    length: np.ndarray  # (N,) [m]
    width: np.ndarray  # (N,) [m]
    present: np.ndarray  # (N, T) bool


@dataclass(frozen=True)
class Cut:
    """Where the rows of some vehicles land in dense (N, T) arrays of a time window."""

    vehicles: np.ndarray  # (N,) vehicle indices k
    t0: int
    slot: np.ndarray  # (r,) dense row of each row taken
    col: np.ndarray  # (r,) dense column of each row taken
    rows: np.ndarray  # (r,) the rows taken
    present: np.ndarray  # (N, T) bool

    def dense(self, values: np.ndarray) -> np.ndarray:
        """(R,) row values -> (N, T), NaN where a vehicle is absent."""
        return self.spread(values[self.rows])

    def spread(self, taken: np.ndarray) -> np.ndarray:
        """(r,) values of the rows taken, in their order -> (N, T), NaN where a vehicle is absent."""
        a = np.full(self.present.size, np.nan)
        a[self.flat] = taken  # one flat index scatters faster than two
        return a.reshape(self.present.shape)

    @functools.cached_property
    def flat(self) -> np.ndarray:
        """(r,) flat index of each row taken in the (N, T) arrays."""
        return self.slot * self.present.shape[1] + self.col

    def per_vehicle(self, values: np.ndarray) -> np.ndarray:
        """(K,) values per vehicle of the traffic -> (N, 1), for the vehicles of the cut."""
        return np.asarray(values)[self.vehicles][:, None]


@dataclass(frozen=True)
class Traffic:
    """The vehicles of a scenario, one row per vehicle and sample.

    Rows of vehicle k are `offsets[k]:offsets[k+1]`; they cover the consecutive samples
    `start[k] .. start[k] + count[k] - 1` of the scenario's time axis (sample s is at time s*dt).
    """

    dt: float  # [s] sample period
    ids: np.ndarray  # (N,) int64 vehicle ids, unique
    start: np.ndarray  # (N,) int64 first sample of each vehicle
    offsets: np.ndarray  # (N + 1,) int64 row offsets
    x: np.ndarray  # (R,) [m] centre
    y: np.ndarray  # (R,) [m] centre
    vx: np.ndarray  # (R,) [m/s]
    vy: np.ndarray  # (R,) [m/s]
    ax: np.ndarray  # (R,) [m/s²]
    ay: np.ndarray  # (R,) [m/s²]
    heading: np.ndarray  # (R,) [rad]
    length: np.ndarray  # (N,) [m] extent along the vehicle's heading
    width: np.ndarray  # (N,) [m]
    vehicle_class: np.ndarray  # (N,) str, "Car" or "Truck" in highD
    #: The recorded axis-aligned box of every row, (R, 2) [m] along x and along y, as a drone records
    #: it (highD); None: a vehicle occupies the box around its length × width rectangle at its heading.
    box: np.ndarray | None = None
    #: The input's own numeric columns that are not channels (highD's dhw, thw, ttc, ...), (R,) each,
    #: as recorded; rules read them as signals of each vehicle.
    columns: Mapping[str, np.ndarray] = field(default_factory=dict)
    #: The input's own per-vehicle columns (highD's tracksMeta statistics), (N,) each, as recorded;
    #: rules read them as signals that are constant over a vehicle's samples.
    vehicle_columns: Mapping[str, np.ndarray] = field(default_factory=dict)

    @property
    def num_vehicles(self) -> int:
        return len(self.ids)

    @property
    def count(self) -> np.ndarray:
        """Samples per vehicle, shape (N,)."""
        return np.diff(self.offsets)

    @property
    def end(self) -> np.ndarray:
        """One past the last sample of each vehicle, shape (N,)."""
        return self.start + self.count

    @property
    def num_samples(self) -> int:
        """Length of the scenario's time axis: one past the last sample of any vehicle."""
        return int(self.end.max()) if len(self.ids) else 0

    @property
    def row_vehicle(self) -> np.ndarray:
        """Vehicle index k of every row, shape (R,)."""
        return np.repeat(np.arange(len(self.ids)), self.count)

    @property
    def row_sample(self) -> np.ndarray:
        """Sample index of every row, shape (R,)."""
        k = self.row_vehicle
        return self.start[k] + (np.arange(len(k)) - self.offsets[k])

    def index_of(self, vehicle_id: int) -> int:
        """Position k of a vehicle id; KeyError when it is not in the traffic."""
        hit = np.flatnonzero(self.ids == vehicle_id)
        if len(hit) == 0:
            raise KeyError(vehicle_id)
        return int(hit[0])

    def cut(self, t0: int, t1: int, vehicles: np.ndarray | None = None) -> Cut:
        """Where the rows of the given vehicle indices (all by default) fall in dense arrays of
        samples t0 .. t1-1."""
        ks = np.arange(len(self.ids)) if vehicles is None else np.asarray(vehicles, dtype=np.int64)
        T = max(int(t1) - int(t0), 0)
        lo = np.clip(self.start[ks], t0, t1)  # (N,) first sample inside the window
        hi = np.clip(self.end[ks], t0, t1)
        slot, sample, rows = self.rows_between(ks, lo, hi)  # slot: (r,) row of the dense array
        col = sample - t0  # (r,) column of the dense array
        present = np.zeros((len(ks), T), dtype=bool)
        present[slot, col] = True
        return Cut(ks, int(t0), slot, col, rows, present)

    def rows_between(self, ks: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, ...]:
        """The rows of vehicles ks (n,) at samples lo .. hi - 1 (n,) each, which lie within their
        tracks: (entry, sample, row) of every row taken, (r,) each, entry by entry."""
        n = np.maximum(hi - lo, 0)
        entry = np.repeat(np.arange(len(ks)), n)
        sample = np.repeat(lo, n) + np.arange(n.sum()) - np.repeat(np.cumsum(n) - n, n)
        k = ks[entry]
        return entry, sample, self.offsets[k] + sample - self.start[k]

    def window(self, t0: int, t1: int, vehicles: np.ndarray | None = None) -> Dense:
        """Dense (N, T) arrays of samples t0 .. t1-1 for the given vehicle indices (all by default)."""
        c = self.cut(t0, t1, vehicles)
        ks = c.vehicles
        return Dense(ids=self.ids[ks], t0=c.t0, length=self.length[ks], width=self.width[ks], present=c.present,
                     **{name: c.dense(getattr(self, name)) for name in CHANNELS})

    @staticmethod
    def from_dense(dt: float, ids: np.ndarray, present: np.ndarray, length: np.ndarray, width: np.ndarray,
                   vehicle_class: np.ndarray | None = None, **channels: np.ndarray) -> Traffic:
        """Build Traffic from dense (N, T) channels and a presence mask.

        Each vehicle's present samples must be consecutive; absent samples are dropped.
        """
        present = np.asarray(present, dtype=bool)
        N, T = present.shape
        count = present.sum(axis=1)
        start = np.where(count > 0, present.argmax(axis=1), 0)
        idx = np.arange(T)
        span_ok = ((idx >= start[:, None]) & (idx < (start + count)[:, None])) == present
        if not span_ok.all():
            bad = int(np.flatnonzero(~span_ok.all(axis=1))[0])
            raise DataError(f"vehicle {ids[bad]} is present on samples that are not consecutive")
        offsets = np.concatenate([[0], np.cumsum(count)]).astype(np.int64)
        rows = {name: np.asarray(channels[name], dtype=float)[present] for name in CHANNELS}
        vclass = np.asarray(vehicle_class if vehicle_class is not None else ["Car"] * N, dtype=object)
        return Traffic(dt=float(dt), ids=np.asarray(ids, dtype=np.int64), start=start.astype(np.int64),
                       offsets=offsets, length=np.asarray(length, float), width=np.asarray(width, float),
                       vehicle_class=vclass, **rows)


@dataclass(frozen=True)
class Scenario:
    """A road, the traffic on it, and where it came from.

    `source` holds what a writer needs to reproduce the original file (for highD: the
    recordingMeta fields, the driving direction and the transform into the road frame).
    """

    road: Road
    traffic: Traffic
    source: dict[str, Any] = field(default_factory=dict)
