"""Collision agrees with shapely, pair by pair and on whole fans."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from shapely.geometry import Polygon

from stlkit.planner import collision
from stlkit.planner.collision import Obstacles, overlap
from stlkit.planner.lattice import FrenetState, PlannerConfig, sample
from stlkit.traffic.world import Road, Traffic
from tests.examples import examples

ROAD = Road((0.0, 3.75, 7.5, 11.25), 0.0, 1000.0)
CFG = PlannerConfig(level=0)


def box(x, y, heading, length, width) -> Polygon:
    c, s = np.cos(heading), np.sin(heading)
    corners = [(sx * length / 2, sy * width / 2) for sx, sy in ((1, 1), (-1, 1), (-1, -1), (1, -1))]
    return Polygon([(x + c * u - s * v, y + s * u + c * v) for u, v in corners])


rects = st.tuples(st.floats(-6, 6), st.floats(-4, 4), st.floats(-np.pi, np.pi), st.floats(0.5, 12), st.floats(0.5, 3))


@given(rects, rects)
def test_separating_axes_agree_with_shapely(a, b):
    got = bool(overlap(*a, *b))
    pa, pb = box(*a), box(*b)
    if got != pa.intersects(pb):  # only where the boxes all but touch may rounding decide
        assert pa.distance(pb) < 1e-9 and pa.intersection(pb).area < 1e-9


def test_touching_counts_as_overlap():
    assert overlap(0.0, 0.0, 0.0, 4.0, 2.0, 4.0, 0.0, 0.0, 4.0, 2.0)
    assert not overlap(0.0, 0.0, 0.0, 4.0, 2.0, 4.0 + 1e-6, 0.0, 0.0, 4.0, 2.0)


def direct(c, obstacles, cfg, margin):
    """Per candidate, the first step at which its box intersects a present obstacle's box (or -1)."""
    first = np.full(len(c), -1)
    for b in range(len(c)):
        for k in range(c.x.shape[1]):
            ego = box(c.x[b, k], c.y[b, k], c.heading[b, k], cfg.length + 2 * margin, cfg.width + 2 * margin)
            if any(obstacles.present[m, k] and ego.intersects(box(obstacles.x[m, k], obstacles.y[m, k],
                                                                  obstacles.heading[m, k], obstacles.length[m],
                                                                  obstacles.width[m]))
                   for m in range(len(obstacles))):
                first[b] = k
                break
    return first


scenes = st.fixed_dictionaries({
    "state": st.builds(FrenetState, st.just(0.0), st.floats(5, 30), st.floats(-2, 2), st.floats(1.0, 10.0),
                       st.floats(-1, 1), st.just(0.0)),
    "x": st.lists(st.floats(-20, 60), min_size=1, max_size=4),
    "seed": st.integers(0, 2**16),
    "margin": st.sampled_from([0.0, 0.5]),
})


@settings(max_examples=examples(25))
@given(scenes)
def test_fan_collisions_agree_with_per_pair_shapely(scene):
    rng = np.random.default_rng(scene["seed"])
    c = sample(scene["state"], ROAD, CFG)
    c = c.take(rng.choice(len(c), size=12, replace=False))
    M = len(scene["x"])
    obstacles = Obstacles.constant_velocity(scene["x"], rng.uniform(0, 11.25, M), rng.uniform(0, 30, M),
                                            rng.uniform(-1, 1, M), rng.uniform(4, 16, M), rng.uniform(1.6, 2.6, M),
                                            CFG.times)
    got = collision.check(c, obstacles, CFG, margin=scene["margin"])
    expected = direct(c, obstacles, CFG, scene["margin"])
    np.testing.assert_array_equal(got.first_step, expected)
    np.testing.assert_array_equal(got.colliding, expected >= 0)


def test_prefilter_changes_nothing_on_a_dense_scene():
    """The two-stage test equals the plain separating-axis test over all B × K × M triples."""
    rng = np.random.default_rng(3)
    c = sample(FrenetState(0.0, 20.0, 0.0, 5.6), ROAD, PlannerConfig(level=1))
    M = 30
    x = rng.uniform(10, 150, M) * rng.choice([-1, 1], M)  # none on the ego at the start
    obstacles = Obstacles.constant_velocity(x, rng.uniform(0, 11.25, M), rng.uniform(10, 30, M),
                                            np.zeros(M), rng.uniform(4, 16, M), rng.uniform(1.6, 2.6, M), CFG.times)
    got = collision.check(c, obstacles, CFG)
    hit = overlap(c.x[:, :, None], c.y[:, :, None], c.heading[:, :, None], CFG.length, CFG.width,
                  obstacles.x.T[None], obstacles.y.T[None], obstacles.heading.T[None],
                  obstacles.length[None, None], obstacles.width[None, None]).any(axis=2)  # (B, K)
    assert 0 < got.colliding.sum() < len(c)
    np.testing.assert_array_equal(got.colliding, hit.any(axis=1))
    np.testing.assert_array_equal(got.first_step, np.where(hit.any(axis=1), hit.argmax(axis=1), -1))


def test_absent_vehicles_never_collide_and_recorded_windows_are_used_as_given():
    K = len(CFG.times)
    c = sample(FrenetState(0.0, 10.0, 0.0, 1.875), ROAD, CFG)
    # One vehicle standing right ahead in the ego's lane, present only from step 15 on.
    present = np.zeros((1, K), dtype=bool)
    present[0, 15:] = True
    ch = {name: np.where(present, value, np.nan) for name, value in
          dict(x=np.full((1, K), 12.0), y=np.full((1, K), 1.875), vx=np.zeros((1, K)), vy=np.zeros((1, K)),
               ax=np.zeros((1, K)), ay=np.zeros((1, K)), heading=np.zeros((1, K))).items()}
    traffic = Traffic.from_dense(0.1, np.array([7]), present, np.array([4.0]), np.array([1.8]), **ch)
    obstacles = Obstacles.from_dense(traffic.window(0, K))
    got = collision.check(c, obstacles, CFG)
    assert got.colliding.any()
    assert np.all(got.first_step[got.colliding] >= 15)


def test_constant_velocity_prediction():
    t = CFG.times
    o = Obstacles.constant_velocity([10.0], [2.0], [20.0], [1.0], [4.0], [2.0], t)
    np.testing.assert_allclose(o.x[0], 10 + 20 * t)
    np.testing.assert_allclose(o.y[0], 2 + t)
    np.testing.assert_allclose(o.heading[0], np.arctan2(1.0, 20.0))
    assert o.present.all() and o.x.shape == (1, len(t))


def test_no_obstacles_and_wrong_horizon():
    c = sample(FrenetState(0.0, 10.0, 0.0, 1.875), ROAD, CFG)
    empty = Obstacles.constant_velocity([], [], [], [], [], [], CFG.times)
    assert not collision.check(c, empty, CFG).colliding.any()
    short = Obstacles.constant_velocity([5.0], [1.875], [0.0], [0.0], [4.0], [2.0], CFG.times[:5])
    with pytest.raises(ValueError, match="samples"):
        collision.check(c, short, CFG)
