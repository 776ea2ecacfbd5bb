"""Foresight as a number: does a critic's value at t tell the rule violations that lie beyond the horizon?

The baseline planner sees a violation only once it falls inside its horizon H. A critic is meant to
see it earlier. For each rule, on held-out episodes driven by the baseline, every planning instant t
is one example of a binary event and two scores:

- the event: the rule's body is broken at some sample of (t + H, t + H + 5 s] of the executed
  episode (its robustness there, as `stlkit check` reports it, is < 0) — beyond what the baseline
  can see at t, within what a critic might foresee;
- the critic's score: −V_rule(s_t), the shipped critic's value of the executed state at t (V is
  higher for better states, see docs/learning.md, so −V is higher when a violation is more likely);
- the baseline's score: its immediate rule cost at t, the weight · max(0, −ρ) at the worst horizon
  sample of the trajectory it chose at t (`Plan.rules`): what the planner computed, not a
  recomputation.

An instant whose event window runs past the episode's end is left out: nobody knows what the rule
would have done there. Episodes end at the goal, so in a 10 s episode only its first 3 s count.

The ROC AUC of each score is the Mann–Whitney statistic (ties count half): the chance that a random
positive instant scores higher than a random negative one. The instants of an episode are not
independent, so the 95 % intervals come from a bootstrap over whole episodes, the same resamples for
both scores, which also gives the interval of their paired difference. A resample is a vector of
counts per episode, and the AUC is computed from counts per (episode, distinct score), so all the
resamples are a few matrix products (`auc_from_counts`).

The episodes: the held-out windows of the experiment's scenario set (`stlkit.learning.experiment_set`),
none of them a training window of the experiment the shipped critics come from, and the
truck-and-sign scenario (`stlkit.planner.truck_and_sign`) with its no-overtaking zone 30–200 m ahead.
The two families are measured apart: the AUC compares instants of different episodes too, and the
truck-and-sign road (one truck, nothing else) sits far from traffic in every critic's value.
`within_episode` restricts the pairs to those of one episode: whether a score tells *when*, not
only *which episode*.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np

from stlkit.errors import UsageError
from stlkit.learning.critic import evaluate
from stlkit.learning.evaluation import CONFIDENCE, RESAMPLES, RULES
from stlkit.learning.experiment_set import HELD_OUT, generated, plan_windows
from stlkit.learning.train import executed_states
from stlkit.planner.lattice import PlannerConfig
from stlkit.planner.plan import Planner, baseline
from stlkit.planner.sim import EnvConfig, ReplayEnv, rollout
from stlkit.planner.truck_and_sign import truck_and_sign
from stlkit.traffic.training import TrainingScenario

WINDOW = 5.0  # [s] the event window's length, after the horizon
TRUCK_ZONES = (30.0, 45.0, 60.0, 80.0, 100.0, 130.0, 160.0, 200.0)  # [m] truck-and-sign: the zone this far ahead
#: The targets of foresight: the critic's AUC at least this, per rule.
TARGETS = {"R_I6": 0.85, "R_G1": 0.75}


# --------------------------------------------------------------------------- the event


def label_window(rho: np.ndarray, instants: np.ndarray, horizon: int, window: int) -> tuple[np.ndarray, np.ndarray]:
    """Whether the rule is broken in the samples (t + horizon, t + horizon + window] of each instant t.

    rho: (T,) the body's robustness at every executed sample; instants: (n,) sample indices;
    horizon, window: [samples]. Returns (label (n,) bool, kept (n,) bool): an instant is kept when
    its whole window lies within the T samples; a left-out instant's label is False.
    """
    rho, instants = np.asarray(rho, float), np.asarray(instants, np.int64)
    T = len(rho)
    first = instants + horizon + 1  # (n,) the window's first sample
    kept = first + window - 1 <= T - 1
    if T < window:
        return np.zeros(len(instants), bool), kept
    worst = np.lib.stride_tricks.sliding_window_view(rho, window).min(axis=1)  # (T - window + 1,) min from j on
    label = np.zeros(len(instants), bool)
    label[kept] = worst[first[kept]] < 0
    return label, kept


# --------------------------------------------------------------------------- one episode


@dataclass
class Steps:
    """The kept planning instants of one baseline episode: the two scores and the event, per rule."""

    source: str  # "window 11" or "truck_and_sign 60 m"
    family: str  # "held_out" or "truck_and_sign"
    termination: str
    duration: float  # [s] driven
    instants: np.ndarray  # (n,) episode samples of the kept instants
    value: dict[str, np.ndarray]  # rule → (n,) V_rule(s_t), higher is better
    cost: dict[str, np.ndarray]  # rule → (n,) the baseline's rule cost of its chosen trajectory at t
    label: dict[str, np.ndarray]  # rule → (n,) bool, broken in (t + H, t + H + WINDOW]
    planned: int = 0  # planning instants in all, the left-out ones included
    wall_s: float = 0.0

    def to_json(self) -> dict:
        return {"source": self.source, "family": self.family, "termination": self.termination,
                "duration_s": round(self.duration, 6), "planning_instants": self.planned,
                "kept_instants": int(len(self.instants)),
                "positives": {r: int(v.sum()) for r, v in self.label.items()}, "wall_s": round(self.wall_s, 3),
                "samples": self.instants.tolist(), "value": {r: np.round(v, 6).tolist() for r, v in self.value.items()},
                "cost": {r: np.round(v, 6).tolist() for r, v in self.cost.items()},
                "label": {r: v.tolist() for r, v in self.label.items()}}


def drive(planner: Planner, scenario: TrainingScenario, critics: dict, source: str, family: str,
          window: float = WINDOW) -> Steps:
    """One baseline episode from the scenario's start, as `stlkit.learning.evaluation.drive` drives it,
    with the plans kept; the critics value the executed states at the planning instants.

    critics: rule → critic network (`stlkit.learning.critic.Critic`).
    """
    start = time.perf_counter()
    env = ReplayEnv([scenario], planner, EnvConfig())
    out = rollout(env, options={"scenario": 0}, keep_plans=True)
    steps = out.infos[1:]  # each holds the plan made at the sample before its first
    instants = np.array([int(i["frame"][0]) - 1 for i in steps], np.int64)  # (n,)
    weights = planner.rules.weights
    cost = {r: np.array([weights[r] * float(i["plan"].rules.violation[r][0]) for i in steps]) for r in RULES}
    rho = env.robustness  # rule → (T,), what the monitor reports at every executed sample
    label, kept = {}, None
    for r in RULES:
        label[r], kept = label_window(rho[r], instants, planner.config.steps, round(window / env.dt))
    instants = instants[kept]
    ego = env.trajectory
    value = {r: np.zeros(0) for r in RULES}
    if len(instants):
        states = executed_states(env, {"frame": instants, "ego": {c: v[instants] for c, v in ego.items()}})  # (n,)
        value = {r: evaluate(critics[r], states) for r in RULES}
    return Steps(source, family, out.termination, float(len(ego["x"]) - 1) * env.dt, instants, value,
                 {r: c[kept] for r, c in cost.items()}, {r: v[kept] for r, v in label.items()}, len(steps),
                 time.perf_counter() - start)


# --------------------------------------------------------------------------- the episodes


def held_out_windows(count: int, seed: int, trained: set[int] = frozenset(),
                     progress: Callable[[int], None] | None = None) -> list[tuple[str, TrainingScenario]]:
    """The first `count` held-out windows of the smallest scenario set (seed `seed`) that holds as many.

    A set of count / 20 % windows (100 for 20) is the experiment's own set, so with the experiment's
    seed and count the windows are exactly those it held out. `trained`: the recording seeds of the
    shipped critics' training windows; a window among them is refused (a UsageError).
    """
    total = math.ceil(count / HELD_OUT)
    while sum(w.held_out for w in plan_windows(total, seed)) < count:  # rounding per kind may leave one short
        total += 1
    chosen = {w.index for w in plan_windows(total, seed) if w.held_out}
    chosen = set(sorted(chosen)[:count])
    sset = generated(total, seed, only=lambda w: w.index in chosen, progress=progress)
    overlap = [w.index for w in sset.windows if w.seed in trained]
    if overlap:
        raise UsageError(f"windows {overlap} of seed {seed} are training windows of the critics' experiment; "
                         "choose another --seed")
    return [(f"window {w.index} ({w.kind})", s) for w, s in zip(sset.windows, sset.scenarios)]


def training_seeds(meta: dict) -> set[int]:
    """The recording seeds of the training windows of the experiment in `meta` (the shipped experiment.json)."""
    if meta.get("highd"):
        return set()
    windows = plan_windows(int(meta["scenarios"]), int(meta["seed"]), held_out=float(meta.get("held_out", HELD_OUT)))
    return {w.seed for w in windows if not w.held_out}


def truck_family(zones: Sequence[float] = TRUCK_ZONES) -> list[tuple[str, TrainingScenario]]:
    """The truck-and-sign scenario with the no-overtaking zone at each distance [m] ahead of the ego."""
    return [(f"truck_and_sign {z:g} m", truck_and_sign(zone_ahead=float(z))) for z in zones]


# --------------------------------------------------------------------------- the AUC


def tied_counts(scores: np.ndarray, labels: np.ndarray, groups: np.ndarray | None = None,
                num_groups: int | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Positives and negatives of each group at each distinct score, scores ascending: (P, N), (E, G) each.

    scores, labels: (n,); groups: (n,) ints in 0..E-1 (the episode of each instant; default all 0).
    """
    scores, labels = np.asarray(scores, float), np.asarray(labels, bool)
    if not np.isfinite(scores).all():
        raise ValueError("scores must be finite")
    groups = np.zeros(len(scores), np.int64) if groups is None else np.asarray(groups, np.int64)
    E = int(num_groups if num_groups is not None else (groups.max() + 1 if len(groups) else 1))
    _, level = np.unique(scores, return_inverse=True)  # (n,) rank of each distinct score
    G = int(level.max()) + 1 if len(level) else 0
    P, N = np.zeros((E, G)), np.zeros((E, G))
    np.add.at(P, (groups[labels], level[labels]), 1.0)
    np.add.at(N, (groups[~labels], level[~labels]), 1.0)
    return P, N


