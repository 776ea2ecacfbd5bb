"""Traces of many egos at once: one evaluation of a rule judges a whole batch of egos.

Checked one by one, every ego costs the evaluator a few thousand numpy calls whatever the size
of its arrays, and in typical traffic that fixed cost is most of the time. A batch lays E egos
side by side on a batch axis, each from its own first frame: the ego (E, T) and the vehicles
around it (E, N, T), every ego with exactly the vehicles of its own trace (`ego_trace`). Shorter
egos and smaller neighbourhoods are padded: samples after an ego's last one, and vehicle rows
that hold no vehicle (absent throughout).

The values are those of the ego-by-ego evaluation, bit for bit, where a rule's body looks only
into the past (future reach 0, as every built-in rule's): a sample's value then depends on no
later sample, so the padding after an ego's end changes none of its values, and a vehicle
absent throughout is the identity of every quantifier. A body that looks ahead would see the
padding where the ego's own trace ends; such rules are judged ego by ego (`batchable`).

A row of the vehicle axis holds one vehicle after another (`Rows`): an ego sees every vehicle
present with it at some frame (in generated 17-minute recordings 13 on average in typical traffic,
35 in dense traffic), but fewer at once. Two
vehicles share a row when the later one enters more samples after the earlier one has left than
any quantifier's body looks into the past, so that no value of one reads a sample of the other,
and the vehicle axis is as long as the most vehicles around at once rather than all of them.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass

import numpy as np

from stlkit.lang import syntax as s
from stlkit.lang.horizon import future_reach, past_reach
from stlkit.lang.program import RuleSet
from stlkit.lang.registry import Trace
from stlkit.traffic.predicates import REGISTRY
from stlkit.traffic.traces import first_row, rotated_boxes, window_signals
from stlkit.traffic.world import Scenario, Traffic

__all__ = ["BUDGET", "batchable", "vehicle_axes", "quantified_reach", "Rows", "BatchCut", "EgoBatch", "batches",
           "ego_batch"]

#: Elements of one (E, N, T) array of a batch: about 1.6 MB of float64. Larger batches save no more
#: calls than they cost in memory traffic; a single ego larger than this is a batch of its own.
BUDGET = 200_000


def batchable(bodies: list[s.Formula], rules: RuleSet, dt: float, params=None) -> bool:
    """Whether a batch gives each ego its own values: every body looks only into the past, and
    reads only the traffic world's own predicates and signals, which work sample by sample and
    vehicle by vehicle (a plugin's function might look along time or across the vehicles, and
    see the padding)."""
    names = rules.names(rules.registry, params)
    return all(future_reach(b, dt, names) == 0 for b in bodies) and all(built_in(b, rules) for b in bodies)


def built_in(f: s.Formula, rules: RuleSet) -> bool:
    """Whether f (defs followed) calls only built-in traffic predicates and reads only built-in
    signals or the input's own columns."""
    registry = rules.registry
    seen: set[str] = set()

    def expr(e) -> bool:
        match e:
            case s.Signal(name, _):
                spec = registry.signals.get(name)
                return spec is None or spec.fn is None or spec is REGISTRY.signals.get(name)
            case s.Neg(child):
                return expr(child)
            case s.BinOp(_, left, right):
                return expr(left) and expr(right)
            case s.Func(_, args):
                return all(expr(a) for a in args)
        return True

    def walk(node) -> bool:
        match node:
            case s.Compare(left, _, right):
                return expr(left) and expr(right)
            case s.Call(name, _) if name in rules.defs:
                if name in seen:
                    return True
                seen.add(name)
                return walk(rules.defs[name].body)
            case s.Call(name, _):
                return registry.predicates.get(name) is REGISTRY.predicates.get(name)
        return all(walk(getattr(node, k)) for k in ("child", "left", "right", "body")
                   if isinstance(getattr(node, k, None), s.Formula))

    return walk(f)


def vehicle_axes(bodies: list[s.Formula], rules: RuleSet, shared: frozenset = frozenset()) -> int:
    """The most vehicle axes any array of the bodies' evaluation has: the deepest nesting of
    quantifiers (defs followed), where a quantifier in `shared` (computed once for all egos) adds
    none of its own. A batch's largest array has E · N^axes · T elements."""
    def walk(node, seen) -> int:
        if node in shared:
            return 0
        if isinstance(node, s.Call) and node.name in rules.defs and node.name not in seen:
            return walk(rules.defs[node.name].body, seen | {node.name})
        inner = max((walk(getattr(node, k), seen) for k in ("child", "left", "right", "body")
                     if isinstance(getattr(node, k, None), s.Formula)), default=0)
        return inner + isinstance(node, (s.Forall, s.Exists))

    return max((walk(b, frozenset()) for b in bodies), default=0)


