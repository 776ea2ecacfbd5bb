"""Quantifiers that do not depend on the ego, computed once per recording for all its egos.

R_I2's traffic conditions (`in_congestion(x) := exists>=3 y: in_same_lane(x, y) & ...`) compare
every pair of vehicles at every frame. Checked ego by ego, each pair is compared again for every
ego whose window holds it: in dense traffic some 80 times. Such a quantifier (one that
`stlkit.lang.compile.outer_variable` accepts: no temporal operator, no ego) is computed here once
per frame, over the vehicles present at that frame, and each ego reads its values.

The ego-by-ego semantics leaves the ego out of every quantifier. So for each vehicle x and frame
the n + 1 best values over y are kept with the vehicles they come from (n = 1 for `forall` and
`exists`, n for `exists>=n`): where the ego is among the n best, the next one takes its place,
which is exactly the n-th best of the others. The values are those of the ego-by-ego evaluation,
bit for bit (a test compares every frame of every ego).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np

from stlkit.lang import syntax as s
from stlkit.lang.compile import compile_open_together, outer_variable
from stlkit.lang.program import RuleSet
from stlkit.lang.registry import Trace
from stlkit.lang.semantics import Names
from stlkit.traffic.ego_batches import built_in
from stlkit.traffic.traces import vehicle_signals
from stlkit.traffic.world import Cut, Scenario

__all__ = ["shareable_quantifiers", "SharedQuantifiers"]

#: Elements of one (M, M, T) block of vehicle pairs: about 8 MB of float64, so that the block's
#: temporaries stay small next to the tables.
BLOCK = 1_000_000


def shareable_quantifiers(formulas: Iterable[s.Formula], names: Names) -> list[tuple[s.Formula, str]]:
    """The quantifier nodes of the formulas (defs followed) whose value can be shared, with the
    variable they depend on; each node once."""
    found: dict[s.Formula, str] = {}
    seen: set[int] = set()

    def walk(node) -> None:
        if id(node) in seen:
            return
        seen.add(id(node))
        if isinstance(node, (s.Forall, s.Exists)):
            outer = outer_variable(node, names)
            if outer is not None:
                found.setdefault(node, outer)
        if isinstance(node, s.Call) and node.name in names.defs:
            walk(names.defs[node.name].body)
        for k in ("child", "left", "right", "body"):
            child = getattr(node, k, None)
            if isinstance(child, s.Formula):
                walk(child)

    for f in formulas:
        walk(f)
    return list(found.items())


class SharedQuantifiers:
    """The shareable quantifiers of some rules over one scenario, ready for each ego's trace."""

    def __init__(self, scenario: Scenario, rules: RuleSet, formulas: Iterable[s.Formula], dt: float,
                 params: Mapping[str, float], rotated: bool) -> None:
        registry = rules.registry
        values = {**registry.default_params(), **params}
        names = Names(registry, values, dict(rules.defs))
        self.scenario, self.rotated = scenario, rotated
        tr = scenario.traffic
        self._sample, self._vehicle = tr.row_sample, tr.row_vehicle  # (R,) each row's frame and vehicle
        order = np.lexsort((self._vehicle, self._sample))  # rows by frame, then vehicle
        frame_start = np.searchsorted(self._sample[order], self._sample[order], side="left")
        self._slot = np.empty(len(order), dtype=np.int64)
        self._slot[order] = np.arange(len(order)) - frame_start  # (R,) rank among the frame's vehicles
        self._order = order
        self.width = int(self._slot.max()) + 1 if len(order) else 0  # M: most vehicles in one frame
        # Every table's values and slots stacked, so that an ego batch gathers its rows once for all:
        # (2 Q, R) and (sum of n, R), table q's rows at [2 q, 2 q + 2) and [first[q], first[q + 1]).
        # A plugin's function might look along time or across the vehicles: it would see frames
        # and slots side by side here, so a quantifier that calls one is evaluated ego by ego.
        found = [(node, outer) for node, outer in shareable_quantifiers(formulas, names) if built_in(node, rules)]
        R, M = len(order), self.width
        self._first = np.cumsum([0] + [_at_least(node) for node, _ in found])
        self._values = np.empty((2 * len(found), R))
        self._slots = np.empty((int(self._first[-1]), R), dtype=np.int16 if M < 2**15 else np.int32)
        self.tables: dict[s.Formula, _Table] = {
            node: _Table(_at_least(node), self._values[2 * q:2 * q + 2], self._slots[self._first[q]:self._first[q + 1]])
            for q, (node, _) in enumerate(found)}
        groups: dict[tuple[str, str], list[s.Forall | s.Exists]] = {}
        for node, outer in found:  # quantifiers over the same variables are computed together
            groups.setdefault((outer, node.var), []).append(node)
        for variables, nodes in groups.items():
            bodies = compile_open_together([node.body for node in nodes], dt, variables, registry=registry,
                                           params=values, defs=rules.defs)
            self._fill(nodes, bodies)

    def __bool__(self) -> bool:
        return bool(self.tables)

    # ------------------------------------------------------------------ once per scenario

    def _fill(self, nodes: list[s.Forall | s.Exists], bodies) -> None:
        """Each node's table: the n-th and n + 1-th best values over y of every row x, and the
        slots of the n best, from its body; the bodies of one trace of frames evaluated together."""
        for rows, col, width, frames in self._blocks():
            trace, present = self._slot_trace(rows, col, width, frames)
            slot = self._slot[rows]
            for node, value in zip(nodes, bodies(trace)):  # value: (x slot, y slot, frame), or broadcastable
                table, n, lowest = self.tables[node], _at_least(node), isinstance(node, s.Forall)
                fill = np.inf if lowest else -np.inf  # absent and unobserved y count as the identity
                v = np.where(np.isnan(value) | ~present[None], fill, np.broadcast_to(value, (width, width, frames)))
                best, slots = _best(v, n + 1, lowest)  # (n + 1, width, frames) each
                table.values[:, rows] = best[n - 1:, slot, col]  # the n-th and the n + 1-th
                table.slots[:, rows] = slots[:n, slot, col]

    def _blocks(self):
        """Blocks of frames whose pairs fit in memory: (rows (r,), each row's column (r,), the
        block's width, its number of frames). The bodies have no temporal operator, so a column
        is a frame whatever the frames beside it: the frames go in order of their number of
        vehicles, and each block is as wide as its fullest frame, so that the pairs evaluated
        are about those that exist rather than the fullest frame's number squared for every frame."""
        counts = np.bincount(self._sample, minlength=self.scenario.traffic.num_samples)  # (T,) vehicles per frame
        by_count = np.argsort(counts, kind="stable")
        by_count = by_count[counts[by_count] > 0]  # (F,) the frames with vehicles, emptiest first
        first = np.concatenate([[0], np.cumsum(counts)])  # each frame's first position in self._order
        c = counts[by_count]
        i = 0
        while i < len(by_count):  # a loop over blocks (a few dozen in a recording)
            cost = np.arange(1, len(c) - i + 1) * c[i:].astype(np.int64) ** 2  # elements of blocks i..j, growing
            j = i + max(1, int(np.searchsorted(cost, BLOCK, side="right")))
            frames, n = by_count[i:j], c[i:j]
            col = np.repeat(np.arange(j - i), n)  # (r,) the column of each row
            at = np.repeat(first[frames], n) + np.arange(int(n.sum())) - np.repeat(np.cumsum(n) - n, n)
            yield self._order[at], col, int(n.max()), j - i
            i = j

    def _slot_trace(self, rows: np.ndarray, col: np.ndarray, width: int, frames: int) -> tuple[Trace, np.ndarray]:
        """The vehicles of some frames in their slots: column col[i] holds row i's frame."""
        tr = self.scenario.traffic
        slot = self._slot[rows]
        present = np.zeros((width, frames), dtype=bool)
        present[slot, col] = True

        def dense(values: np.ndarray) -> np.ndarray:  # (rows,) -> (width, frames)
            out = np.full((width, frames), np.nan)
            out[slot, col] = values
            return out

        k = self._vehicle[rows]
        columns = {name: (lambda v=v: dense(v[rows])) for name, v in tr.columns.items()}
        columns.update({name: (lambda v=v: dense(v[k])) for name, v in tr.vehicle_columns.items()})
        box = None if tr.box is None else (lambda: (dense(tr.box[rows, 0]), dense(tr.box[rows, 1])))
        signals = vehicle_signals(lambda name: dense(getattr(tr, name)[rows]), dense(tr.length[k]),
                                  dense(tr.width[k]), present, self.rotated, columns, box)
        return Trace({}, signals, present, context=self.scenario.road), present

    # ------------------------------------------------------------------ per ego

    def for_ego(self, k: int, around: Cut) -> dict[s.Formula, np.ndarray]:
        """Each quantifier's values (N, T) for the vehicles of `around`, with vehicle k as the ego."""
        if not self.tables:
            return {}
        return self.beside(self.ego_rows(k, around.rows), around)

    def ego_rows(self, k: np.ndarray | int, rows: np.ndarray) -> np.ndarray:
        """The row of ego k (one, or one per row) at the frame of each of `rows` (r,)."""
        tr = self.scenario.traffic
        return tr.offsets[k] + self._sample[rows] - tr.start[k]

    def beside(self, ego_rows: np.ndarray, around) -> dict[s.Formula, np.ndarray]:
        """Each quantifier's values for the rows of `around` (a cut: `rows`, `spread`), each row
        with the ego whose row at the same frame `ego_rows` gives (r,): (N, T), or what the
        cut spreads to."""
        if not self.tables:
            return {}
        rows = around.rows  # (r,) rows of the other vehicles in the window
        at = self._slot[ego_rows]  # (r,) the ego's slot at each row's frame
        values = self._values[:, rows]  # (2 Q, r) each table's n-th and n + 1-th best
        among = self._slots[:, rows] == at  # (sum of n, r) the ego is that one of a table's n best
        out = {}
        for q, node in enumerate(self.tables):  # a loop over the quantifiers (R_I2: three)
            ego_among = among[self._first[q]:self._first[q + 1]].any(axis=0)
            out[node] = around.spread(np.where(ego_among, values[2 * q + 1], values[2 * q]))
        return out


