"""The critic's value and a rule's robustness over the road grid, and where the value starts to fall.

A heatmap puts the ego at every cell of a grid over the road (x along it, y across it), heading
along the road at a fixed speed, among the other vehicles frozen at one instant, and asks two
questions of each cell: what the critic says the state is worth (V), and what the rule's body
says of that one instant (its robustness: all that the baseline's immediate rule cost sees). The
ego's goal is always `GOAL_AHEAD` m ahead in its own lane, so that across the grid only the
sign and the traffic change, not the distance left to drive.

For R_I6 the value should fall before the zone begins, which the robustness cannot: the fall
starts, in a lane, at the first x where the value lies more than `FALL` of the left lane's whole
drop below its level far before the sign (where the sign is beyond the 100 m the critic sees).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlkit.lang.registry import Trace
from stlkit.learning.graph import SIGN_RANGE as SIGHT  # [m] how far ahead the critic's state sees a sign
from stlkit.planner.rules_cost import RuleCost, ego_signals
from stlkit.traffic.traces import dense_signals
from stlkit.traffic.world import Dense, Road

GOAL_AHEAD = 200.0  # [m] the ego's goal ahead of every cell, in the middle of the 150–350 m of training
FALL = 0.1  # share of the left lane's drop that counts as the start of the fall


@dataclass(frozen=True)
class Grid:
    """Cell centres: x (X,) [m] along the road, y (Y,) [m] across it, bottom (rightmost) first."""

    x: np.ndarray
    y: np.ndarray

    @staticmethod
    def over(road: Road, dx: float = 5.0, dy: float = 0.25) -> Grid:
        b = road.bounds
        return Grid(np.arange(road.x_min + dx / 2, road.x_max, dx), np.arange(b[0] + dy / 2, b[-1], dy))

    def cells(self) -> tuple[np.ndarray, np.ndarray]:
        """x and y of every cell, (Y·X,) each, row by row."""
        gx, gy = np.meshgrid(self.x, self.y)
        return gx.ravel(), gy.ravel()


def frozen(others: Dense | None, column: int = 0) -> Dense:
    """The other vehicles at one instant as a one-column window (no vehicles when None)."""
    if others is None:
        empty = np.zeros((0, 1))
        return Dense(np.zeros(0, np.int64), 0, *(empty,) * 7, np.zeros(0), np.zeros(0), np.zeros((0, 1), bool))
    pick = lambda a: a[:, column:column + 1]  # noqa: E731
    return Dense(others.ids, others.t0 + column, pick(others.x), pick(others.y), pick(others.vx), pick(others.vy),
                 pick(others.ax), pick(others.ay), pick(others.heading), others.length, others.width,
                 pick(others.present))


def value_map(critic, road: Road, grid: Grid, others: Dense | None = None, speed: float = 25.0) -> np.ndarray:
    """V of the ego at every cell, (Y, X), by a `stlkit.learning.critic.Critic`."""
    from stlkit.learning.critic import evaluate
    from stlkit.learning.graph import StateBatch

    x, y = grid.cells()
    d = frozen(others)
    lane = np.clip(road.lane_of(y), 0, road.num_lanes - 1)
    states = StateBatch.from_dense(road, d, np.zeros(len(x), np.int64), x=x, y=y, vx=speed, vy=0.0, ax=0.0,
                                   yaw_rate=0.0, heading=0.0, goal_x=x + GOAL_AHEAD, goal_y=road.centres[lane])
    return evaluate(critic, states).reshape(len(grid.y), len(grid.x))


def robustness_map(rule: str, road: Road, grid: Grid, others: Dense | None = None, speed: float = 25.0,
                   dt: float = 0.1) -> np.ndarray:
    """The rule body's robustness in [-1, 1] at the ego's every cell, (Y, X), at that one instant."""
    cost = RuleCost.compile(dt, names=[rule], radius=None)
    x, y = grid.cells()
    d = frozen(others)
    col = lambda v: np.broadcast_to(np.asarray(v, float), x.shape)[:, None]  # noqa: E731  (B, 1)
    ego = ego_signals(col(x), col(y), col(speed), col(0.0), col(0.0), cost.length, cost.width, cost.rotated)
    trace = Trace(ego, dense_signals(d, cost.rotated), d.present, context=road)
    return cost.robustness(trace, 0)[rule][:, 0].reshape(len(grid.y), len(grid.x))


def lane_rows(road: Road, grid: Grid) -> np.ndarray:
    """The grid row nearest to each lane's centre line, (L,)."""
    return np.abs(grid.y[None] - road.centres[:, None]).argmin(axis=1)


def fall_start(value: np.ndarray, road: Road, grid: Grid, sign_x: float) -> dict:
    """Where the value starts to fall before the sign, per lane: x [m] and the distance before the sign.

    Each lane is read along the grid row nearest its centre, up to the sign. The level far before
    the sign is the median where the sign is out of sight; a lane's fall starts at its first x
    whose value lies more than FALL × (the leftmost lane's drop from that level to its lowest value)
    below the lane's own level. None where a lane never falls that far.
    """
    rows = lane_rows(road, grid)
    before = grid.x <= sign_x
    far = grid.x < sign_x - SIGHT
    if not far.any():
        raise ValueError(f"the grid must reach farther than {SIGHT:g} m before the sign")
    levels = np.median(value[rows][:, far], axis=1)  # (L,)
    left = value[rows[-1]][before]
    drop = float(levels[-1] - left.min())
    lanes = {}
    for lane, row in enumerate(rows):  # a loop over lanes (two or three)
        below = np.flatnonzero(before & (value[row] < levels[lane] - FALL * drop))
        x = float(grid.x[below[0]]) if len(below) and drop > 0 else None
        lanes[lane] = {"x": x, "before_sign_m": None if x is None else round(sign_x - x, 3),
                       "level": float(levels[lane]), "lowest_before_sign": float(value[row][before].min())}
    return {"sign_x": sign_x, "threshold": FALL, "left_lane_drop": drop, "lanes": lanes}
