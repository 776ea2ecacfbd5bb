"""Traces of the traffic world: one vehicle as the ego, the vehicles around it as the others.

The rules are judged per ego, over the frames the ego exists and against the vehicles present
with it at some frame of that span; everything else would only add NaN.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping

import numpy as np

from stlkit.lang.registry import LazySignals, Trace
from stlkit.traffic.world import CHANNELS, Cut, Dense, Scenario, Traffic, extents

__all__ = ["SIGNALS", "vehicle_signals", "dense_signals", "first_row", "EgoTrace", "rotated_boxes",
           "window_signals", "signal_names", "ego_trace"]

#: The signals every vehicle offers from the trace, with their units; `stlkit.traffic.predicates` derives
#: the others (speed, front, rear, left, right, lane) from these.
SIGNALS = {"x": "m", "y": "m", "vx": "m/s", "vy": "m/s", "ax": "m/s^2", "ay": "m/s^2", "heading": "rad",
           "length": "m", "width": "m", "hx": "m", "hy": "m"}


def vehicle_signals(channel: Callable[[str], np.ndarray], length: np.ndarray, width: np.ndarray,
                    present: np.ndarray, rotated: bool, columns: Mapping[str, Callable[[], np.ndarray]] = {},
                    box: Callable[[], tuple[np.ndarray, np.ndarray]] | None = None) -> LazySignals:
    """The signals of vehicles over a window, (N, T) each, computed when a rule first reads them.

    `channel(name)` gives a kinematic channel (N, T); length and width are (N,), or (N, T) where a
    row of the arrays holds different vehicles over time; `columns` are the input's own columns,
    as makers of (N, T) arrays; `box()`, where the input records boxes, gives their sizes along x
    and y (N, T) [m]. Every signal is NaN where a vehicle is absent.
    """
    shape = present.shape
    length, width = (a[:, None] if a.ndim == 1 else a for a in (np.asarray(length), np.asarray(width)))

    def size(a: np.ndarray) -> Callable[[], np.ndarray]:
        return lambda: np.where(present, a, np.nan)

    boxes: list[tuple[np.ndarray, np.ndarray]] = []  # hx and hy come from one computation

    def half(axis: int) -> Callable[[], np.ndarray]:
        def make():
            if not boxes and box is not None:
                boxes.append(tuple(0.5 * b for b in box()))
            if not boxes:  # (no reference to the signals themselves: a cycle would keep every ego's arrays)
                boxes.append(extents(length, width, channel("heading") if rotated else None))
            return np.where(present, np.broadcast_to(boxes[0][axis], shape), np.nan)
        return make

    makers: dict[str, Callable[[], np.ndarray]] = {name: (lambda name=name: channel(name)) for name in CHANNELS}
    makers.update(length=size(length), width=size(width), hx=half(0), hy=half(1))
    makers.update({name: make for name, make in columns.items() if name not in makers})
    return LazySignals(makers, shape)


def dense_signals(d: Dense, rotated: bool = False) -> LazySignals:
    """The signals of a dense window, each (N, T)."""
    return vehicle_signals(lambda name: getattr(d, name), d.length, d.width, d.present, rotated)


def first_row(signals: LazySignals) -> LazySignals:
    """The signals of the first vehicle of (*batch, N, T) signals, (*batch, T) each, as lazy as they were."""
    return LazySignals({name: (lambda name=name: signals[name][..., 0, :]) for name in signals},
                       signals.shape[:-2] + signals.shape[-1:])


@dataclass(frozen=True)
class EgoTrace:
    """The trace of one ego: its samples t0 .. t0+T-1 of the scenario and the others' ids."""

    trace: Trace
    ego_id: int
    t0: int
    other_ids: np.ndarray  # (N,)


def rotated_boxes(scenario: Scenario) -> bool:
    """highD records axis-aligned boxes (see `Traffic.box`); every other source gives a heading, and
    its vehicles occupy the bounding box of their rotated rectangle (as the planner's ego does)."""
    return scenario.source.get("format") != "highd"


def window_signals(traffic: Traffic, cut: Cut, rotated: bool) -> LazySignals:
    """The signals of the vehicles of a cut, channels and the input's own columns alike.

    A cut places rows into dense arrays (`dense`) and per-vehicle values beside them
    (`per_vehicle`); `stlkit.traffic.ego_batches.BatchCut` does the same with a batch axis."""
    per_vehicle = cut.per_vehicle
    columns = {name: (lambda a=a: cut.dense(a)) for name, a in traffic.columns.items()}
    columns.update({name: (lambda a=a: np.where(cut.present, per_vehicle(a), np.nan))
                    for name, a in traffic.vehicle_columns.items()})
    box = None if traffic.box is None else (lambda: (cut.dense(traffic.box[:, 0]), cut.dense(traffic.box[:, 1])))
    return vehicle_signals(lambda name: cut.dense(getattr(traffic, name)), per_vehicle(traffic.length),
                           per_vehicle(traffic.width), cut.present, rotated, columns, box)


def signal_names(traffic: Traffic) -> list[str]:
    """Every signal a trace of this traffic offers beyond the registry's: the input's own columns."""
    return [name for name in list(traffic.columns) + list(traffic.vehicle_columns) if name not in SIGNALS]


def ego_trace(scenario: Scenario, k: int, shared=None) -> EgoTrace:
    """The trace with vehicle index k of the scenario as the ego; `shared` (a
    `stlkit.traffic.shared.SharedQuantifiers` of the scenario) gives the quantifiers computed for
    all egos at once."""
    tr = scenario.traffic
    t0, t1 = int(tr.start[k]), int(tr.end[k])
    overlap = (tr.start < t1) & (tr.end > t0)
    overlap[k] = False
    others = np.flatnonzero(overlap)
    rotated = rotated_boxes(scenario)
    ego = first_row(window_signals(tr, tr.cut(t0, t1, np.array([k])), rotated))
    around = tr.cut(t0, t1, others)
    tables = shared.for_ego(k, around) if shared else None
    trace = Trace(ego, window_signals(tr, around, rotated), around.present, context=scenario.road, shared=tables)
    return EgoTrace(trace, int(tr.ids[k]), t0, tr.ids[others])
