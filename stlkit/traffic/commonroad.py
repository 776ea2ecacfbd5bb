"""Read CommonRoad XML scenarios (versions 2020a and later) into Scenarios, and write them.

Each carriageway (`stlkit.traffic.carriageway`) becomes one Scenario in its own curvilinear road
frame (`stlkit.traffic.curvilinear`): x is the arc length s along the carriageway's reference
line, y the offset d to its left, and every vehicle's velocity, acceleration and heading are
taken relative to the line's tangent at the vehicle's foot point. On a straight road along +x
this is the file's own frame, with y measured from the right edge of lane 0.

commonroad-io is an optional extra, imported only when a CommonRoad file is read or written; every
problem with the file is a located `DataError` (file, lanelet or obstacle, time step).
"""

from __future__ import annotations

import warnings
import xml.etree.ElementTree as ET
from pathlib import Path
from typing import Any

import numpy as np

from stlkit.errors import DataError, UsageError
from stlkit.traffic.carriageway import Carriageway, carriageways
from stlkit.traffic.commonroad_states import Rows, obstacle_rows
from stlkit.traffic.curvilinear import Frame
from stlkit.traffic.world import Road, Scenario, Sign, Traffic

__all__ = ["INSTALL", "SUFFIXES", "is_commonroad", "commonroad_io", "read_commonroad", "write_commonroad"]

INSTALL = "pip install 'stlkit[commonroad]'"
SUFFIXES = (".xml",)
#: CommonRoad sign names (any country's enum) and German numbers that stlkit reads.
NO_OVERTAKING = {"NO_OVERTAKING_START", "276"}
NO_OVERTAKING_END = {"NO_OVERTAKING_END", "NO_OVERTAKING_TRUCKS_END", "ALL_MAX_SPEED_AND_OVERTAKING_END",
                     "280", "281", "282"}
MAX_SPEED = {"MAX_SPEED", "MAX_SPEED_ZONE_START", "274", "274.1"}
ON_ROAD = 1.0  # [m] a vehicle centre this far outside a carriageway's lanes still counts as on it


def lane_types(types) -> tuple[str, ...]:
    """One kind of lane (LANE_TYPES) per lane from its lanelets' types: a ramp or a shoulder where
    any of its lanelets is one, else main carriageway; () where every lane is main carriageway, as
    on a road without lane types."""
    def kind(found) -> str:
        return next((k for k in ("accessRamp", "exitRamp", "shoulder") if k in found), "mainCarriageWay")
    kinds = tuple(kind(set(t)) for t in types)
    return () if set(kinds) <= {"mainCarriageWay"} else kinds


def is_commonroad(path: str | Path) -> bool:
    return Path(path).suffix.lower() in SUFFIXES


def commonroad_io():
    """The commonroad package, or a UsageError that says how to install it."""
    try:
        import commonroad  # noqa: F401
        from commonroad.common.file_reader import CommonRoadFileReader  # noqa: F401
    except ImportError:
        raise UsageError(f"reading and writing CommonRoad scenarios needs commonroad-io, which is not installed: "
                         f"{INSTALL}") from None
    import commonroad

    return commonroad


def write_commonroad(scenarios, path: str | Path, *, force: bool = False) -> None:
    """Write scenarios as one CommonRoad XML file (see `stlkit.traffic.commonroad_write`)."""
    from stlkit.traffic.commonroad_write import write_commonroad as write

    write(scenarios, path, force=force)


# ---------------------------------------------------------------------------------------------
# Reading.

