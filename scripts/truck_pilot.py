"""A pilot R_I6 critic: train it in some traffic, then drive the truck-and-sign grid with it at several weights.

The pilots of docs/learning.md (*Backing up the best continuation*): one critic of R_I6 (boolean
target, seed 1, trained by the rule-book planner with 3 s and the critic at w = 10, exploration
0.15), then the rule-book planner plus that critic on the eight truck-and-sign zones
(`stlkit.learning.foresight.TRUCK_ZONES`) and on truck-and-sign members 1, 3, ..., 31 of seed 0,
for each horizon and weight. Prints how many zones and members break R_I6.

    python scripts/truck_pilot.py --traffic trucks --backup best --out runs/pilot_c
    python scripts/truck_pilot.py --traffic trucks+windows --weights 100,300,1000 --out runs/pilot_e

--traffic: `trucks` (the even members 0, 2, ..., 88 of seed 0), `trucks+cutins` (those, and the
first 20 cut-in and 20 merge-behind members of seed 0) or `trucks+windows` (those, and 40
generated windows of seed 5 with their signs taken away).
"""

from __future__ import annotations

import argparse
from dataclasses import replace
from pathlib import Path

TRAFFIC = ("trucks", "trucks+cutins", "trucks+windows")


def traffic(kind: str) -> list:
    from stlkit.learning import experiment_set as sets
    from stlkit.learning.families import family

    trucks = [m.scenario for m in family("truck_and_sign", 90, 0)][::2]
    if kind == "trucks+cutins":
        return trucks + [m.scenario for name in ("cut_in", "merge_behind") for m in family(name, 20, 0)]
    if kind == "trucks+windows":
        windows = sets.generated(40, 5, held_out=0.0).scenarios
        return [replace(w.scenario, road=w.scenario.road.with_signs(())) for w in windows] + trucks
    return trucks


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--traffic", choices=TRAFFIC, default="trucks")
    p.add_argument("--backup", choices=("best", "policy"), default="best")
    p.add_argument("--steps", type=int, default=20000)
    p.add_argument("--weights", default="30,100,300", help="the critic's weights to drive with, comma-separated")
    p.add_argument("--horizons", default="3,2", help="[s] the planner's horizons, comma-separated")
    p.add_argument("--reduce", choices=("mean", "last"), default="mean",
                   help="the value of a candidate: the mean over its four points, or the last alone")
    p.add_argument("--out", type=Path, required=True, help="the critic's run folder (refused if it holds a run)")
    a = p.parse_args()

    import torch

    from stlkit.learning.agent import CriticCost, load_critic_cost
    from stlkit.learning.args import Args
    from stlkit.learning.evaluation import drive
    from stlkit.learning.families import family
    from stlkit.learning.foresight import truck_family
    from stlkit.learning.train import train
    from stlkit.planner.plan import rulebook_baseline

    torch.set_num_threads(1)
    train(Args(rule="R_I6", steps=a.steps, out=a.out, seed=1, target="boolean", rulebook=True, horizon=3.0,
               value_weight=10.0, explore=0.15, backup=a.backup), scenarios=traffic(a.traffic), progress=False)
    trained = load_critic_cost(a.out)
    points = (20,) if a.reduce == "last" else tuple(trained.points.tolist())
    cost = CriticCost(trained.critic, points=points, reduce=a.reduce, name="value_R_I6")
    grid = truck_family() + [(f"member {m.index}", m.scenario) for m in family("truck_and_sign", 32, 0)[1::2]]
    zones = len(grid) - 16
    for horizon in (float(h) for h in a.horizons.split(",")):  # a loop over the few planners
        for w in (float(v) for v in a.weights.split(",")):
            planner = rulebook_baseline(horizon, critics=[(cost, w)] if w else [])
            broken = [drive(planner, s, k, name).robustness["R_I6"] < 0 for k, (name, s) in enumerate(grid)]
            print(f"{horizon:g} s, w = {w:g}: zones broken {sum(broken[:zones])} of {zones}, members "
                  f"{sum(broken[zones:])} of {len(grid) - zones}", flush=True)


if __name__ == "__main__":
    main()
