"""Write Scenarios as one CommonRoad XML file with commonroad-io's `CommonRoadFileWriter`.

Each scenario is a straight carriageway: its lanes become lanelets along the road frame's x,
split where a sign stands so that the lanelets that begin there refer to it (a CommonRoad sign
applies from the start of the lanelets that name it). The first scenario lies in the file's frame
as it is (global x, y = road x, y), so reading it back gives its numbers; the next one drives the
other way, turned by π about the origin and placed MEDIAN [m] left of the first, so that its
arc length is again its road x; further ones alternate. Vehicles become dynamic obstacles
with their trajectories: `velocity` and `acceleration` along the heading, `velocity_y` and
`acceleration_y` across it, so that every road-frame channel survives. A vehicle of one sample
cannot have a trajectory and is left out, with a warning.
"""

from __future__ import annotations

import inspect
import warnings
from pathlib import Path

import numpy as np

from stlkit.errors import DataError, UsageError
from stlkit.traffic.commonroad import commonroad_io
from stlkit.traffic.files import replacing

__all__ = ["DECIMALS", "ANGLE_DECIMALS", "MEDIAN", "write_commonroad"]

DECIMALS = 6  # values are rounded to 1e-6 (m, m/s, m/s²) before commonroad-io writes them
#: Orientations keep 12 decimals: a vehicle's box extents follow from its heading, and highD rounds
#: them to 0.01 m, so a heading off by 1e-6 rad would tip some of them to the next centimetre.
ANGLE_DECIMALS = 12
MEDIAN = 4.5  # [m] between neighbouring carriageways, as in the highD layout
SIGN_OFFSET = 1.0  # [m] a sign stands this far right of the carriageway


def write_commonroad(scenarios, path: str | Path, *, force: bool = False) -> None:
    """Write scenarios (one carriageway each) as the CommonRoad XML file `path`, atomically.

    An existing file is replaced only with `force`."""
    path = Path(path)
    if path.suffix.lower() != ".xml":
        raise UsageError(f"{path}: a CommonRoad scenario is written as a .xml file")
    if path.exists() and not force:
        raise UsageError(f"{path} already exists; force it (stlkit convert --force) to replace it")
    commonroad_io()
    scenarios = sorted(scenarios, key=lambda s: s.source.get("direction") or 0)
    if not scenarios:
        raise DataError("no scenario to write", file=str(path))
    dts = {round(s.traffic.dt, 12) for s in scenarios}
    if len(dts) != 1:
        raise DataError(f"the scenarios have different sample periods {sorted(dts)} s; a CommonRoad scenario has one",
                        file=str(path))
    ids = np.concatenate([s.traffic.ids[s.traffic.count > 0] for s in scenarios])
    if len(np.unique(ids)) != len(ids) or (ids < 0).any():
        raise DataError("vehicle ids must be unique across the scenarios and not negative (CommonRoad obstacle ids)",
                        file=str(path))
    from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile
    from commonroad.planning.planning_problem import PlanningProblemSet
    from commonroad.scenario.scenario import Scenario, ScenarioID

    cr = Scenario(dt=float(scenarios[0].traffic.dt), scenario_id=ScenarioID(country_id="DEU", map_name="stlkit",
                                                                            map_id=1))
    next_id = [max(1000, 10 ** len(str(int(ids.max()) + 1))) if len(ids) else 1000]

    def new_id() -> int:
        next_id[0] += 1
        return next_id[0]

    top = None
    for k, s in enumerate(scenarios):
        b = s.road.bounds
        if k == 0:
            turn, shift = 0, np.zeros(2)
        elif k % 2:  # turned by π: global = shift - road
            turn, shift = 1, np.array([0.0, top + MEDIAN + b[-1]])
        else:
            turn, shift = 0, np.array([0.0, top + MEDIAN - b[0]])
        place = _placement(turn, shift)
        _add_road(cr, s, place, turn, new_id)
        _add_vehicles(cr, s, place, turn, str(path))
        edges = place(np.array([[s.road.x_min, b[0]], [s.road.x_min, b[-1]]]))[:, 1]
        top = float(max(edges.max(), top if top is not None else -np.inf))
    kwargs = {"author": "stlkit", "affiliation": "", "source": "stlkit", "tags": set(), "decimal_precision": 15}
    if "file_format" in inspect.signature(CommonRoadFileWriter.__init__).parameters:
        from commonroad.common.util import FileFormat

        kwargs["file_format"] = FileFormat.XML
    path.parent.mkdir(parents=True, exist_ok=True)
    with replacing(path) as tmp:
        CommonRoadFileWriter(cr, PlanningProblemSet(), **kwargs).write_to_file(str(tmp), OverwriteExistingFile.ALWAYS)


