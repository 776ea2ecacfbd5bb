"""The baseline's rule cost: how badly each candidate would break each rule within its horizon.

A rule G(body) is judged sample by sample, as `stlkit check` judges it: the robustness of its body,
clipped to [-1, 1], at every sample of the ego's trajectory. For a candidate, the trajectory is the
ego's executed history joined to the candidate, because the body may look into the past (R_G1
forgives a cut-in for t_c = 3 s, `O[0, t_c]`); the history is trimmed to what the past operators
of the rules reach. The other vehicles are their recorded (or predicted) states over the same
samples, shared by all candidates: they have no batch axis, so everything that does not mention
the ego (e.g. `in_congestion(x)`) is computed once per cycle, not once per candidate.

The violation of a rule is max(0, -ρ) at the worst of the candidate's horizon samples 1..H (sample
0 is the present, the same for every candidate), or optionally its mean over them, and the cost is
Σ weight·violation. For the rule-book mode the violations are also given per rank
(`stlkit.traffic.rulebook.rank_scores`).

The ego is a rotated rectangle: its signals hx, hy are the half extents of the box around it
(`stlkit.traffic.traces.extents`), and so are the other vehicles', as the monitor judges every source but
highD (whose boxes are recorded axis-aligned; `rotated=False` judges all boxes that way).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Mapping, Sequence

import numpy as np

from stlkit.lang import horizon
from stlkit.lang import syntax as s
from stlkit.lang.compile import Evaluator
from stlkit.lang.program import RuleBook, RuleSet, judged_body
from stlkit.lang.registry import Trace
from stlkit.planner.lattice import Candidates
from stlkit.traffic.monitor import default_rule_names
from stlkit.traffic.predicates import REGISTRY
from stlkit.traffic.rulebook import rank_scores
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.traces import dense_signals
from stlkit.traffic.world import EGO_LENGTH, EGO_WIDTH, Dense, Road, extents

#: The ego signals a rule trace needs besides the box extents, which follow from the heading.
EGO_SIGNALS = ("x", "y", "vx", "vy", "heading")

#: Default weight of every rule's violation. Robustness is scaled (200 m longitudinally, 20 m
#: laterally), so a violation of 0.01 is only 2 m short of a safe distance, or 0.2 m short of
#: touching the rightmost lane; at 10 000 per unit it costs 100, more than five lane changes
#: (≈ 18 each), so a candidate that keeps the rules wins whenever there is one.
DEFAULT_RULE_WEIGHT = 10000.0


def past_reach(f: s.Formula, rules: RuleSet, dt: float, overrides: Mapping[str, float] | None = None) -> float:
    """How many samples before t the robustness of `f` at t depends on (`stlkit.lang.horizon`)."""
    return horizon.past_reach(f, dt, rules.names(REGISTRY, overrides))


def rule_body(rules: RuleSet, name: str) -> s.Formula:
    """The body of a rule G(body), judged at every sample; any other rule as it is."""
    return judged_body(rules.rules[name].body)


def ego_signals(x, y, vx, vy, heading, length: float, width: float, rotated: bool = True) -> dict[str, np.ndarray]:
    """The predicate signals of the ego, any shape; hx, hy of its rotated box, or of length × width."""
    heading = np.asarray(heading, dtype=float)
    hx, hy = extents(np.full(heading.shape, float(length)), np.full(heading.shape, float(width)),
                     heading if rotated else None)
    return {"x": x, "y": y, "vx": vx, "vy": vy, "heading": heading, "hx": hx, "hy": hy}


def take(d: Dense, rows: np.ndarray | slice = slice(None), start: int = 0, stop: int | None = None) -> Dense:
    """Some vehicles (rows) of a dense window, columns `start` .. `stop` - 1."""
    return replace(d, ids=d.ids[rows], t0=d.t0 + int(start), length=d.length[rows], width=d.width[rows],
                   **{n: getattr(d, n)[rows, start:stop]
                      for n in ("x", "y", "vx", "vy", "ax", "ay", "heading", "present")})


@dataclass(frozen=True, eq=False)
class HistoryState:
    """What the rules need of the executed history in one planning cycle, shared by every candidate
    and every chunk of candidates: per rule, the evaluator's state of the samples before the first
    horizon sample (None for a rule that looks no further back than the present), and the vehicles."""

    states: Mapping[str, object]  # rule → the evaluator's history context, or None
    vehicles: np.ndarray  # (N',) rows of `others` the rules see
    h: int  # executed samples of the history kept (the trace's history is h + 1 with the present)


@dataclass(frozen=True, eq=False)
class RuleEvaluation:
    """The rules' verdicts on a batch of B candidates."""

    robustness: dict[str, np.ndarray]  # rule → (B, H) body robustness in [-1, 1] at horizon samples 1..H
    violation: dict[str, np.ndarray]  # rule → (B,) max(0, -ρ) at the worst horizon sample (or its mean, see aggregate)
    cost: np.ndarray  # (B,) Σ weight·violation
    scores: np.ndarray | None  # (B, K) violation per rule-book rank, highest priority first; None without a book


