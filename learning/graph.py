"""The driving situation as a vehicle-to-vehicle graph around the ego, built for many states at once.

A state is the ego, the vehicles it senses and the road. The critic sees it as a graph: one node
per vehicle within the sensor range (the ego included), an edge into every node from each of its
three nearest neighbours closer than 50 m, and a vector of ego-only features that the critic joins
to the ego's embedding. The planner asks for values of ~1 500 states per planning cycle (every
candidate at a few points along it), so `build_graph` builds all of them into one batched graph
with whole-array operations: Python never loops over states or vehicles. Only what reaches the
ego through the critic's layers matters to V, and `build_graph(states, hops=3)` builds just that
part: the same V at a third of the edges.

Frames. The road frame has x [m] along the road and y [m] to its left (`stlkit.traffic.world`). The *ego
frame* of a state has its origin at the ego's centre and is rotated by the ego's heading ψ, so
its x axis points where the ego points: p_ego = R(-ψ) (p - p_ego). Every position and velocity
feature of a node or an edge is expressed in the ego frame of its state, whichever two vehicles
it relates.

Features, in column order (normalisation applied as written):

======  ========================  =================================  ============================
column  node feature (Nn, 5)      value                              normalisation
======  ========================  =================================  ============================
0       PosEgoFrameX              x of the vehicle in the ego frame  / 50 m
1       PosEgoFrameY              y of the vehicle in the ego frame  / 50 m
2       Velocity                  speed |v| [m/s]                    (v - 15) / 20
3       Lane                      lane index of the centre's y       as is (-1 right of the road,
                                                                     L left of it)
4       Length                    the vehicle's length [m]           / 10 m
======  ========================  =================================  ============================

The ego is a node like the others: its own node vector is (0, 0, (|v| - 15)/20, lane, length / 10), since it
sits at the origin of its own frame.

======  ========================  =================================  ============================
column  ego feature (B, 12)       value                              normalisation
======  ========================  =================================  ============================
0       Acceleration              a [m/s²]                           / 20
1       Velocity                  |v| [m/s]                          (v - 15) / 20
2       YawRate                   ψ' [rad/s]                         clip to [-1, 1]
3       DistLeftBound             left bound of ego lane - y [m]     / 2
4       DistRightBound            y - right bound of ego lane [m]    / 2
5       DistLeftRoadBound         left road bound - y [m]            (f + DistLeftBound) / 12
6       DistRightRoadBound        y - right road bound [m]           (f + DistRightBound) / 12
7       HeadingError              ψ minus the lane direction (0),    clip to [-π/4, π/4]
                                  wrapped to (-π, π] [rad]
8       GoalDistLateral           goal y - y [m] (road frame)        sign(g) log(|g| + 1)
9       GoalDistLongitudinal      goal x - x [m] (road frame)        sign(g) log(|g| + 1)
10      Lane                      lane index of the ego's centre     as is
11      NonOvertakingTSRelative   d [m], see below                   (d - 50) / 100
======  ========================  =================================  ============================

The ego lane is the lane of its centre, clipped into the road when it is off it (the distances
then turn negative). The two road-bound distances are measured from the ego's centre, as the
lane-bound ones are, so column 5 is (distance to the road's left edge + distance to the lane's
left bound) / 12 m, about 1 in the rightmost of three lanes.

NonOvertakingTSRelative d is the signed distance x_sign - x to the no-overtaking sign that
governs the ego: while the ego is in a no-overtaking zone (the last sign at or behind it is a
`no_overtaking` sign) it is that sign, so d <= 0, clipped at -100 m; otherwise (no sign behind,
or a `no_overtaking_end` passed) it is the next `no_overtaking` sign ahead, d in (0, 250] when
it lies within 250 m, and d = 250 when there is none. The sign is seen farther than the vehicles
(100 m): a critic must tell a zone that lies beyond the planner's horizon and beyond the zone's
own 50 m lead, or it foresees nothing the planner does not. Only a zone's end sign
hands the feature on to the next sign; without the in-zone part the critic could not tell, once
past the sign, that the zone still applies.

======  ========================  =================================  ============================
column  edge feature (E, 7)       value, source j into target i      normalisation
======  ========================  =================================  ============================
0       RelativePosEgoX           x of p_j - p_i in the ego frame    / 50 m
1       RelativePosEgoY           y of p_j - p_i in the ego frame    / 50 m
2       RelativeVelocityEgoX      x of v_j - v_i in the ego frame    / 20 m/s
3       RelativeVelocityEgoY      y of v_j - v_i in the ego frame    / 20 m/s
4       LeftOf                    1 when j is beside i on its left   0/1
5       SameLane                  1 when j and i share a lane        0/1
6       Gap                       |x_j - x_i| - hx_i - hx_j [m]      / 50 m
======  ========================  =================================  ============================

Length and Gap say what the centres do not: whether the ego is beside a vehicle or behind it. A
22 m truck whose centre is 13 m ahead is beside the ego; a car there is 8 m ahead of its bumper.
The gap is measured along the road between the two road-frame boxes (hx: half the box's length
along x), negative while they overlap longitudinally.

LeftOf and SameLane are the Boolean values of the traffic predicates `left_of(j, i)` and
`in_same_lane(j, i)`, taken on the vehicles' road-frame bounding boxes (the box around the
rectangle rotated by the heading; for the other vehicles the heading is that of their velocity):
j is left of i when right(j) >= left(i) and the two overlap longitudinally (front(i) >= rear(j),
front(j) >= rear(i)); they share a lane when the sets of lanes their y extents overlap intersect.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np
import torch

from stlkit.traffic.world import EGO_LENGTH, EGO_WIDTH, Dense, Road, rotated_extents

NODE_FEATURES = ("PosEgoFrameX", "PosEgoFrameY", "Velocity", "Lane", "Length")
EGO_FEATURES = ("Acceleration", "Velocity", "YawRate", "DistLeftBound", "DistRightBound",
                "DistLeftRoadBound", "DistRightRoadBound", "HeadingError", "GoalDistLateral",
                "GoalDistLongitudinal", "Lane", "NonOvertakingTSRelative")
EDGE_FEATURES = ("RelativePosEgoX", "RelativePosEgoY", "RelativeVelocityEgoX", "RelativeVelocityEgoY",
                 "LeftOf", "SameLane", "Gap")

SENSOR_RANGE = 100.0  # [m] vehicles farther from the ego's centre are not in the graph
NEIGHBOUR_RADIUS = 50.0  # [m] an edge needs its two centres strictly closer than this
NEIGHBOURS = 3  # edges into each node, from its nearest neighbours
#: [m] how far ahead a no-overtaking sign is seen: far enough that the value can tell a zone well
#: beyond the planner's horizon (a sign is posted to be read from afar, and a map knows it anyway).
SIGN_RANGE = 250.0
ZONE_DEPTH = 100.0  # [m] inside a zone, the distance past its sign is clipped here


@dataclass(frozen=True)
class StateBatch:
    """B states on one road: the ego of each, its goal, and up to M other vehicles.

    Ego arrays have shape (B,), the others' (B, M); any shape that broadcasts to these is accepted
    (the planner passes one set of others for many ego candidates). Slots of the others that are
    not `other_present`, or hold NaN, are empty. Road-frame SI units throughout.
    """

    road: Road
    x: np.ndarray  # (B,) [m] ego centre
    y: np.ndarray  # (B,) [m]
    vx: np.ndarray  # (B,) [m/s]
    vy: np.ndarray  # (B,) [m/s]
    ax: np.ndarray  # (B,) [m/s²] longitudinal acceleration
    yaw_rate: np.ndarray  # (B,) [rad/s]
    heading: np.ndarray  # (B,) [rad] from the road's x axis, counter-clockwise
    goal_x: np.ndarray  # (B,) [m]
    goal_y: np.ndarray  # (B,) [m]
    other_x: np.ndarray  # (B, M) [m] centre
    other_y: np.ndarray  # (B, M) [m]
    other_vx: np.ndarray  # (B, M) [m/s]
    other_vy: np.ndarray  # (B, M) [m/s]
    other_length: np.ndarray  # (B, M) [m]
    other_width: np.ndarray  # (B, M) [m]
    other_present: np.ndarray  # (B, M) bool
    ego_length: np.ndarray | float = EGO_LENGTH  # (B,) [m]
    ego_width: np.ndarray | float = EGO_WIDTH  # (B,) [m]

    def __post_init__(self) -> None:
        names = [f.name for f in fields(self) if f.name != "road"]
        arrays = {n: np.asarray(getattr(self, n), dtype=bool if n == "other_present" else float) for n in names}
        ego = [n for n in names if not n.startswith("other_")]
        others = [n for n in names if n.startswith("other_")]
        try:
            (B,) = np.broadcast_shapes(*(arrays[n].shape for n in ego))
            M = np.broadcast_shapes(*(arrays[n].shape for n in others))[-1]
            for n in names:
                object.__setattr__(self, n, np.broadcast_to(arrays[n], (B, M) if n in others else (B,)))
        except ValueError:
            shapes = ", ".join(f"{n}{arrays[n].shape}" for n in names)
            raise ValueError(f"StateBatch needs ego arrays of shape (B,) and others of shape (B, M), "
                             f"got {shapes}") from None

    def __len__(self) -> int:
        return len(self.x)

    @staticmethod
    def from_dense(road: Road, others: Dense, columns: np.ndarray, **ego: np.ndarray | float) -> StateBatch:
        """States whose other vehicles are those of `others` at the sample `columns` (B,).

        `ego` gives the ego fields (x, y, vx, vy, ax, yaw_rate, heading, goal_x, goal_y, and
        optionally ego_length, ego_width), each (B,) or a scalar. For the planner: the states
        along its candidates are the candidates' samples, and the recorded or predicted traffic
        at the same samples.
        """
        col = np.asarray(columns, dtype=np.int64)
        at = lambda a: np.asarray(a)[:, col].T  # noqa: E731  (B, N)
        return StateBatch(road, **ego, other_x=at(others.x), other_y=at(others.y), other_vx=at(others.vx),
                          other_vy=at(others.vy), other_length=others.length, other_width=others.width,
                          other_present=at(others.present))

    @property
    def num_others(self) -> int:
        return self.other_x.shape[1]


@dataclass(frozen=True)
class Graph:
    """A batch of B state graphs as one disjoint graph, in the layout of PyG's `Batch`.

    Nodes are grouped by graph, each graph's ego first, so `batch` is non-decreasing and
    `ego_index[b]` is the first node of graph b. `edge_index[0]` is the source, `edge_index[1]`
    the target: messages flow from row 0 to row 1. Edges come in no particular order.
    """

    x: torch.Tensor  # (Nn, 5) node features, NODE_FEATURES
    edge_index: torch.Tensor  # (2, E) int64, source -> target
    edge_attr: torch.Tensor  # (E, 7) edge features, EDGE_FEATURES
    batch: torch.Tensor  # (Nn,) int64 graph of each node
    ego_index: torch.Tensor  # (B,) int64 node of each graph's ego
    ego_attr: torch.Tensor  # (B, 12) ego features, EGO_FEATURES

    @property
    def num_graphs(self) -> int:
        return len(self.ego_index)

    @property
    def num_nodes(self) -> int:
        return len(self.x)

    def to(self, device: torch.device | str) -> Graph:
        return Graph(*(getattr(self, f.name).to(device) for f in fields(self)))

    @staticmethod
    def cat(graphs: list[Graph]) -> Graph:
        """One graph of all the graphs in order (e.g. the states of a whole rollout)."""
        nodes = np.cumsum([0] + [g.num_nodes for g in graphs[:-1]]).tolist()  # node offset of each
        count = np.cumsum([0] + [g.num_graphs for g in graphs[:-1]]).tolist()  # graph offset of each
        return Graph(x=torch.cat([g.x for g in graphs]),
                     edge_index=torch.cat([g.edge_index + n for g, n in zip(graphs, nodes)], dim=1),
                     edge_attr=torch.cat([g.edge_attr for g in graphs]),
                     batch=torch.cat([g.batch + c for g, c in zip(graphs, count)]),
                     ego_index=torch.cat([g.ego_index + n for g, n in zip(graphs, nodes)]),
                     ego_attr=torch.cat([g.ego_attr for g in graphs]))

    def subset(self, graphs: torch.Tensor | np.ndarray | list[int]) -> Graph:
        """The graphs with the given (distinct) indices, in that order: a minibatch of a rollout."""
        dev = self.x.device
        sel = torch.as_tensor(np.asarray(graphs, dtype=np.int64), device=dev)
        size = torch.bincount(self.batch, minlength=self.num_graphs)  # (B,) nodes per graph
        n = size[sel]  # (b,)
        start = torch.cumsum(n, 0) - n  # (b,) first new node of each kept graph
        old = torch.repeat_interleave(self.ego_index[sel] - start, n) + torch.arange(int(n.sum()), device=dev)
        new = torch.full((self.num_nodes,), -1, dtype=torch.int64, device=dev)
        new[old] = torch.arange(len(old), device=dev)
        src, dst = new[self.edge_index]
        keep = torch.nonzero(dst >= 0).squeeze(1)
        return Graph(x=self.x[old], edge_index=torch.stack([src[keep], dst[keep]]), edge_attr=self.edge_attr[keep],
                     batch=torch.repeat_interleave(torch.arange(len(sel), device=dev), n),
                     ego_index=start, ego_attr=self.ego_attr[sel])


def _signed_log(g: np.ndarray) -> np.ndarray:
    return np.sign(g) * np.log1p(np.abs(g))


def no_overtaking_distance(road: Road, x: np.ndarray) -> np.ndarray:
    """NonOvertakingTSRelative before normalisation, d [m] in [-100, 250], for ego positions x (B,).

    See the module docstring: d <= 0 inside a no-overtaking zone, the distance to the next
    no-overtaking sign ahead within range otherwise, and 100 when there is none.
    """
    x = np.asarray(x, dtype=float)
    signs = sorted(road.signs, key=lambda s: s.x)
    if not signs:
        return np.full(x.shape, SIGN_RANGE)
    sx = np.array([s.x for s in signs])  # (S,) [m]
    zone = np.array([s.kind == "no_overtaking" for s in signs])  # (S,) the sign starts a zone
    last = np.maximum(np.searchsorted(sx, x, side="right") - 1, 0)  # last sign at or behind x
    inside = (sx[last] <= x) & zone[last]
    ahead = np.append(sx[zone], np.inf)  # the zones' signs, then none
    gap = ahead[np.minimum(np.searchsorted(ahead, x, side="right"), len(ahead) - 1)] - x  # to the next one
    return np.where(inside, np.maximum(sx[last] - x, -ZONE_DEPTH), np.minimum(gap, SIGN_RANGE))


def ego_features(s: StateBatch) -> np.ndarray:
    """The ego feature matrix (B, 12) in EGO_FEATURES order, normalised."""
    road, b = s.road, s.road.bounds
    lane = road.lane_of(s.y)  # (B,) may be -1 or L off the road
    inner = np.clip(lane, 0, road.num_lanes - 1)
    left, right = b[inner + 1] - s.y, s.y - b[inner]  # [m] to the ego lane's bounds
    road_left, road_right = b[-1] - s.y, s.y - b[0]  # [m] to the road's bounds
    heading_error = np.angle(np.exp(1j * s.heading))  # wrapped to (-π, π]; the lanes run along +x
    cols = [s.ax / 20.0,
            (np.hypot(s.vx, s.vy) - 15.0) / 20.0,
            np.clip(s.yaw_rate, -1.0, 1.0),
            left / 2.0,
            right / 2.0,
            (road_left + left) / 12.0,
            (road_right + right) / 12.0,
            np.clip(heading_error, -np.pi / 4, np.pi / 4),
            _signed_log(s.goal_y - s.y),
            _signed_log(s.goal_x - s.x),
            lane.astype(float),
            (no_overtaking_distance(road, s.x) - 50.0) / 100.0]
    return np.stack(cols, axis=1)


def _nearest(d2: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    """The k nearest of K candidates within the neighbour radius, for each of R rows.

    d2 (R, K) float32 holds squared distances [m²], non-negative, inf where a candidate may not
    be a neighbour. Returns the row and the candidate of each neighbour, (E,) each.

    Ordering the candidates of every row is most of the work of building a graph. Non-negative
    floats order like their bit patterns, so an int32 key with the distance in its high bits and
    the candidate in its low bits carries both, and a partition of the keys finds the nearest in
    half the time of an argpartition. Distances are compared to 24 - log2(K) significant bits,
    equal ones by candidate.
    """
    R, K = d2.shape
    if k == 0 or R == 0:
        return np.zeros(0, np.int64), np.zeros(0, np.int64)
    low = max((K - 1).bit_length(), 1)  # bits for the candidate
    keys = (d2.view(np.int32) & np.int32(-(1 << low))) | np.arange(K, dtype=np.int32)  # (R, K)
    top = np.partition(keys, k - 1, axis=1)[:, :k] if K > k else keys  # (R, k) the k nearest
    close = (top >> low) < (np.float32(NEIGHBOUR_RADIUS**2).view(np.int32) >> low)  # (R, k)
    row = np.broadcast_to(np.arange(R)[:, None], close.shape)[close]
    return row, (top & np.int32((1 << low) - 1))[close].astype(np.int64)


def _edges_into(targets: np.ndarray, fx: np.ndarray, fy: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Flat slots (b*K + i) of the edges into the target slots (R,) from their nearest neighbours.

    fx, fy (B, K) float32 are the slots' positions [m], empty slots parked far apart.
    """
    K = fx.shape[1]
    b, i = np.divmod(targets, K)
    # In torch, which broadcasts a column over short rows twice as fast as numpy.
    d2 = (torch.from_numpy(fx[b]) - torch.from_numpy(fx[b, i])[:, None]).square_()
    d2 += (torch.from_numpy(fy[b]) - torch.from_numpy(fy[b, i])[:, None]).square_()
    d2 = d2.numpy()  # (R, K) [m²]
    d2[np.arange(len(targets)), i] = np.inf  # no slot neighbours itself
    row, j = _nearest(d2, min(NEIGHBOURS, K - 1))
    return targets[row], b[row] * K + j


