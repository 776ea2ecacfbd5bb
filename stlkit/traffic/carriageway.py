"""Which lanelets of a CommonRoad map form one carriageway, its lanes, and its reference line.

Lanelets that are adjacent in the same driving direction (adjacentLeft/Right with
sameDirection) or chained (predecessor/successor) belong to one carriageway; the two driving
directions of a motorway, or unconnected roads, are separate carriageways. Within a
carriageway each lanelet gets a lateral index: a left neighbour is one more, a right neighbour
one less, a predecessor or successor the same; the rightmost index is lane 0. A lane that exists
only along part of the section (an access ramp, an exit ramp, a shoulder) is a lane of the whole
carriageway, as stlkit's `Road` has one set of lanes; its types say what it is.

The reference line is the right border of the rightmost lane that is not only a ramp or a
shoulder, followed through its chain of successors: d = 0 there, as y = 0 is the right edge of
lane 0 in the highD road frame.

Works on commonroad-io's `Lanelet` objects by their attributes only, so that it does not import
commonroad-io itself.
"""

from __future__ import annotations

import warnings
from collections import deque
from dataclasses import dataclass

import numpy as np

from stlkit.errors import DataError

__all__ = ["SIDE_TYPES", "Carriageway", "carriageways"]

#: Lanelet types of lanes beside the main carriageway; a lane of only these is not the reference.
SIDE_TYPES = frozenset({"shoulder", "accessRamp", "exitRamp", "bicycleLane", "sidewalk", "busLane", "parking",
                        "driveWay", "restricted", "unknown"})


@dataclass(frozen=True)
class Carriageway:
    """The lanelets of one carriageway, lane by lane (lane 0 the rightmost)."""

    lanes: tuple[tuple[int, ...], ...]  # (L,) lanelet ids of each lane
    types: tuple[tuple[str, ...], ...]  # (L,) the lanelet types of each lane, sorted
    reference: int  # the lane whose right border is the reference line
    chain: tuple[int, ...]  # its lanelets in driving order

    @property
    def lanelet_ids(self) -> set[int]:
        return {i for lane in self.lanes for i in lane}


def _types(lanelet) -> tuple[str, ...]:
    return tuple(sorted(str(getattr(t, "value", t)) for t in (lanelet.lanelet_type or ())))


def _length(lanelet) -> float:
    c = np.asarray(lanelet.center_vertices, dtype=float)
    return float(np.hypot(*np.diff(c, axis=0).T).sum())


def carriageways(lanelets, file: str) -> list[Carriageway]:
    """The carriageways of a list of lanelets, ordered by their smallest lanelet id."""
    by_id = {int(ll.lanelet_id): ll for ll in lanelets}
    if not by_id:
        raise DataError("the scenario has no lanelets: expected the road as <lanelet> elements", file=file)

    def neighbours(ll):
        """(lanelet id, lateral step) of every lanelet that joins ll into a carriageway."""
        out = [(int(i), 0) for i in list(ll.successor or []) + list(ll.predecessor or []) if int(i) in by_id]
        for side, step in (("left", 1), ("right", -1)):
            other, same = getattr(ll, f"adj_{side}", None), getattr(ll, f"adj_{side}_same_direction", None)
            if other is not None and same and int(other) in by_id:
                out.append((int(other), step))
        return out

    index: dict[int, int] = {}
    found = []
    for start in sorted(by_id):  # a breadth-first walk per carriageway; the first index a lanelet gets holds
        if start in index:
            continue
        index[start] = 0
        members, queue, clash = [start], deque([start]), None
        while queue:
            here = queue.popleft()
            for other, step in neighbours(by_id[here]):
                if other not in index:
                    index[other] = index[here] + step
                    members.append(other)
                    queue.append(other)
                elif index[other] != index[here] + step and clash is None:
                    clash = (here, other)
        if clash:
            warnings.warn(f"{file}: lanelets {clash[0]} and {clash[1]} disagree on their lanes (adjacency and "
                          "successors do not describe parallel lanes); the first lane found is kept", stacklevel=3)
        found.append(_carriageway(members, index, by_id, file))
    return found


def _carriageway(members: list[int], index: dict[int, int], by_id: dict, file: str) -> Carriageway:
    low = min(index[i] for i in members)
    L = max(index[i] for i in members) - low + 1
    lanes = [sorted(i for i in members if index[i] - low == k) for k in range(L)]
    types = [tuple(sorted({t for i in lane for t in _types(by_id[i])})) for lane in lanes]
    main = [k for k in range(L) if any(not set(_types(by_id[i])) or set(_types(by_id[i])) - SIDE_TYPES
                                       for i in lanes[k])]
    ref = main[0] if main else 0
    return Carriageway(tuple(tuple(lane) for lane in lanes), tuple(types), ref, _chain(lanes[ref], by_id, file))


def _chain(lane: list[int], by_id: dict, file: str) -> tuple[int, ...]:
    """The longest chain of successors among the lanelets of a lane, in driving order."""
    members = set(lane)
    succ = {i: [int(j) for j in (by_id[i].successor or []) if int(j) in members] for i in lane}
    has_pred = {j for i in lane for j in succ[i]}
    best: list[int] = []
    for start in [i for i in lane if i not in has_pred] or lane[:1]:
        chain, seen = [start], {start}
        while succ[chain[-1]] and succ[chain[-1]][0] not in seen:
            chain.append(succ[chain[-1]][0])
            seen.add(chain[-1])
        if sum(map(_length, (by_id[i] for i in chain))) > sum(map(_length, (by_id[i] for i in best))):
            best = chain
    left_out = sorted(members - set(best))
    if left_out:
        warnings.warn(f"{file}: lanelets {left_out} of the reference lane are not on its chain of successors from "
                      f"lanelet {best[0]}; the reference line follows the chain", stacklevel=4)
    return tuple(best)
