"""Milliseconds per planning cycle of the baseline, with all three rule costs, by level and traffic.

A cycle is `Planner.plan` of the baseline: sample the fan, check feasibility and collisions (0.5 m
margin) against the others' future, the standard cost terms, and the rule cost of R_G1, R_I2 and
R_I6 on the ego's last 3 s joined to each candidate. The scenes are those of bench_planner.py (a
three-lane road, the ego at 25 m/s in the middle lane, M vehicles within 100 m at 18–33 m/s, all
at constant velocity, their past too), with a no-overtaking sign 80 m ahead of the ego, so that its
zone begins inside the horizon and the cheapest candidates break R_I6 (`--no-sign` leaves it out).

Two timings per row: the planner as it runs (the rule cost evaluated best first, only on the
candidates that can still win), and the rule cost evaluated eagerly on every valid candidate, the
worst case of the first.

A third timing, "joined", is the planner as it ran before the rules kept one state of the executed
history per cycle: every chunk of candidates evaluated the rules over the history joined to it.

    OMP_NUM_THREADS=1 python bench/bench_cycle.py [--cycles N] [--horizon 3] [--vehicles 10 30 60]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

import numpy as np
from bench_planner import ROAD, scenes

from stlkit.planner.lattice import FrenetState, PlannerConfig
from stlkit.planner.plan import Planner, Situation, baseline
from stlkit.traffic.world import Dense, Sign

HISTORY = 3.5  # [s] of the ego's past given to the planner (the rules need 3 s)


def situation(ego: FrenetState, others: np.ndarray, config: PlannerConfig, sign: bool = True) -> Situation:
    """The ego's constant-velocity past and the others' past and future (M, h + H + 1) at constant velocity."""
    h = round(HISTORY / config.dt)
    t = np.arange(-h, config.steps + 1) * config.dt  # (h + H + 1,) [s]
    x, y, vx, vy, length, width = others.T  # (M,) each
    shape = (len(x), len(t))

    def const(a):
        return np.broadcast_to(a[:, None], shape).copy()

    window = Dense(ids=np.arange(len(x)), t0=0, x=x[:, None] + vx[:, None] * t, y=y[:, None] + vy[:, None] * t,
                   vx=const(vx), vy=const(vy), ax=np.zeros(shape), ay=np.zeros(shape), heading=np.zeros(shape),
                   length=length, width=width, present=np.ones(shape, dtype=bool))
    past = t[:h]
    history = {"x": ego.s + ego.s_d * past, "y": np.full(h, ego.d), "vx": np.full(h, ego.s_d), "vy": np.zeros(h),
               "heading": np.zeros(h)}
    road = ROAD.with_signs((Sign("no_overtaking", ego.s + 80.0),) if sign else ())
    return Situation(ego, road, ego.s + 200.0, ego.d, window, history)


def run(planner: Planner, cases: list[Situation]) -> tuple[list[float], int, int, int]:
    """Seconds per cycle; and summed over the cases: candidates, valid ones, rule-costed ones."""
    planner.plan(cases[0])  # warm-up
    seconds, valid, costed = [], 0, 0
    for s in cases:
        start = time.perf_counter()
        plan = planner.plan(s)
        seconds.append(time.perf_counter() - start)
        valid += int(plan.selection.valid.sum())
        costed += int(plan.costed.sum())
    return seconds, len(plan.candidates), valid, costed


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--cycles", type=int, default=100, help="cycles per configuration")
    parser.add_argument("--no-sign", action="store_true", help="no no-overtaking zone: R_I6 holds everywhere")
    parser.add_argument("--horizon", type=float, default=2.0, help="[s] planning horizon")
    parser.add_argument("--vehicles", type=int, nargs="+", default=[10, 30], help="vehicles around the ego")
    args = parser.parse_args()
    print(f"# horizon {args.horizon:g} s")
    print(f"{'level':>5} {'B':>6} {'M':>3} {'ms/cycle':>9} {'p90 ms':>7} {'cand/s':>10}  {'valid':>6} {'costed':>6}"
          f"  {'eager ms':>8} {'cand/s':>10}  {'joined ms':>9}")
    for level in (1, 2, 3):
        config = PlannerConfig(level=level, horizon=args.horizon)
        lazy = baseline(config)
        eager = Planner(config, lazy.desired_speed, rules=lazy.rules, chunk=1 << 30)
        joined = Planner(config, lazy.desired_speed, rules=replace(lazy.rules, shares={n: False for n in
                                                                                        lazy.rules.names}))
        for vehicles in args.vehicles:
            cases = [situation(e, o, config, not args.no_sign)
                     for e, o in scenes(args.cycles, vehicles, seed=level * 100 + vehicles)]
            seconds, B, valid, costed = run(lazy, cases)
            eager_seconds = run(eager, cases[: max(args.cycles // 4, 5)])[0]
            joined_seconds = run(joined, cases[: max(args.cycles // 4, 5)])[0]
            ms, ems, jms = (1e3 * np.median(x) for x in (seconds, eager_seconds, joined_seconds))
            print(f"{level:>5} {B:>6} {vehicles:>3} {ms:>9.2f} {1e3 * np.percentile(seconds, 90):>7.2f} "
                  f"{B / np.median(seconds):>10.0f}  {valid / len(cases):>6.0f} {costed / len(cases):>6.0f}"
                  f"  {ems:>8.2f} {B / np.median(eager_seconds):>10.0f}  {jms:>9.2f}")
    print("times in ms (median per cycle); valid = feasible and collision-free candidates; costed = those whose "
          "rule cost was evaluated; eager = the rule cost of every valid candidate")


if __name__ == "__main__":
    main()