def read_commonroad(path: str | Path) -> list[Scenario]:
    """Every carriageway of a CommonRoad XML file as a Scenario, ordered by their smallest lanelet id."""
    path = Path(path)
    file = str(path)
    if not path.is_file():
        raise DataError("no such file", file=file)
    extra = _check_xml(path)
    commonroad_io()
    scenario = _open(path)
    dt = float(scenario.dt)
    if not dt > 0:
        raise DataError(f"timeStepSize must be a positive number of seconds, got {scenario.dt}", file=file)
    network = scenario.lanelet_network
    ways = carriageways(network.lanelets, file)
    dynamic, static = list(scenario.dynamic_obstacles), list(scenario.static_obstacles)
    steps = 1 + max([_last_step(o) for o in dynamic], default=0)
    rows = obstacle_rows(dynamic + static, steps, dt, file, extra)
    frames = [_frame(w, network, file) for w in ways]
    bounds = [_bounds(w, network, f) for w, f in zip(ways, frames)]
    owner = _assign(rows, frames, bounds, file)
    signs = {int(s.traffic_sign_id): s for s in network.traffic_signs}
    out = []
    for k, (way, frame, b) in enumerate(zip(ways, frames, bounds)):
        vehicles = np.flatnonzero(owner == k)
        traffic = _traffic(rows, vehicles, frame, dt, file, way)
        found, limits = _signs(way, network, signs, frame)
        limit = min((v for _, v in limits), default=None)
        road = Road(tuple(np.round(b, 9).tolist()), *frame.section, tuple(found), limit, lane_types(way.types))
        source: dict[str, Any] = {
            "format": "commonroad", "direction": k + 1, "commonroad_path": file,
            "commonroad": {"benchmark_id": str(scenario.scenario_id), "lanes": [list(lane) for lane in way.lanes],
                           "lane_types": [list(t) for t in way.types], "reference_lanelets": list(way.chain),
                           "reference_lane": way.reference, "speed_limits": [[s, v] for s, v in limits]}}
        if limit is not None:
            source["recording_meta"] = {"speedLimit": limit}
        out.append(Scenario(road, traffic, source))
    return out


def _check_xml(path: Path) -> dict[int, dict[str, float]]:
    """Check that the file is a CommonRoad XML scenario of version 2020a or later; return, per dynamic
    obstacle, the initial state's velocityY and accelerationY (commonroad-io leaves them out)."""
    file = str(path)
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError as err:
        line, column = err.position
        raise DataError(f"not XML: {str(err).split(':')[0]}; expected a CommonRoad scenario", file=file, line=line,
                        column=column + 1) from None
    if root.tag != "commonRoad":
        raise DataError(f"the root element is <{root.tag}>; expected <commonRoad>, a CommonRoad scenario", file=file)
    version = root.get("commonRoadVersion", "")
    if not version[:4].isdigit() or version < "2020a":
        raise DataError(f"commonRoadVersion {version!r}: stlkit reads CommonRoad 2020a and later", file=file)
    step = root.get("timeStepSize")
    try:
        ok = step is not None and float(step) > 0
    except ValueError:
        ok = False
    if not ok:
        raise DataError(f"timeStepSize {step!r}: expected a positive number of seconds", file=file)
    if root.find("lanelet") is None:
        raise DataError("the scenario has no <lanelet>: expected the road as lanelets", file=file)
    extra: dict[int, dict[str, float]] = {}
    for ob in root.iter("dynamicObstacle"):
        values = {}
        for tag, name in (("velocityY", "velocity_y"), ("accelerationY", "acceleration_y")):
            exact = ob.find(f"initialState/{tag}/exact")
            if exact is not None:
                try:
                    values[name] = float(exact.text)
                except (TypeError, ValueError):
                    raise DataError(f"obstacle {ob.get('id')}, initial state: {tag} {exact.text!r} is not a number",
                                    file=file) from None
        if values:
            extra[int(ob.get("id", -1))] = values
    return extra


def _open(path: Path):
    from commonroad.common.file_reader import CommonRoadFileReader

    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            scenario, _ = CommonRoadFileReader(str(path)).open()
    except DataError:
        raise
    except Exception as err:  # commonroad-io raises whatever its parsing meets; say it in one line
        text = " ".join(str(err).split()) or type(err).__name__
        raise DataError(f"commonroad-io cannot read the scenario: {type(err).__name__}: {text[:300]}",
                        file=str(path)) from None
    return scenario


