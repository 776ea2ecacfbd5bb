"""The generator's sorted (lane, x) index against a search of every vehicle by hand."""

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from stlkit.traffic.generator.simulate import LaneIndex


@st.composite
def roads(draw):
    """Vehicles on up to three lanes at distinct positions [m], some changing lanes (in both)."""
    n = draw(st.integers(0, 12))
    lane = np.array(draw(st.lists(st.integers(0, 2), min_size=n, max_size=n)), dtype=np.int64)
    lane_from = np.where(draw(st.lists(st.booleans(), min_size=n, max_size=n)) if n else np.zeros(0, bool),
                         np.clip(lane + np.array(draw(st.lists(st.sampled_from([-1, 1]), min_size=n, max_size=n)),
                                                 dtype=np.int64), 0, 2), lane)
    x = np.array(draw(st.lists(st.integers(-500, 600), min_size=n, max_size=n, unique=True)), float)
    q = draw(st.integers(0, 6))
    q_lane = np.array(draw(st.lists(st.integers(-1, 3), min_size=q, max_size=q)), dtype=np.int64)
    q_x = np.array(draw(st.lists(st.integers(-520, 620), min_size=q, max_size=q)), float)
    return lane, lane_from, x, q_lane, q_x


def by_hand(lane, lane_from, x, q_lane, q_x, ahead: bool) -> np.ndarray:
    """The nearest vehicle strictly ahead of (behind) each query point among those in its lane."""
    out = []
    for ql, qx in zip(q_lane, q_x):  # a loop over queries: the slow reference
        in_lane = [i for i in range(len(x)) if ql in (lane[i], lane_from[i])]
        hits = [i for i in in_lane if (x[i] > qx if ahead else x[i] < qx)]
        out.append(min(hits, key=lambda i: abs(x[i] - qx)) if hits else -1)
    return np.array(out, dtype=np.int64)


@given(roads())
def test_ahead_and_behind_find_the_nearest_vehicle_of_the_lane(road):
    lane, lane_from, x, q_lane, q_x = road
    index = LaneIndex(lane, lane_from, x)
    np.testing.assert_array_equal(index.ahead(q_lane, q_x), by_hand(*road, ahead=True))
    np.testing.assert_array_equal(index.behind(q_lane, q_x), by_hand(*road, ahead=False))


@given(roads(), roads())
def test_several_queries_in_one_search_give_each_querys_answer(road, other):
    lane, lane_from, x, q_lane, q_x = road
    index = LaneIndex(lane, lane_from, x)
    more = (other[3], other[4])
    a, b = index.ahead_each((q_lane, q_x), more)
    np.testing.assert_array_equal(a, index.ahead(q_lane, q_x))
    np.testing.assert_array_equal(b, index.ahead(*more))
    a, b = index.behind_each((q_lane, q_x), more)
    np.testing.assert_array_equal(a, index.behind(q_lane, q_x))
    np.testing.assert_array_equal(b, index.behind(*more))
