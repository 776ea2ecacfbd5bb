"""One planning cycle: from what the ego knows now to the trajectory it follows until the next one.

The planner samples the fan, removes what is infeasible or hits a vehicle, costs the rest with the
standard terms, the critics' values and (for the baseline) the rule cost, and picks the cheapest,
by the rule book first in rule-book mode. Everything it needs about the world arrives in a
`Situation`, so the closed loop, the benchmark and the learning code drive it the same way.

The rule cost is the expensive term, so it is evaluated best first: the valid candidates are
ordered by the rest of their cost and costed in growing chunks until no candidate left can win.
This is exact, because a rule cost is never negative: a candidate whose other terms alone cost
more than the best total found cannot beat it, and in rule-book mode a candidate that breaks no
rule is beaten only by a cheaper one that breaks none either. Candidates left out this way have
total +inf and NaN in the breakdown, like invalid ones, but stay `valid`.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Callable, Mapping, Sequence

import numpy as np

from stlkit.planner import collision, feasibility
from stlkit.planner.collision import Collisions, Obstacles
from stlkit.planner.cost import CostTerm, Selection, evaluate, select, standard_terms, value_term
from stlkit.planner.feasibility import Feasibility
from stlkit.planner.lattice import Candidates, FrenetState, PlannerConfig, sample
from stlkit.planner.rules_cost import RuleCost, RuleEvaluation, take
from stlkit.traffic.rulebook import best
from stlkit.traffic.world import Dense, Road


@dataclass(frozen=True, eq=False)
class Situation:
    """What the planner knows at a planning instant.

    `others` covers the ego's last h executed samples and the H + 1 samples of the candidates, so
    column h is now: the recorded traffic in a replay (the others do not react), or a prediction.
    `history` holds the ego's executed signals x, y, vx, vy, heading at those h samples before now
    (h = 0 at the start of an episode); the rules need them for their past operators.
    """

    state: FrenetState  # the ego now
    road: Road
    goal_x: float  # [m] the episode ends once the ego's centre passes it
    goal_y: float  # [m] the lateral position of the goal (the centre of its lane)
    others: Dense  # (N, h + H + 1)
    history: Mapping[str, np.ndarray] = field(default_factory=dict)  # name → (h,)
    time: float = 0.0  # [s] since the start of the episode

    @property
    def now(self) -> int:
        """Column of the planning instant in `others`: the number of history samples h."""
        return len(self.history["x"]) if self.history else 0

    def future(self) -> Dense:
        """The other vehicles over the candidates' samples, (N, H + 1); column 0 is now."""
        return take(self.others, slice(None), self.now)


#: A critic: the value V of the states along each candidate, (B,), higher is better. It gets the
#: candidates and the situation (the others over the candidates' samples, the road, the goal).
Critic = Callable[[Candidates, Situation], np.ndarray]


@dataclass(frozen=True, eq=False)
class Plan:
    """The outcome of one cycle: the choice, and the fan it was chosen from (for pictures and tests)."""

    selection: Selection
    candidates: Candidates  # (B, H+1)
    feasibility: Feasibility
    collisions: Collisions
    rules: RuleEvaluation | None  # of the chosen trajectory (batch of one), when the rules are costed
    costed: np.ndarray  # (B,) bool: every term was evaluated (valid, not ruled out by the bound, within the budget)

    @property
    def trajectory(self) -> Candidates:
        """The trajectory to follow, a batch of one (the fallback when nothing was valid)."""
        return self.selection.trajectory


