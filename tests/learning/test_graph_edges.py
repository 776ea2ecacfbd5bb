"""The LeftOf edge feature (column 4) against the traffic predicate left_of(j, i), case by case.

Each case is one state: the ego i at x = 100 m and one other vehicle j, so the graph has the two
edges j -> i and i -> j. Sizes and positions are exact in float32 (the graph's precision): cars
4 m x 2 m, half extents 2 m and 1 m, so an ego at y = 1.5 spans [0.5, 2.5] and one at x = 100
spans [98, 102].
"""

import numpy as np
import pytest

from stlkit.lang.compile import compile_formula
from stlkit.learning.graph import EDGE_FEATURES, StateBatch, build_graph
from stlkit.testing import scenario_of
from stlkit.traffic.predicates import REGISTRY
from stlkit.traffic.traces import ego_trace
from stlkit.traffic.world import Road

ROAD = Road((0.0, 3.5, 7.0, 10.5), 0.0, 500.0)
LENGTH, WIDTH = 4.0, 2.0
LEFT_OF = EDGE_FEATURES.index("LeftOf")
Y_I = 1.5  # the ego's centre: left(i) = 2.5 m

# (name, dx = x_j - x_i [m], y_i [m], y_j [m], j left of i)
CASES = [
    ("fully on the left, level", 0.0, Y_I, 5.25, True),
    ("on the left, 3 m ahead", 3.0, Y_I, 5.25, True),
    ("on the left, 3 m behind", -3.0, Y_I, 5.25, True),
    ("right(j) == left(i): touching on the left", 0.0, Y_I, 3.5, True),
    ("right(j) a quarter metre below left(i)", 0.0, Y_I, 3.25, False),
    ("right(j) a quarter metre above left(i)", 0.0, Y_I, 3.75, True),
    ("on the right, level", 0.0, 5.25, Y_I, False),
    ("touching on the right", 0.0, 3.5, Y_I, False),
    ("same lane, overlapping laterally, level", 0.0, Y_I, 2.0, False),
    ("same lane, overlapping laterally, 3 m ahead", 3.0, Y_I, 2.0, False),
    ("same lane, exactly level", 0.0, Y_I, Y_I, False),
    ("on the left, boxes touching along the road (4 m ahead)", 4.0, Y_I, 5.25, True),
    ("on the left, 4.25 m ahead: no overlap along the road", 4.25, Y_I, 5.25, False),
    ("on the left, 4.25 m behind", -4.25, Y_I, 5.25, False),
    ("two lanes to the left, level", 0.0, Y_I, 8.75, True),
]


def states(cases) -> StateBatch:
    dx = np.array([c[1] for c in cases])
    y_i = np.array([c[2] for c in cases])
    y_j = np.array([c[3] for c in cases])
    B = len(cases)
    return StateBatch(ROAD, x=np.full(B, 100.0), y=y_i, vx=20.0, vy=0.0, ax=0.0, yaw_rate=0.0, heading=0.0,
                      goal_x=300.0, goal_y=Y_I, other_x=(100.0 + dx)[:, None], other_y=y_j[:, None], other_vx=20.0,
                      other_vy=0.0, other_length=LENGTH, other_width=WIDTH, other_present=True,
                      ego_length=LENGTH, ego_width=WIDTH)


def left_of_features(cases) -> tuple[np.ndarray, np.ndarray]:
    """LeftOf of j -> i and of i -> j, per case."""
    g = build_graph(states(cases))
    src, dst = g.edge_index.numpy()
    feature = g.edge_attr[:, LEFT_OF].numpy()
    ego = g.ego_index.numpy()
    into_ego, from_ego = np.zeros(len(cases)), np.zeros(len(cases))
    for b, e in enumerate(ego):  # each graph: nodes e (the ego) and e + 1 (j)
        (k,) = np.flatnonzero((src == e + 1) & (dst == e))
        (m,) = np.flatnonzero((src == e) & (dst == e + 1))
        into_ego[b], from_ego[b] = feature[k], feature[m]
    return into_ego, from_ego


def predicate_left_of(dx, y_i, y_j) -> bool:
    """The Boolean value of the traffic predicate left_of(j, i) on the same two boxes."""
    box = {"vx": 20.0, "length": LENGTH, "width": WIDTH}
    sc = scenario_of({1: {"x": np.array([100.0]), "y": y_i, **box}, 2: {"x": 100.0 + dx, "y": y_j, **box}}, 0.1,
                     ROAD.lane_bounds, (ROAD.x_min, ROAD.x_max))
    rho = compile_formula("exists x: left_of(x, ego)", 0.1, registry=REGISTRY)(ego_trace(sc, 0).trace)
    return bool(rho[0] >= 0)


@pytest.mark.parametrize("name, dx, y_i, y_j, expected", CASES, ids=[c[0] for c in CASES])
def test_left_of_edge_by_hand(name, dx, y_i, y_j, expected):
    into_ego, _ = left_of_features([(name, dx, y_i, y_j, expected)])
    assert into_ego[0] == float(expected)


@pytest.mark.parametrize("name, dx, y_i, y_j, expected", CASES, ids=[c[0] for c in CASES])
def test_left_of_edge_is_the_predicates_boolean(name, dx, y_i, y_j, expected):
    assert predicate_left_of(dx, y_i, y_j) == expected
    into_ego, from_ego = left_of_features([(name, dx, y_i, y_j, expected)])
    assert into_ego[0] == float(predicate_left_of(dx, y_i, y_j))
    # The other way round: i left of j, with the two swapped.
    assert from_ego[0] == float(predicate_left_of(-dx, y_j, y_i))


def test_the_right_neighbour_and_the_same_lane_are_never_left_of_in_one_batch():
    # Batched together, each state's LeftOf is its own: the lateral condition is not dropped for any.
    into_ego, from_ego = left_of_features(CASES)
    np.testing.assert_array_equal(into_ego, [float(c[4]) for c in CASES])
    right = [k for k, c in enumerate(CASES) if c[2] > c[3]]
    assert into_ego[right].tolist() == [0.0] * len(right)
    assert from_ego[right].tolist() == [1.0] * len(right)  # the ego is left of its right neighbour
    same = [k for k, c in enumerate(CASES) if "same lane" in c[0]]
    assert into_ego[same].tolist() == from_ego[same].tolist() == [0.0] * len(same)
