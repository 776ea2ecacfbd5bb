"""The critic as a cost of the planner: V at a few points along every candidate, in one batch.

The planner is the actor. At each planning instant it asks a critic for the value of each of its
B candidates (`stlkit.planner.plan.Critic`). `CriticCost` answers with V of the states the ego would be
in at the sample points along the candidate — its position, velocity and acceleration there, among
the other vehicles where they will be at that time (`Situation.future()`: their recording in a
replay, or a prediction) — reduced to one value per candidate. All B × P states become one
batched graph and one forward pass, so the cost of a cycle is that of the critic on B × P states.
The planner adds -weight · V, so higher values are better.

The planner asks its critics one after the other about the same candidates; critics that value
the same points with as many layers share one state graph (`shared_graph`), built once a cycle.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from stlkit.learning.checkpoint import load_checkpoint, load_critic
from stlkit.learning.critic import Critic, evaluate_graph
from stlkit.learning.graph import Graph, StateBatch, build_graph
from stlkit.planner.lattice import Candidates
from stlkit.planner.plan import Situation

POINTS = (5, 10, 15, 20)  # samples along a candidate (0.5, 1, 1.5 and 2 s at dt = 0.1 s)
REDUCTIONS = ("mean", "min", "last")


class CriticCost:
    """A `stlkit.planner.plan.Critic`: (Candidates (B, H+1), Situation) -> V (B,), higher is better.

    `points` are the candidate samples whose states are valued (1..H; 0 is now, the same for every
    candidate); `reduce` joins each candidate's P values: "mean" (the paper's sum of -V along the
    trajectory, up to the factor P), "min" (the worst state) or "last" (the end of the horizon).
    `name` names the cost term in the planner's breakdown.
    """

    def __init__(self, critic: Critic, points: Sequence[int] = POINTS, reduce: str = "mean",
                 name: str = "value_R_I6") -> None:
        if reduce not in REDUCTIONS:
            raise ValueError(f"reduce must be one of {REDUCTIONS}, got {reduce!r}")
        points = np.asarray(points, dtype=np.int64)
        if points.ndim != 1 or len(points) == 0 or (points < 1).any():
            raise ValueError(f"points must be candidate samples 1..H, got {points.tolist()}")
        self.critic, self.points, self.reduce, self.name = critic, points, reduce, name

    def states(self, c: Candidates, situation: Situation) -> StateBatch:
        """The B × P states along the candidates, candidate-major: state b·P + p is candidate b at points[p]."""
        H = c.x.shape[1] - 1
        if self.points.max() > H:
            raise ValueError(f"points {self.points.tolist()} lie beyond the candidates' {H} steps")
        B, P = len(c), len(self.points)
        at = lambda a: a[:, self.points].reshape(B * P)  # noqa: E731  (B, H+1) -> (B·P,)
        # Candidates are in the road frame: s_d, d_d are the velocity along x and y, s_dd the
        # longitudinal acceleration, as in the states the environment executes.
        return StateBatch.from_dense(situation.road, situation.future(), np.tile(self.points, B),
                                     x=at(c.x), y=at(c.y), vx=at(c.s_d), vy=at(c.d_d), ax=at(c.s_dd),
                                     yaw_rate=at(c.yaw_rate), heading=at(c.heading), goal_x=situation.goal_x,
                                     goal_y=situation.goal_y)

    def __call__(self, c: Candidates, situation: Situation) -> np.ndarray:
        if len(c) == 0:
            return np.zeros(0)
        g = shared_graph(self, c, situation)
        v = evaluate_graph(self.critic, g).reshape(len(c), len(self.points))  # (B, P)
        if self.reduce == "mean":
            return v.mean(axis=1)
        if self.reduce == "min":
            return v.min(axis=1)
        return v[:, -1]


#: The last graph built: (candidates, situation, points, hops) and the graph, held so that the
#: objects compared by identity cannot be freed and their ids reused.
_last: tuple[tuple, Graph] | None = None


def shared_graph(cost: CriticCost, c: Candidates, situation: Situation) -> Graph:
    """The state graph of `cost`'s states along the candidates, built once for the critics that ask in turn.

    A graph depends on the candidates, the situation, the points valued and the critic's number
    of layers (the hops it keeps), and on nothing else, so the next critic asking about the same
    objects with the same points and layers gets the same graph: three critics cost one graph a
    cycle instead of three (about a fifth of their time).
    """
    global _last
    key = (c, situation, tuple(cost.points.tolist()), len(cost.critic.convs))
    if _last is not None and _last[0][0] is c and _last[0][1] is situation and _last[0][2:] == key[2:]:
        return _last[1]
    g = build_graph(cost.states(c, situation), hops=key[3])
    _last = (key, g)
    return g


def load_critic_cost(run_dir_or_checkpoint: str | os.PathLike, weight_name: str | None = None) -> CriticCost:
    """The critic cost of a training run: its folder's final `critic.pt`, or a checkpoint file.

    The points and the reduction are those the critic was trained with; `weight_name` names the
    cost term (default `value_<rule>`, e.g. `value_R_I6`). A damaged or foreign file is refused
    with a `DataError`.
    """
    path = Path(run_dir_or_checkpoint)
    if path.is_dir():
        path = path / "critic.pt"
    ck = load_checkpoint(path)
    config = ck["config"]
    name = weight_name or f"value_{config.get('rule', 'critic')}"
    return CriticCost(load_critic(path, ck=ck), points=config.get("points", POINTS), reduce=config.get("reduce", "mean"),
                      name=name)
