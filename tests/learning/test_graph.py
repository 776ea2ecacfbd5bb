"""The state graph: features against values worked out by hand, and batching as a pure speed-up."""

import math

import numpy as np
import pytest
import torch
from hypothesis import given, settings
from hypothesis import strategies as st

from stlkit.learning.graph import (
    EDGE_FEATURES,
    EGO_FEATURES,
    NODE_FEATURES,
    Graph,
    StateBatch,
    build_graph,
    no_overtaking_distance,
)
from stlkit.traffic.world import Road, Sign, Traffic
from tests.examples import examples

ROAD = Road((0.0, 3.75, 7.5, 11.25), 0.0, 1000.0, (Sign("no_overtaking", 260.0), Sign("no_overtaking_end", 600.0)))
L0, L1, L2 = 1.875, 5.625, 9.375  # lane centres [m]


def scene(heading: float = 0.0) -> StateBatch:
    """The ego in the middle lane at x = 200 m and five others:

    A leads in the ego's lane 30 m ahead; B is beside the ego on its left, 2 m ahead; C follows
    30 m behind in the right lane; F is 15 m ahead in the right lane; D is 120 m ahead, out of
    the sensor range; the sixth slot is empty.
    """
    #        A      B      C      F      D      empty
    ox = [[230.0, 202.0, 170.0, 215.0, 320.0, 0.0]]
    oy = [[L1, L2, L0, L0, L1, 0.0]]
    ovx = [[15.0, 25.0, 22.0, 18.0, 20.0, 0.0]]
    present = [[True, True, True, True, True, False]]
    return StateBatch(ROAD, x=[200.0], y=[L1], vx=[20.0], vy=[0.0], ax=[1.0], yaw_rate=[0.5], heading=[heading],
                      goal_x=[350.0], goal_y=[L0], other_x=ox, other_y=oy, other_vx=ovx, other_vy=0.0,
                      other_length=4.5, other_width=1.8, other_present=present)


def edges_of(g: Graph) -> dict[tuple[int, int], np.ndarray]:
    return {(int(s), int(d)): f.numpy() for (s, d), f in zip(g.edge_index.T, g.edge_attr)}


def test_feature_names_name_the_columns_of_the_graph():
    # Each table names its columns: as many names as columns, and each name reads the quantity it
    # says in the hand-built scene (B is left of the ego, A in its lane 30 m ahead; the ego at 20 m/s).
    g = build_graph(scene())
    assert (g.x.shape[1], g.ego_attr.shape[1], g.edge_attr.shape[1]) == \
        (len(NODE_FEATURES), len(EGO_FEATURES), len(EDGE_FEATURES))
    node, ego, edge = ({n: k for k, n in enumerate(t)} for t in (NODE_FEATURES, EGO_FEATURES, EDGE_FEATURES))
    e = edges_of(g)
    assert e[2, 0][edge["LeftOf"]] == 1 and e[1, 0][edge["SameLane"]] == 1
    assert e[1, 0][edge["RelativePosEgoX"]] == pytest.approx(30 / 50)
    assert g.x[1, node["PosEgoFrameX"]].item() == pytest.approx(30 / 50) and g.x[0, node["Lane"]].item() == 1
    assert g.ego_attr[0, ego["Velocity"]].item() == pytest.approx((20 - 15) / 20)
    assert g.ego_attr[0, ego["NonOvertakingTSRelative"]].item() == pytest.approx((60 - 50) / 100)
    assert g.x[0, node["Length"]].item() == pytest.approx(0.4508) and e[1, 0][edge["Gap"]] == pytest.approx(
        (30 - 2.254 - 2.25) / 50)


