"""Time of the critic cost of one planning cycle: the batched state graph and V of every state.

A planning cycle asks for V at a few points along each candidate: here 360 candidates x 4 points
(0.5, 1, 1.5, 2 s) = 1 440 states, among 20 vehicles on a three-lane road, with torch on one
thread. Target: <= 20 ms per cycle. Also times one critic update on a 256-step rollout (8 epochs
of minibatches of 32), the learning side of a training iteration.

    python bench/bench_critic.py [--repeats 50]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch

from stlkit.learning.critic import Critic, evaluate
from stlkit.learning.graph import StateBatch, build_graph
from stlkit.learning.td import fit_value, make_optimizer
from stlkit.traffic.world import Road, Sign

ROAD = Road((0.0, 3.75, 7.5, 11.25), 0.0, 1000.0, (Sign("no_overtaking", 560.0),))


def planning_states(rng: np.random.Generator, candidates: int = 360, points: int = 4, vehicles: int = 20) -> StateBatch:
    """The states along a fan of candidates from an ego at x = 500 m, 15 m/s, in the middle lane.

    Candidates combine lateral targets across all lanes with target speeds; the others drive on
    at constant velocity, so the traffic differs between the sampled times.
    """
    t = np.linspace(2.0 / points, 2.0, points)  # (P,) [s]
    d_end = rng.uniform(0.5, 10.75, candidates)  # (C,) [m] lateral targets
    v_end = rng.uniform(5.0, 30.0, candidates)  # (C,) [m/s] target speeds
    s = np.clip(t / 2.0, 0, 1)[None, :]  # (1, P) progress of the manoeuvre
    blend = 10 * s**3 - 15 * s**4 + 6 * s**5  # quintic lateral profile
    v0, y0 = 15.0, ROAD.centres[1]
    vx = v0 + (v_end[:, None] - v0) * s  # (C, P)
    x = 500.0 + v0 * t + 0.5 * (v_end[:, None] - v0) / 2.0 * t**2
    y = y0 + (d_end[:, None] - y0) * blend
    vy = (d_end[:, None] - y0) * (30 * s**2 - 60 * s**3 + 30 * s**4) / 2.0
    ox0 = 500.0 + rng.uniform(-90, 90, vehicles)  # (M,) the traffic now
    oy = ROAD.centres[rng.integers(0, 3, vehicles)] + rng.normal(0, 0.2, vehicles)
    ovx = rng.uniform(15, 35, vehicles)
    ox = ox0[None, :] + ovx[None, :] * t[:, None]  # (P, M) the traffic at each sampled time
    B = candidates * points
    tile = lambda a: np.broadcast_to(a[None], (candidates, points, vehicles)).reshape(B, vehicles)  # noqa: E731
    return StateBatch(ROAD, x=x.ravel(), y=y.ravel(), vx=vx.ravel(), vy=vy.ravel(),
                      ax=np.repeat((v_end - v0) / 2.0, points), yaw_rate=(vy / np.maximum(vx, 1)).ravel() * 0.1,
                      heading=np.arctan2(vy, vx).ravel(), goal_x=700.0, goal_y=ROAD.centres[0],
                      other_x=tile(ox), other_y=oy, other_vx=ovx, other_vy=0.0,
                      other_length=rng.uniform(4, 12, vehicles), other_width=2.0, other_present=True)


def timed(f, repeats: int) -> tuple[float, float]:
    """Median and best wall time [ms] of f() over `repeats` calls, after one warm-up call."""
    f()
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        f()
        ts.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(ts)), 1e3 * float(np.min(ts))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=50)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    rng = np.random.default_rng(0)
    states = planning_states(rng)
    critic = Critic().eval()
    g = build_graph(states)
    print(f"{len(states)} states, {g.num_nodes} nodes, {g.edge_index.shape[1]} edges, torch {torch.__version__}, "
          f"{torch.get_num_threads()} thread")

    rows = [("build graph", lambda: build_graph(states)),
            ("build graph, 3 hops", lambda: build_graph(states, hops=3))]
    with torch.inference_mode():
        rows.append(("critic V(graph)", lambda: critic(g)))
        g3 = build_graph(states, hops=3)
        rows.append(("critic V(3-hop graph)", lambda: critic(g3)))
    rows.append(("evaluate (graph + V)", lambda: evaluate(critic, states)))
    for name, f in rows:
        with torch.inference_mode():
            med, best = timed(f, args.repeats)
        print(f"  {name:<22} median {med:6.2f} ms   best {best:6.2f} ms")
    med, _ = timed(lambda: evaluate(critic, states), args.repeats)
    print(f"  critic cost per planning cycle: {med:.1f} ms (target <= 20 ms): {'met' if med <= 20 else 'NOT met'}")

    rollout = build_graph(planning_states(np.random.default_rng(1), candidates=64, points=4))  # 256 states
    targets = np.random.default_rng(2).normal(size=rollout.num_graphs)
    opt = make_optimizer(critic)
    med, best = timed(lambda: fit_value(critic, rollout, targets, opt, rng=np.random.default_rng(3)), 5)
    print(f"  critic update, 256 states x 8 epochs / 32   median {med:6.0f} ms   best {best:6.0f} ms")


if __name__ == "__main__":
    main()
