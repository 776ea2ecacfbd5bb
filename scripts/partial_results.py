"""The finished seeds of an unfinished experiment against the baselines of an earlier run on the same episodes.

An experiment drives its baselines after its seeds. Until then, its finished seeds can be paired
with the rule-book baseline and the oracle of an earlier run of the same episodes (the same
--scenarios, --members, --truck-members and --seed), where the planner has not changed. Prints, per
seed: R_I6, R_G1 and R_I2 broken (learned vs rule-book, exact McNemar on the discordant pairs),
ego-at-fault collisions, goals reached, and the foresight-required episodes kept, over all held-out
episodes and without the cases named by --leave-out; then the same by kind of episode.

    python scripts/partial_results.py out/exp2 out/experiment --leave-out truck_and_sign:1-31:2
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from stlkit.learning.stats import mcnemar, wilson

RULES = ("R_I6", "R_G1", "R_I2")


def broken(e: dict, rule: str) -> bool:
    return e["robustness"][rule] < 0


def leave_out(spec: str | None) -> set[str]:
    """Case names from FAMILY:FIRST-LAST:STEP, e.g. truck_and_sign:1-31:2 (members 1, 3, ..., 31)."""
    if not spec:
        return set()
    family, span, step = spec.split(":")
    first, last = (int(v) for v in span.split("-"))
    return {f"{family} {i}" for i in range(first, last + 1, int(step))}


def compare(episodes: list[dict], base: dict, oracle: dict) -> str:
    parts = []
    for rule in RULES:
        learned_only = sum(broken(e, rule) and not broken(base[e["case"]], rule) for e in episodes)
        base_only = sum(broken(base[e["case"]], rule) and not broken(e, rule) for e in episodes)
        parts.append(f"{rule} {sum(broken(e, rule) for e in episodes)} vs "
                     f"{sum(broken(base[e['case']], rule) for e in episodes)} (discordant {learned_only} / "
                     f"{base_only}, p = {mcnemar(learned_only, base_only):.2g})")
    fault = lambda e: e["collision"] and e["ego_at_fault"]  # noqa: E731
    needed = [e for e in episodes if not broken(oracle[e["case"]], "R_I6") and broken(base[e["case"]], "R_I6")]
    kept = sum(not broken(e, "R_I6") for e in needed)
    lo, hi = wilson(kept, len(needed)) if needed else (float("nan"), float("nan"))
    return ("; ".join(parts) + f"; ego-at-fault collisions {sum(map(fault, episodes))} vs "
            f"{sum(fault(base[e['case']]) for e in episodes)}; goal {sum(e['goal_reached'] for e in episodes)} vs "
            f"{sum(base[e['case']]['goal_reached'] for e in episodes)}; foresight-required R_I6 kept {kept} of "
            f"{len(needed)} [{100 * lo:.0f}, {100 * hi:.0f}] %")


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("experiment", type=Path, help="the unfinished experiment's folder")
    p.add_argument("earlier", type=Path, help="the folder of an earlier, finished run of the same episodes")
    p.add_argument("--leave-out", help="FAMILY:FIRST-LAST:STEP, cases to report without as well")
    a = p.parse_args()
    earlier = json.loads((a.earlier / "results.json").read_text())
    base = {e["case"]: e for e in earlier["baselines"]["rulebook"]}
    oracle = {e["case"]: e for e in earlier["baselines"]["oracle"]}
    left = leave_out(a.leave_out)
    for f in sorted((a.experiment / "seeds").glob("*/result.json")):  # a loop over the finished seeds
        r = json.loads(f.read_text())
        episodes = r["episodes"]
        print(f"seed {r['seed']}: w = {r['weight']:g}")
        print(f"  all {len(episodes)}: {compare(episodes, base, oracle)}")
        if left:
            kept = [e for e in episodes if e["case"] not in left]
            print(f"  without {len(episodes) - len(kept)} left out: {compare(kept, base, oracle)}")
        for kind in sorted({e["kind"] for e in episodes}):
            same = [e for e in episodes if e["kind"] == kind]
            counts = ", ".join(f"{rule} {sum(broken(e, rule) for e in same)} vs "
                               f"{sum(broken(base[e['case']], rule) for e in same)}" for rule in RULES)
            print(f"    {kind} ({len(same)}): {counts}, goal {sum(e['goal_reached'] for e in same)} vs "
                  f"{sum(base[e['case']]['goal_reached'] for e in same)}")


if __name__ == "__main__":
    main()