def test_nodes_of_the_hand_built_scene():
    g = build_graph(scene())
    # Nodes: the ego, A, B, C, F (D is 120 m away, the last slot empty), each as
    # (x / 50, y / 50, (|v| - 15) / 20, lane, length / 10) in the ego frame.
    expected = [[0.0, 0.0, 0.25, 1, 0.4508],  # ego
                [30 / 50, 0.0, 0.0, 1, 0.45],  # A
                [2 / 50, 3.75 / 50, 0.5, 2, 0.45],  # B
                [-30 / 50, -3.75 / 50, 0.35, 0, 0.45],  # C
                [15 / 50, -3.75 / 50, 0.15, 0, 0.45]]  # F
    np.testing.assert_allclose(g.x.numpy(), expected, atol=1e-6)
    assert g.batch.tolist() == [0] * 5 and g.ego_index.tolist() == [0]


def test_ego_features_of_the_hand_built_scene():
    g = build_graph(scene())
    expected = [1.0 / 20,  # Acceleration
                (20 - 15) / 20,  # Velocity
                0.5,  # YawRate, inside [-1, 1]
                (7.5 - L1) / 2, (L1 - 3.75) / 2,  # to the middle lane's bounds
                ((11.25 - L1) + (7.5 - L1)) / 12, ((L1 - 0.0) + (L1 - 3.75)) / 12,  # road bound + lane bound
                0.0,  # HeadingError
                -math.log(3.75 + 1), math.log(150 + 1),  # goal 3.75 m to the right, 150 m ahead
                1,  # Lane
                (60 - 50) / 100]  # the no-overtaking sign 60 m ahead
    np.testing.assert_allclose(g.ego_attr.numpy()[0], expected, atol=1e-6)


def test_edges_of_the_hand_built_scene():
    ego, A, B, C, F = range(5)
    # Into each node from its 3 nearest neighbours closer than 50 m. Distances [m]: ego-B 4.25,
    # ego-F 15.46, ego-A 30, ego-C 30.23; A-F 15.46, A-B 28.25, A-C 60.1; B-F 15.01, B-C 32.87;
    # C-F 45. So the ego hears B, F, A (not C, the fourth); A hears F, B, the ego (C is too far);
    # F hears B, the ego and A, at the same distance, but not C, the fourth.
    want = {ego: {B, F, A}, A: {F, B, ego}, B: {ego, F, A}, C: {ego, B, F}, F: {B, ego, A}}
    e = edges_of(build_graph(scene()))
    assert {d: {s for s, dd in e if dd == d} for d in range(5)} == want
    # (dx / 50, dy / 50, dvx / 20, dvy / 20, LeftOf, SameLane, gap / 50) of the source relative to the
    # target; the gap between the bumpers: |dx| less the half lengths 2.254 m (the ego) and 2.25 m.
    beside = (2 - 2.254 - 2.25) / 50  # B overlaps the ego longitudinally: a negative gap
    np.testing.assert_allclose(e[B, ego], [2 / 50, 3.75 / 50, 5 / 20, 0, 1, 0, beside], atol=1e-6)  # B left of the ego
    np.testing.assert_allclose(e[ego, B], [-2 / 50, -3.75 / 50, -5 / 20, 0, 0, 0, beside], atol=1e-6)  # not vice versa
    np.testing.assert_allclose(e[A, ego], [30 / 50, 0, -5 / 20, 0, 0, 1, (30 - 4.504) / 50], atol=1e-6)  # same lane
    np.testing.assert_allclose(e[F, ego], [15 / 50, -3.75 / 50, -2 / 20, 0, 0, 0, (15 - 4.504) / 50], atol=1e-6)
    np.testing.assert_allclose(e[ego, C], [30 / 50, 3.75 / 50, -2 / 20, 0, 0, 0, (30 - 4.504) / 50], atol=1e-6)
    np.testing.assert_allclose(e[F, C], [45 / 50, 0, -4 / 20, 0, 0, 1, (45 - 4.5) / 50], atol=1e-6)  # C's lane


