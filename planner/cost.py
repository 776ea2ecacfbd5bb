"""Score the candidates with named, weighted cost terms and choose one.

A cost term maps the whole batch to one number per candidate, and the planner minimises
Σ weight·term over the candidates that are feasible and collision-free. The standard terms
(comfort, speed, lane keeping, heading, progress) live here. Rule robustness and the critic's
value come from the caller as further terms, callables over the batch, so this module knows
nothing of rules or networks. The rule book enters through `select`: a (B, K) array of rule
violations in priority order is compared lexicographically before the total cost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable, Protocol, runtime_checkable

import numpy as np

from stlkit.planner.lattice import Candidates, PlannerConfig, brake_in_lane
from stlkit.traffic import rulebook
from stlkit.traffic.world import Road


@runtime_checkable
class CostTerm(Protocol):
    """A named, weighted cost: `term(c)` is its unweighted value for every candidate, shape (B,)."""

    name: str
    weight: float

    def __call__(self, c: Candidates) -> np.ndarray: ...


def _integral(values: np.ndarray, c: Candidates) -> np.ndarray:
    """Trapezoidal integral over the candidates' time grid: (B, K) → (B,)."""
    dt = c.t[0, 1] - c.t[0, 0] if c.t.shape[1] > 1 else 0.0
    return dt * (values.sum(axis=1) - 0.5 * (values[:, 0] + values[:, -1]))


@dataclass(frozen=True)
class Acceleration:
    """∫ (s̈² + d̈²) dt [m²/s³]: discomfort of speeding up, braking and swerving."""

    weight: float = 1.0
    name: str = "acceleration"

    def __call__(self, c: Candidates) -> np.ndarray:
        return _integral(c.s_dd**2 + c.d_dd**2, c)


@dataclass(frozen=True)
class Jerk:
    """∫ (s⃛² + d⃛²) dt [m²/s⁵]: the quantity the polynomials minimise, now compared across them."""

    weight: float = 1.0
    name: str = "jerk"

    def __call__(self, c: Candidates) -> np.ndarray:
        return _integral(c.s_ddd**2 + c.d_ddd**2, c)


@dataclass(frozen=True)
class SpeedDeviation:
    """∫ (v − v_desired)² dt [m²/s]."""

    desired: float  # [m/s]
    weight: float = 1.0
    name: str = "speed"

    def __call__(self, c: Candidates) -> np.ndarray:
        return _integral((c.v - self.desired) ** 2, c)


@dataclass(frozen=True, eq=False)
class LaneCentreOffset:
    """(d(end) − nearest lane centre)² [m²]: end every manoeuvre on a centre line."""

    centres: np.ndarray  # (L,) [m], e.g. Road.centres
    weight: float = 1.0
    name: str = "lane_offset"

    def __call__(self, c: Candidates) -> np.ndarray:
        return np.min((c.d[:, -1:] - np.asarray(self.centres)[None, :]) ** 2, axis=1)


@dataclass(frozen=True)
class KeepRight:
    """∫ max(0, d − centre of the rightmost lane) dt [m·s]: the German keep-right rule as a cost.

    Not a standard term by default (weight 0); the keep-right baseline gives it a weight, so that
    the ego leaves the rightmost lane only when a slower vehicle holds it up and comes back after.
    """

    right_centre: float  # [m] the rightmost lane's centre line
    weight: float = 1.0
    name: str = "keep_right"

    def __call__(self, c: Candidates) -> np.ndarray:
        return _integral(np.maximum(c.d - self.right_centre, 0.0), c)


@dataclass(frozen=True)
class Heading:
    """∫ θ² dt [rad²·s], the heading relative to the (straight) road."""

    weight: float = 1.0
    name: str = "heading"

    def __call__(self, c: Candidates) -> np.ndarray:
        return _integral(c.heading**2, c)


@dataclass(frozen=True)
class GoalProgress:
    """Distance [m] still to go to the goal at x = goal after the horizon (0 once past it)."""

    goal: float  # [m] road-frame x of the goal
    weight: float = 1.0
    name: str = "progress"

    def __call__(self, c: Candidates) -> np.ndarray:
        return np.maximum(self.goal - c.s[:, -1], 0.0)


@dataclass(frozen=True)
class CallableTerm:
    """Any cost given as a function of the batch, e.g. the rule-robustness cost Σ max(0, −ρ)."""

    name: str
    weight: float
    fn: Callable[[Candidates], np.ndarray] = field(repr=False)  # (B,) cost per candidate

    def __call__(self, c: Candidates) -> np.ndarray:
        return np.asarray(self.fn(c), dtype=float)


def value_term(value: Callable[[Candidates], np.ndarray], weight: float, name: str = "value") -> CallableTerm:
    """The critic as a cost, −V: `value(c)` returns a state value per candidate (B,), higher is better."""
    return CallableTerm(name, weight, lambda c: -np.asarray(value(c), dtype=float))


#: Default weights of the standard terms. A lane change of 3.75 m in 2 s costs about 0.5·30 (acceleration)
#: + 0.01·316 (jerk) + 10·0.02 (heading at 25 m/s) ≈ 18, as much as driving 3 m/s below the
#: desired speed for the whole horizon, so the ego changes lanes when a slower vehicle holds it up.
#: Ending 0.5 m off a centre line costs 5·0.25 = 1.25, more than the ≈0.3 of steering back to it.
#: keep_right is 0: the term is left out unless a planner gives it a weight (the keep-right baseline).
DEFAULT_WEIGHTS = {"acceleration": 0.5, "jerk": 0.01, "speed": 1.0, "lane_offset": 5.0, "heading": 10.0, "progress": 0.1,
                   "keep_right": 0.0}