def _at_least(node: s.Forall | s.Exists) -> int:
    """n: the quantifier holds for at least n vehicles (1 for `forall` and `exists`)."""
    return node.at_least if isinstance(node, s.Exists) else 1


class _Table:
    """Per row x: the n-th and the n + 1-th best values over y (2, R), and the slots of the n best (n, R)."""

    __slots__ = ("n", "values", "slots")

    def __init__(self, n: int, values: np.ndarray, slots: np.ndarray) -> None:
        self.n, self.values, self.slots = n, values, slots


def _best(v: np.ndarray, k: int, lowest: bool) -> tuple[np.ndarray, np.ndarray]:
    """The k best along axis 1 of v (M, M, T), ties in slot order, and their slots: (k, M, T) each.

    The passes run over a copy with the y axis last, (M, T, M): a reduction along contiguous
    memory takes half the time of one along the middle axis, for the same picks."""
    rest = np.ascontiguousarray(np.moveaxis(v, 1, -1))  # (M, T, M) a copy, y last
    values = np.empty((k,) + rest.shape[:2])
    slots = np.empty_like(values, dtype=np.int32)
    pick, gone = (np.argmin, np.inf) if lowest else (np.argmax, -np.inf)
    for i in range(k):  # k <= n + 1 passes over the pairs
        j = pick(rest, axis=-1)[..., None]  # (M, T, 1)
        values[i] = np.take_along_axis(rest, j, axis=-1)[..., 0]
        slots[i] = j[..., 0]
        np.put_along_axis(rest, j, gone, axis=-1)
    return values, slots