def _last_step(obstacle) -> int:
    trajectory = getattr(getattr(obstacle, "prediction", None), "trajectory", None)
    if trajectory is None or not trajectory.state_list:
        return int(obstacle.initial_state.time_step) if obstacle.initial_state is not None else 0
    return int(trajectory.state_list[-1].time_step)


def _vertices(lanelet, side: str, file: str) -> np.ndarray:
    v = np.asarray(getattr(lanelet, f"{side}_vertices"), dtype=float)
    if v.ndim != 2 or v.shape[1] != 2 or len(v) < 2 or not np.isfinite(v).all():
        raise DataError(f"lanelet {lanelet.lanelet_id}: its {side} bound needs at least two points with x and y",
                        file=file)
    return v


def _frame(way: Carriageway, network, file: str) -> Frame:
    """The frame along the right border of the carriageway's reference lane."""
    line = np.vstack([_vertices(network.find_lanelet_by_id(i), "right", file) for i in way.chain])
    try:
        return Frame.along(line)
    except ValueError:
        raise DataError(f"lanelet {way.chain[0]}: its right bound has no length", file=file) from None


def _bounds(way: Carriageway, network, frame: Frame) -> np.ndarray:
    """Lane bounds (L + 1,) [m]: 0 at the reference lane's right edge, then each lane's mean width.

    The Road model has one width per lane, so a lane that narrows or widens along s gets its
    width averaged over its length (trapezoidal, along its centre line)."""
    widths = []
    for lane in way.lanes:
        total, length = 0.0, 0.0
        for i in lane:
            ll = network.find_lanelet_by_id(i)
            left, right = np.asarray(ll.left_vertices, float), np.asarray(ll.right_vertices, float)
            if len(left) != len(right):  # bounds sampled differently: their offsets in the frame
                w = np.array([np.nanmean(frame.project(left)[1]) - np.nanmean(frame.project(right)[1])])
                seg = np.array([1.0])
                total, length = total + w[0] * seg[0], length + seg[0]
                continue
            w = np.hypot(*(left - right).T)  # (V,) width at each vertex pair
            c = 0.5 * (left + right)
            seg = np.hypot(*np.diff(c, axis=0).T)  # (V - 1,)
            total += float(np.sum(0.5 * (w[:-1] + w[1:]) * seg))
            length += float(seg.sum())
        widths.append(total / length if length > 0 else float(np.mean(w)))
    w = np.asarray(widths)
    r = way.reference
    return np.r_[-np.cumsum(w[:r][::-1])[::-1], 0.0, np.cumsum(w[r:])]


def _assign(rows: Rows, frames: list[Frame], bounds: list[np.ndarray], file: str) -> np.ndarray:
    """The carriageway of every obstacle (N,): the one it is on for most of its time steps."""
    N = len(rows.ids)
    if len(frames) == 1 or N == 0:
        return np.zeros(N, dtype=np.int64)
    starts = rows.offsets[:-1]
    share = np.zeros((len(frames), N))
    for k, (frame, b) in enumerate(zip(frames, bounds)):  # one pass over all rows per carriageway
        s, d, angle, valid = frame.project(rows.xy)
        relative = np.angle(np.exp(1j * (rows.orientation - np.nan_to_num(angle))))
        on = valid & (d >= b[0] - ON_ROAD) & (d <= b[-1] + ON_ROAD) & (np.abs(relative) < np.pi / 2)
        share[k] = np.add.reduceat(on.astype(float), starts) / np.diff(rows.offsets)
    owner = np.argmax(share, axis=0)
    lost = np.flatnonzero(share.max(axis=0) == 0)
    if len(lost):
        raise DataError(f"obstacle {rows.ids[lost[0]]}: on none of the {len(frames)} carriageways at any time step "
                        "(its centre is never within a carriageway's lanes, driving along it)", file=file)
    return owner