def test_a_graph_cut_to_the_egos_receptive_field():
    full = edges_of(build_graph(scene()))
    # One hop: the ego and the three it hears, B, F, A (nodes in slot order: ego, A, B, F).
    g1 = build_graph(scene(), hops=1)
    np.testing.assert_allclose(g1.x.numpy(), build_graph(scene()).x.numpy()[[0, 1, 2, 4]])
    e1 = edges_of(g1)
    assert sorted(e1) == [(1, 0), (2, 0), (3, 0)]
    np.testing.assert_array_equal(e1[2, 0], full[2, 0])  # B into the ego, features as in the full graph
    # C is heard by no one, so it never reaches the ego: gone at any depth, with the edges into it.
    for hops in (2, 3):
        g = build_graph(scene(), hops=hops)
        assert g.num_nodes == 4 and len(edges_of(g)) == 12
    np.testing.assert_array_equal(build_graph(scene(), hops=3).ego_attr, build_graph(scene()).ego_attr)


def test_positions_and_velocities_are_in_the_ego_frame():
    psi = 0.1  # the ego points 0.1 rad to the left of the road
    g = build_graph(scene(heading=psi))
    c, s = math.cos(psi), math.sin(psi)
    # A is 30 m ahead along the road: in the ego frame it is ahead and to the right.
    np.testing.assert_allclose(g.x[1, :2].numpy(), [30 * c / 50, -30 * s / 50], atol=1e-6)
    # B relative to the ego: (2, 3.75) m, (5, 0) m/s in the road frame, rotated by -psi.
    e = edges_of(g)
    want = [(2 * c + 3.75 * s) / 50, (-2 * s + 3.75 * c) / 50, 5 * c / 20, -5 * s / 20]
    np.testing.assert_allclose(e[2, 0][:4], want, atol=1e-6)
    assert g.ego_attr[0, 7].item() == pytest.approx(psi)  # HeadingError


def test_clipping_of_yaw_rate_and_heading_error():
    s = scene(heading=1.0)
    s = StateBatch(**{**s.__dict__, "yaw_rate": np.array([-3.0])})
    a = build_graph(s).ego_attr[0]
    assert a[2].item() == -1.0 and a[7].item() == pytest.approx(math.pi / 4)


def test_left_of_and_same_lane_follow_the_predicates():
    # P straddles the bound between lanes 0 and 1, so it shares a lane with Q (lane 0) and R (lane 1);
    # R is left of Q when they overlap longitudinally (4 m apart, 4.5 m long), S is beyond (8 m).
    s = StateBatch(ROAD, x=[100.0], y=[L0], vx=[20.0], vy=[0.0], ax=[0.0], yaw_rate=[0.0], heading=[0.0],
                   goal_x=[300.0], goal_y=[L0], other_x=[[130.0, 104.0, 108.5]], other_y=[[3.75, L1, L1]],
                   other_vx=20.0, other_vy=0.0, other_length=4.5, other_width=1.8, other_present=True,
                   ego_length=4.5, ego_width=1.8)
    Q, P, R, S = range(4)
    e = edges_of(build_graph(s))
    assert e[P, Q][5] == 1 and e[R, P][5] == 1 and e[R, Q][5] == 0  # SameLane
    assert e[R, Q][4] == 1 and e[Q, R][4] == 0 and e[S, Q][4] == 0  # LeftOf


def test_sensor_range_and_neighbour_radius_bounds():
    # 100 m away is still sensed, 100.5 m is not; 50 m is not a neighbour, 49.9 m is.
    s = StateBatch(ROAD, x=[100.0], y=[L0], vx=[20.0], vy=[0.0], ax=[0.0], yaw_rate=[0.0], heading=[0.0],
                   goal_x=[300.0], goal_y=[L0], other_x=[[0.0, 200.5, 150.0]], other_y=L0, other_vx=20.0,
                   other_vy=0.0, other_length=4.5, other_width=1.8, other_present=True)
    g = build_graph(s)
    assert g.num_nodes == 3  # the ego, the one 100 m behind, the one 50 m ahead
    assert edges_of(g) == {}  # the ego and its neighbour 50 m ahead are not linked
    s2 = StateBatch(**{**s.__dict__, "other_x": np.array([[0.0, 200.5, 149.9]])})
    assert sorted(edges_of(build_graph(s2))) == [(0, 2), (2, 0)]


