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
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stlkit.lang import syntax as s
from stlkit.lang.horizon import future_reach
from stlkit.lang.program import RuleSet
from stlkit.lang.registry import Trace
from stlkit.traffic.predicates import REGISTRY
from stlkit.traffic.traces import first_row, rotated_boxes, window_signals
from stlkit.traffic.world import Scenario, Traffic

__all__ = ["BUDGET", "batchable", "vehicle_axes", "BatchCut", "EgoBatch", "batches", "ego_batch"]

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


@dataclass(frozen=True)
class BatchCut:
    """Where the rows of each ego's vehicles land in dense (E, N, T) arrays, each ego's columns
    counted from its own first frame (the batch version of `stlkit.traffic.world.Cut`)."""

    vehicles: np.ndarray  # (E, N) vehicle index k in each slot, -1 where the slot is padding
    ego: np.ndarray  # (r,) batch row of each row taken
    slot: np.ndarray  # (r,) vehicle slot of each row taken
    col: np.ndarray  # (r,) column (sample after the ego's first) of each row taken
    rows: np.ndarray  # (r,) the rows taken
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
        """(K,) values per vehicle of the traffic -> (E, N, 1), NaN in padding slots."""
        values = np.asarray(values, dtype=float)
        out = np.where(self.vehicles >= 0, values[np.maximum(self.vehicles, 0)], np.nan)
        return out[..., None]


@dataclass(frozen=True)
class EgoBatch:
    """The trace of E egos: ego (E, T), the vehicles around each (E, N, T)."""

    trace: Trace
    egos: np.ndarray  # (E,) vehicle indices k of the egos
    t0: np.ndarray  # (E,) first sample of each ego
    length: np.ndarray  # (E,) samples of each ego; its values are columns 0 .. length - 1


def _cut(tr: Traffic, egos: np.ndarray, vehicles: np.ndarray, T: int) -> BatchCut:
    """The rows of `vehicles` (E, N) (-1: padding) within each ego's own samples, columns from
    its first sample."""
    E, N = vehicles.shape
    t0 = tr.start[egos][:, None]  # (E, 1)
    t1 = tr.end[egos][:, None]
    ks = np.maximum(vehicles, 0)
    real = vehicles >= 0
    lo = np.where(real, np.clip(tr.start[ks], t0, t1), 0)  # (E, N) first sample inside the ego's span
    hi = np.where(real, np.clip(tr.end[ks], t0, t1), 0)
    pair, sample, rows = tr.rows_between(ks.ravel(), lo.ravel(), hi.ravel())  # pair: flat (ego, slot)
    ego, slot = np.divmod(pair, N)
    col = sample - t0[ego, 0]
    flat = (ego * N + slot) * T + col
    present = np.zeros(E * N * T, dtype=bool)
    present[flat] = True
    return BatchCut(vehicles, ego, slot, col, rows, present.reshape(E, N, T), flat)


def _around(tr: Traffic, egos: np.ndarray) -> np.ndarray:
    """(E, N) the vehicles each ego's trace holds (those present with it at some frame, itself
    left out), in index order, -1 padding."""
    t0, t1 = tr.start[egos][:, None], tr.end[egos][:, None]
    overlap = (tr.start[None] < t1) & (tr.end[None] > t0)  # (E, K)
    overlap[np.arange(len(egos)), egos] = False
    N = int(overlap.sum(axis=1).max(initial=0))
    order = np.argsort(~overlap, axis=1, kind="stable")[:, :N]  # each ego's vehicles first, in index order
    return np.where(np.take_along_axis(overlap, order, axis=1), order, -1)


def ego_batch(scenario: Scenario, egos: np.ndarray, shared=None) -> EgoBatch:
    """The batched trace of some egos (vehicle indices) of a scenario; `shared` as for `ego_trace`."""
    tr = scenario.traffic
    egos = np.asarray(egos, dtype=np.int64)
    length = tr.count[egos]
    T = int(length.max(initial=0))
    rotated = rotated_boxes(scenario)
    around = _cut(tr, egos, _around(tr, egos), T)
    own = _cut(tr, egos, egos[:, None], T)  # (E, 1, T): each ego itself
    ego = first_row(window_signals(tr, own, rotated))
    tables = None
    if shared:
        tables = shared.beside(shared.ego_rows(egos[around.ego], around.rows), around)
    trace = Trace(ego, window_signals(tr, around, rotated), around.present, context=scenario.road, shared=tables)
    return EgoBatch(trace, egos, tr.start[egos], length)


def batches(tr: Traffic, egos: np.ndarray, axes: int = 1, budget: int = BUDGET) -> list[np.ndarray]:
    """The egos (vehicle indices) in batches of similar length whose largest arrays, E · N^axes · T
    elements, stay within `budget`; every ego in exactly one batch."""
    egos = np.asarray(egos, dtype=np.int64)
    if not len(egos):
        return []
    t0, t1 = tr.start[egos], tr.end[egos]
    starts, ends = np.sort(tr.start), np.sort(tr.end)
    # vehicles present with each ego at some frame: begun before its end, not ended before its start
    around = np.searchsorted(starts, t1, side="left") - np.searchsorted(ends, t0, side="right") - 1
    length = t1 - t0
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