def _traffic(rows: Rows, vehicles: np.ndarray, frame: Frame, dt: float, file: str, way: Carriageway) -> Traffic:
    """The traffic of the given obstacles (indices into rows) in the carriageway's frame."""
    count = np.diff(rows.offsets)[vehicles]
    take = np.concatenate([np.arange(rows.offsets[k], rows.offsets[k + 1]) for k in vehicles]) if len(vehicles) \
        else np.zeros(0, dtype=np.int64)  # (r,) rows of these vehicles, in order
    s, d, angle, valid = frame.project(rows.xy[take])
    if not valid.all():
        r = int(np.flatnonzero(~valid)[0])
        k = vehicles[np.searchsorted(np.cumsum(count), r, side="right")]
        lo, hi = frame.valid
        x, y = rows.xy[take][r]
        raise DataError(f"obstacle {rows.ids[k]}, time step {rows.time_step[take][r]}: its position ({x:.2f}, "
                        f"{y:.2f}) lies outside the reference line's valid range (s from {lo:.1f} to {hi:.1f} m "
                        f"along lanelets {', '.join(map(str, way.chain))})", file=file)
    t, n = np.c_[np.cos(angle), np.sin(angle)], np.c_[-np.sin(angle), np.cos(angle)]  # (r, 2) tangent, normal
    v, a = rows.velocity[take], rows.acceleration[take]
    heading = np.angle(np.exp(1j * (rows.orientation[take] - angle)))  # relative to the tangent, in (-π, π]
    return Traffic(dt=dt, ids=rows.ids[vehicles], start=rows.start[vehicles],
                   offsets=np.r_[0, np.cumsum(count)].astype(np.int64), x=s, y=d,
                   vx=np.sum(v * t, axis=1), vy=np.sum(v * n, axis=1), ax=np.sum(a * t, axis=1),
                   ay=np.sum(a * n, axis=1), heading=heading, length=rows.length[vehicles],
                   width=rows.width[vehicles], vehicle_class=rows.vehicle_class[vehicles])


def _signs(way: Carriageway, network, signs: dict, frame: Frame) -> tuple[list[Sign], list[tuple[float, float]]]:
    """The no-overtaking signs of a carriageway and its speed limits (s [m], limit [m/s]), by s.

    A sign stands where its position projects onto the carriageway; one without a position (or
    off the frame) at the start of the first lanelet that refers to it."""
    found: list[Sign] = []
    limits: list[tuple[float, float]] = []
    used: dict[int, float] = {}
    for i in sorted(way.lanelet_ids):
        ll = network.find_lanelet_by_id(i)
        for sid in sorted(ll.traffic_signs or ()):
            if sid in used or sid not in signs:
                continue
            sign = signs[sid]
            s = np.nan
            if getattr(sign, "position", None) is not None:
                s = frame.project(np.asarray(sign.position, float).reshape(1, 2))[0][0]
            if not np.isfinite(s):
                s = frame.project(np.asarray(ll.center_vertices, float)[:1])[0][0]
            if not np.isfinite(s):
                s = frame.section[0]
            used[sid] = float(s)
            for element in sign.traffic_sign_elements:
                eid = element.traffic_sign_element_id
                names = {str(getattr(eid, "name", "")), str(getattr(eid, "value", eid))}
                if names & NO_OVERTAKING:
                    found.append(Sign("no_overtaking", float(s)))
                elif names & NO_OVERTAKING_END:
                    found.append(Sign("no_overtaking_end", float(s)))
                elif names & MAX_SPEED and element.additional_values:
                    try:
                        limits.append((float(s), float(element.additional_values[0])))
                    except ValueError:
                        pass
    found.sort(key=lambda sg: (sg.x, sg.kind))
    limits.sort()
    return found, limits