def quantified_reach(bodies: list[s.Formula], rules: RuleSet, dt: float, params=None) -> float:
    """How many samples before t any quantifier's body (defs followed) reads at t: the samples a
    row must stay empty between two vehicles (`Rows`); math.inf where a body's past is unbounded."""
    names = rules.names(rules.registry, params)
    reach, seen = 0.0, set()

    def walk(node) -> None:
        nonlocal reach
        if isinstance(node, (s.Forall, s.Exists)):
            reach = max(reach, past_reach(node.body, dt, names))
        if isinstance(node, s.Call) and node.name in rules.defs and node.name not in seen:
            seen.add(node.name)
            walk(rules.defs[node.name].body)
        for k in ("child", "left", "right", "body"):
            if isinstance(getattr(node, k, None), s.Formula):
                walk(getattr(node, k))

    for b in bodies:
        walk(b)
    return reach


class Rows:
    """A row of the vehicle axis for each vehicle of a traffic, shared over time: two vehicles share
    one when the later enters more than `reach` samples after the earlier has left (tracks as
    intervals start .. end - 1). An unbounded reach gives every vehicle a row of its own.

    The rows are coloured greedily in the order of the vehicles' entry, which uses as few rows as
    the most vehicles whose tracks, each lengthened by `reach`, overlap at once."""

    def __init__(self, tr: Traffic, reach: float = math.inf) -> None:
        self.tr = tr
        K = tr.num_vehicles
        if math.isinf(reach):
            self.of = np.arange(K)  # (K,) the row of each vehicle
        else:
            self.of = np.empty(K, dtype=np.int64)
            free: list[tuple[int, int]] = []  # (the sample from which a row is free, the row), a heap
            start, end, used = tr.start.tolist(), tr.end.tolist(), 0
            for k in np.argsort(tr.start, kind="stable").tolist():  # a loop over vehicles, once per recording
                if free and free[0][0] <= start[k]:
                    row = heapq.heappop(free)[1]
                else:
                    row, used = used, used + 1
                self.of[k] = row
                heapq.heappush(free, (end[k] + int(reach), row))
        self.count = int(self.of.max()) + 1 if K else 0

    def around(self, egos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, int]:
        """The vehicles each ego's trace holds (those present with it at some frame, itself left
        out) and their slots: (ego (p,), vehicle k (p,), slot (p,), N). An ego's slots are the
        rows its vehicles take, in row order, numbered from 0."""
        ego, k, used = self._used(egos)
        slot = (np.cumsum(used, axis=1) - 1)[ego, self.of[k]]
        return ego, k, slot, int(used.sum(axis=1).max(initial=0))

    def slots(self, egos: np.ndarray, chunk: int = 1024) -> np.ndarray:
        """(E,) how many slots each ego's trace takes, in chunks of egos so that the (E, K)
        comparisons stay small in a long recording."""
        out = np.zeros(len(egos), dtype=np.int64)
        for i in range(0, len(egos), chunk):  # a loop over chunks of egos
            out[i:i + chunk] = self._used(egos[i:i + chunk])[2].sum(axis=1)
        return out

    def _used(self, egos: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The (ego, vehicle k) pairs present together at some frame, the ego left out, (p,) each,
        and which rows each ego's vehicles take, (E, rows) bool."""
        tr = self.tr
        overlap = (tr.start[None] < tr.end[egos][:, None]) & (tr.end[None] > tr.start[egos][:, None])  # (E, K)
        overlap[np.arange(len(egos)), egos] = False
        ego, k = np.nonzero(overlap)
        used = np.zeros((len(egos), self.count), dtype=bool)
        used[ego, self.of[k]] = True
        return ego, k, used


@dataclass(frozen=True)
class BatchCut:
    """Where the rows of each ego's vehicles land in dense (E, N, T) arrays, each ego's columns
    counted from its own first frame (the batch version of `stlkit.traffic.world.Cut`). A slot
    may hold one vehicle after another (`Rows`)."""

    ego: np.ndarray  # (r,) batch row of each row taken
    slot: np.ndarray  # (r,) vehicle slot of each row taken
    col: np.ndarray  # (r,) column (sample after the ego's first) of each row taken
    rows: np.ndarray  # (r,) the rows taken
    vehicle: np.ndarray  # (r,) the vehicle index k of each row taken
    present: np.ndarray  # (E, N, T) bool
    flat: np.ndarray  # (r,) flat index of each row taken in the (E, N, T) arrays

    def dense(self, values: np.ndarray) -> np.ndarray:
        """(R,) row values -> (E, N, T), NaN where a vehicle is absent."""
        return self.spread(values[self.rows])

    def spread(self, taken: np.ndarray) -> np.ndarray:
        """(r,) values of the rows taken, in their order -> (E, N, T). One flat index is four times
        faster to scatter through than three."""
        a = np.full(self.present.size, np.nan)
        a[self.flat] = taken
        return a.reshape(self.present.shape)

    def per_vehicle(self, values: np.ndarray) -> np.ndarray:
        """(K,) values per vehicle of the traffic -> (E, N, T), NaN where no vehicle is present
        (a slot holds different vehicles over time)."""
        return self.spread(np.asarray(values, dtype=float)[self.vehicle])


@dataclass(frozen=True)
class EgoBatch:
    """The trace of E egos: ego (E, T), the vehicles around each (E, N, T)."""

    trace: Trace
    egos: np.ndarray  # (E,) vehicle indices k of the egos
    t0: np.ndarray  # (E,) first sample of each ego
    length: np.ndarray  # (E,) samples of each ego; its values are columns 0 .. length - 1


def _cut(tr: Traffic, egos: np.ndarray, ego: np.ndarray, ks: np.ndarray, slot: np.ndarray, N: int,
         T: int) -> BatchCut:
    """The rows of vehicles ks (p,), each in its slot (p,) beside batch row ego (p,), within that
    ego's own samples, columns from its first sample."""
    t0, t1 = tr.start[egos][ego], tr.end[egos][ego]  # (p,) each pair's ego span
    lo, hi = np.clip(tr.start[ks], t0, t1), np.clip(tr.end[ks], t0, t1)  # (p,) the vehicle within it
    pair, sample, rows = tr.rows_between(ks, lo, hi)
    e, col = ego[pair], sample - t0[pair]
    flat = (e * N + slot[pair]) * T + col
    present = np.zeros(len(egos) * N * T, dtype=bool)
    present[flat] = True
    return BatchCut(e, slot[pair], col, rows, ks[pair], present.reshape(len(egos), N, T), flat)


def ego_batch(scenario: Scenario, egos: np.ndarray, shared=None, rows: Rows | None = None) -> EgoBatch:
    """The batched trace of some egos (vehicle indices) of a scenario; `shared` as for `ego_trace`;
    `rows`: which vehicles share a slot (by default none)."""
    tr = scenario.traffic
    egos = np.asarray(egos, dtype=np.int64)
    length = tr.count[egos]
    T = int(length.max(initial=0))
    rotated = rotated_boxes(scenario)
    around = _cut(tr, egos, *(rows or Rows(tr)).around(egos), T)
    E = np.arange(len(egos))
    own = _cut(tr, egos, E, egos, np.zeros(len(egos), dtype=np.int64), 1, T)  # (E, 1, T): each ego itself
    ego = first_row(window_signals(tr, own, rotated))
    tables = None
    if shared:
        tables = shared.beside(shared.ego_rows(egos[around.ego], around.rows), around)
    trace = Trace(ego, window_signals(tr, around, rotated), around.present, context=scenario.road, shared=tables)
    return EgoBatch(trace, egos, tr.start[egos], length)


def batches(tr: Traffic, egos: np.ndarray, axes: int = 1, budget: int = BUDGET,
            rows: Rows | None = None) -> list[np.ndarray]:
    """The egos (vehicle indices) in batches of similar length whose largest arrays, E · N^axes · T
    elements, stay within `budget`; every ego in exactly one batch. `rows` as for `ego_batch`."""
    egos = np.asarray(egos, dtype=np.int64)
    if not len(egos):
        return []
    around = (rows or Rows(tr)).slots(egos)  # (E,) slots of each ego's trace
    length = tr.end[egos] - tr.start[egos]
    order = np.argsort(length, kind="stable")
    out, batch, n_max, t_max = [], [], 0, 0
    for i in order:  # a loop over egos to cut the batches, a few operations each
        n, t = max(n_max, int(around[i]), 1), max(t_max, int(length[i]))
        if batch and (len(batch) + 1) * n ** axes * t > budget:
            out.append(egos[batch])
            batch, n, t = [], max(int(around[i]), 1), int(length[i])
        batch.append(i)
        n_max, t_max = n, t
    out.append(egos[batch])
    return out
