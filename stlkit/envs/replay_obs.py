"""The observation of the closed loop as arrays a standard agent can read: the ego and its neighbours.

`ReplayEnv` observes structured objects (`stlkit.planner.sim.Observation`); an RL library needs a
space. This is a Dict of two float32 boxes, road frame, SI units, unnormalised (wrap it in
`gymnasium.wrappers.NormalizeObservation`, or `FlattenObservation` for a plain Box):

"ego" (10,):
    speed [m/s], vx [m/s], vy [m/s], ax [m/s²], heading [rad], lane (0 = rightmost),
    lane_offset [m] (y minus the centre of that lane, > 0 left of it), goal_dx [m] (goal line - x),
    zone_start_dx, zone_end_dx [m]: where the no-overtaking zone the ego is in, or else the next one
    ahead, starts and ends, minus x (zone_start_dx ≤ 0 inside a zone); both clipped to
    ±sensor_range, and +sensor_range when no zone lies ahead.
"neighbours" (K, 8), the K nearest vehicles within sensor_range, nearest first; empty rows all 0:
    present (1/0), dx, dy [m] (centre minus the ego's), dvx, dvy [m/s] (minus the ego's), length,
    width [m], dlane (lane minus the ego's lane).

The zone is the one the rules see: from detection_range before a no-overtaking sign to its end
sign (`stlkit.traffic.predicates.no_overtaking_zones`).
"""

from __future__ import annotations

import numpy as np
from gymnasium import spaces

from stlkit.planner.sim import Observation
from stlkit.traffic.predicates import no_overtaking_zones
from stlkit.traffic.world import Road

__all__ = ["EGO_FEATURES", "NEIGHBOUR_FEATURES", "observation_space", "encode", "zone_distances"]

EGO_FEATURES = ("speed", "vx", "vy", "ax", "heading", "lane", "lane_offset", "goal_dx", "zone_start_dx",
                "zone_end_dx")
NEIGHBOUR_FEATURES = ("present", "dx", "dy", "dvx", "dvy", "length", "width", "dlane")


def observation_space(neighbours: int) -> spaces.Dict:
    """Dict(ego: Box (10,), neighbours: Box (K, 8)), float32, unbounded but for `present`."""
    low = np.full((neighbours, len(NEIGHBOUR_FEATURES)), -np.inf, np.float32)
    high = np.full_like(low, np.inf)
    low[:, 0], high[:, 0] = 0.0, 1.0
    return spaces.Dict({"ego": spaces.Box(-np.inf, np.inf, (len(EGO_FEATURES),), np.float32),
                        "neighbours": spaces.Box(low, high, dtype=np.float32)})


def zone_distances(road: Road, x: float, detection_range: float, reach: float) -> tuple[float, float]:
    """(start - x, end - x) [m] of the zone the ego at x is in, or else of the next one ahead; clipped to ±reach."""
    zones = sorted(no_overtaking_zones(road, detection_range))
    here = [(a, b) for a, b in zones if b >= x]  # the zone it is in, or those ahead
    if not here:
        return reach, reach
    a, b = here[0]
    return float(np.clip(a - x, -reach, reach)), float(np.clip(b - x, -reach, reach))


def encode(obs: Observation, neighbours: int, detection_range: float, sensor_range: float) -> dict[str, np.ndarray]:
    """The arrays of one observation (new arrays every call)."""
    road, e, o = obs.road, obs.ego, obs.others
    top = road.num_lanes - 1
    lane = int(np.clip(road.lane_of(e.y), 0, top))
    start, end = zone_distances(road, e.x, detection_range, sensor_range)
    ego = np.array([e.v, e.vx, e.vy, e.ax, e.heading, lane, e.y - road.centres[lane], obs.goal_x - e.x, start, end],
                   np.float32)
    M = min(len(o), neighbours)
    rows = np.zeros((neighbours, len(NEIGHBOUR_FEATURES)), np.float32)
    if M:
        their_lane = np.clip(road.lane_of(o.y[:M]), 0, top)
        rows[:M] = np.stack([np.ones(M), o.x[:M] - e.x, o.y[:M] - e.y, o.vx[:M] - e.vx, o.vy[:M] - e.vy,
                             o.length[:M], o.width[:M], their_lane - lane], axis=1)
    return {"ego": ego, "neighbours": rows}
