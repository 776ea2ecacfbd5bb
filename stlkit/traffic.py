"""Traces of the traffic world: one vehicle as the ego, the vehicles around it as the others.

The rules are judged per ego, over the frames the ego exists and against the vehicles present
with it at some frame of that span; everything else would only add NaN.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlkit.registry import Trace
from stlkit.world import Dense, Scenario

#: The signals every vehicle view offers to the predicates.
SIGNALS = ("x", "y", "vx", "vy", "ax", "heading", "hx", "hy")


def extents(length: np.ndarray, width: np.ndarray, heading: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
    """Half extents [m] along x and y of a vehicle's axis-aligned bounding box.

    With no heading, the box is the recorded one (highD records axis-aligned boxes); with a
    heading θ, it is the bounding box of the rectangle rotated by θ.
    """
    if heading is None:
        return length / 2.0, width / 2.0
    c, s = np.abs(np.cos(heading)), np.abs(np.sin(heading))
    return length / 2.0 * c + width / 2.0 * s, length / 2.0 * s + width / 2.0 * c


def dense_signals(d: Dense, rotated: bool = False) -> dict[str, np.ndarray]:
    """The predicate signals of a dense window, each (N, T)."""
    length = np.broadcast_to(d.length[:, None], d.x.shape)
    width = np.broadcast_to(d.width[:, None], d.x.shape)
    hx, hy = extents(length, width, d.heading if rotated else None)
    hx, hy = np.where(d.present, hx, np.nan), np.where(d.present, hy, np.nan)
    return {"x": d.x, "y": d.y, "vx": d.vx, "vy": d.vy, "ax": d.ax, "heading": d.heading, "hx": hx, "hy": hy}


@dataclass(frozen=True)
class EgoTrace:
    """The trace of one ego: its samples t0 .. t0+T-1 of the scenario and the others' ids."""

    trace: Trace
    ego_id: int
    t0: int
    other_ids: np.ndarray  # (N,)


def rotated_boxes(scenario: Scenario) -> bool:
    """highD records axis-aligned boxes; every other source gives a heading, and its vehicles
    occupy the bounding box of their rotated rectangle (as the planner's ego does)."""
    return scenario.source.get("format") != "highd"


def ego_trace(scenario: Scenario, k: int) -> EgoTrace:
    """The trace with vehicle index k of the scenario as the ego."""
    tr = scenario.traffic
    t0, t1 = int(tr.start[k]), int(tr.end[k])
    overlap = (tr.start < t1) & (tr.end > t0)
    overlap[k] = False
    others = np.flatnonzero(overlap)
    rotated = rotated_boxes(scenario)
    ego = dense_signals(tr.window(t0, t1, np.array([k])), rotated)
    around = tr.window(t0, t1, others)
    trace = Trace({name: v[0] for name, v in ego.items()}, dense_signals(around, rotated), around.present,
                  context=scenario.road)
    return EgoTrace(trace, int(tr.ids[k]), t0, tr.ids[others])