@dataclass(frozen=True, eq=False)
class RuleCost:
    """The rules compiled once for the planner's dt, with their weights and the ego's size.

    Build it with `RuleCost.compile`. `radius` [m] leaves out the vehicles farther than that, at
    every horizon sample, from the x range of the whole fan: in the interstate rules such a vehicle
    can only have a positive body value (R_G1's safe distance stays below 100 m up to 40 m/s, and
    R_I2's `left_of` needs the two boxes side by side), so dropping it changes no violation, only
    the size of the arrays. None keeps every vehicle.

    The violation of a rule over the horizon is max(0, -ρ) at its worst sample: the monitor's
    verdict on those samples. Once a violation has begun it usually lasts into the first samples
    of every candidate (the ego cannot leave a lane in 0.1 s), so all candidates then tie at that
    worst value and the rule stops steering the choice; `aggregate="mean"` takes the mean of
    max(0, -ρ) over the horizon instead, which prefers the candidates that end the violation
    sooner.
    """

    dt: float  # [s]
    names: tuple[str, ...]
    evaluators: Mapping[str, Evaluator] = field(repr=False)
    weights: Mapping[str, float]
    reach: Mapping[str, int]  # rule → samples before t that its body at t looks back to
    rulebook: RuleBook | None = None
    length: float = EGO_LENGTH  # [m] ego
    width: float = EGO_WIDTH  # [m]
    rotated: bool = True  # every box is the one around the vehicle's rectangle turned by its heading
    radius: float | None = 150.0  # [m]
    aggregate: str = "worst"  # how a rule's violation sums up the horizon: "worst" sample or "mean"
    #: rule → whether its history can be evaluated once per cycle (`horizon.shares_history`)
    shares: Mapping[str, bool] = field(default_factory=dict)

    @staticmethod
    def compile(dt: float, rules: RuleSet | None = None, names: Sequence[str] | None = None,
                weights: Mapping[str, float] | None = None, params: Mapping[str, float] | None = None,
                rulebook: RuleBook | str | None = None, length: float = EGO_LENGTH, width: float = EGO_WIDTH,
                rotated: bool = True, radius: float | None = 150.0, aggregate: str = "worst",
                max_reach: float = 10.0) -> RuleCost:
        """Compile the bodies of `names` (default: the rules of the first rule book) for dt [s].

        `weights` override DEFAULT_RULE_WEIGHT per rule; `params` override rule params. The rule book
        (default: the first one, when it ranks only these rules) orders the rank scores. Unbounded
        past operators see at most `max_reach` [s] of history. `aggregate` is "worst" (the monitor's
        verdict on the horizon) or "mean" (see the class).
        """
        if aggregate not in ("worst", "mean"):
            raise ValueError(f"aggregate must be 'worst' or 'mean', got {aggregate!r}")
        rules = rules or load_rules()
        names = tuple(names or default_rule_names(rules))
        evaluators = {n: rules.compile(n, dt, REGISTRY, params, part=rule_body(rules, n)) for n in names}
        unknown = set(weights or {}) - set(names)
        if unknown:
            raise ValueError(f"weights given for rules that are not costed: {sorted(unknown)}")
        w = {**{n: DEFAULT_RULE_WEIGHT for n in names}, **(weights or {})}
        limit = round(max_reach / dt)
        reach = {n: int(min(past_reach(rule_body(rules, n), rules, dt, params), limit)) for n in names}
        if isinstance(rulebook, str):
            rulebook = rules.rulebook(rulebook)
        elif rulebook is None and rules.rulebooks and set(rules.rulebook().rules) <= set(names):
            rulebook = rules.rulebook()
        if rulebook is not None and not set(rulebook.rules) <= set(names):
            raise ValueError(f"rule book {rulebook.name} ranks {sorted(set(rulebook.rules) - set(names))}, "
                             "which are not costed")
        known = rules.names(REGISTRY, params)
        shares = {n: horizon.shares_history(rule_body(rules, n), dt, known) for n in names}
        return RuleCost(float(dt), names, evaluators, w, reach, rulebook, length, width, rotated, radius, aggregate,
                        shares)

    def history_needed(self) -> int:
        """Executed samples before the planning instant that the rules need: the first horizon sample
        (one step ahead) looks back `reach` samples."""
        return max(max(self.reach.values(), default=0) - 1, 0)

    def nearby(self, c: Candidates, others: Dense) -> np.ndarray:
        """Indices (N',) of the vehicles within `radius` of the fan at some horizon sample.

        The last H + 1 columns of `others` are the candidates' samples.
        """
        if self.radius is None:
            return np.arange(len(others.ids))
        K = c.x.shape[1]
        x = others.x[:, -K:]  # (N, H+1)
        lo, hi = c.x.min(axis=0) - self.radius, c.x.max(axis=0) + self.radius  # (H+1,)
        near = others.present[:, -K:] & (x >= lo) & (x <= hi)
        return np.flatnonzero(near.any(axis=1))

    def joined(self, c: Candidates, history: Mapping[str, np.ndarray], others: Dense, road: Road,
               vehicles: np.ndarray | None = None) -> tuple[Trace, int]:
        """The trace of the history joined to the candidates, and the column of the planning instant.

        history: the ego's executed EGO_SIGNALS at the h0 samples before the planning instant, (h0,)
        each (empty at the start of an episode); others: the vehicles over those samples and the
        candidates', (N, h0 + H + 1). The trace has the ego (B, h + H + 1) and the chosen vehicles
        (N', h + H + 1), with the history trimmed to the last h = min(h0, history_needed()) samples.
        """
        K = c.x.shape[1]
        h0 = len(history["x"]) if history else 0
        if others.x.shape[1] != h0 + K:
            raise ValueError(f"others cover {others.x.shape[1]} samples, the history and candidates {h0 + K}")
        h = min(h0, self.history_needed())
        B = len(c)
        now = {"x": c.x, "y": c.y, "vx": c.s_d, "vy": c.d_d, "heading": c.heading}  # (B, K) each
        joined = {n: np.concatenate([np.broadcast_to(np.asarray(history[n], float)[h0 - h:], (B, h)), now[n]], axis=1)
                  if h else now[n] for n in EGO_SIGNALS}  # (B, h + K)
        ego = ego_signals(*(joined[n] for n in EGO_SIGNALS), self.length, self.width, self.rotated)
        vehicles = self.nearby(c, others) if vehicles is None else vehicles
        around = take(others, vehicles, h0 - h)
        return Trace(ego, dense_signals(around, self.rotated), around.present, context=road), h

    def robustness(self, trace: Trace, first: int) -> dict[str, np.ndarray]:
        """Each rule's body robustness in [-1, 1] at samples `first` .. T-1 of a trace: (*batch, T - first).

        Every rule is evaluated on the samples from `first - reach` on, as far back as its body looks
        from `first`; where the trace starts later, from its start, as the monitor would.
        """
        out = {}
        for name in self.names:  # a handful of rules; each is one evaluation of the whole batch
            start = max(first - self.reach[name], 0)
            rho = self.evaluators[name](_from(trace, start))[..., first - start:]
            out[name] = np.clip(np.where(np.isnan(rho), 1.0, rho), -1.0, 1.0)  # no verdict (no one to judge): none broken
        return out

    def along(self, ego: Mapping[str, np.ndarray], others: Dense, road: Road, first: int = 0) -> dict[str, np.ndarray]:
        """Robustness of each rule at samples `first`.. of one ego trajectory, EGO_SIGNALS (T,), among
        `others` (N, T), every vehicle included: what the monitor reports for those samples."""
        signals = ego_signals(*(np.asarray(ego[n], float) for n in EGO_SIGNALS), self.length, self.width, self.rotated)
        return self.robustness(Trace(signals, dense_signals(others, self.rotated), others.present, context=road), first)

    def evaluate(self, c: Candidates, history: Mapping[str, np.ndarray], others: Dense, road: Road,
                 vehicles: np.ndarray | None = None, state: HistoryState | None = None) -> RuleEvaluation:
        """Robustness, violations, cost and rank scores of every candidate, all rules at once.

        Each rule sees only as much of the joined trace as its body reaches back from the first
        horizon sample: R_G1 the last 3 s, R_I2 and R_I6 the horizon alone. `vehicles` (rows of
        `others`) defaults to `nearby(c, others)`. With `state` (from `history_state`, once per
        cycle), the rules that share their history evaluate only the candidates' horizon samples
        and read the history from it: the same values, without recomputing the history per candidate.
        """
        if state is None or not all(self.shares.values()):
            trace, h = self.joined(c, history, others, road, vehicles if state is None else state.vehicles)
            return self.evaluation(self.robustness(trace, h + 1))  # rule → (B, H)
        K = c.x.shape[1]
        h0 = len(history["x"]) if history else 0
        ego = ego_signals(c.x[:, 1:], c.y[:, 1:], c.s_d[:, 1:], c.d_d[:, 1:], c.heading[:, 1:], self.length,
                          self.width, self.rotated)  # (B, H) each
        around = take(others, state.vehicles, h0 + 1, h0 + K)  # the horizon samples 1..H
        trace = Trace(ego, dense_signals(around, self.rotated), around.present, context=road)
        robustness = {}
        for name in self.names:
            rho = self.evaluators[name](trace, history=state.states[name])
            robustness[name] = np.clip(np.where(np.isnan(rho), 1.0, rho), -1.0, 1.0)
        return self.evaluation(robustness)

    def history_state(self, c: Candidates, history: Mapping[str, np.ndarray], others: Dense, road: Road,
                      vehicles: np.ndarray | None = None) -> HistoryState:
        """The rules' state of the executed history and the present (candidates' sample 0, which all
        share), for `evaluate` in this cycle: each rule keeps the last `reach` samples before the
        first horizon sample, as `robustness` would read them from the joined trace."""
        h0 = len(history["x"]) if history else 0
        h = min(h0, self.history_needed())
        vehicles = self.nearby(c, others) if vehicles is None else vehicles
        present = {"x": c.x[0, 0], "y": c.y[0, 0], "vx": c.s_d[0, 0], "vy": c.d_d[0, 0], "heading": c.heading[0, 0]}
        states = {}
        for name in self.names:
            n = min(self.reach[name], h + 1)  # samples before the first horizon sample, the present included
            if n == 0:
                states[name] = None
                continue
            past = {k: np.append(np.asarray(history[k], float)[h0 - n + 1:h0] if n > 1 else np.zeros(0), present[k])
                    for k in EGO_SIGNALS}  # (n,) each
            ego = ego_signals(*(past[k] for k in EGO_SIGNALS), self.length, self.width, self.rotated)
            around = take(others, vehicles, h0 + 1 - n, h0 + 1)
            trace = Trace(ego, dense_signals(around, self.rotated), around.present, context=road)
            states[name] = self.evaluators[name].history(trace)
        return HistoryState(states, vehicles, h)

    def evaluation(self, robustness: Mapping[str, np.ndarray]) -> RuleEvaluation:
        """Violations, cost and rank scores from the robustness (B, H) at the horizon samples."""
        if self.aggregate == "worst":
            violation = {n: np.maximum(0.0, -rho.min(axis=-1, initial=1.0)) for n, rho in robustness.items()}
        else:
            violation = {n: np.maximum(0.0, -rho).mean(axis=-1) for n, rho in robustness.items()}
        cost = np.zeros(next(iter(robustness.values())).shape[0])
        for name in self.names:
            cost += self.weights[name] * violation[name]
        scores = None
        if self.rulebook is not None:
            scores = rank_scores(self.rulebook, {n: -violation[n] for n in self.rulebook.rules})
        return RuleEvaluation(dict(robustness), violation, cost, scores)


def _from(trace: Trace, start: int) -> Trace:
    """The trace from sample `start` on (views, no copies)."""
    if start == 0:
        return trace
    return Trace({n: v[..., start:] for n, v in trace.signals.items()},
                 {n: v[..., start:] for n, v in trace.others.items()},
                 None if trace.present is None else trace.present[..., start:], context=trace.context)
