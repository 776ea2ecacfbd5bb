"""What the held-out episodes say: every planner's counts, the paired comparison of the learned
planner with the rule-book baseline over the seeds, the episodes that need foresight, the targets.

Inputs are the episodes as JSON (`stlkit.learning.evaluation.Episode.to_json` plus the case's name
and kind), in the held-out cases' order for every planner, so episode i of any two planners is a
pair. The learned planner has one list per training seed; the baselines do not depend on the
seed, so their list pairs with each seed's.

- **Shares** are k of n episodes with Wilson 95 % intervals (`stlkit.learning.stats.wilson`).
- **Paired tests**: per rule the exact McNemar test of the discordant episodes (learned broke and the
  reference kept, b; the other way round, c), per seed and pooled over the seeds (the b's and c's
  summed); the difference of shares with a bootstrap interval that resamples episodes within seeds.
- **Foresight-required** episodes (per rule): those the oracle (the rule-book planner with an 8 s
  horizon) keeps and the rule-book baseline with 3 s breaks.
- **Non-inferiority** with a margin of 2 percentage points: the upper end of the 95 % interval of
  learned − reference is at most +0.02.
"""

from __future__ import annotations

import math
from typing import Sequence

import numpy as np

from stlkit.learning.evaluation import RULES
from stlkit.learning.foresight import TARGETS as AUC_TARGETS  # the critics' ROC AUC, at least this, per rule
from stlkit.learning.stats import mcnemar, paired_difference, wilson

REFERENCE = "rulebook"
ORACLE = "oracle"
MARGIN = 0.02  # non-inferiority margin, a share
ALPHA = 0.05
FORESIGHT_KEPT = 0.6  # share of foresight-required R_I6 episodes the learned planner must keep
BUDGET_S = 90 * 60.0  # [s] training and evaluation of all seeds


def broken(episodes: Sequence[dict], rule: str) -> np.ndarray:
    """(n,) bool: the episode breaks the rule (its minimum robustness is negative)."""
    return np.array([e["robustness"][rule] < 0 for e in episodes], bool)


def at_fault(episodes: Sequence[dict]) -> np.ndarray:
    """(n,) bool: the episode ended in a collision the ego caused."""
    return np.array([bool(e["collision"] and e["ego_at_fault"]) for e in episodes], bool)


def goal(episodes: Sequence[dict]) -> np.ndarray:
    return np.array([bool(e["goal_reached"]) for e in episodes], bool)


def goal_kept(episodes: Sequence[dict]) -> np.ndarray:
    """(n,) bool: the goal reached with every rule kept and no collision the ego caused.

    Why: a goal bought with a violation counts as a goal in `goal`, so a planner that breaks a
    rule to get through (passing a crawling car on the right, say) reaches more goals than one
    that waits; this outcome counts only the goals a rule-abiding driver reaches.
    """
    clean = ~np.logical_or.reduce([broken(episodes, r) for r in RULES]) & ~at_fault(episodes)
    return goal(episodes) & clean


OUTCOMES = {**{r: (lambda eps, r=r: broken(eps, r)) for r in RULES}, "ego_at_fault": at_fault, "goal": goal,
            "goal_kept": goal_kept}


def share(k: int, n: int) -> dict:
    lo, hi = wilson(k, n)
    return {"k": int(k), "n": int(n), "share": k / n if n else math.nan, "wilson": [lo, hi]}


def counts(episodes: Sequence[dict]) -> dict:
    """One planner's shares of every outcome, and its collisions that were not the ego's fault."""
    n = len(episodes)
    out = {name: share(int(f(episodes).sum()), n) for name, f in OUTCOMES.items()}
    out["other_collisions"] = share(sum(bool(e["collision"] and not e["ego_at_fault"]) for e in episodes), n)
    return out


def paired(learned: dict[str, Sequence[dict]], reference: Sequence[dict], outcome: str,
           rng: np.random.Generator) -> dict:
    """Learned (one list per seed) against the reference on one outcome: per seed and pooled."""
    f = OUTCOMES[outcome]
    ref = f(reference)
    per_seed, a_all, r_all, strata = {}, [], [], []
    for s, eps in learned.items():  # a loop over the seeds
        a = f(eps)
        b, c = int((a & ~ref).sum()), int((~a & ref).sum())
        per_seed[s] = {"learned": int(a.sum()), "reference": int(ref.sum()), "n": len(a), "b": b, "c": c,
                       "mcnemar_p": mcnemar(b, c)}
        a_all.append(a)
        r_all.append(ref)
        strata.append(np.full(len(a), len(strata)))
    a, r = np.concatenate(a_all), np.concatenate(r_all)
    b, c = int((a & ~r).sum()), int((~a & r).sum())
    diff = paired_difference(a.astype(float), r.astype(float), np.concatenate(strata), rng)
    seeds = np.array([v["learned"] for v in per_seed.values()], float)
    return {"per_seed": per_seed,
            "pooled": {"learned": int(a.sum()), "reference": int(r.sum()), "n": len(a), "b": b, "c": c,
                       "mcnemar_p": mcnemar(b, c), "difference": diff["difference"], "difference_ci": diff["ci"]},
            "spread": {"mean": float(seeds.mean()), "sd": float(seeds.std(ddof=1)) if len(seeds) > 1 else 0.0,
                       "min": int(seeds.min()), "max": int(seeds.max())}}


