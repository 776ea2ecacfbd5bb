"""A hand-built situation the baseline cannot handle: overtaking a long truck towards a no-overtaking sign.

On a two-lane road a 22 m truck drives at 20 m/s in the right lane. The ego starts in the left lane
at the same speed, its front level with the truck's rear, and wants 30 m/s, so it overtakes. The
no-overtaking zone (from 50 m before the sign) begins 60 m ahead of the ego: out of the 2 s horizon
at the start, when falling back behind the truck and moving right would still keep R_I6, and inside
it only once the ego is beside the truck and can neither finish passing nor drop back in time. The
baseline therefore breaks R_I6; a critic that has learnt the value of the sign can avoid it.

The keywords vary the situation (the truck's length and speed, where and how fast the ego starts,
the number of lanes) so that `stlkit.learning.families` can draw a whole family of it; the defaults
are the situation above.
"""

from __future__ import annotations

import numpy as np

from stlkit.traffic.rulefiles import builtin_params
from stlkit.traffic.training import EgoStart, TrainingScenario
from stlkit.traffic.world import EGO_LENGTH, EGO_WIDTH, Road, Scenario, Sign, Traffic

LANE_WIDTH = 3.75  # [m]
TRUCK_LENGTH = 22.0  # [m]
TRUCK_WIDTH = 2.5  # [m]
TRUCK_SPEED = 20.0  # [m/s]
TRUCK_X0 = 100.0  # [m] the truck's centre at the start


def truck_and_sign(zone_ahead: float = 60.0, duration: float = 40.0, dt: float = 0.1,
                   road_length: float = 1200.0, *, truck_length: float = TRUCK_LENGTH,
                   truck_speed: float = TRUCK_SPEED, ego_offset: float = 0.0, ego_speed: float | None = None,
                   lanes: int = 2) -> TrainingScenario:
    """The truck alone, replayed at constant speed, the sign, and the ego's start and goal (350 m on).

    zone_ahead [m]: how far ahead of the ego's start (its centre) the no-overtaking zone begins.
    truck_length [m], truck_speed [m/s]: the truck in lane 0, its centre at x = 100 m at the start.
    ego_offset [m]: the ego's front relative to the truck's rear at the start (0: level, positive:
    further forward). ego_speed [m/s]: the ego's start speed (default: the truck's). lanes: the road's
    lanes of 3.75 m (at least 2); the ego starts in lane 1, just left of the truck.
    """
    if lanes < 2:
        raise ValueError(f"the ego overtakes in lane 1, so the road needs at least 2 lanes, got {lanes}")
    ego_speed = truck_speed if ego_speed is None else ego_speed
    road = Road(tuple(float(b) for b in LANE_WIDTH * np.arange(lanes + 1)), 0.0, road_length)
    T = round(duration / dt) + 1
    t = np.arange(T) * dt  # (T,) [s]
    truck = {"x": TRUCK_X0 + truck_speed * t, "y": np.full(T, LANE_WIDTH / 2), "vx": np.full(T, truck_speed)}
    zeros = np.zeros((1, T))
    traffic = Traffic.from_dense(dt, np.array([1]), np.ones((1, T), dtype=bool), np.array([truck_length]),
                                 np.array([TRUCK_WIDTH]), np.array(["Truck"], dtype=object),
                                 x=truck["x"][None], y=truck["y"][None], vx=truck["vx"][None], vy=zeros, ax=zeros,
                                 ay=zeros, heading=zeros)
    ego_x = TRUCK_X0 - truck_length / 2 - EGO_LENGTH / 2 + ego_offset  # [m] centre; front = truck's rear + offset
    sign = ego_x + zone_ahead + builtin_params()["detection_range"]  # the zone starts that far before the sign
    scenario = Scenario(road.with_signs((Sign("no_overtaking", sign),)), traffic, {"format": "hand-built",
                                                                                  "name": "truck-and-sign"})
    ego = EgoStart(x=ego_x, y=1.5 * LANE_WIDTH, lane=1, speed=ego_speed, length=EGO_LENGTH, width=EGO_WIDTH)
    return TrainingScenario(scenario, ego, goal_x=ego_x + 350.0, sign_x=sign, t0=0)