@dataclass(frozen=True, eq=False)
class Planner:
    """The lattice planner: the fan, its checks, the cost terms and the selection.

    weights override the standard terms' DEFAULT_WEIGHTS; `rules` adds the rule cost (the
    baseline); `critics` are (critic, weight) pairs, each added as -weight·V; `rulebook_mode`
    selects by `rules.rulebook` first and by cost among the best; `margin` [m] keeps the ego's box
    that far from every other vehicle's.

    `value_budget` bounds what the critics may buy: the planner chooses only among candidates
    that cost at most that much more, by every term but the critics', than the candidate it would
    choose without them (the rule book first, as ever). A critic's value rewards whatever keeps
    the rules in the states it saw, and slowing down keeps every rule of the interstate book; a
    heavily weighted critic, unbounded, brought the ego to a standstill on an open road. None
    leaves the critics unbounded.
    """

    config: PlannerConfig = PlannerConfig()
    desired_speed: float = 30.0  # [m/s]
    weights: Mapping[str, float] | None = None
    rules: RuleCost | None = None
    critics: Sequence[tuple[Critic, float]] = ()
    rulebook_mode: bool = False
    margin: float = 0.5  # [m]
    tolerance: float = 1e-6  # rule-book ties
    value_budget: float | None = None  # [cost] the most the critics may add to the choice without them
    chunk: int = 128  # candidates in the first rule-cost chunk; each further chunk doubles (smaller first
    # chunks saved nothing once large temporaries stayed on the heap: 11 ms at 128 against 15 ms at 32)

    def __post_init__(self) -> None:
        if self.rulebook_mode and (self.rules is None or self.rules.rulebook is None):
            raise ValueError("rule-book mode needs a rule cost with a rule book")
        if self.value_budget is not None and not 0 <= self.value_budget < np.inf:
            raise ValueError(f"value_budget must be a finite cost of 0 or more, or None; got {self.value_budget!r}")

    def terms(self, situation: Situation) -> list[CostTerm]:
        """The standard terms and the critics' values for this situation (the rule cost comes apart)."""
        terms = standard_terms(situation.road, self.desired_speed, situation.goal_x, self.weights)
        for name, (critic, weight) in zip(self.critic_names(), self.critics):
            terms.append(value_term(lambda c, critic=critic: critic(c, situation), weight, name))
        return terms

    def plan(self, situation: Situation) -> Plan:
        """Sample, check, cost and choose; the fallback (brake in lane) when nothing is valid."""
        cfg, road = self.config, situation.road
        c = sample(situation.state, road, cfg, desired_speed=self.desired_speed)
        feas = feasibility.check(c, road, cfg)
        coll = collision.check(c, Obstacles.from_dense(situation.future()), cfg, margin=self.margin)
        valid = feas.feasible & ~coll.colliding
        terms = self.terms(situation)
        critic_names = self.critic_names()
        if not valid.any():
            selection = select(c, terms, feas.feasible, coll.colliding, road, cfg)
            rules = None
            if self.rules is not None:  # the fallback's rule cost, for the record
                rules = self.rules.evaluate(selection.trajectory, situation.history, situation.others, road)
                selection = replace(selection, cost={**selection.cost, "rules": float(rules.cost[0])})
            return Plan(selection, c, feas, coll, rules, np.zeros(len(c), dtype=bool))

        idx = np.flatnonzero(valid)  # (V,)
        pool = c.take(idx)
        bounded = self.value_budget is not None and bool(critic_names)
        # With a budget the critics value only the candidates it leaves choosable (V_b,), not every valid one.
        parts = evaluate(pool, [t for t in terms if not bounded or t.name not in critic_names])  # name → (V,)
        base = np.sum(list(parts.values()), axis=0) if parts else np.zeros(len(idx))
        rules = None
        if self.rules is not None:
            rules, done = self._rules_best_first(pool, base, situation, everyone=bounded)
            rule_cost, scores = rules.cost, rules.scores
            parts["rules"] = np.where(done, rule_cost, np.nan)
        else:
            rule_cost, scores, done = np.zeros(len(idx)), None, np.ones(len(idx), dtype=bool)
        ranks = scores if self.rulebook_mode else None
        allowed = done
        if bounded:
            plain = base + rule_cost  # (V,) the cost without the critics
            without = best(ranks, plain, self.tolerance, allowed=done)
            allowed = done & (plain <= plain[without] + self.value_budget)
            parts = self._value_within(parts, pool, allowed, [t for t in terms if t.name in critic_names])
            base = np.sum([v for n, v in parts.items() if n != "rules"], axis=0)
        total_v = np.where(allowed, base + rule_cost, np.inf)  # (V,)
        pick = best(ranks, total_v, self.tolerance, allowed=allowed)
        chosen = int(idx[pick])

        B = len(c)
        total = np.full(B, np.inf)
        total[idx] = total_v
        breakdown = {}
        for name, v in parts.items():
            breakdown[name] = np.full(B, np.nan)
            breakdown[name][idx] = np.where(done, v, np.nan)  # a critic's is NaN outside the budget too
        costed = np.zeros(B, dtype=bool)
        costed[idx] = allowed
        trajectory = c.take(chosen)
        selection = Selection(chosen, False, trajectory, valid, total, breakdown,
                              {n: float(v[chosen]) for n, v in breakdown.items()})
        return Plan(selection, c, feas, coll, None if rules is None else _pick(rules, pick), costed)

    @staticmethod
    def _value_within(parts: dict[str, np.ndarray], pool: Candidates, allowed: np.ndarray,
                      critic_terms: list[CostTerm]) -> dict[str, np.ndarray]:
        """`parts` with the critics' terms added, valued on the `allowed` candidates only (NaN elsewhere).

        The rule cost stays last and every other term keeps its place, so that a candidate's total
        sums its terms in the order it did when every valid candidate was valued: the same total,
        bit for bit, at a fraction of the critics' cost (about 60 % of the valid candidates lie
        within the budget of the experiment's learned planner).
        """
        k = np.flatnonzero(allowed)  # (V_b,)
        values = evaluate(pool.take(k), critic_terms)  # name → (V_b,)
        rules = parts.pop("rules", None)
        for name, v in values.items():
            parts[name] = np.full(len(allowed), np.nan)
            parts[name][k] = v
        if rules is not None:
            parts["rules"] = rules
        return parts

    def critic_names(self) -> list[str]:
        """The names of the critics' cost terms, as `terms` names them."""
        return [getattr(critic, "name", f"value_{i}") for i, (critic, _) in enumerate(self.critics)]

    def _rules_best_first(self, pool: Candidates, base: np.ndarray, situation: Situation, everyone: bool = False):
        """The rules' verdicts on the V valid candidates that can still win (zeros elsewhere), and which those are (V,).

        Chunks of candidates in order of `base` are costed until the bound rules out the rest; with
        `everyone`, all of them (the value budget compares each with the choice without critics,
        which the bound does not know).
        """
        V, H = pool.x.shape[0], pool.x.shape[1] - 1
        rules = self.rules
        order = np.argsort(base, kind="stable")  # (V,)
        K = len(rules.rulebook.ranks) if rules.rulebook is not None else 0
        out = RuleEvaluation({n: np.ones((V, H)) for n in rules.names}, {n: np.zeros(V) for n in rules.names},
                             np.zeros(V), np.zeros((V, K)) if K else None)
        cost, scores = out.cost, out.scores
        done = np.zeros(V, dtype=bool)
        # One choice of vehicles, and one state of the executed history, for every chunk.
        state = rules.history_state(pool, situation.history, situation.others, situation.road)
        start, size = 0, self.chunk
        while start < V:  # a handful of chunks: 32, 64, 128, ... candidates
            chunk = order[start:start + size]
            ev = rules.evaluate(pool.take(chunk), situation.history, situation.others, situation.road, state=state)
            for n in rules.names:
                out.robustness[n][chunk] = ev.robustness[n]
                out.violation[n][chunk] = ev.violation[n]
            cost[chunk] = ev.cost
            if K:
                scores[chunk] = ev.scores
            done[chunk] = True
            start, size = start + len(chunk), 2 * size
            if start >= V or everyone:
                continue
            rest = base[order[start]]  # the cheapest candidate not yet costed, on its other terms alone
            if self.rulebook_mode:
                clean = done & (scores <= self.tolerance).all(axis=1)
                if (clean & (base + cost < rest)).any():
                    break
            elif (base + cost)[done].min() < rest:
                break
        return out, done


