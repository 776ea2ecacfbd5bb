"""The critic: a graph network that maps a state graph to its value V(s).

Three message-passing layers embed every vehicle together with its neighbourhood; the ego's
embedding, joined to the ego-only features, goes through an embedder and a value MLP to a scalar.
Max aggregation lets the nearest relevant vehicle dominate a message whatever the number of
neighbours, and tanh keeps embeddings bounded for the next layer.

Plain torch: aggregation is `scatter_reduce` over the edge list, so the critic runs anywhere
torch does, with no compiled graph extensions. Only the ego's embedding reaches V, so each layer
computes just the nodes that the next layers need (`Critic.ego_embedding`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from stlkit.learning.graph import EDGE_FEATURES, EGO_FEATURES, NODE_FEATURES, Graph, StateBatch, build_graph


class MaxConv(nn.Module):
    r"""One message-passing layer with max aggregation and a root term.

    .. math::
        h_i' = \tanh\Big(\max_{j \to i} W [h_i \,\|\, h_j \,\|\, e_{ij}] + b + R h_i + c\Big)

    The max over no edges is taken as 0, so a vehicle without neighbours keeps (an affine map
    of) its own features through the root term R.

    W [h_i ‖ h_j ‖ e_ij] = W_t h_i + W_s h_j + W_e e_ij, and the max commutes with adding the
    per-target W_t h_i, so W_t is applied once per target node rather than once per edge, and
    W_s once per source node or once per edge, whichever are fewer.

    Shapes:
        h_src (Ns, F), h_dst (Nd, F), src (E,) rows of h_src, dst (E,) rows of h_dst, e (E, Fe)
        -> (Nd, F'). Pass the same tensor as h_src and h_dst for a whole graph; a smaller h_dst
        computes only the nodes that a later layer needs.
    """

    def __init__(self, in_dim: int, edge_dim: int, out_dim: int) -> None:
        super().__init__()
        self.in_dim, self.edge_dim = in_dim, edge_dim
        self.message = nn.Linear(2 * in_dim + edge_dim, out_dim)  # W, b over [h_i ‖ h_j ‖ e_ij]
        self.root = nn.Linear(in_dim, out_dim)  # R, c

    def forward(self, h_src: torch.Tensor, h_dst: torch.Tensor, src: torch.Tensor, dst: torch.Tensor,
                e: torch.Tensor) -> torch.Tensor:
        F = self.in_dim
        w = self.message.weight  # (F', 2F + Fe) = [W_t | W_s | W_e]
        if len(h_src) < len(src):  # fewer nodes than edges: project each node once, then gather
            m = (h_src @ w[:, F:2 * F].T).index_select(0, src).addmm_(e, w[:, 2 * F:].T)  # (E, F')
        else:  # gather, then project each edge once
            m = torch.cat([h_src.index_select(0, src), e], dim=1) @ w[:, F:].T  # (E, F') W_s h_j + W_e e_ij
        agg = torch.zeros(len(h_dst), m.shape[1], dtype=m.dtype, device=m.device)
        agg = agg.scatter_reduce_(0, dst[:, None].expand_as(m), m, "amax", include_self=False)  # (Nd, F')
        has_edge = torch.zeros(len(h_dst), 1, dtype=m.dtype, device=m.device)
        has_edge[dst] = 1.0
        # W_t h_i + b and the root term R h_i + c in one product.
        target, root = nn.functional.linear(h_dst, torch.cat([w[:, :F], self.root.weight]),
                                            torch.cat([self.message.bias, self.root.bias])).chunk(2, dim=1)
        return torch.tanh(torch.addcmul(root, has_edge, agg + target))  # (Nd, F')


def mlp(sizes: Sequence[int], out_activation: bool = True) -> nn.Sequential:
    """Linear layers of the given sizes with tanh between them (and after the last, if asked)."""
    layers: list[nn.Module] = []
    for i, (a, b) in enumerate(zip(sizes[:-1], sizes[1:])):
        layers.append(nn.Linear(a, b))
        if out_activation or i < len(sizes) - 2:
            layers.append(nn.Tanh())
    return nn.Sequential(*layers)


class Critic(nn.Module):
    """V(s) of a batch of state graphs.

    `value_scale` multiplies the output, so that returns of hundreds (rewards weighted by 10 over
    ~100 steps) need no large output weights; it is part of the configuration, not trained.

    Shapes: Graph of B states -> (B,).
    """

    def __init__(self, node_dim: int = len(NODE_FEATURES), edge_dim: int = len(EDGE_FEATURES),
                 ego_dim: int = len(EGO_FEATURES), width: int = 80, layers: int = 3,
                 head: Sequence[int] = (256, 128, 64), value_scale: float = 1.0) -> None:
        super().__init__()
        self.config = dict(node_dim=node_dim, edge_dim=edge_dim, ego_dim=ego_dim, width=width, layers=layers,
                           head=list(head), value_scale=float(value_scale))
        # An nn.ModuleList, not a Python list: parameters in a plain list are invisible to
        # .parameters(), so the optimizer would never train them.
        self.convs = nn.ModuleList(MaxConv(node_dim if k == 0 else width, edge_dim, width) for k in range(layers))
        self.embed = mlp([width + ego_dim, width])  # the ego's embedding joined to its own features
        self.value = mlp([width, *head, 1], out_activation=False)
        self.value_scale = float(value_scale)

    def forward(self, g: Graph) -> torch.Tensor:
        return self.readout(self.ego_embedding(g), g.ego_attr)

    def readout(self, h_ego: torch.Tensor, ego_attr: torch.Tensor) -> torch.Tensor:
        """V from the ego nodes' embeddings (B, width) and the ego features (B, 12) -> (B,)."""
        z = self.embed(torch.cat([h_ego, ego_attr], dim=1))  # (B, width)
        return self.value_scale * self.value(z).squeeze(1)

    def embed_nodes(self, g: Graph) -> torch.Tensor:
        """The last layer's embedding of every node, (Nn, width)."""
        h, (src, dst) = g.x, g.edge_index
        for conv in self.convs:
            h = conv(h, h, src, dst, g.edge_attr)
        return h

    def ego_embedding(self, g: Graph) -> torch.Tensor:
        """The last layer's embedding of each ego node, (B, width), computed on its receptive field only.

        Only the ego's embedding reaches V, so layer k runs on the nodes within K - k hops of an
        ego: the last layer on the egos alone. In dense traffic this saves about half the work of
        `embed_nodes(g)[g.ego_index]`, to which it is equal.
        """
        src, dst = g.edge_index
        need = torch.zeros(g.num_nodes, dtype=torch.bool, device=src.device)
        need[g.ego_index] = True
        hops = []  # per layer, last first: the nodes it must compute and the edges into them
        edges = torch.empty(0, dtype=torch.long, device=src.device)  # into the layer after this one
        for k in range(len(self.convs)):
            if k:
                need = need.clone()
                need[src.index_select(0, edges)] = True  # the sources feeding the layer after this one
            edges = torch.nonzero(need.index_select(0, dst)).squeeze(1)
            hops.append((need, edges))
        h, row = g.x, None  # row[v]: row of node v in h (None: h holds every node)
        for conv, (need, edges) in zip(self.convs, reversed(hops)):
            targets, s, d = torch.nonzero(need).squeeze(1), src.index_select(0, edges), dst.index_select(0, edges)
            if row is not None:
                targets, s = row.index_select(0, targets), row.index_select(0, s)
            row = torch.cumsum(need, 0) - 1
            h = conv(h, h.index_select(0, targets), s, row.index_select(0, d), g.edge_attr.index_select(0, edges))
        return h  # (B, width) rows in node order, which is the order of g.ego_index


@torch.inference_mode()
def evaluate(critic: Critic, states: StateBatch) -> np.ndarray:
    """V of every state, (B,) float64, without gradients: the planner's value cost is -w V."""
    if len(states) == 0:
        return np.zeros(0)
    return evaluate_graph(critic, build_graph(states, hops=len(critic.convs)))


@torch.inference_mode()
def evaluate_graph(critic: Critic, g: Graph) -> np.ndarray:
    """V of every state of a built graph (B,) float64, without gradients; critics of as many layers may share it."""
    return critic(g.to(next(critic.parameters()).device)).double().cpu().numpy()
