"""Online monitoring: the world one frame at a time, each rule's robustness as soon as it is known.

`Monitor.step(ego, others)` takes one frame and returns, for every rule `G(body)`, the robustness
of its body at the newest frame when the body looks only into the past (every built-in rule),
and at the frame `delay[rule]` samples back when it has bounded future operators: a window
[t + a, t + b] is closed, hence its value final, b samples after t. A rule of another form is
judged frame by frame as a whole, as `check` judges it.

State. The monitor keeps the last K frames, K = past reach + future reach + 1 of the rule that
looks furthest, in ring buffers with one row per vehicle slot; a vehicle keeps its slot while it
is seen within the last K frames before the newest, and a slot is reused only once its occupant
has left the whole window, so no window mixes two vehicles. Each frame evaluates every rule with
the offline evaluator on its own window (its own K), so the cost of a frame is O(K · vehicles) whatever the
length of the history, and the values are those of `check` on the same trace: the window holds
every sample the value depends on. The robustness of the rule so far, the minimum of everything
reported (unbounded `G`), is O(1) state, and so is an unbounded `O`, `H` or `S` inside a body
(`stlkit.lang.running`): its running max, min or since-recurrence, to which each frame adds its
operands' values at that frame; such a rule's trace holds every slot, so that the running
values keep their vehicles. One slot never holds a vehicle: its running values are those of a
vehicle not seen yet, and a new vehicle starts from them (a vehicle unseen for longer than the
window comes back as a new one). Other unbounded windows inside a body (`F`, `G`, `U` without bound,
and `O`, `H` or `S` of an operand that looks into the future) would need the whole future and
are refused.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence

import numpy as np

from stlkit.errors import UsageError
from stlkit.lang.horizon import future_reach, past_reach, unbounded_past_looking_ahead
from stlkit.lang.program import RuleSet, judged_body
from stlkit.lang.registry import LazySignals, Trace
from stlkit.lang.running import VACANT, Running
from stlkit.traffic.monitor import CompiledRule, compile_rules
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.traces import first_row, vehicle_signals
from stlkit.traffic.world import CHANNELS, Road

__all__ = ["Monitor", "FRAME_FIELDS", "block_signals", "vehicles_at"]

#: What a frame gives of the ego and of every other vehicle: the road-frame channels ([m], [m/s],
#: [m/s²], [rad]) and the size [m]. `heading` may be left out (atan2(vy, vx) then), `ax` and `ay` too (0),
#: and the recorded box along x and y (`Traffic.box`, highD's), which is the footprint where given.
FRAME_FIELDS = (*CHANNELS, "length", "width", "box_length", "box_width")
_DEFAULTS = {"ax": 0.0, "ay": 0.0, "box_length": np.nan, "box_width": np.nan}


class Monitor:
    """Each rule's robustness frame by frame, with state bounded by the rules' windows.

    rules: a RuleSet (default: the built-in rules); names: the rules to monitor (default: the
    rule set's default rules); dt [s] the frame period; road the carriageway; params: overrides
    of the rules' params; rotated: vehicles occupy the box around their rectangle at their heading
    (False: the box is length × width as given, as highD records it).
    """

    def __init__(self, rules: RuleSet | None = None, names: Sequence[str] | None = None, *, dt: float,
                 road: Road, params: Mapping[str, float] | None = None, rotated: bool = True) -> None:
        if not (isinstance(dt, (int, float)) and math.isfinite(dt) and dt > 0):
            raise UsageError(f"dt must be a positive number of seconds, got {dt!r}")
        self.rules = rules or load_rules()
        self.names = list(names) if names else self.rules.default_rules()
        self.dt, self.road, self.rotated = float(dt), road, rotated
        known = self.rules.names(self.rules.registry, params)
        self._compiled: list[CompiledRule] = compile_rules(self.rules, self.names, self.dt, params)
        self.delay: dict[str, int] = {}
        self._window: dict[str, int] = {}
        self._unbounded: set[str] = set()  # rules with unbounded O, H or S: running values, every slot in the trace
        for rule in self._compiled:
            body = judged_body(self.rules.rules[rule.name].body)
            past, future = past_reach(body, self.dt, known, running=True), future_reach(body, self.dt, known)
            ahead = unbounded_past_looking_ahead(body, self.dt, known)
            if math.isinf(past) or math.isinf(future) or ahead is not None:
                why = (f"its unbounded {type(ahead).__name__} reads an operand that looks into the future"
                       if ahead is not None else f"past reach {past:g}, future reach {future:g} samples")
                raise UsageError(f"rule {rule.name} has a window inside it that online monitoring cannot keep ({why}); "
                                 "it keeps bounded windows, and unbounded O, H and S of operands that look "
                                 "only into the past")
            if math.isinf(past_reach(body, self.dt, known)):
                self._unbounded.add(rule.name)
            self.delay[rule.name] = int(future)
            self._window[rule.name] = int(past + future) + 1
        self._K = max(self._window.values(), default=1)
        self.reset()

    # ------------------------------------------------------------------ state

    def reset(self) -> None:
        """Forget every frame: the next one is the ego's first."""
        K, C = self._K, len(FRAME_FIELDS)
        self.frame = -1  # index of the newest frame
        self._ego = np.full((C, K), np.nan)  # (C, K) ring over time
        self._others = np.full((C, 0, K), np.nan)  # (C, S, K) ring over time, one row per slot
        self._seen = np.zeros((0, K), dtype=bool)  # (S, K) which slot holds a vehicle at which frame
        self._slot_ids = np.zeros(0, dtype=np.int64)  # (S,) the id a slot holds, or last held
        self._fresh = np.zeros(0, dtype=np.int64)  # slots given to a new vehicle at the newest frame
        if self._unbounded:  # slot VACANT never holds a vehicle: running values start from its state
            self._grow(2)  # at least two slots: an axis of length 1 is then one a value does not depend on
        self._running = {name: Running(self._window[name]) for name in self._unbounded}
        self.so_far = {name: math.inf for name in self.names}  # min of everything reported

    def step(self, ego: Mapping[str, float], others: Mapping[str, np.ndarray] | None = None) -> dict[str, float]:
        """Take the newest frame; each rule's robustness at the frame it is now known for (NaN
        while the first frame's future windows are still open).

        ego: scalar fields (FRAME_FIELDS); others: arrays (N,) of the same fields and "id".
        """
        self.frame += 1
        col = self.frame % self._K
        self._ego[:, col] = _fields(ego, "the ego")
        ids, values = frame_vehicles(others)
        self._place(ids, values, col)
        traces: dict[tuple[int, bool], Trace] = {}  # rules with windows of one length share a trace and its signals
        return {rule.name: self._value(rule, traces) for rule in self._compiled}

    def _place(self, ids: np.ndarray, values: np.ndarray, col: int) -> np.ndarray:
        """Write the frame's vehicles into their slots at ring column col (new vehicles get free slots);
        the slot of each, (N,)."""
        live = self._seen.any(axis=1)  # (S,) slots whose vehicle was seen in the last K frames before this one
        self._seen[:, col] = False  # column col held frame f - K, which leaves the window
        self._others[:, :, col] = np.nan
        order = np.argsort(self._slot_ids[live], kind="stable")
        live_slots = np.flatnonzero(live)[order]
        live_ids = self._slot_ids[live_slots]
        at = np.searchsorted(live_ids, ids)
        known = (at < len(live_ids)) & (live_ids[np.minimum(at, len(live_ids) - 1)] == ids) if len(live_ids) else \
            np.zeros(len(ids), dtype=bool)
        slots = np.empty(len(ids), dtype=np.int64)
        slots[known] = live_slots[at[known]]
        free = self._free(live)
        new = int((~known).sum())
        if new > len(free):
            live = np.concatenate([live, np.zeros(self._grow(new - len(free)), dtype=bool)])
            free = self._free(live)
        slots[~known] = free[:new]
        self._fresh = slots[~known]
        self._slot_ids[slots[~known]] = ids[~known]
        if new:  # a reused slot forgets its previous occupant entirely
            self._others[:, slots[~known], :] = np.nan
        self._seen[slots, col] = True
        self._others[:, slots, col] = values
        return slots

    def _free(self, live: np.ndarray) -> np.ndarray:
        """The slots a new vehicle may take: not live, and not the vacant one of running values."""
        free = np.flatnonzero(~live)
        return free[free != VACANT] if self._unbounded else free

    def _grow(self, extra: int) -> int:
        """Add at least `extra` slots (doubling, so that growing is rare); how many were added."""
        n = max(extra, len(self._slot_ids), 8)
        C, K = self._others.shape[0], self._K
        self._others = np.concatenate([self._others, np.full((C, n, K), np.nan)], axis=1)
        self._seen = np.concatenate([self._seen, np.zeros((n, K), dtype=bool)])
        self._slot_ids = np.concatenate([self._slot_ids, np.full(n, -1, dtype=np.int64)])
        return n

    # ------------------------------------------------------------------ evaluation

    def _value(self, rule: CompiledRule, traces: dict[tuple[int, bool], Trace]) -> float:
        name, delay = rule.name, self.delay[rule.name]
        if self.frame < delay:
            return math.nan
        T = min(self._window[name], self.frame + 1)
        running = self._running.get(name)
        every = running is not None  # running values are kept per slot: the trace holds every slot
        if (T, every) not in traces:
            traces[(T, every)] = self._trace(T, every)
        if running is not None:
            running.begin(self.frame, len(self._slot_ids), self._fresh)
        out = np.asarray(rule.evaluate(traces[(T, every)], running=running), dtype=float)
        value = float(out[..., out.shape[-1] - 1 - delay])
        value = float(np.clip(value, -1.0, 1.0)) if rule.scaled else value
        if not math.isnan(value):
            self.so_far[name] = min(self.so_far[name], value)
        return value

    def _trace(self, T: int, every_slot: bool = False) -> Trace:
        """The trace of the last T frames: ego (T,) and the vehicles seen in them (N, T), or every
        slot (S, T) in slot order."""
        cols = (self.frame - T + 1 + np.arange(T)) % self._K  # (T,) ring columns, oldest first
        seen = self._seen[:, cols]  # (S, T)
        rows = np.arange(len(seen)) if every_slot else np.flatnonzero(seen.any(axis=1))  # (N,)
        present = seen[rows]
        others = self._others[:, rows][:, :, cols]  # (C, N, T)
        ego = self._ego[:, cols][:, None, :]  # (C, 1, T)
        ego_signals = first_row(block_signals(ego, np.ones((1, T), dtype=bool), self.rotated))
        return Trace(ego_signals, block_signals(others, present, self.rotated), present, context=self.road)


def block_signals(block: np.ndarray, present: np.ndarray, rotated: bool) -> LazySignals:
    """The signals (N, T) of ring rows `block` (C, N, T) of FRAME_FIELDS, present where `present`."""
    length, width, box = (FRAME_FIELDS.index(f) for f in ("length", "width", "box_length"))
    channel = {name: block[i] for i, name in enumerate(CHANNELS)}
    size = lambda i: np.fmax.reduce(block[i], axis=1)  # (N,) NaN where absent, and a vehicle is present once
    recorded = None if np.isnan(block[box][present]).all() else (lambda: (block[box], block[box + 1]))
    return vehicle_signals(channel.__getitem__, size(length), size(width), present, rotated, box=recorded)


def _fields(frame: Mapping[str, float], who: str) -> np.ndarray:
    """(C,) the FRAME_FIELDS of one vehicle."""
    return np.array([_field(frame, name, who) for name in FRAME_FIELDS], dtype=float)


def _field(frame: Mapping, name: str, who: str):
    if name in frame:
        return frame[name]
    if name == "heading" and "vx" in frame and "vy" in frame:
        return np.arctan2(frame["vy"], frame["vx"])
    if name in _DEFAULTS:
        return np.zeros_like(np.asarray(frame["x"], dtype=float)) + _DEFAULTS[name] if "x" in frame else 0.0
    raise UsageError(f"{who} lacks {name!r}; a frame gives {', '.join(FRAME_FIELDS)}")


def frame_vehicles(others: Mapping[str, np.ndarray] | None) -> tuple[np.ndarray, np.ndarray]:
    """The ids (N,) and fields (C, N), in FRAME_FIELDS' order, of the vehicles of a frame, checked:
    the monitor reads the ego's others with it, the fleet every vehicle."""
    if not others:
        return np.zeros(0, dtype=np.int64), np.zeros((len(FRAME_FIELDS), 0))
    if "id" not in others:
        raise UsageError("the other vehicles lack 'id'")
    ids = np.asarray(others["id"]).astype(np.int64).ravel()
    if len(np.unique(ids)) != len(ids):
        raise UsageError("the other vehicles of a frame must have distinct ids")
    values = np.empty((len(FRAME_FIELDS), len(ids)))
    for i, name in enumerate(FRAME_FIELDS):  # a loop over the fields, each filled for all vehicles
        field = np.asarray(others[name] if name in others else _field(others, name, "the other vehicles"), float)
        if field.shape not in ((), ids.shape):
            raise UsageError(f"the other vehicles' {name!r} has shape {field.shape}; expected one value per id "
                             f"({len(ids)})")
        values[i] = field
    return ids, values


def frames(scenario, ego_id: int):
    """The frames of a recorded ego as `Monitor.step` takes them: (ego, others) per sample of its
    track, with every other vehicle present at that sample, and the recorded boxes where the
    recording has them. For replaying a recording online."""
    tr = scenario.traffic
    k = tr.index_of(int(ego_id))
    t0, t1 = int(tr.start[k]), int(tr.end[k])
    others = np.flatnonzero((tr.start < t1) & (tr.end > t0) & (np.arange(tr.num_vehicles) != k))
    d = tr.window(t0, t1, others)
    e = tr.window(t0, t1, np.array([k]))
    box = box_ego = None
    if tr.box is not None:  # the recorded boxes, (N, T) along x and along y
        cut, cut_ego = tr.cut(t0, t1, others), tr.cut(t0, t1, np.array([k]))
        box = (cut.dense(tr.box[:, 0]), cut.dense(tr.box[:, 1]))
        box_ego = (cut_ego.dense(tr.box[:, 0]), cut_ego.dense(tr.box[:, 1]))
    for t in range(t1 - t0):  # the caller's loop over time: one frame at a time is the point
        ego = {name: float(v[0]) for name, v in vehicles_at(e, box_ego, t).items() if name != "id"}
        yield ego, vehicles_at(d, box, t)


def vehicles_at(d, box: tuple[np.ndarray, np.ndarray] | None, t: int) -> dict[str, np.ndarray]:
    """The fields and ids (N,) of the vehicles of a dense window present at its column t, with
    their recorded boxes (N, T) along x and y where given."""
    on = d.present[:, t]
    frame = {name: getattr(d, name)[on, t] for name in CHANNELS}
    frame.update(id=d.ids[on], length=d.length[on], width=d.width[on])
    if box is not None:
        frame.update(box_length=box[0][on, t], box_width=box[1][on, t])
    return frame
