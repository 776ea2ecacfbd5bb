"""A hand-built situation the baseline cannot handle: overtaking a long truck towards a no-overtaking sign.

On a two-lane road a 22 m truck drives at 20 m/s in the right lane. The ego starts in the left lane
at the same speed, its front level with the truck's rear, and wants 30 m/s, so it overtakes. The
no-overtaking zone (from 50 m before the sign) begins 60 m ahead of the ego: out of the 2 s horizon
at the start, when falling back behind the truck and moving right would still keep R_I6, and inside
it only once the ego is beside the truck and can neither finish passing nor drop back in time. The
baseline therefore breaks R_I6; a critic that has learnt the value of the sign can avoid it.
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


def truck_and_sign(zone_ahead: float = 60.0, duration: float = 40.0, dt: float = 0.1,
                   road_length: float = 1200.0) -> TrainingScenario:
    """The truck alone, replayed at constant speed, the sign, and the ego's start and goal (350 m on).

    zone_ahead [m]: how far ahead of the ego's start the no-overtaking zone begins.
    """
    road = Road((0.0, LANE_WIDTH, 2 * LANE_WIDTH), 0.0, road_length)
    T = round(duration / dt) + 1
    t = np.arange(T) * dt  # (T,) [s]
    truck_x0 = 100.0  # [m] centre
    truck = {"x": truck_x0 + TRUCK_SPEED * t, "y": np.full(T, LANE_WIDTH / 2), "vx": np.full(T, TRUCK_SPEED)}
    zeros = np.zeros((1, T))
    traffic = Traffic.from_dense(dt, np.array([1]), np.ones((1, T), dtype=bool), np.array([TRUCK_LENGTH]),
                                 np.array([TRUCK_WIDTH]), np.array(["Truck"], dtype=object),
                                 x=truck["x"][None], y=truck["y"][None], vx=truck["vx"][None], vy=zeros, ax=zeros,
                                 ay=zeros, heading=zeros)
    ego_x = truck_x0 - TRUCK_LENGTH / 2 - EGO_LENGTH / 2  # [m] front level with the truck's rear
    sign = ego_x + zone_ahead + builtin_params()["detection_range"]  # the zone starts that far before the sign
    scenario = Scenario(road.with_signs((Sign("no_overtaking", sign),)), traffic, {"format": "hand-built",
                                                                                  "name": "truck-and-sign"})
    ego = EgoStart(x=ego_x, y=1.5 * LANE_WIDTH, lane=1, speed=TRUCK_SPEED, length=EGO_LENGTH, width=EGO_WIDTH)
    return TrainingScenario(scenario, ego, goal_x=ego_x + 350.0, sign_x=sign, t0=0)
