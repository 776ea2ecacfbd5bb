"""Online monitoring of every vehicle at once: each vehicle of a frame is an ego among the others.

A roadside monitor, or a simulation that judges every agent, takes the same frames as
`stlkit.Monitor` but wants a verdict for each vehicle. `Fleet.step(vehicles)` returns, for every
rule, the robustness of its body at the newest frame for every vehicle of that frame, each judged
among all the others as `Monitor` judges one ego: one evaluation of each rule per frame for the
whole batch of egos, so the fixed cost of an evaluation is shared by all of them.

The state is `Monitor`'s: the last K frames in ring buffers, one row per vehicle slot. The trace of
a frame holds every slot seen in the window as the other vehicles (N, T) and, as the egos, the
rows of the vehicles present now (E, T); each ego is left out of its own others by the presence
mask (E, N, T), inner quantifiers included. Before an ego's first frame its signals are NaN, which
the evaluator treats as samples outside every window, as a trace that starts at that frame would.

Rules must look only into the past, through bounded windows (every built-in rule does): a value
reported later (future windows) or running values per ego and vehicle (unbounded `O`, `H`, `S`)
would need state per pair and are refused.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import numpy as np

from stlkit.errors import UsageError
from stlkit.lang.program import RuleSet
from stlkit.lang.registry import LazySignals, Trace
from stlkit.traffic.online import Monitor, block_signals, frame_vehicles, vehicles_at
from stlkit.traffic.world import Road

__all__ = ["Fleet"]


class Fleet(Monitor):
    """Each rule's robustness frame by frame for every vehicle of the frame as the ego.

    The arguments are `Monitor`'s. `step(vehicles)` takes the frame's vehicles (arrays (N,) of
    FRAME_FIELDS and "id") and returns rule → (N,) robustness at this frame, in the order given.
    """

    def __init__(self, rules: RuleSet | None = None, names: Sequence[str] | None = None, *, dt: float,
                 road: Road, params: Mapping[str, float] | None = None, rotated: bool = True) -> None:
        super().__init__(rules, names, dt=dt, road=road, params=params, rotated=rotated)
        for name in self.names:
            if self.delay[name] or name in self._unbounded:
                why = "a future window" if self.delay[name] else "an unbounded past window"
                raise UsageError(f"rule {name} has {why}; a fleet monitors rules that look only into the past "
                                 "through bounded windows (use Monitor for one ego)")

    def reset(self) -> None:
        super().reset()
        self.so_far = {}  # not kept: the vehicles change from frame to frame (the caller keeps what it needs)

    def step(self, vehicles: Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:  # type: ignore[override]
        """Take the newest frame; each rule's robustness at it for every vehicle, (N,) in the given order."""
        self.frame += 1
        col = self.frame % self._K
        ids, values = frame_vehicles(vehicles)
        slots = self._place(ids, values, col)  # (E,)
        if not len(ids):
            return {name: np.zeros(0) for name in self.names}
        traces: dict[int, tuple[Trace, np.ndarray]] = {}  # rules with windows of one length share a trace
        out = {}
        for rule in self._compiled:  # a loop over the rules (a handful)
            T = min(self._window[rule.name], self.frame + 1)
            if T not in traces:
                traces[T] = self._fleet_trace(T, slots)
            trace, order = traces[T]
            value = np.asarray(rule.evaluate(trace), dtype=float)[..., -1]  # (E,) in slot order
            value = np.clip(value, -1.0, 1.0) if rule.scaled else value
            out[rule.name] = value[order]
        return out

    def _fleet_trace(self, T: int, slots: np.ndarray) -> tuple[Trace, np.ndarray]:
        """The last T frames with the vehicles present now as egos (E, T) among every vehicle seen
        in them (N, T), and for each vehicle of the frame (given order) its ego row."""
        cols = (self.frame - T + 1 + np.arange(T)) % self._K  # (T,) ring columns, oldest first
        seen = self._seen[:, cols]  # (S, T)
        rows = np.flatnonzero(seen.any(axis=1))  # (N,) ascending
        egos = np.sort(slots)  # (E,) slot order
        pos = np.searchsorted(rows, egos)  # (E,) each ego's row among the others
        present = np.broadcast_to(seen[rows], (len(egos),) + (len(rows), T)).copy()  # (E, N, T)
        present[np.arange(len(egos)), pos, :] = False  # no ego is one of its own others
        others = block_signals(self._others[:, rows][:, :, cols], seen[rows], self.rotated)  # (N, T) each
        ego = LazySignals({name: (lambda name=name: others[name][pos, :]) for name in others}, (len(egos), T))
        order = np.argsort(np.argsort(slots, kind="stable"), kind="stable")  # given order → slot order
        return Trace(ego, others, present, context=self.road), order


def fleet_frames(scenario):
    """The frames of a recording as `Fleet.step` takes them: every vehicle present at each sample,
    with the recorded boxes where the recording has them. For replaying a recording online."""
    tr = scenario.traffic
    d = tr.window(0, tr.num_samples)
    box = None
    if tr.box is not None:  # the recorded boxes, (N, T) along x and along y
        cut = tr.cut(0, tr.num_samples, np.arange(tr.num_vehicles))
        box = (cut.dense(tr.box[:, 0]), cut.dense(tr.box[:, 1]))
    for t in range(tr.num_samples):  # the caller's loop over time: one frame at a time is the point
        yield vehicles_at(d, box, t)
