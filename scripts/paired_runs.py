"""Compare the learned planners of two experiment folders on the same held-out episodes, paired.

For every seed both folders hold, each held-out episode of the first is paired with the same
episode of the second; pooled over the seeds, the script prints for each outcome how many episodes
of 360 × seeds have it in each run, in one run only, and the exact McNemar p. A rule counts as
broken where its seconds broken are above 0 (exact, whatever the rounding of the stored robustness).

    python scripts/paired_runs.py out/with_budget out/without_budget
    python scripts/paired_runs.py out/after out/before --planner rulebook   # a baseline instead

A baseline's held-out episodes are the same for every seed, so it is paired once.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stlkit.learning.evaluation import RULES
from stlkit.learning.stats import mcnemar

OUTCOMES = {**{r: (lambda e, r=r: e["violation_s"][r] > 0) for r in RULES},
            "goal reached": lambda e: e["goal_reached"], "ego-at-fault collision": lambda e: e["ego_at_fault"],
            "time limit": lambda e: e["termination"] == "time_limit", "off the road": lambda e: e["termination"] == "off_road"}


def episodes(folder: Path, seed: int) -> dict[str, dict]:
    """The learned planner's held-out episodes of one seed, by case name."""
    result = json.loads((folder / "seeds" / str(seed) / "result.json").read_text())
    return {e["case"]: e for e in result["episodes"]}


def baseline_episodes(folder: Path, name: str) -> dict[str, dict]:
    """A baseline's held-out episodes, from all its parts, by case name."""
    parts = sorted((folder / "baselines").glob(f"{name}_*of*.json"))
    if not parts:
        raise SystemExit(f"{folder}: no episodes of the baseline {name!r}")
    return {e["case"]: e for p in parts for e in json.loads(p.read_text())["episodes"]}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("first", type=Path, help="an experiment folder")
    parser.add_argument("second", type=Path, help="another, of the same episodes")
    parser.add_argument("--planner", default="learned",
                        help="learned (default: each seed's) or a baseline: baseline, rulebook, keep_right, oracle")
    args = parser.parse_args()
    pairs = []
    if args.planner == "learned":
        seeds = sorted({int(p.name) for p in (args.first / "seeds").iterdir() if (p / "result.json").exists()}
                       & {int(p.name) for p in (args.second / "seeds").iterdir() if (p / "result.json").exists()})
        for s in seeds:  # a loop over a handful of seeds
            a, b = episodes(args.first, s), episodes(args.second, s)
            pairs += [(a[c], b[c]) for c in sorted(a)]
        print(f"{len(pairs)} paired episodes, seeds {', '.join(map(str, seeds))}")
    else:
        a, b = baseline_episodes(args.first, args.planner), baseline_episodes(args.second, args.planner)
        pairs = [(a[c], b[c]) for c in sorted(a)]
        print(f"{len(pairs)} paired episodes of {args.planner}")
    print(f"{'outcome':<24} {'first':>6} {'second':>6} {'only 1st':>8} {'only 2nd':>8} {'McNemar p':>10}")
    for name, has in OUTCOMES.items():
        x = [(bool(has(a)), bool(has(b))) for a, b in pairs]
        only1, only2 = sum(p and not q for p, q in x), sum(q and not p for p, q in x)
        print(f"{name:<24} {sum(p for p, _ in x):>6} {sum(q for _, q in x):>6} {only1:>8} {only2:>8} "
              f"{mcnemar(only1, only2):>10.3g}")


if __name__ == "__main__":
    main()
