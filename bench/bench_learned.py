"""Speed of the experiment's learned planner: held-out family episodes driven with the shipped critics.

The learned planner is the rule-book planner (3 s horizon) with the three shipped critics as costs
−w·V within the value budget, as `stlkit experiment` drives it for the weight's choice and the
held-out episodes, which are most of the experiment's time. The script drives the first
--members held-out (odd) members of every family, prints seconds per episode and milliseconds
per planning cycle, and how much of a cycle the critics take (their calls timed in place).

    OMP_NUM_THREADS=1 python bench/bench_learned.py [--members 4]
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
import torch

from stlkit.learning import experiment as ex
from stlkit.learning.families import FAMILIES, family


class Timed:
    """A critic cost that adds the seconds of its calls to a shared clock."""

    def __init__(self, cost, clock: list[float]) -> None:
        self.cost, self.clock, self.name = cost, clock, cost.name

    def __call__(self, c, situation):
        start = time.perf_counter()
        out = self.cost(c, situation)
        self.clock[0] += time.perf_counter() - start
        return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--members", type=int, default=4, help="held-out members of each family")
    args = parser.parse_args()
    torch.set_num_threads(1)
    meta = json.loads((ex.SHIPPED / "experiment.json").read_text())
    clock = [0.0]
    critics = {r: Timed(c, clock) for r, c in ex.load_critics({r: ex.SHIPPED / r for r in ex.PHASES}).items()}
    planner = ex.planner("learned", critics, float(meta["critic_weight"]))
    cases = []
    for name in FAMILIES:  # a loop over the families
        count = ex.ExperimentConfig.truck_members if name == "truck_and_sign" else ex.ExperimentConfig.members
        members = [m for m in family(name, count, int(meta["seed"])) if m.index % 2 == 1][: args.members]
        cases += [ex.Case(f"{m.family} {m.index}", m.family, True, m.scenario, True, m.params) for m in members]
    ex.drive_cases("learned", cases[:1], critics, float(meta["critic_weight"]))  # warm-up
    clock[0] = 0.0
    start = time.perf_counter()
    episodes = ex.drive_cases("learned", cases, critics, float(meta["critic_weight"]))
    wall = time.perf_counter() - start
    cycles = sum(round(e["duration"] / planner.config.replan_interval) for e in episodes)
    print(f"{len(episodes)} episodes, {cycles} planning cycles: {wall:.1f} s ({wall / len(episodes):.2f} s per episode, "
          f"{1e3 * wall / cycles:.1f} ms per cycle with the monitor's verdicts); critics {1e3 * clock[0] / cycles:.1f} ms "
          f"per cycle ({100 * clock[0] / wall:.0f} %)")
    print("goals", int(np.sum([e["goal_reached"] for e in episodes])), "of", len(episodes))


if __name__ == "__main__":
    main()
