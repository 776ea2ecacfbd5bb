"""Speed of training: environment steps per second, and the planning cycle with the critic as a cost.

Two measurements, torch and numpy on one thread:

1. A planning cycle with the critic cost, on the situations of real episodes in generated traffic
   (3 lanes, 20 vehicles/km/lane, slow trucks; level 1, 375 candidates): the critic cost of every
   candidate (375 × 4 points = 1 500 states, the worst case; target <= 20 ms), and the whole cycle
   of the baseline with and without the critic as a value cost (the planner values only its
   feasible, collision-free candidates).
2. Training: `stlkit.learning.train.train` for --steps environment steps (0.1 s each) on the same traffic,
   the planner driving with the critic as its cost; steps per second over the whole run, updates
   and checkpoints included.

    OMP_NUM_THREADS=1 python bench/bench_training.py [--cycles 100] [--steps 2048]
"""

from __future__ import annotations

import argparse
import csv
import tempfile
import time
from pathlib import Path

import numpy as np
import torch

from stlkit.learning.agent import CriticCost
from stlkit.learning.critic import Critic
from stlkit.learning.train import Args, train
from stlkit.planner.lattice import PlannerConfig, sample
from stlkit.planner.plan import baseline
from stlkit.planner.sim import EnvConfig, ReplayEnv
from stlkit.traffic.generator import GeneratorConfig, generate_recording


def situations(traffic, count: int, seed: int = 0) -> list:
    """The situations at `count` replanning instants of baseline episodes."""
    env = ReplayEnv(traffic, baseline(), EnvConfig())
    out, episode = [], seed
    while len(out) < count:
        env.reset(seed=episode)
        done = False
        while not done and len(out) < count:
            out.append(env.situation())
            _, _, terminated, truncated, _ = env.step(None)
            done = terminated or truncated
        episode += 1
    return out


def timed(f, items) -> np.ndarray:
    """Wall time [ms] of f(item) for each item, after one warm-up call."""
    f(items[0])
    ts = []
    for item in items:
        t0 = time.perf_counter()
        f(item)
        ts.append(time.perf_counter() - t0)
    return 1e3 * np.array(ts)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=100, help="planning cycles to time (default 100)")
    ap.add_argument("--steps", type=int, default=2048, help="environment steps to train (default 2048)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    traffic = generate_recording(GeneratorConfig(duration=300.0, seed=1, density=20.0, slow_trucks=0.5))
    config = PlannerConfig(level=1)
    critic = Critic(value_scale=100.0).eval()
    cost = CriticCost(critic)
    sits = situations(traffic, args.cycles)
    fans = [(sample(s.state, s.road, config, desired_speed=30.0), s) for s in sits]
    others = np.mean([s.others.x.shape[0] for s in sits])
    print(f"{len(sits)} situations of baseline episodes, level 1, {len(fans[0][0])} candidates, "
          f"{others:.0f} vehicles in the window on average, torch {torch.__version__}, 1 thread")

    plain, learned = baseline(config), baseline(config, critics=[(cost, 0.1)])
    rows = [("critic cost, all candidates x 4 points", timed(lambda f: cost(*f), fans)),
            ("cycle: baseline", timed(plain.plan, sits)),
            ("cycle: baseline + critic cost", timed(learned.plan, sits))]
    for name, ms in rows:
        print(f"  {name:<40} median {np.median(ms):6.2f} ms   p90 {np.percentile(ms, 90):6.2f} ms")
    valued = np.mean([learned.plan(s).selection.valid.sum() for s in sits])
    print(f"  the planner values its valid candidates only: {valued:.0f} per cycle on average")
    med = np.median(rows[0][1])
    print(f"  critic cost of all candidates: {med:.1f} ms (target <= 20 ms): {'met' if med <= 20 else 'NOT met'}")

    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        run = train(Args(rule="R_I6", steps=args.steps, out=Path(tmp) / "run"), traffic, progress=False)
        wall = time.perf_counter() - t0
        with (run / "metrics.csv").open() as f:
            rows = list(csv.DictReader(f))
    steps = int(rows[-1]["step"])
    rates = [float(r["steps_per_second"]) for r in rows]
    print(f"training R_I6: {steps} environment steps in {wall:.1f} s = {steps / wall:.0f} steps/s "
          f"(per update: median {np.median(rates):.0f}, min {min(rates):.0f}); "
          f"20 000 steps would take {20000 / (steps / wall) / 60:.1f} min")


if __name__ == "__main__":
    main()
