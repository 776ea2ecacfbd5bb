"""Frames of vehicles in the road frame, and the bounded history a rule monitor keeps of them.

A `Snapshot` is one sample of every vehicle on the road, as flat arrays (M,). Vehicles come and go,
so a run of snapshots is turned into dense (N, T) arrays (`stack`) by the union of their ids: the
same `Dense` window that `stlkit.traffic.world.Traffic.window` cuts from a recording, so the rules
are evaluated on exactly the arrays `stlkit check` would build from the exported file.

`History` keeps only the last `capacity` snapshots: the rules' past operators need no more (see
`stlkit.envs.window_rules.WindowRules.capacity`), so memory and time per step stay constant
however long an episode runs.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from stlkit.traffic.world import CHANNELS, Dense, Traffic

__all__ = ["Snapshot", "stack", "History", "to_traffic"]


@dataclass(frozen=True, eq=False)
class Snapshot:
    """Every vehicle at one sample, road frame (x forward, y left), SI units."""

    ids: np.ndarray  # (M,) int64
    x: np.ndarray  # (M,) [m] centre
    y: np.ndarray  # (M,) [m] centre
    vx: np.ndarray  # (M,) [m/s]
    vy: np.ndarray  # (M,) [m/s]
    ax: np.ndarray  # (M,) [m/s²]
    ay: np.ndarray  # (M,) [m/s²]
    heading: np.ndarray  # (M,) [rad], 0 along +x, counter-clockwise
    length: np.ndarray  # (M,) [m]
    width: np.ndarray  # (M,) [m]


def stack(snapshots: Sequence[Snapshot], t0: int = 0) -> Dense:
    """Dense (N, T) arrays of T snapshots, one row per id (sorted), NaN where a vehicle is absent.

    One concatenation and one scatter: no Python loop over samples or vehicles. A vehicle's size is
    the one of its latest sample.
    """
    T = len(snapshots)
    counts = np.fromiter((len(s.ids) for s in snapshots), np.int64, T)  # (T,)
    ids = np.concatenate([s.ids for s in snapshots]) if T else np.zeros(0, np.int64)  # (R,)
    col = np.repeat(np.arange(T), counts)  # (R,) sample of each row
    unique, row = np.unique(ids, return_inverse=True)  # (N,), (R,)
    present = np.zeros((len(unique), T), dtype=bool)
    present[row, col] = True

    def dense(name: str) -> np.ndarray:
        a = np.full((len(unique), T), np.nan)
        a[row, col] = np.concatenate([getattr(s, name) for s in snapshots])
        return a

    size = {}
    for name in ("length", "width"):
        v = np.full(len(unique), np.nan)
        v[row] = np.concatenate([getattr(s, name) for s in snapshots])  # the last write wins: the latest sample
        size[name] = v
    return Dense(ids=unique.astype(np.int64), t0=int(t0), present=present, **size,
                 **{name: dense(name) for name in CHANNELS})


def to_traffic(snapshots: Sequence[Snapshot], dt: float, vehicle_class: str = "Car") -> Traffic:
    """The snapshots as Traffic (sample k = snapshot k); each vehicle's samples must be consecutive."""
    d = stack(snapshots)
    return Traffic.from_dense(dt, d.ids, d.present, d.length, d.width,
                              np.full(len(d.ids), vehicle_class, dtype=object),
                              **{c: getattr(d, c) for c in CHANNELS})


class History:
    """The last `capacity` snapshots of an episode, and how many were pushed in all."""

    def __init__(self, capacity: int) -> None:
        if capacity < 1:
            raise ValueError(f"a history holds at least one snapshot, got capacity {capacity}")
        self.capacity = int(capacity)
        self._frames: deque[Snapshot] = deque(maxlen=self.capacity)
        self.count = 0  # snapshots pushed since the last clear: the newest is sample count - 1

    def clear(self) -> None:
        self._frames.clear()
        self.count = 0

    def push(self, snapshot: Snapshot) -> None:
        self._frames.append(snapshot)
        self.count += 1

    def extend(self, snapshots: Iterable[Snapshot]) -> None:
        for s in snapshots:
            self.push(s)

    def __len__(self) -> int:
        return len(self._frames)

    def window(self) -> Dense:
        """The buffered snapshots as a dense window (N, T ≤ capacity); its t0 is the episode sample of column 0."""
        return stack(list(self._frames), t0=self.count - len(self._frames))