def test_absent_and_nan_vehicles_are_not_nodes():
    s = StateBatch(ROAD, x=[100.0], y=[L0], vx=[20.0], vy=[0.0], ax=[0.0], yaw_rate=[0.0], heading=[0.0],
                   goal_x=[300.0], goal_y=[L0], other_x=[[110.0, np.nan, 120.0]], other_y=L0, other_vx=20.0,
                   other_vy=0.0, other_length=4.5, other_width=1.8, other_present=[[True, True, False]])
    g = build_graph(s)
    assert g.num_nodes == 2 and torch.isfinite(g.x).all() and torch.isfinite(g.edge_attr).all()


def test_no_overtaking_distance():
    road = Road((0.0, 3.75, 7.5), 0.0, 1000.0, (Sign("no_overtaking", 300.0), Sign("no_overtaking_end", 500.0),
                                                  Sign("no_overtaking", 700.0)))
    x = np.array([0.0, 49.99, 50.0, 250.0, 300.0, 350.0, 450.0, 500.0, 650.0, 800.0])
    # ahead: 300 m (out of range) -> 250, 250.01 -> 250, 250 m (the range) -> 250, 50; at and past the
    # sign: 0, -50, -150 clipped to -100; the end sign hands over to the next sign, 200 m ahead -> 200,
    # then 50; inside its zone -100.
    np.testing.assert_allclose(no_overtaking_distance(road, x), [250, 250, 250, 50, 0, -50, -100, 200, 50, -100])
    np.testing.assert_allclose(no_overtaking_distance(ROAD.with_signs(()), x), 250.0)


def ordinary_traffic(rng: np.random.Generator, B: int, M: int = 20, road: Road = ROAD) -> StateBatch:
    """B states of three-lane traffic: in each lane a queue with gaps of 10-40 m, the ego among them."""
    lane = rng.integers(0, 3, size=(B, M))
    gaps = rng.uniform(10.0, 40.0, size=(B, M))
    x = np.zeros((B, M))
    for k in range(3):  # queue positions per lane: cumulative gaps of that lane's vehicles
        in_k = lane == k
        x += in_k * (np.cumsum(gaps * in_k, axis=1))
    x += 400.0 - rng.uniform(0, 150, size=(B, 1))
    ego_lane = rng.integers(0, 3, size=B)
    return StateBatch(road, x=400.0 + rng.uniform(-5, 5, B), y=road.centres[ego_lane] + rng.normal(0, 0.3, B),
                      vx=rng.uniform(10, 30, B), vy=rng.normal(0, 0.5, B), ax=rng.normal(0, 1, B),
                      yaw_rate=rng.normal(0, 0.05, B), heading=rng.normal(0, 0.03, B), goal_x=rng.uniform(450, 700, B),
                      goal_y=road.centres[rng.integers(0, 3, B)], other_x=x,
                      other_y=road.centres[lane] + rng.normal(0, 0.2, (B, M)), other_vx=rng.uniform(15, 35, (B, M)),
                      other_vy=rng.normal(0, 0.3, (B, M)), other_length=rng.uniform(4, 12, (B, M)),
                      other_width=rng.uniform(1.7, 2.5, (B, M)), other_present=rng.random((B, M)) < 0.9)


def test_the_ego_has_neighbours_in_ordinary_traffic():
    g = build_graph(ordinary_traffic(np.random.default_rng(0), 200))
    into_ego = torch.bincount(g.edge_index[1], minlength=g.num_nodes)[g.ego_index]
    assert (into_ego == 3).float().mean() > 0.95 and (into_ego > 0).all()


