"""Milliseconds per planning cycle and candidates per second, by sampling level and traffic density.

A cycle is what the planner does at every replanning instant: sample the fan, check feasibility,
predict the nearby vehicles at constant velocity and check collisions, evaluate the standard cost
terms and select. Rule costs are not included. Scenes are random: a three-lane road, the ego at
25 m/s in the middle lane, M vehicles within 100 m of it in random lanes at 18–33 m/s.

    OMP_NUM_THREADS=1 python bench/bench_planner.py [--cycles N]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from stlkit.planner import collision, feasibility
from stlkit.planner.collision import Obstacles
from stlkit.planner.cost import select, standard_terms
from stlkit.planner.lattice import FrenetState, PlannerConfig, sample
from stlkit.traffic.world import Road

ROAD = Road((0.0, 3.75, 7.5, 11.25), 0.0, 5000.0)


def scenes(n: int, vehicles: int, seed: int = 0) -> list[tuple[FrenetState, np.ndarray]]:
    """n random (ego state, vehicle states (M, 6): x, y, vx, vy, length, width) pairs."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        ego = FrenetState(1000.0, 25.0, rng.uniform(-0.5, 0.5), ROAD.centres[1] + rng.uniform(-0.3, 0.3))
        gap = rng.uniform(15.0, 100.0, vehicles) * rng.choice([-1.0, 1.0], vehicles)  # [m] ahead or behind
        others = np.column_stack([ego.s + gap, rng.choice(ROAD.centres, vehicles), rng.uniform(18.0, 33.0, vehicles),
                                  np.zeros(vehicles), rng.uniform(4.0, 16.0, vehicles), rng.uniform(1.7, 2.5, vehicles)])
        out.append((ego, others))
    return out


def cycle(ego: FrenetState, others: np.ndarray, config: PlannerConfig, timings: dict[str, float]):
    """One replanning cycle; adds each stage's seconds to `timings`."""
    t0 = time.perf_counter()
    c = sample(ego, ROAD, config, desired_speed=30.0)
    t1 = time.perf_counter()
    feasible = feasibility.check(c, ROAD, config).feasible
    t2 = time.perf_counter()
    obstacles = Obstacles.constant_velocity(*others.T, config.times)
    colliding = collision.check(c, obstacles, config, margin=0.5).colliding
    t3 = time.perf_counter()
    selection = select(c, standard_terms(ROAD, desired_speed=30.0, goal=ego.s + 200.0), feasible, colliding, ROAD, config)
    t4 = time.perf_counter()
    for name, dt in (("sample", t1 - t0), ("feasibility", t2 - t1), ("collision", t3 - t2), ("cost+select", t4 - t3)):
        timings[name] = timings.get(name, 0.0) + dt
    return len(c), selection


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=200, help="cycles per configuration")
    args = parser.parse_args()
    print(f"{'level':>5} {'B':>6} {'M':>3} {'ms/cycle':>9} {'p90 ms':>7} {'cand/s':>10}  "
          f"{'sample':>6} {'feas':>6} {'coll':>6} {'cost':>6}  {'valid':>6} {'fallback':>8}")
    for level in (1, 2, 3):
        config = PlannerConfig(level=level)
        for vehicles in (10, 30):
            cases = scenes(args.cycles, vehicles, seed=level * 100 + vehicles)
            cycle(*cases[0], config, {})  # warm-up
            timings: dict[str, float] = {}
            per_cycle, valid, fallbacks = [], 0, 0
            for ego, others in cases:
                start = time.perf_counter()
                B, selection = cycle(ego, others, config, timings)
                per_cycle.append(time.perf_counter() - start)
                valid += int(selection.valid.sum())
                fallbacks += selection.fallback
            ms = 1e3 * np.median(per_cycle)
            stages = [1e3 * timings[k] / len(cases) for k in ("sample", "feasibility", "collision", "cost+select")]
            print(f"{level:>5} {B:>6} {vehicles:>3} {ms:>9.2f} {1e3 * np.percentile(per_cycle, 90):>7.2f} "
                  f"{B / np.median(per_cycle):>10.0f}  " + " ".join(f"{s:>6.2f}" for s in stages)
                  + f"  {valid / len(cases):>6.0f} {fallbacks:>8d}")
    print("times in ms (median per cycle; stage columns are means); valid = feasible and collision-free candidates")


if __name__ == "__main__":
    main()
