"""The rules judged at the newest sample of a short history: the one step that `RuleMonitor` delegates.

This is the seam for the online, incremental `stlkit.Monitor` being written elsewhere: it will
replace this class, and nothing else in `stlkit.envs` evaluates a rule. Until then every call
evaluates each rule's body with stlkit's own evaluator, compiled by
`stlkit.traffic.monitor.compile_rules` exactly as `stlkit check` compiles it (weak end of trace,
clipped to [-1, 1] where the rule is made of the scaled traffic predicates), over the buffered
samples, and keeps the value at the newest one.

Why a bounded buffer is exact: the robustness of a body at t reads only the samples t - reach .. t,
where reach is the body's past reach (`stlkit.lang.horizon.past_reach`: R_G1 looks back t_c = 3 s
plus one sample for its `P`, R_I2 and R_I6 not at all). Evaluated on the samples from t - reach on,
the body gives at t what it gives on the whole episode. Two kinds of rule break this, and the
docs say so: a body with an unbounded past operator (its reach is capped at `max_history`), and a
body with future operators (judged at the newest sample on what has been seen so far, as `stlkit
check` judges the end of a track).
"""

from __future__ import annotations

import math
from typing import Mapping, Sequence

import numpy as np

from stlkit.lang import horizon
from stlkit.lang.program import RuleSet
from stlkit.lang.registry import Trace
from stlkit.planner.rules_cost import take
from stlkit.traffic.monitor import compile_rules
from stlkit.traffic.traces import dense_signals, first_row
from stlkit.traffic.world import Dense, Road

__all__ = ["WindowRules"]


class WindowRules:
    """Rules compiled once for dt [s]; `__call__` gives each one's robustness at the newest sample.

    `capacity` is how many samples (the newest included) a caller must keep so that every value
    equals the one on the whole history; `exact` is False when some rule looks back without bound
    and was capped at `max_history` [s].
    """

    def __init__(self, rules: RuleSet, names: Sequence[str], dt: float, params: Mapping[str, float] | None = None,
                 max_history: float = 10.0) -> None:
        self.dt = float(dt)
        self.names = tuple(names)
        self.params = dict(params or {})
        self.compiled = compile_rules(rules, self.names, self.dt, self.params)  # as `stlkit check` compiles them
        known = rules.names(rules.registry, self.params)
        reach = {r.name: horizon.past_reach(r.body, self.dt, known) for r in self.compiled}
        limit = max(round(max_history / self.dt), 0)
        self.exact = all(math.isfinite(v) and v <= limit for v in reach.values())
        self.reach = {n: int(min(v, limit)) for n, v in reach.items()}  # samples before t each body reads
        self.capacity = max(self.reach.values(), default=0) + 1

    def __call__(self, window: Dense, ego: int, road: Road) -> dict[str, float]:
        """Robustness of every rule at the last column of `window` (N, T) with row `ego` as the ego.

        Each rule is evaluated on the samples its body reads (R_I2 and R_I6 on the newest alone);
        rules that read as far back share one trace, and so its signals. The vehicles' boxes are
        turned by their headings, as `stlkit check` judges every source but highD. A value with no verdict (NaN: no sample to judge) is reported as NaN, as the
        check's trace has it.
        """
        N, T = window.present.shape
        traces: dict[int, Trace] = {}  # one per first sample: rules that reach back as far share signals
        out = {}
        for rule in self.compiled:  # a handful of rules; each is one vectorised evaluation
            start = max(T - 1 - self.reach[rule.name], 0)  # as far back as the body reads, no further
            if start not in traces:
                traces[start] = self._trace(window, ego, road, start)
            rho = float(np.asarray(rule.evaluate(traces[start]), dtype=float)[..., -1])
            out[rule.name] = float(np.clip(rho, -1.0, 1.0)) if rule.scaled and not math.isnan(rho) else rho
        return out

    @staticmethod
    def _trace(window: Dense, ego: int, road: Road, start: int) -> Trace:
        """The trace of the window from column `start` on, row `ego` as the ego (boxes turned by the heading)."""
        if ego == 0:  # the monitor's layout: views, no copies
            me, them = take(window, slice(0, 1), start), take(window, slice(1, None), start)
        else:
            N = window.present.shape[0]
            me, them = take(window, np.array([ego]), start), take(window, np.flatnonzero(np.arange(N) != ego), start)
        return Trace(first_row(dense_signals(me, rotated=True)), dense_signals(them, rotated=True), them.present,
                     context=road)
