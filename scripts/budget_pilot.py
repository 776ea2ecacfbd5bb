"""Drive one seed's learned planner with several value budgets on training members of the families.

The members are the first training members (even indices, never held out) of the truck-and-sign,
cut-in, merging, hard-braking and free-left-lane families of the experiment's episode seed 0. For
each budget the script prints how many episodes break each rule, reach the goal, stop at the time
limit and end in an ego-at-fault collision; `rulebook` adds the rule-book baseline (3 s, no critic).

    python scripts/budget_pilot.py out/experiment --seed 0 --weight 1000 --budgets none,100,200,300,1000 --rulebook
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

from stlkit.learning import experiment as X
from stlkit.learning.evaluation import RULES, drive
from stlkit.learning.families import family

#: Training members driven per family: the truck-and-sign family is the one about R_I6.
MEMBERS = {"truck_and_sign": 14, "cut_in": 4, "merge_behind": 4, "hard_braking": 3, "slow_left_free": 3}
SIZES = X.ExperimentConfig(out=Path("."))  # the experiment's family sizes, by which members are drawn


def members(episode_seed: int = 0) -> list:
    """The first training members of each family of MEMBERS, as the experiment draws them."""
    out = []
    for name, count in MEMBERS.items():  # a loop over five families
        size = SIZES.truck_members if name == "truck_and_sign" else SIZES.members
        out += [m for m in family(name, size, episode_seed) if m.index % 2 == 0][:count]
    return out


def line(label: str, episodes: list, chosen: list) -> str:
    broken = ", ".join(f"{r} {sum(e.robustness[r] < 0 for e in episodes)}" for r in RULES)
    trucks = sum(e.robustness["R_I6"] < 0 for e, m in zip(episodes, chosen) if m.family == "truck_and_sign")
    return (f"{label:>12}: broken {broken} (truck-and-sign R_I6 {trucks}); goal {sum(e.goal_reached for e in episodes)}"
            f"/{len(episodes)}; time limit {sum(e.termination == 'time_limit' for e in episodes)}; "
            f"ego at fault {sum(e.ego_at_fault for e in episodes)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("experiment", type=Path, help="an experiment folder with the seed's trained critics")
    parser.add_argument("--seed", type=int, required=True, help="training seed whose critics drive")
    parser.add_argument("--weight", type=float, required=True, help="the critics' weight w")
    parser.add_argument("--budgets", default="none,300", help="comma-separated budgets; none: unbounded")
    parser.add_argument("--rulebook", action="store_true", help="also drive the rule-book baseline")
    args = parser.parse_args()
    chosen = members()
    folders = {rule: args.experiment / "seeds" / str(args.seed) / "critics" / rule for rule in X.PHASES}
    critics = X.load_critics(folders)
    for budget in args.budgets.split(","):  # a loop over a handful of budgets
        b = None if budget == "none" else float(budget)
        planner = replace(X.planner("learned", critics, args.weight), value_budget=b)
        print(line(budget, [drive(planner, m.scenario, i, "learned") for i, m in enumerate(chosen)], chosen),
              flush=True)
    if args.rulebook:
        planner = X.planner("rulebook")
        print(line("rulebook", [drive(planner, m.scenario, i, "rulebook") for i, m in enumerate(chosen)], chosen))


if __name__ == "__main__":
    main()