def standard_terms(road: Road, desired_speed: float, goal: float | None = None,
                   weights: dict[str, float] | None = None) -> list[CostTerm]:
    """The standard terms with DEFAULT_WEIGHTS overridden by `weights`; progress only with a goal x [m]."""
    w = {**DEFAULT_WEIGHTS, **(weights or {})}
    unknown = set(w) - set(DEFAULT_WEIGHTS)
    if unknown:
        raise ValueError(f"unknown cost terms {sorted(unknown)}, expected some of {sorted(DEFAULT_WEIGHTS)}")
    terms: list[CostTerm] = [Acceleration(w["acceleration"]), Jerk(w["jerk"]), SpeedDeviation(desired_speed, w["speed"]),
                             LaneCentreOffset(road.centres, w["lane_offset"]), Heading(w["heading"])]
    if goal is not None:
        terms.append(GoalProgress(goal, w["progress"]))
    if w["keep_right"]:
        terms.append(KeepRight(float(road.centres[0]), w["keep_right"]))
    return terms


@dataclass(frozen=True, eq=False)
class Selection:
    """The planner's choice and why it was made."""

    index: int  # chosen candidate, -1 when the fallback was taken
    fallback: bool  # True when no candidate was feasible and collision-free
    trajectory: Candidates  # batch of one: the chosen candidate or the fallback manoeuvre
    valid: np.ndarray  # (B,) bool, feasible and collision-free
    total: np.ndarray  # (B,) Σ weight·term; +inf where not valid
    breakdown: dict[str, np.ndarray]  # term name → (B,) weighted cost; NaN where not valid
    cost: dict[str, float]  # term name → weighted cost of `trajectory` (the fallback's too)


def evaluate(c: Candidates, terms: list[CostTerm]) -> dict[str, np.ndarray]:
    """Weighted cost of every term for every candidate: name → (B,)."""
    names = [t.name for t in terms]
    if len(set(names)) != len(names):
        raise ValueError(f"cost term names must be unique, got {names}")
    out = {}
    for term in terms:
        value = term(c)
        if value.shape != (len(c),):
            raise ValueError(f"cost term {term.name!r} returned shape {value.shape}, expected ({len(c)},)")
        out[term.name] = term.weight * value
    return out


def _valid_violations(violations, valid_c: Candidates, idx: np.ndarray, B: int) -> np.ndarray:
    """The rule violations of the valid candidates, (len(idx), K), from an array or a callable."""
    if callable(violations):
        v, rows = np.asarray(violations(valid_c), dtype=float), len(idx)
    else:
        v, rows = np.asarray(violations, dtype=float), B
    if v.ndim != 2 or v.shape[0] != rows:
        raise ValueError(f"violations must have shape ({rows}, K), got {v.shape}")
    v = v if callable(violations) else v[idx]
    if not np.isfinite(v).all():
        raise ValueError("rule violations of valid candidates must be finite")
    return v


def select(c: Candidates, terms: list[CostTerm], feasible: np.ndarray, colliding: np.ndarray, road: Road,
           config: PlannerConfig = PlannerConfig(),
           violations: np.ndarray | Callable[[Candidates], np.ndarray] | None = None,
           tolerance: float = 1e-6) -> Selection:
    """Choose the valid candidate of least cost, by the rule book first when `violations` is given.

    violations: max(0, −ρ) of each rule-book rank over the candidate, highest priority first (rules
    of equal rank already aggregated), either as a (B, K) array or as a callable that maps a batch
    of B' candidates to (B', K). Candidates are then filtered rank by rank, keeping those within
    `tolerance` of the least violation, and the total cost decides among the rest.
    Only valid candidates are costed: the terms (and a `violations` callable) see the valid
    sub-batch, which keeps expensive ones such as a critic or the rules cheap.

    Fallback: when no candidate is feasible and collision-free the ego brakes in its lane
    (`stlkit.planner.lattice.brake_in_lane`), and the Selection says so.
    """
    B = len(c)
    valid = np.asarray(feasible, dtype=bool) & ~np.asarray(colliding, dtype=bool)
    total = np.full(B, np.inf)
    breakdown = {t.name: np.full(B, np.nan) for t in terms}
    idx = np.flatnonzero(valid)
    if len(idx) == 0:
        trajectory = brake_in_lane(c.state_at(0, 0), road, config)
        cost = {name: float(v[0]) for name, v in evaluate(trajectory, terms).items()}
        return Selection(-1, True, trajectory, valid, total, breakdown, cost)

    pool_c = c.take(idx)
    parts = evaluate(pool_c, terms)
    for name, v in parts.items():
        breakdown[name][idx] = v
    total[idx] = sum(parts.values()) if parts else 0.0

    scores = None if violations is None else _valid_violations(violations, pool_c, idx, B)  # (len(idx), K)
    chosen = int(idx[rulebook.best(scores, total[idx], tolerance)])
    return Selection(chosen, False, c.take(chosen), valid, total, breakdown,
                     {n: float(v[chosen]) for n, v in breakdown.items()})