def build_graph(s: StateBatch, hops: int | None = None) -> Graph:
    """The batched state graph of every state in `s` (see the module docstring for the features).

    With `hops`, each graph keeps only what reaches its ego in that many message-passing steps:
    the nodes within `hops` hops of the ego and the edges into those within `hops` - 1. A critic
    with `hops` layers computes the same V from it; in dense traffic this takes less than half
    the time to build, since most edges lead away from the ego.
    """
    B, K = len(s), s.num_others + 1  # K vehicle slots per state, slot 0 the ego
    cat = lambda ego, others: np.concatenate([np.asarray(ego, float)[:, None], others], axis=1)  # noqa: E731
    px, py = cat(s.x, s.other_x), cat(s.y, s.other_y)  # (B, K) [m]
    vx, vy = cat(s.vx, s.other_vx), cat(s.vy, s.other_vy)  # (B, K) [m/s]
    dx, dy = px - px[:, :1], py - py[:, :1]  # (B, K) [m] from the ego
    valid = np.isfinite(px) & np.isfinite(py) & np.isfinite(vx) & np.isfinite(vy)
    valid &= dx * dx + dy * dy <= SENSOR_RANGE**2
    valid[:, 1:] &= s.other_present
    valid[:, 0] = True  # the ego is always a node, even with NaN inputs

    # Edges from the nearest neighbours. Empty slots (and an ego without a position) are parked
    # far apart, beyond any road.
    park = 1e4 * np.arange(1, K + 1)  # [m]
    linked = valid & np.isfinite(dx) & np.isfinite(dy)
    fx, fy = np.where(linked, dx, park).astype(np.float32), np.where(linked, dy, 0.0).astype(np.float32)
    if hops is None:
        node = valid.ravel()  # (B*K,) the slots that are nodes
        i, j = _edges_into(np.flatnonzero(node), fx, fy)  # (E,) flat slots of target and source
    else:  # breadth first from the egos
        node = np.zeros(B * K, dtype=bool)
        targets = np.arange(0, B * K, K)
        node[targets] = True
        parts = [(np.zeros(0, np.int64), np.zeros(0, np.int64))]
        for _ in range(hops):
            i, j = _edges_into(targets, fx, fy)
            parts.append((i, j))
            fresh = np.zeros(B * K, dtype=bool)
            fresh[j] = True
            targets = np.flatnonzero(fresh & ~node)
            node |= fresh
        i, j = (np.concatenate(a) for a in zip(*parts))
    node = node.reshape(B, K)

    # Each slot's position and velocity in the ego frame (rotated by -ψ), and what the edges need;
    # one row per quantity so that gathering an edge's ends reads contiguous rows.
    speed = np.hypot(vx, vy)
    moving = speed > 0  # the others' heading is that of their velocity, along +x at rest
    cos = np.where(moving, vx / np.where(moving, speed, 1.0), 1.0)
    sin = np.where(moving, vy / np.where(moving, speed, 1.0), 0.0)
    cos[:, 0], sin[:, 0] = np.cos(s.heading), np.sin(s.heading)
    hx, hy = rotated_extents(cat(s.ego_length, s.other_length), cat(s.ego_width, s.other_width), cos, sin)
    first, last = s.road.occupied_lanes(py - hy, py + hy)  # (B, K)
    c, sn = np.cos(s.heading)[:, None], np.sin(s.heading)[:, None]  # (B, 1)
    table = np.stack([c * dx + sn * dy, -sn * dx + c * dy,  # [m] ego-frame position
                      c * vx + sn * vy, -sn * vx + c * vy,  # [m/s] ego-frame velocity
                      dx, py, hx, hy, first, last]).astype(np.float32)  # (10, B, K)
    table[:2, :, 0] = 0.0  # the ego at its own origin (also when its inputs are NaN)
    length = cat(s.ego_length, s.other_length)  # (B, K) [m]
    x = np.stack([table[0][node] / 50.0, table[1][node] / 50.0, (speed[node] - 15.0) / 20.0,
                  s.road.lane_of(py[node]), length[node] / 10.0], axis=1)  # (Nn, 5)

    # Edge features: source j relative to target i. Rotation is linear, so the ego-frame offset
    # is the difference of the two ego-frame positions.
    ti, tj = table.reshape(10, B * K).take(i, axis=1), table.reshape(10, B * K).take(j, axis=1)  # (10, E)
    scale = np.array([1 / 50, 1 / 50, 1 / 20, 1 / 20], np.float32)[:, None]
    beside = np.abs(tj[4] - ti[4]) <= ti[6] + tj[6]  # front(i) >= rear(j) and front(j) >= rear(i)
    left_of = beside & (tj[5] - ti[5] >= ti[7] + tj[7])  # and right(j) >= left(i)
    same_lane = np.maximum(ti[8], tj[8]) <= np.minimum(ti[9], tj[9])  # a lane in common
    gap = (np.abs(tj[4] - ti[4]) - ti[6] - tj[6]) / 50.0  # bumper to bumper along the road, < 0 when beside
    edge = np.concatenate([(tj[:4] - ti[:4]) * scale, left_of[None], same_lane[None], gap[None]],
                          dtype=np.float32).T  # (E, 7)

    node_id = np.cumsum(node.ravel()) - 1  # (B*K,) node of each slot that is one
    size = node.sum(axis=1)  # (B,) nodes per graph
    f32 = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.float32))  # noqa: E731
    i64 = lambda a: torch.from_numpy(np.ascontiguousarray(a, dtype=np.int64))  # noqa: E731
    return Graph(x=f32(x), edge_index=i64(np.stack([node_id[j], node_id[i]])), edge_attr=f32(edge),
                 batch=i64(np.repeat(np.arange(B), size)), ego_index=i64(np.cumsum(size) - size),
                 ego_attr=f32(ego_features(s)))