def single(s: StateBatch, b: int) -> StateBatch:
    return StateBatch(s.road, **{k: np.asarray(v)[b:b + 1] for k, v in s.__dict__.items() if k != "road"})


def canonical(g: Graph) -> tuple:
    """Node rows in order, edges sorted, as arrays: equal for equal graphs whatever the edge order."""
    order = np.lexsort((g.edge_index[0].numpy(), g.edge_index[1].numpy()))
    return g.x.numpy(), g.edge_index.numpy()[:, order], g.edge_attr.numpy()[order], g.ego_attr.numpy()


@settings(max_examples=examples(25))
@given(seed=st.integers(0, 2**32 - 1), B=st.integers(1, 6), M=st.integers(0, 12))
def test_batching_equals_one_by_one(seed, B, M):
    s = ordinary_traffic(np.random.default_rng(seed), B, M)
    whole = build_graph(s)
    parts = Graph.cat([build_graph(single(s, b)) for b in range(B)])
    for a, b in zip(canonical(whole), canonical(parts)):
        np.testing.assert_array_equal(a, b)
    assert torch.equal(whole.batch, parts.batch) and torch.equal(whole.ego_index, parts.ego_index)


def test_subset_picks_graphs_in_the_order_asked():
    s = ordinary_traffic(np.random.default_rng(1), 7)
    g = build_graph(s)
    alone = Graph.cat([build_graph(single(s, b)) for b in (5, 0, 3)])
    for a, b in zip(canonical(g.subset([5, 0, 3])), canonical(alone)):
        np.testing.assert_array_equal(a, b)


def test_others_broadcast_over_the_egos():
    s = ordinary_traffic(np.random.default_rng(2), 1, 8)
    many = StateBatch(ROAD, x=[390.0, 400.0, 410.0], y=L1, vx=20.0, vy=0.0, ax=0.0, yaw_rate=0.0, heading=0.0,
                      goal_x=600.0, goal_y=L0, other_x=s.other_x[0], other_y=s.other_y[0], other_vx=s.other_vx[0],
                      other_vy=s.other_vy[0], other_length=s.other_length[0], other_width=s.other_width[0],
                      other_present=s.other_present[0])
    assert len(many) == 3 and many.other_x.shape == (3, 8)
    assert build_graph(many).num_graphs == 3
    with pytest.raises(ValueError, match="StateBatch"):
        StateBatch(**{**many.__dict__, "x": np.zeros(2)})


def test_states_from_dense_traffic():
    # Two vehicles over three samples; the second is absent at sample 0.
    present = np.array([[True, True, True], [False, True, True]])
    x = np.array([[210.0, 212.0, 214.0], [np.nan, 180.0, 181.0]])
    traffic = Traffic.from_dense(0.1, np.array([7, 8]), present, np.array([4.5, 12.0]), np.array([1.8, 2.5]),
                                 x=x, y=np.full((2, 3), L0), vx=np.full((2, 3), 20.0), vy=np.zeros((2, 3)),
                                 ax=np.zeros((2, 3)), ay=np.zeros((2, 3)), heading=np.zeros((2, 3)))
    s = StateBatch.from_dense(ROAD, traffic.window(0, 3), np.array([0, 2]), x=[200.0, 204.0], y=L1, vx=20.0,
                              vy=0.0, ax=0.0, yaw_rate=0.0, heading=0.0, goal_x=400.0, goal_y=L1)
    np.testing.assert_array_equal(s.other_x, [[210.0, np.nan], [214.0, 181.0]])
    np.testing.assert_array_equal(s.other_present, [[True, False], [True, True]])
    np.testing.assert_array_equal(s.other_length, [[4.5, 12.0], [4.5, 12.0]])
    assert build_graph(s).batch.tolist() == [0, 0, 1, 1, 1]