def foresight_required(baselines: dict[str, Sequence[dict]], rule: str) -> np.ndarray:
    """(n,) bool: the oracle keeps the rule and the rule-book baseline breaks it."""
    return ~broken(baselines[ORACLE], rule) & broken(baselines[REFERENCE], rule)


def summarise(baselines: dict[str, list[dict]], runs: dict, held) -> dict:
    """Every number of the comparison; `runs`: seed → the seed's result (with its learned episodes)."""
    rng = np.random.default_rng(2024)
    learned = {str(s): r["episodes"] for s, r in runs.items()}
    kinds = sorted({c.kind for c in held})
    kind_of = np.array([c.kind for c in held])
    planners = {n: counts(eps) for n, eps in baselines.items()}
    for s, eps in learned.items():  # a loop over the seeds
        planners[f"learned, seed {s}"] = counts(eps)
    pooled_learned = [e for eps in learned.values() for e in eps]
    planners["learned, all seeds"] = counts(pooled_learned)

    comparison = {o: paired(learned, baselines[REFERENCE], o, rng) for o in OUTCOMES}
    others = {n: {r: paired(learned, baselines[n], r, rng) for r in RULES}
              for n in baselines if n not in (REFERENCE, ORACLE)}

    required = {}
    for r in RULES:  # a loop over the rules
        need = foresight_required(baselines, r)
        kept = {s: int((~broken(eps, r))[need].sum()) for s, eps in learned.items()}
        total = int(need.sum())
        required[r] = {"episodes": total, "cases": [c.name for c, x in zip(held, need) if x],
                       "kinds": {k: int((need & (kind_of == k)).sum()) for k in kinds if (need & (kind_of == k)).any()},
                       "learned_kept_per_seed": kept,
                       "learned_kept": share(sum(kept.values()), total * len(learned)),
                       "oracle_kept_all": share(int((~broken(baselines[ORACLE], r)).sum()), len(held))}

    by_kind = {}
    for k in kinds:  # a loop over the kinds of case
        mask = kind_of == k
        row = {n: {r: int(broken(eps, r)[mask].sum()) for r in RULES} | {"ego_at_fault": int(at_fault(eps)[mask].sum())}
               for n, eps in baselines.items()}
        row["learned (mean of seeds)"] = {o: float(np.mean([OUTCOMES[o](eps)[mask].sum() for eps in learned.values()]))
                                          for o in (*RULES, "ego_at_fault")}
        by_kind[k] = {"episodes": int(mask.sum()), "planners": row}

    foresight = {}
    for part in ("windows", "families"):
        for r in RULES:
            values = [runs[s]["foresight"].get(part, {}).get(r, {}) for s in runs]
            crit = [v.get("critic", {}).get("auc", math.nan) for v in values]
            base = [v.get("baseline", {}).get("auc", math.nan) for v in values]
            foresight.setdefault(part, {})[r] = {
                "critic_auc_per_seed": crit, "baseline_auc_per_seed": base,
                "critic_auc_mean": _nanmean(crit), "baseline_auc_mean": _nanmean(base),
                "positives": [v.get("positives") for v in values], "negatives": [v.get("negatives") for v in values],
                "critic_ci_per_seed": [v.get("critic", {}).get("ci") for v in values],
                "difference_ci_per_seed": [v.get("difference", {}).get("ci") for v in values]}

    truck = {str(s): {n: {"R_I6": e["robustness"]["R_I6"], "kept": e["robustness"]["R_I6"] >= 0,
                          "termination": e["termination"], "ego_at_fault": bool(e["collision"] and e["ego_at_fault"])}
                      for n, e in r["truck_and_sign"].items()} for s, r in runs.items()}
    wall = {str(s): r["wall_s"] for s, r in runs.items()}
    return {"episodes": len(held), "seeds": list(learned), "weights": {str(s): r["weight"] for s, r in runs.items()},
            "planners": planners, "comparison": comparison, "against_other_baselines": others,
            "foresight_required": required, "by_kind": by_kind, "foresight": foresight, "truck_and_sign": truck,
            "wall_s": wall}


