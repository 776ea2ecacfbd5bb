"""Who is at fault in a collision of the ego: the ego, or the vehicle it touched.

Why: a collision count mixes planners' mistakes with replayed followers that drive through a braking
ego; judging a planner needs the ones it caused. Each vehicle touching the ego at the collision
sample is one collision of one of four kinds:

| kind             | what happened                                              | at fault  |
|------------------|------------------------------------------------------------|-----------|
| `ego_drove_into` | longitudinal contact, the ego behind: it drove into it     | the ego   |
| `rear_ended`     | longitudinal contact, the other behind: it hit the ego     | the other |
| `side_swipe`     | lateral contact                                            | the one that moved towards the other more in the last LATERAL_TIME |
| `cut_in`         | longitudinal contact less than CUT_IN_TIME after the one in front changed into the rear one's path | the one in front |

The contact is lateral or longitudinal by which of the two gaps between the vehicles' boxes (around
their rectangles turned by their headings, road frame) closed last: a gap that was open at the
sample before the collision and closed at it closed at the fraction gap_before / (gap_before −
gap_now) of the step; the later one is the contact. Without an open gap before (the other has just
appeared, or both boxes already overlapped on both axes), the axis of the smaller relative
penetration is. "Changed into the rear one's path": within the last CUT_IN_TIME their boxes did not
overlap laterally at some sample, and since the last such sample the front vehicle moved more
towards the rear one sideways than the rear one towards it. A tie in a side-swipe counts against
the ego, so an ego that cannot show otherwise is at fault.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import Mapping

import numpy as np

from stlkit.traffic.world import Dense, extents

KINDS = ("ego_drove_into", "rear_ended", "side_swipe", "cut_in")
CUT_IN_TIME = 3.0  # [s] a rear-end this soon after the front vehicle changed into the rear one's path is a cut-in
LATERAL_TIME = 1.0  # [s] over which the sideways moves of a side-swipe are compared


@dataclass(frozen=True)
class Collision:
    """One vehicle touching the ego at an episode sample, and who caused it."""

    other: int  # vehicle id
    frame: int  # episode sample
    kind: str  # one of KINDS
    ego_at_fault: bool

    def to_json(self) -> dict:
        return asdict(self)


def history_samples(dt: float) -> int:
    """How many samples before the collision `attribute` looks at: CUT_IN_TIME, at dt [s]."""
    return round(CUT_IN_TIME / dt)


def attribute(ego: Mapping[str, np.ndarray], length: float, width: float, others: Dense, dt: float,
              frame: int) -> list[Collision]:
    """The collisions at the last column of the window, one per vehicle of `others`.

    ego: x, y, heading (W,) [m, m, rad] over the window's samples (the last one the collision's,
    episode sample `frame`); others: the M vehicles touching the ego then, (M, W); length, width [m]
    of the ego; dt [s] between samples.
    """
    M, W = others.x.shape
    if M == 0:
        return []
    ex, ey = np.asarray(ego["x"], float)[-W:], np.asarray(ego["y"], float)[-W:]  # (W,)
    ehx, ehy = extents(length, width, np.asarray(ego["heading"], float)[-W:])  # (W,)
    ohx, ohy = extents(others.length[:, None], others.width[:, None], np.nan_to_num(others.heading))  # (M, W)
    dx, dy = others.x - ex, others.y - ey  # (M, W), NaN where absent
    gap_x, gap_y = np.abs(dx) - (ehx + ohx), np.abs(dy) - (ehy + ohy)  # (M, W) [m], ≤ 0 on both at contact

    lateral = _lateral_contact(gap_x, gap_y, ehx[-1] + ohx[:, -1], ehy[-1] + ohy[:, -1])  # (M,)
    seen = others.present  # (M, W)
    first_seen = np.argmax(seen, axis=1)  # (M,) first column with the other present

    def towards(since: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Sideways moves [m] of the ego towards the other, and of the other towards the ego, since column `since` (M,)."""
        side = np.sign(dy[np.arange(M), since])  # (M,) +1: the other was on the ego's left then
        return (ey[-1] - ey[since]) * side, (others.y[:, -1] - others.y[np.arange(M), since]) * -side

    # Side-swipe: who moved towards the other more in the last LATERAL_TIME.
    recent = np.maximum(W - 1 - round(LATERAL_TIME / dt), first_seen)
    ego_moved, other_moved = towards(recent)
    swipe_ego = ego_moved >= other_moved

    # Longitudinal: the rear one is at fault, unless the front one has just changed into its path.
    apart = seen & (gap_y > 0)  # (M, W) not in each other's path
    was_apart = apart.any(axis=1)
    last_apart = W - 1 - np.argmax(apart[:, ::-1], axis=1)  # (M,) last column they were apart
    ego_in, other_in = towards(np.where(was_apart, last_apart, W - 1))
    ego_behind = dx[:, -1] > 0
    front_moved, rear_moved = np.where(ego_behind, other_in, ego_in), np.where(ego_behind, ego_in, other_in)
    cut_in = was_apart & (front_moved > rear_moved)

    kind = np.where(lateral, "side_swipe", np.where(cut_in, "cut_in", np.where(ego_behind, "ego_drove_into",
                                                                                 "rear_ended")))
    at_fault = np.where(lateral, swipe_ego, np.where(cut_in, ~ego_behind, ego_behind))
    return [Collision(int(i), int(frame), str(k), bool(f)) for i, k, f in zip(others.ids, kind, at_fault)]


def _lateral_contact(gap_x: np.ndarray, gap_y: np.ndarray, reach_x: np.ndarray, reach_y: np.ndarray) -> np.ndarray:
    """Whether each contact is from the side, (M,): the lateral gap closed last, or penetrates less.

    gap_x, gap_y (M, W) [m] between the boxes (NaN where absent); reach_x, reach_y (M,) [m] the sums of
    the half extents at the last column.
    """
    W = gap_x.shape[1]
    if W >= 2:
        gx0, gy0, gx1, gy1 = gap_x[:, -2], gap_y[:, -2], gap_x[:, -1], gap_y[:, -1]
        with np.errstate(invalid="ignore", divide="ignore"):
            fx = np.where(gx0 > 0, gx0 / np.maximum(gx0 - gx1, 1e-12), 0.0)  # (M,) when in the step it closed
            fy = np.where(gy0 > 0, gy0 / np.maximum(gy0 - gy1, 1e-12), 0.0)
    else:
        fx = fy = np.zeros(gap_x.shape[0])
    deep_x, deep_y = -gap_x[:, -1] / reach_x, -gap_y[:, -1] / reach_y  # (M,) relative penetration
    return np.where(fx != fy, fy > fx, deep_y < deep_x)


def count(collisions: list[dict] | list[Collision]) -> dict:
    """{"ego_at_fault": n, "not_ego_at_fault": n, **{kind: n}} of a list of collisions (or their JSON)."""
    rows = [c.to_json() if isinstance(c, Collision) else c for c in collisions]
    out = {"ego_at_fault": sum(r["ego_at_fault"] for r in rows), "not_ego_at_fault": sum(not r["ego_at_fault"] for r in rows)}
    out.update({k: sum(r["kind"] == k for r in rows) for k in KINDS})
    return out
