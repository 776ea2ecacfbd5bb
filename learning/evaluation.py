"""Driving held-out episodes with a planner and summing them up: rule verdicts, intervals, comparisons.

Each episode is judged by `stlkit.traffic.monitor.check` on `env.episode()`, the episode as a Scenario
with the ego added, so every verdict here is what `stlkit check` says on the episode's file. The
statistics are over episodes: a share of violating episodes or a mean of minimum robustness,
each with a percentile-bootstrap 95 % interval (resampling episodes with replacement). The rule
book compares the two planners episode by episode on the same start: at the first rank where their
violations differ, the smaller one is better (`stlkit.traffic.rulebook.compare`).
"""

from __future__ import annotations

import math
import time
from dataclasses import asdict, dataclass, field
from typing import Callable, Sequence

import numpy as np

from stlkit.lang.program import RuleBook
from stlkit.learning.stats import CONFIDENCE
from stlkit.planner.attribution import KINDS
from stlkit.planner.plan import Planner
from stlkit.planner.sim import EnvConfig, ReplayEnv, rollout
from stlkit.traffic.monitor import check
from stlkit.traffic.rulebook import compare, rank_scores
from stlkit.traffic.rulefiles import load_rules
from stlkit.traffic.training import TrainingScenario
from stlkit.traffic.world import Road, extents

RULES = ("R_G1", "R_I6", "R_I2")
RESAMPLES = 2000


@dataclass
class Episode:
    """One planner on one scenario: how it ended and what the monitor says of the ego."""

    scenario: int  # index in the scenario set
    planner: str
    termination: str
    collision: bool
    goal_reached: bool
    duration: float  # [s] driven
    robustness: dict[str, float]  # rule → minimum over the episode, in [-1, 1]
    first_violation_s: dict[str, float | None]  # rule → [s] after the start, None when kept
    violation_s: dict[str, float]  # rule → [s] of the episode during which the rule's body was broken
    back_in_lane: float | None  # [m] before the sign, see `back_in_rightmost_lane`
    lane_status: str  # see `back_in_rightmost_lane`
    wall_s: float  # [s] of computing time
    path: dict[str, list[float]] = field(default_factory=dict, repr=False)  # x, y [m] of the ego
    #: the collision's attribution (`stlkit.planner.attribution`): its kinds, and whether the ego caused it
    collision_kinds: list[str] = field(default_factory=list)
    ego_at_fault: bool = False

    @property
    def violated(self) -> dict[str, bool]:
        return {r: v < 0 for r, v in self.robustness.items()}

    def to_json(self) -> dict:
        out = asdict(self)
        out.pop("path")
        return out


def drive(planner: Planner, scenario: TrainingScenario, index: int, name: str,
          config: EnvConfig = EnvConfig(), keep_path: bool = False) -> Episode:
    """One episode of `planner` from the scenario's start, judged by the monitor."""
    start = time.perf_counter()
    env = ReplayEnv([scenario], planner, config)
    out = rollout(env, options={"scenario": 0})
    verdicts = check(env.episode(), ego=[env.ego_id], rule_names=list(RULES))
    rho = {v.rule: float(v.robustness) for v in verdicts}
    first = {v.rule: v.first_violation_s for v in verdicts}
    broken = {v.rule: round(float((v.trace < 0).sum()) * env.dt, 6) for v in verdicts}
    ego = env.trajectory
    back, status = back_in_rightmost_lane(ego["x"], ego["y"], ego["heading"], env.scenario.road,
                                          env.setup.sign_x, planner.config.length, planner.config.width)
    last = out.infos[-1]
    collisions = [c for i in out.infos for c in i.get("collisions", [])]
    return Episode(index, name, out.termination, bool(any(i["collision"] for i in out.infos)),
                   out.termination == "goal", round(float(last["t"][-1]), 6), rho, first, broken, back, status,
                   time.perf_counter() - start,
                   {"x": ego["x"].tolist(), "y": ego["y"].tolist()} if keep_path else {},
                   sorted({c["kind"] for c in collisions}), any(c["ego_at_fault"] for c in collisions))


def back_in_rightmost_lane(x: np.ndarray, y: np.ndarray, heading: np.ndarray, road: Road, sign_x: float,
                           length: float, width: float) -> tuple[float | None, str]:
    """How far before the sign [m] the ego was back in the rightmost lane for good, and how it got there.

    "In the rightmost lane" is the predicate `in_rightmost_lane(ego)` of R_I6: the ego's box (around
    its rectangle turned by the heading) reaches into lane 0. The ego is back for good at the first
    sample from which it stays there until its centre passes the sign. Returns (sign_x - x there,
    "returned") when it had left lane 0 before, (sign_x - x at the start, "stayed") when it never left
    it, (None, "not_back") when it passes the sign outside lane 0, and (None, "no_sign") when it never
    reaches the sign.
    """
    x, y = np.asarray(x, float), np.asarray(y, float)
    passed = np.flatnonzero(x >= sign_x)
    if not len(passed):
        return None, "no_sign"
    at = int(passed[0])
    _, hy = extents(np.full(len(y), length), np.full(len(y), width), np.asarray(heading, float))
    inside = (y - hy) <= road.bounds[1]  # (T,) the box's right edge is in lane 0
    if not inside[at]:
        return None, "not_back"
    out = np.flatnonzero(~inside[:at + 1])
    if not len(out):
        return round(float(sign_x - x[0]), 6), "stayed"
    return round(float(sign_x - x[out[-1] + 1]), 6), "returned"


# --------------------------------------------------------------------------- statistics


