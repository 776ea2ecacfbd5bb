"""highway-env's road and vehicles in stlkit's road frame.

highway-env draws its world as a screen does: x to the right (the driving direction of a highway),
y *downwards*, so a driver's left is -y, headings turn clockwise, and its lane 0 (y = 0) is the
*leftmost* lane. stlkit's road frame (`stlkit.traffic.world`) has y to the left and lane 0 the
rightmost. The conversion mirrors y about the road's right edge:

    x = x_hw                      y = y0 - y_hw,   y0 = the highway-env y of the right road edge
    vx = v·cos ψ_hw               vy = -v·sin ψ_hw
    ax = a·cos ψ_hw               ay = -a·sin ψ_hw        (a: the vehicle's commanded acceleration)
    ψ = -ψ_hw (wrapped to (-π, π])

so the right edge is y = 0 and highway-env lane i of L is stlkit lane L - 1 - i. Only roads made of
straight lanes along +x can be converted (highway-v0, highway-fast-v0); any other road (merges,
exits, roundabouts, oncoming lanes) is refused, because the traffic predicates assume one straight
carriageway.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from stlkit.envs.snapshots import Snapshot
from stlkit.traffic.world import Road, Sign

__all__ = ["HighwayRoad", "road_frame", "signs_of", "vehicle_rows", "to_road_frame"]


@dataclass(frozen=True)
class HighwayRoad:
    """A highway-env road as a stlkit `Road`, and the mirror line of the conversion."""

    road: Road
    y0: float  # [m] highway-env y of the right road edge: y = y0 - y_hw

    @property
    def num_lanes(self) -> int:
        return self.road.num_lanes

    def lane(self, hw_lane_id: int | np.ndarray) -> int | np.ndarray:
        """stlkit lane (0 = rightmost) of highway-env lane id (0 = leftmost)."""
        return self.num_lanes - 1 - np.asarray(hw_lane_id)

    def snapshot(self, ids: np.ndarray, rows: np.ndarray) -> Snapshot:
        """The vehicles of `vehicle_rows` (M, 7) with ids (M,) in the road frame."""
        x, y, heading, speed, accel, length, width = rows.T
        return Snapshot(ids=np.asarray(ids, np.int64), length=length.copy(), width=width.copy(),
                        **to_road_frame(x, y, heading, speed, accel, self.y0))


def to_road_frame(x, y, heading, speed, acceleration, y0: float) -> dict[str, np.ndarray]:
    """Road-frame channels x, y, vx, vy, ax, ay, heading (M,) from highway-env's (M,) arrays."""
    c, s = np.cos(heading), np.sin(heading)
    return {"x": np.asarray(x, float).copy(), "y": y0 - np.asarray(y, float), "vx": speed * c, "vy": -speed * s,
            "ax": acceleration * c, "ay": -acceleration * s, "heading": np.arctan2(-s, c)}


def vehicle_rows(vehicles: Sequence[Any]) -> np.ndarray:
    """(M, 7) highway-env x, y [m], heading [rad], speed [m/s], commanded acceleration [m/s²], length,
    width [m] of each vehicle: the one pass over the vehicle list per step."""
    if not len(vehicles):
        return np.zeros((0, 7))
    return np.array([(v.position[0], v.position[1], v.heading, v.speed,
                      (getattr(v, "action", None) or {}).get("acceleration", 0.0), v.LENGTH, v.WIDTH)
                     for v in vehicles], dtype=float)


def road_frame(hw_road: Any, signs: Sequence[Sign] = (), speed_limit: float | None = None) -> HighwayRoad:
    """The stlkit Road of a highway-env `Road` whose lanes are all straight along +x and adjacent.

    Lanes of several sections at the same y are one lane; the section is the x range they cover
    together. Raises ValueError for any other road, naming what does not fit.
    """
    from highway_env.road.lane import StraightLane

    lanes = hw_road.network.lanes_list()
    if not lanes:
        raise ValueError("the highway-env road has no lanes")
    bad = sorted({type(lane).__name__ for lane in lanes if type(lane) is not StraightLane})  # SineLane is a subclass
    if bad:
        raise ValueError(f"RuleMonitor needs a straight carriageway; this road has {', '.join(bad)} lanes "
                         "(highway-v0 and highway-fast-v0 work)")
    start = np.array([lane.start for lane in lanes], float)  # (L', 2)
    end = np.array([lane.end for lane in lanes], float)
    if not (np.allclose(start[:, 1], end[:, 1], atol=1e-9) and (end[:, 0] > start[:, 0]).all()):
        raise ValueError("RuleMonitor needs every lane to run along +x; this road has oblique or oncoming lanes")
    centre, index = np.unique(np.round(start[:, 1], 6), return_index=True)  # (L,) highway-env y, increasing
    width = np.array([lanes[i].width for i in index], float)
    lo, hi = centre - width / 2, centre + width / 2
    if not np.allclose(hi[:-1], lo[1:], atol=1e-6):
        raise ValueError(f"RuleMonitor needs adjoining lanes; those at highway-env y = {centre.tolist()} m are not")
    y0 = float(hi[-1])
    bounds = tuple(float(b) for b in y0 - np.append(lo, hi[-1])[::-1])  # (L + 1,) increasing, 0 at the right edge
    road = Road(bounds, float(start[:, 0].min()), float(end[:, 0].max()), tuple(signs), speed_limit)
    return HighwayRoad(road, y0)


def signs_of(no_overtaking) -> tuple[Sign, ...]:
    """Signs from X0, (X0, X1) or a list of them, as `stlkit check --no-overtaking X0[:X1]` takes them:
    a no-overtaking sign at X0 [m] (its zone starts detection_range before it), ended by a sign at X1."""
    if no_overtaking is None:
        return ()
    items = [no_overtaking] if np.isscalar(no_overtaking) or (
        isinstance(no_overtaking, tuple) and len(no_overtaking) == 2 and all(np.isscalar(v) for v in no_overtaking)
    ) else list(no_overtaking)
    signs = []
    for item in items:
        x0, x1 = (item, None) if np.isscalar(item) else (item[0], item[1])
        signs.append(Sign("no_overtaking", float(x0)))
        if x1 is not None:
            if not float(x1) > float(x0):
                raise ValueError(f"no_overtaking {item!r}: the end X1 must lie after the sign X0")
            signs.append(Sign("no_overtaking_end", float(x1)))
    return tuple(signs)
