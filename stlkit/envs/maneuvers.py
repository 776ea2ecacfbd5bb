"""Actions a standard agent can choose, which the planner turns into a feasible trajectory.

The lattice planner stays the safety layer: an action only says which manoeuvre the agent wants,
as a target lateral position and a target speed, and the planner picks, among its feasible and
collision-free candidates, the one nearest to that target (a cost term that outweighs comfort by
far), or brakes in lane when none is left. So no action can steer the ego into a vehicle the
planner can see, and an agent learns the rules on top of a driver that already drives.

Two action spaces:

- `DiscreteManeuvers`: Discrete(3·S), action = lane·S + speed, lane 0 keep, 1 left, 2 right, speed
  the index of one of S speed levels [m/s]. As in highway-env's DiscreteMetaAction the lanes are
  relative to the lane the ego is heading for, so "keep" goes on with a lane change begun before;
  the target stays within one lane of the lane the ego is in, and on the road.
- `ContinuousManeuvers`: Box (2,), [lateral offset from the centre of the ego's lane [m], > 0 to
  the left; target speed [m/s]].
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Sequence

import numpy as np
from gymnasium import spaces

from stlkit.planner.lattice import Candidates
from stlkit.planner.plan import Planner, Situation
from stlkit.traffic.world import Road

__all__ = ["LANE_CHOICES", "DiscreteManeuvers", "ContinuousManeuvers", "Command", "commanded"]

LANE_CHOICES = ("keep", "left", "right")
COMMAND_WEIGHT = 1000.0  # per m² of lateral and (m/s)² of speed miss: a lane change costs ≈ 18


def _lane(road: Road, y: float) -> int:
    return int(np.clip(road.lane_of(y), 0, road.num_lanes - 1))


@dataclass(frozen=True)
class DiscreteManeuvers:
    """Lane keep / left / right × speed levels [m/s]."""

    speed_levels: tuple[float, ...] = (10.0, 15.0, 20.0, 25.0, 30.0)

    @property
    def space(self) -> spaces.Discrete:
        return spaces.Discrete(len(LANE_CHOICES) * len(self.speed_levels))

    def target(self, action, road: Road, y: float, heading_for: int | None = None) -> tuple[float, float, int]:
        """(target y [m], target speed [m/s], target lane) of an action for the ego at lateral position
        y [m] heading for lane `heading_for` (default: the lane it is in)."""
        lane_choice, speed = divmod(int(action), len(self.speed_levels))
        here = _lane(road, y)
        lane = (here if heading_for is None else heading_for) + (0, 1, -1)[lane_choice]
        lane = min(max(lane, here - 1, 0), here + 1, road.num_lanes - 1)
        return float(road.centres[lane]), float(self.speed_levels[speed]), lane

    def describe(self, action) -> str:
        lane_choice, speed = divmod(int(action), len(self.speed_levels))
        return f"{LANE_CHOICES[lane_choice]} @ {self.speed_levels[speed]:g} m/s"


@dataclass(frozen=True)
class ContinuousManeuvers:
    """(lateral offset from the ego's lane centre [m], target speed [m/s]) within the bounds."""

    max_offset: float = 4.0  # [m]
    max_speed: float = 40.0  # [m/s]

    @property
    def space(self) -> spaces.Box:
        return spaces.Box(np.array([-self.max_offset, 0.0], np.float32),
                          np.array([self.max_offset, self.max_speed], np.float32), dtype=np.float32)

    def target(self, action, road: Road, y: float, heading_for: int | None = None) -> tuple[float, float, int]:
        """(target y [m], target speed [m/s], the lane of that y); `heading_for` plays no part."""
        a = np.clip(np.asarray(action, dtype=float).reshape(2), self.space.low, self.space.high)
        lo, hi = road.centres[0], road.centres[-1]
        target = float(np.clip(road.centres[_lane(road, y)] + a[0], lo, hi))
        return target, float(a[1]), _lane(road, target)


@dataclass(frozen=True)
class Command:
    """A planner critic: V = -(Δy² [m²] + Δv² [(m/s)²]) of each candidate's end target against the command."""

    y: float  # [m]
    speed: float  # [m/s]
    name: str = "command"

    def __call__(self, c: Candidates, situation: Situation) -> np.ndarray:
        return -((c.target_d - self.y) ** 2 + (c.target_speed - self.speed) ** 2)


def commanded(planner: Planner, y: float, speed: float, weight: float = COMMAND_WEIGHT,
              extra: Sequence = ()) -> Planner:
    """The planner asked for a target: the command as a heavy cost term, the target speed as its desired speed."""
    return replace(planner, desired_speed=float(speed), critics=(*planner.critics, *extra, (Command(y, speed), weight)))