def bootstrap(values: Sequence[float], rng: np.random.Generator, resamples: int = RESAMPLES,
              confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Percentile-bootstrap interval of the mean of `values`: (lo, hi); (nan, nan) when empty.

    All resamples are drawn at once as a (resamples, n) index array.
    """
    v = np.asarray(values, dtype=float)
    if len(v) == 0:
        return math.nan, math.nan
    means = v[rng.integers(0, len(v), (resamples, len(v)))].mean(axis=1)  # (resamples,)
    a = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(means, [a, 1.0 - a])
    return float(lo), float(hi)


def summary(episodes: Sequence[Episode], rng: np.random.Generator) -> dict:
    """Per rule the share of violating episodes and the mean minimum robustness (with intervals),
    collisions (all, those the ego caused and the rest, and how many episodes had each kind), goals,
    time to goal and the R_I6 return to the rightmost lane."""
    n = len(episodes)
    rules = {}
    for rule in RULES:
        bad = [float(e.violated[rule]) for e in episodes]
        rho = [e.robustness[rule] for e in episodes]
        rules[rule] = {"violations": int(sum(bad)), "violation_share": _mean(bad),
                       "violation_share_ci": bootstrap(bad, rng),
                       "mean_min_robustness": _mean(rho), "mean_min_robustness_ci": bootstrap(rho, rng),
                       "mean_violation_s": _mean([e.violation_s[rule] for e in episodes])}
    collided = [float(e.collision) for e in episodes]
    at_fault = [float(e.collision and e.ego_at_fault) for e in episodes]
    goals = [float(e.goal_reached) for e in episodes]
    times = [e.duration for e in episodes if e.goal_reached]
    back = [e.back_in_lane for e in episodes if e.lane_status == "returned"]
    status = {s: sum(e.lane_status == s for e in episodes) for s in ("stayed", "returned", "not_back", "no_sign")}
    return {"episodes": n, "rules": rules,
            "collisions": int(sum(collided)), "collision_share_ci": bootstrap(collided, rng),
            "ego_at_fault_collisions": int(sum(at_fault)), "ego_at_fault_share_ci": bootstrap(at_fault, rng),
            "not_ego_at_fault_collisions": int(sum(collided) - sum(at_fault)),
            "collision_kinds": {k: sum(k in e.collision_kinds for e in episodes) for k in KINDS},
            "goal_reached": int(sum(goals)), "goal_share_ci": bootstrap(goals, rng),
            "mean_time_to_goal_s": _mean(times), "mean_time_to_goal_ci": bootstrap(times, rng),
            "terminations": {t: sum(e.termination == t for e in episodes)
                             for t in sorted({e.termination for e in episodes})},
            "R_I6_back_in_lane": {"returned_mean_m": _mean(back), "returned_ci": bootstrap(back, rng),
                                  "returned_min_m": min(back) if back else None, **status},
            "wall_s": sum(e.wall_s for e in episodes)}


def _mean(v: Sequence[float]) -> float:
    return float(np.mean(v)) if len(v) else math.nan


def rulebook_comparison(learned: Sequence[Episode], baseline: Sequence[Episode],
                        book: RuleBook | None = None) -> dict:
    """Episode by episode (same scenarios, same order): is the learned planner better, equal or worse by the rule book?"""
    if [e.scenario for e in learned] != [e.scenario for e in baseline]:
        raise ValueError("the two planners must have driven the same scenarios in the same order")
    book = book or load_rules().rulebook()
    scores = [rank_scores(book, {r: np.array([e.robustness[r] for e in side]) for r in book.rules})
              for side in (learned, baseline)]  # (n, K) each
    verdict = compare(*scores) if len(learned) else np.zeros(0, int)  # -1: learned better
    return {"rulebook": book.name, "order": [list(rank) for rank in book.ranks],
            "better": int((verdict < 0).sum()), "equal": int((verdict == 0).sum()), "worse": int((verdict > 0).sum()),
            "per_episode": {int(e.scenario): int(v) for e, v in zip(learned, verdict)}}


@dataclass
class Evaluation:
    """Every planner's episodes on the same scenarios, and their summaries."""

    episodes: dict[str, list[Episode]]  # planner → episodes, in scenario order
    summaries: dict[str, dict]
    comparison: dict | None  # the second planner against the first, by the rule book

    def to_json(self) -> dict:
        return {"summary": self.summaries, "comparison": self.comparison,
                "episodes": {n: [e.to_json() for e in eps] for n, eps in self.episodes.items()}}


def evaluate(planners: dict[str, Planner], scenarios: Sequence[tuple[int, TrainingScenario]], seed: int = 0,
             progress: Callable[[str], None] | None = None) -> Evaluation:
    """Drive every planner on every scenario from the same start; the second planner is compared with the first."""
    episodes: dict[str, list[Episode]] = {}
    for name, planner in planners.items():
        episodes[name] = []
        for index, scenario in scenarios:  # a loop over episodes
            e = drive(planner, scenario, index, name)
            episodes[name].append(e)
            if progress:
                bad = ", ".join(r for r, v in e.violated.items() if v) or "none"
                progress(f"{name:>8} scenario {index:3d}: {e.termination:<16} broken: {bad:<14} ({e.wall_s:.1f} s)")
    rng = np.random.default_rng([seed, 7])
    summaries = {name: summary(eps, rng) for name, eps in episodes.items()}
    names = list(planners)
    comparison = rulebook_comparison(episodes[names[1]], episodes[names[0]]) if len(names) >= 2 else None
    return Evaluation(episodes, summaries, comparison)
