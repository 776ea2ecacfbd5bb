"""The critic's graph state of the closed loop's current sample, as plain arrays for `info`.

`stlkit.learning.graph.build_graph` turns states into the batched torch `Graph` the critic reads.
`info` holds it as numpy arrays (`info["graph"]`, a dict of the Graph's fields), because a Gymnasium
info must compare and copy like data (`check_env` compares infos by value); `to_graph(info["graph"])`
gives the `Graph` back. Needs torch (the `learning` extra).
"""

from __future__ import annotations

import numpy as np

__all__ = ["graph_arrays", "to_graph", "present_now"]


def present_now(env, k: int):
    """The other vehicles present at episode sample k of a `ReplayEnv`, as a Dense (N, 1) window, as
    they drove: recorded, or simulated when the traffic is reactive."""
    from stlkit.planner.rules_cost import take

    d = env.others(k, k + 1)
    return take(d, np.flatnonzero(d.present[:, 0]))


def graph_arrays(env, k: int) -> dict[str, np.ndarray]:
    """The graph of the ego's state at episode sample k (the current one) in a `ReplayEnv`, {field:
    array}: x (Nn, 4), edge_index (2, E), edge_attr (E, 6), batch (Nn,), ego_index (1,), ego_attr (1, 12)."""
    from stlkit.learning.graph import StateBatch, build_graph

    others = present_now(env, k)  # (N, 1)
    e = env.ego(k)
    states = StateBatch.from_dense(env.scenario.road, others, np.zeros(1, np.int64), **{n: np.array([v]) for n, v in (
        ("x", e.x), ("y", e.y), ("vx", e.vx), ("vy", e.vy), ("ax", e.ax), ("yaw_rate", e.yaw_rate),
        ("heading", e.heading), ("goal_x", env.setup.goal_x), ("goal_y", env.setup.ego.y))})  # (1,) each
    g = build_graph(states)
    return {name: getattr(g, name).numpy().copy() for name in ("x", "edge_index", "edge_attr", "batch", "ego_index",
                                                                "ego_attr")}


def to_graph(arrays: dict[str, np.ndarray]):
    """The `stlkit.learning.graph.Graph` of `info["graph"]`, for a critic."""
    import torch

    from stlkit.learning.graph import Graph

    return Graph(**{name: torch.from_numpy(np.asarray(a)) for name, a in arrays.items()})