def _placement(turn: int, shift: np.ndarray):
    """Road frame (M, 2) -> the file's frame (M, 2): a turn by `turn` · π, then a shift."""
    sign = -1.0 if turn else 1.0
    return lambda xy: np.round(shift + sign * np.asarray(xy, dtype=float), DECIMALS) + 0.0


def _add_road(cr, scenario, place, turn: int, new_id) -> None:
    from commonroad.scenario.lanelet import Lanelet, LaneletType
    from commonroad.scenario.traffic_sign import TrafficSign, TrafficSignElement, TrafficSignIDGermany

    road = scenario.road
    b = road.bounds
    cuts = sorted({float(sg.x) for sg in road.signs if road.x_min < sg.x < road.x_max})
    xs = [road.x_min, *cuts, road.x_max]  # (J + 1,) segment ends
    types = scenario.source.get("commonroad", {}).get("lane_types")
    if not (isinstance(types, list) and len(types) == road.num_lanes):  # the road's own kinds of lane, else main
        types = [[t] for t in road.lane_types] if road.lane_types else [["mainCarriageWay"]] * road.num_lanes
    known = {t.value: t for t in LaneletType}
    grid = [[new_id() for _ in range(len(xs) - 1)] for _ in range(road.num_lanes)]  # lanelet id of lane i, piece j
    for i in range(road.num_lanes):
        for j in range(len(xs) - 1):
            x = np.array([xs[j], xs[j + 1]])
            right, left = place(np.c_[x, [b[i]] * 2]), place(np.c_[x, [b[i + 1]] * 2])
            cr.add_objects(Lanelet(
                left, 0.5 * (left + right), right, grid[i][j],
                predecessor=[grid[i][j - 1]] if j > 0 else [], successor=[grid[i][j + 1]] if j < len(xs) - 2 else [],
                adjacent_left=grid[i + 1][j] if i + 1 < road.num_lanes else None,
                adjacent_left_same_direction=True if i + 1 < road.num_lanes else None,
                adjacent_right=grid[i - 1][j] if i > 0 else None, adjacent_right_same_direction=True if i > 0 else None,
                lanelet_type={known[t] for t in types[i] if t in known} or {LaneletType.MAIN_CARRIAGE_WAY}))

    def sign(element, x: float) -> None:
        j = min(max(int(np.searchsorted(xs, x, side="right")) - 1, 0), len(xs) - 2)
        lanelets = {grid[i][j] for i in range(road.num_lanes)}
        position = place(np.array([[x, b[0] - SIGN_OFFSET]]))[0]
        cr.add_objects(TrafficSign(new_id(), [element], lanelets, position), lanelet_ids=lanelets)

    if road.speed_limit is not None:
        sign(TrafficSignElement(TrafficSignIDGermany.MAX_SPEED, [str(float(road.speed_limit))]), road.x_min)
    for sg in road.signs:
        kind = TrafficSignIDGermany.NO_OVERTAKING_START if sg.kind == "no_overtaking" else \
            TrafficSignIDGermany.NO_OVERTAKING_END
        sign(TrafficSignElement(kind, []), float(sg.x))


def _rectangle(length: float, width: float):
    try:
        from commonroad.geometry.obstacle_shapes.rect_obstacle_shape import RectObstacleShape

        return RectObstacleShape(width=float(width), length=float(length))
    except ImportError:  # commonroad-io before 2025
        from commonroad.geometry.shape import Rectangle

        return Rectangle(float(length), float(width))


