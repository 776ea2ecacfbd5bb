"""The time RuleMonitor adds to a highway-env step: 3 rules (R_G1, R_I2, R_I6), 20 other vehicles.

    python bench/bench_rule_monitor.py [--steps 300] [--vehicles 20] [--frequencies 1 5]

Drives highway-fast-v0 (ego + `--vehicles` others, a no-overtaking zone on the road) with the idle
action and times each `RuleMonitor.step` apart from the highway-env step it wraps: what is left
is the monitor's own work (reading the vehicles into arrays, the bounded history, the rules at the
newest sample, the rule-book reward and info). One row per policy frequency: at 1 Hz the history
holds 5 samples (R_G1 looks back 3 s plus one), at 5 Hz 17. Target: ≤ 2 ms per step.
"""

from __future__ import annotations

import argparse
import os
import platform
import time
import warnings

import gymnasium
import numpy as np


class _Timed(gymnasium.Wrapper):
    """Records how long the wrapped (inner) step took, so the monitor's share can be taken apart."""

    last = 0.0

    def step(self, action):
        t = time.perf_counter()
        out = self.env.step(action)
        self.last = time.perf_counter() - t
        return out


def run(steps: int, vehicles: int, frequency: int, seed: int = 0) -> dict[str, float]:
    import highway_env  # noqa: F401  registers the environments

    from stlkit.envs import RuleMonitor

    inner = _Timed(gymnasium.make("highway-fast-v0", config={"vehicles_count": vehicles, "duration": 10_000,
                                                             "policy_frequency": frequency,
                                                             "simulation_frequency": max(5, frequency)}))
    env = RuleMonitor(inner, rules=["R_G1", "R_I2", "R_I6"], reward="add", no_overtaking=(400.0, 900.0))
    env.reset(seed=seed)
    added, stepped = [], []
    n_vehicles = len(env.unwrapped.road.vehicles)
    for k in range(steps + 10):
        t = time.perf_counter()
        _, _, terminated, truncated, _ = env.step(1)
        total = time.perf_counter() - t
        if k >= 10:  # warmed up
            added.append(total - inner.last)
            stepped.append(inner.last)
        if terminated or truncated:
            seed += 1
            env.reset(seed=seed)
    a = np.array(added) * 1e3
    return {"hz": frequency, "vehicles": n_vehicles, "capacity": env.rules.capacity, "median": float(np.median(a)),
            "mean": float(a.mean()), "p90": float(np.percentile(a, 90)), "highway": float(np.median(stepped) * 1e3)}


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--steps", type=int, default=300)
    p.add_argument("--vehicles", type=int, default=20, help="other vehicles besides the ego")
    p.add_argument("--frequencies", type=int, nargs="+", default=[1, 5], help="policy frequencies [Hz]")
    args = p.parse_args()
    warnings.filterwarnings("ignore")
    print(f"# {platform.processor() or platform.machine()}, numpy {np.__version__}, "
          f"OMP_NUM_THREADS={os.environ.get('OMP_NUM_THREADS', 'unset')}, {args.steps} steps per row")
    print("| policy Hz | vehicles | history samples | monitor ms/step (median) | mean | p90 | highway-env step ms |")
    print("|---|---|---|---|---|---|---|")
    for hz in args.frequencies:
        r = run(args.steps, args.vehicles, hz)
        print(f"| {r['hz']} | {r['vehicles']} | {r['capacity']} | {r['median']:.2f} | {r['mean']:.2f} | "
              f"{r['p90']:.2f} | {r['highway']:.1f} |")


if __name__ == "__main__":
    main()
