"""Small CommonRoad scenarios built with commonroad-io for the tests: lanelets, obstacles, signs.

Nothing is downloaded: every scenario is made here, straight or bent along an arc.
"""

from __future__ import annotations

import inspect

import numpy as np

LANE = 3.5  # [m]


def arc(s: np.ndarray, d: np.ndarray, radius: float | None, x0: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """Road (s, d) -> global points (M, 2) and tangent angles (M,): straight along +x from (x0, 0),
    or bent to the left along an arc of `radius` [m] that starts there heading +x; d = 0 is the arc."""
    s, d = np.asarray(s, float), np.asarray(d, float)
    if radius is None:
        return np.c_[s, d], np.zeros_like(s)
    phi = (s - x0) / radius
    return np.c_[x0 + (radius - d) * np.sin(phi), radius - (radius - d) * np.cos(phi)], phi


class Builder:
    """Collects lanelets, obstacles and signs, then writes one CommonRoad XML file."""

    def __init__(self, dt: float = 0.1):
        from commonroad.scenario.scenario import Scenario, ScenarioID

        self.scenario = Scenario(dt=dt, scenario_id=ScenarioID(country_id="DEU", map_name="Test", map_id=1))

    def lanelet(self, lid: int, right: np.ndarray, left: np.ndarray, types=("mainCarriageWay",), **links) -> None:
        from commonroad.scenario.lanelet import Lanelet, LaneletType

        right, left = np.asarray(right, float), np.asarray(left, float)
        self.scenario.add_objects(Lanelet(left, 0.5 * (left + right), right, lid,
                                          lanelet_type={LaneletType(t) for t in types}, **links))

    def road(self, x0: float, x1: float, lanes: int, radius: float | None = None, first_id: int = 100,
             step: float = 2.0, width: float = LANE) -> list[int]:
        """`lanes` parallel lanelets from s = x0 to x1 (vertices every `step` m); their ids."""
        s = np.linspace(x0, x1, int(round((x1 - x0) / step)) + 1)
        ids = [first_id + i for i in range(lanes)]
        for i, lid in enumerate(ids):
            right, _ = arc(s, np.full_like(s, i * width), radius, x0)
            left, _ = arc(s, np.full_like(s, (i + 1) * width), radius, x0)
            links = {}
            if i > 0:
                links.update(adjacent_right=ids[i - 1], adjacent_right_same_direction=True)
            if i < lanes - 1:
                links.update(adjacent_left=ids[i + 1], adjacent_left_same_direction=True)
            self.lanelet(lid, right, left, **links)
        return ids

    def vehicle(self, oid: int, t0: int, xy: np.ndarray, theta: np.ndarray, v: np.ndarray, a: np.ndarray,
                length: float = 4.5, width: float = 1.8, kind: str = "car", v_lat=None, a_lat=None,
                shape=None) -> None:
        from commonroad.prediction.prediction import TrajectoryPrediction
        from commonroad.scenario.obstacle import DynamicObstacle, ObstacleType
        from commonroad.scenario.state import CustomState, InitialState
        from commonroad.scenario.trajectory import Trajectory

        n = len(xy)
        v_lat = np.zeros(n) if v_lat is None else v_lat
        a_lat = np.zeros(n) if a_lat is None else a_lat
        states = [dict(time_step=t0 + k, position=np.asarray(xy[k], float), orientation=float(theta[k]),
                       velocity=float(v[k]), acceleration=float(a[k])) for k in range(n)]
        init = InitialState(**states[0])
        init.velocity_y, init.acceleration_y = float(v_lat[0]), float(a_lat[0])  # written as velocityY, ...
        rest = [CustomState(**st, velocity_y=float(v_lat[k + 1]), acceleration_y=float(a_lat[k + 1]))
                for k, st in enumerate(states[1:])]
        shape = shape or rectangle(length, width)
        self.scenario.add_objects(DynamicObstacle(oid, ObstacleType(kind), shape, init,
                                                  TrajectoryPrediction(Trajectory(t0 + 1, rest), shape)))

    def static(self, oid: int, xy, theta: float, length: float = 4.5, width: float = 1.8) -> None:
        from commonroad.scenario.obstacle import ObstacleType, StaticObstacle
        from commonroad.scenario.state import InitialState

        init = InitialState(time_step=0, position=np.asarray(xy, float), orientation=theta, velocity=0.0,
                            acceleration=0.0)
        self.scenario.add_objects(StaticObstacle(oid, ObstacleType("parkedVehicle"), rectangle(length, width), init))

    def sign(self, sid: int, name: str, lanelets: set[int], position, values=()) -> None:
        from commonroad.scenario.traffic_sign import TrafficSign, TrafficSignElement, TrafficSignIDGermany

        element = TrafficSignElement(TrafficSignIDGermany[name], [str(v) for v in values])
        self.scenario.add_objects(TrafficSign(sid, [element], set(lanelets), np.asarray(position, float)),
                                  lanelet_ids=set(lanelets))

    def write(self, path) -> str:
        from commonroad.common.file_writer import CommonRoadFileWriter, OverwriteExistingFile
        from commonroad.planning.planning_problem import PlanningProblemSet

        kwargs = {"author": "tests", "affiliation": "", "source": "tests", "tags": set(), "decimal_precision": 12}
        if "file_format" in inspect.signature(CommonRoadFileWriter.__init__).parameters:
            from commonroad.common.util import FileFormat

            kwargs["file_format"] = FileFormat.XML
        CommonRoadFileWriter(self.scenario, PlanningProblemSet(), **kwargs).write_to_file(
            str(path), OverwriteExistingFile.ALWAYS)
        return str(path)


def rectangle(length: float, width: float):
    try:
        from commonroad.geometry.obstacle_shapes.rect_obstacle_shape import RectObstacleShape

        return RectObstacleShape(width=width, length=length)
    except ImportError:
        from commonroad.geometry.shape import Rectangle

        return Rectangle(length, width)


def circle(radius: float):
    try:
        from commonroad.geometry.obstacle_shapes.circle_obstacle_shape import CircleObstacleShape

        return CircleObstacleShape(radius=radius)
    except ImportError:
        from commonroad.geometry.shape import Circle

        return Circle(radius)


def bent_copy(scenario, path, radius: float | None, step: float = 2.0) -> str:
    """The traffic of a stlkit Scenario (lane 0 from y = 0) as a CommonRoad file, on its road bent
    along an arc of `radius` (None: straight): positions bent, orientations turned with the road,
    velocities and accelerations kept in the vehicle's frame."""
    road, t = scenario.road, scenario.traffic
    b = Builder(dt=t.dt)
    b.road(road.x_min, road.x_max, road.num_lanes, radius, first_id=10_000, step=step,
           width=float(np.diff(road.bounds).mean()))
    h = t.heading
    c, s = np.cos(h), np.sin(h)
    xy, phi = arc(t.x, t.y, radius, road.x_min)
    for k in range(t.num_vehicles):
        r = slice(t.offsets[k], t.offsets[k + 1])
        b.vehicle(int(t.ids[k]), int(t.start[k]), xy[r], (h + phi)[r], (t.vx * c + t.vy * s)[r],
                  (t.ax * c + t.ay * s)[r], float(t.length[k]), float(t.width[k]),
                  "truck" if t.vehicle_class[k] == "Truck" else "car",
                  v_lat=(-t.vx * s + t.vy * c)[r], a_lat=(-t.ax * s + t.ay * c)[r])
    return b.write(path)