def _obstacle_type(vehicle_class: str):
    from commonroad.scenario.obstacle import ObstacleType

    name = str(vehicle_class)
    for value in (name[:1].lower() + name[1:], name.lower()):
        try:
            return ObstacleType(value)
        except ValueError:
            pass
    return ObstacleType.UNKNOWN


def _heading(t) -> np.ndarray:
    """The orientation to write for every row (R,) [rad].

    CommonRoad has no recorded boxes, only a rectangle at an orientation. Where the traffic records
    boxes (highD: the drone's axis-aligned box, `Traffic.box`), the orientation is the one whose
    rotated rectangle has the recorded box's width across the road (on the side the heading turns
    to), so that reading the file back gives the same boxes; elsewhere it is the heading.
    """
    if t.box is None:
        return t.heading
    k = t.row_vehicle
    L, W = t.length[k], t.width[k]
    # L sin θ + W cos θ = box width, for 0 <= θ <= atan(L / W): θ = asin(box / hypot(L, W)) - atan2(W, L).
    ratio = np.clip(t.box[:, 1] / np.hypot(L, W), 0.0, 1.0)
    theta = np.clip(np.arcsin(ratio) - np.arctan2(W, L), 0.0, None)
    return np.copysign(theta, t.heading) * np.where(np.cos(t.heading) < 0, -1.0, 1.0) + \
        np.where(np.cos(t.heading) < 0, np.pi, 0.0)


def _add_vehicles(cr, scenario, place, turn: int, file: str) -> None:
    from commonroad.prediction.prediction import TrajectoryPrediction
    from commonroad.scenario.obstacle import DynamicObstacle
    from commonroad.scenario.state import CustomState, InitialState
    from commonroad.scenario.trajectory import Trajectory

    t = scenario.traffic
    h = _heading(t)
    c, s = np.cos(h), np.sin(h)
    # Vehicle-frame components (rotation-invariant) and the file's orientation, all rows (R,) at once.
    lon_v, lat_v = np.round(t.vx * c + t.vy * s, DECIMALS) + 0.0, np.round(-t.vx * s + t.vy * c, DECIMALS) + 0.0
    lon_a, lat_a = np.round(t.ax * c + t.ay * s, DECIMALS) + 0.0, np.round(-t.ax * s + t.ay * c, DECIMALS) + 0.0
    theta = np.round(np.angle(np.exp(1j * (h + np.pi * turn))), ANGLE_DECIMALS) + 0.0
    xy = place(np.c_[t.x, t.y])
    steps = t.row_sample
    single = [int(i) for i in t.ids[t.count == 1]]
    if single:
        warnings.warn(f"{file}: vehicles {single[:5]}{' …' if len(single) > 5 else ''} have one sample and no "
                      "trajectory; CommonRoad needs one, so they are left out", stacklevel=3)
    for k in np.flatnonzero(t.count > 1):  # commonroad-io wants one object per state
        rows = range(t.offsets[k], t.offsets[k + 1])
        states = [dict(time_step=int(steps[r]), position=xy[r], orientation=float(theta[r]),
                       velocity=float(lon_v[r]), velocity_y=float(lat_v[r]), acceleration=float(lon_a[r]),
                       acceleration_y=float(lat_a[r])) for r in rows]
        first = states[0]
        initial = InitialState(**{n: first[n] for n in ("time_step", "position", "orientation", "velocity",
                                                         "acceleration")})
        # commonroad-io's InitialState has no lateral velocity or acceleration; written anyway (the
        # format allows velocityY), they are read back by stlkit's reader.
        initial.velocity_y, initial.acceleration_y = first["velocity_y"], first["acceleration_y"]
        shape = _rectangle(t.length[k], t.width[k])
        trajectory = Trajectory(first["time_step"] + 1, [CustomState(**st) for st in states[1:]])
        try:
            cr.add_objects(DynamicObstacle(int(t.ids[k]), _obstacle_type(t.vehicle_class[k]), shape, initial,
                                           TrajectoryPrediction(trajectory, shape)))
        except (AssertionError, ValueError) as err:
            raise DataError(f"vehicle {t.ids[k]}: commonroad-io refuses it: {err}", file=file) from None
