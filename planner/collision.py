"""Collision of the candidates with the other vehicles' future boxes.

Every vehicle is an oriented rectangle at every sample. Two rectangles overlap exactly when their
projections overlap on all four of their edge normals (the separating axis theorem); touching
counts as overlapping, as it does for shapely's `intersects`.

The test is done in two vectorised stages so that its cost follows the pairs that can meet rather
than B × H × M. First the fan's bounding box at each step is compared with each vehicle's
bounding circle, (H+1, M), which removes the (step, vehicle) pairs far from every candidate. Then
the bounding circles of the candidates and the vehicles are compared for the remaining pairs,
(B, P), and the separating axes are tested only where the circles meet.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlkit.planner.lattice import Candidates, PlannerConfig
from stlkit.traffic.world import Dense


@dataclass(frozen=True, eq=False)
class Obstacles:
    """Boxes of M other vehicles over the candidates' time grid; positions are centres."""

    x: np.ndarray  # (M, H+1) [m]
    y: np.ndarray  # (M, H+1) [m]
    heading: np.ndarray  # (M, H+1) [rad]
    length: np.ndarray  # (M,) [m]
    width: np.ndarray  # (M,) [m]
    present: np.ndarray  # (M, H+1) bool; absent samples never collide

    def __len__(self) -> int:
        return self.x.shape[0]

    @staticmethod
    def from_dense(window: Dense) -> Obstacles:
        """The recorded future: a window whose columns are the candidates' samples (same dt, column 0 now)."""
        present = window.present & np.isfinite(window.x) & np.isfinite(window.y)
        heading = np.where(np.isfinite(window.heading), window.heading, 0.0)
        return Obstacles(x=np.where(present, window.x, 0.0), y=np.where(present, window.y, 0.0),
                         heading=np.where(present, heading, 0.0), length=np.asarray(window.length, float),
                         width=np.asarray(window.width, float), present=present)

    @staticmethod
    def constant_velocity(x, y, vx, vy, length, width, times: np.ndarray, heading=None) -> Obstacles:
        """Predict M vehicles from their current state (M,) at constant velocity over `times` (H+1,) [s].

        The heading stays constant; by default it is the direction of travel.
        """
        x, y, vx, vy = (np.asarray(a, float).reshape(-1, 1) for a in (x, y, vx, vy))
        heading = np.arctan2(vy, vx) if heading is None else np.asarray(heading, float).reshape(-1, 1)
        t = np.asarray(times, float)[None, :]
        shape = (x.shape[0], t.shape[1])
        return Obstacles(x=x + vx * t, y=y + vy * t, heading=np.broadcast_to(heading, shape),
                         length=np.asarray(length, float).ravel(), width=np.asarray(width, float).ravel(),
                         present=np.ones(shape, dtype=bool))


@dataclass(frozen=True, eq=False)
class Collisions:
    """Which candidates hit a vehicle, and when first."""

    colliding: np.ndarray  # (B,) bool
    first_step: np.ndarray  # (B,) int, first colliding sample index; -1 where there is none


def overlap(xa, ya, ha, la, wa, xb, yb, hb, lb, wb) -> np.ndarray:
    """Separating-axis test of rectangles A and B (centre, heading, length, width); all broadcast."""
    dx, dy = xb - xa, yb - ya
    ca, sa, cb, sb = np.cos(ha), np.sin(ha), np.cos(hb), np.sin(hb)
    cos_d = np.abs(ca * cb + sa * sb)  # |cos(hb - ha)|: how the two boxes' axes project on each other
    sin_d = np.abs(sa * cb - ca * sb)
    la, wa, lb, wb = 0.5 * la, 0.5 * wa, 0.5 * lb, 0.5 * wb
    return ((np.abs(dx * ca + dy * sa) <= la + lb * cos_d + wb * sin_d)  # A's length axis
            & (np.abs(dy * ca - dx * sa) <= wa + lb * sin_d + wb * cos_d)  # A's width axis
            & (np.abs(dx * cb + dy * sb) <= lb + la * cos_d + wa * sin_d)  # B's length axis
            & (np.abs(dy * cb - dx * sb) <= wb + la * sin_d + wa * cos_d))  # B's width axis


def check(c: Candidates, obstacles: Obstacles, config: PlannerConfig = PlannerConfig(), margin: float = 0.0) -> Collisions:
    """Collisions of every candidate with every obstacle at every sample.

    `margin` [m] enlarges the ego's rectangle by that much on every side (a rectangle still, not a
    rounded buffer), so a candidate that passes keeps at least that distance along each of its axes.
    """
    B, K = c.x.shape
    none = Collisions(colliding=np.zeros(B, dtype=bool), first_step=np.full(B, -1))
    if len(obstacles) == 0 or B == 0:
        return none
    if obstacles.x.shape[1] != K:
        raise ValueError(f"obstacles cover {obstacles.x.shape[1]} samples, the candidates {K}")
    la, wa = config.length + 2.0 * margin, config.width + 2.0 * margin
    ra = 0.5 * np.hypot(la, wa)  # ego's bounding circle [m]
    rb = 0.5 * np.hypot(obstacles.length, obstacles.width)  # (M,)

    # Stage 1, (K, M): the fan's bounding box per step against each vehicle's bounding circle.
    reach = ra + rb[None, :]  # (1, M)
    ox, oy = obstacles.x.T, obstacles.y.T  # (K, M)
    near = (obstacles.present.T
            & (ox >= c.x.min(axis=0)[:, None] - reach) & (ox <= c.x.max(axis=0)[:, None] + reach)
            & (oy >= c.y.min(axis=0)[:, None] - reach) & (oy <= c.y.max(axis=0)[:, None] + reach))
    step, veh = np.nonzero(near)  # (P,) each
    if len(step) == 0:
        return none

    # Stage 2, (B, P): bounding circles of candidate and vehicle, then separating axes where they meet.
    xb, yb = obstacles.x[veh, step], obstacles.y[veh, step]  # (P,)
    dx, dy = c.x[:, step] - xb, c.y[:, step] - yb  # (B, P)
    b, p = np.nonzero(dx * dx + dy * dy <= (ra + rb[veh]) ** 2)  # (Q,) each
    k, m = step[p], veh[p]
    hit = overlap(c.x[b, k], c.y[b, k], c.heading[b, k], la, wa,
                  obstacles.x[m, k], obstacles.y[m, k], obstacles.heading[m, k], obstacles.length[m], obstacles.width[m])
    b, k = b[hit], k[hit]

    colliding = np.zeros(B, dtype=bool)
    colliding[b] = True
    first_hit = np.full(B, K)
    np.minimum.at(first_hit, b, k)
    first = np.where(colliding, first_hit, -1)
    return Collisions(colliding=colliding, first_step=first)
