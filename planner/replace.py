"""A recorded vehicle becomes the ego: the situation of `stlkit simulate --replace ID`.

Why: to ask how the planner drives where a recorded driver drove (a situation built by hand and
written as a recording, with the ego to be replaced among its vehicles), the planner takes over that
vehicle from its first frame with its whole recorded state, its goal is the x where the vehicle's
recording ends, and the vehicle leaves the traffic. Nothing is drawn: the window starts at the
vehicle's first frame, on the recording's own clock, so that after resampling the ego's sample 0 is
that frame exactly.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stlkit.errors import DataError, UsageError
from stlkit.traffic.training import EgoStart, TrainingScenario, cut
from stlkit.traffic.world import CHANNELS, Scenario, Traffic


@dataclass(frozen=True)
class MovingStart(EgoStart):
    """An ego start with a recorded vehicle's whole state; `speed` is its vx [m/s]."""

    vy: float = 0.0  # [m/s]
    ax: float = 0.0  # [m/s²]
    ay: float = 0.0  # [m/s²]
    vehicle: int = -1  # id of the recorded vehicle the ego replaces


def replaced(recording: Scenario, vehicle_id: int, duration: float, least: float, ego_length: float,
             ego_width: float) -> TrainingScenario:
    """The training scenario in which the ego takes over recorded vehicle `vehicle_id`.

    The window covers `duration` [s] from the vehicle's first frame (less where the recording ends
    sooner) without the vehicle; the ego starts at its first frame with its state; the goal is its
    last x; the road keeps its own signs (sign_x: the first no-overtaking sign, +inf when none).
    UsageError when no vehicle has the id, DataError when its recording lasts less than `least` [s]
    or does not move it forwards.
    """
    tr = recording.traffic
    try:
        k = tr.index_of(int(vehicle_id))
    except KeyError:
        raise UsageError(f"--replace {vehicle_id}: no vehicle {vehicle_id} in the recording"
                         + (f" (ids {int(tr.ids.min())}–{int(tr.ids.max())})" if tr.num_vehicles else "")) from None
    n = int(tr.count[k])
    if (n - 1) * tr.dt < least - 1e-9:
        raise DataError(f"--replace {vehicle_id}: vehicle {vehicle_id} is recorded for {n} frames "
                        f"({(n - 1) * tr.dt:.2f} s); the planner needs at least {least:g} s of it "
                        "(one horizon and one replanning interval)")
    first, last = int(tr.offsets[k]), int(tr.offsets[k + 1]) - 1
    goal_x = float(tr.x[last])
    if not goal_x > tr.x[first]:
        raise DataError(f"--replace {vehicle_id}: vehicle {vehicle_id} does not move forwards in its recording "
                        f"(from x = {tr.x[first]:.2f} m to {goal_x:.2f} m)")
    f0 = int(tr.start[k])
    f1 = min(f0 + round(duration / tr.dt), tr.num_samples)
    window = cut(without(tr, k), f0, f1)
    road = recording.road
    lane = int(np.clip(road.lane_of(tr.y[first]), 0, road.num_lanes - 1))
    ego = MovingStart(float(tr.x[first]), float(tr.y[first]), lane, float(tr.vx[first]), float(ego_length),
                      float(ego_width), vy=float(tr.vy[first]), ax=float(tr.ax[first]), ay=float(tr.ay[first]),
                      vehicle=int(vehicle_id))
    signs = [s.x for s in road.signs if s.kind == "no_overtaking"]
    source = {**recording.source, "window": {"t0": f0, "t1": f1}, "replaced": int(vehicle_id),
              "start_s": round(f0 * tr.dt, 9)}
    return TrainingScenario(Scenario(road, window, source), ego, goal_x, float(signs[0]) if signs else math.inf, f0)


def without(traffic: Traffic, k: int) -> Traffic:
    """The traffic without vehicle k (its index)."""
    keep = np.arange(traffic.num_vehicles) != k  # (N,)
    rows = np.repeat(keep, traffic.count)  # (R,)
    return Traffic(dt=traffic.dt, ids=traffic.ids[keep], start=traffic.start[keep],
                   offsets=np.concatenate([[0], np.cumsum(traffic.count[keep])]).astype(np.int64),
                   length=traffic.length[keep], width=traffic.width[keep], vehicle_class=traffic.vehicle_class[keep],
                   box=None if traffic.box is None else traffic.box[rows],
                   **{c: getattr(traffic, c)[rows] for c in CHANNELS})