def _nanmean(v) -> float:
    v = [x for x in v if x is not None and not (isinstance(x, float) and math.isnan(x))]
    return float(np.mean(v)) if v else math.nan


def targets(summary: dict, total_s: float | None = None, at_least: bool = False, jobs: int = 1) -> list[dict]:
    """Each target of the issue the experiment answers: met or not, with its numbers.

    total_s [s]: the wall time of training and evaluation; `at_least`: it is a lower bound (a
    resumed run: its stages' own times spread over `jobs` processes, plus the episodes)."""
    out = []
    need = summary["foresight_required"]["R_I6"]
    kept = need["learned_kept"]
    out.append({"target": f"foresight-required R_I6 episodes: learned keeps R_I6 in >= {FORESIGHT_KEPT:.0%}",
                "met": bool(need["episodes"] and kept["share"] >= FORESIGHT_KEPT),
                "detail": f"{kept['k']} of {kept['n']} ({need['episodes']} episodes x {len(summary['seeds'])} seeds)"
                          + (f", {_pct(kept['share'])} {_pct_ci(kept['wilson'])}" if need["episodes"] else "")})
    i6 = summary["comparison"]["R_I6"]
    p = i6["pooled"]
    out.append({"target": "R_I6: learned breaks it less often than the rule-book baseline, McNemar p < 0.05 pooled",
                "met": bool(p["learned"] < p["reference"] and p["mcnemar_p"] < ALPHA),
                "detail": f"{p['learned']} vs {p['reference']} of {p['n']}; discordant {p['b']} / {p['c']}, "
                          f"p = {p['mcnemar_p']:.3g}"})
    worse = [s for s, v in i6["per_seed"].items() if v["learned"] > v["reference"]]
    out.append({"target": "R_I6: in every seed learned breaks it no more often than the rule-book baseline",
                "met": not worse, "detail": "; ".join(f"seed {s}: {v['learned']} vs {v['reference']}"
                                                      for s, v in i6["per_seed"].items())})
    for outcome, label in (("R_G1", "R_G1 violations"), ("ego_at_fault", "ego-at-fault collisions")):
        q = summary["comparison"][outcome]["pooled"]
        hi = q["difference_ci"][1]
        out.append({"target": f"no more {label} than the rule-book baseline (margin {MARGIN:.0%})",
                    "met": bool(hi is not None and hi <= MARGIN),
                    "detail": f"{q['learned']} vs {q['reference']} of {q['n']}; difference {_pp(q['difference'])} "
                              f"[{_pp(q['difference_ci'][0])}, {_pp(hi)}]"})
    g = summary["comparison"]["goal"]["pooled"]
    out.append({"target": "the goal reached at least as often as by the rule-book baseline",
                "met": bool(g["learned"] >= g["reference"]), "detail": f"{g['learned']} vs {g['reference']} of {g['n']}"})
    truck = summary["truck_and_sign"]
    ok = [s for s, t in truck.items() if t["learned (2 s)"]["kept"]]
    out.append({"target": "truck-and-sign: learned keeps R_I6 with the 2 s horizon at the chosen weight",
                "met": len(ok) == len(truck), "detail": f"kept in {len(ok)} of {len(truck)} seeds"})
    for r, need_auc in AUC_TARGETS.items():
        f = summary["foresight"]["windows"][r]
        a = f["critic_auc_mean"]
        out.append({"target": f"{r} foresight: the critic's ROC AUC >= {need_auc} on the held-out windows",
                    "met": bool(a is not None and a >= need_auc),
                    "detail": f"mean over seeds {_num(a)} (seeds: {', '.join(_num(x) for x in f['critic_auc_per_seed'])}); "
                              f"the baseline's rule cost {_num(f['baseline_auc_mean'])}"})
    if total_s is not None:
        detail = f"{total_s / 60:.1f} min"
        if at_least:
            detail = (f"at least {detail}: the run was resumed, so this is its stages' own times and its "
                      f"critics' training times over {jobs} process(es), plus building the episodes")
        out.append({"target": "training and evaluation of all seeds <= 90 min",  # a lower bound shows no more than that
                    "met": bool(total_s <= BUDGET_S and not at_least), "detail": detail})
    return out


def _num(v) -> str:
    return "–" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3f}"


def _pct(v) -> str:
    return f"{100 * v:.0f} %"


def _pct_ci(pair) -> str:
    return f"[{100 * pair[0]:.0f}, {100 * pair[1]:.0f}] %"


def _pp(v) -> str:
    return "–" if v is None else f"{100 * v:+.1f} pp"