def auc_from_counts(P: np.ndarray, N: np.ndarray) -> np.ndarray:
    """The Mann–Whitney AUC from weights of positives and negatives at each distinct score, ascending.

    P, N: (..., G). A positive beats the negatives below its score and ties half of those at it:
    AUC = Σ_g P_g (Σ_{g' < g} N_g' + N_g / 2) / (ΣP ΣN). NaN where there are no positives or no negatives.
    """
    below = np.cumsum(N, axis=-1) - N  # (..., G) negatives strictly below each score
    wins = (P * (below + 0.5 * N)).sum(axis=-1)
    pairs = P.sum(axis=-1) * N.sum(axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(pairs > 0, wins / np.where(pairs > 0, pairs, 1.0), np.nan)


def within_episode_auc(P: np.ndarray, N: np.ndarray) -> float:
    """The AUC over the pairs of a positive and a negative of the same episode only, from (E, G) counts.

    The pooled AUC also compares instants of different episodes, so a score that only tells risky
    episodes from quiet ones scores well; this one asks whether it tells when, within an episode.
    """
    below = np.cumsum(N, axis=-1) - N
    wins, pairs = (P * (below + 0.5 * N)).sum(), (P.sum(axis=-1) * N.sum(axis=-1)).sum()
    return float(wins / pairs) if pairs > 0 else math.nan


def auc(scores: np.ndarray, labels: np.ndarray) -> float:
    """ROC AUC of `scores` (n,) for the event `labels` (n,): P(score of a positive > of a negative), ties ½."""
    return float(auc_from_counts(*tied_counts(scores, labels)).reshape(-1)[0])


def interval(values: np.ndarray, confidence: float = CONFIDENCE) -> tuple[float, float]:
    """Percentile interval of the defined (non-NaN) values; (nan, nan) when none is."""
    v = np.asarray(values, float)
    v = v[np.isfinite(v)]
    if not len(v):
        return math.nan, math.nan
    a = (1.0 - confidence) / 2.0
    lo, hi = np.quantile(v, [a, 1.0 - a])
    return float(lo), float(hi)


def paired_auc(scores: dict[str, np.ndarray], labels: np.ndarray, groups: np.ndarray, num_groups: int,
               rng: np.random.Generator, resamples: int = RESAMPLES, chunk: int = 250) -> dict:
    """Each score's AUC with its episode-bootstrap interval, and the paired difference of the first two.

    scores: name → (n,), the same instants for all; groups: (n,) episode of each instant. Every
    resample draws num_groups episodes with replacement (multinomial counts), the same for every
    score; a resample with no positive or no negative left is undefined and left out (counted).
    """
    counts = rng.multinomial(num_groups, np.full(num_groups, 1.0 / num_groups), size=resamples)  # (R, E)
    counts = counts.astype(float)
    tied = {name: tied_counts(s, labels, groups, num_groups) for name, s in scores.items()}
    blocks = np.array_split(counts, max(resamples // chunk, 1))  # (R', E) each, to bound the (R', G) products
    boot = {name: np.concatenate([auc_from_counts(c @ P, c @ N) for c in blocks])
            for name, (P, N) in tied.items()}  # name → (R,)
    out = {name: {"auc": float(auc_from_counts(P.sum(0), N.sum(0))), "ci": interval(boot[name]),
                  "within_episode": within_episode_auc(P, N)} for name, (P, N) in tied.items()}
    names = list(scores)
    if len(names) >= 2:
        a, b = names[:2]
        out["difference"] = {"of": f"{a} - {b}", "value": out[a]["auc"] - out[b]["auc"],
                             "ci": interval(boot[a] - boot[b])}
    out["undefined_resamples"] = int(np.isnan(next(iter(boot.values()))).sum()) if boot else 0
    return out


# --------------------------------------------------------------------------- the measurement


@dataclass(frozen=True)
class ForesightConfig:
    """What the measurement depends on; the seed fixes the windows and the bootstrap."""

    episodes: int = 40  # held-out windows
    seed: int = 0  # of the scenario set the windows come from, and of the bootstrap
    horizon: float = 2.0  # [s] the baseline's planning horizon H
    window: float = WINDOW  # [s] the event window after the horizon
    truck_zones: tuple[float, ...] = TRUCK_ZONES  # [m] the truck-and-sign family; () for none
    resamples: int = RESAMPLES
    level: int = 1  # the planner's sampling level


@dataclass
class Foresight:
    """Every episode's kept instants and the AUCs, per rule, over all episodes and per family."""

    config: ForesightConfig
    episodes: list[Steps]
    results: dict[str, dict[str, dict]] = field(default_factory=dict)  # family → rule → numbers

    def to_json(self) -> dict:
        return {"config": {**self.config.__dict__, "truck_zones": list(self.config.truck_zones)},
                "targets": TARGETS, "results": self.results, "episodes": [e.to_json() for e in self.episodes]}


def measure_rules(episodes: Sequence[Steps], rng: np.random.Generator, resamples: int = RESAMPLES) -> dict[str, dict]:
    """Per rule: positives, negatives, the critic's and the baseline's AUC, their paired difference,
    and the critic's AUC where the baseline's cost is 0 (where the baseline sees nothing).

    A third score, `clock` (the instant's time since the episode's start), knows nothing of the
    traffic: it is the reference for a value that merely falls as an episode goes on.
    """
    used = [e for e in episodes if len(e.instants)]
    groups = np.concatenate([np.full(len(e.instants), k) for k, e in enumerate(used)]) if used else np.zeros(0, int)
    out = {}
    for r in RULES:  # a loop over the three rules
        cat = lambda f: np.concatenate([f(e) for e in used]) if used else np.zeros(0)  # noqa: E731
        label = cat(lambda e: e.label[r]).astype(bool)
        scores = {"critic": -cat(lambda e: e.value[r]), "baseline": cat(lambda e: e.cost[r]),
                  "clock": cat(lambda e: e.instants.astype(float))}
        entry = {"positives": int(label.sum()), "negatives": int((~label).sum()), "episodes": len(used),
                 "positive_episodes": int(sum(e.label[r].any() for e in used))}
        if len(label):
            entry.update(paired_auc(scores, label, groups, len(used), rng, resamples))
            blind = scores["baseline"] == 0
            entry["critic_where_baseline_zero"] = {"instants": int(blind.sum()), "positives": int(label[blind].sum()),
                                                   "auc": auc(scores["critic"][blind], label[blind]) if blind.any()
                                                   else math.nan}
        if r in TARGETS:
            a = entry.get("critic", {}).get("auc", math.nan)
            entry["target"] = {"critic_auc_at_least": TARGETS[r], "met": bool(a >= TARGETS[r])}
        out[r] = entry
    return out


def run(config: ForesightConfig, critics: dict, trained: set[int] = frozenset(),
        log: Callable[[str], None] = print) -> Foresight:
    """Drive the baseline on every episode, collect the instants, and measure the AUCs.

    critics: rule → critic network. trained: see `held_out_windows`.
    """
    planner = baseline(replace(PlannerConfig(level=config.level), horizon=config.horizon))
    log(f"episodes: {config.episodes} held-out windows (seed {config.seed}) and {len(config.truck_zones)} "
        f"truck-and-sign scenarios, baseline with a {config.horizon:g} s horizon")
    scenarios = [(name, "held_out", s) for name, s in held_out_windows(config.episodes, config.seed, trained)]
    scenarios += [(name, "truck_and_sign", s) for name, s in truck_family(config.truck_zones)]
    episodes = []
    for name, family, s in scenarios:  # a loop over episodes
        e = drive(planner, s, critics, name, family, config.window)
        episodes.append(e)
        pos = " ".join(f"{r} {int(e.label[r].sum()):>2}" for r in RULES)
        log(f"  {name:<28} {e.termination:<16} {len(e.instants):>3} of {e.planned:>3} instants kept, "
            f"positives: {pos} ({e.wall_s:.1f} s)")
    rng = np.random.default_rng([config.seed, 13])
    # The families apart: pooled, the truck-and-sign episodes (one road, one truck, no other traffic)
    # would add hundreds of easy R_G1 and R_I2 negatives whose values sit apart from those in traffic.
    parts = {f: [e for e in episodes if e.family == f] for f in ("held_out", "truck_and_sign")}
    results = {part: measure_rules(eps, rng, config.resamples) for part, eps in parts.items() if eps}
    return Foresight(config, episodes, results)


# --------------------------------------------------------------------------- the table


def _cell(a: float, ci, sign: str = "") -> str:
    """An AUC (or a difference, sign "+") with its interval, or a dash when undefined."""
    if not math.isfinite(a):
        return "—"
    return f"{a:{sign}.3f} [{ci[0]:{sign}.3f}, {ci[1]:{sign}.3f}]"


def table(results: dict[str, dict]) -> str:
    """One line per rule: positives/negatives, AUC critic [CI], AUC baseline [CI], difference [CI],
    and the critic's AUC where the baseline's cost is 0 (positives/instants there)."""
    lines = [f"{'rule':<6}{'pos/neg':>11}  {'AUC critic [95 % CI]':<24}{'AUC baseline [95 % CI]':<24}"
             f"{'critic - baseline [95 % CI]':<27}{'critic where cost 0':>20}"]
    nan = {"auc": math.nan, "value": math.nan, "ci": (math.nan, math.nan)}
    for rule, e in results.items():  # a loop over the three rules
        c, b, d = e.get("critic", nan), e.get("baseline", nan), e.get("difference", nan)
        blind = e.get("critic_where_baseline_zero", {"auc": math.nan})
        zero = (f"{blind['auc']:.3f} ({blind['positives']}/{blind['instants']})" if math.isfinite(blind["auc"])
                else "—")
        lines.append(f"{rule:<6}{e['positives']:>5}/{e['negatives']:<5}  {_cell(c['auc'], c['ci']):<24}"
                     f"{_cell(b['auc'], b['ci']):<24}{_cell(d['value'], d['ci'], '+'):<27}{zero:>20}")
    return "\n".join(lines)


def within_table(results: dict[str, dict]) -> str:
    """One line per rule: the AUC over pairs within one episode of the critic, the baseline and the clock."""
    lines = [f"{'rule':<6}{'critic':>8}{'baseline':>10}{'clock':>8}"]
    get = lambda e, k: e.get(k, {}).get("within_episode", math.nan)  # noqa: E731
    for rule, e in results.items():  # a loop over the three rules
        lines.append(f"{rule:<6}" + "".join(f"{get(e, k):>{w}.3f}" if math.isfinite(get(e, k)) else f"{'—':>{w}}"
                                            for k, w in (("critic", 8), ("baseline", 10), ("clock", 8))))
    return "\n".join(lines)