def _pick(ev: RuleEvaluation, i: int) -> RuleEvaluation:
    """The verdicts of candidate i, as a batch of one."""
    return RuleEvaluation({n: v[i:i + 1] for n, v in ev.robustness.items()},
                          {n: v[i:i + 1] for n, v in ev.violation.items()}, ev.cost[i:i + 1],
                          None if ev.scores is None else ev.scores[i:i + 1])


def baseline(config: PlannerConfig = PlannerConfig(), desired_speed: float = 30.0, rulebook_mode: bool = False,
             rule_weights: Mapping[str, float] | None = None, **options) -> Planner:
    """The baseline: the standard terms and the immediate rule cost of the rule book's rules, no critic."""
    rules = RuleCost.compile(config.dt, weights=rule_weights, length=config.length, width=config.width)
    return Planner(config, desired_speed, rules=rules, rulebook_mode=rulebook_mode, **options)


#: [s] the rule-book baseline's horizon: the strongest planner without a critic, a second longer
#: than the paper's default 2 s.
RULEBOOK_HORIZON = 3.0
#: [s] the long-horizon oracle's: the rule-book planner that sees 8 s of the (replayed) future, which
#: labels the situations a shorter horizon cannot handle.
ORACLE_HORIZON = 8.0
#: The learned planner's `value_budget`: the critics may choose a candidate that costs at most this
#: much more by the other terms than the rule-book planner's own choice. 300 is the speed term of
#: following a vehicle 10 m/s below the desired speed for the 3 s horizon, enough to stay behind a
#: truck before a no-overtaking zone, and less than slowing down further from there. On training
#: cases of the families (docs/learning.md) 100 broke R_I6 four times as often as 300, and 1 000
#: stopped the ego as often as no budget at all.
VALUE_BUDGET = 300.0
#: The keep-right baseline's weight of `keep_right` [1/(m·s)]: a lane to the left for the whole 2 s
#: horizon costs 2·3.75·2 = 15, about one lane change, so the ego leaves the rightmost lane only
#: when held up and comes back soon after.
KEEP_RIGHT_WEIGHT = 2.0


def rulebook_baseline(horizon: float = RULEBOOK_HORIZON, level: int = 1, **options) -> Planner:
    """The baseline choosing by the rule book first, with a longer horizon (default 3 s)."""
    return baseline(PlannerConfig(level=level, horizon=horizon), rulebook_mode=True, **options)


def keep_right_baseline(level: int = 1, **options) -> Planner:
    """The baseline with the keep-right cost: a planner that obeys the keep-right rule by habit."""
    return baseline(PlannerConfig(level=level), weights={"keep_right": KEEP_RIGHT_WEIGHT}, **options)
